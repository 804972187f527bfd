r"""The steady-state Kalman filter of the sensors issue, designed on the derived linear model.

Model (about upright rest, the linearization the tuner uses: :func:`twddr_gen.model.linear_matrices`,
or :func:`~twddr_gen.model.motor_linear_matrices` for a motor-driven robot, whose inputs
are the voltages):

* states :data:`KALMAN_STATES`: ``alpha, alpha_dot, v, theta_dot`` (the rows of the
  linear model that do not depend on the pose ``x, y, theta``; checked) and the gyro's
  pitch-rate bias ``b``, a random walk;
* known inputs: the two wheel commands held over the sample before (torques, or a motor
  robot's voltages), what the firmware itself applied (after its computation delay);
* process noise: the unknown force on the body ``F_d`` and yaw torque ``tau_d`` (white,
  the standard deviations of :class:`~twddr_gen.config.sensors.EstimatorSettings`), and
  the bias's random walk (density of :class:`~twddr_gen.config.sensors.ImuSettings`,
  variance ``B^2 T_s`` per sample);
* measurements :data:`KALMAN_OUTPUTS`: the gyro's pitch rate ``alpha_dot + b``; the
  accelerometer's forward reading, the derived specific force
  (:func:`twddr_gen.model.imu_readings`) linearized in the state *and* its derivative, so
  that ``y = C x + D u`` carries the robot's own acceleration (``C`` and ``D`` through
  ``x' = A x + B u``); the two encoders' wheel rates relative to the body, from the
  generated inverse kinematics (:func:`twddr_gen.model.wheel_rates`) minus the pitch rate.

Discretized with a zero-order hold (``control.sample_system``) at the controller's sample
time; the gain from ``control.dlqe`` with measurement noise variances from the sensors:
white noise ``N^2 f`` plus the quantization ``LSB^2 / 12`` (gyro, accelerometer); an
encoder's rate, a difference of two quantized angles over a sample, ``count^2 / (6 T_s^2)``.

What it leaves out (so that a reader knows where its optimality ends): the accelerometer
sees the disturbance force directly as well (a correlation of process and measurement
noise, which ``dlqe`` of the pinned python-control does not take); the accelerometer's
turn-on bias (constant, not white); the encoders' half-sample lag (their rate is the mean
over the sample before); the model's nonlinearity (``sin(alpha)`` of the accelerometer:
0.7 % at 0.2 rad).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import control as ct
import numpy as np
from numpy.typing import NDArray

from .. import model
from ..config.sensors import EstimatorSettings, SensorSettings
from ..config.settings import SimSettings
from ..controllers.estimators import KalmanGain
from ..params import Motor, Params

__all__ = ["KALMAN_STATES", "KALMAN_OUTPUTS", "KalmanDesign", "kalman_design", "kalman_for", "imu_linearization",
           "plant_matrices", "measurement_model", "measurement_noise"]

#: The filter's states (the plant's by their contract names, then the gyro bias).
KALMAN_STATES: tuple[str, ...] = ("alpha", "alpha_dot", "v", "theta_dot", "gyro_bias_y")
#: Its measurements.
KALMAN_OUTPUTS: tuple[str, ...] = ("gyro_y", "accel_x", "wheel_rate_L", "wheel_rate_R")
_PLANT_ROWS = [model.STATES.index(s) for s in KALMAN_STATES[:4]]
_POSE = [model.STATES.index(s) for s in ("x", "y", "theta")]
_ACCEL_X = model.IMU_READINGS.index("accel_x")


@dataclass(frozen=True)
class KalmanDesign:
    """A designed filter and what it was designed from.

    ``gain``: the filter (:class:`~twddr_gen.controllers.estimators.KalmanGain`); ``G``
    the process-noise input matrix of the discrete model, ``Q`` and ``R`` the covariances
    ``dlqe`` was given; ``P`` its a-priori error covariance, ``predictor_gain`` its gain
    (``A L``); ``poles`` the filter's eigenvalues (of ``A - A L C``).
    """

    gain: KalmanGain
    G: NDArray[np.float64]
    Q: NDArray[np.float64]
    R: NDArray[np.float64]
    P: NDArray[np.float64]
    predictor_gain: NDArray[np.float64]
    poles: NDArray[np.complex128]


def imu_linearization(params: Params | None, imu_height_m: float, step: float = 1e-6
                      ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Jacobians ``(d readings / d state, d readings / d state_dot)`` (6 x 7 each) of the
    derived IMU (:func:`twddr_gen.model.imu_readings`) at upright rest, by central
    differences of the generated function (a trigonometric polynomial: the error is about
    ``step^2``, below 1e-10 here)."""
    zero = np.zeros(7)
    jx = np.empty((6, 7))
    jxd = np.empty((6, 7))
    for i in range(7):
        e = np.zeros(7)
        e[i] = step
        jx[:, i] = (model.imu_readings(e, zero, params, imu_height_m)
                    - model.imu_readings(-e, zero, params, imu_height_m)) / (2 * step)
        jxd[:, i] = (model.imu_readings(zero, e, params, imu_height_m)
                     - model.imu_readings(zero, -e, params, imu_height_m)) / (2 * step)
    return jx, jxd


def _linear(params: Params | None, motor: Motor | None, driven: bool) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    if motor is None:
        return model.linear_matrices(params)
    if driven:
        return model.driven_linear_matrices(params, motor)
    return model.motor_linear_matrices(params, motor)


def plant_matrices(params: Params | None = None, motor: Motor | None = None, driven: bool = False
                   ) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64], tuple[str, ...]]:
    """The continuous linear model over the filter's plant states (:data:`KALMAN_STATES` but the
    bias): ``A`` (4, 4), the wheel commands' ``B`` (4, 2), the disturbances' ``W`` (4, 2: ``F_d``,
    ``tau_d``) and the commands' labels; the torque model, or the motor-driven one (voltages;
    ``driven``: torques through the inverted motor law, :func:`twddr_gen.model.driven_linear_matrices`).

    Raises
    ------
    ValueError
        The rows depend on the pose (they do not for the derived model; a guard).
    """
    A7, B7 = _linear(params, motor, driven)
    inputs = model.MOTOR_INPUTS[:2] if motor is not None and not driven else model.INPUTS[:2]
    rows = _PLANT_ROWS
    if np.abs(A7[np.ix_(rows, _POSE)]).max() > 0.0:
        raise ValueError("the linear model's balance rows depend on the pose; the filter's state cannot leave it out")
    return A7[np.ix_(rows, rows)], B7[rows, :2], B7[rows, 2:4], inputs


def measurement_model(params: Params | None = None, motor: Motor | None = None, imu_height_m: float = 0.0,
                      driven: bool = False) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
    """The sensors linearized about upright rest over the plant states of :func:`plant_matrices`:
    ``y = C x + D u + E w`` for :data:`KALMAN_OUTPUTS` (``C`` (4, 4), ``D`` (4, 2) the commands
    held over the sample before, ``E`` (2,): the accelerometer row's response to ``F_d`` and
    ``tau_d``; module docstring; ``driven`` as :func:`plant_matrices`). The gyro bias is not part
    of it."""
    A7, B7 = _linear(params, motor, driven)
    rows = _PLANT_ROWS
    jx, jxd = imu_linearization(params, imu_height_m)
    C = np.zeros((4, 4))
    D = np.zeros((4, 2))
    C[0, KALMAN_STATES.index("alpha_dot")] = 1.0
    acc_x = jx[_ACCEL_X] + jxd[_ACCEL_X] @ A7  # the derivative through x' = A x + B u
    C[1] = acc_x[rows]
    D[1] = jxd[_ACCEL_X] @ B7[:, :2]
    kin = np.array([model.wheel_rates(*e, params) for e in ((1.0, 0.0), (0.0, 1.0))]).T  # (2 wheels, v/theta_dot)
    for w in range(2):
        C[2 + w, KALMAN_STATES.index("v")] = kin[w, 0]
        C[2 + w, KALMAN_STATES.index("theta_dot")] = kin[w, 1]
        C[2 + w, KALMAN_STATES.index("alpha_dot")] = -1.0
    return C, D, jxd[_ACCEL_X] @ B7[:, 2:4]


def measurement_noise(sensors: SensorSettings, sample_time_s: float) -> NDArray[np.float64]:
    """Variances per sample of :data:`KALMAN_OUTPUTS`' noise, a diagonal (4, 4) (module docstring):
    white noise ``N^2 f`` plus ``LSB^2 / 12`` for the gyro and the accelerometer, ``count^2 /
    (6 T_s^2)`` for each encoder's rate."""
    imu = sensors.imu
    f, ts, count = imu.rate_hz, float(sample_time_s), sensors.encoder.count_rad
    return np.diag([imu.gyro_noise_density ** 2 * f + imu.gyro_lsb ** 2 / 12.0,
                    imu.accel_noise_density ** 2 * f + imu.accel_lsb ** 2 / 12.0,
                    count ** 2 / (6.0 * ts ** 2), count ** 2 / (6.0 * ts ** 2)])


def kalman_design(sensors: SensorSettings, estimator: EstimatorSettings, sample_time_s: float,
                  params: Params | None = None, motor: Motor | None = None) -> KalmanDesign:
    """Design the steady-state filter (module docstring) for this robot and its sensors.

    ``params`` and ``motor`` are the robot the firmware was designed for (its nominal
    model: a study's sampled robots run the same filter).

    Raises
    ------
    ValueError
        The linear model's rows of the filter's states depend on the pose (they do not for
        the derived model; a guard), or the sample time is not positive.
    """
    ts = float(sample_time_s)
    if not (math.isfinite(ts) and ts > 0):
        raise ValueError(f"sample_time_s = {sample_time_s!r} must be a positive number of seconds")
    A4, B4, W4, inputs = plant_matrices(params, motor)
    n = 5
    A = np.zeros((n, n))
    A[:4, :4] = A4
    B = np.zeros((n, 2))
    B[:4] = B4
    W = np.zeros((n, 2))
    W[:4] = W4
    disc = ct.sample_system(ct.ss(A, np.hstack([B, W]), np.eye(n), np.zeros((n, 4))), ts, method="zoh")
    Ad = np.asarray(disc.A, dtype=float)
    Bd = np.asarray(disc.B, dtype=float)[:, :2]
    # process noise: the disturbances, the wheel commands' own error (what makes the loop
    # robust at the plant input: module docstring), the bias walk
    G = np.hstack([np.asarray(disc.B, dtype=float)[:, 2:], Bd, np.eye(n)[:, [4]]])
    imu = sensors.imu
    # measurements: gyro_y, accel_x, the encoders' two wheel rates relative to the body
    Cm, Dm, d_w = measurement_model(params, motor, imu.height_m)
    C = np.zeros((4, n))
    C[:, :4] = Cm
    C[0, KALMAN_STATES.index("gyro_bias_y")] = 1.0
    D = Dm
    R = measurement_noise(sensors, ts)
    for name, var in zip(("gyro_y (sensors.imu.gyro_noise_density, gyro_lsb)",
                          "accel_x (sensors.imu.accel_noise_density, accel_lsb)"), np.diag(R)[:2]):
        if not var > 0.0:
            raise ValueError(f"kalman: the measurement {name} has no noise; give it a noise density or an LSB, "
                             "or use estimator kind = complementary")
    # the accelerometer sees the disturbances directly too (through x'): counted as white noise
    # of its own (module docstring), so that a push is not read as a tilt
    R[1, 1] += (d_w[0] * estimator.process_force_N) ** 2 + (d_w[1] * estimator.process_torque_Nm) ** 2
    per_command = estimator.process_wheel_torque_Nm
    if motor is not None:  # the same torque error as a voltage (stall torque per volt)
        per_command /= motor.n_g * motor.K_t / motor.R_a
    Q = np.diag([estimator.process_force_N ** 2, estimator.process_torque_Nm ** 2, per_command ** 2,
                 per_command ** 2, max(imu.gyro_bias_random_walk ** 2 * ts, 1e-30)])
    Lp, P, E = ct.dlqe(Ad, G, C, Q, R)
    L = P @ C.T @ np.linalg.inv(C @ P @ C.T + R)
    gain = KalmanGain(A=_tuples(Ad), B=_tuples(Bd), C=_tuples(C), D=_tuples(D), L=_tuples(L),
                      sample_time_s=ts, states=KALMAN_STATES, inputs=tuple(inputs), outputs=KALMAN_OUTPUTS)
    return KalmanDesign(gain, G, Q, R, np.asarray(P, dtype=float), np.asarray(Lp, dtype=float),
                        np.asarray(E, dtype=complex))


def kalman_for(settings: SimSettings, params: Params | None = None, motor: Motor | None = None
               ) -> KalmanGain | None:
    """The filter a run of ``settings`` needs: designed when its estimator is ``kalman``, else None."""
    if settings.estimator.kind != "kalman":
        return None
    return kalman_design(settings.sensors, settings.estimator, settings.sample_time_s, params, motor).gain


def _tuples(m: NDArray[np.float64]) -> tuple[tuple[float, ...], ...]:
    return tuple(tuple(float(v) for v in row) for row in np.asarray(m, dtype=float))

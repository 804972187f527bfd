"""Sensor models of the simulation: what an IMU and the wheel encoders report.

The noiseless IMU readings come from the derived model
(:func:`twddr_gen.model.imu_readings`); this module adds what a real sensor adds, with the
settings of :mod:`twddr_gen.config.sensors`:

* gyro: ``true + b_k + N_g sqrt(f) w_k``, the bias ``b`` starting from a turn-on draw
  (``N(0, gyro_turn_on_bias)`` per axis) and walking, ``b_{k+1} = b_k + B sqrt(1/f) u_k``
  (bias random-walk density ``B``);
* accelerometer: ``true + a_0 + N_a sqrt(f) w_k``, ``a_0`` a turn-on bias;
* both clipped at their full scale and rounded to their LSB (the ADC's two's complement
  steps; an LSB of 0 means no quantization);
* wheel encoders: each wheel's angle relative to the body, ``gamma - alpha``, in whole
  counts (``floor(angle / count)``: a count is reported once passed).

Every random stream (gyro white noise, gyro bias walk, turn-on biases, accelerometer white
noise) is its own generator seeded from ``(seed, stream)`` (:func:`.disturbances.rng_for`),
so a run is reproducible from its seed and adding a stream changes no other. The draws are
made for a whole record at once (:func:`imu_errors`) so that a compiled loop can be handed
the same arrays.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Iterable, Sequence

import numpy as np
from numpy.typing import NDArray

from .. import model
from ..config.sensors import G0, EncoderSettings, EstimatorSettings, ImuSettings, SensorSettings
from ..controllers.estimators import ComplementaryFilter, KalmanGain, accel_pitch
from ..params import Motor, Params
from .disturbances import rng_for

__all__ = ["GYRO_NOISE_STREAM", "GYRO_BIAS_STREAM", "TURN_ON_STREAM", "ACCEL_NOISE_STREAM", "ImuErrors",
           "imu_errors", "measure_imu", "quantize", "encoder_counts", "encoder_angles", "checked_kalman", "SensedLoop"]

GYRO_NOISE_STREAM = 11  #: white noise of the gyro
GYRO_BIAS_STREAM = 12  #: the gyro bias's random walk
TURN_ON_STREAM = 13  #: turn-on biases of both sensors
ACCEL_NOISE_STREAM = 14  #: white noise of the accelerometer


@dataclass(frozen=True)
class ImuErrors:
    """What the IMU adds to the true readings over a record of ``n`` samples.

    ``gyro_bias`` (n, 3) [rad/s] and ``gyro_noise`` (n, 3) [rad/s] per sample;
    ``accel_bias`` (3,) [m/s^2] for the whole record; ``accel_noise`` (n, 3) [m/s^2].
    """

    gyro_bias: NDArray[np.float64]
    gyro_noise: NDArray[np.float64]
    accel_bias: NDArray[np.float64]
    accel_noise: NDArray[np.float64]


def imu_errors(settings: ImuSettings, n: int, seed: int) -> ImuErrors:
    """Draw the IMU's errors for ``n`` samples at ``settings.rate_hz`` (module docstring)."""
    f = settings.rate_hz
    turn_on = rng_for(seed, TURN_ON_STREAM)
    b0 = turn_on.normal(0.0, 1.0, 3) * settings.gyro_turn_on_bias
    a0 = turn_on.normal(0.0, 1.0, 3) * settings.accel_turn_on_bias
    steps = rng_for(seed, GYRO_BIAS_STREAM).normal(0.0, 1.0, (n, 3)) * (settings.gyro_bias_random_walk
                                                                      * math.sqrt(1.0 / f))
    bias = b0 + np.vstack([np.zeros((1, 3)), np.cumsum(steps[:-1], axis=0)])
    gyro_noise = rng_for(seed, GYRO_NOISE_STREAM).normal(0.0, 1.0, (n, 3)) * (settings.gyro_noise_density
                                                                            * math.sqrt(f))
    accel_noise = rng_for(seed, ACCEL_NOISE_STREAM).normal(0.0, 1.0, (n, 3)) * (settings.accel_noise_density
                                                                              * math.sqrt(f))
    return ImuErrors(bias, gyro_noise, a0, accel_noise)


def quantize(x: NDArray[np.float64], lsb: float, full_scale: float) -> NDArray[np.float64]:
    """Clip at ``+-full_scale``, then round to a multiple of ``lsb`` (``lsb = 0``: no rounding)."""
    y = np.clip(np.asarray(x, dtype=float), -full_scale, full_scale)
    return y if lsb == 0.0 else np.round(y / lsb) * lsb


def measure_imu(true: NDArray[np.float64], errors: ImuErrors, settings: ImuSettings) -> NDArray[np.float64]:
    """The IMU's reports ``(n, 6)`` from the true readings ``(n, 6)``
    (:data:`twddr_gen.model.IMU_READINGS` order) and the drawn ``errors``."""
    t = np.asarray(true, dtype=float)
    gyro = quantize(t[:, :3] + errors.gyro_bias + errors.gyro_noise, settings.gyro_lsb, settings.gyro_full_scale)
    accel = quantize(t[:, 3:] + errors.accel_bias + errors.accel_noise, settings.accel_lsb,
                     settings.accel_full_scale)
    return np.hstack([gyro, accel])


def encoder_counts(relative_angle_rad: NDArray[np.float64], settings: EncoderSettings) -> NDArray[np.int64]:
    """Whole counts of each wheel's angle relative to the body, ``gamma - alpha`` [rad]."""
    return np.floor(np.asarray(relative_angle_rad, dtype=float) / settings.count_rad).astype(np.int64)


def encoder_angles(counts: NDArray[np.int64], settings: EncoderSettings) -> NDArray[np.float64]:
    """The angle a controller reads from the counts [rad] (the start of the count's interval)."""
    return np.asarray(counts, dtype=float) * settings.count_rad


def _quantize1(x: float, lsb: float, full_scale: float) -> float:
    """:func:`quantize` of one float (the loop's hot path)."""
    y = -full_scale if x < -full_scale else (full_scale if x > full_scale else x)
    return y if lsb == 0.0 else round(y / lsb) * lsb


def checked_kalman(kalman: KalmanGain | None, sample_time_s: float) -> KalmanGain:
    """The designed filter of an estimator ``kind = "kalman"``, refused (ValueError, one line) when
    missing or designed at another sample time than the loop's (both loops check it here)."""
    if kalman is None:
        raise ValueError("estimator kind = 'kalman' needs its designed filter: pass "
                         "kalman=twddr_gen.linear.estimation.kalman_for(settings, params, motor)")
    if abs(kalman.sample_time_s - sample_time_s) > 1e-12:
        raise ValueError(f"the Kalman filter was designed at {kalman.sample_time_s:g} s, the loop runs at "
                         f"{sample_time_s:g} s; design it at the loop's sample time")
    return kalman


class SensedLoop:
    """What the controller reads each sample when an estimator runs.

    At sample ``k`` the IMU samples the true readings of the state ``x_k`` and its
    derivative under the inputs held over the interval that ends at ``t_k``
    (:func:`twddr_gen.model.imu_readings`; the accelerometer sees the robot's own
    acceleration), adds the drawn errors and quantizes (:func:`imu_errors`); the encoders
    count each wheel's angle relative to the body, integrated from the states by the
    trapezoidal rule over each sample (the 7-state model does not carry the wheel angles:
    error O(T_s^3) per sample, far below one count). The estimates
    (:class:`twddr_gen.config.sensors.EstimatorSettings`): pitch from the complementary
    filter of the gyro's pitch rate and the accelerometer's tilt (the forward acceleration
    from the encoders taken off first, where ``acceleration_filter_s`` > 0); forward speed
    ``r ((w_L + w_R)/2 + gyro_y)`` and yaw rate ``r (w_R - w_L) / d`` from the counts'
    change ``w`` over the sample [rad/s relative to the body] (the speed needs the pitch
    rate added back: a wheel turns relative to the body when the body pitches). The
    controller knows ``r`` and ``d`` of the robot it runs on. Not modelled: odometry (a
    planner reads the exact pose).

    With ``estimator.kind = "kalman"`` the estimates come instead from the steady-state
    Kalman filter ``kalman`` (designed on the nominal robot by
    :func:`twddr_gen.linear.estimation.kalman_design`): each sample it predicts with the
    wheel commands held over the sample before (what the firmware applied, after its
    delay; the disturbances are its process noise, unknown to it), then corrects with the
    gyro's pitch rate, the accelerometer's forward reading and the encoders' two wheel
    rates; it starts from the accelerometer's tilt and the encoders' speeds.

    Logs, one entry per sample: ``alpha_hat``, ``v_hat``, ``theta_dot_hat``,
    ``alpha_dot_hat`` (the Kalman filter's; the gyro's pitch rate otherwise) and the
    readings ``imu`` (n, 6) and ``counts`` (n, 2).
    """

    def __init__(self, sensors: SensorSettings, estimator: EstimatorSettings, params: Params,
                 sample_time_s: float, n: int, seed: int, motor: Motor | None = None,
                 kalman: KalmanGain | None = None) -> None:
        imu = sensors.imu
        if abs(imu.rate_hz * sample_time_s - 1.0) > 1e-9:
            raise ValueError(f"sensors.imu.rate_hz = {imu.rate_hz:g} Hz must be the controller's rate "
                             f"1/sample_time_s = {1.0 / sample_time_s:g} Hz; set them equal")
        self.imu = imu
        self.count = sensors.encoder.count_rad
        self.ts = float(sample_time_s)
        self.errors = imu_errors(imu, n, seed)
        gm = model.generated_module()
        self._imu_fn = gm.imu_readings_scalar
        self._rates = gm.wheel_rates_scalar
        self._p = model.param_vector(params).tolist()
        if motor is None:
            self._rhs = lambda x, u: gm.rhs_scalar(x, u, self._p)
        else:
            mv = model.motor_vector(motor).tolist()
            self._rhs = lambda x, u: gm.motor_rhs_scalar(x, u, self._p, mv)
        self._h = [imu.height_m]
        self.r, self.d = float(params.r), float(params.d)
        self.filter = ComplementaryFilter(estimator.pitch_time_constant_s, sample_time_s)
        self._kf = None
        if estimator.kind == "kalman":
            self._kf = checked_kalman(kalman, sample_time_s).filter()
        self._tau_a = float(estimator.acceleration_filter_s)
        self._v_lp: float | None = None
        self.gb, self.gn = self.errors.gyro_bias.tolist(), self.errors.gyro_noise.tolist()
        self.ab, self.an = self.errors.accel_bias.tolist(), self.errors.accel_noise.tolist()
        self.alpha_hat = [math.nan] * n
        self.v_hat = [math.nan] * n
        self.theta_dot_hat = [math.nan] * n
        self.alpha_dot_hat = [math.nan] * n
        self.imu_log: list[tuple[float, ...]] = [(0.0,) * 6] * n
        self.counts = [(0, 0)] * n
        self._phi = [0.0, 0.0]
        self._phid: tuple[float, float] | None = None
        self._prev_counts = (0, 0)

    def logs(self, end: int) -> dict[str, NDArray[Any]]:
        """The first ``end`` samples' estimates and readings as arrays, for a trajectory's
        ``extras``: ``alpha_hat``, ``v_hat``, ``theta_dot_hat``, ``alpha_dot_hat`` (end,),
        ``imu`` (end, 6), ``encoder_counts`` (end, 2)."""
        return {"alpha_hat": np.array(self.alpha_hat[:end], dtype=float),
                "v_hat": np.array(self.v_hat[:end], dtype=float),
                "theta_dot_hat": np.array(self.theta_dot_hat[:end], dtype=float),
                "alpha_dot_hat": np.array(self.alpha_dot_hat[:end], dtype=float),
                "imu": np.array(self.imu_log[:end], dtype=float).reshape(end, 6),
                "encoder_counts": np.array(self.counts[:end], dtype=np.int64).reshape(end, 2)}

    def read(self, k: int, state: Iterable[float], inputs_before: Iterable[float]
             ) -> tuple[float, float, float, float, float]:
        """Sample ``k``: ``(alpha_hat, v_hat, theta_dot_hat, w_L, w_R)`` [rad, m/s, rad/s, rad/s, rad/s]
        (``w``: the encoders' wheel rates relative to the body, for a motor driver).
        ``inputs_before``: the plant's inputs held over the sample before (its first two,
        the wheel commands, are what a Kalman filter predicts with)."""
        x = list(state)
        u = list(inputs_before)
        xd = self._rhs(x, u)
        true = self._imu_fn(x, xd, self._p, self._h)
        gl, gr = self._rates((x[4], x[5]), self._p)
        phid = (gl - x[6], gr - x[6])
        if self._phid is not None:
            h = 0.5 * self.ts
            self._phi[0] += h * (self._phid[0] + phid[0])
            self._phi[1] += h * (self._phid[1] + phid[1])
        self._phid = phid
        return self.estimate(k, true, self._phi, (u[0], u[1]))

    def estimate(self, k: int, true: Sequence[float], relative_angles: Sequence[float],
                 controls_before: Sequence[float] = (0.0, 0.0)) -> tuple[float, float, float, float, float]:
        """Sample ``k`` from the true IMU readings (6) and the wheels' true angles relative to
        the body (2) [rad], however a plant computed them (the MuJoCo plant reads its own
        sensors), and the wheel commands held over the sample before (torques or voltages;
        the Kalman filter's input); returns as :meth:`read`."""
        s, gb, gn, ab, an = self.imu, self.gb[k], self.gn[k], self.ab, self.an[k]
        gyro = [_quantize1(true[i] + gb[i] + gn[i], s.gyro_lsb, s.gyro_full_scale) for i in range(3)]
        accel = [_quantize1(true[3 + i] + ab[i] + an[i], s.accel_lsb, s.accel_full_scale) for i in range(3)]
        c = self.count
        counts = (math.floor(relative_angles[0] / c), math.floor(relative_angles[1] / c))
        if k == 0:
            self._prev_counts = counts
        wl = (counts[0] - self._prev_counts[0]) * c / self.ts
        wr = (counts[1] - self._prev_counts[1]) * c / self.ts
        self._prev_counts = counts
        if self._kf is not None:
            return self._kalman(k, gyro, accel, counts, wl, wr, controls_before)
        v_hat = self.r * (0.5 * (wl + wr) + gyro[1])
        ax, az = accel[0], accel[2]
        if self._tau_a > 0.0:  # the forward acceleration off the accelerometer (EstimatorSettings)
            if self._v_lp is None:
                self._v_lp = v_hat
            self._v_lp += (self.ts / (self._tau_a + self.ts)) * (v_hat - self._v_lp)
            dv = (v_hat - self._v_lp) / self._tau_a
            a_prev = self.filter.alpha
            ax, az = ax - dv * math.cos(a_prev), az - dv * math.sin(a_prev)
        if k == 0:  # start from the accelerometer's tilt where it reads about g (a plant that
            # starts with its tyres just touching, MuJoCo's, reads free fall for a step)
            g_read = math.hypot(ax, az)
            self.filter.reset(accel_pitch(ax, az) if 0.8 * G0 < g_read < 1.2 * G0 else 0.0)
        alpha_hat = self.filter.update(gyro[1], ax, az)
        w_hat = self.r * (wr - wl) / self.d
        self.alpha_hat[k], self.v_hat[k], self.theta_dot_hat[k] = alpha_hat, v_hat, w_hat
        self.alpha_dot_hat[k] = gyro[1]
        self.imu_log[k] = tuple(gyro + accel)
        self.counts[k] = counts
        return alpha_hat, v_hat, w_hat, wl, wr

    def _kalman(self, k: int, gyro: list[float], accel: list[float], counts: tuple[int, int], wl: float,
                wr: float, controls_before: Sequence[float]) -> tuple[float, float, float, float, float]:
        """The Kalman filter's sample ``k`` (class docstring)."""
        kf = self._kf
        assert kf is not None
        if k == 0:
            g_read = math.hypot(accel[0], accel[2])
            tilt = accel_pitch(accel[0], accel[2]) if 0.8 * G0 < g_read < 1.2 * G0 else 0.0
            kf.reset([tilt, gyro[1], self.r * (0.5 * (wl + wr) + gyro[1]), self.r * (wr - wl) / self.d, 0.0])
        else:
            kf.predict((controls_before[0], controls_before[1]))
        est = kf.update((gyro[1], accel[0], wl, wr))
        alpha_hat, alpha_dot_hat, v_hat, w_hat = float(est[0]), float(est[1]), float(est[2]), float(est[3])
        self.alpha_hat[k], self.v_hat[k], self.theta_dot_hat[k] = alpha_hat, v_hat, w_hat
        self.alpha_dot_hat[k] = alpha_dot_hat
        self.imu_log[k] = tuple(gyro + accel)
        self.counts[k] = counts
        return alpha_hat, v_hat, w_hat, wl, wr

r"""The sampled loop at the plant input, with the computation delay and the estimator.

The tuner's own margins are those of each PID loop on the continuous plant, with the
zero-order hold as a half-sample delay (:mod:`.analysis`). What a robot flashes is more: the
controller reads sensors, runs an estimator, computes, and its output acts a sample later.
This module puts all of it into one discrete-time linear model at the controller's sample
time :math:`T_s` (``python-control`` systems with ``dt = T_s`` joined by
``control.interconnect``), about upright rest:

* **plant**: the zero-order-hold discretization of the derived linear model over
  ``alpha, alpha_dot, v, theta_dot`` (:func:`.estimation.plant_matrices`: wheel torques, or
  a motor-driven robot's voltages), with the sensors' linear model
  (:func:`.estimation.measurement_model`: the gyro's pitch rate, the accelerometer's
  forward reading, which sees the commands held over the sample before, and the two
  encoders' wheel rates) and additive sensor noise inputs;
* **estimator**: ``none`` (the loops read the true ``alpha, v, theta_dot``), the
  ``complementary`` filter linearized (``atan2(-a_x, a_z) ~ -a_x / g``; its forward-acceleration
  compensation included) or the ``kalman`` filter exactly as
  :class:`~twddr_gen.controllers.estimators.SteadyKalman` runs it (predicting with the
  commands it applied);
* **controller**: the cascade, its three discrete PIDs exactly as they run (the velocity loop
  closed, set points zero; :func:`.lqr.cascade_controller`), ``tau_L = (u - phi)/2``,
  ``tau_R = (u + phi)/2``; or the LQR (:func:`.lqr.lqr_controller`, its integrators, on the
  pitch rate too: with an estimator the gyro's or the Kalman filter's), commanding torques or
  a motor robot's voltages itself; the limits are not in a linear model;
* **motor driver** (a motor-driven robot under the cascade): ``V = R_a tau / (n_g K_t) + K_b n_g w``,
  ``w`` the encoders' rate (the true one without an estimator);
* **delay**: ``delay_samples`` samples between the command and the plant.

The loop is broken at the plant input in the two channels a balancing robot has: the sum
of the two wheel commands (balance: pitch and speed) and their difference (yaw), the other
channel closed. :math:`L = -G`, :math:`G` the response of the command to an input injected
there, so that the loop closes as :math:`1/(1 + L)`. Margins from the
frequency response on the unit circle (``control.frequency_response``): gain margins up and
down (an unstable plant has a lower one), the smallest phase margin, the peak sensitivity
:math:`M_s = 1/\min|1 + L|`; stability from the closed loop's eigenvalues (spectral radius
< 1), not from the margins.

**Command noise**: with both channels closed, the steady-state covariance of the commands
from white sensor noise of the variances of :func:`.estimation.measurement_noise`
(``scipy.linalg.solve_discrete_lyapunov``, the direct method: ``control.dlyap``'s route warns of
eigenvalue pairs near the unit circle's reciprocal on these loops), per sensor and together: the standard deviation of the balance and yaw
commands and of each wheel's command (torque, or a motor robot's voltage) that sensor noise
alone causes. The encoders' quantization is counted as white noise, which it is only while
the wheels turn (at rest a count does not change); the gyro's bias walk and the turn-on
biases are not noise here.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import control as ct
import numpy as np
from scipy.linalg import solve_discrete_lyapunov

from ..config.sensors import EstimatorSettings, SensorSettings
from ..controllers.cascade import LoopGains
from ..controllers.estimators import KalmanGain
from ..controllers.lqr import LQR_INPUTS, LQRGains
from ..params import DEFAULT, Motor, Params
from .estimation import KALMAN_OUTPUTS, measurement_model, measurement_noise, plant_matrices
from .lqr import cascade_controller, lqr_controller

__all__ = ["InputLoopSetup", "ChannelMargins", "InputLoopResult", "input_loop", "analyse_input_loop",
           "CHANNELS", "ESTIMATOR_CHOICES"]

#: The two channels the loop is broken in (sum and difference of the wheel commands).
CHANNELS: tuple[str, ...] = ("balance", "yaw")
ESTIMATOR_CHOICES: tuple[str, ...] = ("none", "complementary", "kalman")
_Y = ("y_gyro", "y_accel", "y_enc_L", "y_enc_R")
_NOISE = ("n_gyro", "n_accel", "n_enc_L", "n_enc_R")


@dataclass(frozen=True)
class InputLoopSetup:
    """What the loop model is built from (module docstring).

    ``estimator``: ``none``, ``complementary`` or ``kalman`` (which needs ``kalman``, the
    designed filter); ``estimator_settings`` the complementary filter's time constants.
    ``at_torque`` (a motor-driven robot): break the loop at the wheel torques the driver is
    asked for instead of at the voltages, the plant then the driven one
    (:func:`twddr_gen.model.driven_linear_matrices`: a perfect back-EMF cancellation), the
    loop the tuner designs. ``lqr``: the LQR instead of the cascade (``gains`` then unused).
    """

    gains: LoopGains
    sample_time_s: float
    params: Params = DEFAULT
    motor: Motor | None = None
    delay_samples: int = 0
    estimator: str = "none"
    sensors: SensorSettings = SensorSettings()
    estimator_settings: EstimatorSettings = EstimatorSettings()
    kalman: KalmanGain | None = None
    at_torque: bool = False
    lqr: LQRGains | None = None

    def __post_init__(self) -> None:
        if self.estimator not in ESTIMATOR_CHOICES:
            raise ValueError(f"estimator = {self.estimator!r}; valid: {', '.join(ESTIMATOR_CHOICES)}")
        if self.estimator == "kalman" and self.kalman is None:
            raise ValueError("estimator 'kalman' needs its designed filter (kalman=...)")
        if self.at_torque and self.estimator == "kalman":
            raise ValueError("at_torque with the Kalman filter: the firmware's filter predicts with the voltages; "
                             "break a Kalman loop at the plant input (at_torque=False)")
        if self.lqr is not None and (self.lqr.inputs == "voltage") != (self.motor is not None and not self.at_torque):
            raise ValueError(f"lqr.inputs = {self.lqr.inputs!r} does not fit the robot; design the LQR for it "
                             "(python -m twddr_gen.tune --method lqr)")
        if not (isinstance(self.delay_samples, int) and self.delay_samples >= 0):
            raise ValueError(f"delay_samples = {self.delay_samples!r} must be an integer >= 0")


@dataclass(frozen=True)
class ChannelMargins:
    """Margins of the loop broken in one channel (factors; ``gm_down`` None where the gain
    can be lowered without limit; ``pm_deg`` the smallest over the gain crossovers, at
    ``crossover_rad_s``)."""

    gm_up: float
    gm_down: float | None
    pm_deg: float
    crossover_rad_s: float
    ms: float

    @property
    def gm_up_db(self) -> float:
        return 20.0 * math.log10(self.gm_up) if math.isfinite(self.gm_up) else math.inf

    @property
    def gm_down_db(self) -> float | None:
        return None if self.gm_down is None else 20.0 * math.log10(self.gm_down)


@dataclass(frozen=True)
class InputLoopResult:
    """:func:`analyse_input_loop`'s answer: per channel the margins, the closed loop's spectral
    radius, and the commands' standard deviations from sensor noise (``noise[sensor][signal]``,
    sensors :data:`~.estimation.KALMAN_OUTPUTS` and ``"all"``; signals ``balance`` (sum of the
    wheel commands), ``yaw`` (their difference), ``wheel`` (one wheel's command), in N m, or V
    for a motor-driven robot)."""

    setup: InputLoopSetup
    margins: dict[str, ChannelMargins]
    spectral_radius: float
    noise: dict[str, dict[str, float]]
    unit: str


def _plant(setup: InputLoopSetup) -> ct.StateSpace:
    ts = setup.sample_time_s
    A4, B4, _, _ = plant_matrices(setup.params, setup.motor, setup.at_torque)
    d = ct.sample_system(ct.ss(A4, B4, np.eye(4), np.zeros((4, 2))), ts, method="zoh")
    Ad, Bd = np.asarray(d.A), np.asarray(d.B)
    Cm, Dm, _ = measurement_model(setup.params, setup.motor, setup.sensors.imu.height_m, setup.at_torque)
    # states: alpha, alpha_dot, v, theta_dot, then the commands held over the sample before
    A = np.block([[Ad, np.zeros((4, 2))], [np.zeros((2, 6))]])
    B = np.vstack([np.hstack([Bd, np.zeros((4, 4))]), np.hstack([np.eye(2), np.zeros((2, 4))])])
    truth = np.zeros((4, 6))
    truth[0, 0] = truth[1, 2] = truth[2, 3] = truth[3, 1] = 1.0  # alpha, v, theta_dot, alpha_dot
    enc = np.hstack([Cm[2:4], np.zeros((2, 2))])  # the encoders' rates without their noise
    C = np.vstack([np.hstack([Cm, Dm]), truth, enc])
    D = np.vstack([np.hstack([np.zeros((4, 2)), np.eye(4)]), np.zeros((6, 6))])
    return ct.ss(A, B, C, D, ts, inputs=["w_L", "w_R", *_NOISE],
                 outputs=[*_Y, "true_alpha", "true_v", "true_theta_dot", "true_alpha_dot", "true_enc_L",
                          "true_enc_R"], name="plant")


def _estimator(setup: InputLoopSetup) -> ct.StateSpace:
    ts = setup.sample_time_s
    p = setup.params
    # what the controller reads (the contract's state names) and the encoders' rates (for a driver)
    outs = ["alpha", "v", "theta_dot", "alpha_dot", "enc_L", "enc_R"]
    if setup.estimator == "none":
        return ct.ss(np.zeros((0, 0)), np.zeros((0, 6)), np.zeros((6, 0)), np.eye(6), ts,
                     inputs=["true_alpha", "true_v", "true_theta_dot", "true_alpha_dot", "true_enc_L", "true_enc_R"],
                     outputs=outs, name="estimator")
    if setup.estimator == "complementary":
        es = setup.estimator_settings
        a = es.pitch_time_constant_s / (es.pitch_time_constant_s + ts)
        tau_a = es.acceleration_filter_s
        beta = ts / (tau_a + ts) if tau_a > 0 else 0.0
        r, g = p.r, p.g
        # v_hat = r (y_gyro + (y_L + y_R)/2), w_hat = r (y_R - y_L)/d: rows over y
        v_row = r * np.array([1.0, 0.0, 0.5, 0.5])
        w_row = (r / p.d) * np.array([0.0, 0.0, -1.0, 1.0])
        # states s = (alpha_{k-1}, v_lp_{k-1}); dv = (1 - beta)(v_hat - v_lp_{k-1}) / tau_a
        kdv = (1.0 - beta) / tau_a if tau_a > 0 else 0.0
        # alpha_k = a (alpha_{k-1} + T_s gyro) + (1 - a) (-(a_x - dv) / g)
        alpha_s = np.array([a, (1.0 - a) * kdv * (-1.0) / g])
        alpha_y = a * ts * np.array([1.0, 0.0, 0.0, 0.0]) - (1.0 - a) / g * (np.array([0.0, 1.0, 0.0, 0.0])
                                                                              - kdv * v_row)
        vlp_s = np.array([0.0, 1.0 - beta])
        vlp_y = beta * v_row
        A = np.vstack([alpha_s, vlp_s])
        B = np.vstack([alpha_y, vlp_y])
        C = np.vstack([alpha_s, np.zeros((5, 2))])
        D = np.vstack([alpha_y, v_row, w_row, [1.0, 0.0, 0.0, 0.0], [0.0, 0.0, 1.0, 0.0], [0.0, 0.0, 0.0, 1.0]])
        return ct.ss(A, B, C, D, ts, inputs=list(_Y), outputs=outs, name="estimator")
    kf = setup.kalman
    assert kf is not None
    Ak, Bk, Ck, Dk, Lk = (np.array(m, dtype=float) for m in (kf.A, kf.B, kf.C, kf.D, kf.L))
    if abs(kf.sample_time_s - ts) > 1e-12:
        raise ValueError(f"the Kalman filter was designed at {kf.sample_time_s:g} s, the loop runs at {ts:g} s")
    n = Ak.shape[0]
    if tuple(kf.outputs) != KALMAN_OUTPUTS:
        raise ValueError(f"the Kalman filter measures {kf.outputs}, not {KALMAN_OUTPUTS}")
    # states: the prediction x_{k|k-1} (n), the commands applied over the sample before (2)
    # x_{k|k} = (I - L C) xp - L D a_prev + L y ; outputs rows of x_{k|k}
    M = np.eye(n) - Lk @ Ck
    post_s = np.hstack([M, -Lk @ Dk])  # x_{k|k} over the states
    post_y = Lk  # over y
    rows = [kf.states.index(s) for s in ("alpha", "v", "theta_dot", "alpha_dot")]
    A = np.vstack([np.hstack([Ak @ post_s[:, :n], Ak @ post_s[:, n:]]), np.zeros((2, n + 2))])
    B = np.vstack([np.hstack([Ak @ post_y, Bk]), np.hstack([np.zeros((2, 4)), np.eye(2)])])
    C = np.vstack([post_s[rows], np.zeros((2, n + 2))])
    D = np.vstack([np.hstack([post_y[rows], np.zeros((4, 2))]),
                   np.hstack([np.eye(4)[2:4], np.zeros((2, 2))])])
    return ct.ss(A, B, C, D, ts, inputs=[*_Y, "a_L", "a_R"], outputs=outs, name="estimator")


def _controller(setup: InputLoopSetup) -> list[ct.StateSpace]:
    """The controller (the cascade or the LQR) and its zero set points."""
    ts = setup.sample_time_s
    ctrl = cascade_controller(setup.gains, ts) if setup.lqr is None else lqr_controller(setup.lqr)
    zero = ct.ss(np.zeros((0, 0)), np.zeros((0, 0)), np.zeros((2, 0)), np.zeros((2, 0)), ts,
                 inputs=[], outputs=["v_sp", "theta_dot_sp"], name="set_points")
    return [ctrl, zero]


def _driver(setup: InputLoopSetup) -> ct.StateSpace:
    ts = setup.sample_time_s
    m = setup.motor
    if setup.lqr is not None:  # the LQR commands the plant's own inputs
        names = list(LQR_INPUTS[setup.lqr.inputs])
        return ct.ss(np.zeros((0, 0)), np.zeros((0, 2)), np.zeros((2, 0)), np.eye(2), ts,
                     inputs=names, outputs=["c_L", "c_R"], name="driver")
    if m is None or setup.at_torque:
        D = np.hstack([np.eye(2), np.zeros((2, 2))])
    else:
        gain = m.n_g * m.K_t / m.R_a
        emf = m.K_b * m.n_g
        D = np.hstack([np.eye(2) / gain, emf * np.eye(2)])
    return ct.ss(np.zeros((0, 0)), np.zeros((0, 4)), np.zeros((2, 0)), D, ts,
                 inputs=["tau_L", "tau_R", "enc_L", "enc_R"], outputs=["c_L", "c_R"], name="driver")


def _delay(setup: InputLoopSetup) -> ct.StateSpace:
    ts, d = setup.sample_time_s, setup.delay_samples
    if d == 0:
        return ct.ss(np.zeros((0, 0)), np.zeros((0, 2)), np.zeros((2, 0)), np.eye(2), ts,
                     inputs=["c_L", "c_R"], outputs=["a_L", "a_R"], name="delay")
    n = 2 * d  # a shift register per wheel: stage 1 holds the newest command
    A = np.zeros((n, n))
    for i in range(1, d):
        A[2 * i:2 * i + 2, 2 * i - 2:2 * i] = np.eye(2)
    B = np.zeros((n, 2))
    B[0:2] = np.eye(2)
    C = np.zeros((2, n))
    C[:, n - 2:n] = np.eye(2)
    return ct.ss(A, B, C, np.zeros((2, 2)), ts, inputs=["c_L", "c_R"], outputs=["a_L", "a_R"], name="delay")


def input_loop(setup: InputLoopSetup, broken: str | None) -> ct.StateSpace:
    """The loop model (module docstring). ``broken = "balance"`` or ``"yaw"``: the open loop
    from an input ``w`` injected in that channel at the plant input to the controller's
    command in it (``G``; the loop transfer is ``-G``), the other channel closed. ``None``:
    the closed loop, inputs the four sensor noises, outputs the commands ``a_L, a_R`` and
    their sum and difference ``a_u, a_phi``."""
    ts = setup.sample_time_s
    blocks = [_plant(setup), _estimator(setup), *_controller(setup), _driver(setup), _delay(setup)]
    to_plant = ct.ss(np.zeros((0, 0)), np.zeros((0, 2)), np.zeros((2, 0)), np.array([[0.5, -0.5], [0.5, 0.5]]), ts,
                     inputs=["w_u", "w_phi"], outputs=["w_L", "w_R"], name="to_plant")
    from_ctrl = ct.ss(np.zeros((0, 0)), np.zeros((0, 2)), np.zeros((2, 0)), np.array([[1.0, 1.0], [-1.0, 1.0]]), ts,
                      inputs=["a_L", "a_R"], outputs=["a_u", "a_phi"], name="from_controller")
    blocks += [to_plant, from_ctrl]
    if broken is None:
        close = ct.ss(np.zeros((0, 0)), np.zeros((0, 2)), np.zeros((2, 0)), np.eye(2), ts,
                      inputs=["a_u", "a_phi"], outputs=["w_u", "w_phi"], name="closed")
        blocks.append(close)
        return ct.interconnect(blocks, inplist=list(_NOISE), outlist=["a_L", "a_R", "a_u", "a_phi"],
                               check_unused=False, name="closed_loop")
    if broken not in CHANNELS:
        raise ValueError(f"broken = {broken!r}; valid: {', '.join(CHANNELS)} or None")
    other, other_w = ("a_phi", "w_phi") if broken == "balance" else ("a_u", "w_u")
    close = ct.ss(np.zeros((0, 0)), np.zeros((0, 1)), np.zeros((1, 0)), np.eye(1), ts,
                  inputs=[other], outputs=[other_w], name="closed_other")
    blocks.append(close)
    w_in, a_out = ("w_u", "a_u") if broken == "balance" else ("w_phi", "a_phi")
    noise_off = ct.ss(np.zeros((0, 0)), np.zeros((0, 0)), np.zeros((4, 0)), np.zeros((4, 0)), ts,
                      inputs=[], outputs=list(_NOISE), name="no_noise")
    blocks.append(noise_off)
    return ct.interconnect(blocks, inplist=[w_in], outlist=[a_out], check_unused=False, name=f"open_{broken}")


def _margins(G: ct.StateSpace, points: int = 20000) -> ChannelMargins:
    """Margins of ``L = -G`` from its frequency response on the unit circle
    (``control.frequency_response`` on a log grid from 1e-3 rad/s to the Nyquist frequency,
    crossings refined by linear interpolation between grid points). ``control.stability_margins``
    is not used: on these discrete loops (an unstable plant, integrators at z = 1) its
    polynomial method falls back to a coarse grid and reports crossovers near Nyquist."""
    ts = float(G.dt)
    w = np.logspace(-3.0, math.log10(math.pi / ts), points)
    resp = ct.frequency_response(-G, w)
    L = np.asarray(resp.complex, dtype=complex).reshape(-1)
    mag = np.abs(L)
    ups: list[float] = []
    downs: list[float] = []
    im = L.imag
    for i in np.nonzero((im[:-1] * im[1:] < 0) | (im[:-1] == 0))[0]:
        f = im[i] / (im[i] - im[i + 1]) if im[i] != im[i + 1] else 0.0
        re = L[i].real + f * (L[i + 1].real - L[i].real)
        if re < 0:  # a crossing of the negative real axis: the gain may change by 1/|L| there
            k = 1.0 / abs(re)
            (ups if k > 1.0 else downs).append(k)
    pm, wc = math.inf, math.nan
    for i in np.nonzero((mag[:-1] - 1.0) * (mag[1:] - 1.0) < 0)[0]:
        f = (1.0 - mag[i]) / (mag[i + 1] - mag[i])
        Lc = L[i] + f * (L[i + 1] - L[i])
        margin = float(np.degrees(np.angle(-Lc)))  # the angle from -1 to L at |L| = 1
        margin = abs(margin)
        if margin < pm:
            pm, wc = margin, float(w[i] + f * (w[i + 1] - w[i]))
    ms = float(1.0 / np.min(np.abs(1.0 + L)))
    return ChannelMargins(min(ups) if ups else math.inf, max(downs) if downs else None, pm, wc, ms)


def analyse_input_loop(setup: InputLoopSetup) -> InputLoopResult:
    """Margins in both channels, the closed loop's spectral radius and the command noise
    (module docstring)."""
    margins = {ch: _margins(input_loop(setup, ch)) for ch in CHANNELS}
    closed = input_loop(setup, None)
    A = np.asarray(closed.A, dtype=float)
    radius = float(np.max(np.abs(np.linalg.eigvals(A)))) if A.size else 0.0
    R = measurement_noise(setup.sensors, setup.sample_time_s)
    B, C, D = (np.asarray(m, dtype=float) for m in (closed.B, closed.C, closed.D))
    noise: dict[str, dict[str, float]] = {}
    if setup.estimator == "none" or radius >= 1.0:
        stds = dict.fromkeys(("balance", "yaw", "wheel"), 0.0 if setup.estimator == "none" else math.nan)
        noise = {name: dict(stds) for name in (*KALMAN_OUTPUTS, "all")}
    else:
        for i, name in enumerate((*KALMAN_OUTPUTS, "all")):
            Ri = R if name == "all" else np.diag(np.where(np.arange(4) == i, np.diag(R), 0.0))
            X = solve_discrete_lyapunov(A, B @ Ri @ B.T, method="direct") if A.size else np.zeros((0, 0))
            cov = C @ X @ C.T + D @ Ri @ D.T
            sd = np.sqrt(np.maximum(np.diag(cov), 0.0))
            noise[name] = {"balance": float(sd[2]), "yaw": float(sd[3]), "wheel": float(max(sd[0], sd[1]))}
    return InputLoopResult(setup, margins, radius, noise,
                           "V" if setup.motor is not None and not setup.at_torque else "N m")

r"""Closed-loop simulation engine: sampled controller, zero-order hold, fixed-step RK4.

The plant is the generated nonlinear model, reached only through :mod:`twddr_gen.model`
(no equation of motion is written here). One control interval :math:`[t_k, t_{k+1})`,
:math:`t_k = k T_s`:

1. read the state :math:`z_k` (``x, y, theta, alpha, v, theta_dot, alpha_dot``);
2. the planner (if any) gives :math:`v_{sp}, \dot\theta_{sp}` from the pose and the
   target at :math:`t_k`; the cascade gives :math:`\tau_L, \tau_R`;
3. the inputs :math:`(\tau_L, \tau_R, F_d, \tau_d)` are held over the interval
   (zero-order hold); the disturbances are sampled at the interval's midpoint
   :math:`t_k + T_s/2`, so a pulse edge on the sample grid is never ambiguous;
4. :math:`z_{k+1}` = ``n_sub`` RK4 steps of :math:`h = T_s / n_{sub}`,
   :math:`n_{sub} = \lceil T_s / h_{max}\rceil`.

Fast path: step 4 is one call into the compiled C ``twddr_rk4_step`` per control
interval, reading and writing the state log in place (pre-allocated ctypes buffers, no
NumPy on scalars in the loop). Fallback: :func:`twddr_gen.model.rk4_step` with
``use_c=False`` (the same RK4 over the generated pure-Python right-hand side). Both run
the same loop body; ``tests/test_sim_engine.py`` shows they agree to 1e-9.

The planner runs through :meth:`~twddr_gen.controllers.planner.Planner.step`, its computation on
plain floats (no NumPy on scalars in the loop).

A motor-driven robot (``motor=``, a robot file's ``[motor]`` table): the plant is the
generated motor-driven model (inputs ``V_L, V_R, F_d, tau_d``, ``twddr_motor_rk4_step``).
Each sample the wheels' rates relative to the body (the encoders' reading; the generated
inverse kinematics of the measured state) give the torques the supply allows
(:meth:`~twddr_gen.controllers.motor_driver.MotorDriver.torque_bounds`), the cascade applies
them as its torque limit (balance first, anti-windup), and the driver inverts the motor law
into the voltages held over the interval (one call,
:meth:`~twddr_gen.controllers.motor_driver.MotorDriver.command`, the same on the contact
plant). ``inputs`` then logs the commanded wheel torques
(the motor's at the sample instant; the back-EMF changes them within the interval), and
``extras["voltages"]`` and ``extras["currents"]`` the voltages and the currents at each
sample; ground forces and loads come from the motor-driven model.

A run ends early, without raising, when the robot falls (:math:`|\alpha| > \pi/2`) or
the state stops being finite; :attr:`Trajectory.message` says when ("fell at t =
3.41 s").

Ground forces: after the run the generated constraint forces (traction per wheel,
total lateral) and the derived normal loads (``derive/loads.py``) are evaluated at every
sample from the logged state and held input. A wheel **lifts** where its load is below
zero and **slips** where the horizontal force it needs exceeds mu times its load
(:func:`wheel_slip_ratio`).
"""

from __future__ import annotations

import ctypes
import gc
import math
import time
from contextvars import ContextVar
from dataclasses import dataclass, field
from typing import Any, Callable, Sequence, cast

import numpy as np
from numpy.typing import NDArray

from .. import model
from ..config.sensors import EstimatorSettings, SensorSettings
from ..controllers.cascade import Cascade
from ..controllers.delay import CommandDelay
from ..controllers.estimators import KalmanGain
from ..controllers.lqr import LQR
from ..controllers.motor_driver import MotorDriver
from ..controllers.planner import Planner, Target
from ..params import DEFAULT, Motor, Params
from . import cloop
from .sensors import SensedLoop

__all__ = [
    "STATE_INDEX",
    "INPUT_INDEX",
    "state_vector",
    "WheelLoads",
    "derived_wheel_loads",
    "static_wheel_loads",
    "wheel_slip_ratio",
    "Trajectory",
    "end_message",
    "simulate",
    "simulate_batch",
    "substeps",
    "at_supply",
]

HALF_PI = 0.5 * math.pi

#: Column of each state in ``Trajectory.states`` (the names of :data:`twddr_gen.model.STATES`).
STATE_INDEX: dict[str, int] = {name: i for i, name in enumerate(model.STATES)}
#: Column of each input in ``Trajectory.inputs`` (the names of :data:`twddr_gen.model.INPUTS`).
INPUT_INDEX: dict[str, int] = {name: i for i, name in enumerate(model.INPUTS)}
_NX = len(model.STATES)
_NU = len(model.INPUTS)
# columns the loop and the post-processing read (names, never bare numbers)
_X, _Y, _THETA, _ALPHA, _V, _THETA_DOT, _ALPHA_DOT = (
    STATE_INDEX[k] for k in ("x", "y", "theta", "alpha", "v", "theta_dot", "alpha_dot"))
_TAU_L, _TAU_R, _F_D, _TAU_D = (INPUT_INDEX[k] for k in ("tau_L", "tau_R", "F_d", "tau_d"))


def state_vector(**values: float) -> list[float]:
    """A state (7 floats, the order of :data:`twddr_gen.model.STATES`) from named values; the rest 0.

    >>> state_vector(alpha=0.01)
    [0.0, 0.0, 0.0, 0.01, 0.0, 0.0, 0.0]

    Raises
    ------
    KeyError
        A name that is not a state; the message lists the states.
    """
    unknown = sorted(set(values) - set(STATE_INDEX))
    if unknown:
        raise KeyError(f"unknown state(s) {', '.join(unknown)}; the states are {', '.join(model.STATES)}")
    return [float(values.get(name, 0.0)) for name in model.STATES]

#: ``wheel_loads(states (n,7), inputs (n,4), params) -> (n, 2)`` normal loads [N].
WheelLoads = Callable[[NDArray[np.float64], NDArray[np.float64], Params], NDArray[np.float64]]


def static_wheel_loads(
    states: NDArray[np.float64], inputs: NDArray[np.float64], params: Params
) -> NDArray[np.float64]:
    r"""STATIC normal load on each wheel [N]: :math:`N_L = N_R = (m/2 + M)\,g`, shape (n, 2).

    The load at upright rest, the same at every sample: it ignores the load transfer in
    turns and under acceleration. For comparison only (``wheel_loads=static_wheel_loads``);
    the default is :func:`derived_wheel_loads`. Metrics built on it say "static".
    """
    n = np.asarray(states).shape[0]
    w = (0.5 * params.m + params.M) * params.g
    return np.full((n, 2), w)


def derived_wheel_loads(
    states: NDArray[np.float64], inputs: NDArray[np.float64], params: Params
) -> NDArray[np.float64]:
    """Normal load on each wheel [N] from the derived model (``model.wheel_loads``), shape (n, 2).

    Includes the load transfer in turns (centripetal and gyroscopic roll moments) and
    under pitch motion; a value below zero means the wheel would lift.
    """
    return np.asarray(model.wheel_loads(states, inputs, params), dtype=float).reshape(-1, 2)


def wheel_slip_ratio(forces: NDArray[np.float64], loads: NDArray[np.float64], mu: float) -> NDArray[np.float64]:
    r"""Horizontal force each wheel needs over what friction can give, shape (n, 2).

    .. math:: \frac{\sqrt{F_{t,i}^2 + F_{l,i}^2}}{\mu N_i}, \qquad
              F_{l,i} = F_{lat} \frac{N_i}{N_L + N_R},

    with the traction :math:`F_{t,i}` of each wheel and the total lateral force
    :math:`F_{lat}` shared in proportion to the loads (the rigid model leaves the split
    undetermined; this is the split that loads both wheels equally close to sliding).
    A wheel with no load (:math:`N_i \le 0`) gets ``inf`` if it needs any force.
    """
    forces = np.asarray(forces, dtype=float)
    loads = np.asarray(loads, dtype=float)
    total = loads.sum(axis=1, keepdims=True)
    with np.errstate(divide="ignore", invalid="ignore"):
        share = np.where(total > 0, np.clip(loads, 0.0, None) / total, 0.5)
        horizontal = np.hypot(forces[:, :2], forces[:, 2:3] * share)
        ratio = np.where(loads > 0, horizontal / (mu * np.where(loads > 0, loads, 1.0)),
                         np.where(horizontal > 0, np.inf, 0.0))
    return ratio


def at_supply(voltages: NDArray[np.float64], motor: Motor) -> NDArray[np.bool_]:
    """Samples where a motor's voltage is at the supply ``V_max`` (to 1e-9 of it), shape (n,).

    ``voltages`` (n, 2) as logged in ``extras["voltages"]``; the saturation flag of a
    motor-driven run on any plant.
    """
    return np.asarray((np.abs(voltages) >= motor.V_max * (1.0 - 1e-9)).any(axis=1), dtype=np.bool_)


def substeps(sample_time_s: float, max_step_s: float) -> int:
    """Number of RK4 steps per control interval: ``ceil(T_s / h_max)`` (at least 1)."""
    return max(1, int(math.ceil(sample_time_s / max_step_s - 1e-9)))


# ---------------------------------------------------------------------- trajectory
@dataclass
class Trajectory:
    """What one closed-loop run recorded. Arrays of samples ``k = 0 .. n-1`` are at
    ``t[k]`` (inputs held until ``t[k+1]``); ``states`` has one more row, the end state.

    Read the state and input columns by name, never by index: ``traj["alpha"]``,
    ``traj.state("v")``, ``traj.input("F_d")`` (names of :data:`twddr_gen.model.STATES`
    and :data:`twddr_gen.model.INPUTS`; :data:`STATE_INDEX`, :data:`INPUT_INDEX` give the
    columns for a 2-D selection).

    Attributes
    ----------
    t : ndarray (n+1,)
        Sample times [s].
    states : ndarray (n+1, 7)
        ``x, y, theta, alpha, v, theta_dot, alpha_dot`` [m, m, rad, rad, m/s, rad/s, rad/s].
    inputs : ndarray (n, 4)
        ``tau_L, tau_R, F_d, tau_d`` held over each interval [N m, N m, N, N m] (driven
        through motors: the commanded wheel torques; the voltages are in ``extras``).
    v_sp, theta_dot_sp, theta_des : ndarray (n,)
        Set points [m/s, rad/s] (the constants ``v_ref``, ``theta_dot_ref`` without a
        planner) and the wound-up desired yaw [rad] (NaN without a planner).
    alpha_ref, u, phi : ndarray (n,)
        Pitch set point [rad], applied ``tau_L + tau_R`` and ``tau_R - tau_L`` [N m].
    saturated : ndarray (n,) of bool
        A wheel torque was clipped by the motor limit (or, driven through motors, a motor
        voltage reached ``V_max``).
    target : ndarray (n, 2) or None
        Target position at each sample [m].
    ground_forces : ndarray (n, 3)
        Generated constraint forces ``traction_L, traction_R, lateral`` [N].
    wheel_loads : ndarray (n, 2)
        Normal load per wheel [N] (derived, :func:`derived_wheel_loads`, unless another
        ``wheel_loads`` was passed).
    wheel_loads_kind : str
        ``"derived"``, ``"static"`` or the name of the function used.
    traction_over_load : ndarray (n, 2)
        Horizontal force needed over ``mu`` times the load, per wheel
        (:func:`wheel_slip_ratio`); above 1 the wheel would slip.
    slipped : ndarray (n,) of bool
        Some wheel needs more than ``mu`` times its load.
    lifted : ndarray (n,) of bool
        Some wheel's load is below zero (it would leave the ground).
    fell : bool
        The run ended because ``|alpha| > pi/2`` or a non-finite state.
    fall_time_s : float or None
    end_reason : str
        ``"completed"``, ``"fell"`` or ``"non-finite"``.
    message : str
        One line, e.g. ``"fell at t = 3.41 s (|alpha| > pi/2)"``.
    wall_s : float
        Wall time of the simulation (loop and ground forces; no plotting) [s].
    realtime_factor : float
        Simulated seconds per wall second.
    path : str
        ``"c-loop"`` (the whole loop in C, :mod:`.cloop`; ``"c-loop-float"``: its float
        controller build), ``"c"`` (the Python loop, compiled RK4) or ``"python"`` (the
        Python loop, pure-Python RK4: no compiler).
    """

    t: NDArray[np.float64]
    states: NDArray[np.float64]
    inputs: NDArray[np.float64]
    v_sp: NDArray[np.float64]
    theta_dot_sp: NDArray[np.float64]
    theta_des: NDArray[np.float64]
    alpha_ref: NDArray[np.float64]
    u: NDArray[np.float64]
    phi: NDArray[np.float64]
    saturated: NDArray[np.bool_]
    target: NDArray[np.float64] | None
    ground_forces: NDArray[np.float64]
    wheel_loads: NDArray[np.float64]
    wheel_loads_kind: str
    mu: float
    traction_over_load: NDArray[np.float64]
    slipped: NDArray[np.bool_]
    lifted: NDArray[np.bool_]
    fell: bool
    fall_time_s: float | None
    end_reason: str
    message: str
    wall_s: float
    realtime_factor: float
    path: str
    sample_time_s: float
    duration_s: float
    extras: dict[str, Any] = field(default_factory=dict)

    def state(self, name: str) -> NDArray[np.float64]:
        """One state's column by name (:data:`twddr_gen.model.STATES`), shape (n+1,).

        A view into ``states``. ``traj.state("alpha")`` is also ``traj["alpha"]``.

        Raises
        ------
        KeyError
            ``name`` is not a state; the message lists the states.
        """
        try:
            return self.states[:, STATE_INDEX[name]]
        except KeyError:
            raise KeyError(f"{name!r} is not a state; the states are {', '.join(model.STATES)}") from None

    def input(self, name: str) -> NDArray[np.float64]:
        """One input's column by name (:data:`twddr_gen.model.INPUTS`), shape (n,).

        A view into ``inputs``. ``traj.input("F_d")`` is also ``traj["F_d"]``.

        Raises
        ------
        KeyError
            ``name`` is not an input; the message lists the inputs.
        """
        try:
            return self.inputs[:, INPUT_INDEX[name]]
        except KeyError:
            raise KeyError(f"{name!r} is not an input; the inputs are {', '.join(model.INPUTS)}") from None

    def __getitem__(self, name: str) -> NDArray[np.float64]:
        """A state (shape (n+1,)) or an input (shape (n,)) by name: ``traj["alpha"]``, ``traj["tau_L"]``."""
        if name in INPUT_INDEX:
            return self.input(name)
        if name in STATE_INDEX:
            return self.state(name)
        raise KeyError(f"{name!r} is neither a state ({', '.join(model.STATES)}) nor an input "
                       f"({', '.join(model.INPUTS)})")

    @property
    def alpha(self) -> NDArray[np.float64]:
        """Pitch at each sample time [rad], shape (n+1,)."""
        return self.state("alpha")

    def pose(self, row: int) -> tuple[float, float, float]:
        """``(x, y, theta)`` of one row of ``states`` [m, m, rad] (``-1``: the last)."""
        z = self.states[row]
        return float(z[_X]), float(z[_Y]), float(z[_THETA])

    @property
    def upright_rows(self) -> int:
        """Rows of ``states`` up to the last one before the fall (all if it did not fall).

        The row that ends a fall has ``|alpha| > pi/2`` and may be far out (a step that
        left the region where the model means anything); metrics and plots stop before it.
        """
        return len(self.states) - 1 if self.end_reason == "fell" else len(self.states)

    @property
    def simulated_s(self) -> float:
        """Simulated time covered [s] (up to the fall if it fell)."""
        return float(self.t[-1])


# -------------------------------------------------------------------------- engine
def end_message(reason: str, t_end: float, duration_s: float, fall: str = "|alpha| > pi/2"
                ) -> tuple[float | None, str]:
    """``(fall_time_s, message)`` of a run that ended for ``reason`` (``"fell"``, ``"non-finite"`` or
    ``"completed"``) at ``t_end`` [s]; ``fall`` says what the fall was (the plants' own words)."""
    if reason == "fell":
        return t_end, f"fell at t = {_fmt_t(t_end)} s ({fall})"
    if reason == "non-finite":
        return t_end, f"state not finite after t = {_fmt_t(t_end)} s; run stopped"
    return None, f"upright for the whole {duration_s:g} s"


def _loads_kind(wheel_loads: Callable[..., Any]) -> str:
    """How a run's wheel loads were found, for the trajectory (``derived``, ``static`` or the function's name)."""
    kinds: dict[Callable[..., Any], str] = {static_wheel_loads: "static", derived_wheel_loads: "derived"}
    return kinds.get(wheel_loads) or str(getattr(wheel_loads, "__name__", "custom"))


def _fmt_t(t: float) -> str:
    """A time for messages: 3.41, or 0.002 when below 0.1 s."""
    return f"{t:.2f}" if t >= 0.1 else f"{t:.3g}"


def _view(buf: Any) -> NDArray[np.float64]:
    """A flat float64 view of a ctypes array of doubles (no copy: the C step writes into it)."""
    return np.frombuffer(memoryview(buf).cast("B"), dtype=np.float64)


def _sample(fn: Callable[..., Any] | None, times: NDArray[np.float64]) -> NDArray[np.float64]:
    """Evaluate a disturbance at an array of times; a scalar-only callable is looped."""
    if fn is None:
        return np.zeros_like(times)
    try:
        out = np.asarray(fn(times), dtype=float)
        if out.shape == times.shape:
            return out
    except (TypeError, ValueError):
        pass
    return np.array([float(fn(float(t))) for t in times])


def _target_positions(target: Target | Sequence[float] | None, times: NDArray[np.float64]) -> NDArray[np.float64] | None:
    if target is None:
        return None
    if not isinstance(target, Target):
        xy = np.asarray(target, dtype=float).reshape(2)
        return np.broadcast_to(xy, times.shape + (2,)).copy()
    try:  # vectorised where the target supports arrays of times
        pos = np.asarray(target.position(times), dtype=np.float64)  # type: ignore[arg-type]
        if pos.shape == times.shape + (2,):
            return pos
    except (TypeError, ValueError):
        pass
    return np.array([np.asarray(target.position(float(t)), dtype=np.float64) for t in times], dtype=np.float64)


def simulate(
    cascade: Cascade | LQR,
    duration_s: float,
    params: Params | None = None,
    *,
    planner: Planner | None = None,
    target: Target | Sequence[float] | None = None,
    v_ref: float = 0.0,
    theta_dot_ref: float = 0.0,
    force: Callable[..., Any] | None = None,
    torque: Callable[..., Any] | None = None,
    x0: Sequence[float] | None = None,
    max_step_s: float = 1e-3,
    mu: float = 1.0,
    use_c: bool | None = None,
    wheel_loads: WheelLoads = derived_wheel_loads,
    progress: Callable[[float, float], None] | None = None,
    progress_every_s: float = 5.0,
    motor: Motor | None = None,
    delay_samples: int = 0,
    sensors: SensorSettings | None = None,
    estimator: EstimatorSettings | None = None,
    sensor_seed: int = 0,
    kalman: KalmanGain | None = None,
    c_loop: bool | None = None,
    precision: str = "double",
) -> Trajectory:
    r"""Run the closed loop on the nonlinear generated model.

    Parameters
    ----------
    cascade : Cascade or LQR
        The controller (:class:`~twddr_gen.controllers.cascade.Cascade` or
        :class:`~twddr_gen.controllers.lqr.LQR`: one interface; it gets the pitch rate too,
        the exact state's or the gyro's); its ``sample_time_s`` is the control period
        :math:`T_s`. It is reset from the initial state.
    duration_s : float
        Length of the run [s]; ``ceil(duration_s / T_s)`` control intervals.
    params : Params, optional
        Robot parameters; Table 1 by default.
    planner : Planner, optional
        With ``target``: the set points come from the planner every sample. Without a
        planner the set points are the constants ``v_ref``, ``theta_dot_ref``.
    target : Target or (x, y), optional
        Target, evaluated at the sample times (vectorized when it accepts arrays).
    v_ref, theta_dot_ref : float
        Constant set points [m/s], [rad/s] when there is no planner.
    force, torque : callable, optional
        ``F_d(t)`` [N] and ``tau_d(t)`` [N m], e.g. :class:`~.disturbances.ImpulseTrain`.
    x0 : sequence of 7 floats, optional
        Initial state in the order of :data:`twddr_gen.model.STATES` (build it by name
        with :func:`state_vector`); upright rest at the origin by default.
    max_step_s : float
        Largest RK4 step [s] (see :func:`substeps`).
    mu : float
        Friction coefficient for the slip flag.
    use_c : bool or None
        ``None``: compiled C when available, else Python; ``True`` demands C
        (RuntimeError if absent); ``False`` forces the Python fallback.
    wheel_loads : callable
        Normal loads per wheel for the lift and slip checks; :func:`derived_wheel_loads`
        (the derived model) by default.
    progress : callable, optional
        ``progress(t_s, duration_s)`` called every ``progress_every_s`` simulated seconds.
    motor : Motor, optional
        Drive the wheels through these DC motors (module docstring): voltage-limited at
        ``V_max``, back-EMF, rotor inertia. None: the torque-driven model.
    delay_samples : int
        Computation delay: the command computed from the samples at ``t_k`` (torques, or
        a motor run's voltages) acts from ``t_{k + delay_samples}``; zeros before
        (:class:`twddr_gen.controllers.delay.CommandDelay`). 0: acts at once.
    sensors, estimator, sensor_seed : optional
        With an estimator other than ``"none"`` the cascade reads estimates from simulated
        sensors (:class:`.sensors.SensedLoop`; noise streams seeded from ``sensor_seed``),
        logged in ``extras``: ``alpha_hat``, ``v_hat``, ``theta_dot_hat``, ``imu``,
        ``encoder_counts``. Without: the exact states.
    c_loop : bool or None
        The whole loop in C (:mod:`.cloop`: one call runs the run), or the Python loop below
        (the reference). ``None`` (default): C where it was built and can run this run
        (:func:`.cloop.unsupported`: the cascade or the LQR, estimator ``none``, ``complementary`` or ``kalman``),
        unless ``use_c`` is False or the compiled model is missing; ``True`` demands it
        (RuntimeError where it cannot); ``False``: the Python loop (with the C RK4 step unless ``use_c`` is False). Where it
        was wanted and could not run, ``extras["c_loop_declined"]`` says why.
    precision : {"double", "float"}
        The C loop's controller build (``"float"``: the controller and estimator in
        single precision, as on a microcontroller without a double unit; the plant stays
        double). Only with the C loop.

    Returns
    -------
    Trajectory
        Never raises on a fall or a non-finite state: see ``fell`` and ``message``.

    Raises
    ------
    ValueError
        Non-positive duration, step or mu; a planner without target; bad ``x0``.
    """
    params = DEFAULT if params is None else params
    duration_s = float(duration_s)
    if not (math.isfinite(duration_s) and duration_s > 0.0):
        raise ValueError(f"duration_s = {duration_s!r} s must be positive and finite")
    if not (math.isfinite(max_step_s) and max_step_s > 0.0):
        raise ValueError(f"max_step_s = {max_step_s!r} s must be positive and finite")
    if not (math.isfinite(mu) and mu > 0.0):
        raise ValueError(f"mu = {mu!r} must be positive and finite")
    if planner is not None and target is None:
        raise ValueError("a planner needs a target; pass target=StationaryTarget(x, y) or similar")
    ts = cascade.sample_time_s
    n = max(1, int(math.ceil(duration_s / ts - 1e-9)))
    nsub = substeps(ts, max_step_s)
    h = ts / nsub
    z0 = [0.0] * _NX if x0 is None else [float(v) for v in x0]
    if len(z0) != _NX or not all(math.isfinite(v) for v in z0):
        raise ValueError(f"x0 = {z0!r} must be 7 finite states {', '.join(model.STATES)}")

    lib = model.c_library() if use_c is not False else None
    if use_c and lib is None:
        raise RuntimeError("the compiled C model is not available; reinstall with a C compiler (`make venv`)")

    t_samples: NDArray[np.float64] = np.arange(n, dtype=float) * ts
    t_mid = t_samples + 0.5 * ts
    f_d = _sample(force, t_mid)
    tau_d = _sample(torque, t_mid)
    target_xy = _target_positions(target, t_samples) if planner is not None else None
    if target_xy is None and target is not None:
        target_xy = _target_positions(target, t_samples)

    declined = None  # why the C loop, wanted, did not run (logged in extras)
    if c_loop is not False and use_c is not False and model.c_library() is not None:
        why = declined = cloop.unsupported(cascade, estimator, delay_samples, z0)
        if why is None and cloop.library(precision) is not None:
            return _c_loop_trajectory(
                cascade, n, nsub, h, params, z0, planner, target_xy, v_ref, theta_dot_ref, f_d, tau_d,
                motor, delay_samples, sensors, estimator, sensor_seed, wheel_loads, mu, progress,
                progress_every_s, precision, kalman)
        if c_loop:
            raise RuntimeError(f"the C loop cannot run this run: {why or 'it is not built'}; "
                               "pass c_loop=None for the Python loop where it cannot")

    # ---------------------------------------------------------------- buffers
    # One row per sample; the C step reads row k and writes row k + 1 in place.
    RowX = ctypes.c_double * _NX
    RowU = ctypes.c_double * _NU
    S = (RowX * (n + 1))()
    S[0][:] = z0  # type: ignore[assignment]  # ctypes takes floats for c_double
    U = (RowU * n)()
    inp = _view(U).reshape(n, _NU)
    inp[:, _F_D] = f_d
    inp[:, _TAU_D] = tau_d
    pv = model.param_vector(params).tolist()
    P = (ctypes.c_double * len(pv))(*pv)
    h_c = ctypes.c_double(h)
    nsub_c = ctypes.c_int(nsub)
    VSP = [float(v_ref)] * n  # constant set points unless a planner overwrites them
    WSP = [float(theta_dot_ref)] * n
    THD = [math.nan] * n
    AREF = [0.0] * n  # u, phi and saturation follow from the applied torques afterwards

    driver = None if motor is None else MotorDriver(motor.K_t, motor.K_b, motor.R_a, motor.n_g, motor.V_max)
    mvec = None if motor is None else model.motor_vector(motor).tolist()
    MV = None if mvec is None else (ctypes.c_double * len(mvec))(*mvec)
    TQ = [(0.0, 0.0)] * n  # the commanded wheel torques of a motor-driven run

    if lib is not None:
        # A fresh function object (model's prototype is untouched), called with ctypes
        # arrays and no argtypes, so no argument is converted on the way in (docs/benchmarks.md
        # gives the speed).
        rk4: Any = lib["twddr_rk4_step_k" if motor is None else "twddr_motor_rk4_step_k"]
        rk4.argtypes = None
        rk4.restype = None
        # the C loop's plant step exactly (twddr_rk4_step_k): the prepared constants K once per
        # run, the state's sines TRIG carried from step to step and refreshed from libm every
        # TRIG_REFRESH samples, no first-stage derivative (None)
        trig_fn: Any = lib["twddr_trig"]
        trig_fn.argtypes = None
        trig_fn.restype = None
        TRIG: Any = (ctypes.c_double * 4)()
        K: Any = (ctypes.c_double * int(lib["twddr_loop_constants_size"]()))()
        constants: Any = lib["twddr_constants" if motor is None else "twddr_motor_constants"]
        constants.argtypes = None
        constants.restype = None
        if motor is None:
            constants(P, K)
        else:
            constants(P, MV, K)
        path = "c"
    else:  # the same call, on the generated pure-Python code (no carried sines)
        def rk4_python(row: Any, u: Any, _k: Any, _h: Any, _ns: Any, nxt: Any, _trig: Any, _rate: Any) -> None:
            try:
                if motor is None:
                    nxt[:] = model.rk4_step(row[:], u[:], params, h, nsub, use_c=False).tolist()
                else:
                    nxt[:] = model.motor_rk4_step(row[:], u[:], params, motor, h, nsub, use_c=False).tolist()
            except (OverflowError, ValueError):
                # Python floats raise where C's give inf or NaN (x**2 beyond 1e308, sin(inf)): a
                # diverging state, which the loop then ends as the C step's would, "non-finite"
                nxt[:] = [math.nan] * _NX

        rk4 = rk4_python
        K = TRIG = trig_fn = None
        path = "python"
    refresh = model.generated_module().TRIG_REFRESH

    plan = planner
    if planner is not None:
        assert target_xy is not None, "a planner needs a target"
        planner.reset(z0[_THETA])
        TX = target_xy[:, 0].tolist()
        TY = target_xy[:, 1].tolist()

    cascade.reset(alpha=z0[_ALPHA], v=z0[_V], theta_dot=z0[_THETA_DOT])
    ctrl = cascade.update
    v_ref = float(v_ref)
    w_ref = float(theta_dot_ref)

    chunk = max(1, int(round(progress_every_s / ts)))
    end = n  # number of completed intervals
    reason = "completed"
    pstep: Any = plan.step if plan is not None else None
    # The loop allocates only small tuples; the cyclic garbage collector would walk the
    # whole heap (matplotlib's objects included) every few thousand of them for nothing.
    gc_was_enabled = gc.isenabled()
    gc.disable()
    t_wall0 = time.perf_counter()
    k0 = 0
    row = S[0]
    # the state and input columns as locals (names, at the cost of nothing in the loop)
    ix, iy, ith, ial, iv, iw, iad = _X, _Y, _THETA, _ALPHA, _V, _THETA_DOT, _ALPHA_DOT
    itl, itr = _TAU_L, _TAU_R
    wrates = model.generated_module().wheel_rates_scalar
    drive: Any = None if driver is None else driver.sampler(cascade)
    late = CommandDelay(delay_samples, 4) if delay_samples else None
    sensed = None
    if estimator is not None and estimator.kind != "none":
        sensed = SensedLoop(sensors or SensorSettings(), estimator, params, ts, n, sensor_seed, motor, kalman)
    read = None if sensed is None else sensed.read
    no_input = [0.0] * _NU
    try:
        while k0 < n and reason == "completed":
            k1 = min(n, k0 + chunk)
            for k in range(k0, k1):
                if trig_fn is not None and k % refresh == 0:
                    trig_fn(row, TRIG)
                if read is None:
                    al = row[ial]
                    v = row[iv]
                    w = row[iw]
                    ad = row[iad]
                else:
                    al, v, w, wl_enc, wr_enc = read(k, row, U[k - 1] if k else no_input)
                    ad = sensed.alpha_dot_hat[k]  # type: ignore[union-attr]  # the estimated pitch rate (LQR)
                    if k == 0:  # the controller starts from what it reads (no derivative kick)
                        cascade.reset(alpha=al, v=v, theta_dot=w)
                if plan is not None:
                    vsp, wsp = pstep(TX[k], TY[k], row[ix], row[iy], row[ith], v)
                    VSP[k] = vsp
                    WSP[k] = wsp
                    THD[k] = plan.theta_des
                else:
                    vsp = v_ref
                    wsp = w_ref
                u = U[k]
                nxt = S[k + 1]
                if driver is None:
                    tl, tr = ctrl(vsp, wsp, al, v, w, alpha_dot=ad)
                    if late is not None:
                        tl, tr, _, _ = late((tl, tr, 0.0, 0.0))
                    u[itl] = tl
                    u[itr] = tr
                    rk4(row, u, K, h_c, nsub_c, nxt, TRIG, None)
                else:
                    if read is None:
                        rl, rr = wrates((v, w), pv)
                        wl_enc, wr_enc = rl - ad, rr - ad
                    tl, tr, vl, vr = drive(ctrl, vsp, wsp, al, v, w, wl_enc, wr_enc, ad)
                    if late is not None:
                        tl, tr, vl, vr = late((tl, tr, vl, vr))
                    u[itl] = vl
                    u[itr] = vr
                    TQ[k] = (tl, tr)
                    rk4(row, u, K, h_c, nsub_c, nxt, TRIG, None)
                AREF[k] = cascade.alpha_ref
                row = nxt
                a = nxt[ial]
                if not (-HALF_PI <= a <= HALF_PI):
                    end = k + 1
                    reason = "fell" if math.isfinite(a) else "non-finite"
                    break
            if reason == "completed":
                block = _view(S)[_NX * k0:_NX * (k1 + 1)]
                if not np.isfinite(block).all():
                    end = k1
                    reason = "non-finite"
            k0 = k1
            if progress is not None and reason == "completed" and k0 < n:
                progress(k0 * ts, n * ts)
    finally:
        if gc_was_enabled:
            gc.enable()

    states_all = _view(S).reshape(n + 1, _NX)
    if reason == "non-finite":
        # the record ends at the last finite state
        finite = np.isfinite(states_all[: end + 1]).all(axis=1)
        end = int(np.argmin(finite)) - 1
    states = states_all[: end + 1].copy()
    inputs = _view(U).reshape(n, _NU)[:end].copy()
    extras: dict[str, Any] = {}
    if declined:
        extras["c_loop_declined"] = declined
    if sensed is not None:
        extras.update(sensed.logs(end))
    plant_inputs = inputs
    if motor is not None:
        plant_inputs = inputs.copy()  # V_L, V_R, F_d, tau_d
        inputs[:, [_TAU_L, _TAU_R]] = np.array(TQ[:end], dtype=float).reshape(end, 2)
        extras["voltages"] = plant_inputs[:, [_TAU_L, _TAU_R]].copy()
        extras["currents"] = (np.asarray(model.motor_outputs(states[:end], plant_inputs, params, motor),
                                         dtype=float).reshape(end, 4)[:, :2])

    if motor is None:
        loads = np.asarray(wheel_loads(states[:end], inputs, params), dtype=float).reshape(end, 2)
    elif wheel_loads is derived_wheel_loads:
        loads = np.asarray(model.motor_wheel_loads(states[:end], plant_inputs, params, motor),
                           dtype=float).reshape(end, 2)
    else:
        loads = np.asarray(wheel_loads(states[:end], inputs, params), dtype=float).reshape(end, 2)
    if end > 0 and motor is None:
        forces = np.asarray(model.constraint_forces(states[:end], inputs, params), dtype=float).reshape(end, 3)
    elif end > 0:
        forces = np.asarray(model.motor_constraint_forces(states[:end], plant_inputs, params, motor),
                            dtype=float).reshape(end, 3)
    else:
        forces = np.zeros((0, 3))
    ratio = wheel_slip_ratio(forces, loads, mu) if end > 0 else np.zeros((0, 2))
    slipped: NDArray[np.bool_] = np.asarray((ratio > 1.0).any(axis=1), dtype=np.bool_)  # (0,) when end = 0
    lifted: NDArray[np.bool_] = np.asarray((loads < 0.0).any(axis=1), dtype=np.bool_)
    lim = cascade.torque_limit_Nm
    if lim is None:
        saturated: NDArray[np.bool_] = np.zeros(end, dtype=np.bool_)
    else:  # the cascade clips to exactly +-lim
        saturated = np.asarray((np.abs(inputs[:, [_TAU_L, _TAU_R]]) >= lim).any(axis=1), dtype=np.bool_)
    if motor is not None:  # or the driver is at its supply voltage
        saturated = np.asarray(saturated | at_supply(extras["voltages"], motor), dtype=np.bool_)
    wall = time.perf_counter() - t_wall0

    t: NDArray[np.float64] = np.arange(end + 1, dtype=float) * ts
    fall_time, message = end_message(reason, float(t[end]), n * ts)
    sim_s = float(t[-1])
    kind = _loads_kind(wheel_loads)
    return Trajectory(
        t=t,
        states=states,
        inputs=inputs,
        v_sp=np.array(VSP[:end]),
        theta_dot_sp=np.array(WSP[:end]),
        theta_des=np.array(THD[:end]),
        alpha_ref=np.array(AREF[:end]),
        u=inputs[:, _TAU_L] + inputs[:, _TAU_R],
        phi=inputs[:, _TAU_R] - inputs[:, _TAU_L],
        saturated=saturated,
        target=None if target_xy is None else target_xy[:end].copy(),
        ground_forces=forces,
        wheel_loads=loads,
        wheel_loads_kind=kind,
        mu=float(mu),
        traction_over_load=ratio,
        slipped=slipped,
        lifted=lifted,
        fell=reason != "completed",
        fall_time_s=fall_time,
        end_reason=reason,
        message=message,
        wall_s=wall,
        realtime_factor=(sim_s / wall) if wall > 0 else math.inf,
        path=path,
        sample_time_s=ts,
        duration_s=n * ts,
        extras=extras,
    )


# ------------------------------------------------------------------- the C loop
def _c_loop_trajectory(
    cascade: Cascade | LQR, n: int, nsub: int, h: float, params: Params, z0: list[float], planner: Planner | None,
    target_xy: NDArray[np.float64] | None, v_ref: float, theta_dot_ref: float, f_d: NDArray[np.float64],
    tau_d: NDArray[np.float64], motor: Motor | None, delay_samples: int, sensors: SensorSettings | None,
    estimator: EstimatorSettings | None, sensor_seed: int, wheel_loads: WheelLoads, mu: float,
    progress: Callable[[float, float], None] | None, progress_every_s: float, precision: str,
    kalman: KalmanGain | None = None,
) -> Trajectory:
    """:func:`simulate`'s run in the C loop (:mod:`.cloop`), assembled into the Trajectory the Python
    loop would give; the ground forces, the derived loads, the slip ratios, the saturation, slip
    and lift flags and a motor run's currents come from the C side, at each sample as the loop
    runs (the forces and loads from the RK4 step's first stage, ``twddr_reactions_k``: the Python
    loop's post-processing quantities by another formula, equal to rounding; with another
    ``wheel_loads`` function, the loads, ratios and those two flags are NumPy's)."""
    ts = cascade.sample_time_s
    t_wall0 = time.perf_counter()
    derived = wheel_loads is derived_wheel_loads
    run = cloop.prepare(cascade, n, nsub, h, params, z0, planner=planner, target_xy=target_xy, v_ref=v_ref,
                        theta_dot_ref=theta_dot_ref, f_d=f_d, tau_d=tau_d, motor=motor,
                        delay_samples=delay_samples, sensors=sensors, estimator=estimator,
                        sensor_seed=sensor_seed, loads=derived, mu=mu, precision=precision, kalman=kalman)
    if progress is None:
        batch = _BATCH.get()
        if batch is not None:  # simulate_batch runs it with the others, then assembles it
            pending = _Pending(run, time.perf_counter() - t_wall0, (cascade, params, motor, wheel_loads, mu, ts, n,
                                                                     target_xy, precision))
            batch.append(pending)
            return cast(Trajectory, pending)
        cloop.execute([run])
    else:
        chunk = max(1, int(round(progress_every_s / ts)))
        k0 = 0
        while True:
            k0 = min(n, k0 + chunk)
            cloop.execute([run], k_stop=k0)
            if run.reason != cloop.RUNNING or k0 >= n:
                break
            progress(k0 * ts, n * ts)
    return _c_assemble(run, cascade, params, motor, wheel_loads, mu, ts, n, target_xy, precision,
                       t_wall0=t_wall0)


#: The runs :func:`simulate` defers while :func:`simulate_batch` collects them (context-local).
_BATCH: ContextVar[list["_Pending"] | None] = ContextVar("twddr_batch", default=None)


@dataclass
class _Pending:
    """A C-loop run prepared by :func:`simulate` inside :func:`simulate_batch`, not yet run."""

    run: cloop.LoopRun
    spent_s: float  #: wall time spent on it so far [s]
    rest: tuple[Any, ...]  #: the other arguments of _c_assemble

    def trajectory(self, share_s: float) -> Trajectory:
        """Its Trajectory once run; ``share_s``: its share of the batch call's wall time [s]."""
        return _c_assemble(self.run, *self.rest, spent_s=self.spent_s + share_s, t_wall0=time.perf_counter())


def simulate_batch(calls: Sequence[tuple[Sequence[Any], dict[str, Any]]],
                   spent_s: Sequence[float] | None = None) -> list[Trajectory]:
    """Several runs of :func:`simulate` (each ``(args, kwargs)``), the C-loop ones in one call.

    Each run is set up as :func:`simulate` sets it up; those the C loop runs (without a
    ``progress`` callback) go together into one ``twddr_loop_batch`` call
    (:func:`.cloop.execute`), the others run as they would alone. The trajectories are those
    of the runs one by one (``tests/test_cloop.py``); each run's ``wall_s`` is its own
    :func:`simulate` call (setup) and assembly plus its share of the batch call, in proportion
    to its control intervals, plus ``spent_s[i]`` (the caller's time on run ``i`` before).
    """
    pending: list[_Pending] = []
    results: list[Any] = []
    token = _BATCH.set(pending)
    try:
        for i, (args, kwargs) in enumerate(calls):
            t0 = time.perf_counter()
            r = simulate(*args, **kwargs)
            if isinstance(r, _Pending):
                r.spent_s = time.perf_counter() - t0 + (spent_s[i] if spent_s is not None else 0.0)
            results.append(r)
    finally:
        _BATCH.reset(token)
    t0 = time.perf_counter()
    cloop.execute([p.run for p in pending])
    batch_s = time.perf_counter() - t0
    steps = sum(max(1, p.run.end) for p in pending) or 1
    return [r.trajectory(batch_s * max(1, r.run.end) / steps) if isinstance(r, _Pending) else r for r in results]


def _c_assemble(run: cloop.LoopRun, cascade: Cascade | LQR, params: Params, motor: Motor | None, wheel_loads: WheelLoads,
                mu: float, ts: float, n: int, target_xy: NDArray[np.float64] | None, precision: str, *,
                t_wall0: float, spent_s: float = 0.0) -> Trajectory:
    """The :class:`Trajectory` of a finished C-loop run (the tail of :func:`simulate`); its wall
    time is ``spent_s`` plus the time since ``t_wall0``."""
    end = run.end
    reason = {cloop.RUNNING: "completed", cloop.FELL: "fell", cloop.NON_FINITE: "non-finite"}[run.reason]
    a = run.arrays
    states = a["states"][: end + 1]
    inputs = a["inputs"][:end]
    extras: dict[str, Any] = {}
    if run.sensed:
        extras.update(alpha_hat=a["alpha_hat"][:end], v_hat=a["v_hat"][:end],
                      theta_dot_hat=a["theta_dot_hat"][:end], imu=a["imu"][:end],
                      encoder_counts=a["counts"][:end], alpha_dot_hat=a["alpha_dot_hat"][:end])
    if motor is not None:
        plant_inputs = inputs
        inputs = inputs.copy()
        inputs[:, [_TAU_L, _TAU_R]] = a["torques"][:end]
        extras["voltages"] = plant_inputs[:, [_TAU_L, _TAU_R]].copy()
        extras["currents"] = a["currents"][:end]
    if "loads" in a:
        loads = a["loads"][:end]
    else:
        loads = np.asarray(wheel_loads(states[:end], inputs, params), dtype=float).reshape(end, 2)
    forces = a["forces"][:end]
    flags = a["flags"][:end]  # bit 0 saturated, bit 1 slipped, bit 2 lifted (the C side's, as below)
    saturated: NDArray[np.bool_] = (flags & 1).astype(np.bool_)
    if "ratio" in a:
        ratio = a["ratio"][:end]
        slipped: NDArray[np.bool_] = (flags & 2).astype(np.bool_)
        lifted: NDArray[np.bool_] = (flags & 4).astype(np.bool_)
    else:
        ratio = wheel_slip_ratio(forces, loads, mu) if end > 0 else np.zeros((0, 2))
        slipped = np.asarray((ratio > 1.0).any(axis=1), dtype=np.bool_)
        lifted = np.asarray((loads < 0.0).any(axis=1), dtype=np.bool_)
    # the times (the C loop's k * T_s), u and phi in the run's block (cloop._arena): no fresh pages
    t: NDArray[np.float64] = a["t"][: end + 1]
    u = np.add(inputs[:, _TAU_L], inputs[:, _TAU_R], out=a["u"][:end])
    phi = np.subtract(inputs[:, _TAU_R], inputs[:, _TAU_L], out=a["phi"][:end])
    wall = spent_s + time.perf_counter() - t_wall0
    fall_time, message = end_message(reason, float(t[end]), n * ts)
    sim_s = float(t[-1])
    kind = _loads_kind(wheel_loads)
    return Trajectory(
        t=t, states=states, inputs=inputs, v_sp=a["v_sp"][:end], theta_dot_sp=a["theta_dot_sp"][:end],
        theta_des=a["theta_des"][:end], alpha_ref=a["alpha_ref"][:end], u=u, phi=phi,
        saturated=saturated, target=None if target_xy is None else a["target"][:end],
        ground_forces=forces, wheel_loads=loads, wheel_loads_kind=kind, mu=float(mu),
        traction_over_load=ratio, slipped=slipped, lifted=lifted, fell=reason != "completed",
        fall_time_s=fall_time, end_reason=reason, message=message, wall_s=wall,
        realtime_factor=(sim_s / wall) if wall > 0 else math.inf,
        path="c-loop" if precision == "double" else "c-loop-float", sample_time_s=ts, duration_s=n * ts,
        extras=extras)

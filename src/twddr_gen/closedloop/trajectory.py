r"""What a closed-loop run records (:class:`Trajectory`), and the helpers both plants share.

The rolling plant (:mod:`.pyloop`, the Python loop, and :mod:`.cloop`, the same loop in C)
and the plant with contacts (:mod:`.contact`) fill the same :class:`Trajectory`; its columns
are named after :data:`twddr_gen.model.STATES` and :data:`twddr_gen.model.INPUTS`. Ground
forces: the generated constraint forces (traction per wheel, total lateral) and the derived
normal loads (``derive/loads.py``) at every sample. A wheel **lifts** where its load is
below zero and **slips** where the horizontal force it needs exceeds mu times its load
(:func:`wheel_slip_ratio`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any, Callable, Sequence

import numpy as np
from numpy.typing import NDArray

from .. import model
from ..controllers.planner import Target
from ..params import Motor, Params

__all__ = [
    "HALF_PI",
    "STATE_INDEX",
    "INPUT_INDEX",
    "state_vector",
    "WheelLoads",
    "derived_wheel_loads",
    "static_wheel_loads",
    "wheel_slip_ratio",
    "at_supply",
    "Trajectory",
    "end_message",
    "loads_kind",
    "sample_disturbance",
    "target_positions",
]

#: pi/2: the fall criterion ``|alpha| > pi/2``.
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


def end_message(reason: str, t_end: float, duration_s: float, fall: str = "|alpha| > pi/2"
                ) -> tuple[float | None, str]:
    """``(fall_time_s, message)`` of a run that ended for ``reason`` (``"fell"``, ``"non-finite"`` or
    ``"completed"``) at ``t_end`` [s]; ``fall`` says what the fall was (the plants' own words)."""
    if reason == "fell":
        return t_end, f"fell at t = {_fmt_t(t_end)} s ({fall})"
    if reason == "non-finite":
        return t_end, f"state not finite after t = {_fmt_t(t_end)} s; run stopped"
    return None, f"upright for the whole {duration_s:g} s"


def loads_kind(wheel_loads: Callable[..., Any]) -> str:
    """How a run's wheel loads were found, for the trajectory (``derived``, ``static`` or the function's name)."""
    kinds: dict[Callable[..., Any], str] = {static_wheel_loads: "static", derived_wheel_loads: "derived"}
    return kinds.get(wheel_loads) or str(getattr(wheel_loads, "__name__", "custom"))


def _fmt_t(t: float) -> str:
    """A time for messages: 3.41, or 0.002 when below 0.1 s."""
    return f"{t:.2f}" if t >= 0.1 else f"{t:.3g}"


def sample_disturbance(fn: Callable[..., Any] | None, times: NDArray[np.float64]) -> NDArray[np.float64]:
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


def target_positions(target: Target | Sequence[float] | None, times: NDArray[np.float64]) -> NDArray[np.float64] | None:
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

r"""Region of attraction of a profile's closed loop on the nonlinear model.

The experiment of ``python -m twddr_gen.robust roa`` (figure, files and command:
:mod:`twddr_gen.robust.roa_output`). Nothing here plots or writes files.

The closed loop is the cascade of paper Fig. 9 with a profile's gains and actuator limits
(:class:`~twddr_gen.config.settings.SimSettings`: torque limit, anti-windup, lean set-point
limit, slew limit), all three loops on, the velocity loop holding :math:`v_{ref} = 0` and
the yaw-rate loop :math:`\dot\theta_{ref} = 0`, no disturbance, no planner. Each grid
point is one run of :func:`~twddr_gen.closedloop.engine.simulate` (the compiled C fast path
when it is built) from an initial state that is at rest except for the two grid
coordinates:

* grid 1: initial lean :math:`\alpha_0` [rad] x initial lean rate
  :math:`\dot\alpha_0` [rad/s] (:math:`v_0 = 0`);
* grid 2: initial lean :math:`\alpha_0` x initial forward speed :math:`v_0` [m/s]
  (:math:`\dot\alpha_0 = 0`).

What "recovered" means (:class:`RecoveryCriteria`, :func:`recovered`)
---------------------------------------------------------------------
The run did not fall (:math:`|\alpha| \le \pi/2` and every state finite for the whole
``duration_s``, default 5 s), and from ``settle_s`` (default 3 s) to the end of the run
every sample has :math:`|\alpha| \le` ``alpha_band_rad`` (0.05 rad, 2.9 deg) and
:math:`|\dot\alpha| \le` ``alpha_dot_band_rad_s`` (0.1 rad/s): back near upright by
``settle_s`` and staying there. The speed need not have returned to 0 (the velocity
loop of a profile is slow by design, so a band on :math:`v` would measure the velocity
loop's settling, not whether the robot was caught). The lean band still sees the speed:
braking from :math:`v_0` takes a lean of about :math:`\dot v / g` for as long as the
braking lasts, so a start fast enough that the velocity loop is still braking (or
overshooting) after ``settle_s`` counts as upright but not recovered; a slew limit on the
speed set point (a profile's ``v_ref_rate_max_m_s2``) stretches that braking. A wheel that lifts or slips on the
way is not a failure of recovery, but the rolling model's verdict is void there; the
result records both (:attr:`RegionOfAttraction.lifted`, ``slipped``) beside
``recovered``.

Symmetry
--------
The robot is symmetric front-to-back about the axle and every PID is odd in its error
with symmetric limits (:mod:`twddr_gen.closedloop.impulse`, "Sign of the impulse"), so the run
from :math:`(-\alpha_0, -\dot\alpha_0, -v_0)` is the mirror image of the run from
:math:`(\alpha_0, \dot\alpha_0, v_0)`. The axes are symmetric about 0, so with
``symmetric=True`` (the default) each mirror pair is run once, which halves the cost;
``tests/test_roa.py`` checks that ``symmetric=False`` gives the same grids.

The saturation estimate (:func:`initial_pitch_command`, :func:`saturation_alpha0_rad`)
--------------------------------------------------------------------------------------
A boundary from the gains and the limits alone, without a simulation: the
proportional and derivative parts of the pitch command at the initial state,

.. math:: u_0 = s_\alpha \left[K_{P,\alpha} (\alpha_{ref,0} - \alpha_0)
          - K_{D,\alpha} \dot\alpha_0\right], \qquad
          \alpha_{ref,0} = s_v \operatorname{sat}_{\alpha_{ref,max}}(K_{P,v}\, e_{v,0}),

(:math:`s_\alpha` = ``PITCH_SIGN``, :math:`s_v` = ``VELOCITY_SIGN`` of
:mod:`twddr_gen.controllers.cascade`; integrators empty, derivative filter settled),
against what the two wheels can give, :math:`|u_0| \le 2\tau_{max}`. The first speed
error is :math:`e_{v,0} = -v_0` without a slew limit on the speed set point; with one
(``v_ref_rate_max_m_s2``) the cascade starts the set point at the measured :math:`v_0`
and moves it towards 0 by at most :math:`a_{max} T_s` per sample, so
:math:`e_{v,0} = -\operatorname{sat}_{a_{max} T_s}(v_0)`, nearly 0: such a profile's
initial command hardly depends on :math:`v_0`. At :math:`\dot\alpha_0 = 0` this is the
cascade's first command exactly (``tests/test_roa.py``). Inside that region
the loop starts linear, so the linear design's analysis applies from the first sample;
outside it the motors saturate at once. It is not a bound on the region of attraction
either way: a loop whose linearization is stable recovers from somewhat beyond it (the
saturated command still points the right way), and a loop whose sampled linearization
is unstable recovers from nowhere inside it. The linearized closed loop itself gives no
boundary (without saturation a stable linear loop attracts every state); python-control's
analysis lives in the peer layer :mod:`twddr_gen.linear`, which this layer does not
import. Without a torque limit there is no saturation estimate (``None``).
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from typing import Any, Callable

import numpy as np
from numpy.typing import NDArray

from ..config.settings import SimSettings
from ..controllers.cascade import PITCH_SIGN, VELOCITY_SIGN, ActuatorLimits, Cascade, LoopGains
from ..params import DEFAULT, Params
from .engine import RunSpec, Trajectory, simulate, state_vector

__all__ = [
    "DEFAULT_ALPHA_BAND_RAD",
    "DEFAULT_ALPHA_DOT_BAND_RAD_S",
    "DEFAULT_SETTLE_S",
    "DEFAULT_DURATION_S",
    "DEFAULT_GRID",
    "DEFAULT_ALPHA0_MAX_RAD",
    "DEFAULT_ALPHA_DOT0_MAX_RAD_S",
    "DEFAULT_V0_MAX_M_S",
    "RecoveryCriteria",
    "RunPoint",
    "RegionOfAttraction",
    "recovered",
    "run_point",
    "symmetric_axis",
    "check_grid",
    "initial_pitch_command",
    "saturation_alpha0_rad",
    "region_of_attraction",
]

DEFAULT_ALPHA_BAND_RAD: float = 0.05  #: |alpha| band from ``settle_s`` to the end [rad] (2.9 deg)
DEFAULT_ALPHA_DOT_BAND_RAD_S: float = 0.1  #: |alpha_dot| band from ``settle_s`` to the end [rad/s]
DEFAULT_SETTLE_S: float = 3.0  #: time by which the state must be back within the band [s]
DEFAULT_DURATION_S: float = 5.0  #: length of each run [s]
#: Points per axis (odd, so that each axis holds 0): 2 x 21 x 21 grid points, about
#: 440 distinct runs after the mirror symmetry and the shared column.
DEFAULT_GRID: int = 21
#: Half-width of the alpha_0 axis [rad]: the fall criterion is |alpha| > pi/2 = 1.571 rad.
DEFAULT_ALPHA0_MAX_RAD: float = 1.5
#: Half-width of the alpha_dot_0 axis [rad/s].
DEFAULT_ALPHA_DOT0_MAX_RAD_S: float = 8.0
#: Half-width of the v_0 axis [m/s]: the recommended profile's top speed is
#: tau_max r / c = 80 x 0.05 / 1 = 4 m/s.
DEFAULT_V0_MAX_M_S: float = 5.0


def _positive(name: str, value: float, unit: str) -> float:
    value = float(value)
    if not (math.isfinite(value) and value > 0.0):
        raise ValueError(f"{name} = {value!r} {unit} must be positive and finite")
    return value


@dataclass(frozen=True)
class RecoveryCriteria:
    """What "recovered" means (module docstring): no fall, and within the band from ``settle_s`` on.

    Parameters
    ----------
    alpha_band_rad : float
        Largest :math:`|\\alpha|` from ``settle_s`` to the end of the run [rad].
    alpha_dot_band_rad_s : float
        Largest :math:`|\\dot\\alpha|` from ``settle_s`` to the end [rad/s].
    settle_s : float
        Time by which the run must be back within the band [s].
    duration_s : float
        Length of each run [s], longer than ``settle_s``.

    Raises
    ------
    ValueError
        One line: a value not positive and finite, or ``duration_s <= settle_s``.
    """

    alpha_band_rad: float = DEFAULT_ALPHA_BAND_RAD
    alpha_dot_band_rad_s: float = DEFAULT_ALPHA_DOT_BAND_RAD_S
    settle_s: float = DEFAULT_SETTLE_S
    duration_s: float = DEFAULT_DURATION_S

    def __post_init__(self) -> None:
        _positive("alpha_band_rad", self.alpha_band_rad, "rad")
        _positive("alpha_dot_band_rad_s", self.alpha_dot_band_rad_s, "rad/s")
        _positive("settle_s", self.settle_s, "s")
        _positive("duration_s", self.duration_s, "s")
        if not self.duration_s > self.settle_s:
            raise ValueError(f"duration_s = {self.duration_s:g} s must be longer than settle_s = "
                             f"{self.settle_s:g} s (the band must hold until the end of the run)")

    @property
    def text(self) -> str:
        """One line for reports."""
        return (f"upright (|alpha| <= pi/2) for the whole {self.duration_s:g} s and |alpha| <= "
                f"{self.alpha_band_rad:g} rad, |alpha_dot| <= {self.alpha_dot_band_rad_s:g} rad/s "
                f"from {self.settle_s:g} s to the end")

    def as_dict(self) -> dict[str, Any]:
        """JSON-ready: the four settings and :attr:`text`."""
        return {"alpha_band_rad": self.alpha_band_rad, "alpha_dot_band_rad_s": self.alpha_dot_band_rad_s,
                "settle_s": self.settle_s, "duration_s": self.duration_s, "text": self.text}


def recovered(traj: Trajectory, criteria: RecoveryCriteria) -> bool:
    """Whether a run recovered under ``criteria`` (module docstring).

    Parameters
    ----------
    traj : Trajectory
        A run of ``criteria.duration_s``.
    criteria : RecoveryCriteria

    Returns
    -------
    bool
        False for a fall or a non-finite state, or any sample at or after
        ``criteria.settle_s`` outside the band.
    """
    if traj.fell or traj.end_reason != "completed":
        return False
    late = traj.t >= criteria.settle_s - 1e-9 * max(1.0, criteria.settle_s)
    alpha = np.abs(traj["alpha"][late])
    alpha_dot = np.abs(traj["alpha_dot"][late])
    return bool(len(alpha) > 0 and (alpha <= criteria.alpha_band_rad).all()
                and (alpha_dot <= criteria.alpha_dot_band_rad_s).all())


@dataclass(frozen=True)
class RunPoint:
    r"""The outcome of one grid point's run (a few flags instead of the whole record).

    Attributes
    ----------
    recovered : bool
        :func:`recovered`.
    fell : bool
        The run ended early: :math:`|\alpha| > \pi/2` or a non-finite state. A run that
        neither fell nor recovered was upright but not back within the band in time.
    lifted, slipped : bool
        Some wheel's derived load went below zero / some wheel needed more than mu times
        its load at some sample before the end or the fall.
    """

    recovered: bool
    fell: bool
    lifted: bool
    slipped: bool


def run_point(settings: SimSettings, params: Params | None, alpha0_rad: float, alpha_dot0_rad_s: float = 0.0,
              v0_m_s: float = 0.0, criteria: RecoveryCriteria | None = None,
              use_c: bool | None = None) -> tuple[RunPoint, str]:
    r"""One grid point: the closed loop from :math:`(\alpha_0, \dot\alpha_0, v_0)`, at rest otherwise.

    Parameters
    ----------
    settings : SimSettings
        Gains, actuator limits, sample time, RK4 step and mu.
    params : Params or None
        Robot parameters (Table 1 for None).
    alpha0_rad, alpha_dot0_rad_s, v0_m_s : float
        Initial lean [rad], lean rate [rad/s], forward speed [m/s].
    criteria : RecoveryCriteria, optional
        The run lasts ``criteria.duration_s`` and is judged by :func:`recovered`.
    use_c : bool or None
        As :func:`~twddr_gen.closedloop.engine.simulate`.

    Returns
    -------
    (RunPoint, str)
        The outcome and the path the run took (``"c-loop"``, ``"c"`` or ``"python"``: :attr:`~twddr_gen.closedloop.engine.Trajectory.path`).
    """
    crit = RecoveryCriteria() if criteria is None else criteria
    s = settings
    cascade = Cascade(s.gains, s.actuator, s.sample_time_s, velocity_loop=True, yaw_rate_loop=True)
    traj = simulate(RunSpec(cascade, crit.duration_s, params or DEFAULT,
                            x0=state_vector(alpha=alpha0_rad, alpha_dot=alpha_dot0_rad_s, v=v0_m_s),
                            v_ref=0.0, theta_dot_ref=0.0, max_step_s=s.max_step_s, mu=s.mu, use_c=use_c))
    return RunPoint(recovered(traj, crit), traj.fell, bool(traj.lifted.any()), bool(traj.slipped.any())), traj.path


def check_grid(grid: int) -> int:
    """``grid`` if it is an odd integer >= 3 (so that each axis holds 0), else ValueError."""
    if isinstance(grid, bool) or not isinstance(grid, (int, np.integer)) or grid < 3 or grid % 2 == 0:
        raise ValueError(f"grid = {grid!r} must be an odd integer >= 3 (each axis runs from -max to max "
                         "through 0)")
    return int(grid)


def symmetric_axis(half_width: float, n: int) -> NDArray[np.float64]:
    """``n`` (odd) equally spaced values from ``-half_width`` to ``half_width``, exactly symmetric.

    Built as ``(k * half_width) / m``, ``k = -m .. m``, ``m = n // 2``: the middle value
    is exactly 0 and ``axis[::-1] == -axis`` exactly (the mirror symmetry relies on it).

    >>> symmetric_axis(1.0, 5).tolist()
    [-1.0, -0.5, 0.0, 0.5, 1.0]
    """
    n = check_grid(n)
    half_width = _positive("half_width", half_width, "")
    m = n // 2
    return np.array([(k * half_width) / m for k in range(-m, m + 1)], dtype=np.float64)


def initial_pitch_command(gains: LoopGains, limits: ActuatorLimits, sample_time_s: float, alpha0_rad: Any,
                          alpha_dot0_rad_s: Any = 0.0, v0_m_s: Any = 0.0) -> NDArray[np.float64]:
    r"""Proportional and derivative part of the demanded pitch command at an initial state [N m].

    .. math:: u_0 = s_\alpha \left[K_{P,\alpha} (\alpha_{ref,0} - \alpha_0) - K_{D,\alpha}
              \dot\alpha_0\right], \quad
              \alpha_{ref,0} = s_v \operatorname{sat}_{\alpha_{ref,max}}(K_{P,v}\, e_{v,0})

    (module docstring, with the first speed error :math:`e_{v,0}`; :math:`s_\alpha, s_v`
    the loop signs of :mod:`twddr_gen.controllers.cascade`). The demanded
    :math:`u = \tau_L + \tau_R` before the torque limit, with the integrators empty and
    the pitch derivative filter settled to :math:`\dot\alpha_0` (the velocity loop's
    derivative is 0 on the first sample). Arguments broadcast (NumPy).

    Parameters
    ----------
    gains : LoopGains
    limits : ActuatorLimits
        ``alpha_ref_max_rad`` (the lean set-point limit) and ``v_ref_rate_max_m_s2`` (the
        speed set point's slew limit) are read; the torque limit is not applied.
    sample_time_s : float
        Controller sample time :math:`T_s` [s] (for the slew limit's first step).
    alpha0_rad, alpha_dot0_rad_s, v0_m_s : float or array
        Initial lean [rad], lean rate [rad/s] and forward speed [m/s].

    Returns
    -------
    ndarray
        :math:`u_0` [N m], the broadcast shape of the arguments.
    """
    a = np.asarray(alpha0_rad, dtype=float)
    ad = np.asarray(alpha_dot0_rad_s, dtype=float)
    v = np.asarray(v0_m_s, dtype=float)
    rate = limits.v_ref_rate_max_m_s2
    err = -v if rate is None else -np.clip(v, -rate * sample_time_s, rate * sample_time_s)
    ref = gains.velocity.kp * err
    if limits.alpha_ref_max_rad is not None:
        ref = np.clip(ref, -limits.alpha_ref_max_rad, limits.alpha_ref_max_rad)
    alpha_ref = VELOCITY_SIGN * ref
    p = gains.pitch
    return np.asarray(PITCH_SIGN * (p.kp * (p.setpoint_weight * alpha_ref - a) - p.kd * ad), dtype=float)


def saturation_alpha0_rad(gains: LoopGains, limits: ActuatorLimits) -> float | None:
    r"""The lean at rest at which the initial pitch command reaches :math:`2\tau_{max}` [rad].

    :math:`\alpha_{sat} = 2\tau_{max} / |K_{P,\alpha}|` (:func:`initial_pitch_command`
    at :math:`\dot\alpha_0 = v_0 = 0`). ``None`` without a torque limit or with
    :math:`K_{P,\alpha} = 0`; may exceed :math:`\pi/2`.
    """
    lim = limits.torque_limit_Nm
    kp = abs(gains.pitch.kp)
    if lim is None or kp == 0.0:
        return None
    return 2.0 * lim / kp


@dataclass(frozen=True, eq=False)
class RegionOfAttraction:
    """The two grids of the region of attraction and how they were made.

    Arrays are indexed ``[i_alpha0][i_other]``: ``recovered[i, j]`` is the run from
    ``alpha0_rad[i]``, ``alpha_dot0_rad_s[j]`` (at :math:`v_0 = 0`); ``recovered_v0[i, j]``
    from ``alpha0_rad[i]``, ``v0_m_s[j]`` (at :math:`\\dot\\alpha_0 = 0`). Read-only
    arrays.

    Attributes
    ----------
    alpha0_rad, alpha_dot0_rad_s, v0_m_s : ndarray
        The axes [rad, rad/s, m/s], symmetric about 0 (:func:`symmetric_axis`).
    recovered, recovered_v0 : ndarray of bool
        :func:`recovered` per grid point.
    fell, fell_v0 : ndarray of bool
        The run fell (:class:`RunPoint`); neither fell nor recovered: upright but not back
        within the band by ``settle_s``.
    lifted, slipped, lifted_v0, slipped_v0 : ndarray of bool
        A wheel lifted / slipped somewhere in the run (:class:`RunPoint`).
    largest_alpha0_recovered_rad : float or None
        The largest ``a`` on the alpha_0 axis such that every ``alpha_0`` with
        ``|alpha_0| <= a`` is recovered at :math:`\\dot\\alpha_0 = v_0 = 0` (the
        interval about upright rest; ``None`` if even rest is not recovered).
    saturation_alpha0_rad : float or None
        :func:`saturation_alpha0_rad`.
    criteria : RecoveryCriteria
    settings : SimSettings
        Gains, actuator limits, sample time, RK4 step and mu of the runs.
    torque_limit_Nm : float or None
    runs : int
        Simulations run (after the symmetry and the column the grids share).
    wall_s : float
        Wall time of the runs [s].
    path : str
        ``"c-loop"`` (the whole loop in C), ``"c"`` (compiled RK4) or ``"python"``.
    symmetric : bool
        Mirror pairs were run once (module docstring).
    profile : str
        A label for reports (the profile's name).
    """

    alpha0_rad: NDArray[np.float64]
    alpha_dot0_rad_s: NDArray[np.float64]
    v0_m_s: NDArray[np.float64]
    recovered: NDArray[np.bool_]
    recovered_v0: NDArray[np.bool_]
    fell: NDArray[np.bool_]
    fell_v0: NDArray[np.bool_]
    lifted: NDArray[np.bool_]
    slipped: NDArray[np.bool_]
    lifted_v0: NDArray[np.bool_]
    slipped_v0: NDArray[np.bool_]
    largest_alpha0_recovered_rad: float | None
    saturation_alpha0_rad: float | None
    criteria: RecoveryCriteria
    settings: SimSettings
    torque_limit_Nm: float | None
    runs: int
    wall_s: float
    path: str
    symmetric: bool
    profile: str = ""
    notes: dict[str, str] = field(default_factory=dict)

    @property
    def recovered_fraction(self) -> float:
        """Fraction of the points of grid 1 that recovered."""
        return float(self.recovered.mean())

    @property
    def recovered_fraction_v0(self) -> float:
        """Fraction of the points of grid 2 that recovered."""
        return float(self.recovered_v0.mean())

    def as_dict(self) -> dict[str, Any]:
        """JSON-ready, the layout of ``roa.json``.

        Top level: ``alpha0_rad``, ``alpha_dot0_rad_s`` (axes), ``recovered`` (lists of
        booleans ``[i_alpha0][i_alpha_dot0]``), ``largest_alpha0_recovered_rad``; the
        second grid beside them, ``v0_m_s`` and ``recovered_v0``
        (``[i_alpha0][i_v0]``); ``fell``, ``fell_v0``; ``wheel_lifted``, ``wheel_slipped`` and their ``_v0``
        twins; ``criteria`` (:meth:`RecoveryCriteria.as_dict`), ``loops``,
        ``saturation_estimate``, ``profile``, ``torque_limit_Nm``, ``runs``, ``wall_s``,
        ``path``, ``symmetric``, ``notes``.
        """
        def grid(a: NDArray[np.bool_]) -> list[list[bool]]:
            return [[bool(x) for x in row] for row in a]

        s = self.settings
        return {
            "alpha0_rad": [float(x) for x in self.alpha0_rad],
            "alpha_dot0_rad_s": [float(x) for x in self.alpha_dot0_rad_s],
            "recovered": grid(self.recovered),
            "largest_alpha0_recovered_rad": self.largest_alpha0_recovered_rad,
            "v0_m_s": [float(x) for x in self.v0_m_s],
            "recovered_v0": grid(self.recovered_v0),
            "fell": grid(self.fell),
            "fell_v0": grid(self.fell_v0),
            "wheel_lifted": grid(self.lifted),
            "wheel_slipped": grid(self.slipped),
            "wheel_lifted_v0": grid(self.lifted_v0),
            "wheel_slipped_v0": grid(self.slipped_v0),
            "recovered_fraction": round(self.recovered_fraction, 4),
            "recovered_fraction_v0": round(self.recovered_fraction_v0, 4),
            "criteria": self.criteria.as_dict(),
            "loops": {"pitch": True, "velocity": True, "yaw_rate": True, "v_ref_m_s": 0.0,
                      "theta_dot_ref_rad_s": 0.0, "disturbances": "none"},
            "saturation_estimate": {
                "alpha0_rad": self.saturation_alpha0_rad,
                "definition": ("|u_0| = 2 tau_max with u_0 = PITCH_SIGN (Kp (alpha_ref_0 - alpha_0) - Kd alpha_dot_0), "
                               "alpha_ref_0 = sat(Kp_v e_v0), e_v0 the first speed error (-v_0, or the first "
                               "slew step with a set-point slew limit): where the initial pitch command "
                               "saturates, at alpha_dot_0 = v_0 = 0 (null without a torque limit); inside it "
                               "the loop starts linear; not a bound on the region"),
            },
            "profile": self.profile,
            "torque_limit_Nm": self.torque_limit_Nm,
            "sample_time_s": s.sample_time_s,
            "max_step_s": s.max_step_s,
            "mu": s.mu,
            "runs": self.runs,
            "wall_s": round(self.wall_s, 3),
            "path": self.path,
            "symmetric": self.symmetric,
            "notes": dict(self.notes),
        }


def _largest_at_rest(axis: NDArray[np.float64], column: NDArray[np.bool_]) -> float | None:
    """Largest ``a`` of a symmetric axis with every point of ``|axis| <= a`` in ``column``."""
    mid = len(axis) // 2
    if not column[mid]:
        return None
    best = 0.0
    for k in range(1, mid + 1):
        if not (column[mid + k] and column[mid - k]):
            break
        best = float(axis[mid + k])
    return best


def _readonly(a: NDArray[Any]) -> NDArray[Any]:
    a.setflags(write=False)
    return a


def region_of_attraction(
    settings: SimSettings,
    params: Params | None = None,
    *,
    grid: int = DEFAULT_GRID,
    alpha0_max_rad: float = DEFAULT_ALPHA0_MAX_RAD,
    alpha_dot0_max_rad_s: float = DEFAULT_ALPHA_DOT0_MAX_RAD_S,
    v0_max_m_s: float = DEFAULT_V0_MAX_M_S,
    criteria: RecoveryCriteria | None = None,
    symmetric: bool = True,
    use_c: bool | None = None,
    profile: str = "",
    notes: dict[str, str] | None = None,
    progress: Callable[[int, int], None] | None = None,
) -> RegionOfAttraction:
    r"""Run both grids of the region of attraction (module docstring).

    Parameters
    ----------
    settings : SimSettings
        A profile's settings: gains, ``actuator`` limits, ``sample_time_s``,
        ``max_step_s``, ``mu`` (the disturbances, planner and run lengths are not used).
    params : Params, optional
        Robot parameters; Table 1 by default.
    grid : int
        Points per axis, odd >= 3 (:data:`DEFAULT_GRID`); both grids are ``grid x grid``.
    alpha0_max_rad, alpha_dot0_max_rad_s, v0_max_m_s : float
        Half-widths of the axes [rad, rad/s, m/s] (:data:`DEFAULT_ALPHA0_MAX_RAD` etc.).
    criteria : RecoveryCriteria, optional
        Band, settling time and run length; the defaults of :class:`RecoveryCriteria`.
    symmetric : bool
        Run each mirror pair :math:`\pm(\alpha_0, \dot\alpha_0, v_0)` once (module
        docstring); False runs every point.
    use_c : bool or None
        As :func:`~twddr_gen.closedloop.engine.simulate`: ``None`` takes the compiled C step when
        it is built.
    profile : str
        Label kept in the result.
    notes : dict, optional
        Extra lines kept in the result (for the report).
    progress : callable, optional
        ``progress(done, total)`` after each distinct run.

    Returns
    -------
    RegionOfAttraction

    Raises
    ------
    ValueError
        One line: a bad grid size, half-width or criterion.
    """
    crit = RecoveryCriteria() if criteria is None else criteria
    n = check_grid(grid)
    a_axis = symmetric_axis(alpha0_max_rad, n)
    ad_axis = symmetric_axis(alpha_dot0_max_rad_s, n)
    v_axis = symmetric_axis(v0_max_m_s, n)
    points = [(a, ad, 0.0) for a in a_axis for ad in ad_axis] + [(a, 0.0, v) for a in a_axis for v in v_axis]
    # distinct runs: the column alpha_dot_0 = 0 of grid 1 is the column v_0 = 0 of grid 2,
    # and with the symmetry a point whose mirror is already listed is not run again
    todo: list[tuple[float, float, float]] = []
    seen: set[tuple[float, float, float]] = set()
    for p in points:
        key = (p[0] + 0.0, p[1] + 0.0, p[2] + 0.0)  # -0.0 -> 0.0
        mirror = (-p[0] + 0.0, -p[1] + 0.0, -p[2] + 0.0)
        if key in seen or (symmetric and mirror in seen):
            continue
        seen.add(key)
        todo.append(key)

    s = settings
    results: dict[tuple[float, float, float], RunPoint] = {}
    path = ""
    t0 = time.perf_counter()
    for k, (a, ad, v) in enumerate(todo):
        results[(a, ad, v)], path = run_point(s, params, a, ad, v, crit, use_c)
        if progress is not None:
            progress(k + 1, len(todo))
    wall = time.perf_counter() - t0

    def lookup(a: float, ad: float, v: float) -> RunPoint:
        key = (a + 0.0, ad + 0.0, v + 0.0)
        if key in results:
            return results[key]
        return results[(-a + 0.0, -ad + 0.0, -v + 0.0)]

    def grids(other: NDArray[np.float64], is_v: bool) -> tuple[NDArray[np.bool_], ...]:
        out = np.zeros((4, n, n), dtype=np.bool_)
        for i, a in enumerate(a_axis):
            for j, x in enumerate(other):
                r = lookup(a, 0.0, x) if is_v else lookup(a, x, 0.0)
                out[:, i, j] = (r.recovered, r.fell, r.lifted, r.slipped)
        return tuple(_readonly(out[m].copy()) for m in range(4))

    rec, fell, lifted, slipped = grids(ad_axis, False)
    rec_v, fell_v, lifted_v, slipped_v = grids(v_axis, True)
    largest = _largest_at_rest(a_axis, rec[:, n // 2])
    return RegionOfAttraction(
        alpha0_rad=_readonly(a_axis), alpha_dot0_rad_s=_readonly(ad_axis), v0_m_s=_readonly(v_axis),
        recovered=rec, recovered_v0=rec_v, fell=fell, fell_v0=fell_v, lifted=lifted, slipped=slipped, lifted_v0=lifted_v,
        slipped_v0=slipped_v, largest_alpha0_recovered_rad=largest,
        saturation_alpha0_rad=saturation_alpha0_rad(s.gains, s.actuator), criteria=crit, settings=s,
        torque_limit_Nm=s.actuator.torque_limit_Nm, runs=len(todo), wall_s=wall, path=path,
        symmetric=symmetric, profile=profile, notes=dict(notes or {}),
    )

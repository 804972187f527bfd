r"""The limits map: the largest single impulse the closed loop survives, per motor torque limit.

For each per-wheel motor torque limit :math:`\tau_{max}` (``None``: no limit) and each
disturbance of paper Section 7, this module finds by bisection on the nonlinear model
the largest magnitude of **one** impulse that the closed loop survives:

* ``kind="force"``: one pulse of :math:`F_d` [N] of 7.1's shape, a horizontal force along
  the heading at the body's centre of mass, width ``period_s * width_fraction`` (1 s x
  5 % = 50 ms in the paper), with the loops of run 7.1 (pitch only, by default);
* ``kind="torque"``: one pulse of :math:`\tau_d` [N m] of 7.2's shape (same width), a
  torque about the vertical axis on the body, with the loops of run 7.2 (pitch and yaw
  rate, by default).

Which loops run is taken from :func:`~twddr_gen.sim.scenarios.build_scenario` for
"7.1" and "7.2" under the same :class:`~twddr_gen.config.settings.SimSettings`, and
the run itself goes through :func:`~twddr_gen.sim.scenarios.run_scenario`, so a
profile that changes the cascade (anti-windup, loops) changes the map the same way.

One run (:func:`impulse_run`)
-----------------------------
The robot starts at rest, upright; the pulse starts at ``disturbances.first_pulse_s``
(0.5 s, as in 7.1) and the run ends ``recovery_s`` (3 s) after the pulse ends, i.e.
3.55 s in all with the paper's shape.

What "survives" means (``criterion``)
-------------------------------------
``"upright"`` (the default)
    The run did not fall (:math:`|\alpha| \le \pi/2` throughout), every state stayed
    finite, and at the end of the recovery window the pitch and the yaw rate are back
    within :math:`|\alpha| \le` ``upright_band_rad`` (0.05 rad, 2.9 deg) and
    :math:`|\dot\theta| \le` ``yaw_rate_band_rad_s`` (0.05 rad/s): a robot still
    leaning 50 deg when the window closes has not recovered, even if it has not fallen
    yet (with a torque limit, the runs just above the threshold are such slow falls).
``"grounded"``
    ``"upright"``, and no wheel's derived normal load went below zero at any sample
    (:attr:`Trajectory.lifted`). The model keeps both wheels on the ground and has no
    roll freedom, so past a lift its prediction is void: a real robot would tip onto one
    wheel (yaw torque) or hop (force).
``"grip"``
    ``"grounded"``, and no wheel needed more horizontal force than ``mu`` times its load
    (:attr:`Trajectory.slipped`, ``mu`` from the settings): the rigid rolling model holds.

The yaw torque cannot tip the robot in pitch on this model: started upright at rest,
:math:`\alpha \equiv 0` is invariant under :math:`\tau_d` (every pitch term it excites,
centrifugal or gyroscopic, carries :math:`\sin\alpha` or acts about the roll axis, which
the wheels hold). So the ``"upright"`` threshold of the torque is unbounded (reported as
``>= hi``). Nor does a wheel lift: the robot spins in place (:math:`v` stays 0 by the same
symmetry) about the vertical through its centre of mass, and the two wheels turn in
opposite senses, so their gyroscopic roll moments cancel. What remains is slip: the
ground must supply the traction that spins the wheels against the viscous friction
:math:`c` and the motors, so the ``"grip"`` threshold is small and hardly depends on the
torque limit.

Sign of the impulse
-------------------
Both disturbances are symmetric: the robot is symmetric front-to-back about the axle
(the body's centre of mass is on the vertical through the axle at rest) and left-to-right,
each PID is odd in its error, starts from zero and the limit is symmetric. Reflecting
the force run through the plane of the axle maps the run of :math:`F` onto that of
:math:`-F` (:math:`\alpha, v, x, \tau \mapsto -\alpha, -v, -x, -\tau`); mirroring the
torque run left-to-right maps :math:`\tau_d` onto :math:`-\tau_d`
(:math:`\theta, \dot\theta \mapsto -\theta, -\dot\theta`, :math:`\tau_L \leftrightarrow
\tau_R`, the loads swap wheels). Hence survival does not depend on the sign and the
search uses positive magnitudes only (``signs=(1.0,)``);
``tests/test_limits_map.py`` checks the mirrored trajectories agree to 1e-9. Pass
``signs=(1.0, -1.0)`` to search both and take the worse anyway (a profile that breaks
the symmetry would need it).

The search (:func:`find_survivable_impulse`)
---------------------------------------------
1. ``lo`` (default ``abs_tol``) is tried: if even it is not survived, the answer is 0
   (status ``"none"``).
2. ``hi`` is tried: if it is survived, the answer is ``hi`` and status
   ``"at_least"``: the true threshold is at least ``hi`` (tables print ``>= hi``).
3. Otherwise bisect the bracket [survived, not survived]: the next magnitude is the
   geometric mean of the ends (the bracket spans decades; the geometric midpoint halves
   the *ratio*), until ``failed <= survived * (1 + rel_tol)`` or
   ``failed - survived <= abs_tol``. The answer is the largest magnitude *seen to
   survive*; the smallest seen to fail is kept as ``first_failed``.

Defaults: ``rel_tol`` = 1 %; ``abs_tol`` = 0.05 N or 0.05 N m; ``hi`` = 2000 N and
200 N m (far above the paper's 50 N and 20 N m: 2000 N over 50 ms is 100 N s, which
sends the 3 kg robot off at over 30 m/s; 200 N m is 10 N m s on a yaw inertia of about
0.018 kg m^2). About 12 runs per threshold, plus the probes below.

Bisection is valid only if survival is monotone in the magnitude (everything below the
threshold survives, everything above fails). Nothing guarantees that for a nonlinear
loop with saturation, so every search also re-runs ``probe_fractions`` (0.25, 0.5,
0.75) of the answer and records whether all of them survived (``monotone_ok``); the map
and its report say where one did not. The tests check monotonicity on more samples.

Cost: a 3.55 s run takes about 8 ms with the compiled C step (about 450 x real time).
The criteria of one kind and limit share their runs (a run is the same whatever it is
judged by), so the default map (10 limits x 2 kinds x 3 criteria) is about 350 runs,
1250 s simulated, in about 3 s.

What limits the force (7.1's loops)
-----------------------------------
In 7.1 the forward speed is uncontrolled: after the pulse the pitch loop rights the body
and the robot rolls on at whatever speed that leaves, with :math:`\alpha = 0` and the
motors supplying the viscous friction, :math:`\tau = c\,v/r` per wheel. A limited motor
can hold that only up to :math:`v_{max} = \tau_{max} r / c` (0.1 m/s for 2 N m on Table 1,
c = 1 N m s/rad); a faster drift tips the body forward and it falls, slowly. So with 7.1's
loops the survivable force grows in proportion to the torque limit, until lift, slip or
the pitch loop's own range take over. With the velocity loop closed (``loops="all"``)
the drift is braked and the threshold changes; its slow settling then also counts
against the band at the end of the window.

Command line::

    python -m twddr_gen.simulate.limits_map [--params F] [--gains F] [--out DIR]
                                            [--limits 2,3,5,...,none] [--recovery S]
                                            [--tol REL] [--quiet]

writes ``limits_map.png``, ``limits_map.json`` and ``limits_map.md`` into DIR (default
``out/limits``), all or nothing. Without ``--gains`` the gains are designed for the
robot with :func:`twddr_gen.tune.design.design_gains` and default targets (about 13 s).
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
import shutil
import sys
import tempfile
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable, Sequence

import numpy as np

from .._cli import Parser, UsageError, fail
from ..config.gains import GainsError, load_gains
from ..config.profiles import ProfileError, load_profile
from ..config.settings import SimSettings
from ..config.targets import Targets
from ..linear.design import design_gains
from ..params import DEFAULT, Params, ParamsError, load_params
from ..sim.disturbances import ImpulseTrain
from ..sim.engine import Trajectory
from ..sim.scenarios import build_scenario, run_scenario

__all__ = [
    "KINDS",
    "CRITERIA",
    "DEFAULT_TORQUE_LIMITS_NM",
    "PAPER_MAGNITUDES",
    "LOOPS",
    "Bisection",
    "RunOutcome",
    "ImpulseSearch",
    "LimitsMap",
    "impulse_run",
    "judge",
    "bisect_threshold",
    "find_survivable_impulse",
    "survivable_impulse",
    "limits_map",
    "plot_limits_map",
    "format_limits_map_md",
    "write_limits_map",
    "parse_limits",
    "main",
]

#: Disturbance kinds: the run whose loops and pulse shape are used, and the unit.
KINDS: dict[str, tuple[str, str]] = {"force": ("7.1", "N"), "torque": ("7.2", "N m")}

#: Survival criteria, weakest first (module docstring).
CRITERIA: tuple[str, ...] = ("upright", "grounded", "grip")

#: Which loops run: those of 7.1 / 7.2 ("scenario"), or the whole cascade ("all").
LOOPS: tuple[str, ...] = ("scenario", "all")

#: Default torque limits of the map [N m] per wheel; ``None`` = no limit.
DEFAULT_TORQUE_LIMITS_NM: tuple[float | None, ...] = (2.0, 3.0, 5.0, 7.5, 10.0, 15.0, 20.0, 30.0, 50.0, None)

#: The paper's largest magnitudes: 7.1 force [N], 7.2 yaw torque [N m].
PAPER_MAGNITUDES: dict[str, float] = {"force": 50.0, "torque": 20.0}

#: Default upper end of the search [N], [N m] (module docstring).
DEFAULT_HI: dict[str, float] = {"force": 2000.0, "torque": 200.0}

DEFAULT_RECOVERY_S: float = 3.0
DEFAULT_UPRIGHT_BAND_RAD: float = 0.05
DEFAULT_YAW_RATE_BAND_RAD_S: float = 0.05
DEFAULT_REL_TOL: float = 0.01
DEFAULT_ABS_TOL: float = 0.05
DEFAULT_PROBES: tuple[float, ...] = (0.25, 0.5, 0.75)


def _check_kind(kind: str) -> str:
    if kind not in KINDS:
        raise ValueError(f"kind = {kind!r} is unknown; use 'force' or 'torque'")
    return kind


def _check_criterion(criterion: str) -> str:
    if criterion not in CRITERIA:
        raise ValueError(f"criterion = {criterion!r} is unknown; use {', '.join(CRITERIA)}")
    return criterion


def _check_loops(loops: str) -> str:
    if loops not in LOOPS:
        raise ValueError(f"loops = {loops!r} is unknown; use 'scenario' (7.1's / 7.2's loops) or 'all'")
    return loops


def _check_limit(limit: float | None) -> float | None:
    if limit is None:
        return None
    try:
        v = float(limit)
    except (TypeError, ValueError):
        raise ValueError(f"torque limit {limit!r} is not a number; give N m > 0 or none") from None
    if not (math.isfinite(v) and v > 0.0):
        raise ValueError(f"torque limit {limit!r} N m must be finite and > 0 (or none for no limit)")
    return v


def _limit_text(limit: float | None) -> str:
    return "none" if limit is None else f"{limit:g}"


# ------------------------------------------------------------------------ one run
def impulse_run(
    kind: str,
    magnitude: float,
    torque_limit_Nm: float | None,
    settings: SimSettings,
    params: Params | None = None,
    *,
    recovery_s: float = DEFAULT_RECOVERY_S,
    loops: str = "scenario",
) -> Trajectory:
    r"""One closed-loop run with a single impulse of 7.1's (force) or 7.2's (torque) shape.

    Parameters
    ----------
    kind : {"force", "torque"}
    magnitude : float
        Pulse amplitude, signed: :math:`F_d` [N] or :math:`\tau_d` [N m].
    torque_limit_Nm : float or None
        Per-wheel motor torque limit [N m]; replaces ``settings.actuator``'s limit
        (``None``: no limit). The anti-windup mode stays the settings'.
    settings : SimSettings
        Gains, sample time, RK4 step, mu and the pulse shape (``disturbances.period_s``,
        ``width_fraction``, ``first_pulse_s``).
    params : Params, optional
        Robot parameters (Table 1 by default).
    recovery_s : float
        Simulated time after the end of the pulse [s].
    loops : {"scenario", "all"}
        ``"scenario"``: the loops of run 7.1 (force) or 7.2 (torque) as
        :func:`~twddr_gen.sim.scenarios.build_scenario` sets them; ``"all"``: the
        whole cascade, velocity and yaw-rate loops with set points 0.

    Returns
    -------
    Trajectory
        Of ``first_pulse_s + width + recovery_s`` seconds (shorter if it fell).
    """
    _check_kind(kind)
    _check_loops(loops)
    limit = _check_limit(torque_limit_Nm)
    if not (math.isfinite(recovery_s) and recovery_s > 0.0):
        raise ValueError(f"recovery_s = {recovery_s!r} s must be positive and finite")
    magnitude = float(magnitude)
    if not math.isfinite(magnitude):
        raise ValueError(f"magnitude = {magnitude!r} must be finite")
    d = settings.disturbances
    s = settings.replace(actuator=dataclasses.replace(settings.actuator, torque_limit_Nm=limit))
    pulse = ImpulseTrain(d.period_s, d.width_s, d.first_pulse_s, (magnitude,))
    base = build_scenario(KINDS[kind][0], s)
    scenario = dataclasses.replace(
        base,
        duration_s=d.first_pulse_s + d.width_s + recovery_s,
        force=pulse if kind == "force" else None,
        torque=pulse if kind == "torque" else None,
    )
    if loops == "all":
        scenario = dataclasses.replace(scenario, velocity_loop=True, yaw_rate_loop=True)
    return run_scenario(scenario, s, params)


@dataclass(frozen=True)
class RunOutcome:
    """What :func:`judge` needs from one run (a few numbers instead of the whole record).

    Attributes
    ----------
    magnitude : float
        Signed pulse amplitude [N or N m].
    end_reason : str
        ``"completed"``, ``"fell"`` or ``"non-finite"`` (:class:`Trajectory`).
    final_alpha_rad, final_yaw_rate_rad_s : float
        Pitch [rad] and yaw rate [rad/s] at the end of the run (of the last finite state).
    max_abs_alpha_rad : float
        Largest pitch before any fall [rad].
    lifted, slipped : bool
        Some wheel's load went below zero / some wheel needed more than mu times its load.
    """

    magnitude: float
    end_reason: str
    final_alpha_rad: float
    final_yaw_rate_rad_s: float
    max_abs_alpha_rad: float
    lifted: bool
    slipped: bool

    @classmethod
    def of(cls, traj: Trajectory, magnitude: float = math.nan) -> "RunOutcome":
        """Summarize a :class:`Trajectory`."""
        alpha = traj["alpha"]
        up = alpha[: traj.upright_rows]
        return cls(float(magnitude), traj.end_reason, float(alpha[-1]), float(traj["theta_dot"][-1]),
                   float(np.abs(up).max()) if len(up) else 0.0,
                   bool(traj.lifted.any()), bool(traj.slipped.any()))


def judge(run: Trajectory | RunOutcome, criterion: str = "upright",
          upright_band_rad: float = DEFAULT_UPRIGHT_BAND_RAD,
          yaw_rate_band_rad_s: float = DEFAULT_YAW_RATE_BAND_RAD_S) -> tuple[bool, str]:
    r"""Whether a run survived under ``criterion`` (module docstring), and why not.

    Parameters
    ----------
    run : Trajectory or RunOutcome
    criterion : {"upright", "grounded", "grip"}
    upright_band_rad : float
        :math:`|\alpha|` at the end must be within this [rad].
    yaw_rate_band_rad_s : float
        :math:`|\dot\theta|` at the end must be within this [rad/s] (the runs hold a
        yaw-rate set point of 0, or none at all for 7.1's loops where the force excites
        no yaw).

    Returns
    -------
    (bool, str)
        ``(True, "survived")`` or ``(False, reason)``, reason one of ``"fell"``,
        ``"non-finite"``, ``"not back within band"``, ``"wheel lifted"``,
        ``"wheel slipped"`` (the first that applies, in this order).
    """
    _check_criterion(criterion)
    o = run if isinstance(run, RunOutcome) else RunOutcome.of(run)
    if o.end_reason != "completed":
        return False, o.end_reason
    if not (abs(o.final_alpha_rad) <= upright_band_rad and abs(o.final_yaw_rate_rad_s) <= yaw_rate_band_rad_s):
        return False, "not back within band"
    if criterion in ("grounded", "grip") and o.lifted:
        return False, "wheel lifted"
    if criterion == "grip" and o.slipped:
        return False, "wheel slipped"
    return True, "survived"


# ---------------------------------------------------------------------- bisection
@dataclass(frozen=True)
class Bisection:
    """What :func:`bisect_threshold` found.

    Attributes
    ----------
    value : float
        Largest magnitude seen to survive (``hi`` if it survived, 0 if ``lo`` did not).
    status : str
        ``"found"`` (bracketed to the tolerance), ``"at_least"`` (``hi`` survived: the
        threshold is ``>= hi``) or ``"none"`` (not even ``lo`` survived).
    first_failed : float or None
        Smallest magnitude seen to fail.
    evaluations : int
        Calls of the predicate.
    """

    value: float
    status: str
    first_failed: float | None
    evaluations: int


def bisect_threshold(survives: Callable[[float], bool], lo: float, hi: float, *,
                     rel_tol: float = DEFAULT_REL_TOL, abs_tol: float = DEFAULT_ABS_TOL) -> Bisection:
    r"""Largest ``a`` in ``[lo, hi]`` with ``survives(a)``, for a predicate monotone in ``a``.

    Tries ``lo`` (0 < lo < hi) and ``hi`` first (see :class:`Bisection` for the two
    edge cases), then halves the bracket at the geometric mean :math:`\sqrt{a_s a_f}` of
    the largest survived :math:`a_s` and the smallest failed :math:`a_f` until
    :math:`a_f \le a_s (1 + \text{rel\_tol})` or :math:`a_f - a_s \le \text{abs\_tol}`.
    Returns :math:`a_s`, which is within the tolerance *below* the threshold.
    """
    if not (math.isfinite(lo) and math.isfinite(hi) and 0.0 < lo < hi):
        raise ValueError(f"need 0 < lo < hi, finite; got lo = {lo!r}, hi = {hi!r}")
    if not (rel_tol >= 0.0 and abs_tol >= 0.0 and (rel_tol > 0.0 or abs_tol > 0.0)):
        raise ValueError(f"rel_tol = {rel_tol!r}, abs_tol = {abs_tol!r}: give tolerances >= 0, not both 0")
    n = 1
    if not survives(lo):
        return Bisection(0.0, "none", lo, n)
    n += 1
    if survives(hi):
        return Bisection(hi, "at_least", None, n)
    a_s, a_f = lo, hi
    while a_f > a_s * (1.0 + rel_tol) and a_f - a_s > abs_tol:
        mid = math.sqrt(a_s * a_f)
        n += 1
        if survives(mid):
            a_s = mid
        else:
            a_f = mid
    return Bisection(a_s, "found", a_f, n)


# ----------------------------------------------------------------- survivable impulse
@dataclass(frozen=True)
class ImpulseSearch:
    """The largest survivable impulse of one kind, criterion and torque limit.

    Attributes
    ----------
    kind, criterion : str
    torque_limit_Nm : float or None
        Per-wheel limit [N m]; None = no limit.
    magnitude : float
        Largest magnitude seen to survive [N or N m]: the answer. 0 when status is
        ``"none"``, ``hi`` when ``"at_least"``.
    status : str
        ``"found"``, ``"at_least"`` or ``"none"`` (:class:`Bisection`).
    first_failed : float or None
        Smallest magnitude seen to fail [N or N m].
    failure : str
        Why ``first_failed`` failed (:func:`judge`), ``""`` if nothing failed.
    lo, hi, rel_tol, abs_tol : float
        The search's range and tolerances.
    runs : int
        Simulations made (bisection and probes).
    lifted, slipped : bool
        At ``magnitude``: a wheel lifted / slipped (always False for ``"grip"``).
    max_abs_alpha_rad : float
        At ``magnitude``: the largest pitch [rad].
    monotone_ok : bool
        Every probe fraction of ``magnitude`` survived too (module docstring).
    unit : str
    """

    kind: str
    criterion: str
    torque_limit_Nm: float | None
    magnitude: float
    status: str
    first_failed: float | None
    failure: str
    lo: float
    hi: float
    rel_tol: float
    abs_tol: float
    runs: int
    lifted: bool
    slipped: bool
    max_abs_alpha_rad: float
    monotone_ok: bool
    unit: str = ""

    @property
    def text(self) -> str:
        """The answer for a table: ``"41.3"``, ``">= 2000"`` or ``"0 (< 0.05)"``."""
        if self.status == "at_least":
            return f">= {self.magnitude:.4g}"
        if self.status == "none":
            return f"0 (< {self.lo:g})"
        return f"{self.magnitude:.4g}"

    def as_dict(self) -> dict[str, Any]:
        """JSON-ready (units in the key names)."""
        u = "N" if self.kind == "force" else "Nm"
        return {
            "kind": self.kind,
            "criterion": self.criterion,
            "torque_limit_Nm": self.torque_limit_Nm,
            f"magnitude_{u}": self.magnitude,
            "status": self.status,
            f"first_failed_{u}": self.first_failed,
            "failure": self.failure,
            f"lo_{u}": self.lo,
            f"hi_{u}": self.hi,
            "rel_tol": self.rel_tol,
            f"abs_tol_{u}": self.abs_tol,
            "runs": self.runs,
            "wheel_lifted": self.lifted,
            "wheel_slipped": self.slipped,
            "max_abs_alpha_rad": self.max_abs_alpha_rad,
            "monotone_ok": self.monotone_ok,
        }


def find_survivable_impulse(
    kind: str,
    torque_limit_Nm: float | None,
    settings: SimSettings,
    params: Params | None = None,
    *,
    criterion: str = "upright",
    lo: float | None = None,
    hi: float | None = None,
    rel_tol: float = DEFAULT_REL_TOL,
    abs_tol: float = DEFAULT_ABS_TOL,
    recovery_s: float = DEFAULT_RECOVERY_S,
    upright_band_rad: float = DEFAULT_UPRIGHT_BAND_RAD,
    yaw_rate_band_rad_s: float = DEFAULT_YAW_RATE_BAND_RAD_S,
    loops: str = "scenario",
    signs: Sequence[float] = (1.0,),
    probe_fractions: Sequence[float] = DEFAULT_PROBES,
    cache: dict[float, RunOutcome] | None = None,
) -> ImpulseSearch:
    r"""Bisection for the largest survivable single impulse, with the details.

    Parameters
    ----------
    kind : {"force", "torque"}
    torque_limit_Nm : float or None
        Per-wheel motor torque limit [N m]; None: no limit.
    settings : SimSettings
        Gains, sample time, pulse shape, mu, anti-windup (its own torque limit is
        replaced by ``torque_limit_Nm``).
    params : Params, optional
    criterion : {"upright", "grounded", "grip"}
        What survives means (module docstring).
    lo, hi : float, optional
        Search range [N or N m]; ``lo`` defaults to ``abs_tol`` (or 1e-3 if that is 0),
        ``hi`` to :data:`DEFAULT_HI`.
    rel_tol, abs_tol : float
        Stop when the bracket is below ``rel_tol`` relative or ``abs_tol`` absolute.
    recovery_s : float
        Window after the pulse [s].
    upright_band_rad, yaw_rate_band_rad_s : float
        :math:`|lpha|` [rad] and :math:`|\dot	heta|` [rad/s] at the end of the window
        must be within these (:func:`judge`).
    loops : {"scenario", "all"}
        See :func:`impulse_run`.
    signs : sequence of +-1.0
        Signs tried at each magnitude; all must survive (the worse sign decides).
        Positive only by default: survival is symmetric in the sign (module docstring).
    probe_fractions : sequence of float in (0, 1)
        Fractions of the answer re-run as a monotonicity check (``monotone_ok``).
    cache : dict, optional
        ``{signed magnitude: RunOutcome}`` shared between calls that differ only in
        ``criterion``, tolerances or range (same kind, limit, settings, params,
        recovery and loops): a run is the same whatever it is judged by.

    Returns
    -------
    ImpulseSearch
    """
    _check_kind(kind)
    _check_criterion(criterion)
    _check_loops(loops)
    limit = _check_limit(torque_limit_Nm)
    hi_ = DEFAULT_HI[kind] if hi is None else float(hi)
    lo_ = (abs_tol if abs_tol > 0.0 else 1e-3) if lo is None else float(lo)
    if not signs or any(sg not in (1.0, -1.0) for sg in signs):
        raise ValueError(f"signs = {tuple(signs)!r}: give a non-empty sequence of +1.0 and -1.0")
    if any(not (0.0 < f < 1.0) for f in probe_fractions):
        raise ValueError(f"probe_fractions = {tuple(probe_fractions)!r} must lie in (0, 1)")
    runs = 0
    outcomes: dict[float, RunOutcome] = {} if cache is None else cache
    verdicts: dict[float, tuple[bool, str, RunOutcome]] = {}

    def evaluate(a: float) -> bool:
        nonlocal runs
        if a not in verdicts:
            verdict: tuple[bool, str, RunOutcome] | None = None
            for sg in signs:
                m = sg * a
                if m not in outcomes:
                    traj = impulse_run(kind, m, limit, settings, params, recovery_s=recovery_s, loops=loops)
                    outcomes[m] = RunOutcome.of(traj, m)
                    runs += 1
                ok, why = judge(outcomes[m], criterion, upright_band_rad, yaw_rate_band_rad_s)
                verdict = (ok, why, outcomes[m])
                if not ok:
                    break
            assert verdict is not None
            verdicts[a] = verdict
        return verdicts[a][0]

    b = bisect_threshold(evaluate, lo_, hi_, rel_tol=rel_tol, abs_tol=abs_tol)
    failure = "" if b.first_failed is None else verdicts[b.first_failed][1]
    lifted = slipped = False
    max_alpha = 0.0
    monotone = True
    if b.value > 0.0:
        # the outcome(s) at the answer: flags of the worse sign (any sign that lifted/slipped)
        at = [outcomes[sg * b.value] for sg in signs]
        lifted = any(o.lifted for o in at)
        slipped = any(o.slipped for o in at)
        max_alpha = max(o.max_abs_alpha_rad for o in at)
        monotone = all([evaluate(f * b.value) for f in probe_fractions])
    return ImpulseSearch(
        kind=kind, criterion=criterion, torque_limit_Nm=limit, magnitude=b.value, status=b.status,
        first_failed=b.first_failed, failure=failure, lo=lo_, hi=hi_, rel_tol=rel_tol, abs_tol=abs_tol,
        runs=runs, lifted=lifted, slipped=slipped, max_abs_alpha_rad=max_alpha, monotone_ok=monotone,
        unit=KINDS[kind][1],
    )


def survivable_impulse(
    kind: str,
    torque_limit_Nm: float | None,
    settings: SimSettings,
    params: Params | None = None,
    *,
    lo: float | None = None,
    hi: float | None = None,
    tol: float = DEFAULT_REL_TOL,
    abs_tol: float = DEFAULT_ABS_TOL,
    criterion: str = "upright",
    recovery_s: float = DEFAULT_RECOVERY_S,
    upright_band_rad: float = DEFAULT_UPRIGHT_BAND_RAD,
    yaw_rate_band_rad_s: float = DEFAULT_YAW_RATE_BAND_RAD_S,
    loops: str = "scenario",
    signs: Sequence[float] = (1.0,),
) -> float:
    """Largest magnitude of one impulse the closed loop survives [N for force, N m for torque].

    The value of :func:`find_survivable_impulse` (``tol`` is its ``rel_tol``), without
    the monotonicity probes: 0 when not even ``lo`` is survived, ``hi`` when ``hi`` is
    (the threshold is then ``>= hi``; use :func:`find_survivable_impulse` to tell).
    """
    return find_survivable_impulse(
        kind, torque_limit_Nm, settings, params, criterion=criterion, lo=lo, hi=hi, rel_tol=tol,
        abs_tol=abs_tol, recovery_s=recovery_s, upright_band_rad=upright_band_rad,
        yaw_rate_band_rad_s=yaw_rate_band_rad_s, loops=loops, signs=signs, probe_fractions=(),
    ).magnitude


# ------------------------------------------------------------------------- the map
@dataclass(frozen=True)
class LimitsMap:
    """The limits map: one :class:`ImpulseSearch` per torque limit, kind and criterion.

    Attributes
    ----------
    torque_limits_Nm : tuple of (float or None)
        In the order evaluated; None = no limit.
    criteria : tuple of str
    searches : dict
        ``searches[(kind, criterion)]`` is a tuple of :class:`ImpulseSearch`, one per limit.
    recovery_s, upright_band_rad, yaw_rate_band_rad_s, pulse_width_s, first_pulse_s : float
        As for :func:`find_survivable_impulse` [s, rad, rad/s, s, s].
    rel_tol, abs_tol : float
    loops : str
        ``"scenario"`` (7.1's / 7.2's loops) or ``"all"`` (:func:`impulse_run`).
    mu : float
    runs : int
        Simulations in all.
    simulated_s, wall_s : float
        Simulated and wall time of the whole map [s].
    notes : dict
        Free text for the report (``gains``, ``params``).
    """

    torque_limits_Nm: tuple[float | None, ...]
    criteria: tuple[str, ...]
    searches: dict[tuple[str, str], tuple[ImpulseSearch, ...]]
    recovery_s: float
    upright_band_rad: float
    yaw_rate_band_rad_s: float
    loops: str
    pulse_width_s: float
    first_pulse_s: float
    rel_tol: float
    abs_tol: float
    mu: float
    runs: int
    simulated_s: float
    wall_s: float
    notes: dict[str, str] = field(default_factory=dict)

    def values(self, kind: str, criterion: str = "upright") -> list[float]:
        """Magnitudes per limit [N or N m]."""
        return [s.magnitude for s in self.searches[(kind, criterion)]]

    def as_dict(self) -> dict[str, Any]:
        """JSON-ready: settings, and one row per torque limit."""
        rows = []
        for i, lim in enumerate(self.torque_limits_Nm):
            row: dict[str, Any] = {"torque_limit_Nm": lim}
            for kind in KINDS:
                key = "force_N" if kind == "force" else "torque_Nm"
                row[key] = {c: self.searches[(kind, c)][i].as_dict() for c in self.criteria}
            rows.append(row)
        return {
            "description": ("largest single impulse survived, by bisection on the nonlinear model; "
                            "force: 7.1's shape, torque: 7.2's"),
            "criteria": list(self.criteria),
            "loops": self.loops,
            "recovery_s": self.recovery_s,
            "upright_band_rad": self.upright_band_rad,
            "yaw_rate_band_rad_s": self.yaw_rate_band_rad_s,
            "pulse_width_s": self.pulse_width_s,
            "first_pulse_s": self.first_pulse_s,
            "rel_tol": self.rel_tol,
            "abs_tol": self.abs_tol,
            "mu": self.mu,
            "paper_magnitudes": {"force_N": PAPER_MAGNITUDES["force"], "torque_Nm": PAPER_MAGNITUDES["torque"]},
            "runs": self.runs,
            "simulated_s": self.simulated_s,
            "wall_s": self.wall_s,
            "notes": dict(self.notes),
            "rows": rows,
        }


def limits_map(
    torque_limits: Sequence[float | None] = DEFAULT_TORQUE_LIMITS_NM,
    settings: SimSettings | None = None,
    params: Params | None = None,
    progress: Callable[[str], None] | None = None,
    *,
    criteria: Sequence[str] = CRITERIA,
    recovery_s: float = DEFAULT_RECOVERY_S,
    upright_band_rad: float = DEFAULT_UPRIGHT_BAND_RAD,
    yaw_rate_band_rad_s: float = DEFAULT_YAW_RATE_BAND_RAD_S,
    loops: str = "scenario",
    rel_tol: float = DEFAULT_REL_TOL,
    abs_tol: float = DEFAULT_ABS_TOL,
    hi: dict[str, float] | None = None,
    notes: dict[str, str] | None = None,
) -> LimitsMap:
    """Evaluate :func:`find_survivable_impulse` for both kinds across torque limits.

    Parameters
    ----------
    torque_limits : sequence of float or None
        Per-wheel limits [N m]; None = no limit. Evaluated in the given order.
    settings : SimSettings, optional
        As for :func:`impulse_run` (default ``SimSettings()``: Table 1's gains, which do
        not all stabilize the derived model; pass stabilizing gains).
    params : Params, optional
    progress : callable, optional
        ``progress(line)``: one line per torque limit.
    criteria : sequence of str
        Criteria of :data:`CRITERIA` to evaluate (all by default).
    recovery_s, upright_band_rad, yaw_rate_band_rad_s, loops, rel_tol, abs_tol
        As for :func:`find_survivable_impulse`. The criteria of one kind and limit share
        their runs (its ``cache``), so the extra criteria cost only the runs where their
        verdicts part.
    hi : dict, optional
        ``{"force": N, "torque": N m}`` upper ends (default :data:`DEFAULT_HI`).
    notes : dict, optional
        Kept in the result (e.g. where the gains came from).

    Returns
    -------
    LimitsMap
    """
    s = SimSettings() if settings is None else settings
    limits = tuple(_check_limit(x) for x in torque_limits)
    if not limits:
        raise ValueError("torque_limits is empty; give at least one limit (N m) or None")
    _check_loops(loops)
    crit = tuple(_check_criterion(c) for c in criteria)
    if not crit:
        raise ValueError("criteria is empty; give some of " + ", ".join(CRITERIA))
    his = dict(DEFAULT_HI, **(hi or {}))
    say = progress or (lambda line: None)
    d = s.disturbances
    run_s = d.first_pulse_s + d.width_s + recovery_s
    found: dict[tuple[str, str], list[ImpulseSearch]] = {(k, c): [] for k in KINDS for c in crit}
    runs = 0
    t0 = time.perf_counter()
    for lim in limits:
        t1 = time.perf_counter()
        parts = []
        for kind in KINDS:
            texts = []
            cache: dict[float, RunOutcome] = {}
            for c in crit:
                r = find_survivable_impulse(kind, lim, s, params, criterion=c, hi=his[kind], rel_tol=rel_tol,
                                            abs_tol=abs_tol, recovery_s=recovery_s,
                                            upright_band_rad=upright_band_rad,
                                            yaw_rate_band_rad_s=yaw_rate_band_rad_s, loops=loops, cache=cache)
                found[(kind, c)].append(r)
                runs += r.runs
                texts.append(f"{c} {r.text}" + ("" if r.monotone_ok else " (NOT monotone)"))
            parts.append(f"{kind} [{KINDS[kind][1]}]: " + ", ".join(texts))
        say(f"limit {_limit_text(lim):>5} N m: " + "; ".join(parts) + f" [{time.perf_counter() - t1:.2f} s]")
    wall = time.perf_counter() - t0
    return LimitsMap(
        torque_limits_Nm=limits, criteria=crit, searches={k: tuple(v) for k, v in found.items()},
        recovery_s=recovery_s, upright_band_rad=upright_band_rad, yaw_rate_band_rad_s=yaw_rate_band_rad_s,
        loops=loops, pulse_width_s=d.width_s,
        first_pulse_s=d.first_pulse_s, rel_tol=rel_tol, abs_tol=abs_tol, mu=s.mu, runs=runs,
        simulated_s=runs * run_s, wall_s=wall, notes=dict(notes or {}),
    )


# ----------------------------------------------------------------------- reporting
_STYLE = {"upright": ("-", "o", "tab:blue"), "grounded": ("--", "s", "tab:orange"), "grip": (":", "^", "tab:green")}
_LABEL = {"upright": "upright (no fall, back within band)", "grounded": "upright, no wheel lifts",
          "grip": "upright, no lift, no slip"}


def _x_positions(limits: Sequence[float | None]) -> tuple[list[float], float | None]:
    finite = [x for x in limits if x is not None]
    top = max(finite) if finite else 1.0
    x_none = top * 2.0 if finite else 1.0
    return [x_none if x is None else x for x in limits], (x_none if None in limits else None)


def plot_limits_map(result: LimitsMap, path: str | Path) -> Path:
    """One PNG: the largest survivable force impulse [N] and yaw-torque impulse [N m].

    Two panels sharing the x axis (torque limit per wheel [N m], log scale; "none" at
    the right end is no limit), one curve per criterion, the paper's magnitudes (50 N,
    20 N m) as dashed horizontal lines. A value that reached the search's upper end is
    drawn as an open upward triangle at ``hi`` ("at least"); one where nothing survived
    as a downward triangle on the lower edge.
    """
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure
    from matplotlib.ticker import FixedLocator, NullLocator

    path = Path(path)
    xs, x_none = _x_positions(result.torque_limits_Nm)
    fig = Figure(figsize=(8.0, 7.0), layout="constrained")
    FigureCanvasAgg(fig)
    axes = fig.subplots(2, 1, sharex=True)
    for ax, kind in zip(axes, KINDS):
        unit = KINDS[kind][1]
        sym = r"$F_d$" if kind == "force" else r"$\tau_d$"
        positives = []
        for c in result.criteria:
            ls, mk, col = _STYLE[c]
            rows = result.searches[(kind, c)]
            ys = [r.magnitude for r in rows]
            positives += [y for y in ys if y > 0]
            ax.plot(xs, [y if y > 0 else math.nan for y in ys], ls=ls, marker=mk, color=col, label=_LABEL[c],
                    lw=1.4, ms=5)
            for x, r in zip(xs, rows):
                if r.status == "at_least":
                    ax.plot([x], [r.magnitude], marker="^", ms=10, mfc="none", mec=col, ls="none")
        paper = PAPER_MAGNITUDES[kind]
        ax.axhline(paper, color="k", ls="--", lw=1.0, label=f"paper's largest magnitude ({paper:g} {unit})")
        ax.set_yscale("log")
        lo_y = min(positives + [paper]) / 2.0
        for c in result.criteria:
            col = _STYLE[c][2]
            for x, r in zip(xs, result.searches[(kind, c)]):
                if r.status == "none":
                    ax.plot([x], [lo_y], marker="v", ms=9, color=col, ls="none", clip_on=False)
        ax.set_ylim(bottom=lo_y)
        name = "force" if kind == "force" else "yaw-torque"
        ax.set_ylabel(f"largest survivable {name} impulse {sym} [{unit}]")
        ax.set_title(f"one {result.pulse_width_s * 1e3:g} ms pulse of {sym} "
                     f"({'7.1' if kind == 'force' else '7.2'}'s shape), {result.recovery_s:g} s to recover",
                     fontsize=10)
        ax.grid(True, which="both", alpha=0.3)
        ax.legend(fontsize=8, loc="best")
    ax = axes[-1]
    ax.set_xscale("log")
    ax.xaxis.set_major_locator(FixedLocator(xs))
    ax.xaxis.set_minor_locator(NullLocator())
    ax.set_xticks(xs, [("none" if x == x_none and lim is None else f"{x:g}")
                       for x, lim in zip(xs, result.torque_limits_Nm)])
    ax.set_xlabel(r"motor torque limit per wheel $\tau_{max}$ [N m] (none: no limit)")
    loops = "7.1's / 7.2's loops" if result.loops == "scenario" else "whole cascade"
    fig.suptitle("Limits map: largest single impulse survived on the nonlinear model\n"
                 f"bisection to {result.rel_tol:.0%}; {loops}; open triangle: the search's upper end "
                 "survived (threshold at least that)", fontsize=10)
    fig.savefig(path, dpi=110)
    return path


def format_limits_map_md(result: LimitsMap) -> str:
    """The map as a markdown table: one row per torque limit, one column per kind x criterion."""
    lines = ["# Limits map", ""]
    lines.append(
        f"Largest magnitude of **one** impulse the closed loop survives, found by bisection on the nonlinear "
        f"model (tolerance {result.rel_tol:.0%} or {result.abs_tol:g} in the kind's unit). Pulse: "
        f"{result.pulse_width_s * 1e3:g} ms starting at {result.first_pulse_s:g} s from upright rest; "
        f"force F_d along the heading at the body's centre of mass, yaw torque tau_d about the vertical; "
        + ("with the loops of 7.1 and 7.2 respectively" if result.loops == "scenario" else
           "with the whole cascade (velocity and yaw-rate set points 0)")
        + f"; {result.recovery_s:g} s to recover after the pulse.")
    lines.append("")
    lines.append(f"- **upright**: no fall (|alpha| <= pi/2), finite, and |alpha| <= "
                 f"{result.upright_band_rad:g} rad, |theta_dot| <= {result.yaw_rate_band_rad_s:g} rad/s "
                 "at the end of the window;")
    lines.append("- **grounded**: upright, and no wheel's derived normal load below zero at any sample;")
    lines.append(f"- **grip**: grounded, and no wheel needing more than mu = {result.mu:g} times its load.")
    for k, v in result.notes.items():
        lines.append(f"- {k}: {v}")
    lines.append(f"- {result.runs} runs, {result.simulated_s:.0f} s simulated in {result.wall_s:.1f} s wall.")
    lines.append("")
    cols = [(k, c) for k in KINDS for c in result.criteria]
    head = ["torque limit per wheel [N m]"] + [
        f"{'F_d [N]' if k == 'force' else 'tau_d [N m]'} {c}" for k, c in cols]
    lines.append("| " + " | ".join(head) + " |")
    lines.append("|" + "---|" * len(head))
    bad = []
    for i, lim in enumerate(result.torque_limits_Nm):
        cells = [_limit_text(lim)]
        for k, c in cols:
            r = result.searches[(k, c)][i]
            cells.append(r.text + ("" if r.monotone_ok else " *"))
            if not r.monotone_ok:
                bad.append(f"{k} {c} at limit {_limit_text(lim)}")
        lines.append("| " + " | ".join(cells) + " |")
    lines.append("")
    lines.append(f"Paper's largest magnitudes: {PAPER_MAGNITUDES['force']:g} N (7.1) and "
                 f"{PAPER_MAGNITUDES['torque']:g} N m (7.2). `>= x`: x, the search's upper end, was survived.")
    lines.append("A yaw torque cannot tip the robot in pitch on this model (alpha = 0 stays invariant), so its "
                 "`upright` column is unbounded; its limits are a lifting or slipping wheel.")
    if result.loops == "scenario":
        lines.append("With 7.1's loops the forward speed is uncontrolled: the robot rolls on at the speed the pulse "
                     "leaves, which a limited motor can hold against the viscous friction only up to "
                     "v_max = tau_max r / c; so the survivable force grows in proportion to the torque limit.")
    if bad:
        lines.append("")
        lines.append("\\* survival was not monotone: some fraction (0.25, 0.5, 0.75) of the value failed "
                     "(" + "; ".join(bad) + "); the bisection's answer there is one threshold among several.")
    return "\n".join(lines) + "\n"


def write_limits_map(result: LimitsMap, out_dir: str | Path) -> list[Path]:
    """Write limits_map.png, limits_map.json and limits_map.md into ``out_dir``, all or nothing.

    The files are made in a temporary folder beside ``out_dir`` and moved in when all
    three exist.
    """
    out = Path(out_dir)
    parent = out.parent if out.parent.exists() else Path(tempfile.gettempdir())
    tmp = Path(tempfile.mkdtemp(prefix=".twddr-limits-", dir=parent))
    try:
        plot_limits_map(result, tmp / "limits_map.png")
        (tmp / "limits_map.json").write_text(json.dumps(result.as_dict(), indent=2, allow_nan=False) + "\n",
                                             encoding="utf-8")
        (tmp / "limits_map.md").write_text(format_limits_map_md(result), encoding="utf-8")
        out.mkdir(parents=True, exist_ok=True)
        written = []
        for f in sorted(tmp.iterdir()):
            shutil.move(str(f), str(out / f.name))
            written.append(out / f.name)
        return written
    finally:
        shutil.rmtree(tmp, ignore_errors=True)


# ---------------------------------------------------------------------------- CLI
PROG = "python -m twddr_gen.simulate.limits_map"


def parse_limits(text: str) -> tuple[float | None, ...]:
    """``"2,5,10,none"`` -> ``(2.0, 5.0, 10.0, None)``; ValueError with a one-line message."""
    items = [t.strip() for t in text.split(",")]
    if not text.strip() or any(not t for t in items):
        raise ValueError(f"--limits {text!r}: give comma-separated torque limits in N m, e.g. 2,5,10,none")
    out: list[float | None] = []
    for t in items:
        if t.lower() in ("none", "inf", "no"):
            out.append(None)
            continue
        try:
            v = float(t)
        except ValueError:
            raise ValueError(f"--limits: {t!r} is not a number; give torque limits in N m or none") from None
        if not (math.isfinite(v) and v > 0.0):
            raise ValueError(f"--limits: {t!r} must be a torque limit > 0 N m (or none for no limit)")
        out.append(v)
    return tuple(out)


def _parser() -> argparse.ArgumentParser:
    p = Parser(prog=PROG, description="Largest survivable force and yaw-torque impulse per motor torque limit.")
    p.add_argument("--params", metavar="F", help="robot parameter TOML file (default: Table 1, r = 0.05 m)")
    p.add_argument("--profile", metavar="NAME|F",
                   help="closed-loop profile (paper, recommended or a file): its gains and settings; "
                        "the torque limit is what the map varies")
    p.add_argument("--gains", metavar="F",
                   help="gain TOML file, overrides the profile's (default without a profile: designed for "
                        "the robot by twddr_gen.tune's design_gains)")
    p.add_argument("--out", default="out/limits", metavar="DIR", help="output folder (default out/limits)")
    p.add_argument("--limits", default=",".join(_limit_text(x) for x in DEFAULT_TORQUE_LIMITS_NM),
                   metavar="L1,L2,...", help="torque limits per wheel in N m, 'none' = no limit")
    p.add_argument("--recovery", type=float, default=DEFAULT_RECOVERY_S, metavar="S",
                   help=f"seconds after the pulse to recover (default {DEFAULT_RECOVERY_S:g})")
    p.add_argument("--tol", type=float, default=DEFAULT_REL_TOL, metavar="REL",
                   help=f"relative bisection tolerance (default {DEFAULT_REL_TOL:g})")
    p.add_argument("--quiet", action="store_true", help="no progress lines")
    return p


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point; returns the exit code (2 and one line on stderr for bad input)."""

    try:
        args = _parser().parse_args(argv)
    except UsageError as exc:
        return fail(PROG, str(exc))
    try:
        limits = parse_limits(args.limits)
    except ValueError as exc:
        return fail(PROG, str(exc))
    if not (math.isfinite(args.recovery) and args.recovery > 0.0):
        return fail(PROG, f"--recovery {args.recovery:g} must be a positive number of seconds")
    if not (math.isfinite(args.tol) and 0.0 < args.tol < 1.0):
        return fail(PROG, f"--tol {args.tol:g} must be a relative tolerance in (0, 1)")
    try:
        params, defaulted = load_params(args.params) if args.params else (DEFAULT, [])
        profile = load_profile(args.profile) if args.profile else None
        gains = load_gains(args.gains) if args.gains else (profile.settings.gains if profile else None)
    except (ParamsError, GainsError, ProfileError) as exc:
        return fail(PROG, str(exc))
    say = (lambda line: None) if args.quiet else (lambda line: print(line, file=sys.stderr, flush=True))
    if defaulted:
        say(f"{args.params}: {', '.join(defaulted)} not given, using Table 1's values")
    if gains is None:

        say("designing gains for the robot (twddr_gen.tune.design.design_gains, default targets) ...")
        t0 = time.perf_counter()
        design = design_gains(params, Targets())
        gains = design.gains
        gains_source = (f"designed by design_gains(params, Targets()) in {time.perf_counter() - t0:.0f} s"
                        f" ({'every target met' if design.met else 'NOT every target met'})")
    else:
        gains_source = str(args.gains) if args.gains else f"profile {profile.name!r}"
    g = gains
    gains_text = (f"{gains_source}: pitch ({g.pitch.kp:.4g}, {g.pitch.ki:.4g}, {g.pitch.kd:.4g}), "
                  f"velocity ({g.velocity.kp:.4g}, {g.velocity.ki:.4g}, {g.velocity.kd:.4g}), "
                  f"yaw rate ({g.yaw_rate.kp:.4g}, {g.yaw_rate.ki:.4g}, {g.yaw_rate.kd:.4g})")
    settings = profile.settings.replace(gains=gains) if profile else SimSettings(gains=gains)
    notes = {"gains": gains_text, "robot parameters": args.params or "Table 1 (r = 0.05 m)"}
    if profile is not None:
        notes["profile"] = f"{profile.name} (its other settings; the torque limit is varied)"
    result = limits_map(limits, settings, params, say, recovery_s=args.recovery, rel_tol=args.tol, notes=notes)
    write_limits_map(result, args.out)
    print(f"wrote limits_map.png, limits_map.json and limits_map.md to {args.out}/ "
          f"({result.runs} runs, {result.wall_s:.1f} s)")
    return 0


if __name__ == "__main__":
    sys.exit(main())

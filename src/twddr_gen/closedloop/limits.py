r"""The limits map: the largest single impulse the closed loop survives, per motor torque limit.

For each per-wheel motor torque limit :math:`\tau_{max}` (``None``: no limit) and each
disturbance of paper Section 7 (a force :math:`F_d` of 7.1's shape, a yaw torque
:math:`\tau_d` of 7.2's), :func:`limits_map` finds by bisection on the nonlinear model
the largest magnitude of **one** impulse that the closed loop survives. The experiment
and what "survives" means are :mod:`twddr_gen.closedloop.impulse`; the figure, the report and
the command are :mod:`twddr_gen.simulate.limits_map`. Nothing here plots or writes files.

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
0.018 kg m^2). About 12 runs per threshold, plus the probes below. The criteria of one
kind and limit share their runs (a run is the same whatever it is judged by).

Survival is symmetric in the sign of the impulse (:mod:`twddr_gen.closedloop.impulse`), so the
search uses positive magnitudes only (``signs=(1.0,)``). Pass ``signs=(1.0, -1.0)`` to
search both and take the worse anyway (a profile that breaks the symmetry would need it).

Bisection is valid only if survival is monotone in the magnitude (everything below the
threshold survives, everything above fails). Nothing guarantees that for a nonlinear
loop with saturation, so every search also re-runs ``probe_fractions`` (0.25, 0.5,
0.75) of the answer and records whether all of them survived (``monotone_ok``); the map
and its report say where one did not. The tests check monotonicity on more samples.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import Any, Callable, Sequence

from ..config.settings import SimSettings
from ..params import Params
from .bisection import DEFAULT_ABS_TOL, DEFAULT_REL_TOL, Bisection, bisect_threshold
from .impulse import (
    CRITERIA,
    DEFAULT_RECOVERY_S,
    DEFAULT_UPRIGHT_BAND_RAD,
    DEFAULT_YAW_RATE_BAND_RAD_S,
    KINDS,
    PAPER_MAGNITUDES,
    RunOutcome,
    check_criterion,
    check_kind,
    check_loops,
    impulse_run,
    judge,
    with_torque_limit,
)

__all__ = [
    "DEFAULT_TORQUE_LIMITS_NM",
    "DEFAULT_HI",
    "DEFAULT_REL_TOL",
    "DEFAULT_ABS_TOL",
    "DEFAULT_PROBES",
    "Bisection",
    "ImpulseSearch",
    "LimitsMap",
    "bisect_threshold",
    "find_survivable_impulse",
    "survivable_impulse",
    "limits_map",
    "limit_text",
]

#: Default torque limits of the map [N m] per wheel; ``None`` = no limit.
DEFAULT_TORQUE_LIMITS_NM: tuple[float | None, ...] = (2.0, 3.0, 5.0, 7.5, 10.0, 15.0, 20.0, 30.0, 50.0, None)

#: Default upper end of the search [N], [N m] (module docstring).
DEFAULT_HI: dict[str, float] = {"force": 2000.0, "torque": 200.0}

DEFAULT_PROBES: tuple[float, ...] = (0.25, 0.5, 0.75)  #: fractions of the answer re-run


def limit_text(limit: float | None) -> str:
    """A torque limit for tables and progress lines: ``"5"`` or ``"none"``."""
    return "none" if limit is None else f"{limit:g}"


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
        :math:`|\alpha|` [rad] and :math:`|\dot\theta|` [rad/s] at the end of the window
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
    check_kind(kind)
    check_criterion(criterion)
    check_loops(loops)
    limit = with_torque_limit(settings, torque_limit_Nm).actuator.torque_limit_Nm  # validated there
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
    # every limit validated by the settings object before the first run
    limits = tuple(with_torque_limit(s, x).actuator.torque_limit_Nm for x in torque_limits)
    if not limits:
        raise ValueError("torque_limits is empty; give at least one limit (N m) or None")
    check_loops(loops)
    crit = tuple(check_criterion(c) for c in criteria)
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
        say(f"limit {limit_text(lim):>5} N m: " + "; ".join(parts) + f" [{time.perf_counter() - t1:.2f} s]")
    wall = time.perf_counter() - t0
    return LimitsMap(
        torque_limits_Nm=limits, criteria=crit, searches={k: tuple(v) for k, v in found.items()},
        recovery_s=recovery_s, upright_band_rad=upright_band_rad, yaw_rate_band_rad_s=yaw_rate_band_rad_s,
        loops=loops, pulse_width_s=d.width_s,
        first_pulse_s=d.first_pulse_s, rel_tol=rel_tol, abs_tol=abs_tol, mu=s.mu, runs=runs,
        simulated_s=runs * run_s, wall_s=wall, notes=dict(notes or {}),
    )

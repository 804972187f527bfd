r"""The design targets checked on a full loop analysis, each as one line a reader can act on.

:func:`check_targets` reads a :class:`twddr_gen.linear.analysis.LoopAnalysis` and the
:class:`twddr_gen.config.targets.Targets` (defaults: PM >= 45 deg, GM >= 6 dB
both ways where they exist, Ms <= 2, crossover limit and ratio, pitch settling < 1 s,
sampled stability) and returns one :class:`TargetCheck` per target that applies.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from ..config.targets import Targets
from .analysis import LoopAnalysis

__all__ = ["TargetCheck", "check_targets"]


@dataclass(frozen=True)
class TargetCheck:
    """One target on one loop: ``text`` reads like "PM 52.1 deg >= 45"."""

    loop: str
    name: str
    ok: bool
    text: str
    violation: float = 0.0


def _fmt(x: float | None, digits: int = 3) -> str:
    if x is None:
        return "-"
    if isinstance(x, float) and not math.isfinite(x):
        return "inf" if x > 0 else ("-inf" if x < 0 else "nan")
    return f"{x:.{digits}g}"


def check_targets(a: LoopAnalysis, targets: Targets, pitch: LoopAnalysis | None = None) -> list[TargetCheck]:
    """Every target that applies to the analysed loop ``a``, checked on the real targets.

    ``pitch`` (the pitch analysis of the same gain set) is needed for the velocity
    loop's crossover-ratio target.
    """
    name = a.loop.name
    out: list[TargetCheck] = []
    m = a.margins_sampled if targets.sample_delay else a.margins
    nd = targets.delay_samples
    sfx = (f" (with T_s/2{f' + {nd} T_s' if nd else ''} delay)" if targets.sample_delay else "")
    need_internal = name == "velocity"
    stable = a.stable and (a.internally_stable or not need_internal)
    what = "closed-loop poles, Nyquist N = -P" + (", every internal mode" if need_internal else "")
    out.append(TargetCheck(name, "stable", stable, f"{'stable' if stable else 'unstable'} ({what})",
                           0.0 if stable else 1.0))
    if not a.stable:
        return out
    if not m.valid:
        out.append(TargetCheck(name, "phase margin", False,
                               f"|L| >= 1 at the Nyquist frequency pi/T_s: no margins{sfx}", 1.0))
        m = a.margins
    else:
        pm_ok = m.pm >= targets.pm_deg
        out.append(TargetCheck(name, "phase margin", pm_ok,
                               f"PM{sfx} {_fmt(m.pm)} deg (target >= {_fmt(targets.pm_deg)})",
                               max(0.0, (targets.pm_deg - m.pm) / targets.pm_deg)))
    if math.isfinite(m.gm_up):
        ok = m.gm_up_db >= targets.gm_db
        out.append(TargetCheck(name, "gain margin up", ok, f"GM up{sfx} {_fmt(m.gm_up_db)} dB (target >= {_fmt(targets.gm_db)})",
                               max(0.0, (targets.gm_db - m.gm_up_db) / targets.gm_db)))
    down = m.gm_down_db
    if down is not None:
        ok = down <= -targets.gm_db
        out.append(TargetCheck(name, "gain margin down", ok,
                               f"GM down{sfx} {_fmt(down)} dB (target <= {_fmt(-targets.gm_db)})",
                               max(0.0, (targets.gm_db + down) / targets.gm_db)))
    ok = m.ms <= targets.ms
    out.append(TargetCheck(name, "peak sensitivity", ok, f"Ms{sfx} {_fmt(m.ms)} (target <= {_fmt(targets.ms)})",
                           max(0.0, (m.ms - targets.ms) / targets.ms)))
    wc = a.margins.crossover
    lim = targets.crossover_limit_for(name)
    ok = (not math.isfinite(wc)) or wc <= lim
    out.append(TargetCheck(name, "crossover limit", ok,
                           f"crossover {_fmt(wc)} rad/s (target <= {_fmt(lim)})", max(0.0, math.log(wc / lim))
                           if math.isfinite(wc) else 0.0))
    ok = a.sampled_radius < 1.0
    out.append(TargetCheck(name, "sampled stability", ok,
                           f"sampled at {a.sample_time_s * 1e3:g} ms: max |z| {a.sampled_radius:.6f} (target < 1)",
                           max(0.0, a.sampled_radius - 1.0)))
    if name == "pitch":
        ts = a.step.settling_time if a.step else math.nan
        ok = math.isfinite(ts) and ts < targets.pitch_settling_s
        out.append(TargetCheck(name, "pitch settling", ok,
                               f"settling {_fmt(ts)} s (target < {_fmt(targets.pitch_settling_s)})",
                               max(0.0, (ts - targets.pitch_settling_s) / targets.pitch_settling_s)
                               if math.isfinite(ts) else 1.0))
    if name == "velocity" and pitch is not None and pitch.stable:
        wp = pitch.margins.lowest_crossover
        ratio = wp / wc if (math.isfinite(wc) and wc > 0) else math.inf
        ok = ratio >= targets.crossover_ratio
        out.append(TargetCheck(name, "crossover ratio", ok,
                               f"pitch/velocity crossover ratio {_fmt(ratio)} (target >= {_fmt(targets.crossover_ratio)})",
                               max(0.0, math.log(targets.crossover_ratio / ratio)) if ratio > 0 else 1.0))
    return out

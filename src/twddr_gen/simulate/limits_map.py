r"""``python -m twddr_gen.simulate.limits_map``: the limits map's figure, report and command.

The map itself, the largest single impulse the closed loop survives per motor torque
limit, is computed by :func:`twddr_gen.closedloop.limits.limits_map` (the experiment and the
survival criteria: :mod:`twddr_gen.closedloop.impulse`; the bisection: :mod:`twddr_gen.closedloop.bisection`).
This module draws it (:func:`plot_limits_map`), writes it as markdown and JSON
(:func:`format_limits_map_md`, :func:`write_limits_map`) and is the command. The names of
the computation are re-exported here for the scripts that import them from this module.

Command line::

    python -m twddr_gen.simulate.limits_map [--params F] [--profile P] [--gains F] [--out DIR]
                                            [--limits 2,3,5,...,none] [--recovery S]
                                            [--tol REL] [--quiet]

writes ``limits_map.png``, ``limits_map.json`` and ``limits_map.md`` into DIR (default
``out/limits``), all at once (:func:`twddr_gen.core.output.output_folder`). Without
``--gains`` or ``--profile`` the gains are designed for the robot with
:func:`twddr_gen.linear.design.design_gains` and default targets. Bad input: one line on
stderr, exit code 2, nothing written.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from pathlib import Path
from typing import Sequence

from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from matplotlib.ticker import FixedLocator, NullLocator

from ..core.errors import TwddrError
from ..core.cli import Parser, UsageError, command, fail
from ..core.output import OutputError, check_output_folder, output_folder
from ..config.gains import load_gains
from ..config.profiles import load_profile
from ..config.settings import SimSettings
from ..core.schema import SettingError
from ..config.targets import Targets
from ..linear.design import design_gains
from ..params import DEFAULT, load_params
from ..closedloop.bisection import DEFAULT_ABS_TOL, DEFAULT_REL_TOL, Bisection, bisect_threshold
from ..closedloop.impulse import (
    CRITERIA,
    DEFAULT_RECOVERY_S,
    DEFAULT_UPRIGHT_BAND_RAD,
    DEFAULT_YAW_RATE_BAND_RAD_S,
    KINDS,
    LOOPS,
    PAPER_MAGNITUDES,
    RunOutcome,
    impulse_run,
    judge,
    with_torque_limit,
)
from ..closedloop.limits import (
    DEFAULT_HI,
    DEFAULT_PROBES,
    DEFAULT_TORQUE_LIMITS_NM,
    ImpulseSearch,
    LimitsMap,
    find_survivable_impulse,
    limit_text,
    limits_map,
    survivable_impulse,
)

__all__ = [
    # the computation (twddr_gen.closedloop.impulse, .bisection, .limits), re-exported
    "KINDS",
    "CRITERIA",
    "DEFAULT_TORQUE_LIMITS_NM",
    "DEFAULT_HI",
    "DEFAULT_PROBES",
    "DEFAULT_RECOVERY_S",
    "DEFAULT_REL_TOL",
    "DEFAULT_ABS_TOL",
    "DEFAULT_UPRIGHT_BAND_RAD",
    "DEFAULT_YAW_RATE_BAND_RAD_S",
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
    # this module
    "plot_limits_map",
    "format_limits_map_md",
    "write_limits_map",
    "parse_limits",
    "main",
]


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
        cells = [limit_text(lim)]
        for k, c in cols:
            r = result.searches[(k, c)][i]
            cells.append(r.text + ("" if r.monotone_ok else " *"))
            if not r.monotone_ok:
                bad.append(f"{k} {c} at limit {limit_text(lim)}")
        lines.append("| " + " | ".join(cells) + " |")
    lines.append("")
    lines.append(f"Paper's largest magnitudes: {PAPER_MAGNITUDES['force']:g} N (7.1) and "
                 f"{PAPER_MAGNITUDES['torque']:g} N m (7.2). `>= x`: x, the search's upper end, was survived.")
    lines.append("A yaw torque cannot tip the robot in pitch on this roll-free model (alpha = 0 stays invariant), so its "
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
    """Write limits_map.png, limits_map.json and limits_map.md into ``out_dir``, all at once.

    Through :func:`twddr_gen.core.output.output_folder`: the files are made in a temporary
    folder beside ``out_dir``, which replaces ``out_dir`` when all three exist (other
    files in ``out_dir`` are kept); on any error ``out_dir`` is left as it was.

    Returns
    -------
    list of Path
        The three files, in ``out_dir``.
    """
    out = Path(out_dir)
    with output_folder(out, keep_others=True) as tmp:
        plot_limits_map(result, tmp / "limits_map.png")
        (tmp / "limits_map.json").write_text(json.dumps(result.as_dict(), indent=2, allow_nan=False) + "\n",
                                             encoding="utf-8")
        (tmp / "limits_map.md").write_text(format_limits_map_md(result), encoding="utf-8")
        names = sorted(p.name for p in tmp.iterdir())
    return [out / n for n in names]


# ---------------------------------------------------------------------------- CLI
PROG = "python -m twddr_gen.simulate.limits_map"


def parse_limits(text: str) -> tuple[float | None, ...]:
    """``"2,5,10,none"`` -> ``(2.0, 5.0, 10.0, None)``; ValueError with a one-line message.

    Each number is checked by the settings object (:func:`~twddr_gen.closedloop.impulse.with_torque_limit`,
    :class:`~twddr_gen.controllers.cascade.ActuatorLimits`), whose message is passed on.
    """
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
        try:
            out.append(with_torque_limit(SimSettings(), v).actuator.torque_limit_Nm)
        except SettingError as exc:
            raise ValueError(f"--limits {t}: {exc}") from None
    return tuple(out)


def _parser() -> argparse.ArgumentParser:
    p = Parser(prog=PROG, description="Largest survivable force and yaw-torque impulse per motor torque limit.")
    p.add_argument("--params", metavar="F", help="robot parameter TOML file (default: Table 1, r = 0.05 m)")
    p.add_argument("--profile", metavar="NAME|F",
                   help="closed-loop profile (paper, recommended or a file): its gains and settings; "
                        "the torque limit is what the map varies")
    p.add_argument("--gains", metavar="F",
                   help="gain TOML file, overrides the profile's (default without a profile: designed for "
                        "the robot by twddr_gen.linear.design.design_gains)")
    p.add_argument("--out", default="out/limits", metavar="DIR", help="output folder (default out/limits)")
    p.add_argument("--limits", default=",".join(limit_text(x) for x in DEFAULT_TORQUE_LIMITS_NM),
                   metavar="L1,L2,...", help="torque limits per wheel in N m, 'none' = no limit")
    p.add_argument("--recovery", type=float, default=DEFAULT_RECOVERY_S, metavar="S",
                   help=f"seconds after the pulse to recover (default {DEFAULT_RECOVERY_S:g})")
    p.add_argument("--tol", type=float, default=DEFAULT_REL_TOL, metavar="REL",
                   help=f"relative bisection tolerance (default {DEFAULT_REL_TOL:g})")
    p.add_argument("--quiet", action="store_true", help="no progress lines")
    return p


@command(PROG)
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
    if not (math.isfinite(args.recovery) and 0.0 < args.recovery <= 600.0):
        return fail(PROG, f"--recovery {args.recovery:g} must be a number of seconds in (0, 600]")
    if not (math.isfinite(args.tol) and 1e-6 <= args.tol < 1.0):
        return fail(PROG, f"--tol {args.tol:g} must be a relative tolerance in [1e-06, 1)")
    try:
        check_output_folder(args.out)
    except OutputError as exc:
        return fail(PROG, f"--out {exc}")
    try:
        params, defaulted = load_params(args.params) if args.params else (DEFAULT, [])
        profile = load_profile(args.profile) if args.profile else None
        gains = load_gains(args.gains) if args.gains else (profile.settings.gains if profile else None)
    except TwddrError as exc:
        return fail(PROG, str(exc))
    say = (lambda line: None) if args.quiet else (lambda line: print(line, file=sys.stderr, flush=True))
    if defaulted:
        say(f"{args.params}: {', '.join(defaulted)} not given, using Table 1's values")
    if gains is None:
        say("designing gains for the robot (twddr_gen.linear.design.design_gains, default targets) ...")
        t0 = time.perf_counter()
        design = design_gains(params, Targets())
        gains = design.gains
        gains_source = (f"designed by design_gains(params, Targets()) in {time.perf_counter() - t0:.0f} s"
                        f" ({'every target met' if design.met else 'NOT every target met'})")
    else:
        gains_source = str(args.gains) if args.gains else f"profile {profile.name!r}" if profile else "given"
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

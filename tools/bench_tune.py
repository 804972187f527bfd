"""``python -m tools.bench_tune``: how long the gain design takes, and where its time goes.

It prints:

1. the wall time of ``python -m twddr_gen.tune`` on Table 1 and of a short robust design of
   the ``recommended`` profile (``--profile recommended --robust-samples 0 --pool-samples 8
   --check-samples 8 --workers 1``), each in a fresh process, best and median of ``--runs``
   alternated runs, with the CPU time the hypervisor stole meanwhile;
2. for one run of each under cProfile (in this process): the share of the command's time in
   each part (the baseline analysis, the design's candidate evaluations and within them the
   loops' construction, the frequency-domain checks, the time responses and the sampled check,
   the final analyses, the check draws, the report), and deterministic counts that do not drift
   with the host: cost evaluations, python-control objects built, frequency-response
   evaluations, modal decompositions, sampled closed loops.

Shares are of the profiled run (the profiler slows small calls more than large ones); the
counts are exact. ``--save`` (``make bench-tune``) saves the wall times to ``docs/bench/tune.json``
(:mod:`tools.benchdata`).

Usage::

    python -m tools.bench_tune [--runs N] [--no-robust] [--no-profile] [--save]
"""

from __future__ import annotations

import argparse
import cProfile
import pstats
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any, Sequence

from twddr_gen.linear.design import _Evaluator
from twddr_gen.tune.__main__ import main as tune_main
from .benchdata import Figure, save
from .hoststat import StealMeter

#: What the designs aim at [s], by case: Table 1 within 5 s.
TARGETS_S = {0: 5.0}

TABLE1_ARGS: tuple[str, ...] = ()
SHORT_ROBUST_ARGS: tuple[str, ...] = ("--profile", "recommended", "--robust-samples", "0", "--pool-samples", "8",
                                      "--check-samples", "8", "--workers", "1")

#: One model's parts of a candidate (``_Evaluator``'s methods, not the robust design's methods of
#: the same names that combine them), by their code's first line.
_EVALUATOR_PARTS: tuple[tuple[str, str, int], ...] = tuple(
    ("linear/design.py", f.__name__, f.__code__.co_firstlineno)
    for f in (_Evaluator.pitch_part, _Evaluator.velocity_part, _Evaluator.yaw_part))

#: Parts of a tune run: (label, functions as (file suffix, name)); a function's time is counted
#: only where its caller is outside the part, so a part never counts itself twice.
PARTS: tuple[tuple[str, tuple[tuple[Any, ...], ...]], ...] = (
    ("candidate evaluations (the search: each model's parts)", _EVALUATOR_PARTS),
    ("  loops built (PID x plant, the velocity plant's transfer function)",
     (("linear/analysis.py", "loop_transfer_function"), ("linear/transfer.py", "transfer_function"),
      ("linear/transfer.py", "loop_coefficients"), ("linear/transfer.py", "plant_coefficients"))),
    ("  closed-loop poles", (("linear/transfer.py", "closed_loop_poles"),)),
    ("  frequency responses and margins", (("linear/design.py", "_freq"),)),
    ("  time responses (modal steps, ITAE, settling)", (("linear/design.py", "_time_costs"),
                                                       ("linear/response.py", "step_metrics"))),
    ("  sampled closed loop", (("linear/design.py", "_sampled"),)),
    ("full analyses (analyse_loop: baseline, designed, design models, check draws)",
     (("linear/analysis.py", "analyse_loop"),)),
    ("  of which the check of the design models and the check draws", (("linear/design.py", "check_models"),)),
    ("7.1 closed-loop check and input-loop section", (("tune/report.py", "closed_loop_71_section"),
                                                     ("tune/input_loop_report.py", "input_loop_section"))),
    ("report (figures, report.md)", (("tune/__init__.py", "write_outputs"),)),
    ("python-control objects built, wherever (TransferFunction, StateSpace; inside the parts above)",
     (("control/xferfcn.py", "__init__"), ("control/statesp.py", "__init__"))),
)

#: Deterministic counts: (label, functions whose calls are summed).
COUNTS: tuple[tuple[str, tuple[tuple[Any, ...], ...]], ...] = (
    ("candidate evaluations (pitch, velocity, yaw parts)", PARTS[0][1]),
    ("python-control TransferFunction objects built", (("control/xferfcn.py", "__init__"),)),
    ("python-control StateSpace objects built", (("control/statesp.py", "__init__"),)),
    ("frequency responses the margins evaluate (loop_response)", (("linear/margins.py", "loop_response"),)),
    ("python-control frequency responses (TransferFunction, StateSpace __call__)",
     (("control/xferfcn.py", "__call__"), ("control/statesp.py", "__call__"))),
    ("margin searches (loop_margins)", (("linear/margins.py", "loop_margins"),)),
    ("modal decompositions (ModalResponse)", (("linear/response.py", "__init__"),)),
    ("sampled closed loops (sampled_closed_loop)", (("linear/sampled.py", "sampled_closed_loop"),)),
)


def _command(args: Sequence[str], out: Path) -> list[str]:
    return [sys.executable, "-m", "twddr_gen.tune", *args, "--out", str(out), "--quiet"]


def _walls(cases: Sequence[tuple[str, Sequence[str]]], runs: int) -> dict[str, list[float]]:
    walls: dict[str, list[float]] = {label: [] for label, _ in cases}
    with tempfile.TemporaryDirectory() as tmp:
        for _ in range(runs):  # alternated: a busy spell of the host slows both alike
            for label, args in cases:
                t0 = time.perf_counter()
                subprocess.run(_command(args, Path(tmp) / "out"), check=True)
                walls[label].append(time.perf_counter() - t0)
    return walls


def _matches(key: tuple[str, int, str], funcs: Sequence[tuple[Any, ...]]) -> bool:
    """``key`` (pstats: file, line, name) is one of ``funcs`` ((file suffix, name) or (file suffix,
    name, first line))."""
    return any(key[0].replace("\\", "/").endswith(f[0]) and key[2] == f[1] and (len(f) < 3 or key[1] == f[2])
               for f in funcs)


def _part_seconds(stats: dict[Any, Any], funcs: Sequence[tuple[Any, ...]]) -> float:
    """Cumulative time of ``funcs`` over the calls from outside them (a call from a frame the
    profiler did not see start has no caller: it counts whole)."""
    total = 0.0
    for key, (_, _, _, cumulative, callers) in stats.items():
        if _matches(key, funcs):
            total += (sum(edge[3] for caller, edge in callers.items() if not _matches(caller, funcs))
                      if callers else cumulative)
    return total


def _calls(stats: dict[Any, Any], funcs: Sequence[tuple[Any, ...]]) -> int:
    return sum(v[1] for key, v in stats.items() if _matches(key, funcs))


def profile_lines(args: Sequence[str]) -> list[str]:
    """One run of ``python -m twddr_gen.tune ARGS`` under cProfile: shares and counts."""
    with tempfile.TemporaryDirectory() as tmp:
        prof = cProfile.Profile()
        prof.enable()
        code = tune_main([*args, "--out", str(Path(tmp) / "out"), "--quiet"])
        prof.disable()
    stats = pstats.Stats(prof).stats  # type: ignore[attr-defined]
    total = sum(v[2] for v in stats.values())
    lines = [f"  exit code {code}; shares of the profiled run's time:"]
    for label, funcs in PARTS:
        lines.append(f"    {label:78s} {100.0 * _part_seconds(stats, funcs) / total:5.1f} %")
    lines.append("  counts (deterministic):")
    for label, funcs in COUNTS:
        lines.append(f"    {label:78s} {_calls(stats, funcs):9d}")
    return lines


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point; returns the exit code."""
    ap = argparse.ArgumentParser(prog="python -m tools.bench_tune", description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=3, help="fresh-process runs of each command (default 3)")
    ap.add_argument("--no-robust", action="store_true", help="Table 1 only (no short robust design)")
    ap.add_argument("--no-profile", action="store_true", help="skip the cProfile shares and counts")
    ap.add_argument("--save", action="store_true", help="save the wall times to docs/bench/tune.json (tools.benchdata)")
    args = ap.parse_args(argv)
    cases: list[tuple[str, Sequence[str]]] = [("python -m twddr_gen.tune (Table 1)", TABLE1_ARGS)]
    if not args.no_robust:
        cases.append(("short robust design of recommended (" + " ".join(SHORT_ROBUST_ARGS[2:]) + ")",
                      SHORT_ROBUST_ARGS))
    if args.runs > 0:
        print(f"wall time, fresh processes, {args.runs} alternated run(s) each:")
        with StealMeter() as steal:
            walls = _walls(cases, args.runs)
        for label, w in walls.items():
            print(f"  {label:70s} best {min(w):7.2f} s, median {statistics.median(w):7.2f} s (n={len(w)})")
        print(steal.line())
        if args.save:
            figures = [Figure(f"case{i}_s", label, "s", w, target=TARGETS_S.get(i))
                       for i, (label, w) in enumerate(walls.items())]
            save("tune", "The gain design (`make bench-tune`)", "make bench-tune", figures,
                 steal_percent=steal.percent,
                 notes=["Fresh processes, alternated; where the time goes: `python -m tools.bench_tune` prints the "
                        "cProfile shares and the counts (docs/performance.md explains them)."])
    if not args.no_profile:
        for label, cargs in cases:
            print(f"cProfile of one run: {label}")
            for line in profile_lines(cargs):
                print(line)
    return 0


if __name__ == "__main__":
    sys.exit(main())

"""``python -m tools.bench_robust`` (``make bench-robust``): the study's speed.

1000 runs of 7.1 (10 s simulated each) with the ``recommended`` profile at nominal
parameters through a LocalCluster of one worker per core: the study's own wall time
(``summary.json``'s ``study.wall_s``: planning, running, gathering; not the cluster's
start-up), the cost of one run in a worker, and the scheduling overhead (the wall time
beyond the runs' own time divided over the workers); then, unless ``--no-python``, the same
study once with every run in the Python loop (the reference), and whether its rows give the
compiled loop's outcomes. With ``--save`` (``make bench-robust``) the figures go to
``docs/bench/robust.json`` (:mod:`tools.benchdata`).
"""

from __future__ import annotations

import argparse
import os
import statistics
import time
from typing import Sequence

from .benchdata import Figure, save
from .hoststat import StealMeter
from twddr_gen.config.profiles import load_profile
from twddr_gen.config.uncertainty import NO_UNCERTAINTY
from twddr_gen.params import DEFAULT
from twddr_gen.closedloop.study import plan_runs, run_chunk, run_chunk_python_loop
from twddr_gen.robust.execute import execute

__all__ = ["main"]

#: The study's wall time the project aims at [s].
TARGET_S = 2.0


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point; prints the figures; returns 0."""
    ap = argparse.ArgumentParser(prog="python -m tools.bench_robust", description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=1000, help="runs of 7.1 (default 1000)")
    ap.add_argument("--workers", type=int, default=os.cpu_count() or 1, help="LocalCluster workers")
    ap.add_argument("--repeat", type=int, default=3, help="studies timed (default 3)")
    ap.add_argument("--no-python", action="store_true", help="skip the study in the Python loop (the slow one)")
    ap.add_argument("--save", action="store_true", help="save the figures to docs/bench/robust.json")
    args = ap.parse_args(argv)
    settings = load_profile("recommended").settings
    t0 = time.perf_counter()
    runs = plan_runs(["7.1"], args.runs, 0, NO_UNCERTAINTY, DEFAULT)
    plan_s = time.perf_counter() - t0
    one = run_chunk(runs[:20], settings)
    per_run = statistics.median(r["wall_s"] for r in one)
    walls, busy = [], []
    with StealMeter() as steal:
        for _ in range(max(1, args.repeat)):
            res = execute(runs, settings, workers=args.workers)
            walls.append(plan_s + res.wall_s)
            busy.append(sum(r["wall_s"] for r in res.rows))
    best = min(walls)
    i = walls.index(best)
    overhead = best - busy[i] / res.workers
    print(f"{args.runs} runs of 7.1 (recommended profile, nominal robot) on {res.workers} workers "
          f"({res.chunks} chunks): study wall {best:.2f} s best, {statistics.median(walls):.2f} s median of "
          f"{len(walls)} (targets: 10 s, and the stricter 2 s)")
    print(f"one run in a worker: {1e3 * busy[i] / len(res.rows):.1f} ms (in this process alone: "
          f"{1e3 * per_run:.1f} ms); planning {1e3 * plan_s:.0f} ms; wall beyond the runs' own time per "
          f"worker: {overhead:.2f} s ({1e3 * overhead / res.chunks:.1f} ms per chunk)")
    print(steal.line().strip())
    what = f"{args.runs} runs of 7.1 (recommended, nominal robot), LocalCluster of {res.workers} workers"
    figures = [
        Figure("study_s", f"{what}: study wall", "s", walls, target=TARGET_S,
               how="summary.json's study.wall_s: planning, running, gathering (not the cluster's start-up)"),
        Figure("run_in_worker_ms", "one run of 7.1 in a worker (the whole loop in C, in batch calls)", "ms",
               [1e3 * b / len(res.rows) for b in busy]),
        Figure("run_alone_ms", "one run of 7.1 in this process", "ms", [1e3 * r["wall_s"] for r in one])]
    if not args.no_python:
        py = execute(runs, settings, workers=args.workers, task=run_chunk_python_loop)
        same = [r["fell"] for r in py.rows] == [r["fell"] for r in res.rows]
        alpha = max(abs(a["max_abs_alpha_rad"] - b["max_abs_alpha_rad"]) for a, b in zip(py.rows, res.rows))
        print(f"the same study in the Python loop (the reference): study wall {plan_s + py.wall_s:.2f} s, "
              f"{1e3 * sum(r['wall_s'] for r in py.rows) / len(py.rows):.1f} ms a run in a worker; "
              f"{'the same' if same else 'DIFFERENT'} outcomes, "
              + ("every run's max |alpha| the compiled loop's to the rows' 4 decimals" if alpha == 0.0 else
                 f"max |alpha| per run within {alpha:.1g} rad of the compiled loop's"))
        figures.append(Figure("study_python_loop_s", f"{what}: study wall, every run in the Python loop", "s",
                              [plan_s + py.wall_s], how="the reference loop; the same outcomes run for run"))
    if args.save:
        save("robust", "Robustness studies through Dask (`make bench-robust`)", "make bench-robust", figures,
             steal_percent=steal.percent)
    return 0


if __name__ == "__main__":  # LocalCluster spawns its workers: the guard is required
    raise SystemExit(main())

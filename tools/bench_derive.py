"""``python -m tools.bench_derive`` (``make bench-derive``): ``make derive`` from scratch.

Each run is ``python -m derive --out TMP`` in a new process, so SymPy's import and every
stage count. With ``--save`` the times go to ``docs/bench/derive.json`` (:mod:`tools.benchdata`).
"""

from __future__ import annotations

import argparse
import statistics
import subprocess
import sys
import tempfile
import time
from typing import Sequence

from .benchdata import ROOT, Figure, save
from .hoststat import StealMeter

#: The time ``make derive`` from scratch aims at [s].
TARGET_S = 10.0


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point; prints each run's time; returns 0."""
    ap = argparse.ArgumentParser(prog="python -m tools.bench_derive", description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=5, help="derivations timed (default 5)")
    ap.add_argument("--save", action="store_true", help="save the times to docs/bench/derive.json")
    args = ap.parse_args(argv)
    times = []
    with StealMeter() as steal:
        for i in range(max(1, args.runs)):
            with tempfile.TemporaryDirectory() as tmp:
                t0 = time.perf_counter()
                subprocess.run([sys.executable, "-m", "derive", "--out", tmp], cwd=ROOT, check=True,
                               stdout=subprocess.DEVNULL)
                times.append(time.perf_counter() - t0)
            print(f"run {i + 1}: {times[-1]:.2f} s", flush=True)
    print(f"make derive from scratch: median {statistics.median(times):.2f} s, min {min(times):.2f} s "
          f"over {len(times)} runs")
    print(steal.line().strip())
    if args.save:
        save("derive", "The derivation (`make bench-derive`)", "make bench-derive",
             [Figure("derive_s", "`make derive` from scratch (torque and motor models, the MJCF), a fresh process each",
                     "s", times, target=TARGET_S)], steal_percent=steal.percent)
    return 0


if __name__ == "__main__":
    sys.exit(main())

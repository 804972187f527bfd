"""``python -m tools.bench_commands`` (``make bench-commands``): the commands a user waits for.

Times, each in a fresh process from the repository's root, ``--repeat`` times each (the
slow ones fewer: see :data:`COMMANDS`): ``make test`` (the fast tier), ``make test-all``,
``make demo`` (from an empty ``out/``), ``python -m twddr_gen.tune`` on Table 1 and
``python -m twddr_gen.tune --profile recommended`` (the robust design). Wall times with the
CPU time of the command and its children beside them (user + system, ``getrusage``: a
figure that does not count the time the host gave to others). The counters of the
instructions retired are not available in this virtual machine (``perf stat``: not
supported), so no deterministic count stands beside these. With ``--save`` the figures go
to ``docs/bench/cmd_NAME.json`` (:mod:`tools.benchdata`); the README and the manual quote
them from there.
"""

from __future__ import annotations

import argparse
import os
import resource
import shutil
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Sequence

from . import benchdata
from .benchdata import ROOT, Figure, save
from .hoststat import StealMeter

#: The test that checks the benchmarks page against the records (left out of the timed test runs).
PAGE_CHECK = "tests/test_bench.py::test_the_benchmarks_page_and_every_quoted_figure_are_what_the_records_give"


@dataclass(frozen=True)
class Command:
    name: str
    label: str
    argv: tuple[str, ...]
    runs: int  #: how many times by default (a long command fewer)
    target_s: float | None = None
    fresh_out: bool = False  #: start from an empty out/ (make demo)


#: What is timed, in the page's order; ``{out}`` is a fresh temporary folder.
COMMANDS: tuple[Command, ...] = (
    Command("make_test", "`make test` (the fast tier, coverage, 2 workers)", ("make", "test"), 3, 120.0),
    Command("make_test_all", "`make test-all` (both tiers, 2 workers)", ("make", "test-all"), 1, 600.0),
    Command("make_demo", "`make demo` (from an empty out/)", ("make", "demo"), 1, 60.0, fresh_out=True),
    Command("tune_table1", "`python -m twddr_gen.tune` (Table 1)",
            (sys.executable, "-m", "twddr_gen.tune", "--out", "{out}", "--quiet"), 3),
    Command("tune_recommended", "`python -m twddr_gen.tune --profile recommended` (the robust design)",
            (sys.executable, "-m", "twddr_gen.tune", "--profile", "recommended", "--out", "{out}", "--quiet"), 1,
            30.0),
)


def _children_cpu_s() -> float:
    ru = resource.getrusage(resource.RUSAGE_CHILDREN)
    return ru.ru_utime + ru.ru_stime


def time_command(cmd: Command) -> tuple[float, float]:
    """``(wall, cpu)`` seconds of one run of ``cmd``; raises CalledProcessError if it fails."""
    with tempfile.TemporaryDirectory() as tmp:
        argv = [a.replace("{out}", str(Path(tmp) / "out")) for a in cmd.argv]
        if cmd.fresh_out:
            shutil.rmtree(ROOT / "out", ignore_errors=True)
        # While this bench rewrites the records, the suite's check that the pages match them would
        # see them half-written: the timed test runs leave out that one test (it takes milliseconds).
        env = dict(os.environ, PYTEST_ADDOPTS=(os.environ.get("PYTEST_ADDOPTS", "") + f" --deselect {PAGE_CHECK}").strip())
        cpu0 = _children_cpu_s()
        t0 = time.perf_counter()
        subprocess.run(argv, cwd=ROOT, check=True, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, env=env)
        return time.perf_counter() - t0, _children_cpu_s() - cpu0


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point; prints each run; returns 0 (1 if a command failed)."""
    ap = argparse.ArgumentParser(prog="python -m tools.bench_commands", description=__doc__.splitlines()[0])
    ap.add_argument("--only", metavar="NAMES", help="comma-separated names to time (default: all): "
                    + ", ".join(c.name for c in COMMANDS))
    ap.add_argument("--repeat", type=int, metavar="N", help="runs of each (default: each command's own)")
    ap.add_argument("--save", action="store_true", help="save each command's figures to docs/bench/cmd_NAME.json")
    args = ap.parse_args(argv)
    chosen = list(COMMANDS)
    if args.only:
        names = {n.strip() for n in args.only.split(",")}
        unknown = names - {c.name for c in COMMANDS}
        if unknown:
            print(f"python -m tools.bench_commands: error: --only {', '.join(sorted(unknown))}: not a command; "
                  f"valid: {', '.join(c.name for c in COMMANDS)}", file=sys.stderr)
            return 2
        chosen = [c for c in COMMANDS if c.name in names]
    for cmd in chosen:
        walls, cpus = [], []
        with StealMeter() as steal:
            for i in range(args.repeat or cmd.runs):
                try:
                    wall, cpu = time_command(cmd)
                except subprocess.CalledProcessError as exc:
                    tail = (exc.stderr or b"").decode(errors="replace").strip().splitlines()[-3:]
                    print(f"{cmd.label}: FAILED (exit {exc.returncode}): {' | '.join(tail)}", file=sys.stderr)
                    return 1
                walls.append(wall)
                cpus.append(cpu)
                print(f"{cmd.label}: run {i + 1}: {wall:.1f} s wall, {cpu:.1f} s CPU", flush=True)
        print(steal.line().strip())
        if args.save:
            save(f"cmd_{cmd.name}", cmd.label, " ".join(a if a != sys.executable else "python" for a in cmd.argv)
                 .replace("{out}", "TMP"),
                 [Figure("wall_s", "wall time", "s", walls, target=cmd.target_s),
                  Figure("cpu_s", "CPU time of the command and its children (user + system)", "s", cpus)],
                 steal_percent=steal.percent)
            benchdata.main([])  # the page and the quoted figures follow each record at once
    return 0


if __name__ == "__main__":
    sys.exit(main())

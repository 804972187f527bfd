"""Benchmarks as data: each bench saves its figures, and ``docs/benchmarks.md`` is written from them.

Every benchmark (``make bench``, ``bench-derive``, ``bench-robust``, ``bench-commands``) ends
by :func:`save`-ing its record (one per command for ``bench-commands``), ``docs/bench/<bench>.json``: the machine (CPU model, cores,
Python, NumPy), the date, the commit, the host's load and the CPU time its hypervisor stole
while the bench ran, and each figure with all its samples, so that the page gives the
minimum, median and maximum, and the deterministic count (instructions, from callgrind)
beside the wall times where there is one. ``python -m tools.benchdata`` writes
``docs/benchmarks.md`` from the records and fills the figures that other pages quote:
a page names one as ``<!-- bench KEY STAT -->TEXT<!-- /bench -->`` (``KEY`` a figure's
``bench.name``, ``STAT`` one of ``min``, ``median``, ``max``, ``range``, ``instructions``), and ``TEXT`` is
rewritten from the record. ``--check`` writes nothing and fails (exit 1) where a page is
not what the records give: no measured figure is typed by hand.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import platform
import re
import statistics
import subprocess
import sys
from dataclasses import asdict, dataclass, field
from datetime import datetime, timezone
from pathlib import Path
from typing import Any, Sequence

__all__ = ["Figure", "Record", "machine", "save", "load", "fmt", "fmt_range", "quote", "render_page", "fill_markers", "main"]

ROOT = Path(__file__).resolve().parents[1]
DATA = ROOT / "docs" / "bench"
PAGE = ROOT / "docs" / "benchmarks.md"
#: The pages whose quoted figures are filled from the records.
QUOTING = ("README.md", "docs/*.md")
STATS = ("min", "median", "max", "range", "instructions")
MARKER = re.compile(r"<!-- bench (?P<key>[\w.-]+) (?P<stat>\w+) -->(?P<text>.*?)<!-- /bench -->", re.S)


@dataclass
class Figure:
    """One measured figure: every sample of it, and how to read it.

    ``better`` is ``"lower"`` (a time) or ``"higher"`` (a rate); ``instructions`` the
    deterministic count of the same work where one was taken (callgrind); ``target`` the
    figure the project aims at (compared with the best sample), if any.
    """

    name: str
    label: str
    unit: str
    samples: list[float]
    better: str = "lower"
    instructions: float | None = None
    target: float | None = None
    how: str = ""

    def __post_init__(self) -> None:
        if not self.samples or not all(math.isfinite(s) for s in self.samples):
            raise ValueError(f"figure {self.name}: samples must be finite and at least one, got {self.samples!r}")
        if self.better not in ("lower", "higher"):
            raise ValueError(f"figure {self.name}: better must be 'lower' or 'higher', got {self.better!r}")

    @property
    def best(self) -> float:
        return min(self.samples) if self.better == "lower" else max(self.samples)

    def stat(self, which: str) -> float:
        """``min``, ``median`` or ``max`` of the samples."""
        if which == "median":
            return float(statistics.median(self.samples))
        return float(min(self.samples) if which == "min" else max(self.samples))

    def met(self) -> bool | None:
        """Whether the best sample meets the target (None: no target)."""
        if self.target is None:
            return None
        return self.best <= self.target if self.better == "lower" else self.best >= self.target


def _run(cmd: Sequence[str]) -> str:
    try:
        return subprocess.run(list(cmd), cwd=ROOT, capture_output=True, text=True, timeout=30).stdout.strip()
    except (OSError, subprocess.SubprocessError):
        return ""


def machine() -> dict[str, Any]:
    """What the figures were measured on: CPU model, cores, memory, Python and NumPy."""
    cpu = platform.processor() or platform.machine()
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    try:
        import numpy
        numpy_version = numpy.__version__
    except ImportError:  # the record is still useful without it
        numpy_version = "absent"
    mem_gib = None
    try:
        mem_gib = round(os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES") / 2**30, 1)
    except (ValueError, OSError, AttributeError):
        pass
    return {"cpu": cpu, "cores": os.cpu_count(), "memory_gib": mem_gib, "system": platform.system(),
            "python": platform.python_version(), "numpy": numpy_version}


def _commit() -> str:
    sha = _run(["git", "rev-parse", "--short=10", "HEAD"]) or "unknown"
    dirty = _run(["git", "status", "--porcelain", "--untracked-files=no"])
    return sha + (" (with uncommitted changes)" if dirty else "")


def save(bench: str, title: str, command: str, figures: Sequence[Figure], *, steal_percent: float | None = None,
         notes: Sequence[str] = (), data: Path = DATA) -> Path:
    """Write the record of one benchmark run (``docs/bench/<bench>.json``); returns its path."""
    names = [f.name for f in figures]
    if len(set(names)) != len(names):
        raise ValueError(f"bench {bench}: figure names repeat: {names}")
    try:
        load1 = os.getloadavg()[0]
    except OSError:
        load1 = None
    record = {"bench": bench, "title": title, "command": command,
              "date": datetime.now(timezone.utc).strftime("%Y-%m-%d %H:%M UTC"), "commit": _commit(),
              "machine": machine(), "load_average_1min": None if load1 is None else round(load1, 2),
              "steal_percent": None if steal_percent is None else round(steal_percent, 2),
              "notes": list(notes), "figures": [asdict(f) for f in figures]}
    data.mkdir(parents=True, exist_ok=True)
    path = data / f"{bench}.json"
    tmp = path.with_suffix(".json.tmp")
    tmp.write_text(json.dumps(record, indent=1) + "\n", encoding="utf-8")
    tmp.replace(path)
    print(f"saved {len(figures)} figures to {path.relative_to(ROOT) if path.is_relative_to(ROOT) else path}; "
          "python -m tools.benchdata rewrites docs/benchmarks.md from them")
    return path


@dataclass
class Record:
    bench: str
    title: str
    command: str
    date: str
    commit: str
    machine: dict[str, Any]
    load_average_1min: float | None
    steal_percent: float | None
    notes: list[str]
    figures: list[Figure] = field(default_factory=list)


def load(data: Path = DATA) -> dict[str, Record]:
    """Every record, by bench name (in the order of :data:`ORDER`, then by name)."""
    out: dict[str, Record] = {}
    for path in sorted(data.glob("*.json")):
        raw = json.loads(path.read_text(encoding="utf-8"))
        figs = [Figure(**f) for f in raw.pop("figures")]
        out[raw["bench"]] = Record(**raw, figures=figs)
    return dict(sorted(out.items(), key=lambda kv: (ORDER.index(kv[0]) if kv[0] in ORDER else len(ORDER), kv[0])))


#: The benches in the page's order.
ORDER = ("cmd_make_test", "cmd_make_test_all", "cmd_make_demo", "cmd_tune_table1", "cmd_tune_recommended", "sim",
         "tune", "robust", "derive")


def _num(value: float, unit: str) -> str:
    """A figure's number: three significant digits, whole numbers from 100 on."""
    return f"{value:.0f}" if abs(value) >= 100 else f"{value:.3g}"


def _with_unit(text: str, unit: str) -> str:
    if unit == "x":
        return f"{text}x"
    return f"{text} {unit}" if unit else text


def fmt(value: float, unit: str) -> str:
    """A figure with its unit (``112 s``, ``5230x``, ``1.39 s``)."""
    return _with_unit(_num(value, unit), unit)


def fmt_range(lo: float, hi: float, unit: str) -> str:
    """A range with its unit once (``111-146 s``), or one figure where both ends print alike."""
    a, b = _num(lo, unit), _num(hi, unit)
    if a == b:
        return _with_unit(a, unit)
    return f"{a}x-{b}x" if unit == "x" else _with_unit(f"{a}-{b}", unit)


def _lookup(records: dict[str, Record], key: str) -> Figure:
    bench, _, name = key.partition(".")
    if bench not in records:
        raise KeyError(f"no record of bench {bench!r} (docs/bench/{bench}.json): run its make target")
    for f in records[bench].figures:
        if f.name == name:
            return f
    raise KeyError(f"bench {bench!r} has no figure {name!r}; it has: {', '.join(f.name for f in records[bench].figures)}")


def quote(records: dict[str, Record], key: str, stat: str) -> str:
    """The text a page's marker shows for figure ``key`` (``bench.name``) and ``stat``."""
    if stat not in STATS:
        raise KeyError(f"bench marker {key}: stat {stat!r} is not one of {', '.join(STATS)}")
    f = _lookup(records, key)
    if stat == "range":
        return fmt_range(min(f.samples), max(f.samples), f.unit)
    if stat == "instructions":
        if f.instructions is None:
            raise KeyError(f"bench marker {key}: the record has no instruction count (valgrind was not run)")
        return f"{f.instructions:.0f}"
    return fmt(f.stat(stat), f.unit)


def fill_markers(text: str, records: dict[str, Record]) -> str:
    """``text`` with every ``<!-- bench KEY STAT -->...<!-- /bench -->`` filled from ``records``."""
    return MARKER.sub(lambda m: f"<!-- bench {m['key']} {m['stat']} -->{quote(records, m['key'], m['stat'])}"
                      "<!-- /bench -->", text)


_INTRO = """# Benchmarks

This page is written by `python -m tools.benchdata` from the records the benchmarks save
(`docs/bench/*.json`); do not edit it by hand: run the bench (its `make` target) and the page
follows. Each section names the machine, the date and the commit it was measured on; every
figure gives the minimum, the median and the maximum of its samples (a host whose speed
drifts shows in the spread; the best sample is the one a target is compared with) and, where
one was taken, the deterministic count of instructions beside it (callgrind: the same on any
host of this CPU, whatever else the host does). The load average and the CPU time the
hypervisor stole (`/proc/stat`) while the bench ran say how quiet the host was.

How each bench measures is in its module's docstring: `tools/bench.py` (the simulation's speed),
`tools/bench_robust.py` (a study through Dask), `tools/bench_tune.py` (the gain design),
`tools/bench_derive.py` (`make derive` from scratch), `tools/bench_commands.py` (the commands a user waits for: the tests, the demo, the
gain design).
"""


def render_page(records: dict[str, Record]) -> str:
    """The whole of ``docs/benchmarks.md``."""
    out = [_INTRO]
    for rec in records.values():
        m = rec.machine
        host = [f"{m['cpu']}, {m['cores']} cores"]
        if m.get("memory_gib"):
            host.append(f"{m['memory_gib']:g} GiB")
        host.append(f"{m['system']}, Python {m['python']}, NumPy {m['numpy']}")
        quiet = []
        if rec.load_average_1min is not None:
            quiet.append(f"load average {rec.load_average_1min:g} at the start")
        if rec.steal_percent is not None:
            quiet.append(f"{rec.steal_percent:g} % of the CPU time stolen")
        out += [f"## {rec.title}", "", f"`{rec.command}`, {rec.date}, commit `{rec.commit}`; {'; '.join(host)}"
                + (f"; {', '.join(quiet)}" if quiet else "") + ".", ""]
        out += ["| figure | min | median | max | n | instructions | target |", "|---|---|---|---|---|---|---|"]
        for f in rec.figures:
            target = ""
            if f.target is not None:
                target = f"{'<=' if f.better == 'lower' else '>='} {fmt(f.target, f.unit)}: " + (
                    "met" if f.met() else "not met")
            instr = "" if f.instructions is None else f"{f.instructions:.0f}"
            out.append(f"| {f.label} | {fmt(f.stat('min'), f.unit)} | {fmt(f.stat('median'), f.unit)} | "
                       f"{fmt(f.stat('max'), f.unit)} | {len(f.samples)} | {instr} | {target} |")
        hows = [f"- {f.label}: {f.how}" for f in rec.figures if f.how]
        if hows or rec.notes:
            out += [""] + hows + [f"- {n}" for n in rec.notes]
        out.append("")
    if not records:
        out.append("No bench has saved a record yet.\n")
    return "\n".join(out).rstrip("\n") + "\n"


def _quoting_pages() -> list[Path]:
    pages: list[Path] = []
    for pattern in QUOTING:
        pages += sorted(ROOT.glob(pattern))
    return [p for p in pages if p != PAGE]


def main(argv: Sequence[str] | None = None) -> int:
    """Write docs/benchmarks.md and the quoted figures; ``--check``: only compare (exit 1 on a difference)."""
    ap = argparse.ArgumentParser(prog="python -m tools.benchdata", description=__doc__.splitlines()[0])
    ap.add_argument("--check", action="store_true", help="write nothing; exit 1 where a page is out of date")
    args = ap.parse_args(argv)
    records = load()
    wanted = {PAGE: render_page(records)}
    try:
        for page in _quoting_pages():
            text = page.read_text(encoding="utf-8")
            if MARKER.search(text):
                wanted[page] = fill_markers(text, records)
    except KeyError as exc:
        print(f"python -m tools.benchdata: error: {exc.args[0]}", file=sys.stderr)
        return 2
    stale = [p for p, text in wanted.items() if not p.is_file() or p.read_text(encoding="utf-8") != text]
    if args.check:
        for p in stale:
            print(f"{p.relative_to(ROOT)} is not what docs/bench/*.json give; run: python -m tools.benchdata")
        return 1 if stale else 0
    for p in stale:
        p.write_text(wanted[p], encoding="utf-8")
        print(f"wrote {p.relative_to(ROOT)}")
    if not stale:
        print("docs/benchmarks.md and the quoted figures are up to date")
    return 0


if __name__ == "__main__":
    sys.exit(main())

"""How busy the host was while a benchmark timed something: the CPU time its hypervisor stole.

On a virtual machine the hypervisor may run other guests on this guest's cores; Linux counts
the time a virtual CPU was ready but not running as *steal* (the eighth number of the ``cpu``
line of ``/proc/stat``, in clock ticks). A benchmark that prints it beside its timings tells
a slow spell of the host from a slow program. Elsewhere (no ``/proc/stat``) nothing is measured.
"""

from __future__ import annotations

from pathlib import Path
from types import TracebackType

__all__ = ["StealMeter"]

_STAT = Path("/proc/stat")


def _cpu_ticks() -> list[int] | None:
    """The ``cpu`` line's counters (user, nice, system, idle, iowait, irq, softirq, steal), or None."""
    try:
        first = _STAT.read_text().splitlines()[0].split()
    except (OSError, IndexError):
        return None
    if first[:1] != ["cpu"] or len(first) < 9:
        return None
    return [int(x) for x in first[1:9]]


class StealMeter:
    """``with StealMeter() as m: ...``; then ``m.percent``: stolen share of all CPUs' time [%] (None: not measured)."""

    def __init__(self) -> None:
        self._start: list[int] | None = None
        self.percent: float | None = None

    def __enter__(self) -> "StealMeter":
        self._start = _cpu_ticks()
        return self

    def __exit__(self, exc_type: type[BaseException] | None, exc: BaseException | None,
                 tb: TracebackType | None) -> None:
        end = _cpu_ticks()
        if self._start is None or end is None:
            return
        delta = [b - a for a, b in zip(self._start, end)]
        total = sum(delta)
        self.percent = 100.0 * delta[7] / total if total > 0 else None

    def line(self) -> str:
        """One line for a benchmark's output."""
        if self.percent is None:
            return "  host: steal time not measured (no /proc/stat)"
        return (f"  host: {self.percent:.1f} % of the CPU time stolen by the hypervisor during these timings "
                "(/proc/stat; a slow spell of the host slows every line alike)")

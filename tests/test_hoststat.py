"""The benchmarks' steal-time meter (tools.hoststat) on a /proc/stat it is handed."""

from __future__ import annotations

import pytest

from tools import hoststat as _hoststat
from tools.hoststat import StealMeter

HEADER = "cpu  {} 0 {} {} 0 0 0 {} 0 0\ncpu0 1 2 3 4 5 6 7 8 0 0\nintr 1\n"


def test_steal_share_of_the_ticks_between_enter_and_exit(tmp_path, monkeypatch):
    """Between the two reads: 300 user, 100 system, 500 idle, 100 steal ticks: 10 % stolen (exact)."""
    stat = tmp_path / "stat"
    monkeypatch.setattr(_hoststat, "_STAT", stat)
    stat.write_text(HEADER.format(1000, 200, 5000, 40))
    with StealMeter() as meter:
        stat.write_text(HEADER.format(1300, 300, 5500, 140))
    assert meter.percent == pytest.approx(10.0, abs=1e-12)
    assert "10.0 % of the CPU time stolen" in meter.line()


@pytest.mark.parametrize("content", [None, "", "intr 1 2 3\n", "cpu 1 2\n"])
def test_no_usable_stat_measures_nothing(tmp_path, monkeypatch, content):
    """No /proc/stat, or one without a full cpu line: percent stays None and the line says so."""
    stat = tmp_path / "stat"
    if content is not None:
        stat.write_text(content)
    monkeypatch.setattr(_hoststat, "_STAT", stat)
    with StealMeter() as meter:
        pass
    assert meter.percent is None
    assert "not measured" in meter.line()

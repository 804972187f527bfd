"""The benchmark commands and the modules' ``python -m`` entry points, run small.

The benchmarks (``make bench``, ``make bench-robust``) measure speed; a test never asserts a
speed (the host's drifts). These check that each command runs on a short setting and prints
every figure it promises, each a positive number with its unit, so that a benchmark that breaks
is found by ``make test`` and not at the next measurement.
"""

from __future__ import annotations

import cProfile
import pstats
import re
import runpy
import sys

import pytest

from tools import bench
from tools import bench_robust as robust_bench
from tools import bench_tune

NUMBER = r"([0-9]+(?:\.[0-9]+)?)"


def _figure(text: str, pattern: str) -> float:
    m = re.search(pattern, text)
    assert m, f"no line matches {pattern!r} in:\n{text}"
    value = float(m.group(1))
    assert value > 0.0, m.group(0)
    return value


def test_bench_prints_the_speed_and_the_cost_of_each_part(capsys):
    assert bench.main(["--repeat", "1", "--fresh", "1", "--no-fallback", "--no-mujoco", "--no-profile",
                       "--no-callgrind"]) == 0
    out = capsys.readouterr().out
    _figure(out, NUMBER + r"x real time best")
    _figure(out, r"C RK4 step via ctypes \(4 right-hand sides\)\s+" + NUMBER + " us")
    _figure(out, r"Cascade.update \(3 PIDs\)\s+" + NUMBER + " us")
    _figure(out, r"Planner.step \(floats\)\s+" + NUMBER + " us")
    assert "stolen by the hypervisor" in out  # the host's state beside the figures


def test_robust_bench_times_a_small_study(capsys):
    assert robust_bench.main(["--runs", "8", "--workers", "1", "--repeat", "1", "--no-python"]) == 0
    out = capsys.readouterr().out
    assert "8 runs of 7.1" in out
    _figure(out, r"study wall " + NUMBER + " s best")
    _figure(out, r"one run in a worker: " + NUMBER + " ms")


@pytest.mark.parametrize("module, argv, code", [("twddr_gen.config", [], 0),
                                                ("twddr_gen.robust", ["--runs", "0"], 2)])
def test_python_m_entry_points(module, argv, code, monkeypatch, capsys):
    """``python -m`` of a package runs its command: the configuration table; a study's bad
    input (``--runs 0``) answered with one line and exit 2."""
    monkeypatch.setattr(sys, "argv", [module] + argv)
    try:
        runpy.run_module(module, run_name="__main__", alter_sys=True)
        got = 0  # ran to its end
    except SystemExit as exc:
        got = exc.code
    assert got == code
    captured = capsys.readouterr()
    if code == 0:
        assert captured.out.startswith("#") and "|" in captured.out
    else:
        assert len(captured.err.strip().splitlines()) == 1 and "--runs" in captured.err


def test_bench_tune_counts_a_part_once_and_counts_calls():
    """tools.bench_tune's shares: a part's time is its functions' time over the calls from outside
    the part (a part that calls itself, or one of its functions another, is not counted twice);
    its counts are the calls. A profile of three small functions, the numbers exact."""
    def inner() -> int:
        return sum(range(2000))

    def outer() -> int:
        return inner() + inner()

    prof = cProfile.Profile()
    prof.enable()
    for _ in range(3):
        outer()
    prof.disable()
    stats = pstats.Stats(prof).stats
    here = __file__.replace("\\", "/").rsplit("/", 1)[-1]
    both = ((here, "outer"), (here, "inner"))
    outer_cum = sum(v[3] for k, v in stats.items() if k[2] == "outer")
    assert bench_tune._part_seconds(stats, both) == pytest.approx(outer_cum, rel=1e-12)
    assert bench_tune._calls(stats, ((here, "inner"),)) == 6
    assert bench_tune._calls(stats, both) == 9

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
                       "--no-callgrind", "--quick"]) == 0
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


# ----------------------------------------------------------------- benchmarks as data
from tools import bench_commands, benchdata  # noqa: E402


def _records(tmp_path, **figures):
    """Records saved into ``tmp_path`` (one bench ``t``), loaded back."""
    benchdata.save("t", "A test bench", "make t", list(figures.values()), steal_percent=0.5, data=tmp_path)
    return benchdata.load(tmp_path)


def test_a_figure_gives_min_median_max_and_whether_its_target_is_met():
    f = benchdata.Figure("wall_s", "wall", "s", [3.0, 1.0, 2.0, 10.0], target=1.5)
    assert (f.stat("min"), f.stat("median"), f.stat("max")) == (1.0, 2.5, 10.0)
    assert f.best == 1.0 and f.met() is True
    rate = benchdata.Figure("rtf", "rate", "x", [4000.0, 5200.0], better="higher", target=5000.0)
    assert rate.best == 5200.0 and rate.met() is True
    assert benchdata.Figure("a", "a", "s", [2.0], target=1.0).met() is False
    with pytest.raises(ValueError, match="samples must be finite"):
        benchdata.Figure("bad", "bad", "s", [])
    with pytest.raises(ValueError, match="samples must be finite"):
        benchdata.Figure("bad", "bad", "s", [float("nan")])


@pytest.mark.parametrize("lo, hi, unit, text", [(111.2, 146.5, "s", "111-146 s"), (1.39, 1.5, "s", "1.39-1.5 s"),
                                                (4878.0, 5703.0, "x", "4878x-5703x"), (2.0, 2.0, "s", "2 s")])
def test_ranges_print_their_unit_once(lo, hi, unit, text):
    assert benchdata.fmt_range(lo, hi, unit) == text


def test_a_saved_record_round_trips_and_names_its_machine_date_and_commit(tmp_path):
    recs = _records(tmp_path, a=benchdata.Figure("wall_s", "wall time", "s", [1.0, 2.0, 4.0], instructions=1948.0))
    rec = recs["t"]
    assert rec.machine["cores"] and rec.machine["cpu"] and rec.date.endswith("UTC") and rec.commit
    assert rec.figures[0].samples == [1.0, 2.0, 4.0] and rec.steal_percent == 0.5
    page = benchdata.render_page(recs)
    assert "## A test bench" in page and rec.machine["cpu"] in page and rec.commit in page
    assert "| wall time | 1 s | 2 s | 4 s | 3 | 1948 |" in page


def test_markers_are_filled_from_the_records_and_a_wrong_one_is_named(tmp_path):
    recs = _records(tmp_path, a=benchdata.Figure("wall_s", "wall time", "s", [111.2, 146.5, 120.0]))
    text = "took <!-- bench t.wall_s range -->old<!-- /bench --> (median <!-- bench t.wall_s median -->x<!-- /bench -->)"
    assert benchdata.fill_markers(text, recs) == ("took <!-- bench t.wall_s range -->111-146 s<!-- /bench --> "
                                                  "(median <!-- bench t.wall_s median -->120 s<!-- /bench -->)")
    with pytest.raises(KeyError, match="no figure 'nope'"):
        benchdata.fill_markers("<!-- bench t.nope min -->1<!-- /bench -->", recs)
    with pytest.raises(KeyError, match="no record of bench 'zz'"):
        benchdata.fill_markers("<!-- bench zz.wall_s min -->1<!-- /bench -->", recs)
    with pytest.raises(KeyError, match="no instruction count"):
        benchdata.fill_markers("<!-- bench t.wall_s instructions -->1<!-- /bench -->", recs)


def test_the_benchmarks_page_and_every_quoted_figure_are_what_the_records_give(capsys):
    """No measured figure is typed by hand: docs/benchmarks.md and every marked figure in the
    README and the manual equal what ``python -m tools.benchdata`` writes from docs/bench/*.json."""
    assert benchdata.main(["--check"]) == 0, capsys.readouterr().out


def test_bench_commands_refuses_an_unknown_name(capsys):
    assert bench_commands.main(["--only", "make_tset"]) == 2
    assert "make_tset: not a command" in capsys.readouterr().err


def test_bench_commands_times_a_command_in_a_fresh_process():
    cmd = bench_commands.Command("py", "python", (sys.executable, "-c", "sum(range(10**6))"), 1)
    wall, cpu = bench_commands.time_command(cmd)
    assert wall > 0.0 and cpu >= 0.0


def test_the_timed_test_runs_leave_out_only_the_page_check():
    path, _, name = bench_commands.PAGE_CHECK.partition("::")
    assert path == "tests/test_bench.py" and callable(globals().get(name)), bench_commands.PAGE_CHECK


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

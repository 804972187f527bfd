"""Robustness studies (python -m twddr_gen.robust): planning, statistics, Dask, outputs, CLI."""

from __future__ import annotations

import csv
import json
import os
import subprocess
import sys
import tomllib
from pathlib import Path

import cloudpickle
import numpy as np
import pytest

from twddr_gen.config.profiles import load_profile
from twddr_gen.config.uncertainty import (DEFAULT_UNCERTAINTY, NO_UNCERTAINTY, UncertaintyError, body_moments,
                                          load_uncertainty, uncertainty_from_mapping)
from twddr_gen.params import DEFAULT, load_params
from twddr_gen.robust.cli import main
from twddr_gen.robust.execute import execute
from twddr_gen.closedloop import cloop
from twddr_gen.closedloop.study import plan_runs, run_chunk, run_chunk_python_loop, run_one, summarize, wilson_interval
from twddr_gen.simulate.__main__ import main as simulate_main

cloudpickle.register_pickle_by_value(sys.modules[__name__])  # the workers run this module's task
RECOMMENDED = load_profile("recommended").settings
TIMING = ("wall_s", "realtime_factor")


# ----------------------------------------------------------------------- statistics
def test_wilson_interval_textbook_cases():
    """Newcombe, Stat. Med. 17 (1998) 857, Table I: 81/263 -> 0.2553-0.3662 and 15/148 ->
    0.0624-0.1605; 0 of n has the closed form z^2/(n + z^2) as its upper end."""
    lo, hi = wilson_interval(81, 263)
    assert (round(lo, 4), round(hi, 4)) == (0.2553, 0.3662)
    lo, hi = wilson_interval(15, 148)
    assert (round(lo, 4), round(hi, 4)) == (0.0624, 0.1605)
    z2 = 1.959963984540054 ** 2
    assert wilson_interval(0, 10) == (0.0, pytest.approx(z2 / (10 + z2), rel=1e-12))
    assert wilson_interval(10, 10)[1] == pytest.approx(1.0, abs=1e-15)


def test_summary_counts_the_rows():
    rows = [{"scenario": "7.3a", "run": i, "seed": i, "fell": i == 0, "held": i < 3, "wheel_lifted": False,
             "wheel_slipped": i == 4, "max_abs_alpha_rad": 0.01 * i} for i in range(10)]
    s = summarize(rows)["7.3a"]
    assert s["runs"] == 10 and s["upright_rate"] == 0.9 and s["valid_rate"] == 0.8 and s["held_rate"] == 0.3
    assert s["upright_ci95"] == [round(x, 4) for x in wilson_interval(9, 10)]
    assert s["percentiles"]["max_abs_alpha_rad"]["p50"] == pytest.approx(0.045)


# ---------------------------------------------------------------------- uncertainty
def test_every_default_sample_is_a_rigid_body_within_the_ranges():
    rng = np.random.default_rng(1)
    moments = body_moments(DEFAULT)
    for _ in range(1000):
        p, s = DEFAULT_UNCERTAINTY.sample(DEFAULT, rng)
        for a, b, c in ((p.I_x, p.I_y, p.I_z), (p.I_y, p.I_z, p.I_x), (p.I_z, p.I_x, p.I_y)):
            assert a + b >= c * (1 - 1e-12)
        assert 0.3 <= p.c <= 1.5 and 0.8 * DEFAULT.m <= p.m <= 1.2 * DEFAULT.m
        for k in ("S_x", "S_y", "S_z"):
            assert 0.8 * moments[k] <= s[k] <= 1.2 * moments[k]
        assert (p.K, p.J, p.g) == (DEFAULT.K, DEFAULT.J, DEFAULT.g)


def test_independent_inertia_draws_would_break_the_body():
    """Why the defaults draw second moments: +-20 % on I_x, I_y, I_z independently breaks
    the triangle inequality most of the time (Table 1's body is nearly flat)."""
    rng = np.random.default_rng(0)
    i = np.array([DEFAULT.I_x, DEFAULT.I_y, DEFAULT.I_z]) * rng.uniform(0.8, 1.2, (10000, 3))
    broken = (i[:, 1] + i[:, 2] < i[:, 0]) | (i[:, 0] + i[:, 2] < i[:, 1]) | (i[:, 0] + i[:, 1] < i[:, 2])
    assert broken.mean() > 0.5


def test_uncertainty_file_round_trips(tmp_path):
    f = tmp_path / "u.toml"
    f.write_text("\n".join(DEFAULT_UNCERTAINTY.toml_lines()) + '\nK = { low = 0.004, high = 0.006, '
                 'distribution = "normal" }\n')
    u = load_uncertainty(f)
    assert u.names[-1] == "K" and u.entries[:-1] == DEFAULT_UNCERTAINTY.entries
    again = uncertainty_from_mapping(tomllib.loads("\n".join(u.toml_lines()))["uncertainty"])
    assert again == u


@pytest.mark.parametrize("text, message", [
    ("mass = { relative = 0.2 }\n", "mass is not a robot parameter"),
    ("c = { low = 1.5, high = 0.3 }\n", "uncertainty.c.low = 1.5 must be below high = 0.3"),
    ("m = { relative = 1.5 }\n", "uncertainty.m.relative = 1.5 must be in (0, 1)"),
    ("m = 0.2\n", "uncertainty.m = 0.2 must be a table"),
    ("m = { relative = 0.2, distribution = \"beta\" }\n", "distribution = 'beta' is unknown"),
    ("I_x = { relative = 0.1 }\nS_x = { relative = 0.1 }\n", "either as I_x, I_y, I_z or as S_x, S_y, S_z"),
    ("m = { low = -3.0, high = -2.0 }\n", "no valid robot in 100 draws"),
])
def test_bad_uncertainty_entries_give_one_line(tmp_path, text, message):
    f = tmp_path / "u.toml"
    f.write_text(text)
    with pytest.raises(UncertaintyError) as err:
        u = load_uncertainty(f)
        u.sample(DEFAULT, np.random.default_rng(0))
    assert message in str(err.value) and "\n" not in str(err.value)


# ------------------------------------------------------------------------- planning
def test_a_run_depends_only_on_the_study_seed_and_its_index():
    a = plan_runs(["7.1", "7.2"], 5, 7, DEFAULT_UNCERTAINTY, DEFAULT)
    b = plan_runs(["7.2"], 8, 7, DEFAULT_UNCERTAINTY, DEFAULT)
    assert [r.seed for r in a if r.scenario == "7.2"] == [r.seed for r in b][:5]
    assert [r.params for r in a if r.scenario == "7.1"] == [r.params for r in b][:5]  # common random numbers
    assert len({r.seed for r in b}) == 8
    assert plan_runs(["7.1"], 3, 8, NO_UNCERTAINTY, DEFAULT)[0].params == DEFAULT


def test_a_replayed_run_equals_its_row(tmp_path, capsys):
    """What report.md tells a user to type reproduces the row: the simulate CLI with the
    row's seed and the study's parameter file gives the same metrics."""
    run = plan_runs(["7.1"], 3, 5, DEFAULT_UNCERTAINTY, DEFAULT)[2]
    row = run_one(run, RECOMMENDED)
    pfile = tmp_path / "robot.toml"
    from twddr_gen.core.schema import toml_lines
    pfile.write_text("\n".join(toml_lines(run.params)) + "\n")
    assert load_params(pfile)[0] == run.params  # the file holds the sampled robot exactly
    out = tmp_path / "replay"
    assert simulate_main(["7.1", "--profile", "recommended", "--seed", str(row["seed"]), "--params", str(pfile),
                          "--out", str(out), "--quiet"]) == 0
    entry = json.loads((out / "metrics.json").read_text())["7.1"]
    assert entry["fell"] == row["fell"]
    for key, value in entry["metrics"].items():
        if key in row and key not in ("settling_band",):
            assert row[key] == value, key


# --------------------------------------------------------------------------- Dask
def _strip(rows):
    return [{k: v for k, v in r.items() if k not in TIMING} for r in rows]


def test_same_study_on_one_and_two_workers_gives_the_same_rows():
    runs = plan_runs(["7.1", "7.2"], 6, 3, DEFAULT_UNCERTAINTY, DEFAULT)
    one = execute(runs, RECOMMENDED, workers=1, size=2)
    two = execute(runs, RECOMMENDED, workers=2, size=3)
    assert one.workers == 1 and two.workers == 2
    assert _strip(one.rows) == _strip(two.rows) == _strip(run_chunk(runs, RECOMMENDED))


def test_study_rows_of_the_python_loop_are_the_compiled_loops(monkeypatch):
    """The rows a study chunk makes in the Python loop (the reference; make bench-robust times
    it) equal the compiled loop's, every metric exactly (the two loops agree bit for bit),
    on sampled robots of 7.1 and 7.2; the C part runs in batches, the Python runs one by one
    (and never call the compiled loop: it is made to fail while they run)."""
    runs = plan_runs(["7.1", "7.2"], 3, 5, DEFAULT_UNCERTAINTY, DEFAULT)
    compiled = _strip(run_chunk(runs, RECOMMENDED))

    def no_c_loop(*args, **kwargs):
        raise AssertionError("the Python loop's chunk called the compiled loop")
    monkeypatch.setattr(cloop, "execute", no_c_loop)
    assert _strip(run_chunk_python_loop(runs, RECOMMENDED)) == compiled


def _die_once(runs, settings):
    """A chunk task that kills its worker process the first time it sees chunk 1."""
    marker = Path(os.environ["TWDDR_TEST_MARKER"])
    if runs[0].run == 2 and not marker.exists():
        marker.write_text("killed")
        os._exit(1)
    return run_chunk(runs, settings)


def test_a_killed_worker_loses_no_run(tmp_path, monkeypatch):
    monkeypatch.setenv("TWDDR_TEST_MARKER", str(tmp_path / "marker"))
    runs = plan_runs(["7.1"], 6, 4, NO_UNCERTAINTY, DEFAULT)
    result = execute(runs, RECOMMENDED, workers=2, size=2, task=_die_once)
    assert (tmp_path / "marker").exists(), "the task must have killed a worker"
    assert _strip(result.rows) == _strip(run_chunk(runs, RECOMMENDED))


# --------------------------------------------------------------------------- CLI
def test_a_study_writes_everything_at_once(tmp_path, capsys):
    out = tmp_path / "study"
    assert main(["7.1", "7.3a", "--runs", "6", "--profile", "recommended", "--workers", "2", "--out", str(out),
                 "--quiet"]) == 0
    names = {p.name for p in out.iterdir()}
    assert {"runs.csv", "summary.json", "report.md", "rates.png", "sensitivity.png", "params"} <= names
    with open(out / "runs.csv", newline="") as f:
        rows = list(csv.DictReader(f))
    assert len(rows) == 12 and [r["scenario"] for r in rows] == ["7.1"] * 6 + ["7.3a"] * 6
    head = list(rows[0])
    assert head[:3] == ["scenario", "run", "seed"] and head[-2:] == ["wall_s", "realtime_factor"]
    assert {"c", "S_x", "I_x", "fell", "held", "wheel_lifted", "wheel_slipped", "max_abs_alpha_rad"} <= set(head)
    summary = json.loads((out / "summary.json").read_text())
    assert summary["study"]["runs"] == 12 and summary["study"]["workers"] == 2 and summary["7.3a"]["runs"] == 6
    for sc in ("7.1", "7.3a"):
        fell = sum(r["fell"] == "True" for r in rows if r["scenario"] == sc)
        assert summary[sc]["upright_rate"] == pytest.approx(round(1 - fell / 6, 4))
    report = (out / "report.md").read_text()
    assert "python -m twddr_gen.simulate 7.1 --profile recommended --seed" in report
    assert not [p for p in tmp_path.iterdir() if p.name.startswith(".")], "no temporary left behind"


@pytest.mark.parametrize("argv, needle", [
    (["7.9"], "unknown scenario '7.9'"),
    (["--runs", "0"], "--runs 0 must be at least 1"),
    (["--uncertainty", "nope.toml"], "cannot read the uncertainty file"),
    (["--params", "nope.toml"], "cannot read parameter file"),
    (["--profile", "nope"], "no such profile file"),
    (["--runs", "x"], "invalid int value"),
])
def test_bad_input_is_one_line_and_exit_2(argv, needle, tmp_path, capsys):
    out = tmp_path / "o"
    assert main(argv + ["--out", str(out)]) == 2
    err = capsys.readouterr().err.strip()
    assert needle in err and len(err.splitlines()) == 1
    assert not out.exists()


def test_bad_uncertainty_entry_and_output_path(tmp_path, capsys):
    u = tmp_path / "u.toml"
    u.write_text("c = { low = 2.0, high = 1.0 }\n")
    assert main(["--uncertainty", str(u), "--out", str(tmp_path / "o")]) == 2
    assert "uncertainty.c.low = 2 must be below high = 1" in capsys.readouterr().err
    f = tmp_path / "file"
    f.write_text("x")
    assert main(["--out", str(f)]) == 2
    err = capsys.readouterr().err
    assert str(f) in err and len(err.strip().splitlines()) == 1


def test_a_scheduler_that_does_not_answer_is_one_line_and_exit_2(tmp_path, monkeypatch, capsys):
    """The fast tier's sibling of the process test below, in this process with a short connect
    deadline: nothing listens on port 9; one line naming the scheduler, exit 2, nothing written."""
    from twddr_gen.robust import execute as execute_module
    monkeypatch.setattr(execute_module, "CONNECT_TIMEOUT_S", 0.5)
    out = tmp_path / "o"
    assert main(["7.1", "--runs", "1", "--scheduler", "tcp://127.0.0.1:9", "--out", str(out), "--quiet"]) == 2
    err = capsys.readouterr().err
    assert "tcp://127.0.0.1:9" in err and "did not answer within 0.5 s" in err and len(err.strip().splitlines()) == 1
    assert not out.exists()


@pytest.mark.slow
def test_a_scheduler_that_does_not_answer_is_bad_input(tmp_path):
    """Nothing listens on port 9 (discard): the command gives up after its own connect deadline
    with one line and exit 2 (the subprocess timeout only guards against a hang; how long the
    deadline takes is not asserted: speed belongs to the benchmarks)."""
    res = subprocess.run([sys.executable, "-m", "twddr_gen.robust", "7.1", "--runs", "1", "--scheduler",
                          "tcp://127.0.0.1:9", "--out", str(tmp_path / "o")], capture_output=True, text=True,
                         timeout=60)
    assert res.returncode == 2, res.stderr
    assert "did not answer within" in res.stderr and len(res.stderr.strip().splitlines()) == 1


def test_roa_is_a_subcommand(tmp_path, capsys):
    out = tmp_path / "roa"
    assert main(["roa", "--profile", "recommended", "--grid", "5", "--out", str(out), "--quiet"]) == 0
    data = json.loads((out / "roa.json").read_text())
    assert len(data["alpha0_rad"]) == 5 and data["recovered"][2][2] is True  # upright rest recovers


def test_the_profile_uncertainty_applies_unless_a_file_or_none_is_given(tmp_path):
    prof = tmp_path / "p.toml"
    prof.write_text('[profile]\nname = "u"\n\n[uncertainty]\nc = { low = 0.5, high = 0.6 }\n')
    out = tmp_path / "o"
    assert main(["7.1", "--runs", "3", "--profile", str(prof), "--workers", "1", "--out", str(out), "--quiet"]) == 0
    study = json.loads((out / "summary.json").read_text())["study"]
    assert study["sampled"] == ["c"] and "profile's [uncertainty]" in study["uncertainty"]
    with open(out / "runs.csv", newline="") as f:
        assert all(0.5 <= float(r["c"]) <= 0.6 for r in csv.DictReader(f))
    assert main(["7.1", "--runs", "2", "--profile", str(prof), "--uncertainty", "none", "--workers", "1",
                 "--out", str(out), "--quiet"]) == 0
    assert json.loads((out / "summary.json").read_text())["study"]["sampled"] == []


def test_the_recommended_profile_on_a_short_study_under_the_default_uncertainty():
    """12 sampled robots (default uncertainty: c from 0.3 to 1.5, masses, lengths and body
    moments +-20 %), serial: 7.1, 7.3a and 7.5 stay upright in every one, 7.3a holds its
    target in every one, 7.1 is valid (no wheel slips or lifts) in every one. The full
    study (200 samples, every run; README) is a benchmark, not a test."""
    runs = plan_runs(["7.1", "7.3a", "7.5"], 12, 0, DEFAULT_UNCERTAINTY, DEFAULT)
    rows = run_chunk(runs, RECOMMENDED)
    by = {sc: [r for r in rows if r["scenario"] == sc] for sc in ("7.1", "7.3a", "7.5")}
    assert all(len(v) == 12 for v in by.values())
    assert not any(r["fell"] for r in rows), [(r["scenario"], r["run"]) for r in rows if r["fell"]]
    assert all(r["held"] for r in by["7.3a"])
    assert not any(r["wheel_slipped"] or r["wheel_lifted"] for r in by["7.1"])

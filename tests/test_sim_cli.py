"""Tests of ``python -m twddr_gen.simulate``, src/twddr_gen/simulate/__main__.py and runner.py.

Bad input gives one line on stderr, exit code 2, no traceback, and leaves the output
folder untouched; a good run writes the plots, metrics.json keyed by run id with the
documented keys, and metrics.md; a failure in the middle leaves nothing half-written.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

from twddr_gen.config.gains import write_gains
from example_gains import EXAMPLE_GAINS
from twddr_gen.simulate.__main__ import main


@pytest.fixture()
def gains_file(tmp_path: Path) -> Path:
    return write_gains(tmp_path / "gains.toml", EXAMPLE_GAINS, "example gains for the tests")


def _bad(tmp_path: Path, capsys, argv: list[str], needle: str) -> None:
    out = tmp_path / "out"
    out.mkdir(exist_ok=True)
    (out / "keep.txt").write_text("old")
    code = main([*argv, "--out", str(out), "--quiet"])
    err = capsys.readouterr().err
    assert code == 2
    lines = err.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in err, err
    assert needle in lines[0], lines[0]
    assert sorted(p.name for p in out.iterdir()) == ["keep.txt"]
    assert not [p for p in tmp_path.iterdir() if p.name.startswith(".")]


def test_unknown_scenario(tmp_path, capsys):
    _bad(tmp_path, capsys, ["7.1", "7.9"], "unknown scenario '7.9'")


def test_malformed_gains_file(tmp_path, capsys):
    bad = tmp_path / "bad_gains.toml"
    bad.write_text("[pitch]\nkp = 'high'\n")
    _bad(tmp_path, capsys, ["7.1", "--gains", str(bad)], "pitch.kp")
    _bad(tmp_path, capsys, ["7.1", "--gains", str(tmp_path / "missing.toml")], "cannot read")


def test_malformed_params_file(tmp_path, capsys):
    bad = tmp_path / "bad_params.toml"
    bad.write_text("m = -1.0\n")
    _bad(tmp_path, capsys, ["7.1", "--params", str(bad)], "m = -1")
    bad.write_text("this is not toml [\n")
    _bad(tmp_path, capsys, ["7.1", "--params", str(bad)], "not valid TOML")


@pytest.mark.parametrize(
    "argv, needle",
    [(["--sample-time", "-0.001"], "--sample-time"), (["--sample-time", "0"], "--sample-time"),
     (["--duration", "-1"], "--duration"), (["--duration-scale", "0"], "--duration-scale"),
     (["--duration", "1", "--duration-scale", "2"], "not allowed with"), (["--seed", "-3"], "--seed"),
     (["--sample-time", "abc"], "invalid float")],
)
def test_bad_numbers(tmp_path, capsys, argv, needle):
    _bad(tmp_path, capsys, ["7.1", *argv], needle)


def test_bad_input_as_a_process(tmp_path):
    """The real command: exit status 2, one stderr line, no traceback."""
    env = {**os.environ, "MPLBACKEND": "Agg"}
    proc = subprocess.run([sys.executable, "-m", "twddr_gen.simulate", "nonsense", "--out", str(tmp_path / "o")],
                          capture_output=True, text=True, env=env, timeout=60)
    assert proc.returncode == 2
    assert len(proc.stderr.strip().splitlines()) == 1 and "Traceback" not in proc.stderr
    assert not (tmp_path / "o").exists()


def test_a_short_run_writes_plots_and_metrics(tmp_path, capsys, gains_file):
    out = tmp_path / "out"
    code = main(["7.1", "7.2", "7.3a", "7.4cw", "--duration", "1.2", "--gains", str(gains_file),
                 "--out", str(out), "--seed", "5"])
    assert code == 0
    names = sorted(p.name for p in out.iterdir())
    assert names == ["7.1.png", "7.2.png", "7.3a.png", "7.4cw.png", "metrics.json", "metrics.md"]
    data = json.loads((out / "metrics.json").read_text())
    assert list(data) == ["7.1", "7.2", "7.3a", "7.4cw"]
    for rid, e in data.items():
        for key in ("fell", "fall_time_s", "wall_s", "realtime_factor", "metrics", "paper", "verdict"):
            assert key in e, (rid, key)
        assert e["fell"] is False and e["wall_s"] > 0 and e["realtime_factor"] > 1
        assert e["config"]["seed"] == 5
        m = e["metrics"]
        assert {"max_abs_alpha_rad", "max_traction_over_load", "wheel_slipped", "max_torque_Nm"} <= set(m)
        assert m["normal_load"] == "derived"
        assert {"min_normal_load_N", "wheel_lifted"} <= set(m)
    assert data["7.1"]["paper"]["max_abs_alpha_rad"] == 0.47
    assert {"settling_time_s", "settling_band"} <= set(data["7.1"]["metrics"])
    assert {"max_abs_yaw_rate_error_rad_s", "recovery_time_s"} <= set(data["7.2"]["metrics"])
    assert {"final_distance_m", "arrival_time_s"} <= set(data["7.3a"]["metrics"])
    assert {"mean_distance_m", "yaw_setpoint_continuous"} <= set(data["7.4cw"]["metrics"])
    md = (out / "metrics.md").read_text()
    assert "| 7.3a | Fig. 12a | reaches the target" in md and "normal load" in md
    assert all(p.stat().st_size > 10_000 for p in out.glob("*.png"))
    assert "7.4cw" in capsys.readouterr().out


def test_a_failure_mid_run_leaves_nothing(tmp_path, monkeypatch, gains_file):
    """If a plot fails after two runs, the output folder is not created and the temporary
    folder is removed."""
    from twddr_gen.simulate import runner

    calls = []

    def boom(sc, traj, path, subtitle=""):
        calls.append(sc.run_id)
        if len(calls) == 2:
            raise RuntimeError("disk full")
        Path(path).write_bytes(b"png")

    monkeypatch.setattr(runner, "plot_run", boom)
    out = tmp_path / "out"
    with pytest.raises(RuntimeError, match="disk full"):
        main(["7.1", "7.2", "--duration", "0.5", "--gains", str(gains_file), "--out", str(out), "--quiet"])
    assert not out.exists()
    assert not [p for p in tmp_path.iterdir() if p.name.startswith(".")]


def test_out_that_is_a_file_or_the_current_directory(tmp_path, capsys, monkeypatch):
    """Bad --out: one line, exit 2, before any run; the current directory is never replaced."""
    f = tmp_path / "file"
    f.write_text("x")
    monkeypatch.chdir(tmp_path)
    for out, needle in ((f, "is not a directory"), (tmp_path, "current directory"), (Path("."), "current directory")):
        assert main(["7.1", "--out", str(out), "--quiet"]) == 2
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and needle in err[0] and "--out" in err[0], err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["file"]


def test_a_run_on_estimates_plots_them_against_the_truth(tmp_path, capsys):
    """The realistic profile (MPU-6050, encoders, complementary estimator, one-sample delay),
    7.1 for 2 s: beside 7.1.png a figure of the estimates against the truth; metrics.json has
    the estimate's errors and the command noise in volts (a motor-driven run), both positive."""
    out = tmp_path / "out"
    assert main(["7.1", "--profile", "realistic", "--duration", "2", "--out", str(out), "--quiet"]) == 0
    assert sorted(p.name for p in out.glob("*.png")) == ["7.1.png", "7.1_estimates.png"]
    assert (out / "7.1_estimates.png").stat().st_size > 10_000
    m = json.loads((out / "metrics.json").read_text())["7.1"]["metrics"]
    assert m["pitch_estimate_rms_error_rad"] > 0 and m["command_noise_rms_V"] > 0
    assert "command_noise_rms_Nm" not in m
    assert "of the estimates against the truth" in capsys.readouterr().out

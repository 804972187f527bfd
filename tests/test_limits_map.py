"""Tests of the limits map: src/twddr_gen/closedloop/{bisection,impulse,limits}.py (the computation)
and src/twddr_gen/simulate/limits_map.py (figure, files, command).

Layers: the bisection on a synthetic monotone predicate (exact threshold known); the
sign symmetry that lets the search use positive magnitudes only (mirrored runs agree to
1e-9); the answer on the nonlinear model brackets the threshold (survives at the answer,
fails at answer x (1 + 2 tol)) and survival is monotone on samples either side; the
survivable force grows with the torque limit; the yaw torque cannot tip the robot in
pitch; the PNG, JSON and markdown are written; bad CLI input gives one line and exit 2
with nothing written.

Gains: ``tests/example_gains.py`` (Table 1's pitch PID, small PI outer loops; stabilizing
on the derived model), so no test waits for the tuner.
"""

from __future__ import annotations

import json
import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from twddr_gen.config.gains import write_gains
from example_gains import EXAMPLE_GAINS
from twddr_gen.config.settings import SimSettings
from twddr_gen.closedloop.bisection import bisect_threshold
from twddr_gen.closedloop.impulse import impulse_run, judge
from twddr_gen.closedloop.limits import LimitsMap, find_survivable_impulse, limits_map, survivable_impulse
from twddr_gen.simulate import limits_map as limits_map_command
from twddr_gen.simulate.limits_map import main, parse_limits, plot_limits_map, write_limits_map

TOL = 0.01  # relative bisection tolerance used below (the default)


@pytest.fixture(scope="module")
def settings() -> SimSettings:
    return SimSettings(gains=EXAMPLE_GAINS)


@pytest.fixture(scope="module")
def force_at_5(settings: SimSettings):
    """The force search at 5 N m, shared by the tests that check its answer."""
    return find_survivable_impulse("force", 5.0, settings)


# --------------------------------------------------------------------- bisection
@pytest.mark.parametrize("threshold", [0.37, 37.3, 1234.5])
def test_bisection_finds_a_known_threshold(threshold: float) -> None:
    calls = []

    def survives(a: float) -> bool:
        calls.append(a)
        return a <= threshold

    b = bisect_threshold(survives, 0.05, 2000.0, rel_tol=TOL, abs_tol=0.05)
    assert b.status == "found"
    assert b.value <= threshold < b.first_failed  # the answer is a survived value below the threshold
    # within the stated tolerance: 1 % relative or 0.05 absolute
    assert b.first_failed <= b.value * (1 + TOL) or b.first_failed - b.value <= 0.05
    assert b.evaluations == len(calls) <= 16, calls  # geometric halving: ~log2(log2(4e4)/log2(1.01))


def test_bisection_edge_cases() -> None:
    none = bisect_threshold(lambda a: a <= 0.01, 0.05, 100.0)
    assert (none.value, none.status, none.first_failed, none.evaluations) == (0.0, "none", 0.05, 1)
    top = bisect_threshold(lambda a: True, 0.05, 100.0)
    assert (top.value, top.status, top.first_failed, top.evaluations) == (100.0, "at_least", None, 2)
    with pytest.raises(ValueError, match="0 < lo < hi"):
        bisect_threshold(lambda a: True, 0.0, 1.0)
    with pytest.raises(ValueError, match="tolerances"):
        bisect_threshold(lambda a: True, 0.1, 1.0, rel_tol=0.0, abs_tol=0.0)


# ------------------------------------------------------------------- sign symmetry
def test_force_sign_symmetry(settings: SimSettings) -> None:
    """+F and -F give mirrored runs (alpha, v, torques negated) to 1e-9: one sign suffices."""
    p = impulse_run("force", 7.0, 5.0, settings)
    m = impulse_run("force", -7.0, 5.0, settings)
    assert len(p.t) == len(m.t)
    assert np.max(np.abs(p["alpha"])) > 1e-3  # the pulse did something
    for name in ("x", "alpha", "v", "alpha_dot", "tau_L", "tau_R"):
        np.testing.assert_allclose(m[name], -p[name], rtol=0, atol=1e-9, err_msg=name)
    np.testing.assert_allclose(m.wheel_loads, p.wheel_loads, rtol=0, atol=1e-9)
    assert judge(p) == judge(m)


def test_torque_sign_symmetry(settings: SimSettings) -> None:
    """+tau_d and -tau_d mirror left-right: theta, theta_dot negated, wheels swapped, to 1e-9."""
    p = impulse_run("torque", 3.0, 2.0, settings)
    m = impulse_run("torque", -3.0, 2.0, settings)
    assert np.max(np.abs(p["theta_dot"])) > 0.1
    for name in ("theta", "theta_dot"):
        np.testing.assert_allclose(m[name], -p[name], rtol=0, atol=1e-9, err_msg=name)
    for name in ("x", "alpha", "v"):
        np.testing.assert_allclose(m[name], p[name], rtol=0, atol=1e-9, err_msg=name)
    np.testing.assert_allclose(m["tau_R"], p["tau_L"], rtol=0, atol=1e-9)
    np.testing.assert_allclose(m["tau_L"], p["tau_R"], rtol=0, atol=1e-9)
    np.testing.assert_allclose(m.wheel_loads[:, ::-1], p.wheel_loads, rtol=0, atol=1e-9)
    assert bool(m.slipped.any()) == bool(p.slipped.any())


# -------------------------------------------------------- the answer on the model
def test_answer_survives_and_just_above_falls(settings: SimSettings, force_at_5) -> None:
    r = force_at_5
    assert r.status == "found" and r.monotone_ok
    assert 1.0 < r.magnitude < 1000.0
    ok, why = judge(impulse_run("force", r.magnitude, 5.0, settings))
    assert ok, why
    ok, why = judge(impulse_run("force", r.magnitude * (1 + 2 * TOL), 5.0, settings))
    assert not ok and why in ("fell", "not back within band"), why
    assert survivable_impulse("force", 5.0, settings) == pytest.approx(r.magnitude, rel=1e-12)


@pytest.mark.parametrize("limit", [5.0, 20.0])
def test_survival_is_monotone_on_samples(settings: SimSettings, force_at_5, limit: float) -> None:
    """Bisection needs monotone survival: check it on samples below and above the answer."""
    r = force_at_5 if limit == 5.0 else find_survivable_impulse("force", limit, settings, probe_fractions=())
    below = [judge(impulse_run("force", f * r.magnitude, limit, settings))[0] for f in (0.1, 0.4, 0.7, 0.95)]
    above = [judge(impulse_run("force", f * r.magnitude, limit, settings))[0] for f in (1.05, 1.5, 3.0, 10.0)]
    assert below == [True] * 4 and above == [False] * 4, (r.magnitude, below, above)


def test_survivable_force_grows_with_the_torque_limit(settings: SimSettings, force_at_5) -> None:
    """Weakly increasing in the limit (within the tolerance); with 7.1's loops in fact about
    proportional to it (drift speed bounded by v_max = tau_max r / c): x(20)/x(5) in [2, 8]."""
    f2 = survivable_impulse("force", 2.0, settings)
    f5 = force_at_5.magnitude
    f20 = survivable_impulse("force", 20.0, settings)
    assert f2 <= f5 * (1 + TOL) and f5 <= f20 * (1 + TOL), (f2, f5, f20)
    assert 2.0 <= f20 / f5 <= 8.0, (f5, f20)
    t2 = survivable_impulse("torque", 2.0, settings, criterion="grip")
    t20 = survivable_impulse("torque", 20.0, settings, criterion="grip")
    assert 0.0 < t2 <= t20 * (1 + TOL), (t2, t20)


def test_yaw_torque_cannot_tip_the_robot(settings: SimSettings) -> None:
    """alpha = 0 is invariant under tau_d: even 100 N m is survived upright (status at_least)."""
    r = find_survivable_impulse("torque", 2.0, settings, hi=100.0, probe_fractions=())
    assert (r.status, r.magnitude) == ("at_least", 100.0)
    traj = impulse_run("torque", 100.0, 2.0, settings)
    assert np.max(np.abs(traj["alpha"])) < 1e-9
    assert np.max(np.abs(traj["theta_dot"])) > 10.0  # it did spin


def test_nothing_survived_gives_zero(settings: SimSettings) -> None:
    """A criterion failed even by the smallest impulse returns 0 with status none."""
    r = find_survivable_impulse("torque", 2.0, settings, criterion="grip", lo=50.0, hi=100.0)
    assert (r.magnitude, r.status, r.failure) == (0.0, "none", "wheel slipped")
    assert r.text.startswith("0 (<")


def test_bad_arguments(settings: SimSettings) -> None:
    with pytest.raises(ValueError, match="kind"):
        survivable_impulse("push", 5.0, settings)
    with pytest.raises(ValueError, match="torque_limit_Nm"):  # the settings object's own message
        survivable_impulse("force", -1.0, settings)
    with pytest.raises(ValueError, match="torque_limit_Nm"):  # checked before the first run
        limits_map((5.0, 0.0), settings)
    with pytest.raises(ValueError, match="criterion"):
        survivable_impulse("force", 5.0, settings, criterion="brave")
    with pytest.raises(ValueError, match="signs"):
        survivable_impulse("force", 5.0, settings, signs=(2.0,))


# ------------------------------------------------------------------ map and files
@pytest.fixture(scope="module")
def small_map(settings: SimSettings) -> LimitsMap:
    lines: list[str] = []
    r = limits_map((5.0, None), settings, progress=lines.append)
    assert len(lines) == 2 and lines[0].startswith("limit     5 N m:") and "none" in lines[1]
    return r


def test_map_rows_and_order(small_map: LimitsMap) -> None:
    up = small_map.values("force", "upright")
    grounded = small_map.values("force", "grounded")
    grip = small_map.values("force", "grip")
    # each criterion is stricter than the one before it
    assert all(a >= b * (1 - TOL) and b >= c * (1 - TOL) for a, b, c in zip(up, grounded, grip)), (up, grounded, grip)
    assert up[1] > up[0]  # no limit survives more than 5 N m
    d = small_map.as_dict()
    assert [row["torque_limit_Nm"] for row in d["rows"]] == [5.0, None]
    assert d["rows"][0]["force_N"]["upright"]["magnitude_N"] == up[0]
    assert small_map.runs > 0 and small_map.wall_s > 0.0  # speed is `make bench`'s, not a test's


def test_png_json_md_written(small_map: LimitsMap, tmp_path: Path) -> None:
    png = plot_limits_map(small_map, tmp_path / "map.png")
    data = png.read_bytes()
    assert data[:8] == b"\x89PNG\r\n\x1a\n" and len(data) > 20_000
    files = write_limits_map(small_map, tmp_path / "out")
    assert sorted(f.name for f in files) == ["limits_map.json", "limits_map.md", "limits_map.png"]
    d = json.loads((tmp_path / "out" / "limits_map.json").read_text())
    assert d["rows"][1]["torque_Nm"]["upright"]["status"] == "at_least"
    md = (tmp_path / "out" / "limits_map.md").read_text()
    assert "| 5 |" in md and "| none |" in md and ">= 200" in md
    assert not [p for p in tmp_path.iterdir() if p.name.startswith(".")]


def test_write_is_all_or_nothing(small_map: LimitsMap, tmp_path: Path, monkeypatch) -> None:
    """A failure after the figure leaves the old folder as it was; no temporary remains."""
    out = tmp_path / "out"
    out.mkdir()
    (out / "limits_map.md").write_text("old")

    def boom(result):
        raise RuntimeError("disk full")

    monkeypatch.setattr(limits_map_command, "format_limits_map_md", boom)
    with pytest.raises(RuntimeError, match="disk full"):
        write_limits_map(small_map, out)
    assert sorted(p.name for p in out.iterdir()) == ["limits_map.md"] and (out / "limits_map.md").read_text() == "old"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out"]


def test_the_old_names_are_still_importable() -> None:
    """Scripts that import the computation from the command module keep working."""
    from twddr_gen.closedloop import limits

    for name in ("limits_map", "find_survivable_impulse", "survivable_impulse", "LimitsMap", "ImpulseSearch",
                 "DEFAULT_TORQUE_LIMITS_NM"):
        assert getattr(limits_map_command, name) is getattr(limits, name)
    assert limits_map_command.impulse_run is impulse_run and limits_map_command.judge is judge


# --------------------------------------------------------------------------- CLI
def test_parse_limits() -> None:
    assert parse_limits("2, 7.5,none") == (2.0, 7.5, None)
    for bad in ("", "2,,3", "2,abc", "0", "-1", "nan"):
        with pytest.raises(ValueError):
            parse_limits(bad)


@pytest.mark.parametrize(
    "argv, needle",
    [
        (["--limits", "2,abc"], "'abc' is not a number"),
        (["--limits", "0"], "torque_limit_Nm = 0 N m must be positive"),
        (["--gains", "/nonexistent/gains.toml"], "/nonexistent/gains.toml"),
        (["--params", "/nonexistent/p.toml"], "/nonexistent/p.toml"),
        (["--recovery", "-1"], "--recovery"),
        (["--tol", "2"], "--tol"),
        (["--bogus"], "unrecognized arguments"),
        (["--profile", "nonesuch"], "nonesuch"),
    ],
)
def test_cli_bad_input(tmp_path: Path, capsys, argv: list[str], needle: str) -> None:
    out = tmp_path / "out"
    out.mkdir()
    (out / "keep.txt").write_text("old")
    code = main([*argv, "--out", str(out), "--quiet"])
    err = capsys.readouterr().err
    lines = err.strip().splitlines()
    assert code == 2
    assert len(lines) == 1 and "Traceback" not in err, err
    assert needle in lines[0], lines[0]
    assert sorted(p.name for p in out.iterdir()) == ["keep.txt"]
    assert not [p for p in tmp_path.iterdir() if p.name.startswith(".")]


def test_cli_bad_input_as_module(tmp_path: Path) -> None:
    """``python -m twddr_gen.simulate.limits_map`` itself: exit 2, one stderr line."""
    proc = subprocess.run([sys.executable, "-m", "twddr_gen.simulate.limits_map", "--limits", "x",
                           "--out", str(tmp_path / "o")], capture_output=True, text=True, timeout=60)
    assert proc.returncode == 2
    assert len(proc.stderr.strip().splitlines()) == 1, proc.stderr
    assert not (tmp_path / "o").exists()


def test_cli_writes_the_three_files(tmp_path: Path, capsys) -> None:
    gains = write_gains(tmp_path / "gains.toml", EXAMPLE_GAINS, "example gains for the tests")
    out = tmp_path / "out"
    code = main(["--gains", str(gains), "--limits", "10", "--out", str(out)])
    cap = capsys.readouterr()
    assert code == 0, cap.err
    assert sorted(p.name for p in out.iterdir()) == ["limits_map.json", "limits_map.md", "limits_map.png"]
    assert "limit    10 N m:" in cap.err  # the progress line
    d = json.loads((out / "limits_map.json").read_text())
    assert d["rows"][0]["torque_limit_Nm"] == 10.0
    v = d["rows"][0]["force_N"]["upright"]["magnitude_N"]
    assert math.isfinite(v) and v > 0
    assert str(gains) in d["notes"]["gains"]


def test_cli_uses_a_profile(tmp_path: Path, capsys) -> None:
    """``--profile recommended``: the profile's gains drive the map (no design run)."""
    out = tmp_path / "out"
    code = main(["--profile", "recommended", "--limits", "10", "--out", str(out), "--quiet"])
    assert code == 0, capsys.readouterr().err
    d = json.loads((out / "limits_map.json").read_text())
    assert "recommended" in d["notes"]["gains"] and "recommended" in d["notes"]["profile"]
    assert d["rows"][0]["force_N"]["upright"]["magnitude_N"] > 0

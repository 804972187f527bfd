"""Region of attraction (twddr_gen.closedloop.roa) and its files and command (twddr_gen.robust.roa_output).

Small grids throughout (a default grid is 2 x 21 x 21 points, a few seconds): each test
states what the physics or the layout must be, and each can fail.
"""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import numpy as np
import pytest

from twddr_gen.config.profiles import load_profile
from twddr_gen.config.settings import SimSettings
from twddr_gen.controllers.cascade import Cascade
from twddr_gen.robust.roa_output import JSON_NAME, PNG_NAME, roa_main, write_roa
from twddr_gen.closedloop.roa import (
    RecoveryCriteria,
    RegionOfAttraction,
    check_grid,
    initial_pitch_command,
    region_of_attraction,
    run_point,
    saturation_alpha0_rad,
    symmetric_axis,
)


@pytest.fixture(scope="module")
def recommended() -> SimSettings:
    return load_profile("recommended").settings


@pytest.fixture(scope="module")
def small(recommended: SimSettings) -> RegionOfAttraction:
    """5 x 5 per grid; alpha_0 in {-1.5, -0.75, 0, 0.75, 1.5} rad."""
    return region_of_attraction(recommended, grid=5, profile="recommended")


def test_region_contains_upright_rest_and_excludes_1_5_rad(small: RegionOfAttraction) -> None:
    a = small.alpha0_rad
    mid = len(a) // 2
    assert a[mid] == 0.0 and a[-1] == pytest.approx(1.5) and a[0] == pytest.approx(-1.5)
    # upright rest is the equilibrium the loop holds, in both grids
    assert small.recovered[mid, mid] and small.recovered_v0[mid, mid]
    # 1.5 rad (86 deg) at rest: the 80 N m limit cannot right the body, it falls
    for i in (0, -1):
        assert not small.recovered[i, mid] and small.fell[i, mid]
        assert not small.recovered_v0[i, mid]
    assert small.largest_alpha0_recovered_rad == pytest.approx(0.75)


def test_mirror_symmetry_gives_the_grids_of_every_run(recommended: SimSettings) -> None:
    """Running each mirror pair once (the default) equals running every point."""
    crit = RecoveryCriteria(duration_s=4.0, settle_s=2.5)
    kw = dict(grid=5, alpha0_max_rad=1.2, alpha_dot0_max_rad_s=6.0, v0_max_m_s=3.0, criteria=crit)
    half = region_of_attraction(recommended, **kw)
    full = region_of_attraction(recommended, symmetric=False, **kw)
    assert half.runs < full.runs == 2 * 25 - 5  # the column at rest is shared
    for name in ("recovered", "recovered_v0", "fell", "fell_v0", "lifted", "lifted_v0", "slipped", "slipped_v0"):
        np.testing.assert_array_equal(getattr(half, name), getattr(full, name), err_msg=name)
    # and the region is not trivially all or nothing on this grid
    assert 0 < full.recovered.sum() < full.recovered.size


def test_recovery_at_rest_is_an_interval_about_upright(recommended: SimSettings) -> None:
    """If alpha_0 = a is recovered at rest, every smaller |alpha_0| of the same sign is too."""
    crit = RecoveryCriteria()
    for sign in (1.0, -1.0):
        outcomes = [run_point(recommended, None, sign * a, criteria=crit)[0].recovered
                    for a in np.arange(0.1, 1.45, 0.1)]
        assert False in outcomes, "some lean below pi/2 must fail with an 80 N m limit"
        k = outcomes.index(False)
        assert k >= 3, outcomes  # 0.1 .. 0.3 rad recover (the linear range of the pitch loop)
        assert not any(outcomes[k:]), f"sign {sign:+g}: recovered again beyond the first failure: {outcomes}"


def test_json_layout(small: RegionOfAttraction, tmp_path: Path) -> None:
    d = json.loads(json.dumps(small.as_dict(), allow_nan=False))
    n = 5
    for key in ("alpha0_rad", "alpha_dot0_rad_s", "v0_m_s"):
        assert len(d[key]) == n and all(isinstance(x, float) for x in d[key])
    for key in ("recovered", "recovered_v0", "fell", "fell_v0", "wheel_lifted", "wheel_slipped",
                "wheel_lifted_v0", "wheel_slipped_v0"):
        grid = d[key]
        assert len(grid) == n and all(len(row) == n for row in grid), key
        assert all(isinstance(x, bool) for row in grid for x in row), key
    # indexed [i_alpha0][i_alpha_dot0]: the row at alpha_0 = 1.5 rad is not all True, the one at 0 holds rest
    assert d["recovered"][n // 2][n // 2] is True and d["recovered"][-1][n // 2] is False
    assert d["largest_alpha0_recovered_rad"] == pytest.approx(0.75)
    assert set(d["criteria"]) == {"alpha_band_rad", "alpha_dot_band_rad_s", "settle_s", "duration_s", "text"}
    assert d["criteria"]["alpha_band_rad"] == 0.05 and d["criteria"]["settle_s"] == 3.0
    assert d["saturation_estimate"]["alpha0_rad"] == pytest.approx(160.0 / load_profile("recommended").settings.gains.pitch.kp)
    assert d["torque_limit_Nm"] == 80.0 and d["profile"] == "recommended" and d["path"] in ("c-loop", "c", "python")


def test_initial_pitch_command_is_the_cascades_first_command() -> None:
    """The saturation estimate's u_0 equals what the cascade demands on its first sample."""
    for name in ("paper", "recommended"):
        s = load_profile(name).settings
        unlimited = dataclasses.replace(s.actuator, torque_limit_Nm=None)
        for a0, v0 in ((0.3, 0.0), (-0.7, 0.0), (0.2, 2.0), (-0.1, -3.0), (0.0, 1.5)):
            c = Cascade(s.gains, unlimited, s.sample_time_s)
            c.reset(alpha=a0, v=v0)
            c.update(0.0, 0.0, a0, v0, 0.0)
            u0 = float(initial_pitch_command(s.gains, s.actuator, s.sample_time_s, a0, v0_m_s=v0))
            assert u0 == pytest.approx(c.u, rel=1e-12, abs=1e-12), (name, a0, v0)
    # a forward lean asks for forward wheel torque (u > 0: the wheels drive back under the body)
    s = load_profile("recommended").settings
    assert initial_pitch_command(s.gains, s.actuator, s.sample_time_s, 0.2) > 0
    assert saturation_alpha0_rad(s.gains, s.actuator) == pytest.approx(2 * 80.0 / s.gains.pitch.kp)
    assert saturation_alpha0_rad(load_profile("paper").settings.gains, load_profile("paper").settings.actuator) is None


def test_axes_grid_and_criteria_checks() -> None:
    ax = symmetric_axis(1.5, 21)
    assert ax[10] == 0.0 and np.array_equal(ax[::-1], -ax) and ax[16] == 0.9
    for bad in (2, 4, 1, 0, -3, 3.0, True):
        with pytest.raises(ValueError, match="odd integer"):
            check_grid(bad)  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="longer than settle_s"):
        RecoveryCriteria(settle_s=5.0, duration_s=5.0)
    with pytest.raises(ValueError, match="alpha_band_rad"):
        RecoveryCriteria(alpha_band_rad=0.0)


@pytest.mark.parametrize("argv, needle", [
    (["--grid", "4"], "--grid 4 must be an odd integer"),
    (["--grid", "x"], "--grid 'x' is not an integer"),
    (["--profile", "nope"], "nope"),
    (["--params", "missing.toml"], "missing.toml"),
    (["--bogus"], "unrecognized arguments: --bogus"),
])
def test_roa_main_bad_input_is_one_line_exit_2_nothing_written(tmp_path: Path, capsys, argv: list[str],
                                                                needle: str) -> None:
    out = tmp_path / "robust"
    code = roa_main(argv + ["--out", str(out)])
    err = capsys.readouterr().err
    assert code == 2
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("python -m twddr_gen.robust roa: error:"), err
    assert needle in lines[0]
    assert not out.exists() and list(tmp_path.iterdir()) == []


def test_roa_main_out_is_a_file(tmp_path: Path, capsys) -> None:
    f = tmp_path / "afile"
    f.write_text("x")
    assert roa_main(["--out", str(f), "--grid", "3"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "not a directory" in err[0]
    assert f.read_text() == "x"


def test_roa_main_writes_json_and_png_and_keeps_other_files(tmp_path: Path, capsys) -> None:
    out = tmp_path / "robust"
    out.mkdir()
    (out / "summary.json").write_text("{}")  # a study's file in the same folder
    code = roa_main(["--profile", "recommended", "--grid", "3", "--out", str(out), "--quiet"])
    cap = capsys.readouterr()
    assert code == 0, cap.err
    assert "largest alpha_0 recovered at rest" in cap.out
    assert sorted(p.name for p in out.iterdir()) == sorted([JSON_NAME, PNG_NAME, "summary.json"])
    d = json.loads((out / JSON_NAME).read_text())
    assert len(d["recovered"]) == 3 and len(d["recovered_v0"][0]) == 3 and d["recovered"][1][1] is True
    assert (out / PNG_NAME).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert (out / "summary.json").read_text() == "{}"


def test_write_roa_paper_profile_without_a_limit(tmp_path: Path) -> None:
    """The paper profile (no torque limit): no saturation line; Table 1's cascade recovers only from rest."""
    r = region_of_attraction(load_profile("paper").settings, grid=3, profile="paper")
    assert r.saturation_alpha0_rad is None and r.torque_limit_Nm is None
    assert r.recovered[1, 1] and r.recovered.sum() == 1 and r.largest_alpha0_recovered_rad == 0.0
    written = write_roa(r, tmp_path / "o")
    assert [p.name for p in written] == [JSON_NAME, PNG_NAME] and all(p.is_file() for p in written)
    assert json.loads(written[0].read_text())["saturation_estimate"]["alpha0_rad"] is None

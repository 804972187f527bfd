"""Profile files: the shipped ones, round trips, and bad profiles (one line, exit 2)."""

from __future__ import annotations

import json
import math

import pytest

from twddr_gen.config.gains import TABLE1, write_gains
from twddr_gen.config.profiles import Profile, ProfileError, format_profile, load_profile, write_profile
from twddr_gen.simulate import SimSettings
from twddr_gen.simulate.__main__ import main as simulate_main
from twddr_gen.tune.__main__ import main as tune_main


def test_paper_profile_is_table1_without_limits():
    p = load_profile("paper")
    assert p.name == "paper"
    assert p.settings == SimSettings()
    assert p.settings.gains == TABLE1
    pl = p.settings.planner
    assert (pl.rho_x, pl.v_near, pl.v_far) == (0.5, 0.0, 12.0)
    assert pl.rho_theta == pytest.approx(math.pi / 50, rel=1e-15)
    assert pl.a_brake_max is None and pl.heading_slowdown is None and pl.a_lat_max is None
    a = p.settings.actuator
    assert a.torque_limit_Nm is None and a.alpha_ref_max_rad is None and a.v_ref_rate_max_m_s2 is None


@pytest.mark.parametrize("name", ["paper", "recommended"])
def test_shipped_profiles_round_trip(name, tmp_path):
    p = load_profile(name)
    f = write_profile(tmp_path / "p.toml", p)
    q = load_profile(f)
    assert q == p
    assert format_profile(q) == format_profile(p)


def test_a_changed_profile_round_trips(tmp_path):
    p = load_profile("recommended")
    s = p.settings
    p2 = Profile("mine", s.replace(seed=7, mu=0.8, planner=type(s.planner)(v_far=0.7, a_lat_max=0.3),
                                  actuator=type(s.actuator)(33.3, "clamping", None, False, None)),
                 "two\nlines", {"pm_deg": 50.0})
    q = load_profile(write_profile(tmp_path / "mine.toml", p2))
    assert q == p2 and q.settings.actuator.alpha_ref_max_rad is None and q.settings.seed == 7


def test_missing_tables_take_the_paper_values(tmp_path):
    f = tmp_path / "small.toml"
    f.write_text("[actuator]\ntorque_limit_Nm = 40\n")
    p = load_profile(f)
    assert p.name == "small"
    assert p.settings == SimSettings().replace(actuator=type(SimSettings().actuator)(40.0))


BAD = {
    "unknown-table": ("[plannr]\nrho_x = 1\n", "[plannr] is an unknown table"),
    "unknown-key": ("[planner]\nv_fat = 1.0\n", "planner.v_fat is not a planner key"),
    "not-a-number": ('[actuator]\ntorque_limit_Nm = "lots"\n', "actuator.torque_limit_Nm = 'lots' is not a number"),
    "negative": ("[planner]\nv_far = -1.0\n", "planner.v_far = -1 m/s must be >= 0"),
    "gain-missing": ("[gains.pitch]\nkp = 1.0\nki = 1.0\nkd = 0.0\n", "gains.pitch.derivative_filter_s is missing"),
    "seed": ("[simulation]\nseed = -3\n", "simulation.seed = -3 must be an integer in [0, 4294967295]"),
    "toml": ("[planner\n", "not valid TOML"),
    "tune": ("[tune]\npm_deg = 120.0\n", "tune.pm_deg = 120 deg must be in (0, 90)"),
}


@pytest.mark.parametrize("case", sorted(BAD))
def test_bad_profiles_give_one_line(case, tmp_path):
    text, needle = BAD[case]
    f = tmp_path / f"{case}.toml"
    f.write_text(text)
    with pytest.raises(ProfileError) as info:
        load_profile(f)
    msg = str(info.value)
    assert needle in msg and "\n" not in msg and str(f) in msg


@pytest.mark.parametrize("case", ["unknown-key", "negative", "toml"])
def test_bad_profile_exits_2_via_both_clis(case, tmp_path, capsys):
    text, needle = BAD[case]
    f = tmp_path / "bad.toml"
    f.write_text(text)
    out = tmp_path / "out"
    assert simulate_main(["7.1", "--profile", str(f), "--out", str(out), "--quiet"]) == 2
    err = capsys.readouterr().err.strip()
    assert needle in err and len(err.splitlines()) == 1
    assert tune_main(["--profile", str(f), "--out", str(out), "--quiet"]) == 2
    err = capsys.readouterr().err.strip()
    assert needle in err and len(err.splitlines()) == 1
    assert not out.exists()
    assert simulate_main(["7.1", "--profile", str(tmp_path / "nope.toml"), "--out", str(out)]) == 2
    assert "no such profile file" in capsys.readouterr().err


def test_gains_override_the_profile(tmp_path, capsys):
    g = write_gains(tmp_path / "g.toml", load_profile("recommended").settings.gains)
    out = tmp_path / "o"
    assert simulate_main(["7.1", "--profile", "paper", "--gains", str(g), "--duration", "2",
                          "--out", str(out), "--quiet"]) == 0
    e = json.loads((out / "metrics.json").read_text())["7.1"]
    assert e["config"]["profile"] == "paper" and e["config"]["gains"] == str(g)
    assert e["metrics"]["settling_time_s"] is not None  # the designed pitch loop settles; Table 1's does not
    out2 = tmp_path / "o2"
    assert simulate_main(["7.3a", "--profile", "recommended", "--duration", "1", "--out", str(out2),
                          "--quiet"]) == 0
    e2 = json.loads((out2 / "metrics.json").read_text())["7.3a"]
    assert e2["config"]["torque_limit_Nm"] == 80.0 and e2["duration_s"] == 1.0


def test_profile_targets_are_its_tune_table_at_its_sample_time():
    """Profile.targets(): the [tune] table's values, the profile's own sample time and delay;
    an override wins; an override out of range is one line naming it."""
    prof = load_profile("realistic")
    t = prof.targets()
    assert (t.sample_time_s, t.delay_samples) == (prof.settings.sample_time_s, prof.settings.delay_samples)
    assert t.delay_samples == 1  # the realistic profile's computation delay reaches the design
    for key, value in prof.tune.items():
        assert getattr(t, key) == value, key
    assert prof.targets(pm_deg=50.0, delay_samples=0).pm_deg == 50.0
    with pytest.raises(ValueError) as err:
        prof.targets(pm_deg=-1.0)
    assert "pm_deg" in str(err.value) and "\n" not in str(err.value)

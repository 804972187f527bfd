"""The top-level API (twddr_gen.run / study / design and the lazy re-exports) against the commands.

The functions are the commands without their folders: a run's metrics are the simulate
command's metrics.json entry (equal, value for value), a study's summary is the robust
command's summary.json (equal, the timing aside), a design's gains are the tuner's
gains.toml (the slow tier: a design takes about 25 s).
"""

from __future__ import annotations

import json
import subprocess
import sys

import pytest

import twddr_gen
from twddr_gen import api
from twddr_gen.config.gains import TABLE1
from twddr_gen.config.profiles import ProfileError, load_profile
from twddr_gen.robust.cli import main as robust_main
from twddr_gen.simulate.__main__ import main as simulate_main


def test_import_is_light_and_names_load_on_first_use():
    """``import twddr_gen`` loads neither NumPy nor python-control (PEP 562: the names load on
    first use); each exported name then resolves to its module's object."""
    code = ("import sys, twddr_gen; heavy = [m for m in ('numpy', 'control', 'scipy', 'matplotlib') "
            "if m in sys.modules]; print(heavy)")
    res = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60)
    assert res.returncode == 0 and res.stdout.strip() == "[]", res.stdout + res.stderr
    from twddr_gen import model, params
    assert twddr_gen.linear_system is model.linear_system and twddr_gen.load_params is params.load_params
    assert twddr_gen.load_profile is load_profile and twddr_gen.run is api.run
    assert set(twddr_gen.__all__) <= set(dir(twddr_gen))
    for name in twddr_gen.__all__:
        assert getattr(twddr_gen, name) is not None
    with pytest.raises(AttributeError, match="no attribute 'simulate_everything'"):
        twddr_gen.simulate_everything  # noqa: B018


@pytest.mark.parametrize("scenario, profile", [("7.1", "recommended"), ("7.3a", "realistic"), ("7.2", "paper")])
def test_run_gives_the_simulate_commands_metrics(scenario, profile, tmp_path):
    """twddr_gen.run's metrics equal the metrics.json entry of ``python -m twddr_gen.simulate`` for the
    same scenario and profile, key for key and value for value (the realistic profile on its
    motor-driven robot and estimates; the paper's 7.2, which falls)."""
    r = twddr_gen.run(scenario, profile)
    assert simulate_main([scenario, "--profile", profile, "--out", str(tmp_path), "--quiet"]) == 0
    entry = json.loads((tmp_path / "metrics.json").read_text())[scenario]
    assert r.metrics == entry["metrics"] and r.fell == entry["fell"] and r.verdict == entry["verdict"]
    assert r.scenario == scenario and r.message == r.trajectory.message
    assert len(r.trajectory["alpha"]) == len(r.trajectory.t)
    if profile == "realistic":
        assert "max_voltage_V" in r.metrics  # driven through the robot's motors
    if profile == "paper":
        assert r.fell


def test_run_takes_a_controller_a_seed_and_a_robot(tmp_path):
    """The LQR and another seed change the run as the command's --controller and --seed do; a
    Params object is the robot; bad input is one line."""
    lqr = twddr_gen.run("7.1", "recommended", controller="lqr", seed=3)
    assert simulate_main(["7.1", "--profile", "recommended", "--controller", "lqr", "--seed", "3",
                          "--out", str(tmp_path), "--quiet"]) == 0
    assert lqr.metrics == json.loads((tmp_path / "metrics.json").read_text())["7.1"]["metrics"]
    assert lqr.metrics != twddr_gen.run("7.1", "recommended").metrics
    from twddr_gen.params import DEFAULT
    assert not twddr_gen.run("7.1", "recommended", params=DEFAULT.replace(m=DEFAULT.m * 1.2)).fell
    for bad, exc, text in ((dict(scenario_id="7.9"), api.ApiError, "unknown scenario"),
                           (dict(scenario_id="7.1", seed=-1), api.ApiError, "seed"),
                           (dict(scenario_id="7.1", plant="lego"), api.ApiError, "unknown plant"),
                           (dict(scenario_id="7.1", controller="mpc"), twddr_gen.TwddrError, "controller"),
                           (dict(scenario_id="7.1", profile="no-such-profile"), ProfileError, "no-such-profile")):
        with pytest.raises(exc) as err:
            twddr_gen.run(**bad)
        assert text in str(err.value) and "\n" not in str(err.value)
        assert isinstance(err.value, twddr_gen.TwddrError)  # one except catches every bad argument


def test_study_gives_the_robust_commands_summary(tmp_path):
    """twddr_gen.study's summary equals the robust command's summary.json for the same study (three
    runs each of 7.1 and 7.3a, one worker), every rate, interval and percentile; the timing
    (wall_s) and the sensitivity (a file's extra) aside."""
    got = twddr_gen.study(["7.1", "7.3a"], runs=3, profile="recommended", seed=5, workers=1)
    assert robust_main(["7.1", "7.3a", "--runs", "3", "--seed", "5", "--workers", "1", "--profile", "recommended",
                        "--out", str(tmp_path / "o"), "--quiet"]) == 0
    ref = json.loads((tmp_path / "o" / "summary.json").read_text())
    ref.pop("sensitivity")
    for block in (got, ref):
        block["study"].pop("wall_s")
    assert json.loads(json.dumps(got)) == ref
    assert got["7.1"]["runs"] == 3 and got["study"]["runs"] == 6


def test_design_designs_on_the_profiles_robot_targets_and_uncertainty(monkeypatch):
    """twddr_gen.design hands the design what the tuner does: the recommended profile's targets
    (robust), its design models (both ends of c and its drawn robots) and its pool, Table 1 as
    the start; the realistic profile's motor robot, not robust. (The design itself: the slow
    test in tests/test_realistic.py.)"""
    seen = {}
    monkeypatch.setattr(api, "design_gains", lambda *a, **k: seen.update(args=a, kw=k) or "designed")
    assert twddr_gen.design("recommended") == "designed"
    prof = load_profile("recommended")
    params, targets, start = seen["args"]
    assert targets == prof.targets() and targets.robust and start == TABLE1
    assert len(seen["kw"]["models"]) == 2 + targets.robust_samples and len(seen["kw"]["pool"]) == targets.pool_samples
    assert seen["kw"]["motor"] is None
    twddr_gen.design("realistic")
    assert seen["kw"]["motor"] is not None and seen["kw"]["models"] == [] and not seen["args"][1].robust


def test_load_params_takes_a_mapping_as_a_file():
    """load_params of a mapping checks it as a file's keys: the rest defaulted, a bad value one line."""
    p, defaulted = twddr_gen.load_params({"m": 3.0, "L": 0.35})
    assert (p.m, p.L) == (3.0, 0.35) and "m" not in defaulted and "r" in defaulted
    with pytest.raises(twddr_gen.TwddrError) as err:
        twddr_gen.load_params({"m": -1.0})
    assert "m" in str(err.value) and "\n" not in str(err.value)

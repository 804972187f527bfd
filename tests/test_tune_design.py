"""Design (twddr_gen.linear.design): targets, Table 1's verdict, a perturbed robot."""

from __future__ import annotations

import math

import pytest

from twddr_gen.config.gains import TABLE1
from twddr_gen.params import DEFAULT, load_params
from twddr_gen.config.targets import Targets
from twddr_gen.linear.design import analyse_gains, design_gains


def test_targets_validation_and_defaults():
    t = Targets()
    assert (t.pm_deg, t.gm_db, t.ms, t.crossover_ratio, t.pitch_settling_s) == (45.0, 6.0, 2.0, 5.0, 1.0)
    assert t.crossover_limit == pytest.approx(math.pi / (10 * 1e-3))
    tight = t.tightened(0.01)
    assert tight.pm_deg > t.pm_deg and tight.ms < t.ms and tight.pitch_settling_s < t.pitch_settling_s
    for bad in (dict(pm_deg=-1.0), dict(ms=0.5), dict(gm_db=float("nan")), dict(sample_time_s=0.0)):
        with pytest.raises(ValueError) as err:
            Targets(**bad)
        assert "\n" not in str(err.value) and next(iter(bad)) in str(err.value)


def test_table1_verdict_on_the_model():
    # what Table 1's gains do on the derived model (reported in out/tune/report.md)
    (ap, av, ay), checks = analyse_gains(TABLE1)
    by = {(c.loop, c.name): c for c in checks}
    assert ap.stable and by[("pitch", "phase margin")].ok
    assert not by[("pitch", "pitch settling")].ok  # 1.39 s > 1 s
    assert ap.step.settling_time == pytest.approx(1.39, abs=0.01)
    assert not av.stable and not by[("velocity", "stable")].ok
    assert ay.stable and not by[("yaw_rate", "sampled stability")].ok


def test_perturbed_robot_meets_targets_or_says_which_not(tmp_path):
    # a heavier robot with a higher centre of mass, from a user's file (L x 1.5, m x 2)
    path = tmp_path / "robot.toml"
    path.write_text(f"L = {DEFAULT.L * 1.5!r}\nm = {DEFAULT.m * 2!r}\n")
    params, defaulted = load_params(path)
    assert params.L == pytest.approx(0.58425) and "L" not in defaulted
    targets = Targets()
    d = design_gains(params, targets, TABLE1)
    if d.met:
        # independent re-check from the gains alone
        _, checks = analyse_gains(d.gains, params, targets, "designed")
        assert all(c.ok for c in checks), [c.text for c in checks if not c.ok]
        assert d.velocity.analysis.internally_stable
    else:  # a clear statement of each failed target with its value
        for c in d.failures():
            assert c.text and any(ch.isdigit() for ch in c.text) and c.violation > 0
        pytest.fail("the design did not meet every target on the perturbed robot: "
                    + "; ".join(f"{c.loop} {c.text}" for c in d.failures()))

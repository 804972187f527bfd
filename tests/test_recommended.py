"""The recommended profile meets issue 5's criteria on the nonlinear model.

The runs are the profile's own (7.3 60 s, 7.4 41 s): at about 200x real time all nine
take about 3 s of wall time, so nothing is shortened except 7.4, run for 25 s (enough
for the pursuit to cross +-pi at least twice). Criteria, with their tolerances: upright;
7.3a-d final distance <= 0.1 m and final speed <= 0.05 m/s; 7.4 yaw set point crosses
+-pi and never steps by pi/2 or more between samples; no wheel lifts or slips in 7.3 and
7.4 (mu = 1, derived loads); the disturbance runs keep the paper's magnitudes.
"""

from __future__ import annotations

import pytest
from same_controllers import assert_same_controllers

from twddr_gen.config.profiles import load_profile
from twddr_gen.simulate import SCENARIO_IDS, build_scenario, compute_metrics, run_scenario

PROFILE = load_profile("recommended")


@pytest.fixture(scope="module")
def results():
    s = PROFILE.settings
    rl = s.run_lengths
    s = s.replace(run_lengths=type(rl)(rl.force_s, rl.torque_s, rl.stationary_s, 25.0, 25.0))
    out = {}
    for rid in SCENARIO_IDS:
        sc = build_scenario(rid, s)
        out[rid] = compute_metrics(sc, run_scenario(sc, s), s)
    return out


def test_profile_states_its_limits():
    s = PROFILE.settings
    assert s.actuator.torque_limit_Nm is not None
    assert s.run_lengths.stationary_s <= 60.0
    assert s.moving_target.speed_m_s > s.planner.v_far  # faster than the robot's top set point
    assert s.planner.v_far < s.actuator.torque_limit_Nm * 0.05 / 1.0  # below v_max = tau r / c
    assert s.disturbances.force_max_N == 50.0 and s.disturbances.torque_max_Nm == 20.0
    assert s.mu == 1.0


@pytest.mark.parametrize("rid", SCENARIO_IDS)
def test_every_run_stays_upright(results, rid):
    assert not results[rid]["fell"], results[rid]["message"]


@pytest.mark.parametrize("rid", ["7.3a", "7.3b", "7.3c", "7.3d"])
def test_stationary_target_reached_and_held(results, rid):
    m = results[rid]["metrics"]
    assert m["final_distance_m"] <= 0.1
    assert m["final_speed_m_s"] <= 0.05
    assert m["target_held"] is True


@pytest.mark.parametrize("rid", ["7.4ccw", "7.4cw"])
def test_pursuit_through_pi_with_continuous_yaw_set_point(results, rid):
    m = results[rid]["metrics"]
    assert m["yaw_setpoint_crossings"] >= 1
    assert m["yaw_setpoint_continuous"] is True
    assert m["max_yaw_setpoint_step_rad"] < 0.5


@pytest.mark.parametrize("rid", ["7.3a", "7.3b", "7.3c", "7.3d", "7.4ccw", "7.4cw"])
def test_no_wheel_lifts_or_slips_in_navigation(results, rid):
    m = results[rid]["metrics"]
    assert m["wheel_lifted"] is False and m["wheel_slipped"] is False
    assert m["min_normal_load_N"] > 0.0
    assert m["max_traction_over_load"] < 1.0


@pytest.mark.parametrize("rid", SCENARIO_IDS)
def test_metrics_carry_the_issue_5_keys(results, rid):
    m = results[rid]["metrics"]
    for key in ("max_torque_Nm", "wheel_lifted", "wheel_slipped", "min_normal_load_N"):
        assert key in m
    assert m["max_torque_Nm"] <= PROFILE.settings.actuator.torque_limit_Nm + 1e-9
    if rid.startswith("7.3"):
        assert "final_speed_m_s" in m
    if rid.startswith("7.4"):
        assert isinstance(m["yaw_setpoint_continuous"], bool)


def test_committed_gains_are_a_fixed_point_of_the_robust_design():
    """The fast tier's half of the test below: the shipped gains are where the robust design
    (``python -m twddr_gen.tune --profile recommended``) stops. Its constraint generation ends
    when no robot of the pool violates a target; from the shipped gains none does (every
    violation 0, on the same tightened targets and fast evaluation the design scores with,
    twddr_gen.linear.design.pool_violations), and every target holds on the nominal robot
    and on each design model (both ends of c and the drawn robots: the full analysis the
    report gives, exit code 0). That the gains are the optimizer's own result, not just a
    point that passes, is the slow test's full re-design."""
    from twddr_gen.config.uncertainty import choose_uncertainty
    from twddr_gen.linear.design import check_models, pool_violations
    from twddr_gen.params import DEFAULT
    from twddr_gen.tune.__main__ import robust_models

    targets = PROFILE.targets()
    assert targets.robust and targets.pool_samples > 0
    uncertainty, _ = choose_uncertainty(None, PROFILE.uncertainty, PROFILE.name)
    design, pool, _ = robust_models(uncertainty, DEFAULT, targets.robust_samples, targets.pool_samples,
                                    targets.check_samples, targets.robust_seed)
    gains = PROFILE.settings.gains
    bad = [(label, v) for label, v in pool_violations(gains, pool, targets) if v > 0.0]
    assert not bad, f"pool robots that would join the design: {bad}"
    checked = check_models(gains, [("nominal", DEFAULT)] + design, targets)
    assert checked.met, [(m.label, [c.text for c in m.checks if not c.ok]) for m in checked.models if not m.met]


@pytest.mark.slow
def test_committed_gains_are_the_tuners_design(tmp_path):
    """The profile's gains are what `python -m twddr_gen.tune --profile recommended` designs
    (a robust design: [tune] robust = true), and that design meets every one of the
    profile's tuner targets on every design model (exit code 0); its report gives the worst
    case of each target over the design models and over the check draws.

    Compared as controllers, not digit by digit: each loop's C(jw) at a tenth of, at and ten
    times the committed loop's crossover agrees to 1e-3 relative (a gain that does not matter
    there, like the yaw loop's K_P of about 1e-3 beside K_I = 8.5, may move with the
    optimizer's path on another CPU's BLAS); filters and set-point weights exactly."""
    from twddr_gen.config.gains import load_gains
    from twddr_gen.linear.loops import pitch_loop, velocity_loop, yaw_rate_loop
    from twddr_gen.tune.__main__ import main

    out = tmp_path / "t"
    assert main(["--profile", "recommended", "--out", str(out), "--quiet"]) == 0
    designed = load_gains(out / "gains.toml")
    committed = PROFILE.settings.gains
    loops = {"pitch": pitch_loop(), "velocity": velocity_loop(committed.pitch), "yaw_rate": yaw_rate_loop()}
    assert_same_controllers(designed, committed, loops)
    report = (out / "report.md").read_text()
    assert "## Robust design" in report and "check models: worst" in report

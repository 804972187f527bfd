"""Tests of the Section 7 experiments, src/twddr_gen/simulate/scenarios.py and metrics.py.

The closed loop with stabilizing gains (EXAMPLE_GAINS; Table 1's outer loops do not
stabilize this model, see test_table1_outer_loops_fail_and_are_diagnosed) stays
upright through 7.1 within the paper's bound; each stationary target is reached (with a
2 m/s speed set point, 15 s); the pursuit winds through +-pi without a jump; metrics
are defined as documented.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from example_gains import EXAMPLE_GAINS
from twddr_gen.config.gains import TABLE1
from twddr_gen.controllers.planner import PlannerSettings
from twddr_gen.simulate import (
    SCENARIO_IDS,
    STATIONARY_TARGETS,
    RunLengths,
    SimSettings,
    build_scenario,
    compute_metrics,
    expand_scenarios,
    run_scenario,
)
from twddr_gen.simulate.diagnostics import loop_checks
from twddr_gen.closedloop.metrics import settling_times

STABLE = SimSettings(gains=EXAMPLE_GAINS)


def _run(run_id: str, settings: SimSettings = STABLE):
    sc = build_scenario(run_id, settings)
    traj = run_scenario(sc, settings)
    return sc, traj, compute_metrics(sc, traj, settings)


def test_upright_through_7_1_within_the_papers_bound():
    """The full 10 s of force impulses: never falls, |alpha| below the paper's 0.47 rad."""
    sc, traj, e = _run("7.1")
    assert not e["fell"] and e["fall_time_s"] is None
    assert 0.01 < e["metrics"]["max_abs_alpha_rad"] < 0.47
    assert e["metrics"]["max_abs_force_N"] <= 50.0
    assert sc.velocity_loop is False and sc.yaw_rate_loop is False  # "uncontrolled"
    assert np.all(traj.alpha_ref == 0.0) and np.all(traj.phi == 0.0)


def test_7_2_yaw_rate_error_recovers():
    sc, traj, e = _run("7.2")
    m = e["metrics"]
    assert not e["fell"] and sc.yaw_rate_loop and not sc.velocity_loop
    assert m["pulses_recovered"] == "4/4" and 0.0 < m["recovery_time_s"] < 1.0
    assert 0.0 < m["max_abs_tau_d_Nm"] <= 20.0


@pytest.mark.parametrize("run_id", sorted(STATIONARY_TARGETS))
def test_each_stationary_target_is_reached(run_id):
    """With the speed set point lowered to 2 m/s (Table 1's 12 m/s at a yaw-rate ceiling of
    pi/3 rad/s turns on an 11.5 m radius, wider than the targets behind the start) the
    robot comes within rho_x = 0.5 m of each target, upright, within 15 s."""
    s = STABLE.replace(planner=PlannerSettings(v_far=2.0), run_lengths=RunLengths(stationary_s=15.0))
    sc, traj, e = _run(run_id, s)
    m = e["metrics"]
    assert not e["fell"]
    assert m["arrival_time_s"] is not None and m["arrival_time_s"] < 12.0
    assert m["min_distance_m"] <= 0.5
    tx, ty = STATIONARY_TARGETS[run_id]
    d0 = math.hypot(tx, ty)
    assert m["arrival_time_s"] > (d0 - 0.5) / 2.0  # not faster than the speed set point allows


def test_pursuit_winds_through_pi_without_a_jump():
    """12 s of 7.4cw: the desired yaw crosses -pi at least once and never jumps."""
    s = STABLE.replace(run_lengths=RunLengths(moving_s=12.0))
    sc, traj, e = _run("7.4cw", s)
    m = e["metrics"]
    assert not e["fell"]
    assert m["yaw_setpoint_crossings"] >= 1 and m["yaw_setpoint_continuous"]
    assert m["max_yaw_setpoint_step_rad"] < 0.1
    assert np.nanmin(traj.theta_des) < -math.pi
    assert m["final_distance_m"] > 0.5  # the target is faster than the robot: never caught
    assert sc.target.speed > 12.0


def test_table1_outer_loops_fail_and_are_diagnosed():
    """Table 1 on the derived model: 7.1 (pitch only) stays up; the velocity loop is
    unstable in continuous time and the yaw-rate loop diverges when sampled at 1 ms.
    The runs report it."""
    s = SimSettings()
    assert s.gains == TABLE1
    assert not _run("7.1", s)[2]["fell"]
    e72 = _run("7.2", s)[2]
    assert e72["fell"] and e72["end_reason"] == "non-finite"
    e73 = _run("7.3a", s.replace(run_lengths=RunLengths(stationary_s=1.0)))[2]
    assert e73["fell"] and e73["verdict"].startswith("no: fell")
    checks = loop_checks(TABLE1)
    assert not checks["pitch"]["sampled_fell"]
    assert checks["velocity"]["continuous_stable"] is False and checks["velocity"]["sampled_fell"]
    assert checks["yaw_rate"]["continuous_stable"] is True and checks["yaw_rate"]["sampled_fell"]


def test_settling_time_definition():
    """A decaying oscillation after a pulse at 1 s: settles where |x| last leaves 2 % of
    the peak; a window that ends outside the band gives None."""
    t = np.arange(4001) * 1e-3  # 0 .. 4 s, like a trajectory's sample times
    x = np.where(t >= 1.0, np.exp(-3.0 * (t - 1.0)) * np.sin(10 * (t - 1.0)), 0.0)
    (st,) = settling_times(t, x, [1.0], 4.0, floor=1e-6)
    peak = np.abs(x).max()
    last_out = t[np.nonzero(np.abs(x) > 0.02 * peak)[0][-1]]
    assert st == pytest.approx(last_out - 1.0 + 1e-3, abs=1e-9)
    assert settling_times(t, x, [1.0], 1.5, floor=1e-6, run_end_s=1.4) == [None]
    (short,) = settling_times(t[:1300], x[:1300], [1.0], 1.3, floor=1e-6)
    assert short is None


def test_scenario_ids_and_groups():
    assert SCENARIO_IDS == ("7.1", "7.2", "7.3a", "7.3b", "7.3c", "7.3d", "7.4ccw", "7.4cw", "7.5")
    assert expand_scenarios([]) == list(SCENARIO_IDS) == expand_scenarios(["all"])
    assert expand_scenarios(["7.4", "7.1"]) == ["7.1", "7.4ccw", "7.4cw"]
    with pytest.raises(KeyError, match="unknown scenario"):
        expand_scenarios(["7.6"])
    sc = build_scenario("7.5", STABLE)
    assert sc.force is not None and sc.torque is not None and sc.duration_s == 41.0
    assert build_scenario("7.2").duration_s == 4.5 and len(build_scenario("7.2").torque.amplitudes) == 4


def test_velocity_loop_in_disturbance_runs_holds_the_robot_in_place():
    """[disturbances] velocity_loop: off (the paper) 7.1/7.2 leave the speed free; on, they
    close it at v_ref = 0, and the drift a 50 N pulse train leaves is taken out."""
    from twddr_gen.config.settings import DisturbanceSettings

    on = STABLE.replace(disturbances=DisturbanceSettings(velocity_loop=True))
    for rid in ("7.1", "7.2"):
        assert build_scenario(rid, STABLE).velocity_loop is False
        assert build_scenario(rid, on).velocity_loop is True
    for rid in ("7.3a", "7.4ccw", "7.5"):  # the navigation runs are not affected
        assert build_scenario(rid, on) == build_scenario(rid, STABLE)
    _, free, _ = _run("7.1")
    _, held, m = _run("7.1", on)
    assert not m["fell"]
    assert abs(held["v"][-1]) < 0.5 * abs(free["v"][-1])
    assert abs(held["x"][-1]) < abs(free["x"][-1])

"""The `realistic` profile (issue 11, item 6): the motor-driven example robot, voltage-limited,
with the gains the tuner designs for it, Section 7 with the velocity loop closed in 7.1/7.2.

Current bounds, and why: the datasheet's continuous current of the FAULHABER 3564 K 024 B is
2.5 A, a thermal rating, so it bounds the root mean square of each motor's current over a run
(every run) and, for the runs without the paper's 20 N m yaw impulses (7.1, 7.3, 7.4), the peak
too; the peak in 7.2 and 7.5 (those impulses last 50 ms) must stay below the stall current at
the supply, V_max / R_a = 20 A. The runs are the profile's own lengths (about 4 s of wall time
for all nine on the compiled model).
"""

from __future__ import annotations

import contextlib
import io
import json
from pathlib import Path

import numpy as np
import pytest
from same_controllers import assert_same_controllers

from twddr_gen.config.profiles import BUILTIN_PROFILES, load_profile, profile_robot
from twddr_gen.params import load_robot
from twddr_gen.simulate import SCENARIO_IDS, build_scenario, compute_metrics, run_scenario

PROFILE = load_profile("realistic")
CONTINUOUS_A = 2.5  # datasheet continuous current [A]
YAW_IMPULSE_RUNS = ("7.2", "7.5")


def test_profile_loads_and_names_its_robot():
    assert "realistic" in BUILTIN_PROFILES and PROFILE.name == "realistic"
    assert PROFILE.robot == "motor_example"
    params, motor, defaulted = load_robot(profile_robot(PROFILE))
    assert motor is not None and motor.n_g == 16.0 and motor.V_max == 24.0 and not defaulted
    s = PROFILE.settings
    assert s.actuator.torque_limit_Nm is None  # the supply is the limit
    assert s.disturbances.velocity_loop is True
    assert s.disturbances.force_max_N == 50.0 and s.disturbances.torque_max_Nm == 20.0
    assert not PROFILE.tune.get("robust", False)
    assert s.planner.v_far < motor.V_max / (motor.K_b * motor.n_g) * params.r  # below the no-load speed
    for word in ("FAULHABER", "16:1", "24 V", "2.5 A", "velocity loop"):
        assert word in PROFILE.description, word


@pytest.fixture(scope="module")
def runs():
    params, motor, _ = load_robot(profile_robot(PROFILE))
    s = PROFILE.settings
    out = {}
    for rid in SCENARIO_IDS:
        sc = build_scenario(rid, s)
        traj = run_scenario(sc, s, params, motor=motor)
        out[rid] = (traj, compute_metrics(sc, traj, s))
    return out, motor


def test_section7_upright_on_the_motor_model_with_currents_in_bounds(runs):
    results, motor = runs
    stall = motor.V_max / motor.R_a
    for rid, (traj, entry) in results.items():
        assert not entry["fell"], (rid, entry["message"])
        i = traj.extras["currents"]
        assert i.shape[0] > 0 and np.all(np.isfinite(i)), rid
        rms = np.sqrt(np.mean(i ** 2, axis=0)).max()
        peak = np.abs(i).max()
        assert rms <= CONTINUOUS_A, (rid, rms)
        assert peak <= (stall if rid in YAW_IMPULSE_RUNS else CONTINUOUS_A), (rid, peak)
        assert np.abs(traj.extras["voltages"]).max() <= motor.V_max * (1 + 1e-12), rid
    for rid in ("7.3a", "7.3b", "7.3c", "7.3d"):
        m = results[rid][1]["metrics"]
        assert m["final_distance_m"] <= 0.1 and m["target_held"], (rid, m["final_distance_m"])


def test_the_loops_read_estimates_and_meet_the_sensor_targets(runs):
    """The sensors issue's targets for this profile (the loops on the complementary
    estimate from the MPU-6050 and the encoders, one sample of delay): 7.1 upright with a
    pitch estimate RMS error <= 0.02 rad; 7.3a-d reached and held (<= 0.1 m, <= 0.05 m/s)."""
    results, _ = runs
    s = PROFILE.settings
    assert s.estimator.kind == "complementary" and s.delay_samples == 1
    m = results["7.1"][1]["metrics"]
    assert not results["7.1"][1]["fell"] and m["pitch_estimate_rms_error_rad"] <= 0.02, m
    for rid in ("7.3a", "7.3b", "7.3c", "7.3d"):
        m = results[rid][1]["metrics"]
        assert m["final_distance_m"] <= 0.1 and m["final_speed_m_s"] <= 0.05 and m["target_held"], rid
        assert "pitch_estimate_rms_error_rad" in m


@pytest.fixture(scope="module")
def tuned(tmp_path_factory):
    """`python -m twddr_gen.tune --profile realistic` (about 25 s), run once."""
    from twddr_gen.tune.__main__ import main
    out = tmp_path_factory.mktemp("tune") / "t"
    buf = io.StringIO()
    with contextlib.redirect_stdout(buf):
        code = main(["--profile", "realistic", "--out", str(out)])
    return code, out, buf.getvalue()


def test_shipped_gains_meet_every_target_on_the_motor_plant():
    """The fast tier's half of the two tuner tests below: realistic.toml's gains, analysed on
    the plant the cascade sees through its robot's DC motors (the plant the design is made on),
    meet every one of the profile's tuner targets, with the computation delay it states. That
    they are the tuner's own result is the slow tests' full re-design."""
    from twddr_gen.linear.design import analyse_gains
    params, motor, _ = load_robot(profile_robot(PROFILE))
    assert motor is not None
    s = PROFILE.settings
    targets = PROFILE.targets()
    _, checks = analyse_gains(s.gains, params, targets, "shipped", motor)
    assert checks and all(c.ok for c in checks), [c.text for c in checks if not c.ok]


@pytest.mark.slow
def test_tuner_designs_on_the_motor_plant_and_meets_every_target(tuned):
    """The design for the example motor robot meets every target (exit 0), says it is on the
    motor-driven plant with the motor's numbers, and its 7.1 check runs through the motors."""
    code, out, said = tuned
    assert code == 0, said
    assert "motor-driven plant: n_g = 16" in said and "V_max = 24 V" in said
    report = (out / "report.md").read_text()
    assert "**motor-driven**" in report and "stall torque n_g K_t V_max / R_a = 6.44 N m" in report
    assert "driven through its DC motors" in report
    assert "Every target met." in (out / "gains.toml").read_text()


@pytest.mark.slow
def test_committed_gains_are_the_tuners_design(tuned):
    """realistic.toml's gains are what the tuner designs for it, compared as controllers:
    C(jw) at a tenth of, at and ten times each committed loop's crossover (on the driven
    plant) to 1e-3 relative; filters and set-point weights exactly."""
    from twddr_gen.config.gains import load_gains
    from twddr_gen.linear.loops import pitch_loop, velocity_loop, yaw_rate_loop

    _, out, _ = tuned
    params, motor, _ = load_robot(profile_robot(PROFILE))
    designed = load_gains(out / "gains.toml")
    committed = PROFILE.settings.gains
    loops = {"pitch": pitch_loop(params, motor), "velocity": velocity_loop(committed.pitch, params, motor=motor),
             "yaw_rate": yaw_rate_loop(params, motor)}
    assert_same_controllers(designed, committed, loops)


def test_simulate_runs_the_profiles_robot(tmp_path):
    """`python -m twddr_gen.simulate --profile realistic` drives the motor model without --params
    (currents and voltages in metrics.json); --params overrides the robot (Table 1's torque model)."""
    from twddr_gen.simulate.__main__ import main
    out = tmp_path / "s"
    assert main(["7.1", "--profile", "realistic", "--duration", "3", "--out", str(out), "--quiet"]) == 0
    m = json.loads((out / "metrics.json").read_text())["7.1"]["metrics"]
    assert m["max_current_A"] > 0.1 and 0 < m["max_voltage_V"] <= 24.0  # pushes at 0.5 s, 1.5 s, ...
    table1 = tmp_path / "table1.toml"
    table1.write_text("m = 2.575\n")
    out2 = tmp_path / "s2"
    assert main(["7.1", "--profile", "realistic", "--params", str(table1), "--duration", "1", "--out", str(out2),
                 "--quiet"]) == 0
    assert "max_current_A" not in json.loads((out2 / "metrics.json").read_text())["7.1"]["metrics"]
    assert Path(out2 / "metrics.md").is_file()


@pytest.mark.slow
def test_design_function_gives_the_tuners_gains(tuned):
    """twddr_gen.design("realistic") designs what `python -m twddr_gen.tune --profile realistic`
    writes: the same gains to the digits gains.toml keeps (the same design, run twice)."""
    import twddr_gen
    from twddr_gen.config.gains import load_gains

    _, out, _ = tuned
    d = twddr_gen.design("realistic")
    assert d.met
    written = load_gains(out / "gains.toml")
    for loop in ("pitch", "velocity", "yaw_rate"):
        g, w = getattr(d.gains, loop), getattr(written, loop)
        for name in ("kp", "ki", "kd", "derivative_filter_s", "setpoint_weight"):
            assert getattr(g, name) == pytest.approx(getattr(w, name), rel=1e-9, abs=1e-15), (loop, name)

"""The LQR beside the PID cascade (issue 13): design, files, controller, closed loop.

Tolerances: matrices that two python-control/SciPy routes compute from the same numbers agree
to rtol 1e-9 (a Riccati solve and two matrix exponentials, far from ill-conditioned here);
set points on the nonlinear model are tracked to 1e-4 of their value over the last of 60 s (on
Table 1's robot the error is below 1e-5 after 30 s; with c = 1.5 a slow oscillation that the
nominal design leaves, period about 25 s, has decayed below 1e-5 by 54 s: measured).
"""

from __future__ import annotations

import json
import subprocess
import sys

import control as ct
import numpy as np
import pytest
import scipy.signal

import twddr_gen.model as model
from twddr_gen.config.gains import load_gain_file, write_lqr_gains
from twddr_gen.config.profiles import ProfileError, load_profile
from twddr_gen.controllers.lqr import LQR, LQR_STATES, PLANT_STATES, LQRGains
from twddr_gen.linear.lqr import analyse_controller, design_lqr, lqr_controller, plant_model
from twddr_gen.params import load_robot
from twddr_gen.core.schema import SettingError
from twddr_gen.closedloop.contact import mujoco_available
from twddr_gen.closedloop.engine import RunSpec, simulate
from twddr_gen.simulate import build_scenario, compute_metrics, run_scenario
from twddr_gen.tune.__main__ import main as tune_main

RECOMMENDED = load_profile("recommended")
TS = RECOMMENDED.settings.sample_time_s


@pytest.fixture(scope="module")
def tuned(tmp_path_factory):
    out = tmp_path_factory.mktemp("lqr") / "out"
    assert tune_main(["--method", "lqr", "--profile", "recommended", "--out", str(out), "--quiet"]) == 0
    return out, json.loads((out / "lqr.json").read_text())


def test_lqr_json_keys_and_labels(tuned):
    _, j = tuned
    for key in ("states", "inputs", "sample_time_s", "A_d", "B_d", "Q", "R", "K", "closed_loop_eigenvalues"):
        assert key in j, key
    assert j["states"][:4] == ["alpha", "v", "theta_dot", "alpha_dot"]
    assert all(s in model.STATES for s in j["states"][:4])  # the contract's names for the plant states
    assert j["inputs"] == ["tau_L", "tau_R"]
    assert j["sample_time_s"] == TS
    assert np.shape(j["K"]) == (2, 6) and np.shape(j["A_d"]) == (6, 6) and np.shape(j["B_d"]) == (6, 2)


def test_K_is_dlqr_of_the_written_matrices(tuned):
    _, j = tuned
    K, _, _ = ct.dlqr(np.array(j["A_d"]), np.array(j["B_d"]), np.array(j["Q"]), np.array(j["R"]))
    np.testing.assert_allclose(j["K"], K, rtol=1e-9, atol=1e-9)


def test_plant_block_is_the_zoh_discretization_of_linear_system(tuned):
    _, j = tuned
    lin = model.linear_system()
    # scipy's cont2discrete, not python-control's sample_system (which the design uses)
    Ad, Bd, *_ = scipy.signal.cont2discrete((lin.A, lin.B, np.eye(7), np.zeros((7, 4))), TS, method="zoh")
    keep = [model.STATES.index(s) for s in PLANT_STATES]
    A, B = np.array(j["A_d"]), np.array(j["B_d"])
    np.testing.assert_allclose(A[:4, :4], Ad[np.ix_(keep, keep)], rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(B[:4], Bd[np.ix_(keep, [0, 1])], rtol=1e-9, atol=1e-12)
    # the integrators: z+ = z + T_s (r - y) for y = v, theta_dot; no input enters them
    expected = np.zeros((2, 6))
    expected[0, PLANT_STATES.index("v")] = expected[1, PLANT_STATES.index("theta_dot")] = -TS
    expected[:, 4:] = np.eye(2)
    np.testing.assert_array_equal(A[4:], expected)
    np.testing.assert_array_equal(B[4:], 0.0)


def test_closed_loop_eigenvalues_inside_the_unit_circle(tuned):
    _, j = tuned
    eig = np.array([complex(re, im) for re, im in j["closed_loop_eigenvalues"]])
    assert np.max(np.abs(eig)) < 1.0
    A, B, K = (np.array(j[k]) for k in ("A_d", "B_d", "K"))
    np.testing.assert_allclose(np.sort_complex(np.linalg.eigvals(A - B @ K)), np.sort_complex(eig), rtol=1e-9)


def test_gain_file_reads_back_and_runs(tuned, tmp_path):
    out, j = tuned
    pid, lqr = load_gain_file(out / "gains.toml")
    assert pid is None and lqr is not None
    np.testing.assert_array_equal(np.array(lqr.K), np.array(j["K"]))
    path = write_lqr_gains(tmp_path / "g.toml", lqr)
    assert load_gain_file(path)[1] == lqr
    r = subprocess.run([sys.executable, "-m", "twddr_gen.simulate", "7.1", "--profile", "recommended", "--gains",
                        str(out / "gains.toml"), "--controller", "lqr", "--out", str(tmp_path / "sim"), "--quiet"],
                       capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    assert json.loads((tmp_path / "sim" / "metrics.json").read_text())["7.1"]["fell"] is False


def test_recommended_profile_holds_the_tuners_lqr():
    s = RECOMMENDED.settings
    lqr = s.lqr
    d = design_lqr(None, lqr.limits, s.sample_time_s, None, s.actuator.torque_limit_Nm,
                   (lqr.v_setpoint_weight, lqr.theta_dot_setpoint_weight))
    np.testing.assert_allclose(np.array(lqr.K), d.K, rtol=1e-6, atol=1e-9)  # shipped digits vs this BLAS
    np.testing.assert_allclose(np.array(lqr.feedforward), d.N_u, rtol=1e-9, atol=1e-12)
    assert d.gains.sample_time_s == lqr.sample_time_s and d.gains.inputs == lqr.inputs
    assert (d.gains.v_setpoint_weight, d.gains.theta_dot_setpoint_weight) == \
        (lqr.v_setpoint_weight, lqr.theta_dot_setpoint_weight)


def test_feedforward_is_the_frictions_torque():
    """At a steady speed v on the level each wheel's motor torque balances its friction, c (v/r) (paper
    eq. 36-39, the equation of v' with v' = alpha = 0): N_u[:, v_sp] = c/r; a steady turn needs the yaw
    friction's c d^2 theta_dot / (2 r^2) from phi = tau_R - tau_L, d/(2r) per unit phi: N_u[:, theta_dot_sp]
    = -+ c d / (2 r). Tolerance 1e-9 relative (a linear solve on the discretized model)."""
    for c in (1.0, 1.5):
        p = model.DEFAULT.replace(c=c)
        d = design_lqr(p, None, TS, None, 80.0)
        np.testing.assert_allclose(d.N_u[:, 0], [c / p.r, c / p.r], rtol=1e-9)
        np.testing.assert_allclose(d.N_u[:, 1], [-c * p.d / (2 * p.r), c * p.d / (2 * p.r)], rtol=1e-9)


def test_runtime_controller_equals_the_analysed_system():
    """The LQR object (plain floats) and lqr_controller (the system the margins are computed on) agree
    sample by sample, to 1e-12 relative, without saturation."""
    g = RECOMMENDED.settings.lqr
    ctrl = LQR(g, sample_time_s=TS)
    ctrl.reset()
    sys_ = lqr_controller(g)
    rng = np.random.default_rng(1)
    xc = np.zeros(2)
    for _ in range(50):
        vsp, wsp, al, v, w, ad = rng.normal(size=6) * [1, 1, 0.1, 1, 1, 1]
        got = ctrl.update(vsp, wsp, al, v, w, alpha_dot=ad)
        u = np.asarray(sys_.C) @ xc + np.asarray(sys_.D) @ [vsp, wsp, al, v, w, ad]
        xc = np.asarray(sys_.A) @ xc + np.asarray(sys_.B) @ [vsp, wsp, al, v, w, ad]
        np.testing.assert_allclose(got, u, rtol=1e-12, atol=1e-12)


def test_conditional_integration_holds_the_integrator_that_drives_into_saturation():
    g = RECOMMENDED.settings.lqr
    limited = LQR(g, RECOMMENDED.settings.actuator.__class__(torque_limit_Nm=1.0), TS)
    free = LQR(g, sample_time_s=TS)
    for c in (limited, free):
        c.reset()
        for _ in range(100):  # a large speed error: u wants -219 N m, two wheels give -2
            c.update(5.0, 0.0, 0.0, 0.0, 0.0, alpha_dot=0.0)
    assert limited.saturated and limited.z_v == 0.0  # every increment would have asked for more
    assert free.z_v == pytest.approx(100 * TS * 5.0, rel=1e-12)
    tl, tr = limited.update(5.0, 0.0, 0.0, 0.0, 0.0, alpha_dot=0.0)
    assert abs(tl) <= 1.0 and abs(tr) <= 1.0
    # an increment that leads out of the saturation is kept: u still cut from below (a backward lean asks
    # for -209 N m), the speed above its set point, so the integral's increment raises u
    limited.update(0.0, 0.0, -0.5, 1.0, 0.0, alpha_dot=0.0)
    assert limited.saturated and limited.u == pytest.approx(-2.0)
    assert limited.z_v == pytest.approx(-1.0 * TS, rel=1e-12)


def test_set_points_tracked_without_steady_error_on_the_nonlinear_model():
    """Constant v_sp and theta_dot_sp (no planner) with the profile's limits: the integrators remove the
    steady error, on Table 1's robot and on one with 50 % more friction, which the design never saw."""
    s = RECOMMENDED.settings
    for params in (None, model.DEFAULT.replace(c=1.5)):
        ctrl = LQR(s.lqr, s.actuator, TS)
        traj = simulate(RunSpec(ctrl, 60.0, params, v_ref=0.5, theta_dot_ref=0.3))
        assert not traj.fell, traj.message
        tail = slice(-1000, None)  # the last second
        assert abs(np.mean(traj["v"][tail]) - 0.5) <= 0.5e-4
        assert abs(np.mean(traj["theta_dot"][tail]) - 0.3) <= 0.3e-4


def test_lqr_keeps_71_upright_and_holds_73a_with_the_profiles_limits():
    s = RECOMMENDED.settings.replace(controller="lqr")
    for rid in ("7.1", "7.3a"):
        sc = build_scenario(rid, s)
        entry = compute_metrics(sc, run_scenario(sc, s), s)
        assert not entry["fell"], entry["message"]
        assert entry["metrics"]["max_torque_Nm"] <= s.actuator.torque_limit_Nm
        if rid == "7.3a":  # with the planner
            assert entry["metrics"]["final_distance_m"] <= s.planner.rho_x + 0.05
            assert entry["metrics"]["target_held"] is True
        else:
            assert entry["metrics"]["wheel_slipped"] is False


def test_motor_robot_design_commands_voltages(tmp_path):
    params, motor, _ = load_robot("src/twddr_gen/data/robots/motor_example.toml")
    d = design_lqr(params, None, TS, motor)
    assert d.inputs == ("V_L", "V_R") and d.input_max == motor.V_max
    assert np.max(np.abs(d.eigenvalues)) < 1.0
    s = load_profile("realistic").settings.replace(controller="lqr", lqr=d.gains)
    s = s.replace(estimator=type(s.estimator)())  # exact states: the design, not the estimator, under test
    sc = build_scenario("7.1", s)
    traj = run_scenario(sc, s, params, motor=motor)
    assert not traj.fell, traj.message
    assert np.max(np.abs(traj.extras["voltages"])) <= motor.V_max


def test_weights_out_of_range_one_line_exit_2(tmp_path, capsys):
    bad = tmp_path / "bad.toml"
    bad.write_text("[lqr.limits]\nalpha_max_rad = -0.1\n")
    for cmd in (["--method", "lqr", "--profile", str(bad), "--out", str(tmp_path / "o")],):
        assert tune_main(cmd) == 2
        err = capsys.readouterr().err.strip()
        assert len(err.splitlines()) == 1 and "lqr.limits.alpha_max_rad" in err and "must be in (0" in err
    assert not (tmp_path / "o").exists()
    r = subprocess.run([sys.executable, "-m", "twddr_gen.simulate", "7.1", "--profile", str(bad), "--out",
                        str(tmp_path / "s")], capture_output=True, text=True)
    assert r.returncode == 2 and len(r.stderr.strip().splitlines()) == 1 and "Traceback" not in r.stderr
    with pytest.raises(ProfileError, match="lqr.limits.alpha_max_rad"):
        load_profile(bad)


def test_bad_K_and_missing_lqr_are_one_line_errors(tmp_path):
    with pytest.raises(SettingError, match="K has 1 x 2"):
        LQRGains(K=((1.0, 2.0),))
    assert len(LQR_STATES) == 6
    with pytest.raises(SettingError, match="needs an \\[lqr\\] table"):
        load_profile("paper").settings.replace(controller="lqr")
    r = subprocess.run([sys.executable, "-m", "twddr_gen.simulate", "7.1", "--controller", "lqr", "--out",
                        str(tmp_path / "s")], capture_output=True, text=True)
    assert r.returncode == 2 and len(r.stderr.strip().splitlines()) == 1 and "tune --method lqr" in r.stderr


def test_pid_table_beside_it_is_the_cascade_on_the_same_plant():
    """The cascade as one discrete system closed around the sampled plant is stable for the recommended
    gains (its design says so loop by loop) and its closed-loop speed has the non-minimum-phase start."""
    from twddr_gen.linear.lqr import cascade_controller
    Phi, Gamma, _ = plant_model(None, TS)
    a = analyse_controller(cascade_controller(RECOMMENDED.settings.gains, TS), Phi, Gamma, "pid")
    assert a.stable
    assert a.speed_metrics.undershoot > 0.0  # the wheels roll back first
    assert abs(a.speed_step[-1] - 1.0) < 0.02 and abs(a.yaw_rate_step[-1] - 1.0) < 0.02
    b = analyse_controller(lqr_controller(RECOMMENDED.settings.lqr), Phi, Gamma, "lqr")
    for m in b.margins:
        assert m.disk_margin > 0.5  # the shipped design's: 0.91 at each input


@pytest.mark.skipif(not mujoco_available(), reason="mujoco not installed")
def test_contact_plant_runs_the_lqr_as_the_rolling_plant_does():
    """The MuJoCo plant drives the same LQR (with the pitch rate it reads): 7.1 upright on both plants, the
    largest lean within 2 % (measured: 0.123 rad on both; the cascade's plants agree to 0.4 % in 7.1)."""
    s = RECOMMENDED.settings.replace(controller="lqr")
    sc = build_scenario("7.1", s)
    a = run_scenario(sc, s)
    b = run_scenario(sc, s, plant="mujoco")
    assert not a.fell and not b.fell, (a.message, b.message)
    ma, mb = np.abs(a["alpha"]).max(), np.abs(b["alpha"]).max()
    assert abs(mb - ma) <= 0.02 * ma


def test_loop_flags_do_not_cut_the_state_feedback():
    """Without its speed columns the design's closed loop is unstable (|z| > 1), so the LQR feeds every state
    back even where the paper's 7.1 switches the cascade's speed loop off: the same commands either way."""
    g = RECOMMENDED.settings.lqr
    K = np.array(g.K)
    d = design_lqr(None, g.limits, TS, None, 80.0)
    cut = K.copy()
    cut[:, [LQR_STATES.index("v"), LQR_STATES.index("v_error_integral")]] = 0.0
    assert np.max(np.abs(np.linalg.eigvals(d.A_d - d.B_d @ cut))) > 1.0
    a, b = LQR(g, sample_time_s=TS), LQR(g, sample_time_s=TS, velocity_loop=False, yaw_rate_loop=False)
    for c in (a, b):
        c.reset()
    for k in range(20):
        args = (0.1 * k, 0.05, 0.01, 0.02 * k, 0.01, )
        assert a.update(*args, alpha_dot=0.03) == b.update(*args, alpha_dot=0.03)


def test_lqr_runs_on_the_kalman_estimate():
    """The LQR reads its state from an estimator (here the Kalman filter's alpha, alpha_dot, v, theta_dot) on the
    motor-driven robot: 7.1 upright with the pushes (measured 0.178 rad; with the complementary filter 0.207 rad
    and a wheel slipping)."""
    from twddr_gen.linear.estimation import kalman_for
    params, motor, _ = load_robot("src/twddr_gen/data/robots/motor_example.toml")
    d = design_lqr(params, None, TS, motor)
    s = load_profile("realistic").settings.replace(controller="lqr", lqr=d.gains)
    s = s.replace(estimator=type(s.estimator)(kind="kalman"))
    sc = build_scenario("7.1", s)
    traj = run_scenario(sc, s, params, motor=motor, kalman=kalman_for(s, params, motor))
    assert not traj.fell, traj.message
    assert np.all(np.isfinite(traj.extras["alpha_dot_hat"]))
    assert np.max(np.abs(traj["alpha"])) < 0.3


def test_the_report_shows_the_loop_at_the_plant_input_with_and_without_the_estimator(tuned):
    """Issue 13 item 3: the LQR report's section on the loop at the plant input has a row for
    exact states and for each estimator (the Kalman filter's is LQG), and its Bode plot."""
    out, _ = tuned
    text = (out / "report.md").read_text()
    assert "## At the plant input: delay, estimators and command noise (the LQR; on the Kalman filter: LQG)" in text
    section = text.split("(the LQR; on the Kalman filter: LQG)")[1]
    for label in ("exact states, no delay", "complementary filter, 1 sample delay", "Kalman filter, 1 sample delay"):
        assert f"| {label}" in section, label
    assert (out / "lqr_loop_at_input.png").stat().st_size > 10_000

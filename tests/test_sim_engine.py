"""Tests of the simulation engine, src/twddr_gen/simulate/engine.py (and disturbances).

Layers: cross-method agreement (C fast path against the Python fallback with the
reference planner, to 1e-9; the float planner against Planner.update, to 1e-12; the
fixed-step RK4 closed loop against solve_ivp at rtol 1e-10); physics (mirror symmetry of
the closed loop; wheel loads at rest); behaviours (a fall or a divergence is
reported, not raised; impulses have the stated period, width and bounds; the same seed
gives the same run); the stabilizing example gains checked on the linear loops.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from example_gains import EXAMPLE_GAINS
from twddr_gen import model
from twddr_gen.linear import loops
from twddr_gen.controllers.cascade import Cascade
from twddr_gen.config.gains import TABLE1
from twddr_gen.params import DEFAULT
from twddr_gen.controllers.planner import Planner, PlannerSettings, StationaryTarget
from twddr_gen.simulate import (
    ImpulseTrain,
    SimSettings,
    build_scenario,
    compute_metrics,
    rng_for,
    run_scenario,
    simulate,
    derived_wheel_loads,
    static_wheel_loads,
    wheel_slip_ratio,
)
from twddr_gen.simulate.diagnostics import loop_checks
from twddr_gen.closedloop.engine import RunSpec, INPUT_INDEX, STATE_INDEX, state_vector, substeps

needs_c = pytest.mark.skipif(model.c_library() is None, reason="compiled C model not built")


# --------------------------------------------------------------- example gains
def test_example_gains_stabilize_every_linear_loop():
    """Continuous closed-loop poles of each loop in the open left half-plane (the pitch
    loop's pole at the origin, the drift of v that its integrator cancels, excepted),
    and the sampled nonlinear small-step checks stay upright."""
    g = EXAMPLE_GAINS
    for lp, pid in ((loops.pitch_loop(), g.pitch), (loops.velocity_loop(g.pitch), g.velocity),
                    (loops.yaw_rate_loop(), g.yaw_rate)):
        poles = np.linalg.eigvals(loops.closed_loop(lp, pid).A)
        moving = poles[np.abs(poles) > 1e-6]
        assert moving.real.max() < -0.1, (lp.name, np.sort_complex(poles))
    checks = loop_checks(g)
    assert not any(d["sampled_fell"] for d in checks.values())


# ------------------------------------------------------------------ fast == slow
@needs_c
def test_fast_path_equals_python_fallback_to_1e9():
    """7.5 (planner, both impulse trains) for 1.5 s: C RK4 against the Python RK4
    fallback; every state, input and set point to 1e-9 (absolute)."""
    s = SimSettings(gains=EXAMPLE_GAINS)
    sc = build_scenario("7.5", s)
    fast = simulate(RunSpec(Cascade(EXAMPLE_GAINS), 1.5, planner=Planner(), target=sc.target, force=sc.force,
                            torque=sc.torque, use_c=True))
    slow = simulate(RunSpec(Cascade(EXAMPLE_GAINS), 1.5, planner=Planner(), target=sc.target, force=sc.force,
                            torque=sc.torque, use_c=False))
    assert fast.path == "c-loop" and slow.path == "python"
    assert not fast.fell and np.abs(fast["F_d"]).max() > 1.0  # a force pulse happened
    np.testing.assert_allclose(fast.states, slow.states, rtol=0, atol=1e-9)
    np.testing.assert_allclose(fast.inputs, slow.inputs, rtol=0, atol=1e-9)
    np.testing.assert_allclose(fast.theta_dot_sp, slow.theta_dot_sp, rtol=0, atol=1e-9)
    np.testing.assert_allclose(fast.theta_des, slow.theta_des, rtol=0, atol=1e-9)


@pytest.mark.parametrize(
    "options",
    [dict(), dict(speed_field="soft_landing"),
     dict(heading_slowdown=math.pi / 3, a_brake_max=2.0, a_lat_max=3.0),
     dict(speed_field="soft_landing", heading_slowdown=True, a_brake_max=0.5, a_lat_max=1.0, v_near=0.3)],
)
def test_planner_step_equals_the_field_functions(options):
    """Random poses and targets, 2000 sequential samples (the wind-up carries over): the
    float Planner.step gives the set points built from the array functions of
    twddr_gen.planner (field, wind_up, angular_field, then the limits as documented in
    PlannerSettings), to 1e-12."""
    from twddr_gen.controllers.planner import angular_field, wind_up
    settings = PlannerSettings(**options)
    pl = Planner(settings)
    pl.reset(0.3)
    theta_des = 0.3
    rng = np.random.default_rng(11)
    for k in range(2000):
        x, y = rng.normal(0, 3, 2)
        tx, ty = (x, y) if k % 97 == 0 else rng.normal(0, 3, 2)  # sometimes at the target
        if k % 89 == 0:
            tx, ty = x + 0.3 * rng.normal(), y  # inside rho
        theta, v = rng.normal(0, 4), rng.normal(0, 3)
        e = np.array([tx - x, ty - y])
        f = pl.field(e)
        v_ref = float(np.hypot(*f))
        if v_ref > 0:
            theta_des = wind_up(math.atan2(f[1], f[0]), theta_des)
        e_th = math.remainder(theta_des - theta, 2 * math.pi)  # the short way (Planner.step)
        w_ref = float(angular_field(e_th, settings.k_a_theta, settings.rho_theta))
        if settings.heading_slowdown is not None:
            wid = math.pi / 2 if settings.heading_slowdown is True else float(settings.heading_slowdown)
            wr = abs(e_th)
            v_ref *= math.cos(0.5 * math.pi * wr / wid) if wr < wid else 0.0
        if settings.a_brake_max is not None:
            v_ref = min(v_ref, math.sqrt(2 * settings.a_brake_max * float(np.hypot(*e))))
        if settings.a_lat_max is not None:
            cap = settings.a_lat_max / max(abs(v), settings.lateral_speed_floor)
            w_ref = min(max(w_ref, -cap), cap)
        v_sp, w_sp = pl.step(tx, ty, x, y, theta, v)
        assert v_sp == pytest.approx(v_ref, abs=1e-12)
        assert w_sp == pytest.approx(w_ref, abs=1e-12)
        assert pl.theta_des == pytest.approx(theta_des, abs=1e-12)
        # update() is step() behind the array-and-Target interface (same inputs: same output)
        assert pl.update(0.0, x, y, theta, v, (tx, ty)).v_sp == pytest.approx(v_sp, abs=1e-12)


# ----------------------------------------------------------- RK4 vs solve_ivp
def test_fixed_step_rk4_against_solve_ivp():
    """The closed loop for 1 s (an initial lean of 0.05 rad, a 40 N force pulse, speed and
    yaw-rate set points) with the engine's RK4 at 1 ms, against the same sampled loop
    integrated by solve_ivp (DOP853, rtol 1e-10, atol 1e-12) over each hold interval.

    Stated accuracy at the default step (1 ms): angles and positions within 5e-6 (rad,
    m), rates within 2e-3 (m/s, rad/s; the largest error is at the initial torque step,
    which excites the plant's fast pole near -770 1/s, h lambda = 0.77). At 0.25 ms every
    state is within 1e-5: the error falls with the step as RK4's should.
    """
    gm = model.generated_module()
    p = model.param_vector().tolist()
    force = ImpulseTrain(1.0, 0.05, 0.1, (40.0,))
    x0 = [0.0, 0.0, 0.0, 0.05, 0.0, 0.0, 0.0]
    T, ts = 1.0, 1e-3
    c = Cascade(EXAMPLE_GAINS)
    c.reset(x0[3], x0[4], x0[5])
    z = np.array(x0)
    ref = [z.copy()]
    for k in range(int(round(T / ts))):
        tl, tr = c.update(0.5, 0.3, z[3], z[4], z[5])
        u = [tl, tr, float(force(np.array(k * ts + 0.5 * ts))), 0.0]
        sol = solve_ivp(lambda t, y: gm.rhs_scalar(y, u, p), (0.0, ts), z, method="DOP853",
                        rtol=1e-10, atol=1e-12)
        z = sol.y[:, -1]
        ref.append(z.copy())
    ref = np.array(ref)
    run = simulate(RunSpec(Cascade(EXAMPLE_GAINS), T, force=force, x0=x0, v_ref=0.5, theta_dot_ref=0.3))
    err = np.abs(run.states - ref).max(axis=0)
    angles_positions = err[[0, 1, 2, 3]]
    rates = err[[4, 5, 6]]
    assert angles_positions.max() < 5e-6, err
    assert rates.max() < 2e-3, err
    fine = simulate(RunSpec(Cascade(EXAMPLE_GAINS), T, force=force, x0=x0, v_ref=0.5, theta_dot_ref=0.3,
                            max_step_s=2.5e-4))
    assert np.abs(fine.states - ref).max() < 1e-5


# ------------------------------------------------------------------- physics
def test_closed_loop_mirror_symmetry():
    """Target (10, -10) is the mirror image in y of (10, 10): y, theta, theta_dot flip sign,
    x, alpha, v are equal (to 1e-9, the same operations up to signs)."""
    a = simulate(RunSpec(Cascade(EXAMPLE_GAINS), 3.0, planner=Planner(), target=StationaryTarget(10, 10)))
    c = simulate(RunSpec(Cascade(EXAMPLE_GAINS), 3.0, planner=Planner(), target=StationaryTarget(10, -10)))
    flip = np.array([1, -1, -1, 1, 1, -1, 1.0])
    np.testing.assert_allclose(a.states, c.states * flip, rtol=0, atol=1e-9)
    assert np.abs(a["y"]).max() > 1.0


def test_wheel_loads_at_rest_and_no_traction():
    """(m/2 + M) g per wheel = 14.71 N at upright rest, static and derived alike; at rest no
    traction is needed and no wheel lifts."""
    loads = static_wheel_loads(np.zeros((3, 7)), np.zeros((3, 4)), DEFAULT)
    np.testing.assert_allclose(loads, (0.5 * 2.575 + 0.2121) * 9.81, rtol=1e-12)
    np.testing.assert_allclose(derived_wheel_loads(np.zeros((3, 7)), np.zeros((3, 4)), DEFAULT), loads, rtol=1e-12)
    run = simulate(RunSpec(Cascade(EXAMPLE_GAINS), 0.2))
    assert run.wheel_loads_kind == "derived"
    assert np.abs(run.ground_forces).max() < 1e-12 and not run.slipped.any() and not run.lifted.any()
    np.testing.assert_allclose(run.wheel_loads, loads[0, 0], rtol=1e-12)


def test_slip_ratio_shares_the_lateral_force_by_load():
    """sqrt(F_t^2 + (F_lat N_i / sum N)^2) / (mu N_i); a wheel without load that needs force: inf."""
    forces = np.array([[3.0, 4.0, 10.0], [1.0, 0.0, 0.0]])
    loads = np.array([[10.0, 30.0], [-1.0, 20.0]])
    r = wheel_slip_ratio(forces, loads, 0.5)
    np.testing.assert_allclose(r[0], [np.hypot(3.0, 2.5) / 5.0, np.hypot(4.0, 7.5) / 15.0], rtol=1e-12)
    assert r[1, 0] == np.inf and r[1, 1] == 0.0


def test_slip_flag_follows_mu():
    """7.2's yaw-torque pulses need more traction than mu = 1 of the wheel loads gives;
    with mu = 1000 nothing slips; the ratio scales as 1/mu."""
    s = SimSettings(gains=EXAMPLE_GAINS)
    sc = build_scenario("7.2", s)
    slips = run_scenario(sc, s)
    grips = run_scenario(sc, s.replace(mu=1000.0))
    assert slips.slipped.any() and not grips.slipped.any()
    np.testing.assert_allclose(grips.traction_over_load * 1000.0, slips.traction_over_load, rtol=1e-12)


# ----------------------------------------------------------------- falls
def test_a_fall_is_reported_not_raised():
    """Table 1's gains with a 12 m/s speed set point: the velocity loop throws the robot
    over within milliseconds. The run returns, says when, and stops there."""
    run = simulate(RunSpec(Cascade(TABLE1), 5.0, planner=Planner(), target=StationaryTarget(10, 10)))
    assert run.fell and run.end_reason == "fell"
    assert 0.0 < run.fall_time_s < 0.1
    assert run.message.startswith("fell at t = ") and run.message.endswith("s (|alpha| > pi/2)")
    assert abs(run["alpha"][-1]) > math.pi / 2 and np.all(np.abs(run["alpha"][:-1]) <= math.pi / 2)
    assert len(run.states) == len(run.inputs) + 1 == round(run.fall_time_s / 1e-3) + 1


def test_a_divergence_is_reported_not_raised():
    """A disturbance that turns NaN at 0.3 s: the run ends at the last finite state."""

    def bad(t):
        return np.where(np.asarray(t) > 0.3, np.nan, 0.0)

    run = simulate(RunSpec(Cascade(EXAMPLE_GAINS), 2.0, force=bad))
    assert run.fell and run.end_reason == "non-finite"
    assert np.isfinite(run.states).all()
    assert run.fall_time_s == pytest.approx(0.3, abs=2e-3)
    assert "not finite" in run.message


def test_an_overflow_in_the_python_fallback_is_reported_as_the_c_loop_reports_it():
    """Table 1's 7.2 diverges from round-off until a state overflows (at 0.645 s): the pure-Python
    fallback, whose floats raise OverflowError where C's give inf, ends it as the C loop does,
    "non-finite" at the same sample, instead of raising."""
    s = SimSettings()
    sc = build_scenario("7.2", s)
    fallback = run_scenario(sc, s, use_c=False)
    compiled = run_scenario(sc, s)
    assert fallback.path == "python" and fallback.end_reason == compiled.end_reason == "non-finite"
    assert len(fallback.t) == len(compiled.t) and fallback.fall_time_s == compiled.fall_time_s
    assert np.isfinite(fallback.states).all()


# ---------------------------------------------------------------- impulses
def test_impulses_have_the_stated_period_width_and_bounds():
    """7.1's force as the engine applied it: one pulse per 1 s period from 0.5 s, each
    exactly 50 samples (5 % of 1 s at 1 ms) of one amplitude in [-50, 50] N, zero between."""
    s = SimSettings(gains=EXAMPLE_GAINS)
    sc = build_scenario("7.1", s)
    run = run_scenario(sc, s)
    f = run["F_d"]
    on = np.nonzero(f != 0.0)[0]
    edges = np.split(on, np.nonzero(np.diff(on) > 1)[0] + 1)
    assert len(edges) == len(sc.force.amplitudes) == 9
    for k, idx in enumerate(edges):
        assert idx[0] == 500 + 1000 * k and len(idx) == 50
        assert np.all(f[idx] == f[idx[0]]) and abs(f[idx[0]]) <= 50.0
    # the distribution over many pulses: bounded by, and filling, [-50, 50] N
    many = ImpulseTrain.random(rng_for(0, 1), 50.0, 5000.5, 1.0, 0.05, 0.5)
    a = np.array(many.amplitudes)
    assert len(a) == 5000 and a.min() >= -50.0 and a.max() <= 50.0
    assert a.min() < -49.0 and a.max() > 49.0 and abs(a.mean()) < 2.0
    t = np.linspace(0, 10, 100001)
    g = many(t)
    assert np.count_nonzero(g[(t >= 3.5) & (t < 3.55)] != 0) == np.count_nonzero((t >= 3.5) & (t < 3.55))
    assert np.all(g[(t >= 3.55) & (t < 4.5)] == 0.0)


def test_same_seed_same_metrics_other_seed_other_run():
    s3 = SimSettings(gains=EXAMPLE_GAINS, seed=3)
    drop = ("wall_s", "realtime_factor")
    runs = []
    for s in (s3, s3, s3.replace(seed=4)):
        sc = build_scenario("7.2", s)
        e = compute_metrics(sc, run_scenario(sc, s), s)
        runs.append({k: v for k, v in e.items() if k not in drop})
    assert runs[0] == runs[1]
    assert runs[0]["metrics"] != runs[2]["metrics"]
    assert build_scenario("7.5", s3).force.amplitudes[:9] == build_scenario("7.1", s3).force.amplitudes


def test_argument_checks():
    c = Cascade(EXAMPLE_GAINS)
    for kw in (dict(duration_s=0.0), dict(duration_s=-1.0), dict(duration_s=1.0, mu=0.0),
               dict(duration_s=1.0, max_step_s=-1e-3), dict(duration_s=1.0, x0=[0.0] * 6),
               dict(duration_s=1.0, planner=Planner())):
        with pytest.raises(ValueError):
            simulate(RunSpec(c, **kw))


def test_substeps_for_slow_sample_times():
    """A 4 ms controller (beyond RK4's 3.6 ms stability limit for this plant) integrates
    with four 1 ms steps per sample and stays upright through 7.1's first pulses."""
    s = SimSettings(gains=EXAMPLE_GAINS, sample_time_s=4e-3)
    sc = build_scenario("7.1", s)
    run = run_scenario(sc, s)
    assert not run.fell and len(run.inputs) == 2500
    assert [substeps(ts, 1e-3) for ts in (2e-4, 1e-3, 2.5e-3, 4e-3)] == [1, 1, 3, 4]


def test_falls_back_to_python_without_the_c_library(monkeypatch):
    """No compiled model (no C compiler at install): the engine runs the Python RK4, and
    demanding C says how to get it."""
    ref = simulate(RunSpec(Cascade(EXAMPLE_GAINS), 0.3, x0=state_vector(alpha=0.02)))
    monkeypatch.setattr(model, "c_library", lambda: None)
    run = simulate(RunSpec(Cascade(EXAMPLE_GAINS), 0.3, x0=state_vector(alpha=0.02)))
    assert run.path == "python"
    np.testing.assert_allclose(run.states, ref.states, rtol=0, atol=1e-9)
    with pytest.raises(RuntimeError, match="compiled C model is not available"):
        simulate(RunSpec(Cascade(EXAMPLE_GAINS), 0.3, use_c=True))


def test_columns_by_name():
    """States and inputs are read by the names of model.STATES / model.INPUTS."""
    assert tuple(STATE_INDEX) == model.STATES and tuple(INPUT_INDEX) == model.INPUTS
    run = simulate(RunSpec(Cascade(EXAMPLE_GAINS), 0.2, x0=state_vector(alpha=0.02, v=0.1)))
    assert run["alpha"][0] == 0.02 and run.state("v")[0] == 0.1 and run.alpha is not None
    for i, name in enumerate(model.STATES):
        np.testing.assert_array_equal(run[name], run.states[:, i])
        assert run[name].shape == (len(run.t),)
    for i, name in enumerate(model.INPUTS):
        np.testing.assert_array_equal(run.input(name), run.inputs[:, i])
        assert run[name].shape == (len(run.inputs),)
    np.testing.assert_array_equal(run.u, run["tau_L"] + run["tau_R"])
    assert run.pose(-1) == (run["x"][-1], run["y"][-1], run["theta"][-1])
    for bad in (lambda: run["gamma"], lambda: run.state("tau_L"), lambda: run.input("alpha"),
                lambda: state_vector(pitch=0.1)):
        with pytest.raises(KeyError, match="alpha"):  # the message lists the names
            bad()

"""Tests of the cascade of paper Fig. 9, src/twddr_gen/cascade.py.

Layers: the PID against closed forms from known states (not a re-implementation of
its update) and ``PID.track`` reproducing PID's own saturation exactly; the loop signs
and the mixing of docs/conventions.md on single samples; loops switched off; the torque limit
(balance before yaw) against its definition on sampled demands; the closed loop's
steady state against the physics of viscous friction; argument validation.
"""

from __future__ import annotations

import itertools
import math

import control as ct
import numpy as np
import pytest

from twddr_gen.controllers.cascade import PITCH_SIGN, VELOCITY_SIGN, YAW_RATE_SIGN, ActuatorLimits, Cascade, as_loop_gains
from twddr_gen.config.gains import TABLE1, LoopGains
from twddr_gen import model
from twddr_gen.config.profiles import load_profile
from twddr_gen.controllers.pid import PID, PIDGains
from twddr_gen.params import DEFAULT
from twddr_gen.simulate import RunSpec, simulate

GAINS = PIDGains(3.0, 20.0, 0.4, 0.01)
MODES = ("back-calculation", "clamping", "none")


def _sequence(n: int, seed: int) -> tuple[np.ndarray, np.ndarray]:
    rng = np.random.default_rng(seed)
    return rng.normal(0.0, 1.0, n), np.cumsum(rng.normal(0.0, 0.1, n))


@pytest.mark.parametrize("mode", MODES)
def test_pid_closed_form_from_known_states(mode):
    """Constant error e and a measurement step dy at k = 0, then y held, no saturation:
    u_k = K_P e + k K_I T_s e + D_0 q^k with D_0 = -K_D dy / (T_f + T_s) and
    q = T_f / (T_f + T_s) (eq. 68 with the documented filter: a backward-Euler low-pass
    decays geometrically), to 1e-12 relative, in every anti-windup mode."""
    ts, dy, e = 1e-3, 0.05, 0.3
    pid = PID(GAINS, ts, anti_windup=mode)
    pid.reset(measurement=0.0)
    q = GAINS.derivative_filter_s / (GAINS.derivative_filter_s + ts)
    d0 = -GAINS.kd * dy / (GAINS.derivative_filter_s + ts)
    for k in range(200):
        u = pid.update(dy + e, dy)
        expected = GAINS.kp * e + k * GAINS.ki * ts * e + d0 * q**k
        assert u == pytest.approx(expected, rel=1e-12, abs=1e-12), k


def test_pid_saturated_integrators_settle_where_the_modes_say():
    """A held error e that saturates the output at hi: "none" integrates K_I T_s e per
    sample; "clamping" never moves the integrator; back-calculation converges to the fixed
    point of dI = K_I e + (u - v)/T_t = 0, i.e. v = hi + T_t K_I e, I = hi + T_t K_I e - K_P e
    (the tracking loop contracts by 1 - T_s/T_t per sample)."""
    ts, e, hi = 1e-3, 2.0, 1.0
    n = 20_000
    for mode in MODES:
        pid = PID(GAINS, ts, output_limits=(-hi, hi), anti_windup=mode)
        pid.reset(measurement=0.0)
        for _ in range(n):
            u = pid.update(e, 0.0)
        assert u == hi
        if mode == "none":
            assert pid.integral == pytest.approx(n * GAINS.ki * ts * e, rel=1e-9)
        elif mode == "clamping":
            assert pid.integral == 0.0
        else:
            fixed = hi + pid.tracking_time_s * GAINS.ki * e - GAINS.kp * e
            assert pid.integral == pytest.approx(fixed, rel=1e-9)


def test_hold_integral_only_in_the_given_direction():
    """hold_integral(sigma) undoes the sample's integrator change exactly when the change
    has the sign of sigma; None undoes any change; 0 none."""
    for err in (1.0, -1.0):
        for sigma, held in ((1.0, err > 0), (-1.0, err < 0), (None, True), (0.0, False)):
            pid = PID(GAINS, 1e-3)
            pid.reset(measurement=0.0)
            pid.update(err, 0.0)
            assert pid.hold_integral(sigma) is held
            assert pid.integral == (0.0 if held else GAINS.ki * 1e-3 * err)


@pytest.mark.parametrize("mode", ("back-calculation", "clamping"))
def test_track_reproduces_pid_own_saturation(mode):
    """An unlimited PID told sat(v) through track() behaves exactly like a PID saturating itself."""
    lo, hi = -1.0, 0.8
    ref = PID(GAINS, 1e-3, output_limits=(lo, hi), anti_windup=mode)
    trk = PID(GAINS, 1e-3, anti_windup=mode)
    r, y = _sequence(3000, 3)
    r = 3.0 * r  # saturate often
    saturated = 0
    for k in range(len(r)):
        u_ref = ref.update(r[k], y[k])
        v = trk.update(r[k], y[k])
        applied = min(max(v, lo), hi)
        saturated += applied != v
        trk.track(applied)
        assert applied == pytest.approx(u_ref, abs=1e-12)
        assert trk.integral == pytest.approx(ref.integral, abs=1e-12)
    assert saturated > 300  # the test did exercise the saturation


def test_cascade_signs_and_mixing():
    """One sample from rest on each error (Table 1 gains, derivative on the measurement).

    Forward lean alpha > 0 -> u > 0 equal on both wheels (drive under the body);
    yaw-rate error > 0 -> phi > 0 = tau_R - tau_L (turn counter-clockwise);
    speed error > 0 -> alpha_ref > 0 (lean forward to speed up).
    """
    assert (PITCH_SIGN, VELOCITY_SIGN, YAW_RATE_SIGN) == (-1.0, 1.0, 1.0)
    c = Cascade(TABLE1, velocity_loop=False, yaw_rate_loop=False)
    c.reset(alpha=0.1)
    tl, tr = c.update(0.0, 0.0, 0.1, 0.0, 0.0)
    assert tl == tr == pytest.approx(0.5 * 250.0 * 0.1, rel=1e-12)
    assert c.u == pytest.approx(25.0, rel=1e-12) and c.phi == 0.0

    c = Cascade(TABLE1, velocity_loop=False)
    c.reset()
    tl, tr = c.update(0.0, 0.2, 0.0, 0.0, 0.0)
    assert c.phi == pytest.approx(5.0 * 0.2, rel=1e-12)
    assert tr - tl == pytest.approx(c.phi, rel=1e-12) and tl + tr == pytest.approx(c.u, abs=1e-12)

    c = Cascade(TABLE1, yaw_rate_loop=False)
    c.reset()
    c.update(1.0, 0.0, 0.0, 0.0, 0.0)
    assert c.alpha_ref == pytest.approx(10.0 * 1.0, rel=1e-12)
    assert c.u == pytest.approx(-250.0 * c.alpha_ref, rel=1e-12)  # lean forward: wheels back first


def test_loops_off_hold_their_outputs_at_zero():
    """velocity_loop=False: alpha_ref = 0 whatever v_ref; yaw_rate_loop=False: phi = 0."""
    c = Cascade(TABLE1, velocity_loop=False, yaw_rate_loop=False)
    c.reset()
    rng = np.random.default_rng(0)
    for _ in range(200):
        tl, tr = c.update(*rng.normal(0, 5, 2), *rng.normal(0, 0.1, 3))
        assert c.alpha_ref == 0.0 and c.phi == 0.0 and tl == tr


def _p_only_cascade(limit: float, mode: str = "back-calculation") -> Cascade:
    """Pitch and yaw-rate loops with P only (1000 N m/rad, 10 N m s/rad), velocity loop off:
    the demands are known in closed form, u = 1000 alpha, phi = 10 theta_dot_ref."""
    gains = LoopGains(PIDGains(1000.0, 0.0, 0.0, 0.0), PIDGains(0.0, 0.0, 0.0, 0.0), PIDGains(10.0, 0.0, 0.0, 0.0))
    c = Cascade(gains, ActuatorLimits(torque_limit_Nm=limit, anti_windup=mode), velocity_loop=False)
    c.reset()
    return c


def test_torque_limit_worked_example():
    """u = 150, phi = 30 N m against 80 N m per wheel: balance first gives u = 150 in full
    and phi = 160 - 150 = 10, so (tau_L, tau_R) = (70, 80); clipping each wheel would have
    applied (60, 80), u = 140."""
    c = _p_only_cascade(80.0)
    tl, tr = c.update(0.0, 3.0, 0.15, 0.0, 0.0)
    assert (tl, tr) == (pytest.approx(70.0, rel=1e-12), pytest.approx(80.0, rel=1e-12))
    assert c.saturated and c.u == pytest.approx(150.0, rel=1e-12) and c.phi == pytest.approx(10.0, rel=1e-12)


def test_torque_limit_keeps_balance_before_yaw():
    """Sampled demands (u, phi) in [-300, 300] x [-120, 120] N m against 80 N m per wheel,
    against the definition: both wheels within the limit (exact); u applied in full when
    |u| <= 2 tau_max, else +-2 tau_max; phi the rest, |phi| <= 2 tau_max - |u|, with its
    sign; never less balance torque than per-wheel clipping; a wheel is reported saturated
    exactly when |u| + |phi| > 2 tau_max; the pitch and yaw PIDs are told the applied values."""
    lim = 80.0
    rng = np.random.default_rng(4)
    seen = {"u clipped": 0, "phi only": 0, "free": 0}
    for alpha, thd_ref in zip(rng.uniform(-0.3, 0.3, 3000), rng.uniform(-12.0, 12.0, 3000)):
        c = _p_only_cascade(lim)
        u_dem, phi_dem = 1000.0 * alpha, 10.0 * thd_ref
        tl, tr = c.update(0.0, thd_ref, alpha, 0.0, 0.0)
        assert abs(tl) <= lim and abs(tr) <= lim
        u_exp = float(np.clip(u_dem, -2 * lim, 2 * lim))
        left = 2 * lim - abs(u_exp)
        phi_exp = float(np.clip(phi_dem, -left, left))
        assert tl + tr == pytest.approx(u_exp, rel=1e-12, abs=1e-9)
        assert tr - tl == pytest.approx(phi_exp, rel=1e-12, abs=1e-9)
        assert (c.u, c.phi) == (pytest.approx(tl + tr, abs=1e-9), pytest.approx(tr - tl, abs=1e-9))
        per_wheel = np.clip(0.5 * (u_dem - phi_dem), -lim, lim) + np.clip(0.5 * (u_dem + phi_dem), -lim, lim)
        assert abs(tl + tr) >= abs(per_wheel) - 1e-9
        assert c.saturated == (abs(u_dem) + abs(phi_dem) > 2 * lim)
        assert c.pitch_pid.last_terms.output == pytest.approx(c.u / PITCH_SIGN, abs=1e-9)
        assert c.yaw_rate_pid.last_terms.output == pytest.approx(c.phi / YAW_RATE_SIGN, abs=1e-9)
        if abs(u_dem) > 2 * lim:
            seen["u clipped"] += 1
        elif c.saturated:
            seen["phi only"] += 1
            assert tl + tr == pytest.approx(u_dem, rel=1e-12)  # balance untouched by the turn
        else:
            seen["free"] += 1
    assert min(seen.values()) > 300, seen


def test_closed_loop_steady_state_is_the_friction_torque():
    """Recommended gains on the nonlinear model, v_ref = 0.5 m/s and theta_dot_ref = 0.2
    rad/s held for 30 s: the integrators remove the speed and yaw-rate errors, and the
    torques settle at what viscous friction alone takes at that motion (docs/conventions.md:
    -c (gamma' - alpha') per wheel, rolling r gamma' = v -+ (d/2) theta'):
    u = 2 c v / r = 20 N m, phi = c d theta' / r = 0.6 N m, upright (alpha = 0: the motor
    torque and its friction cancel on the body). 1e-6 relative: the loop's slowest pole
    has decayed by more than that in 30 s."""
    p = DEFAULT
    gains = load_profile("recommended").settings.gains
    v_ref, thd_ref = 0.5, 0.2
    tr = simulate(RunSpec(Cascade(gains, ActuatorLimits(torque_limit_Nm=80.0)), 30.0, v_ref=v_ref, theta_dot_ref=thd_ref))
    assert not tr.fell, tr.message
    final = {name: tr[name][-1] for name in ("v", "theta_dot", "alpha")}
    tau_l, tau_r = tr["tau_L"][-1], tr["tau_R"][-1]
    assert final["v"] == pytest.approx(v_ref, rel=1e-6)
    assert final["theta_dot"] == pytest.approx(thd_ref, rel=1e-6)
    assert abs(final["alpha"]) < 1e-6
    assert tau_l + tau_r == pytest.approx(2 * p.c * v_ref / p.r, rel=1e-6)
    assert tau_r - tau_l == pytest.approx(p.c * p.d * thd_ref / p.r, rel=1e-6)


def test_u_demand_falls_as_alpha_ref_rises_then_the_lean_needs_more():
    """The sign reasoning behind the velocity loop's conditional integration
    (cascade.py): on the linear model with the recommended pitch loop closed, a step in
    alpha_ref moves u by -K_P,alpha at once (the wheels roll back to start the lean), and
    only later does u turn positive (the held lean needs forward torque). python-control
    builds the loop independently of the Cascade code."""
    g = load_profile("recommended").settings.gains.pitch
    sys = model.linear_system()
    ia = list(sys.state_labels).index("alpha")
    cols = [list(sys.input_labels).index(n) for n in ("tau_L", "tau_R")]
    plant = ct.ss(sys.A, 0.5 * sys.B[:, cols].sum(axis=1, keepdims=True), np.eye(7)[[ia]], 0)
    s = ct.tf("s")
    pid = g.kp + g.ki / s + g.kd * s / (g.derivative_filter_s * s + 1)
    alpha_ref_to_u = PITCH_SIGN * pid / (1 + PITCH_SIGN * pid * ct.tf(plant))
    t = np.linspace(0.0, 3.0, 3001)
    _, u = ct.step_response(alpha_ref_to_u, t)
    assert u[0] == pytest.approx(PITCH_SIGN * g.kp, rel=1e-6)
    assert u[-1] > 0.0 and u[0] < 0.0


def test_anti_windup_keeps_the_integrator_bounded_under_a_torque_limit():
    """A held pitch error against a 1 N m limit for 2 s: with back-calculation the
    integrator stays within a few times the limit; with "none" it winds up to K_I e t."""
    results = {}
    for mode in ("back-calculation", "none"):
        c = Cascade(TABLE1, ActuatorLimits(torque_limit_Nm=1.0, anti_windup=mode), velocity_loop=False, yaw_rate_loop=False)
        c.reset(alpha=0.1)
        for _ in range(2000):
            c.update(0.0, 0.0, 0.1, 0.0, 0.0)
        results[mode] = abs(c.pitch_pid.integral)
    assert results["none"] == pytest.approx(2000.0 * 0.1 * 2.0, rel=0.01)  # K_I e t = 400
    assert results["back-calculation"] < 30.0


def test_gains_and_arguments_are_checked():
    c = Cascade(TABLE1)
    assert c.gains == TABLE1 and c.sample_time_s == 1e-3 and c.torque_limit_Nm is None
    duck = type("G", (), {"pitch": TABLE1.pitch, "velocity": TABLE1.velocity, "yaw_rate": TABLE1.yaw_rate})()
    assert as_loop_gains(duck) == TABLE1
    with pytest.raises(TypeError):
        as_loop_gains(object())
    for bad in (0.0, -1.0, math.nan, math.inf):
        with pytest.raises(ValueError, match="torque_limit_Nm"):
            Cascade(TABLE1, ActuatorLimits(torque_limit_Nm=bad))
    with pytest.raises(ValueError, match="sample_time"):
        Cascade(TABLE1, sample_time_s=-1e-3)
    assert isinstance(TABLE1, LoopGains)


def test_all_modes_construct():
    for mode, vl, yl in itertools.product(MODES, (True, False), (True, False)):
        c = Cascade(TABLE1, ActuatorLimits(5.0, mode), 2e-3, vl, yl)
        c.reset()
        assert all(math.isfinite(x) for x in c.update(0.1, 0.1, 0.01, 0.0, 0.0))

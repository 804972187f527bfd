"""Tests of the cascade of paper Fig. 9, src/twddr_gen/cascade.py.

Layers: PID.update equals its documented form and ``PID.track`` reproduces PID's own
saturation exactly; the loop signs and the mixing
of CONVENTIONS.md on single samples; loops switched off; the per-wheel torque limit
and its anti-windup as behaviours; argument validation.
"""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest

from twddr_gen.controllers.cascade import ActuatorLimits, PITCH_SIGN, VELOCITY_SIGN, YAW_RATE_SIGN, Cascade, as_loop_gains
from twddr_gen.config.gains import TABLE1, LoopGains
from twddr_gen.controllers.pid import PID, PIDGains

GAINS = PIDGains(3.0, 20.0, 0.4, 0.01)
MODES = ("back-calculation", "clamping", "none")


def _sequence(n: int, seed: int) -> tuple[np.ndarray, np.ndarray]:
    rng = np.random.default_rng(seed)
    return rng.normal(0.0, 1.0, n), np.cumsum(rng.normal(0.0, 0.1, n))


def _reference_pid(gains, ts, limits, mode, tt, r, y):
    """The PID of pid.py's docstring written out plainly: P on the error, forward-Euler I,
    backward-Euler filtered D on the measurement, saturation, then anti-windup."""
    i = d = 0.0
    yp = y[0]
    out = []
    for rk, yk in zip(r, y):
        e = rk - yk
        d = (gains.derivative_filter_s * d - gains.kd * (yk - yp)) / (gains.derivative_filter_s + ts)
        v = gains.kp * e + i + d
        u = v if limits is None else min(max(v, limits[0]), limits[1])
        di = gains.ki * ts * e
        if mode == "back-calculation":
            di += ts / tt * (u - v)
        elif mode == "clamping" and u != v and di * (v - u) > 0:
            di = 0.0
        i += di
        yp = yk
        out.append(u)
    return np.array(out)


@pytest.mark.parametrize("mode", MODES)
@pytest.mark.parametrize("limits", [None, (-2.0, 1.5)])
def test_pid_update_is_the_documented_form(mode, limits):
    """PID.update (precomputed constants) equals the plain form of its docstring (1e-12)."""
    pid = PID(GAINS, 1e-3, output_limits=limits, anti_windup=mode)
    r, y = _sequence(2000, 7)
    got = np.array([pid.update(rk, yk) for rk, yk in zip(r, y)])
    ref = _reference_pid(GAINS, 1e-3, limits, mode, pid.tracking_time_s, r, y)
    np.testing.assert_allclose(got, ref, rtol=1e-12, atol=1e-12)
    if limits is not None:
        assert np.any(got == limits[0]) or np.any(got == limits[1])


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


def test_torque_limit_clips_each_wheel_and_reports():
    c = Cascade(TABLE1, ActuatorLimits(torque_limit_Nm=2.0))
    c.reset()
    tl, tr = c.update(0.0, 3.0, 0.2, 0.0, 0.0)  # u = 50 N m, phi = 15 N m unclipped
    assert (tl, tr) == (2.0, 2.0)
    assert c.saturated and c.u == 4.0 and c.phi == 0.0
    tl, tr = Cascade(TABLE1, ActuatorLimits(torque_limit_Nm=100.0)).update(0.0, 0.0, 0.01, 0.0, 0.0)
    assert abs(tl) < 100.0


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

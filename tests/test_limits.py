"""Limits in the loop: torque saturation with anti-windup, lean and set-point limits, and
the planner limits along a run (issue 5).

Tolerances: the anti-windup comparison is between two closed-loop runs on the nonlinear
model and asks for a clear margin (the wound-up run's overshoot at least 1/0.75 times the
anti-windup one's); planner limits must hold to 1e-9 (they are clamps, only rounding).
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from twddr_gen.controllers.cascade import ActuatorLimits, Cascade
from twddr_gen.config.profiles import load_profile
from twddr_gen.simulate import build_scenario, run_scenario, simulate

GAINS = load_profile("recommended").settings.gains


def _pulse(force_N: float, t0: float = 0.2, width: float = 0.05):
    return lambda t: np.where((np.asarray(t) >= t0) & (np.asarray(t) < t0 + width), force_N, 0.0)


def _push(anti_windup: str):
    c = Cascade(GAINS, ActuatorLimits(torque_limit_Nm=20.0, anti_windup=anti_windup), yaw_rate_loop=False)
    return simulate(c, 6.0, force=_pulse(40.0))


def test_saturation_with_anti_windup_recovers_without_the_wound_up_overshoot():
    """A 40 N push for 50 ms against a 20 N m per-wheel limit: every run saturates and
    stays upright; the run without anti-windup (pitch, yaw, velocity) overshoots in the
    opposite direction by much more."""
    aw, wound = _push("back-calculation"), _push("none")
    for tr in (aw, wound):
        assert not tr.fell, tr.message
        assert tr.saturated.any(), "the test must saturate the wheels"
    # back-swing of the pitch and reverse speed after the push
    assert abs(aw.alpha.min()) < 0.75 * abs(wound.alpha.min()), (aw.alpha.min(), wound.alpha.min())
    assert abs(aw["v"].min()) < 0.8 * abs(wound["v"].min())
    # and it ends close to rest
    assert abs(aw["v"][-1]) < 0.05


def test_velocity_integrator_is_held_while_the_wheels_saturate():
    c = Cascade(GAINS, ActuatorLimits(torque_limit_Nm=1.0))
    c.reset()
    i0 = c.velocity_pid.integral
    c.update(1.0, 0.0, 0.2, 0.0, 0.0)  # large pitch error: the wheels saturate
    assert c.saturated
    assert c.velocity_pid.integral == i0
    free = Cascade(GAINS, ActuatorLimits(torque_limit_Nm=1.0, velocity_anti_windup=False))
    free.reset()
    free.update(1.0, 0.0, 0.2, 0.0, 0.0)
    assert free.velocity_pid.integral > i0  # it would have integrated the 1 m/s error


def test_lean_set_point_limit_and_speed_slew():
    c = Cascade(GAINS, ActuatorLimits(alpha_ref_max_rad=0.05, v_ref_rate_max_m_s2=0.5))
    c.reset()
    refs = []
    for _ in range(4000):  # 4 s of a 10 m/s step while standing still
        c.update(10.0, 0.0, 0.0, 0.0, 0.0)
        refs.append((c.v_ref, c.alpha_ref))
    v_ref, alpha_ref = np.array(refs).T
    assert np.max(np.abs(alpha_ref)) <= 0.05 + 1e-12
    assert np.max(np.diff(v_ref)) <= 0.5 * 1e-3 + 1e-12
    assert v_ref[-1] == pytest.approx(2.0, abs=1e-9)  # 0.5 m/s^2 for 4 s
    with pytest.raises(ValueError, match="alpha_ref_max_rad"):
        Cascade(GAINS, ActuatorLimits(alpha_ref_max_rad=2.0))


@pytest.fixture(scope="module")
def recommended_runs():
    prof = load_profile("recommended")
    s = prof.settings.replace(run_lengths=prof.settings.run_lengths.uniform(25.0))
    out = {}
    for rid in ("7.3b", "7.4cw"):
        sc = build_scenario(rid, s)
        out[rid] = (sc, run_scenario(sc, s), s)
    return out


@pytest.mark.parametrize("rid", ["7.3b", "7.4cw"])
def test_planner_limits_hold_along_a_run(recommended_runs, rid):
    sc, tr, s = recommended_runs[rid]
    p = s.planner
    n = len(tr.inputs)
    assert p.a_brake_max and p.a_lat_max and p.heading_slowdown
    dist = np.hypot(tr.target[:, 0] - tr["x"][:n], tr.target[:, 1] - tr["y"][:n])
    # braking: v_sp <= sqrt(2 a_brake e)
    assert np.all(tr.v_sp <= np.sqrt(2.0 * p.a_brake_max * dist) + 1e-9)
    # heading: v_sp <= v_far * max(0, cos(pi |e_theta| / (2 w)))
    wrapped = np.abs(np.remainder(tr.theta_des - tr["theta"][:n] + math.pi, 2 * math.pi) - math.pi)
    w = float(p.heading_slowdown)
    cap = p.v_far * np.where(wrapped < w, np.cos(0.5 * math.pi * wrapped / w), 0.0)
    assert np.all(tr.v_sp <= cap + 1e-9)
    # lateral: |v theta_dot_sp| <= a_lat (speed floor 1 mm/s)
    v = np.maximum(np.abs(tr["v"][:n]), p.lateral_speed_floor)
    assert np.all(np.abs(v * tr.theta_dot_sp) <= p.a_lat_max + 1e-9)
    # and each limit is active somewhere (otherwise the test proves nothing)
    assert np.any(np.abs(v * tr.theta_dot_sp) >= p.a_lat_max - 1e-6) or rid == "7.3b"
    assert np.any(tr.v_sp < p.v_far - 1e-3)

"""Limits in the loop: torque saturation with anti-windup, lean and set-point limits, and
the planner limits along a run (issue 5).

Tolerances: the anti-windup comparison is between two closed-loop runs on the nonlinear
model and asks for a clear margin (the wound-up run's overshoot at least 1/0.75 times the
anti-windup one's). The planner limits are checked on what the robot achieves in a
simulated run (its states), not on the set points the clamps produced: each test states
its tolerance and the loop lag that it allows for.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from twddr_gen.controllers.cascade import ActuatorLimits, Cascade
from twddr_gen.config.profiles import load_profile
from twddr_gen.simulate import RunSpec, build_scenario, run_scenario, simulate

GAINS = load_profile("recommended").settings.gains


def _pulse(force_N: float, t0: float = 0.2, width: float = 0.05):
    return lambda t: np.where((np.asarray(t) >= t0) & (np.asarray(t) < t0 + width), force_N, 0.0)


def _push(anti_windup: str):
    c = Cascade(GAINS, ActuatorLimits(torque_limit_Nm=20.0, anti_windup=anti_windup), yaw_rate_loop=False)
    return simulate(RunSpec(c, 6.0, force=_pulse(40.0)))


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


def test_velocity_integrator_is_held_only_when_it_pushes_into_saturation():
    """Wheels saturated forward (u > 0 clipped, large forward lean): a speed error of the
    other sign (v_ref < v, lean back: first more forward torque) is held; one of the same
    sign (v_ref > v, lowers the demanded u at once by K_P,alpha K_I,v T_s e) integrates
    by exactly K_I,v T_s e. Mirrored for a backward lean."""
    ki_ts = GAINS.velocity.ki * 1e-3
    for lean in (0.2, -0.2):
        for v_ref in (1.0, -1.0):
            c = Cascade(GAINS, ActuatorLimits(torque_limit_Nm=1.0))
            c.reset(alpha=lean)
            c.update(v_ref, 0.0, lean, 0.0, 0.0)
            assert c.saturated and math.copysign(1.0, c.u) == math.copysign(1.0, lean)
            pushes_further = (v_ref > 0) != (lean > 0)
            expected = 0.0 if pushes_further else ki_ts * v_ref
            assert c.velocity_pid.integral == pytest.approx(expected, abs=1e-15), (lean, v_ref)
            free = Cascade(GAINS, ActuatorLimits(torque_limit_Nm=1.0, velocity_anti_windup=False))
            free.reset(alpha=lean)
            free.update(v_ref, 0.0, lean, 0.0, 0.0)
            assert free.velocity_pid.integral == pytest.approx(ki_ts * v_ref, rel=1e-12)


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


def _planner_series(tr):
    n = len(tr.inputs)
    e = tr.target - np.column_stack([tr["x"][:n], tr["y"][:n]])
    return n, np.hypot(e[:, 0], e[:, 1]), tr["v"][:n], tr["theta_dot"][:n], tr.t[:n]


@pytest.mark.parametrize("rid", ["7.3b", "7.4cw"])
def test_achieved_lateral_acceleration_within_the_limit(recommended_runs, rid):
    """The lateral acceleration the robot achieves, v theta_dot from the simulated states,
    stays within a_lat_max + 5 %: the planner caps the set point |v theta_dot_sp| and the
    yaw-rate loop follows it with a lag while v changes (the margin is that lag). The
    planner's cap binds in both (the set point reaches 90 % of it in the pursuit, all of it
    in the turn towards 7.3b's target), so the check bites."""
    sc, tr, s = recommended_runs[rid]
    a_lat = s.planner.a_lat_max
    _, _, v, theta_dot, _ = _planner_series(tr)
    achieved = np.abs(v * theta_dot)
    assert achieved.max() <= 1.05 * a_lat, achieved.max()
    asked = np.abs(tr["v"][:-1] * tr.theta_dot_sp)
    assert asked.max() >= (0.99 if rid == "7.3b" else 0.89) * a_lat, asked.max()


def test_achieved_braking_within_the_limit(recommended_runs):
    """The deceleration the robot achieves on its approach to a stationary target (7.3b),
    from the simulated speed, against a_brake_max (the planner caps v_sp <= sqrt(2 a e)).

    The velocity loop overshoots the 0.5 m/s^2 ramp to v_far by at most 20 % (its step
    overshoot; 1.78 m/s for 1.5 m/s in the shipped profile). Where the braking cap first
    bites the robot is above the envelope sqrt(2 a e) and sheds that overshoot; from the
    moment it is on the envelope to the first stop: the mean deceleration is a_brake_max
    within 10 %, the speed stays under the envelope plus the loop's ramp-following lag
    a / (g K_I,v) (the profile's own estimate), and the peak deceleration outside the last
    0.2 m stays below 1.5 a_brake_max. Before it, the peak stays below half the
    lean-holdable g tan(alpha_ref_max). Not checked: the last 0.2 m, where the truncated
    cone drops v_sp from sqrt(2 a rho_x) to 0 at rho_x and only the slew and lean limits
    bound the braking. The robot stops within rho_x of the target."""
    sc, tr, s = recommended_runs["7.3b"]
    p = s.planner
    a = p.a_brake_max
    _, dist, v, _, t = _planner_series(tr)
    decel = -np.gradient(v, t)
    assert v.max() <= 1.2 * p.v_far, v.max()
    envelope = np.sqrt(2 * a * dist)
    start = int(np.argmax(envelope < p.v_far))
    join = start + int(np.argmax(v[start:] <= envelope[start:]))
    stop = join + int(np.argmax(v[join:] <= 0.0))
    assert stop > join > start and t[stop] - t[join] > 3.0
    mean = (v[join] - v[stop]) / (t[stop] - t[join])
    assert mean == pytest.approx(a, rel=0.10)
    lag = a / (9.81 * s.gains.velocity.ki)
    assert np.all(v[join:stop] <= envelope[join:stop] + lag)
    far = dist > 0.2
    assert decel[join:stop][far[join:stop]].max() <= 1.5 * a, decel[join:stop][far[join:stop]].max()
    assert decel[start:join][far[start:join]].max() <= 0.5 * 9.81 * math.tan(s.actuator.alpha_ref_max_rad)
    assert dist[stop] <= p.rho_x

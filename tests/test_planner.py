"""Tests of the artificial-potential-field planner, paper Section 5, src/twddr_gen/planner.py.

Layers: the fields' continuity at their thresholds and consistency with their
potentials (finite differences); geometry (the field points at the goal); the
truncated cone and the wind-up (eq. 65-67) as the paper uses them; each optional limit
on sampled states; Table 1 defaults.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from twddr_gen.controllers.planner import (
    CircularTarget,
    Planner,
    PlannerSettings,
    StationaryTarget,
    Target,
    angular_field,
    attractive_field,
    attractive_potential,
    truncated_cone_field,
    truncated_cone_potential,
    wind_up,
)

K_A, RHO = 24.0, 0.5  # k_b = rho k_a = 12 m/s, a soft-landing version of Table 1
RNG_SEED = 1


def _directions(n: int) -> np.ndarray:
    phi = np.linspace(-math.pi, math.pi, n, endpoint=False) + 0.1
    return np.stack([np.cos(phi), np.sin(phi)], axis=-1)


# ------------------------------------------------------------ attractive field
def test_attractive_field_and_potential_continuous_at_rho():
    """Just inside and just outside rho (1e-12 relative apart) agree to 1e-9 relative."""
    u = _directions(16)
    inside = u * RHO * (1.0 - 1e-12)
    outside = u * RHO * (1.0 + 1e-12)
    np.testing.assert_allclose(
        attractive_field(inside, K_A, RHO), attractive_field(outside, K_A, RHO), rtol=1e-9
    )
    np.testing.assert_allclose(
        attractive_potential(inside, K_A, RHO), attractive_potential(outside, K_A, RHO), rtol=1e-9
    )
    # Both sides of the piecewise definitions are really used (test could fail).
    far = np.linalg.norm(attractive_field(2 * outside, K_A, RHO), axis=-1)
    np.testing.assert_allclose(far, RHO * K_A, rtol=1e-12)
    assert np.all(attractive_potential(2 * outside, K_A, RHO) > attractive_potential(outside, K_A, RHO))


def test_attractive_field_is_gradient_of_potential():
    """F = -grad_x U = grad_e U (e = goal - x): central differences, h = 1e-6 m, atol 1e-6 m/s."""
    rng = np.random.default_rng(RNG_SEED)
    e = rng.uniform(-2.0, 2.0, (200, 2))
    e = e[np.abs(np.linalg.norm(e, axis=-1) - RHO) > 1e-3]  # off the kink of the 2nd derivative
    h = 1e-6
    grad = np.empty_like(e)
    for i in range(2):
        d = np.zeros(2)
        d[i] = h
        grad[:, i] = (attractive_potential(e + d, K_A, RHO) - attractive_potential(e - d, K_A, RHO)) / (2 * h)
    np.testing.assert_allclose(attractive_field(e, K_A, RHO), grad, atol=1e-6)


def test_attractive_field_points_at_goal():
    """F is parallel to e (cosine 1 to 1e-12) and its magnitude is min(k_a |e|, k_b)."""
    rng = np.random.default_rng(RNG_SEED)
    e = rng.uniform(-5.0, 5.0, (500, 2))
    f = attractive_field(e, K_A, RHO)
    n_e, n_f = np.linalg.norm(e, axis=-1), np.linalg.norm(f, axis=-1)
    np.testing.assert_allclose(np.sum(f * e, axis=-1) / (n_e * n_f), 1.0, rtol=1e-12)
    np.testing.assert_allclose(n_f, np.minimum(K_A * n_e, RHO * K_A), rtol=1e-12)
    assert np.all(attractive_field([0.0, 0.0], K_A, RHO) == 0.0)


def test_fields_are_vectorized_over_leading_axes():
    e = np.random.default_rng(RNG_SEED).uniform(-1, 1, (3, 4, 2))
    assert attractive_field(e, K_A, RHO).shape == (3, 4, 2)
    assert attractive_potential(e, K_A, RHO).shape == (3, 4)
    assert truncated_cone_field(e, 12.0, RHO).shape == (3, 4, 2)
    np.testing.assert_array_equal(attractive_field(e, K_A, RHO)[1, 2], attractive_field(e[1, 2], K_A, RHO))
    with pytest.raises(ValueError, match="shape"):
        attractive_field(np.zeros(3), K_A, RHO)


# -------------------------------------------------------------- truncated cone
def test_truncated_cone_speed_is_v_far_outside_and_zero_inside():
    """Table 1: speed set point 12 m/s beyond rho_x = 0.5 m and 0 inside (eq. 64, Fig. 7)."""
    planner = Planner()
    for r, expected in ((0.5 + 1e-9, 12.0), (3.0, 12.0), (40.0, 12.0), (0.5, 0.0), (0.2, 0.0), (0.0, 0.0)):
        for phi in np.linspace(0, 2 * math.pi, 7):
            planner.reset(0.0)
            target = (1.0 + r * math.cos(phi), -2.0 + r * math.sin(phi))
            v_sp, _, _ = planner.update(0.0, 1.0, -2.0, 0.0, 0.0, target)
            assert v_sp == pytest.approx(expected, abs=1e-12), (r, phi)
    # The field direction is the goal direction, and the potential's gradient jumps only at rho.
    f = truncated_cone_field([[3.0, 4.0]], 12.0, 0.5)
    np.testing.assert_allclose(f, [[7.2, 9.6]], rtol=1e-12)
    u = truncated_cone_potential(np.array([[0.4, 0.0], [0.5, 0.0], [0.6, 0.0]]), 12.0, 0.5)
    np.testing.assert_allclose(u, [0.0, 0.0, 1.2], atol=1e-12)


def test_soft_landing_option_uses_eq62():
    planner = Planner(PlannerSettings(speed_field="soft_landing"))
    v_sp, _, _ = planner.update(0.0, 0.0, 0.0, 0.0, 0.0, (0.25, 0.0))
    assert v_sp == pytest.approx(12.0 / 0.5 * 0.25, rel=1e-12)
    v_sp, _, _ = planner.update(0.0, 0.0, 0.0, 0.0, 0.0, (5.0, 0.0))
    assert v_sp == pytest.approx(12.0, rel=1e-12)


# ---------------------------------------------------------------------- wind-up
def _yaw_set_points_for_circling_target(clockwise: bool, n_per_turn: int = 2000, turns: int = 3):
    """Robot fixed at the origin, target on the unit circle starting just before +-pi."""
    omega = 2.0 * math.pi  # one turn per second
    target = CircularTarget(1.0, omega, phase=math.pi - 0.01, clockwise=clockwise)
    planner = Planner()
    planner.reset(theta0=math.pi - 0.01)
    dt = 1.0 / n_per_turn
    t = np.arange(turns * n_per_turn + 1) * dt
    theta_des = np.array([planner.update(tk, 0.0, 0.0, 0.0, 0.0, target).theta_des for tk in t])
    return theta_des, omega * dt


@pytest.mark.parametrize("clockwise", [False, True])
def test_wind_up_makes_yaw_set_point_continuous(clockwise):
    """Three turns of the target around the robot: theta_des is monotonic (increasing for
    counter-clockwise, decreasing for clockwise), spans 6 pi to 1e-9 and never steps more
    than the target's angular step per sample (+1e-9). Raw atan2 would jump by 2 pi six
    times.
    """
    theta_des, step = _yaw_set_points_for_circling_target(clockwise)
    d = np.diff(theta_des)
    sign = -1.0 if clockwise else 1.0
    assert np.all(sign * d > 0.0)
    assert np.max(np.abs(d)) <= step + 1e-9
    assert sign * (theta_des[-1] - theta_des[0]) == pytest.approx(6.0 * math.pi, abs=1e-9)
    # It crossed the atan2 cut at +-pi several times: the set point ends beyond +-4 pi
    # (7 pi - 0.01 counter-clockwise, -5 pi - 0.01 clockwise).
    assert abs(theta_des[-1]) > 4.0 * math.pi


def test_wind_up_function():
    assert wind_up(-math.pi + 0.1, math.pi - 0.1) == pytest.approx(math.pi + 0.1, abs=1e-15)
    assert wind_up(math.pi - 0.1, -math.pi + 0.1) == pytest.approx(-math.pi - 0.1, abs=1e-15)
    assert wind_up(0.3, 4 * math.pi) == pytest.approx(4 * math.pi + 0.3, abs=1e-14)
    assert wind_up(0.3, 0.2) == 0.3


def test_yaw_set_point_held_where_field_vanishes():
    """Inside the truncated section (F = 0), theta_des keeps its last value, not atan2(0, 0) = 0."""
    planner = Planner()
    planner.reset(0.0)
    _, _, th1 = planner.update(0.0, 0.0, 0.0, 0.0, 0.0, (-3.0, 3.0))
    assert th1 == pytest.approx(3 * math.pi / 4, rel=1e-12)
    v_sp, _, th2 = planner.update(0.0, -2.9, 2.9, th1, 0.0, (-3.0, 3.0))
    assert v_sp == 0.0 and th2 == th1


def test_initial_wind_up_branch_follows_robot_yaw():
    """After reset(theta0) the first theta_des is the branch nearest theta0 (robot has spun 2 turns)."""
    planner = Planner()
    planner.reset(theta0=4 * math.pi + 0.1)
    _, _, th = planner.update(0.0, 0.0, 0.0, 4 * math.pi + 0.1, 0.0, (1.0, 1.0))
    assert th == pytest.approx(4 * math.pi + math.pi / 4, rel=1e-12)


# ----------------------------------------------------------------- angular field
def test_angular_field_continuous_and_saturates():
    """Table 1: continuous at +-rho_theta to 1e-9 relative, equal to k_a e inside, +-k_b outside."""
    s = PlannerSettings()
    rho, k_a, k_b = s.rho_theta, s.k_a_theta, s.k_b_theta
    for sgn in (1.0, -1.0):
        a = angular_field(sgn * rho * (1 - 1e-12), k_a, rho)
        b = angular_field(sgn * rho * (1 + 1e-12), k_a, rho)
        assert a == pytest.approx(b, rel=1e-9)
        assert b == pytest.approx(sgn * k_b, rel=1e-12)
    e = np.linspace(-3 * math.pi, 3 * math.pi, 1001)
    out = angular_field(e, k_a, rho)
    inside = np.abs(e) <= rho
    np.testing.assert_allclose(out[inside], k_a * e[inside], rtol=1e-12)
    np.testing.assert_allclose(out[~inside], k_b * np.sign(e[~inside]), rtol=1e-12)
    assert inside.any() and (~inside).any()


def _short_way(angle: float) -> float:
    """``angle`` wrapped to [-pi, pi] by its definition: the representative nearest 0."""
    k = math.floor(angle / (2 * math.pi) + 0.5)
    return angle - 2 * math.pi * k


@pytest.mark.parametrize(
    "offset, expected_rate",
    [
        (2 * math.pi + 0.01, 50 / 3 * 0.01),  # one turn ahead, 0.01 rad off: small left correction
        (2 * math.pi - 0.01, -50 / 3 * 0.01),  # 0.01 rad short of a turn: small right correction
        (-2 * math.pi + 0.01, 50 / 3 * 0.01),
        (math.pi + 0.1, -math.pi / 3),  # just past half a turn: the short way is clockwise
        (-math.pi - 0.1, math.pi / 3),
        (4 * math.pi + 3.0, math.pi / 3),  # two turns ahead plus 3 rad: left, saturated
    ],
)
def test_yaw_error_takes_the_short_way(offset, expected_rate):
    """theta_des - theta = 2 pi + 0.01: the heading is 0.01 rad off, so the yaw-rate set
    point is the small k_a 0.01 (not a saturated whole turn back) and the heading
    slowdown allows 12 cos(0.01) m/s; theta_des itself keeps its wound-up value."""
    planner = Planner(PlannerSettings(heading_slowdown=True))
    planner.reset(theta0=offset)  # the wind-up branch: theta_des near `offset`
    direction = _short_way(offset)
    target = (5 * math.cos(direction), 5 * math.sin(direction))
    v_sp, thd, th = planner.update(0.0, 0.0, 0.0, 0.0, 0.0, target)
    assert th == pytest.approx(offset, abs=1e-12)  # continuous set point, not wrapped
    assert thd == pytest.approx(expected_rate, rel=1e-9)
    assert v_sp == pytest.approx(12.0 * max(0.0, math.cos(direction)), abs=1e-12)


def test_slowdown_and_yaw_rate_agree_on_the_misalignment():
    """Random poses, with the robot's yaw many turns from theta_des: whenever the heading
    slowdown allows more than 12 cos(rho_theta) (misaligned by less than rho_theta), the
    yaw-rate set point is unsaturated, and whenever it stops the robot (misaligned by pi/2
    or more) the yaw-rate set point is saturated. The old code broke both (its angular
    field saw the unwrapped error)."""
    s = PlannerSettings(heading_slowdown=True)
    planner = Planner(s)
    rng = np.random.default_rng(5)
    fast = stopped = 0
    for _ in range(2000):
        theta = rng.uniform(-6 * math.pi, 6 * math.pi)
        planner.reset(theta + rng.uniform(-8 * math.pi, 8 * math.pi))
        v_sp, thd, _ = planner.update(0.0, 0.0, 0.0, theta, 0.0, tuple(rng.uniform(-9, 9, 2)))
        if v_sp > 12.0 * math.cos(s.rho_theta) + 1e-9:
            fast += 1
            assert abs(thd) < s.k_b_theta
        if v_sp == 0.0:
            stopped += 1
            assert abs(thd) == pytest.approx(s.k_b_theta, rel=1e-12)
    assert fast > 10 and stopped > 500


def test_theta_des_stays_continuous_through_pi():
    """A target circling a robot at rest three times each way (1 mrad per sample): theta_des
    follows the unwrapped bearing (no 2 pi jumps at +-pi, 3 turns up and back), while the
    yaw-rate set point always has the sign of the short-way error."""
    planner = Planner()
    planner.reset(0.0)
    bearing = np.concatenate([np.linspace(0.0, 6 * math.pi, 18_850), np.linspace(6 * math.pi, -0.5, 19_000)])
    theta = 0.3  # the robot does not move; its yaw is 0.3 rad
    des = []
    for b in bearing:
        _, thd, th = planner.update(0.0, 0.0, 0.0, theta, 0.0, (3 * math.cos(b), 3 * math.sin(b)))
        des.append(th)
        err = _short_way(b - theta)
        if abs(err) > 1e-6 and abs(abs(err) - math.pi) > 1e-6:
            assert math.copysign(1.0, thd) == math.copysign(1.0, err)
    des = np.array(des)
    np.testing.assert_allclose(des, bearing, atol=1e-9)
    assert np.max(np.abs(np.diff(des))) <= np.max(np.abs(np.diff(bearing))) + 1e-9  # about 1 mrad
    crossings = np.count_nonzero(np.diff(np.floor((des + math.pi) / (2 * math.pi))))
    assert crossings == 6  # crossed +-pi three times up and three times back


# -------------------------------------------------------------- optional limits
def _sampled_states(n: int = 400):
    rng = np.random.default_rng(RNG_SEED)
    for _ in range(n):
        x, y = rng.uniform(-10, 10, 2)
        theta = rng.uniform(-4 * math.pi, 4 * math.pi)
        v = rng.uniform(-15, 15)
        target = (x, y) + rng.uniform(-1, 1, 2) * rng.choice([0.3, 2.0, 30.0])
        yield x, y, theta, v, target


def test_braking_limit_holds():
    a = 3.0
    planner = Planner(PlannerSettings(a_brake_max=a))
    active = 0
    for x, y, theta, v, target in _sampled_states():
        planner.reset(theta)
        v_sp, _, _ = planner.update(0.0, x, y, theta, v, target)
        dist = math.hypot(target[0] - x, target[1] - y)
        assert v_sp <= math.sqrt(2 * a * dist) + 1e-12
        active += 0.5 < dist and v_sp < 12.0
    assert active > 20  # the limit bit on a good share of the samples


def test_lateral_acceleration_limit_holds():
    a_lat = 4.0
    planner = Planner(PlannerSettings(a_lat_max=a_lat))
    free = Planner()
    active = 0
    for x, y, theta, v, target in _sampled_states():
        planner.reset(theta + 2.0)
        free.reset(theta + 2.0)
        _, thd, _ = planner.update(0.0, x, y, theta, v, target)
        _, thd_free, _ = free.update(0.0, x, y, theta, v, target)
        assert abs(v * thd) <= a_lat + 1e-12
        assert abs(thd) <= abs(thd_free) + 1e-15
        active += abs(thd) < abs(thd_free)
    assert active > 20


def test_heading_slowdown_holds():
    """heading_slowdown=True: v_sp = 12 max(0, cos e_theta) outside rho_x, to 1e-12."""
    planner = Planner(PlannerSettings(heading_slowdown=True))
    assert planner.settings.heading_slowdown == pytest.approx(math.pi / 2)
    seen_zero = seen_partial = False
    for x, y, theta, v, target in _sampled_states():
        planner.reset(theta)
        v_sp, _, th = planner.update(0.0, x, y, theta, v, target)
        if math.hypot(target[0] - x, target[1] - y) > 0.5:
            expected = 12.0 * max(0.0, math.cos(th - theta))
            assert v_sp == pytest.approx(expected, abs=1e-12)
            seen_zero |= v_sp == 0.0
            seen_partial |= 0.0 < v_sp < 12.0
    assert seen_zero and seen_partial


def test_heading_slowdown_width():
    """Width w: factor cos(pi e / (2 w)) inside, 0 beyond, 1 at zero error."""
    w = math.pi / 4
    planner = Planner(PlannerSettings(heading_slowdown=w))
    for err, factor in ((0.0, 1.0), (w / 2, math.cos(math.pi / 4)), (w, 0.0), (2.0, 0.0)):
        planner.reset(0.0)
        v_sp, _, _ = planner.update(0.0, 0.0, 0.0, -err, 0.0, (5.0, 0.0))
        assert v_sp == pytest.approx(12.0 * factor, abs=1e-12), err


def test_limits_are_off_by_default():
    s = PlannerSettings()
    assert s.a_brake_max is None and s.heading_slowdown is None and s.a_lat_max is None
    planner = Planner()
    planner.reset(0.0)
    v_sp, thd, _ = planner.update(0.0, 0.0, 0.0, math.pi / 2, 12.0, (0.6, 0.0))
    assert v_sp == 12.0 and thd == pytest.approx(-math.pi / 3)


# ---------------------------------------------------------------- targets, defaults
def test_targets():
    st = StationaryTarget(10.0, -10.0)
    assert isinstance(st, Target)
    np.testing.assert_array_equal(st.position(3.0), [10.0, -10.0])
    assert st.position(np.zeros(5)).shape == (5, 2)
    ccw = CircularTarget(2.0, 0.5, center=(1.0, 1.0), phase=0.0)
    cw = dataclasses.replace(ccw, clockwise=True)
    np.testing.assert_allclose(ccw.position(math.pi), [1.0, 3.0], atol=1e-12)  # quarter turn CCW
    np.testing.assert_allclose(cw.position(math.pi), [1.0, -1.0], atol=1e-12)
    assert ccw.speed == 1.0
    np.testing.assert_allclose(np.linalg.norm(ccw.velocity(np.linspace(0, 9, 7)), axis=-1), 1.0, rtol=1e-12)
    # velocity is the derivative of position (central difference, h = 1e-6 s)
    h = 1e-6
    fd = (cw.position(1.3 + h) - cw.position(1.3 - h)) / (2 * h)
    np.testing.assert_allclose(fd, cw.velocity(1.3), atol=1e-8)
    with pytest.raises(ValueError, match="clockwise"):
        CircularTarget(1.0, -1.0)


def test_defaults_reproduce_table1():
    s = PlannerSettings()
    assert s.rho_x == 0.5
    assert (s.v_near, s.v_far) == (0.0, 12.0)
    assert s.rho_theta == math.pi / 50
    assert (s.k_a_theta, s.k_b_theta) == (50 / 3, math.pi / 3)
    assert s.k_b_theta == pytest.approx(s.rho_theta * s.k_a_theta, rel=1e-15)
    assert s.speed_field == "truncated_cone"


@pytest.mark.parametrize(
    "kwargs, match",
    [
        ({"rho_x": 0.0}, "rho_x"),
        ({"rho_theta": -1.0}, "rho_theta"),
        ({"v_far": -1.0}, "v_far"),
        ({"k_b_theta": 1.0}, "k_b_theta"),
        ({"a_brake_max": 0.0}, "a_brake_max"),
        ({"a_lat_max": math.nan}, "a_lat_max"),
        ({"heading_slowdown": 4.0}, "heading_slowdown"),
        ({"speed_field": "paraboloid"}, "speed_field"),
    ],
)
def test_bad_settings_raise(kwargs, match):
    with pytest.raises(ValueError, match=match):
        PlannerSettings(**kwargs)

"""Tests of the discrete PID of paper eq. (68), src/twddr_gen/controllers/pid.py.

Layers: the continuous transfer functions against their formulas (exact at
rtol=1e-12); the discrete controller's closed loop against the continuous 2-DOF loop
(first-order convergence in the sample time); saturation, anti-windup and derivative
on measurement as behaviours; argument validation.
"""

from __future__ import annotations

import math

import control
import numpy as np
import pytest

from twddr_gen.controllers.pid import (
    DEFAULT_DERIVATIVE_FILTER_S,
    PID,
    PIDGains,
    default_tracking_time,
)
from twddr_gen.config.gains import TABLE1
from twddr_gen.linear.pid import pid_2dof_transfer_functions, pid_transfer_function, sampled_pid

PITCH_GAINS, VELOCITY_GAINS, YAW_RATE_GAINS = TABLE1.pitch, TABLE1.velocity, TABLE1.yaw_rate

# A stable, well-damped test plant P(s) = 1 / ((s + 1)(0.5 s + 1)) and a PID that gives
# it a brisk closed loop; the filter is slow enough (50 ms) to matter in the response.
PLANT_NUM = np.array([1.0])
PLANT_DEN = np.polymul([1.0, 1.0], [0.5, 1.0])
GAINS = PIDGains(kp=2.0, ki=1.5, kd=0.4, derivative_filter_s=0.05)


def _simulate_discrete(pid: PID, plant: control.TransferFunction, setpoint, t_end: float):
    """Sampled loop: plant discretized exactly (ZOH) at the PID's sample time.

    Returns the sample times, the measurements y_k and the outputs u_k.
    """
    ts = pid.sample_time
    n = int(round(t_end / ts))
    sysd = control.c2d(control.ss(plant), ts, method="zoh")
    a, b, c = sysd.A, sysd.B[:, 0], sysd.C[0]
    x = np.zeros(a.shape[0])
    t = np.arange(n + 1) * ts
    ys = np.empty(n + 1)
    us = np.empty(n + 1)
    for k in range(n + 1):
        y = float(c @ x)  # strictly proper plant: no direct feedthrough
        u = pid.update(setpoint(t[k]), y)
        ys[k], us[k] = y, u
        x = a @ x + b * u
    return t, ys, us


def _continuous_step_reference(gains: PIDGains, t: np.ndarray) -> np.ndarray:
    """Closed-loop unit set-point step of the continuous 2-DOF PID, built from polynomials.

    u = C_r r - C_y y with C_r = Kp + Ki/s, C_y = Kp + Ki/s + Kd s/(Tf s + 1), so with
    P = n/d and C_y = N_y/(s (Tf s + 1)):

        Y/R = P C_r / (1 + P C_y) = n (Kp s + Ki)(Tf s + 1) / (d s (Tf s + 1) + n N_y).
    """
    kp, ki, kd, tf_ = gains.kp, gains.ki, gains.kd, gains.derivative_filter_s
    n_y = [kp * tf_ + kd, kp + ki * tf_, ki]
    num = np.polymul(np.polymul(PLANT_NUM, [kp, ki]), [tf_, 1.0])
    den = np.polyadd(np.polymul(PLANT_DEN, [tf_, 1.0, 0.0]), np.polymul(PLANT_NUM, n_y))
    return control.forced_response(control.tf(num, den), t, np.ones_like(t)).outputs


# ------------------------------------------------------------ continuous forms
def test_transfer_function_matches_formula():
    """C(j w) equals Kp + Ki/(j w) + Kd j w/(Tf j w + 1) at rtol=1e-12."""
    w = np.logspace(-2, 4, 25)
    s = 1j * w
    for g in (GAINS, PITCH_GAINS, VELOCITY_GAINS, YAW_RATE_GAINS, PIDGains(3.0, 0.0, 0.2, 0.01)):
        expected = g.kp + g.ki / s + g.kd * s / (g.derivative_filter_s * s + 1.0)
        got = pid_transfer_function(g)(s)
        np.testing.assert_allclose(got, expected, rtol=1e-12)
        c_r, c_y = pid_2dof_transfer_functions(g)
        np.testing.assert_allclose(c_y(s), expected, rtol=1e-12)
        np.testing.assert_allclose(c_r(s), g.kp + g.ki / s, rtol=1e-12)
    # No integrator: no pole at the origin is left in the transfer function.
    assert np.all(np.abs(pid_transfer_function(PIDGains(3.0, 0.0, 0.2, 0.01)).poles()) > 1.0)


def test_transfer_function_is_named():
    c = pid_transfer_function(GAINS)
    assert c.input_labels == ["e"] and c.output_labels == ["u"]


# ------------------------------------------------------- closed-loop agreement
def test_discrete_closed_loop_converges_to_continuous():
    """Sampled loop -> continuous 2-DOF loop as O(Ts).

    Measured: max |y_discrete - y_continuous| over 10 s is 2.1e-3 at Ts = 10 ms and
    2.1e-4 at Ts = 1 ms (ratio 10, first order: ZOH half-sample delay, forward-Euler
    integrator, backward-Euler derivative). Asserted: < 5e-4 at 1 ms and a ratio > 5.
    """
    plant = control.tf(PLANT_NUM, PLANT_DEN)
    errors = {}
    for ts in (1e-2, 1e-3):
        pid = PID(GAINS, sample_time=ts)
        pid.reset(measurement=0.0)
        t, y, _ = _simulate_discrete(pid, plant, lambda _t: 1.0, t_end=10.0)
        errors[ts] = float(np.max(np.abs(y - _continuous_step_reference(GAINS, t))))
    assert errors[1e-3] < 5e-4, errors
    assert errors[1e-3] < errors[1e-2] / 5.0, errors
    # The loop really tracks (integral action): final value 1 within 1e-3.
    assert y[-1] == pytest.approx(1.0, abs=1e-3)


def test_derivative_filter_converges_to_minus_kd_slope():
    """For a ramp measurement y = a t, D -> -Kd a (filter DC gain 1) within 1e-9 relative."""
    pid = PID(GAINS, sample_time=1e-3)
    pid.reset(measurement=0.0)
    a = 0.7
    for k in range(1, 3001):  # 3 s = 60 filter time constants
        pid.update(0.0, a * k * 1e-3)
    assert pid.derivative == pytest.approx(-GAINS.kd * a, rel=1e-9)


# ------------------------------------------------------------------ saturation
def test_output_never_exceeds_limits():
    rng = np.random.default_rng(0)
    lo, hi = -0.8, 1.1
    for mode in ("back-calculation", "clamping", "none"):
        pid = PID(GAINS, sample_time=1e-2, output_limits=(lo, hi), anti_windup=mode)
        setpoints = np.repeat(rng.uniform(-3.0, 3.0, 40), 50)  # piecewise-constant steps
        _, _, u = _simulate_discrete(
            pid, control.tf(PLANT_NUM, PLANT_DEN), lambda t: setpoints[int(round(t / 1e-2))], 19.99
        )
        assert u.max() <= hi and u.min() >= lo, mode
        # The limits are actually reached (otherwise this test could not fail).
        assert u.max() == hi and u.min() == lo, mode


# ----------------------------------------------------------------- anti-windup
def _overshoot_integrator_plant(mode: str) -> tuple[float, float]:
    """Unit step on P = 1/s with |u| <= 0.3: the output saturates for ~3 s.

    Returns (overshoot, time to enter and stay in a 2 % band) [-, s].
    """
    pid = PID(PIDGains(1.0, 0.5, 0.1, 0.05), sample_time=1e-2, output_limits=(-0.3, 0.3), anti_windup=mode)
    pid.reset(measurement=0.0)
    t, y, _ = _simulate_discrete(pid, control.tf([1.0], [1.0, 0.0]), lambda _t: 1.0, 30.0)
    outside = np.nonzero(np.abs(y - 1.0) > 0.02)[0]
    return float(y.max() - 1.0), float(t[outside[-1] + 1])


def test_anti_windup_reduces_overshoot():
    """Measured: overshoot 50 % without anti-windup, 6.0 % with back-calculation
    (T_t = sqrt(Kd/Ki) = 0.447 s), 7.2 % with clamping; 2 % settling 13.3 s vs 8.5 s.
    Asserted: wind-up > 40 %, each anti-windup < 10 % and < a quarter of it, and settling
    at least 3 s sooner.
    """
    os_none, ts_none = _overshoot_integrator_plant("none")
    os_bc, ts_bc = _overshoot_integrator_plant("back-calculation")
    os_cl, ts_cl = _overshoot_integrator_plant("clamping")
    assert os_none > 0.40
    for os_, ts_ in ((os_bc, ts_bc), (os_cl, ts_cl)):
        assert os_ < 0.10 and os_ < os_none / 4.0, (os_none, os_bc, os_cl)
        assert ts_ < ts_none - 3.0, (ts_none, ts_bc, ts_cl)


def test_back_calculation_tracks_limit():
    """Held in saturation, back-calculation keeps v - u bounded (no runaway), 'none' does not.

    With a constant error e, back-calculation settles where Ki e = (u - v)/T_t, i.e.
    v - u = Ki e T_t exactly (fixed point of the forward-Euler update), to 1e-9.
    """
    g = PIDGains(1.0, 2.0, 0.0, 0.01)
    bc = PID(g, sample_time=1e-3, output_limits=(-1.0, 1.0))
    wu = PID(g, sample_time=1e-3, output_limits=(-1.0, 1.0), anti_windup="none")
    for pid in (bc, wu):
        pid.reset(measurement=0.0)
        for _ in range(20000):  # 20 s at e = 5
            pid.update(5.0, 0.0)
    assert bc.tracking_time_s == pytest.approx(0.5)  # T_i = Kp/Ki for a PI
    assert bc.last_terms.unsaturated - 1.0 == pytest.approx(2.0 * 5.0 * 0.5, rel=1e-9)
    assert wu.integral == pytest.approx(2.0 * 5.0 * 20.0, rel=1e-3)


def test_default_tracking_time_rule():
    assert default_tracking_time(PITCH_GAINS) == pytest.approx(math.sqrt(31.7 / 2000.0), rel=1e-12)
    assert default_tracking_time(VELOCITY_GAINS) == pytest.approx(math.sqrt(25.0 / 250.0), rel=1e-12)
    assert default_tracking_time(YAW_RATE_GAINS) == pytest.approx(1.0, rel=1e-12)
    assert default_tracking_time(PIDGains(0.0, 3.0, 0.0), 1e-3) == 1e-3  # pure I
    assert default_tracking_time(PIDGains(1.0, 1e6, 1e-9), 1e-3) == 1e-3  # floored at Ts


# ------------------------------------------------------ derivative on measurement
def test_setpoint_step_gives_no_derivative_kick():
    """A set-point step with a constant measurement changes u by exactly Kp * step (1e-12).

    With the derivative on the error the jump would be Kp + Kd/(Tf + Ts) = 9.8 here.
    """
    pid = PID(GAINS, sample_time=1e-3)
    pid.reset(measurement=0.3)
    u0 = pid.update(0.3, 0.3)
    u1 = pid.update(1.3, 0.3)
    assert pid.last_terms.d == 0.0
    assert u1 - u0 == pytest.approx(GAINS.kp * 1.0, abs=1e-12)


def test_measurement_step_does_kick():
    """The derivative does act on the measurement: D = -Kd dy/(Tf + Ts) after a y step."""
    pid = PID(GAINS, sample_time=1e-3)
    pid.reset(measurement=0.0)
    pid.update(0.0, 0.0)
    pid.update(0.0, 0.1)
    assert pid.last_terms.d == pytest.approx(-GAINS.kd * 0.1 / (0.05 + 1e-3), rel=1e-12)


def test_first_update_without_reset_measurement_has_no_kick():
    pid = PID(GAINS)
    u = pid.update(2.0, 5.0)
    assert pid.last_terms.d == 0.0
    assert u == pytest.approx(GAINS.kp * (2.0 - 5.0), abs=1e-12)


@pytest.mark.parametrize("b", [1.0, 0.35, 0.0])
def test_reset_is_bumpless(b):
    pid = PID(PIDGains(2.0, 1.5, 0.4, 0.05, setpoint_weight=b), output_limits=(-10.0, 10.0))
    pid.reset(measurement=0.2, output=4.0, setpoint=1.0)
    assert pid.update(1.0, 0.2) == pytest.approx(4.0, abs=1e-12)
    pid.reset(measurement=0.2, output=-3.0)  # no set point: the integrator is set to the output
    assert pid.integral == -3.0
    assert pid.update(0.2, 0.2) == pytest.approx(-3.0 + 2.0 * (b - 1.0) * 0.2, abs=1e-12)


# ------------------------------------------------- the sampled linear model
@pytest.mark.parametrize("gains, ts, sign", [(GAINS, 1e-3, 1.0), (PITCH_GAINS, 1e-3, -1.0),
                                             (PIDGains(3.0, 0.0, 0.2, 0.0), 1e-2, 1.0),
                                             (PIDGains(0.0, 4.0, 0.0), 5e-3, 1.0),
                                             (PIDGains(300.0, 1500.0, 3.0, 0.002, setpoint_weight=0.0), 1e-3, -1.0),
                                             (PIDGains(2.0, 1.5, 0.4, 0.05, setpoint_weight=0.35), 1e-3, 1.0)])
def test_sampled_linear_model_is_the_pid_that_runs(gains, ts, sign):
    """linear.pid.sampled_pid stepped with control.forced_response equals PID.update, sample by
    sample, for random set points and measurements (rtol 1e-12: only rounding differs)."""
    rng = np.random.default_rng(7)
    n = 300
    r, y = rng.normal(size=n), rng.normal(size=n)
    pid = PID(gains, sample_time=ts)
    pid.reset(measurement=0.0)
    ref = np.array([sign * pid.update(r[k], y[k]) for k in range(n)])
    sysd = sampled_pid(gains, ts, sign)
    assert sysd.dt == ts and sysd.input_labels == ["r", "y"]
    got = control.forced_response(sysd, np.arange(n) * ts, np.vstack([r, y])).outputs
    assert np.allclose(got, ref, rtol=1e-12, atol=1e-12 * np.max(np.abs(ref)))


def test_setpoint_weight_scales_only_the_proportional_setpoint_path():
    """K_P (b r - y): a set-point step from rest gives b K_P r on its first sample (no
    derivative kick, the integrator still 0) and a measurement step -(K_P + K_D/(T_f+T_s)) y
    whatever b (exact to 1e-12); the continuous set-point path is b K_P + K_I/s."""
    for b in (0.0, 0.35, 1.0):
        g = PIDGains(2.0, 1.5, 0.4, 0.05, setpoint_weight=b)
        pid = PID(g, sample_time=1e-3)
        pid.reset(measurement=0.0)
        assert pid.update(1.0, 0.0) == pytest.approx(b * 2.0, abs=1e-12)
        pid = PID(g, sample_time=1e-3)
        pid.reset(measurement=0.0)
        assert pid.update(0.0, 1.0) == pytest.approx(-(2.0 + 0.4 / (0.05 + 1e-3)), rel=1e-12)
        c_r, c_y = pid_2dof_transfer_functions(g)
        for w in (0.1, 1.0, 100.0):
            assert complex(c_r(1j * w)) == pytest.approx(b * 2.0 + 1.5 / (1j * w), rel=1e-12)
            assert complex(c_y(1j * w)) == pytest.approx(complex(pid_transfer_function(GAINS)(1j * w)), rel=1e-12)


def test_sampled_model_tends_to_the_continuous_one():
    """At low frequency the sampled PID's frequency response approaches the continuous
    C_r and -C_y of pid_2dof_transfer_functions (first order in T_s: 1 % at w T_s = 0.01)."""
    c_r, c_y = pid_2dof_transfer_functions(GAINS)
    ts = 1e-3
    sysd = sampled_pid(GAINS, ts)
    for w in (0.3, 3.0, 10.0):
        fr = sysd(np.exp(1j * w * ts))
        assert abs(fr[0, 0] - complex(c_r(1j * w))) <= 0.01 * abs(complex(c_r(1j * w)))
        assert abs(fr[0, 1] + complex(c_y(1j * w))) <= 0.01 * abs(complex(c_y(1j * w)))


# ------------------------------------------------------------------ validation
@pytest.mark.parametrize(
    "kwargs, match",
    [
        ({"sample_time": -1e-3}, "sample_time"),
        ({"sample_time": 0.0}, "sample_time"),
        ({"sample_time": math.inf}, "sample_time"),
        ({"sample_time": math.nan}, "sample_time"),
        ({"output_limits": (1.0, 1.0)}, "output_limits"),
        ({"output_limits": (2.0, -2.0)}, "output_limits"),
        ({"output_limits": (math.nan, 1.0)}, "output_limits"),
        ({"output_limits": (1.0,)}, "output_limits"),
        ({"anti_windup": "integrator-clamp"}, "anti_windup"),
        ({"tracking_time_s": 1e-4}, "tracking_time_s"),
    ],
)
def test_bad_controller_arguments_raise(kwargs, match):
    with pytest.raises(ValueError, match=match) as info:
        PID(GAINS, **kwargs)
    assert "\n" not in str(info.value) and "pass" in str(info.value)


@pytest.mark.parametrize(
    "args, match",
    [
        ((1.0, 1.0, 1.0, -0.01), "derivative_filter_s"),
        ((1.0, 1.0, 1.0, math.inf), "derivative_filter_s"),
        ((math.nan, 1.0, 1.0), "kp"),
        ((1.0, math.inf, 1.0), "ki"),
        ((1.0, 1.0, "x"), "kd"),
    ],
)
def test_bad_gains_raise(args, match):
    with pytest.raises(ValueError, match=match):
        PIDGains(*args)


def test_table1_gains_and_defaults():
    assert (PITCH_GAINS.kp, PITCH_GAINS.ki, PITCH_GAINS.kd) == (250.0, 2000.0, 31.7)
    assert (VELOCITY_GAINS.kp, VELOCITY_GAINS.ki, VELOCITY_GAINS.kd) == (10.0, 250.0, 25.0)
    assert (YAW_RATE_GAINS.kp, YAW_RATE_GAINS.ki, YAW_RATE_GAINS.kd) == (5.0, 1.0, 1.0)
    assert PITCH_GAINS.derivative_filter_s == DEFAULT_DERIVATIVE_FILTER_S == 0.005
    pid = PID(PITCH_GAINS)
    assert pid.sample_time == 1e-3 and pid.output_limits is None
    assert pid.anti_windup == "back-calculation"

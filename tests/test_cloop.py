"""The whole closed loop in C (src/twddr_gen/csrc/, closedloop/cloop.py) against the Python loop, the reference.

Layers: cross-method agreement (every Section 7 run of the three shipped profiles, the
realistic one on its motor-driven robot with its sensors, the delay and the complementary
estimator, and every controller and estimator: the recommended profile's LQR, the realistic
profile with the Kalman filter, with an LQR designed for its motor robot, and with both: C loop
against Python loop, every logged array to 1e-9 relative per column, floored at 1e-6 of the
column's unit (measured: bit for bit); the fast tier over each run's first second, the slow tier
over the whole run; the C controller's functions, the LQR and the Kalman
filter against the Python objects on random inputs that reach every limit and mode, to 1e-12,
the Kalman filter exactly); behaviours (runs the C
loop does not support take the Python loop, and demanding C for them says why; the
progress callback is called at the same points; a batch equals the runs one by one); the
float build's divergence from the double build over 7.1 within a stated bound.
"""

from __future__ import annotations

import ctypes
import math
import re
import shutil
import subprocess
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from twddr_gen import model
from twddr_gen.config.profiles import load_profile, profile_robot
from functools import lru_cache

from twddr_gen.config.sensors import G0, EstimatorSettings
from twddr_gen.controllers.cascade import ActuatorLimits, Cascade
from twddr_gen.controllers.estimators import SteadyKalman
from twddr_gen.controllers.lqr import LQR, LQRGains
from twddr_gen.linear.estimation import kalman_for
from twddr_gen.linear.lqr import design_lqr
from twddr_gen.controllers.motor_driver import MotorDriver
from twddr_gen.controllers.pid import PID, PIDGains
from twddr_gen.controllers.planner import Planner, PlannerSettings
from twddr_gen.params import DEFAULT, load_robot
from twddr_gen.closedloop import cloop
from twddr_gen.closedloop.engine import RunSpec, simulate, state_vector
from twddr_gen.closedloop.sensors import SensedLoop
from twddr_gen.closedloop.scenarios import SCENARIO_IDS, build_scenario, run_scenario
from twddr_gen.closedloop import study as study_module
from twddr_gen.closedloop.study import plan_runs, run_chunk, run_one
from twddr_gen.config.uncertainty import DEFAULT_UNCERTAINTY

pytestmark = pytest.mark.skipif(cloop.library() is None or model.c_library() is None,
                                reason="the compiled C loop is not built")

#: Relative tolerance per column, and the floor of the scale (in the column's unit).
RTOL, FLOOR = 1e-9, 1e-6
#: The ground forces, loads and slip ratios: the C loop's come from its RK4 step's first stage
#: (``twddr_reactions_k``, the multipliers in the accelerations), the Python loop's from NumPy's
#: ``constraint_forces``/``wheel_loads`` (accelerations substituted): one quantity by two formulas,
#: equal to rounding (a force that is zero on the straight comes out 0 in one and 5e-14 N in the
#: other), so their scale is floored at 1 mN (and 1e-3 of the ratio) and shared by the columns
#: (a diverging run's 3e9 N tractions leave its lateral force of 0.4 N a 1e-7 N rounding).
FORCE_FLOOR = {"ground_forces": 1e-3, "wheel_loads": 1e-3, "traction_over_load": 1e-3}
ARRAYS = ("t", "states", "inputs", "v_sp", "theta_dot_sp", "theta_des", "alpha_ref", "u", "phi",
          "ground_forces", "wheel_loads", "traction_over_load")


#: The fast tier's prefix of every run [s]: it holds each scenario's first push (at 0.5 s), the
#: planner's start and 7.5's first wheel lift (0.5 s on the realistic robot); the slow tier runs
#: the whole run.
PREFIX_S = 1.0


def _scale(ref: np.ndarray, floor: float, shared: bool) -> np.ndarray:
    r2 = np.where(np.isfinite(ref), ref, 0.0).reshape(len(ref), -1)
    return np.maximum(np.abs(r2).max(axis=None if shared else 0), floor)


def _close(name: str, got: np.ndarray, ref: np.ndarray, floor: float = FLOOR, shared: bool = False) -> None:
    got, ref = np.asarray(got, dtype=float), np.asarray(ref, dtype=float)
    assert got.shape == ref.shape, f"{name}: shape {got.shape} != {ref.shape}"
    if ref.size == 0:
        return
    np.testing.assert_array_equal(np.isnan(got), np.isnan(ref), err_msg=name)
    np.testing.assert_array_equal(np.isinf(got), np.isinf(ref), err_msg=name)
    ok = np.isfinite(ref)
    g2, r2 = np.where(ok, got, 0.0).reshape(len(ref), -1), np.where(ok, ref, 0.0).reshape(len(ref), -1)
    err = (np.abs(g2 - r2) / _scale(ref, floor, shared)).max()
    assert err <= RTOL, f"{name}: relative error {err:.2e} > {RTOL:g}"


#: The profiles and controllers of the equality test: (profile, controller, estimator); None keeps the
#: profile's own. The realistic profile has no [lqr]: the test designs one for its robot as
#: ``python -m twddr_gen.tune --method lqr --profile realistic`` does (:func:`_settings`).
VARIANTS = [("paper", None, None), ("recommended", None, None), ("recommended", "lqr", None),
            ("realistic", None, None), ("realistic", None, "kalman"), ("realistic", "lqr", None),
            ("realistic", "lqr", "kalman")]


@lru_cache(maxsize=None)
def _settings(profile: str, controller: str | None, estimator: str | None):
    """A variant's settings, robot and Kalman design (None without one)."""
    prof = load_profile(profile)
    s = prof.settings
    path = profile_robot(prof)
    params, motor = (load_robot(path)[:2] if path else (None, None))
    if controller == "lqr":
        if not s.lqr.designed:  # tune/lqr_tune.py run_lqr_tune's design call
            d = design_lqr(params, s.lqr.limits, s.sample_time_s, motor, s.actuator.torque_limit_Nm,
                           (s.lqr.v_setpoint_weight, s.lqr.theta_dot_setpoint_weight))
            s = s.replace(lqr=d.gains)
        s = s.replace(controller="lqr")
    if estimator is not None:
        s = s.replace(estimator=EstimatorSettings(kind=estimator))
    return s, params, motor, kalman_for(s, params, motor)


def _runs(profile: str, scenario: str, controller: str | None = None, estimator: str | None = None,
          duration_s: float | None = None):
    """One scenario of a profile (on its robot) through the C loop and through the Python loop; its
    first ``duration_s`` seconds (the same disturbances and targets) or the whole run."""
    s, params, motor, kalman = _settings(profile, controller, estimator)
    sc = build_scenario(scenario, s)
    if duration_s is not None:
        sc = replace(sc, duration_s=min(duration_s, sc.duration_s))
    return [run_scenario(sc, s, params, motor=motor, c_loop=c_loop, kalman=kalman) for c_loop in (True, False)]


def _ratio_close(c, py, mu: float) -> None:
    """``traction_over_load`` ``r = H / (mu N)`` per wheel, checked to the tolerance its inputs imply.

    The ratio is not computed by the same operations in the two loops: the C loop's forces and
    loads come from its RK4 step's first stage, the Python loop's from the generated NumPy
    functions over the record (whose sines are NumPy's SIMD kernels, chosen by the CPU). Forces
    ``H`` and loads ``N`` agree to ``RTOL`` of their scale (checked above); the quotient
    magnifies a load's error by ``r / N``, without bound where a wheel lifts (7.5: N crosses 0,
    r reaches 1e5). So each entry must agree to ``RTOL |r| + dH / (mu |N|) + |r| dN / |N|``
    (first-order propagation of ``dH, dN = RTOL x`` their floored scales), and where
    ``|N| <= dN`` the sign of the load, hence whether the ratio is finite, is not determined
    by the inputs and the entry is not compared. The flags follow: ``lifted`` must agree on every
    row whose loads are all determined, ``slipped`` on every row whose ratios are all farther
    from 1 than their tolerance."""
    rc, rp = np.asarray(c.traction_over_load, float), np.asarray(py.traction_over_load, float)
    assert rc.shape == rp.shape, f"traction_over_load: shape {rc.shape} != {rp.shape}"
    if rp.size == 0:
        return
    dH = RTOL * _scale(np.asarray(py.ground_forces, float), FORCE_FLOOR["ground_forces"], True)
    dN = RTOL * _scale(np.asarray(py.wheel_loads, float), FORCE_FLOOR["wheel_loads"], True)
    N = np.abs(np.asarray(py.wheel_loads, float))
    determined = N > dN
    with np.errstate(divide="ignore", invalid="ignore"):
        tol = RTOL * np.maximum(np.abs(rp), FORCE_FLOOR["traction_over_load"]) + dH / (mu * N) + np.abs(rp) * dN / N
    both = determined & np.isfinite(rp)
    np.testing.assert_array_equal(np.isfinite(rc)[determined], np.isfinite(rp)[determined],
                                  err_msg="traction_over_load: finite where the load is determined")
    with np.errstate(invalid="ignore"):  # inf - inf where a wheel is off the ground in both
        err = np.abs(rc - rp)[both]
    worst = float((err / tol[both]).max()) if err.size else 0.0
    assert worst <= 1.0, f"traction_over_load: error {worst:.2f} x its propagated tolerance"
    rows = determined.all(axis=1)
    np.testing.assert_array_equal(c.lifted[rows], py.lifted[rows], err_msg="lifted")
    with np.errstate(invalid="ignore"):
        clear = rows & (~np.isfinite(rp) | (np.abs(rp - 1.0) > tol)).all(axis=1)
    np.testing.assert_array_equal(c.slipped[clear], py.slipped[clear], err_msg="slipped")
    assert rows.mean() > 0.9, "the rows whose lift is undetermined must stay a small part of the run"


def _assert_same(c, py, mu: float) -> None:
    assert c.path == "c-loop" and py.path == "c"
    assert (c.end_reason, c.message, c.fell, c.fall_time_s) == (py.end_reason, py.message, py.fell, py.fall_time_s)
    for name in ARRAYS:
        if name != "traction_over_load":
            _close(name, getattr(c, name), getattr(py, name), FORCE_FLOOR.get(name, FLOOR), name in FORCE_FLOOR)
    _ratio_close(c, py, mu)
    np.testing.assert_array_equal(c.saturated, py.saturated, err_msg="saturated")
    assert sorted(c.extras) == sorted(py.extras)
    for key in c.extras:
        _close(f"extras[{key}]", c.extras[key], py.extras[key])
    assert (c.target is None) == (py.target is None)
    if c.target is not None:
        _close("target", c.target, py.target)


def _check_equal_loops(profile, controller, estimator, scenario, duration_s):
    c, py = _runs(profile, scenario, controller, estimator, duration_s)
    _assert_same(c, py, _settings(profile, controller, estimator)[0].mu)
    if profile == "realistic":  # the sensed, delayed, motor-driven path was taken
        assert "alpha_hat" in c.extras and "voltages" in c.extras
    if estimator == "kalman":  # the filter's own pitch rate, not the gyro's
        assert not np.array_equal(c.extras["alpha_dot_hat"], c.extras["imu"][:, 1])
    return c


_VARIANT_IDS = ["-".join(p for p in v if p) for v in VARIANTS]


@pytest.mark.parametrize("scenario", SCENARIO_IDS)
@pytest.mark.parametrize("profile,controller,estimator", VARIANTS, ids=_VARIANT_IDS)
def test_c_loop_equals_python_loop_over_the_first_second(profile, controller, estimator, scenario):
    """Every Section 7 run of every shipped profile and controller (the LQR, the Kalman filter), its
    first second: the same trajectory, to 1e-9 relative per column (floored at 1e-6; measured: bit
    for bit, both loops doing the same scalar operations in the same order, the C RK4 step in
    both); the ground-force ratio to the tolerance its inputs imply (:func:`_ratio_close`); the
    same end (the paper's falls included)."""
    c = _check_equal_loops(profile, controller, estimator, scenario, PREFIX_S)
    assert c.t[-1] == pytest.approx(PREFIX_S) or c.fell or c.end_reason != "completed"


@pytest.mark.slow
@pytest.mark.parametrize("scenario", SCENARIO_IDS)
@pytest.mark.parametrize("profile,controller,estimator", VARIANTS, ids=_VARIANT_IDS)
def test_c_loop_equals_python_loop(profile, controller, estimator, scenario):
    """The same over the whole run (41 s of 7.4 and 7.5; the paper's non-finite 7.2 to its last
    finite state): the trajectories stay bit for bit because no step holds a NumPy reduction or
    a BLAS call whose kernel depends on the CPU (the Kalman filter sums its rows left to right,
    as the C filter does), so a run that becomes chaotic (a lifted wheel, a diverging state)
    diverges in neither."""
    _check_equal_loops(profile, controller, estimator, scenario, None)


# ------------------------------------------------------------- the C controller
def _lib_fn(name, restype, *argtypes):
    fn = getattr(cloop.library(), name)
    fn.restype, fn.argtypes = restype, list(argtypes)
    return fn


def _c_cascade(c: Cascade):
    S = cloop._structs(ctypes.c_double)
    cs = S["Cascade"]()
    cloop._fill_cascade(cs, c)
    return cs


@pytest.mark.parametrize("anti_windup", ["back-calculation", "clamping", "none"])
@pytest.mark.parametrize("bounds", [False, True])
def test_c_cascade_equals_python_on_random_samples(anti_windup, bounds):
    """5000 samples of random set points and measurements through the cascade with every limit on
    (torque limit, lean limit, speed slew, set-point weight, or a motor's per-wheel intervals):
    the C cascade's torques, u, phi, alpha_ref, saturation and the PIDs' integrators equal the
    Python cascade's to 1e-12 (absolute, N m and rad); the limits are reached in many samples."""
    g = PIDGains(30.0, 120.0, 2.0, 0.005, 0.7)
    gains = type("G", (), {"pitch": g, "velocity": PIDGains(0.2, 0.05, 0.01), "yaw_rate": PIDGains(3.0, 5.0, 0.1)})
    limits = ActuatorLimits(torque_limit_Nm=4.0, anti_windup=anti_windup, alpha_ref_max_rad=0.1,
                            v_ref_rate_max_m_s2=3.0)
    py = Cascade(gains, limits, 1e-3)
    cs = _c_cascade(py)
    S = cloop._structs(ctypes.c_double)
    CP = ctypes.POINTER(S["Cascade"])
    D = ctypes.c_double
    reset = _lib_fn("twddr_cascade_reset", None, CP, D, D, D)
    update = _lib_fn("twddr_cascade_update", None, CP, D, D, D, D, D, ctypes.POINTER(D), D * 2)
    rng = np.random.default_rng(7)
    py.reset(0.01, 0.2, -0.1)
    reset(ctypes.byref(cs), 0.01, 0.2, -0.1)
    clipped = 0
    tau = (D * 2)()
    drv = MotorDriver(0.05, 0.05, 1.0, 10.0, 12.0)
    for k in range(5000):
        vr, wr, a, v, w = rng.normal(0, [1.0, 1.0, 0.1, 1.0, 1.0])
        if bounds:
            wb = drv.torque_bounds(*rng.normal(0, 15.0, 2))
            tl, tr = py.update(vr, wr, a, v, w, wb)
            update(ctypes.byref(cs), vr, wr, a, v, w, (D * 4)(*wb), tau)
        else:
            tl, tr = py.update(vr, wr, a, v, w)
            update(ctypes.byref(cs), vr, wr, a, v, w, None, tau)
        assert tau[0] == pytest.approx(tl, abs=1e-12) and tau[1] == pytest.approx(tr, abs=1e-12), k
        assert (cs.u, cs.phi, cs.alpha_ref) == pytest.approx((py.u, py.phi, py.alpha_ref), abs=1e-12)
        assert bool(cs.saturated) == py.saturated
        for name in ("pitch", "velocity", "yaw_rate"):
            assert getattr(cs, name).integral == pytest.approx(getattr(py, f"{name}_pid").integral, abs=1e-12)
        clipped += py.saturated
    assert clipped > 500  # the limits were exercised


#: An LQR gain with every column and feedforward entry nonzero, as a design gives (recommended.toml's).
K_TEST = ((-208.9, -43.8, -5.5, -29.7, 9.05, 13.96), (-208.9, -43.8, 5.5, -29.7, 9.05, -13.96))


@pytest.mark.parametrize("mode", ["torque-limit", "torque-bounds", "voltage", "voltage-limit"])
def test_c_lqr_equals_python_on_random_samples(mode):
    """5000 samples of random set points and measurements through the LQR with its limits (the torque
    limit alone; a motor's torque intervals within it; a voltage design within the supply, and within
    the voltages that keep the torque limit), the speed slew and both set-point weights, each through the
    motor driver as the loops call it (motor_driver.py sampler against twddr_motor_command_lqr): the C
    commands, torques, voltages, u, phi, integrators and saturation equal the Python ones to 1e-12
    (absolute); the limits are reached in many samples and both integrators are held in some."""
    voltage = mode.startswith("voltage")
    gains = LQRGains(inputs="voltage" if voltage else "torque", K=K_TEST, v_setpoint_weight=0.7,
                     theta_dot_setpoint_weight=0.4, feedforward=((20.0, -1.5), (20.0, 1.5)))
    limit = None if mode == "voltage" else 4.0
    py = LQR(gains, ActuatorLimits(torque_limit_Nm=limit, v_ref_rate_max_m_s2=3.0), 1e-3)
    S = cloop._structs(ctypes.c_double)
    cs = S["LQR"]()
    cloop._fill_lqr(cs, py)
    drv = MotorDriver(0.05, 0.05, 1.0, 10.0, 12.0)
    ds = S["Driver"](drv._gain, drv._emf, drv.V_max)
    LP, D = ctypes.POINTER(S["LQR"]), ctypes.c_double
    reset = _lib_fn("twddr_lqr_reset", None, LP, D, D, D)
    update = _lib_fn("twddr_lqr_update", None, LP, D, D, D, D, D, D, ctypes.POINTER(D), D * 2)
    motor = _lib_fn("twddr_motor_command_lqr", None, ctypes.POINTER(S["Driver"]), LP, D, D, D, D, D, D, D, D, D * 4)
    sample = drv.sampler(py)
    rng = np.random.default_rng(11)
    py.reset(0.01, 0.2, -0.1)
    reset(ctypes.byref(cs), 0.01, 0.2, -0.1)
    out, cmd = (D * 4)(), (D * 2)()
    clipped = held = 0
    for k in range(5000):
        vr, wr, a, v, w, ad = rng.normal(0, [1.0, 1.0, 0.05, 0.5, 1.0, 0.5])
        zv, zw = py.z_v, py.z_w
        if mode == "torque-limit":
            ref = py.update(vr, wr, a, v, w, alpha_dot=ad)
            update(ctypes.byref(cs), vr, wr, a, v, w, ad, None, cmd)
            got = (cmd[0], cmd[1])
        else:
            wl, wrr = rng.normal(0, 15.0, 2)
            ref = sample(py.update, vr, wr, a, v, w, wl, wrr, ad)
            motor(ctypes.byref(ds), ctypes.byref(cs), vr, wr, a, v, w, ad, wl, wrr, out)
            got = tuple(out)
        assert got == pytest.approx(ref, abs=1e-12), k
        assert (cs.u, cs.phi, cs.z_v, cs.z_w, cs.v_ref) == pytest.approx((py.u, py.phi, py.z_v, py.z_w, py.v_ref),
                                                                         abs=1e-12), k
        assert bool(cs.saturated) == py.saturated
        clipped += py.saturated
        held += py.saturated and (py.z_v == zv or py.z_w == zw)
    assert clipped > 500 and held > 50  # the limits and the conditional integration were exercised


def test_c_kalman_equals_python_bit_for_bit_on_random_samples():
    """The realistic robot's filter (its design for the motor robot and the MPU-6050) on 3000 random
    measurement and input samples: twddr_kalman_correct / _predict give SteadyKalman.update / .predict
    exactly (both sum each row left to right); and twddr_kalman_update (encoder rates, first sample from
    the tilt) the estimates SensedLoop's Kalman path computes from the same readings, exactly."""
    s, params, motor, gain = _settings("realistic", None, "kalman")
    py = SteadyKalman(gain.A, gain.B, gain.C, gain.D, gain.L)
    S = cloop._structs(ctypes.c_double)
    kf = S["Kalman"]()
    cloop._fill_kalman(kf, gain)
    KP, D = ctypes.POINTER(S["Kalman"]), ctypes.c_double
    start = _lib_fn("twddr_kalman_start", None, KP, D * 5)
    correct = _lib_fn("twddr_kalman_correct", None, KP, D * 4, D * 5)
    predict = _lib_fn("twddr_kalman_predict", None, KP, D * 2)
    rng = np.random.default_rng(5)
    x0 = rng.normal(0, 0.1, 5)
    py.reset(x0)
    start(ctypes.byref(kf), (D * 5)(*x0))
    est = (D * 5)()
    for k in range(3000):
        y = rng.normal(0, [0.1, 1.0, 5.0, 5.0])
        u = rng.normal(0, 5.0, 2)
        ref = py.update(y)
        correct(ctypes.byref(kf), (D * 4)(*y), est)
        assert list(est) == ref.tolist(), k
        py.predict(u)
        predict(ctypes.byref(kf), (D * 2)(*u))
        assert list(kf.x) == py.x.tolist(), k
    # the firmware's whole sample against the sensor path of the Python loop
    n = 400
    sensed = SensedLoop(s.sensors, s.estimator, params, s.sample_time_s, n, 3, motor, gain)
    kf2 = S["Kalman"]()
    cloop._fill_kalman(kf2, gain)
    kf2.ts, kf2.count_rad, kf2.r, kf2.d, kf2.g0 = s.sample_time_s, s.sensors.encoder.count_rad, params.r, params.d, G0
    reset = _lib_fn("twddr_kalman_reset", None, KP)
    sample = _lib_fn("twddr_kalman_update", None, KP, D * 3, D * 3, ctypes.c_int64 * 2, D * 2, D * 6)
    reset(ctypes.byref(kf2))
    angles = np.cumsum(rng.normal(0.01, 0.005, (n, 2)), axis=0)
    out = (D * 6)()
    for k in range(n):
        true = [0.01, rng.normal(0, 0.3), 0.02, rng.normal(-0.5, 0.2), 0.0, 9.8]
        u_before = tuple(rng.normal(0, 3.0, 2))
        ref = sensed.estimate(k, true, angles[k], u_before)
        gyro, accel = sensed.imu_log[k][:3], sensed.imu_log[k][3:]
        sample(ctypes.byref(kf2), (D * 3)(*gyro), (D * 3)(*accel), (ctypes.c_int64 * 2)(*sensed.counts[k]),
               (D * 2)(*u_before), out)
        assert tuple(out)[:5] == ref and out[5] == sensed.alpha_dot_hat[k], k


@pytest.mark.parametrize("field", ["truncated_cone", "soft_landing"])
def test_c_planner_equals_python_with_every_limit(field):
    """3000 random poses and targets through the planner with the heading slowdown, the braking
    and the lateral limits on: the set points and the wound-up desired yaw equal Planner.step's
    to 1e-12 (absolute)."""
    py = Planner(PlannerSettings(speed_field=field, a_brake_max=2.0, heading_slowdown=1.0, a_lat_max=3.0,
                                 v_near=0.5))
    S = cloop._structs(ctypes.c_double)
    ps = S["Planner"]()
    cloop._fill_planner(ps, py)
    D = ctypes.c_double
    step = _lib_fn("twddr_planner_step", None, ctypes.POINTER(S["Planner"]), D, D, D, D, D, D, D * 2)
    py.reset(0.3)
    ps.theta_des = 0.3
    out = (D * 2)()
    rng = np.random.default_rng(3)
    theta = 0.0
    for k in range(3000):
        tx, ty, x, y = rng.normal(0, 3.0, 4)
        theta += rng.normal(0, 0.5)
        v = rng.normal(0, 2.0)
        vsp, wsp = py.step(tx, ty, x, y, theta, v)
        step(ctypes.byref(ps), tx, ty, x, y, theta, v, out)
        assert (out[0], out[1], ps.theta_des) == pytest.approx((vsp, wsp, py.theta_des), abs=1e-12), k


def test_c_pid_reset_update_track_equal_python():
    """A PID with output limits, clamping: update, track and hold_integral in C equal pid.py's (1e-12)."""
    py = PID(PIDGains(2.0, 1.0, 0.1, 0.01, 0.5), 0.01, output_limits=(-1.0, 1.5), anti_windup="clamping")
    S = cloop._structs(ctypes.c_double)
    cp = S["Pid"]()
    cloop._fill_pid(cp, py)
    P, D = ctypes.POINTER(S["Pid"]), ctypes.c_double
    reset = _lib_fn("twddr_pid_reset", None, P, D)
    update = _lib_fn("twddr_pid_update", D, P, D, D)
    track = _lib_fn("twddr_pid_track", None, P, D)
    hold = _lib_fn("twddr_pid_hold_integral", ctypes.c_int, P, D)
    py.reset(measurement=0.2)
    reset(ctypes.byref(cp), 0.2)
    rng = np.random.default_rng(1)
    for k in range(2000):
        r, y, applied, direction = rng.normal(0, 1.0, 4)
        assert update(ctypes.byref(cp), r, y) == pytest.approx(py.update(r, y), abs=1e-12)
        if k % 3 == 0:
            track(ctypes.byref(cp), applied)
            py.track(applied)
        if k % 5 == 0:
            assert bool(hold(ctypes.byref(cp), direction)) == py.hold_integral(direction)
        assert cp.integral == pytest.approx(py.integral, abs=1e-12)


# -------------------------------------------------------------------- behaviours
def test_unsupported_runs_take_the_python_loop_and_demanding_c_says_why():
    """A controller other than the cascade and the LQR (a subclass behind the same update) runs in the
    Python loop; c_loop=True for it raises with the reason. The LQR and the Kalman filter are supported."""
    class Other(Cascade):
        pass

    s = load_profile("recommended").settings
    run = simulate(RunSpec(Other(s.gains, s.actuator), 0.2, x0=state_vector(alpha=0.02)))
    assert run.path == "c" and "not the cascade" in run.extras["c_loop_declined"]
    assert cloop.unsupported(Other(s.gains), None, 0, [0.0] * 7) is not None
    assert cloop.unsupported(Cascade(s.gains), None, cloop.DELAY_MAX + 1, [0.0] * 7) is not None
    assert cloop.unsupported(LQR(s.lqr), EstimatorSettings(kind="kalman"), 1, [0.0] * 7) is None
    lqr = simulate(RunSpec(LQR(s.lqr, s.actuator), 0.2, x0=state_vector(alpha=0.02)))
    assert lqr.path == "c-loop" and "c_loop_declined" not in lqr.extras
    with pytest.raises(RuntimeError, match="C loop cannot run this run: the controller is a Other"):
        simulate(RunSpec(Other(s.gains), 0.2, c_loop=True))


def test_progress_is_reported_at_the_same_times():
    """The C loop runs in chunks of progress_every_s when a progress callback is given, calling it
    where the Python loop does; the trajectory is the one without a callback."""
    s = load_profile("recommended").settings
    sc = build_scenario("7.1", s)
    calls: dict[bool, list[tuple[float, float]]] = {True: [], False: []}
    runs = {}
    for c_loop in (True, False):
        runs[c_loop] = simulate(RunSpec(Cascade(s.gains, s.actuator, velocity_loop=sc.velocity_loop, yaw_rate_loop=False),
                                        sc.duration_s, force=sc.force, c_loop=c_loop),
                                progress=lambda t, T, _c=c_loop: calls[_c].append((t, T)), progress_every_s=2.5)
    assert calls[True] == calls[False] and len(calls[True]) == 3
    quiet = simulate(RunSpec(Cascade(s.gains, s.actuator, velocity_loop=sc.velocity_loop, yaw_rate_loop=False),
                             sc.duration_s, force=sc.force))
    np.testing.assert_array_equal(quiet.states, runs[True].states)


def test_float_build_stays_close_to_the_double_build_over_7_1():
    """7.1 with the recommended profile, the controller in float (the plant double): upright, and
    its pitch within 1e-5 rad and its position within 1e-4 m of the double build's over the 10 s
    (measured: 1.0e-7 rad and 2.2e-7 m, the README's figures; the bounds leave a factor 100)."""
    if cloop.library("float") is None:
        pytest.skip("the float build is not built")
    s = load_profile("recommended").settings
    sc = build_scenario("7.1", s)
    runs = {p: simulate(RunSpec(Cascade(s.gains, s.actuator, velocity_loop=sc.velocity_loop, yaw_rate_loop=False),
                                sc.duration_s, force=sc.force, precision=p)) for p in cloop.PRECISIONS}
    d, f = runs["double"], runs["float"]
    assert f.path == "c-loop-float" and not f.fell and not d.fell
    assert np.abs(f["alpha"] - d["alpha"]).max() < 1e-5
    assert np.abs(f["x"] - d["x"]).max() < 1e-4
    assert np.abs(f["alpha"] - d["alpha"]).max() > 0  # it is a different build


@pytest.mark.parametrize("controller,estimator,alpha_tol,x_tol", [("lqr", None, 5e-6, 3e-4),
                                                                    (None, "kalman", 2e-4, 3e-3)])
def test_float_build_of_the_lqr_and_the_kalman_filter_over_7_1(controller, estimator, alpha_tol, x_tol):
    """7.1 with the recommended profile's LQR (exact states) and with its cascade on the Kalman filter
    (MPU-6050 noise), the controller and filter in float (the plant double): upright, pitch within
    ``alpha_tol`` [rad] and position within ``x_tol`` [m] of the double build's over the 10 s. Measured:
    LQR 5.2e-8 rad and 3.3e-6 m (bounds: a factor 100); Kalman 1.5e-5 rad and 2.5e-4 m (a factor 10:
    on sensors a float-rounded state moves an encoder count or an LSB now and then, a step the
    double build takes a sample later), the README's figures."""
    if cloop.library("float") is None:
        pytest.skip("the float build is not built")
    s, params, motor, kalman = _settings("recommended", controller, estimator)
    sc = build_scenario("7.1", s)
    d, f = (run_scenario(sc, s, params, motor=motor, kalman=kalman, precision=p) for p in cloop.PRECISIONS)
    assert f.path == "c-loop-float" and d.path == "c-loop" and not f.fell and not d.fell
    assert 0 < np.abs(f["alpha"] - d["alpha"]).max() < alpha_tol
    assert np.abs(f["x"] - d["x"]).max() < x_tol


def test_batch_equals_runs_one_by_one():
    """Three prepared runs in one twddr_loop_batch call give the states of each run alone (exactly)."""
    s = load_profile("recommended").settings
    c = Cascade(s.gains, s.actuator)
    n = 500
    z0s = ([0.0, 0, 0, 0.05, 0, 0, 0], [0.0, 0, 0, -0.1, 0.2, 0, 0], [0.0, 0, 1.0, 0.0, 0, 0.5, 0.3])

    def prep(z0):
        return cloop.prepare(c, n, 1, 1e-3, DEFAULT, z0, planner=None, target_xy=None, v_ref=0.3, theta_dot_ref=0.1, f_d=np.zeros(n),
                             tau_d=np.zeros(n), motor=None, delay_samples=2, sensors=None, estimator=None,
                             sensor_seed=0)
    batch = [prep(z) for z in z0s]
    cloop.execute(batch)
    for z0, b in zip(z0s, batch):
        alone = prep(z0)
        cloop.execute([alone])
        assert (b.end, b.reason) == (alone.end, alone.reason) == (n, cloop.RUNNING)
        np.testing.assert_array_equal(b["states"], alone["states"])
        assert math.isfinite(b["states"][-1].sum())



def test_recycling_reuses_only_released_blocks():
    """cloop.recycling: a run prepared after release() gets a released block (the same memory, no
    fresh pages), one prepared before it a new block; a block too small is not handed out; the
    context ends with its block."""
    s = load_profile("recommended").settings
    short = s.replace(run_lengths=s.run_lengths.scaled(0.1))

    def block(settings):
        captured = []
        original = cloop.prepare

        def spy(*a, **k):
            captured.append(original(*a, **k))
            return captured[-1]

        cloop.prepare = spy
        try:
            run_scenario(build_scenario("7.1", settings), settings)
        finally:
            cloop.prepare = original
        return captured[0]["states"].base.ctypes.data

    with cloop.recycling() as memory:
        a = block(short)
        b = block(short)
        assert a != b  # a is still lent
        memory.release()
        assert block(short) in (a, b)
        memory.release()
        assert block(s) not in (a, b)  # the full-length run needs more than either
    assert cloop._RECYCLER.get() is None


@pytest.mark.parametrize("batch_steps", [200_000, 2500])
def test_study_chunk_in_batches_gives_the_rows_of_runs_one_by_one(batch_steps, monkeypatch):
    """run_chunk (batch calls of the chunk's runs: one, or several of at most 2500 steps, each in
    the memory the batch before released, cloop.recycling) gives run_one's rows, timing columns
    aside, for a mix of scenarios and sampled robots; every row's wall_s is positive."""
    monkeypatch.setattr(study_module, "BATCH_STEPS", batch_steps)
    s = load_profile("recommended").settings
    s = s.replace(run_lengths=s.run_lengths.scaled(0.2))
    runs = plan_runs(["7.1", "7.2", "7.3a"], 3, 5, DEFAULT_UNCERTAINTY, DEFAULT)
    batch = run_chunk(runs, s)
    for r, row in zip(runs, batch):
        alone = run_one(r, s)
        strip = {k: v for k, v in alone.items() if k not in ("wall_s", "realtime_factor")}
        assert {k: v for k, v in row.items() if k not in ("wall_s", "realtime_factor")} == strip
        assert row["wall_s"] > 0


@pytest.mark.skipif(shutil.which("gcc") is None, reason="no gcc")
def test_firmware_vectors_replay_in_c_double_and_float(tmp_path):
    """The exported configuration and test vectors (python -m twddr_gen.firmware, 2 s of 7.3a: the
    cascade's, the LQR's and the Kalman filter's) replay through the C controller built with -std=c99
    -Wall -Wextra -pedantic -Werror: the double build to 1e-9 of each column's largest value (measured:
    0, bit for bit), the float build to 1e-3; a corrupted vector fails."""
    from twddr_gen.firmware import main as firmware_main

    out = tmp_path / "fw"
    assert firmware_main(["--duration", "2", "--out", str(out)]) == 0
    csrc = Path(cloop.__file__).resolve().parents[1] / "csrc"
    flags = ["-std=c99", "-Wall", "-Wextra", "-pedantic", "-Werror", "-O2", f"-I{csrc}", f"-I{out}"]
    for define, rtol in (([], "1e-9"), (["-DTWDDR_FLOAT"], "1e-3")):
        exe = out / f"replay{len(define)}"
        subprocess.run(["gcc", *flags, *define, str(csrc / "firmware" / "twddr_replay.c"), str(csrc / "twddr_control.c"),
                        "-lm", "-o", str(exe)], check=True)
        for vectors, mode in (("vectors.txt", "cascade"), ("vectors_lqr.txt", "lqr"), ("vectors_kalman.txt", "kalman")):
            done = subprocess.run([str(exe), str(out / vectors), rtol, mode], capture_output=True, text=True)
            assert done.returncode == 0, done.stdout + done.stderr
            assert "passed" in done.stdout and "2000 steps" in done.stdout
    lines = (out / "vectors.txt").read_text().splitlines()
    cols = lines[500].split()
    cols[-1] = repr(float(cols[-1]) + 1.0)  # one torque off by 1 N m
    lines[500] = " ".join(cols)
    (out / "bad.txt").write_text("\n".join(lines) + "\n")
    done = subprocess.run([str(out / "replay0"), str(out / "bad.txt"), "1e-9"], capture_output=True, text=True)
    assert done.returncode == 1 and "ABOVE THE TOLERANCE" in done.stdout


@pytest.mark.skipif(shutil.which("gcc") is None, reason="no gcc")
def test_firmware_of_a_profile_without_an_lqr_builds_and_says_so(tmp_path):
    """The paper profile has no [lqr]: its config header says TWDDR_HAS_LQR 0 (and holds a Kalman
    filter), the replay still builds with the strict flags, and asking it for the LQR is exit 2 with a
    one-line reason."""
    from twddr_gen.firmware import main as firmware_main

    out = tmp_path / "fw"
    assert firmware_main(["--profile", "paper", "--duration", "0.2", "--out", str(out)]) == 0
    header = (out / "twddr_config.h").read_text()
    assert "#define TWDDR_HAS_LQR 0" in header and "#define TWDDR_HAS_KALMAN 1" in header
    assert not (out / "vectors_lqr.txt").exists() and (out / "vectors_kalman.txt").exists()
    csrc = Path(cloop.__file__).resolve().parents[1] / "csrc"
    exe = out / "replay"
    subprocess.run(["gcc", "-std=c99", "-Wall", "-Wextra", "-pedantic", "-Werror", "-O2", f"-I{csrc}", f"-I{out}",
                    str(csrc / "firmware" / "twddr_replay.c"), str(csrc / "twddr_control.c"), "-lm", "-o", str(exe)],
                   check=True)
    done = subprocess.run([str(exe), str(out / "vectors.txt"), "1e-9", "lqr"], capture_output=True, text=True)
    assert done.returncode == 2 and len(done.stderr.strip().splitlines()) == 1 and "no lqr" in done.stderr


def _build_and_run_loop(out: Path, float_flags: bool = False) -> tuple[float, float]:
    """Compile ``out``'s loop.c and stubs.c with the controller library under the strict flags, run
    it, and return the two wheel torques it prints. ``float_flags``: the loop and the library as make
    firmware builds the float build (-DTWDDR_FLOAT -Wdouble-promotion -Wconversion -Wshadow, the float
    configuration in ``out/float``)."""
    csrc = Path(cloop.__file__).resolve().parents[1] / "csrc"
    exe = out / "loop"
    base = ["gcc", "-std=c99", "-Wall", "-Wextra", "-pedantic", "-Werror", "-O2", f"-I{csrc}"]
    if float_flags:
        strict = [*base, "-DTWDDR_FLOAT", "-Wdouble-promotion", "-Wconversion", "-Wshadow", f"-I{out / 'float'}"]
        # (beside the float twddr_config.h: a quoted #include looks in the including file's folder first)
        (out / "float" / "loop.c").write_text((out / "loop.c").read_text())
        for src in (out / "float" / "loop.c", csrc / "twddr_control.c"):
            subprocess.run([*strict, "-c", str(src), "-o", str(out / (src.stem + ".o"))], check=True)
        subprocess.run([*base, "-DTWDDR_FLOAT", "-c", str(out / "stubs.c"), "-o", str(out / "stubs.o")], check=True)
        subprocess.run(["gcc", str(out / "loop.o"), str(out / "twddr_control.o"), str(out / "stubs.o"), "-lm", "-o",
                        str(exe)], check=True)
    else:
        subprocess.run([*base, f"-I{out}", str(out / "loop.c"), str(out / "stubs.c"), str(csrc / "twddr_control.c"),
                        "-lm", "-o", str(exe)], check=True)
    tl, tr = (float(v) for v in subprocess.run([str(exe)], capture_output=True, text=True, check=True).stdout.split())
    return tl, tr


@pytest.mark.skipif(shutil.which("gcc") is None, reason="no gcc")
def test_readme_firmware_main_loop_compiles_and_computes_the_python_torques(tmp_path):
    """The manual's firmware main loop (docs/firmware.md) compiles with -std=c99 -Wall -Wextra -pedantic -Werror and,
    against stub drivers (a constant 0.01 rad lean at the origin, target (10, 10)), gives after 100
    ticks the wheel torques of the Python planner and cascade of the same profile (to 1e-12 N m)."""
    from twddr_gen.firmware import main as firmware_main

    text = (Path(__file__).resolve().parents[1] / "docs" / "firmware.md").read_text()
    section = text.split("## The controller in C: firmware, and the whole loop compiled", 1)[1]
    code = re.search(r"```c\n(.*?)```", section, re.S).group(1)
    out = tmp_path / "fw"
    assert firmware_main(["--duration", "0.1", "--out", str(out)]) == 0
    (out / "loop.c").write_text(code)
    (out / "stubs.c").write_text(
        '#include <stdio.h>\n#include <stdlib.h>\n#include "twddr_control.h"\n'
        "void control_task(twddr_real target_x, twddr_real target_y);\n"
        "static int ticks;\nstatic twddr_real last_l, last_r;\n"
        'void wait_for_tick(void) { if (++ticks > 100) { printf("%.17g %.17g\\n", (double)last_l, (double)last_r); '
        "exit(0); } }\n"
        "void read_estimates(twddr_real *a, twddr_real *v, twddr_real *w, twddr_real pose[3])\n"
        "{ *a = 0.01; *v = 0; *w = 0; pose[0] = pose[1] = pose[2] = 0; }\n"
        "void set_wheel_torques(twddr_real l, twddr_real r) { last_l = l; last_r = r; }\n"
        "int main(void) { control_task(10, 10); return 1; }\n")
    tl, tr = _build_and_run_loop(out)
    s = load_profile("recommended").settings
    c, pl = Cascade(s.gains, s.actuator, s.sample_time_s), Planner(s.planner)
    c.reset(0.01, 0.0, 0.0)
    pl.reset(0.0)
    for _ in range(100):
        vsp, wsp = pl.step(10.0, 10.0, 0.0, 0.0, 0.0, 0.0)
        ref = c.update(vsp, wsp, 0.01, 0.0, 0.0)
    assert (tl, tr) == pytest.approx(ref, abs=1e-12) and abs(ref[0]) > 1e-3


JITTER = 1.3323124061025417e-4  #: one LSB of the MPU-6050 gyro [rad/s]


@pytest.mark.skipif(shutil.which("gcc") is None, reason="no gcc")
def test_readme_lqr_and_kalman_loop_compiles_and_computes_the_python_torques(tmp_path):
    """The manual's second firmware loop (the LQR on the Kalman filter; no tick counter) compiles with -std=c99 -Wall
    -Wextra -pedantic -Werror (and for float with -Wdouble-promotion -Wconversion -Wshadow on the float
    configuration, its torques within 1e-3 relative of the Python ones) and, against stub drivers (constant IMU readings but for an LSB of gyro noise, encoders turning at
    constant rates, the robot at the origin, target (10, 10)), gives after 100 ticks the wheel torques
    of the Python planner, LQR and SteadyKalman of the same profile driven the same way (to 1e-12 N m)."""
    from twddr_gen.firmware import kalman_gain, main as firmware_main

    text = (Path(__file__).resolve().parents[1] / "docs" / "firmware.md").read_text()
    section = text.split("**Picking the LQR and the Kalman filter**", 1)[1]
    code = re.search(r"```c\n(.*?)```", section, re.S).group(1)
    out = tmp_path / "fw"
    assert firmware_main(["--duration", "0.1", "--out", str(out)]) == 0
    gyro, accel = (0.001, 0.02, -0.003), (-0.3, 0.01, 9.7)
    # the gyro's pitch rate moves by an LSB every other tick: a gyro whose three readings repeat for 50
    # samples is stuck, a fault (the exported filter's plausibility test)
    (out / "loop.c").write_text(code)
    (out / "stubs.c").write_text(
        '#include <stdio.h>\n#include <stdlib.h>\n#include "twddr_control.h"\n'
        "void lqr_task(twddr_real target_x, twddr_real target_y);\n"
        "static long ticks;\nstatic twddr_real last_l, last_r;\n"
        'void wait_for_tick(void) { if (++ticks > 100) { printf("%.17g %.17g\\n", (double)last_l, (double)last_r); '
        "exit(0); } }\n"
        "void read_sensors(twddr_real gyro[3], twddr_real accel[3], int64_t counts[2], twddr_real pose[3])\n"
        f"{{ gyro[0] = {gyro[0]!r}; gyro[1] = {gyro[1]!r} + ((ticks & 1) ? {JITTER!r} : 0.0); gyro[2] = {gyro[2]!r}; "
        f"accel[0] = {accel[0]!r}; "
        f"accel[1] = {accel[1]!r}; accel[2] = {accel[2]!r};\n"
        "  counts[0] = 3 * (ticks - 1); counts[1] = 4 * (ticks - 1); pose[0] = pose[1] = pose[2] = 0; }\n"
        "void set_wheel_torques(twddr_real l, twddr_real r) { last_l = l; last_r = r; }\n"
        "int main(void) { lqr_task(10, 10); return 1; }\n")
    tl, tr = _build_and_run_loop(out)
    assert firmware_main(["--header-only", "--precision", "float", "--out", str(out / "float")]) == 0
    tl_f, tr_f = _build_and_run_loop(out, float_flags=True)
    s = load_profile("recommended").settings
    gain = kalman_gain(s, DEFAULT)
    kf, c, pl = gain.filter(), LQR(s.lqr, s.actuator, s.sample_time_s), Planner(s.planner)
    ts, count = s.sample_time_s, s.sensors.encoder.count_rad
    wl, wr = 3 * count / ts, 4 * count / ts  # the encoders' rates after the first tick
    ref = (0.0, 0.0)
    for k in range(100):
        rates = (0.0, 0.0) if k == 0 else (wl, wr)
        gy = gyro[1] + (JITTER if (k + 1) & 1 else 0.0)  # the stub's tick counts from 1
        if k == 0:
            tilt = math.atan2(-accel[0], accel[2])
            kf.reset([tilt, gy, DEFAULT.r * (0.5 * (rates[0] + rates[1]) + gy),
                      DEFAULT.r * (rates[1] - rates[0]) / DEFAULT.d, 0.0])
        else:
            kf.predict(ref)
        est = kf.update((gy, accel[0], rates[0], rates[1]))
        if k == 0:
            c.reset(est[0], est[2], est[3])
            pl.reset(0.0)
        vsp, wsp = pl.step(10.0, 10.0, 0.0, 0.0, 0.0, est[2])
        ref = c.update(vsp, wsp, est[0], est[2], est[3], alpha_dot=est[1])
    assert (tl, tr) == pytest.approx(ref, abs=1e-12) and abs(ref[0]) > 1e-3
    assert (tl_f, tr_f) == pytest.approx(ref, rel=1e-3)  # the float build: the float build's tolerance

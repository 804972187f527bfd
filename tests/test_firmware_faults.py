"""Faults as a state: the C controller library (csrc/twddr_control.c) and the Python controllers on bad samples.

Layers: cross-method agreement (the C cascade, LQR, planner, PID, motor driver and Kalman filter
against the Python ones on random samples with NaN and infinities injected into every input, and
resets between: every output, state and fault record equal, bit for bit in the double build);
invariants (no command is ever non-finite or past its limit, no integrator or filter stores a
non-finite value, a fault holds zero torque until the reset); the C-only sensor checks (a stuck
gyro, an accelerometer at full scale, dt = 0, an encoder counter that wraps) and the delay
buffer's refusal.
"""

from __future__ import annotations

import ctypes
import math
import re
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest

from twddr_gen.closedloop import cloop
from twddr_gen.controllers import faults as F
from twddr_gen.controllers.cascade import ActuatorLimits, Cascade
from twddr_gen.controllers.estimators import SteadyKalman
from twddr_gen.controllers.lqr import LQR, LQRGains
from twddr_gen.controllers.motor_driver import MotorDriver
from twddr_gen.controllers.pid import PID, PIDGains
from twddr_gen.controllers.planner import Planner, PlannerSettings

pytestmark = pytest.mark.skipif(cloop.library() is None, reason="the compiled C loop is not built")

D = ctypes.c_double
S = cloop._structs(ctypes.c_double) if cloop.library() is not None else {}
BAD = (math.nan, math.inf, -math.inf)


def _fn(name, restype, *argtypes):
    fn = getattr(cloop.library(), name)
    fn.restype, fn.argtypes = restype, list(argtypes)
    return fn


def _same(a: float, b: float) -> bool:
    """Bit for bit, NaN equal to NaN."""
    return (math.isnan(a) and math.isnan(b)) or a == b


def _inject(rng, values, p=0.01):
    """``values`` with each entry replaced by NaN or an infinity with probability ``p``."""
    out = [float(v) for v in values]
    for i in range(len(out)):
        if rng.random() < p:
            out[i] = BAD[rng.integers(3)]
    return out


def _fault(rec) -> tuple[int, int, int]:
    return rec.flags, rec.sample, rec.samples


def test_cascade_faults_equal_python_and_hold_zero_torque_until_reset():
    """6000 samples through the cascade (every limit on, a motor's per-wheel intervals in half of them) with
    NaN/inf injected into each input at 1 % and a reset 30 samples after each fault: the C torques, u, phi,
    integrators and fault record (flags, sample, count) equal the Python cascade's bit for bit; every torque
    is finite, and within the torque limit where no motor intervals apply; a latched fault gives (0, 0) and moves no integrator; the flag names
    the bad input; at least 50 faults occur."""
    g = PIDGains(30.0, 120.0, 2.0, 0.005, 0.7)
    gains = type("G", (), {"pitch": g, "velocity": PIDGains(0.2, 0.05, 0.01), "yaw_rate": PIDGains(3.0, 5.0, 0.1)})
    py = Cascade(gains, ActuatorLimits(torque_limit_Nm=4.0, alpha_ref_max_rad=0.1, v_ref_rate_max_m_s2=3.0), 1e-3)
    cs = S["Cascade"]()
    cloop._fill_cascade(cs, py)
    CP = ctypes.POINTER(S["Cascade"])
    reset = _fn("twddr_cascade_reset", ctypes.c_int, CP, D, D, D)
    update = _fn("twddr_cascade_update", None, CP, D, D, D, D, D, ctypes.POINTER(D), D * 2)
    drv = MotorDriver(0.05, 0.05, 1.0, 10.0, 12.0)
    rng = np.random.default_rng(3)
    tau = (D * 2)()
    faults = since = 0
    names = {0: F.FAULT_SETPOINT, 1: F.FAULT_SETPOINT, 2: F.FAULT_ALPHA, 3: F.FAULT_V, 4: F.FAULT_THETA_DOT}
    py.reset(0.0, 0.0, 0.0)
    reset(ctypes.byref(cs), 0.0, 0.0, 0.0)
    for k in range(6000):
        clean = rng.normal(0, [1.0, 1.0, 0.1, 1.0, 1.0])
        x = _inject(rng, clean)
        wb = drv.torque_bounds(*(float(w) for w in rng.normal(0, 15.0, 2))) if k % 2 else None
        if wb is not None and rng.random() < 0.005:
            wb = (wb[0], math.nan, wb[2], wb[3])
        was = py.fault.flags
        before = (py.pitch_pid.integral, py.velocity_pid.integral, py.yaw_rate_pid.integral)
        tl, tr = py.update(*x, wb)
        update(ctypes.byref(cs), *x, None if wb is None else (D * 4)(*wb), tau)
        assert _same(tau[0], tl) and _same(tau[1], tr), k
        assert (cs.u, cs.phi, cs.alpha_ref) == (py.u, py.phi, py.alpha_ref)
        assert _fault(cs.fault) == _fault(py.fault), k
        for name in ("pitch", "velocity", "yaw_rate"):
            assert getattr(cs, name).integral == getattr(py, f"{name}_pid").integral
            assert math.isfinite(getattr(py, f"{name}_pid").integral) and math.isfinite(getattr(py, f"{name}_pid").derivative)
        assert math.isfinite(tl) and math.isfinite(tr)
        if wb is None:  # (with a motor's intervals the torque may pass the limit where back-EMF brakes)
            assert abs(tl) <= 4.0 and abs(tr) <= 4.0
        if py.fault.flags:
            assert (tl, tr) == (0.0, 0.0)
            if was:  # latched before this sample: nothing moved
                assert (py.pitch_pid.integral, py.velocity_pid.integral, py.yaw_rate_pid.integral) == before
            else:
                faults += 1
                bad = [i for i in range(5) if not math.isfinite(x[i])]
                want = sum({names[i] for i in bad})
                if wb is not None and not all(math.isfinite(b) for b in wb):
                    want |= F.FAULT_BOUNDS
                assert py.fault.flags == want and py.fault.sample == py.fault.samples - 1
            since += 1
            if since == 30:
                a, v, w = clean[2:]
                assert reset(ctypes.byref(cs), a, v, w) == 0
                py.reset(a, v, w)
                assert not py.fault and not cs.fault.flags
                since = 0
    assert faults >= 50
    # a reset from a non-finite measurement is refused: fault latched at sample 0, state zeros
    assert reset(ctypes.byref(cs), math.nan, 0.0, 0.0) == -1
    py.reset(math.nan, 0.0, 0.0)
    assert _fault(cs.fault) == _fault(py.fault) == (F.FAULT_ALPHA, 0, 0)
    update(ctypes.byref(cs), 0.0, 0.0, 0.0, 0.0, 0.0, None, tau)
    assert (tau[0], tau[1]) == py.update(0.0, 0.0, 0.0, 0.0, 0.0) == (0.0, 0.0)


K_TEST = ((-208.9, -43.8, -5.5, -29.7, 9.05, 13.96), (-208.9, -43.8, 5.5, -29.7, 9.05, -13.96))


@pytest.mark.parametrize("voltage", [False, True])
def test_lqr_and_motor_driver_faults_equal_python(voltage):
    """4000 samples of the LQR through the motor driver (twddr_motor_command_lqr against MotorDriver.sampler)
    with NaN/inf injected into the set points, the measurements, the pitch rate and the wheel rates at 1 %,
    reset 20 samples after a fault: commands, torques, voltages, integrators and fault records equal the
    Python ones bit for bit; every output finite, voltages within +-V_max; a fault gives zero torque (a voltage design: 0 V)."""
    gains = LQRGains(inputs="voltage" if voltage else "torque", K=K_TEST, v_setpoint_weight=0.7,
                     theta_dot_setpoint_weight=0.4, feedforward=((20.0, -1.5), (20.0, 1.5)))
    py = LQR(gains, ActuatorLimits(torque_limit_Nm=4.0, v_ref_rate_max_m_s2=3.0), 1e-3)
    cs = S["LQR"]()
    cloop._fill_lqr(cs, py)
    drv = MotorDriver(0.05, 0.05, 1.0, 10.0, 12.0)
    ds = S["Driver"](drv._gain, drv._emf, drv.V_max)
    LP = ctypes.POINTER(S["LQR"])
    reset = _fn("twddr_lqr_reset", ctypes.c_int, LP, D, D, D)
    motor = _fn("twddr_motor_command_lqr", None, ctypes.POINTER(S["Driver"]), LP, D, D, D, D, D, D, D, D, D * 4)
    sample = drv.sampler(py)
    rng = np.random.default_rng(5)
    out = (D * 4)()
    faults = since = 0
    for k in range(4000):
        clean = list(rng.normal(0, [1.0, 1.0, 0.1, 1.0, 1.0, 1.0, 15.0, 15.0]))
        x = _inject(rng, clean)
        was = py.fault.flags
        ref = sample(py.update, x[0], x[1], x[2], x[3], x[4], x[6], x[7], x[5])
        motor(ctypes.byref(ds), ctypes.byref(cs), x[0], x[1], x[2], x[3], x[4], x[5], x[6], x[7], out)
        assert all(_same(out[i], ref[i]) for i in range(4)), k
        assert _fault(cs.fault) == _fault(py.fault) and (cs.z_v, cs.z_w) == (py.z_v, py.z_w)
        assert all(math.isfinite(v) for v in ref) and abs(ref[2]) <= drv.V_max and abs(ref[3]) <= drv.V_max
        if py.fault.flags:
            if voltage:
                assert (ref[2], ref[3]) == (0.0, 0.0)
            else:
                assert (ref[0], ref[1]) == (0.0, 0.0)
            faults += not was
            since += 1
            if since == 20:
                reset(ctypes.byref(cs), clean[2], clean[3], clean[4])
                py.reset(clean[2], clean[3], clean[4])
                since = 0
    assert faults >= 30


def test_planner_and_pid_faults_equal_python():
    """The planner (every limit on) with NaN/inf in the target, the pose and the speed at 1 %, reset 10 samples
    after a fault, and a PID with limits fed NaN/inf: C equals Python bit for bit (set points, theta_des, fault
    records; the PID's output, integral and refusal); a planner fault asks for (0, 0) and holds theta_des; a
    refused PID sample returns 0 and stores nothing."""
    settings = PlannerSettings(speed_field="soft_landing", heading_slowdown=1.0, a_brake_max=2.0, a_lat_max=3.0)
    py = Planner(settings)
    ps = S["Planner"]()
    cloop._fill_planner(ps, py)
    PP = ctypes.POINTER(S["Planner"])
    reset = _fn("twddr_planner_reset", ctypes.c_int, PP, D)
    step = _fn("twddr_planner_step", None, PP, D, D, D, D, D, D, D * 2)
    rng = np.random.default_rng(9)
    out = (D * 2)()
    faults = since = 0
    for k in range(3000):
        x = _inject(rng, rng.normal(0, [5.0, 5.0, 1.0, 1.0, 3.0, 1.0]))
        held = py.theta_des
        was = py.fault.flags
        vsp, wsp = py.step(*x)
        step(ctypes.byref(ps), *x, out)
        assert (out[0], out[1], ps.theta_des) == (vsp, wsp, py.theta_des), k
        assert _fault(ps.fault) == _fault(py.fault)
        assert math.isfinite(vsp) and math.isfinite(wsp) and math.isfinite(py.theta_des)
        if py.fault.flags:
            assert (vsp, wsp, py.theta_des) == (0.0, 0.0, held)
            faults += not was
            since += 1
            if since == 10:
                reset(ctypes.byref(ps), 0.5)
                py.reset(0.5)
                since = 0
    assert faults >= 20

    pid = PID(PIDGains(2.0, 1.0, 0.1, 0.01, 0.5), 0.01, output_limits=(-1.0, 1.5), anti_windup="back-calculation")
    cp = S["Pid"]()
    cloop._fill_pid(cp, pid)
    P = ctypes.POINTER(S["Pid"])
    preset = _fn("twddr_pid_reset", None, P, D)
    update = _fn("twddr_pid_update", D, P, D, D)
    pid.reset(measurement=math.nan)
    preset(ctypes.byref(cp), math.nan)
    assert cp.has_y_prev == 0 and cp.y_prev == 0.0
    for k in range(2000):
        r, y = _inject(rng, rng.normal(0, 1.0, 2), p=0.05)
        before = pid.integral
        u = pid.update(r, y)
        assert update(ctypes.byref(cp), r, y) == u and cp.integral == pid.integral
        assert bool(cp.refused) == pid.refused
        assert math.isfinite(pid.integral) and math.isfinite(pid.derivative) and -1.0 <= u <= 1.5
        if pid.refused:
            assert u == 0.0 and pid.integral == before
    # huge but finite inputs: the result overflows and is refused, not stored
    assert pid.update(1e308, -1e308) == 0.0 and pid.refused and math.isfinite(pid.integral)


def test_kalman_filter_faults_equal_python():
    """twddr_kalman_correct / _predict against SteadyKalman.update / .predict with NaN/inf in the
    measurements and the inputs at 2 %, reset after each fault: estimates (NaN while latched) and fault
    records equal; the filter's state never holds a non-finite value."""
    rng = np.random.default_rng(11)
    n, m, p = 5, 2, 4
    A = np.eye(n) + 0.01 * rng.normal(size=(n, n))
    B, C, Dm, L = (0.1 * rng.normal(size=s) for s in ((n, m), (p, n), (p, m), (n, p)))
    py = SteadyKalman(A, B, C, Dm, L)
    ks = S["Kalman"]()
    for name, mat in (("A", A), ("B", B), ("C", C), ("D", Dm), ("L", L)):
        getattr(ks, name)[:] = mat.ravel().tolist()
    KP = ctypes.POINTER(S["Kalman"])
    start = _fn("twddr_kalman_start", None, KP, D * 5)
    correct = _fn("twddr_kalman_correct", None, KP, D * 4, D * 5)
    predict = _fn("twddr_kalman_predict", None, KP, D * 2)
    x0 = [0.0] * 5
    py.reset(x0)
    start(ctypes.byref(ks), (D * 5)(*x0))
    est = (D * 5)()
    faults = 0
    for k in range(3000):
        y = _inject(rng, rng.normal(0, 1.0, 4), p=0.02)
        u = _inject(rng, rng.normal(0, 1.0, 2), p=0.02)
        was = py.fault.flags
        ref = py.update(y)
        correct(ctypes.byref(ks), (D * 4)(*y), est)
        if was or not all(math.isfinite(v) for v in y):
            assert all(math.isnan(v) for v in ref)
        assert all(_same(est[i], ref[i]) for i in range(5)), k
        py.predict(u)
        predict(ctypes.byref(ks), (D * 2)(*u))
        assert _fault(ks.fault) == _fault(py.fault), k
        assert list(ks.x) == list(py.x) and all(math.isfinite(v) for v in py.x)
        if py.fault.flags:
            faults += 1
            if rng.random() < 0.5:  # half the faults run a sample latched before the reset
                py.reset(x0)
                start(ctypes.byref(ks), (D * 5)(*x0))
    assert faults >= 50


def _estimator(**config):
    es = S["Estimator"]()
    es.a, es.ts, es.tau_a, es.count_rad, es.r, es.d, es.g0 = 0.99, 1e-3, 0.0, 2 * math.pi / 2048, 0.05, 0.4, 9.80665
    for k, v in config.items():
        setattr(es, k, v)
    _fn("twddr_estimator_reset", None, ctypes.POINTER(S["Estimator"]))(ctypes.byref(es))
    return es


def _est_update():
    return _fn("twddr_estimator_update", None, ctypes.POINTER(S["Estimator"]), D * 3, D * 3, ctypes.c_int64 * 2, D * 5)


def test_estimator_checks_its_readings_and_dt():
    """The complementary estimator: a NaN or an infinity in any of the six IMU readings latches GYRO or ACCEL and
    reports NaN without moving its state; a gyro repeating bit for bit for persist_samples samples, a reading at
    full scale for as long (not a shorter clip) and T_s = 0 (no division by zero) latch their faults; good readings never do; the reset clears."""
    update = _est_update()
    out = (D * 5)()
    gyro, accel = [0.001, 0.02, -0.003], [-0.3, 0.01, 9.7]
    for i in range(6):
        for bad in BAD:
            es = _estimator()
            update(ctypes.byref(es), (D * 3)(*gyro), (D * 3)(*accel), (ctypes.c_int64 * 2)(0, 0), out)
            alpha = es.alpha
            g, a = list(gyro), list(accel)
            (g if i < 3 else a)[i % 3] = bad
            update(ctypes.byref(es), (D * 3)(*g), (D * 3)(*a), (ctypes.c_int64 * 2)(1, 1), out)
            assert es.fault.flags == (F.FAULT_GYRO if i < 3 else F.FAULT_ACCEL) and es.fault.sample == 1
            assert all(math.isnan(out[j]) for j in range(5)) and es.alpha == alpha and list(es.prev_counts) == [0, 0]
    # stuck: 5 repeats latch; a gyro whose LSB moves does not
    es = _estimator(persist_samples=5)
    for k in range(20):
        g = [gyro[0], gyro[1] + (1e-4 if k % 2 else 0.0), gyro[2]]
        update(ctypes.byref(es), (D * 3)(*g), (D * 3)(*accel), (ctypes.c_int64 * 2)(k, k), out)
    assert es.fault.flags == 0
    for k in range(20, 26):
        update(ctypes.byref(es), (D * 3)(*gyro), (D * 3)(*accel), (ctypes.c_int64 * 2)(k, k), out)
    assert es.fault.flags == F.FAULT_GYRO and es.fault.sample == 25
    # full scale: a clip of 2 samples is a manoeuvre, of 3 (persist_samples) a fault
    es = _estimator(accel_max=2 * 9.80665, gyro_max=4.36, persist_samples=3)
    for k, ax in enumerate((-19.7, -19.7, -0.3, -19.7, -19.7, -19.7)):
        g = [gyro[0], gyro[1] + 1e-4 * k, gyro[2]]
        update(ctypes.byref(es), (D * 3)(*g), (D * 3)(ax, 0.0, 9.7), (ctypes.c_int64 * 2)(0, 0), out)
        assert es.fault.flags == (F.FAULT_ACCEL if k == 5 else 0) and math.isnan(out[0]) == (k == 5)
    assert es.fault.sample == 5
    # dt = 0
    es = _estimator(ts=0.0)
    update(ctypes.byref(es), (D * 3)(*gyro), (D * 3)(*accel), (ctypes.c_int64 * 2)(0, 0), out)
    assert es.fault.flags == F.FAULT_CONFIG and math.isnan(out[1])
    _fn("twddr_estimator_reset", None, ctypes.POINTER(S["Estimator"]))(ctypes.byref(es))
    assert es.fault.flags == 0 and es.fault.samples == 0


@pytest.mark.parametrize("bits", [16, 32])
def test_encoder_counter_wrap_gives_the_true_rate(bits):
    """A hardware counter of 16 or 32 bits passed as read (wrapping from its top to 0, or through -2^31): with
    counter_bits set the wheel rates across the wrap are those of the true step (+5 counts per sample),
    exactly, and no fault latches."""
    update = _est_update()
    es = _estimator(counter_bits=bits)
    out = (D * 5)()
    top = (1 << bits) - 3
    c = es.count_rad
    for k in range(4):
        raw = (top + 5 * k) % (1 << bits)
        if bits == 32 and raw >= 1 << 31:
            raw -= 1 << 32  # a signed 32-bit counter's reading
        update(ctypes.byref(es), (D * 3)(0.0, 0.0, 0.0), (D * 3)(0.0, 0.0, 9.8), (ctypes.c_int64 * 2)(raw, raw), out)
        if k:
            assert out[3] == out[4] == 5 * c / es.ts
    assert es.fault.flags == 0


def test_delay_reset_refuses_out_of_range_and_leaves_no_delay():
    """twddr_delay_reset with 20 (above TWDDR_DELAY_MAX) or -1 samples returns -1 and leaves samples = 0, so a
    step passes the command through (no index past the queue); 16 is accepted and delays by 16."""
    DP = ctypes.POINTER(S["Delay"])
    reset = _fn("twddr_delay_reset", ctypes.c_int, DP, ctypes.c_int)
    step = _fn("twddr_delay_step", None, DP, D * 4)
    d = S["Delay"]()
    for n in (20, -1):
        d.samples, d.head = 7, 3
        assert reset(ctypes.byref(d), n) == -1 and d.samples == 0 and d.head == 0
        cmd = (D * 4)(1.0, 2.0, 3.0, 4.0)
        step(ctypes.byref(d), cmd)
        assert list(cmd) == [1.0, 2.0, 3.0, 4.0]
    assert reset(ctypes.byref(d), cloop.DELAY_MAX) == 0
    seen = []
    for k in range(cloop.DELAY_MAX + 1):
        cmd = (D * 4)(float(k), 0.0, 0.0, 0.0)
        step(ctypes.byref(d), cmd)
        seen.append(cmd[0])
    assert seen == [0.0] * cloop.DELAY_MAX + [0.0]
    cmd = (D * 4)(99.0, 0.0, 0.0, 0.0)
    step(ctypes.byref(d), cmd)
    assert cmd[0] == 1.0


def test_motor_voltage_of_a_non_finite_torque_or_rate_is_zero():
    """twddr_motor_voltage (and MotorDriver.voltage) of NaN or inf in the torque or the rate is 0 V, never NaN
    (whose conversion to a PWM integer would be undefined); finite inputs stay within +-V_max."""
    drv = MotorDriver(0.05, 0.05, 1.0, 10.0, 12.0)
    ds = S["Driver"](drv._gain, drv._emf, drv.V_max)
    volt = _fn("twddr_motor_voltage", D, ctypes.POINTER(S["Driver"]), D, D)
    for tau, w in [(b, 1.0) for b in BAD] + [(1.0, b) for b in BAD]:
        assert volt(ctypes.byref(ds), tau, w) == drv.voltage(tau, w) == 0.0
    assert volt(ctypes.byref(ds), 1e9, 0.0) == drv.voltage(1e9, 0.0) == 12.0


# ------------------------------------------------------------ the firmware build
CSRC = Path(cloop.__file__).resolve().parents[1] / "csrc"
GENERATED = Path(cloop.__file__).resolve().parents[3] / "generated"
#: make firmware's strict flags.
STRICT = ["-std=c99", "-Wall", "-Wextra", "-pedantic", "-Werror", "-Wdouble-promotion", "-Wconversion", "-Wshadow", "-O2"]


_HEADERS: dict[tuple[str, str], str] = {}


def _header(out: Path, precision: str, profile: str = "recommended") -> Path:
    """``out/twddr_config.h`` of ``python -m twddr_gen.firmware --header-only`` (each written once per session)."""
    from twddr_gen.firmware import main as firmware_main

    key = (profile, precision)
    if key not in _HEADERS:
        assert firmware_main(["--profile", profile, "--header-only", "--precision", precision, "--out", str(out)]) == 0
        _HEADERS[key] = (out / "twddr_config.h").read_text()
    out.mkdir(parents=True, exist_ok=True)
    (out / "twddr_config.h").write_text(_HEADERS[key])
    return out / "twddr_config.h"


@pytest.fixture(scope="module")
def model_object(tmp_path_factory):
    """generated/twddr_model.c compiled once (double in both builds: the plant), with the strict flags."""
    obj = tmp_path_factory.mktemp("model") / "twddr_model.o"
    subprocess.run(["gcc", *STRICT, f"-I{GENERATED}", "-c", str(GENERATED / "twddr_model.c"), "-o", str(obj)], check=True)
    return obj


@pytest.mark.skipif(shutil.which("gcc") is None, reason="no gcc")
@pytest.mark.parametrize("precision", ["float", pytest.param("double", marks=pytest.mark.slow)])
def test_injected_faults_in_the_software_in_the_loop_run_are_handled(tmp_path, precision, model_object):
    """csrc/firmware/twddr_faults.c, built with make firmware's strict flags (-Wconversion -Wdouble-promotion
    -Wshadow; float: the float configuration and -DTWDDR_FLOAT) against the generated plant: each of the 17
    injected faults (NaN and inf in each IMU channel, a stuck gyro, a saturated accelerometer, dt = 0, a delay
    of 20 samples, 16-bit encoder counters that wrap) is handled (the program's own test: no command
    non-finite or past the torque limit, the fault state set where the input was bad and only there, zero
    torque while latched, upright after a transient fault's reset), the flag and the sample as expected
    (the double build in the slow tier; make firmware runs both)."""
    _header(tmp_path, precision)
    exe = tmp_path / "faults"
    define = ["-DTWDDR_FLOAT"] if precision == "float" else []
    subprocess.run(["gcc", *STRICT, *define, f"-I{CSRC}", f"-I{tmp_path}", f"-I{GENERATED}",
                    str(CSRC / "firmware" / "twddr_faults.c"), str(CSRC / "twddr_control.c"),
                    str(model_object), "-lm", "-o", str(exe)], check=True)
    done = subprocess.run([str(exe)], capture_output=True, text=True)
    lines = done.stdout.splitlines()
    assert done.returncode == 0, done.stdout + done.stderr
    assert lines[-1].startswith("faults: 17 of 17 handled")
    cases = {line.split(" handled")[0][6:].strip(): line for line in lines[:-1]}
    assert len(cases) == 17
    for channel in ("gyro_x", "gyro_y", "gyro_z"):
        for bad in ("nan", "inf"):
            assert "latched 0x080 at sample 500" in cases[f"{channel} {bad}"] and "upright" in cases[f"{channel} {bad}"]
    assert "latched 0x100 at sample 500" in cases["accel_z inf"]
    assert "latched 0x080 at sample 549" in cases["gyro stuck"] and "zero torque since" in cases["gyro stuck"]
    assert "latched 0x100 at sample 549" in cases["accel saturated"]
    assert "latched 0x800 at sample 500" in cases["dt 0"]
    assert "refused (-1)" in cases["delay 20"] and "the same run as with 32-bit counters" in cases["encoder wrap 16"]


@pytest.mark.skipif(shutil.which("gcc") is None, reason="no gcc")
def test_float_stays_float_and_the_unsupported_builds_refuse(tmp_path):
    """The float configuration's every floating literal outside TWDDR_PARAMS and the SIL sensors' constants
    ends in f, and with -DTWDDR_FLOAT it compiles cleanly under -Wconversion -Wdouble-promotion; a double build of
    it is an #error; so are -DTWDDR_REAL=int, -DTWDDR_FLOAT with -DTWDDR_REAL=double and -ffast-math; and a
    profile name that would close a C comment does not reach the header as ``*/``."""
    header = _header(tmp_path, "float").read_text()
    controller = header.split("static const double TWDDR_PARAMS")[0]
    literals = re.findall(r"(?<![\w.])[-+]?(?:\d+\.\d*|\.\d+|\d+(?:\.\d*)?[eE][-+]?\d+)[eE]?[-+]?\d*f?\b", controller)
    sil = {m.group(1) for m in re.finditer(r"#define TWDDR_(?:IMU_HEIGHT_M|GYRO_LSB|ACCEL_LSB|COUNT_RAD) (\S+)", controller)}
    floats = [x for x in literals if x not in sil and not re.fullmatch(r"[-+]?\d+", x)]
    assert floats and all(x.endswith("f") for x in floats), [x for x in floats if not x.endswith("f")][:5]
    src = tmp_path / "use.c"
    src.write_text('#include "twddr_config.h"\nint main(void) { twddr_cascade c = TWDDR_CASCADE; '
                   "return (int)c.fault.flags; }\n")
    ok = subprocess.run(["gcc", *STRICT, "-DTWDDR_FLOAT", f"-I{CSRC}", f"-I{tmp_path}", "-c", str(src), "-o",
                         str(tmp_path / "use.o")], capture_output=True, text=True)
    assert ok.returncode == 0, ok.stderr
    for flags, message in ((["-DTWDDR_REAL=double"], "float configuration"), (["-DTWDDR_REAL=int"], "float or double"),
                           (["-DTWDDR_FLOAT", "-DTWDDR_REAL=double"], "pick one"), (["-DTWDDR_FLOAT", "-ffast-math"], "IEEE")):
        target = str(CSRC / "twddr_control.c") if "-ffast-math" in flags else str(src)
        bad = subprocess.run(["gcc", *STRICT, *flags, f"-I{CSRC}", f"-I{tmp_path}", "-c", target, "-o",
                              str(tmp_path / "bad.o")], capture_output=True, text=True)
        assert bad.returncode != 0 and "#error" in bad.stderr and message in bad.stderr, (flags, bad.stderr)
    from twddr_gen.config.profiles import load_profile
    from twddr_gen.firmware import config_header
    from twddr_gen.params import DEFAULT

    text = config_header("evil */ #include <x>", load_profile("recommended").settings, DEFAULT)
    first = text.split("\n", 1)[0]
    assert first.count("*/") == 0 and "'evil_____include__x_'" in first  # core.schema.safe_name's form


ARM = shutil.which("arm-none-eabi-gcc")


M4F = ["-mcpu=cortex-m4", "-mthumb", "-mfloat-abi=hard", "-mfpu=fpv4-sp-d16", "-Os"]


def _m4f_undefined(tmp_path: Path, define: list[str]) -> set[str]:
    obj = tmp_path / f"m4f{len(define)}.o"
    subprocess.run([ARM, *STRICT[:-1], *M4F, *define, f"-I{CSRC}", "-c", str(CSRC / "twddr_control.c"), "-o", str(obj)],
                   check=True)
    nm = subprocess.run([ARM.replace("gcc", "nm"), "-u", str(obj)], capture_output=True, text=True, check=True)
    return {line.split()[-1] for line in nm.stdout.splitlines() if line.strip()}


@pytest.mark.skipif(ARM is None, reason="no arm-none-eabi-gcc (Debian: gcc-arm-none-eabi)")
def test_cortex_m4f_float_build_references_no_double_or_64_bit_helper(tmp_path):
    """The library cross-compiled for a Cortex-M4F (-mfloat-abi=hard -mfpu=fpv4-sp-d16 -Os -DTWDDR_FLOAT, the
    strict flags) references no __aeabi_d* (double arithmetic in software), __aeabi_l* (64-bit) or __aeabi_f2d
    helper and only float libm functions."""
    undefined = _m4f_undefined(tmp_path, ["-DTWDDR_FLOAT"])
    assert not {s for s in undefined if s.startswith(("__aeabi_d", "__aeabi_l", "__aeabi_f2d"))}
    assert {"sinf", "cosf", "atan2f"} <= undefined and not {"sin", "cos", "atan2"} & undefined


@pytest.mark.slow
@pytest.mark.skipif(ARM is None, reason="no arm-none-eabi-gcc (Debian: gcc-arm-none-eabi)")
def test_cortex_m4f_double_build_does_and_the_linked_float_image_does_not(tmp_path):
    """The check above can tell: the double build references __aeabi_d*; the float build linked with newlib's
    libm holds no __aeabi_d*/__aeabi_l* either, and tools/m4_stack.py finds the libm calls of the planner and the
    estimator in it."""
    from tools.m4_stack import analyse

    assert any(s.startswith("__aeabi_d") for s in _m4f_undefined(tmp_path, []))
    elf = tmp_path / "m4f.elf"
    subprocess.run([ARM, *STRICT[:-1], *M4F, "-DTWDDR_FLOAT", f"-I{CSRC}", "-nostartfiles", "-Wl,-e,twddr_planner_step",
                    "--specs=nosys.specs", str(CSRC / "twddr_control.c"), "-lm", "-o", str(elf)], check=True)
    nm = subprocess.run([ARM.replace("gcc", "nm"), str(elf)], capture_output=True, text=True, check=True).stdout
    assert "__aeabi_d" not in nm and "__aeabi_l" not in nm
    frame, calls, _ = analyse(str(elf))
    assert frame["twddr_planner_step"] > 0 and {"cosf", "atan2f", "sqrtf"} <= calls["twddr_planner_step"]
    assert frame["twddr_estimator_update"] > 0 and {"sinf", "cosf"} <= calls["twddr_estimator_update"]


# ------------------------------------------------------------ a complete configuration
@pytest.mark.parametrize("profile", ["recommended", "realistic"])
def test_init_functions_compute_the_python_fields_bit_for_bit(profile):
    """twddr_pid_init, twddr_planner_init and twddr_estimator_init, given the numbers a profile's settings hold,
    compute the derived fields (d_keep, d_gain, ki_ts, ts_over_tt, one_minus_b; k_a, k_b, k_b_theta,
    heading_scale; a) exactly as the Python controllers do (what cloop copies from them); out-of-range
    numbers are refused with -1."""
    from twddr_gen.config.profiles import load_profile

    s = load_profile(profile).settings
    py = Cascade(s.gains, s.actuator, s.sample_time_s)
    want = S["Cascade"]()
    cloop._fill_cascade(want, py)
    P = ctypes.POINTER(S["Pid"])
    init = _fn("twddr_pid_init", ctypes.c_int, P, D, D, D, D, D, D, D, ctypes.c_int, D, D, ctypes.c_int)
    for name in ("pitch", "velocity", "yaw_rate"):
        pid = getattr(py, f"{name}_pid")
        g, lims = pid.gains, pid.output_limits
        got = S["Pid"]()
        assert init(ctypes.byref(got), g.kp, g.ki, g.kd, g.derivative_filter_s, g.setpoint_weight, pid.sample_time, 0.0,
                    lims is not None, *(lims or (0.0, 0.0)), pid._mode) == 0
        w = getattr(want, name)
        for field in ("kp", "one_minus_b", "ki_ts", "d_keep", "d_gain", "ts_over_tt", "lo", "hi", "has_limits", "mode"):
            assert getattr(got, field) == getattr(w, field), (name, field)
    bad = S["Pid"]()
    assert init(ctypes.byref(bad), 1.0, 1.0, 0.1, 0.01, 1.0, 0.0, 0.0, 0, 0.0, 0.0, 1) == -1  # dt = 0
    assert init(ctypes.byref(bad), 1.0, 1.0, 0.1, 0.01, 1.0, 1e-3, 0.0, 1, 1.0, -1.0, 1) == -1  # lo > hi
    planner = Planner(s.planner)
    pw = S["Planner"]()
    cloop._fill_planner(pw, planner)
    pg = S["Planner"]()
    for field in ("soft", "rho", "v_far", "v_near", "k_a_theta", "has_heading", "heading", "has_brake", "a_brake",
                  "has_lat", "a_lat", "v_floor"):
        setattr(pg, field, getattr(pw, field))
    assert _fn("twddr_planner_init", ctypes.c_int, ctypes.POINTER(S["Planner"]), D)(
        ctypes.byref(pg), float(s.planner.rho_theta)) == 0
    for field in ("k_a", "k_b", "k_b_theta", "heading_scale"):
        assert getattr(pg, field) == getattr(pw, field), field
    es = S["Estimator"]()
    es.ts = s.sample_time_s
    assert _fn("twddr_estimator_init", ctypes.c_int, ctypes.POINTER(S["Estimator"]), D)(
        ctypes.byref(es), float(s.estimator.pitch_time_constant_s)) == 0
    tau = float(s.estimator.pitch_time_constant_s)
    assert es.a == tau / (tau + s.sample_time_s)


@pytest.mark.skipif(shutil.which("gcc") is None, reason="no gcc")
@pytest.mark.parametrize("precision", ["float", pytest.param("double", marks=pytest.mark.slow)])
def test_the_realistic_configuration_is_complete_and_constant(tmp_path, precision):
    """The realistic profile's twddr_config.h holds what its controller needs (the cascade, the planner, the
    complementary estimator it runs, its one-sample delay, its motor driver: TWDDR_PROFILE_*, TWDDR_HAS_MOTOR),
    each as a constant-expression initializer (*_INIT) that initializes a file-scope object (C99 6.7.8p4),
    compiled with the strict flags (the double build in the slow tier); the motor driver's numbers are
    MotorDriver's."""
    from twddr_gen.config.profiles import load_profile, profile_robot
    from twddr_gen.params import load_robot

    for precision in (precision,):
        out = tmp_path / precision
        text = _header(out, precision, "realistic").read_text()
        for line in ("#define TWDDR_PROFILE_LQR 0", "#define TWDDR_PROFILE_ESTIMATOR 1", "#define TWDDR_DELAY_SAMPLES 1",
                     "#define TWDDR_HAS_MOTOR 1"):
            assert line in text
        src = out / "use.c"
        src.write_text('#include "twddr_config.h"\n'
                       "static twddr_cascade c = TWDDR_CASCADE_INIT;\nstatic twddr_planner pl = TWDDR_PLANNER_INIT;\n"
                       "static twddr_estimator e = TWDDR_ESTIMATOR_INIT;\n"
                       "static twddr_motor_driver m = TWDDR_MOTOR_DRIVER_INIT;\nstatic twddr_delay d;\n"
                       "int main(void) { int bad = twddr_delay_reset(&d, TWDDR_DELAY_SAMPLES);\n"
                       '  printf("%d %d %.17g %.17g %.17g\\n", bad, d.samples, (double)m.gain, (double)m.emf, '
                       "(double)m.v_max);\n  return (int)(c.fault.flags + pl.fault.flags + e.fault.flags); }\n")
        src.write_text("#include <stdio.h>\n" + src.read_text())
        define = ["-DTWDDR_FLOAT"] if precision == "float" else []
        exe = out / "use"
        subprocess.run(["gcc", *STRICT, *define, f"-I{CSRC}", f"-I{out}", str(src), str(CSRC / "twddr_control.c"), "-lm",
                        "-o", str(exe)], check=True)
        bad, samples, gain, emf, vmax = subprocess.run([str(exe)], capture_output=True, text=True,
                                                       check=True).stdout.split()
        assert (bad, samples) == ("0", "1")
        motor = load_robot(profile_robot(load_profile("realistic")))[1]
        drv = MotorDriver(motor.K_t, motor.K_b, motor.R_a, motor.n_g, motor.V_max)
        rtol = 0.0 if precision == "double" else 1e-7
        assert float(gain) == pytest.approx(drv._gain, rel=rtol) and float(emf) == pytest.approx(drv._emf, rel=rtol)
        assert float(vmax) == drv.V_max

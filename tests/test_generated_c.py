"""The generated C99 code: compiles warning-free and agrees with the NumPy module.

Each test compiles ``generated/twddr_model.c`` with
``gcc -std=c99 -Wall -Wextra -pedantic -Werror`` into a temporary shared library and
calls it through ctypes. Tolerance: 1e-12 relative (norm-wise per output) against the
generated NumPy code; both evaluate the same CSE'd expressions, so the residue is libm
and operation-order rounding.
"""

import ctypes
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest

import twddr_gen.model as model
from twddr_gen.params import DEFAULT

GENERATED = Path(__file__).resolve().parents[1] / "generated"
CC = shutil.which("gcc") or shutil.which("cc")
pytestmark = pytest.mark.skipif(CC is None, reason="no C compiler")
DP = ctypes.POINTER(ctypes.c_double)


@pytest.fixture(scope="module")
def lib(tmp_path_factory):
    out = tmp_path_factory.mktemp("c") / "libtwddr_test.so"
    cmd = [CC, "-std=c99", "-Wall", "-Wextra", "-pedantic", "-Werror", "-O2", "-fPIC", "-shared",
           str(GENERATED / "twddr_model.c"), "-I", str(GENERATED), "-o", str(out), "-lm"]
    res = subprocess.run(cmd, capture_output=True, text=True)
    assert res.returncode == 0, f"gcc failed:\n{res.stderr}"
    assert res.stderr == "", f"gcc printed warnings:\n{res.stderr}"
    return ctypes.CDLL(str(out))


def _ptr(a):
    return a.ctypes.data_as(DP)


def _call(lib, name, n_out, *arrays):
    out = np.zeros(n_out)
    arrs = [np.ascontiguousarray(a, dtype=float) for a in arrays]
    getattr(lib, f"twddr_{name}")(*[_ptr(a) for a in arrs], _ptr(out))
    return out


def _rel(a, b):
    return np.max(np.abs(a - b)) / max(np.max(np.abs(b)), 1e-300)


def test_header_compiles_as_c99_and_documents_every_index():
    text = (GENERATED / "twddr_model.h").read_text()
    for token in ("p[12]:", "[11] r, wheel radius [m]", "state[7]:", "[6] alpha_dot", "inputs[4]:",
                  "[3] tau_d", "DO NOT EDIT"):
        assert token in text
    assert "malloc" not in (GENERATED / "twddr_model.c").read_text()


def test_c_agrees_with_numpy(lib):
    """rhs, accelerations, constraint forces, mass matrix, forcing: 1e-12 relative at 500 points."""
    rng = np.random.default_rng(7)
    gm = model.generated_module()
    worst = {}
    for _ in range(500):
        x = rng.uniform([-5, -5, -4, -1.4, -4, -4, -4], [5, 5, 4, 1.4, 4, 4, 4])
        u = rng.uniform(-10, 10, 4)
        p = DEFAULT.as_array() * rng.uniform(0.3, 3, 12)
        p[6] = min(p[6], 0.9 * (p[4] + p[5]))
        for name, n, args, ref in (
            ("rhs", 7, (x, u, p), gm.rhs(x, u, p)),
            ("accelerations", 3, (x, u, p), gm.accelerations(x, u, p)),
            ("constraint_forces", 3, (x, u, p), gm.constraint_forces(x, u, p)),
            ("forcing", 3, (x, u, p), gm.forcing(x, u, p)),
            ("mass_matrix", 9, (x, p), gm.mass_matrix(x, p).ravel()),
        ):
            worst[name] = max(worst.get(name, 0.0), _rel(_call(lib, name, n, *args), ref))
    assert all(w < 1e-12 for w in worst.values()), worst


def test_c_linear_matrices_energy_wheel_rates(lib):
    p = DEFAULT.as_array()
    A, B = model.linear_matrices()
    assert _rel(_call(lib, "linear_a", 49, p).reshape(7, 7), A) < 1e-12
    assert _rel(_call(lib, "linear_b", 28, p).reshape(7, 4), B) < 1e-12
    lib.twddr_energy.restype = ctypes.c_double
    x = np.array([1.0, 2.0, 0.3, 0.2, 0.7, -0.4, 0.9])
    e_c = lib.twddr_energy(_ptr(np.ascontiguousarray(x)), _ptr(p))
    assert e_c == pytest.approx(float(model.energy(x)), rel=1e-12)
    rates = _call(lib, "wheel_rates", 2, np.array([1.0, 2.0]), p)
    np.testing.assert_allclose(rates, model.wheel_rates(1.0, 2.0), rtol=1e-12)
    # and the inverse kinematics is the corrected (15)-(16): (v -+ d/2 theta_dot) / r
    np.testing.assert_allclose(rates, [(1.0 - 0.075 * 2.0) / 0.05, (1.0 + 0.075 * 2.0) / 0.05], rtol=1e-12)


def test_c_rk4_matches_python_rk4(lib):
    """twddr_rk4_step equals the same RK4 in Python over the NumPy rhs (1e-12 relative)."""
    x = np.array([0.0, 0.0, 0.2, 0.1, 0.3, 0.5, -0.2])
    u = np.array([0.4, -0.1, 2.0, 0.3])
    p = DEFAULT.as_array()
    out = np.zeros(7)
    lib.twddr_rk4_step.argtypes = [DP, DP, DP, ctypes.c_double, ctypes.c_int, DP]
    lib.twddr_rk4_step(_ptr(x), _ptr(u), _ptr(p), 1e-3, 50, _ptr(out))
    ref = model.rk4_step(x, u, h=1e-3, n_steps=50, use_c=False)
    assert _rel(out, ref) < 1e-12


def test_model_id_is_the_banner_hash(lib):
    lib.twddr_model_id.restype = ctypes.c_char_p
    assert lib.twddr_model_id().decode() == model.model_id()


def test_installed_fast_path_is_current():
    """The library built at install time is present and matches generated/ (else the
    simulator silently runs the slow path)."""
    assert model.c_library() is not None, "twddr_gen._twddr_c missing or stale: run `make derive`"


def test_c_wheel_loads(lib):
    rng = np.random.default_rng(11)
    gm = model.generated_module()
    p = DEFAULT.as_array()
    for _ in range(200):
        x = rng.uniform(-2, 2, 7)
        u = rng.uniform(-5, 5, 4)
        assert _rel(_call(lib, "wheel_loads", 2, x, u, p), gm.wheel_loads(x, u, p)) < 1e-12


def test_c_imu_readings(lib):
    """twddr_imu_readings equals the NumPy function at random states and derivatives (1e-12)."""
    rng = np.random.default_rng(12)
    gm = model.generated_module()
    p = DEFAULT.as_array()
    for _ in range(200):
        x, xd = rng.uniform(-2, 2, 7), rng.uniform(-5, 5, 7)
        h = np.array([rng.uniform(0.0, 0.5)])
        assert _rel(_call(lib, "imu_readings", 6, x, xd, p, h), gm.imu_readings(x, xd, p, h)) < 1e-12


# ------------------------------------------- the prepared per-step functions (_k)
def _trig(x):
    """sin, cos of alpha and theta of a state, by libm (Python's math is the C library's)."""
    import math
    return np.array([math.sin(x[3]), math.cos(x[3]), math.sin(x[2]), math.cos(x[2])])


def _nk(lib, prefix):
    """The constants count: twddr_<prefix>constants fills exactly that many (a canary after it)."""
    text = (GENERATED / "twddr_model.h").read_text()
    token = f"#define TWDDR_{prefix.upper()}NK "
    return int(text.split(token, 1)[1].split()[0])


def _constants(lib, prefix, *groups):
    n = _nk(lib, prefix)
    k = np.full(n + 1, 12345.0)
    arrs = [np.ascontiguousarray(g, dtype=float) for g in groups]
    getattr(lib, f"twddr_{prefix}constants")(*[_ptr(a) for a in arrs], _ptr(k))
    assert k[n] == 12345.0, "twddr_constants wrote past TWDDR_NK"
    assert np.isfinite(k[:n]).all()
    return np.ascontiguousarray(k[:n])


def _random_case(rng):
    x = rng.uniform([-5, -5, -4, -1.4, -4, -4, -4], [5, 5, 4, 1.4, 4, 4, 4])
    p = DEFAULT.as_array() * rng.uniform(0.3, 3, 12)
    p[6] = min(p[6], 0.9 * (p[4] + p[5]))
    mv = model.motor_vector() * rng.uniform(0.5, 2, 6)
    return x, rng.uniform(-10, 10, 4), p, mv


def test_prepared_rhs_and_reactions_equal_the_plain_functions(lib):
    """twddr_rhs_k / twddr_reactions_k (constants hoisted, sines given, the reactions from the
    accelerations) equal NumPy's rhs, constraint_forces and wheel_loads, torque and motor model,
    at 500 random states, inputs and robots: 1e-12 relative (norm-wise per output vector)."""
    rng = np.random.default_rng(21)
    gm = model.generated_module()
    worst = {}
    for _ in range(500):
        x, u, p, mv = _random_case(rng)
        t = _trig(x)
        for prefix, plain, extra in (("", (x, u, p), ()), ("motor_", (x, u, p, mv), (mv,))):
            k = _constants(lib, prefix, p, *extra)
            rhs = getattr(gm, f"{prefix}rhs")(*plain)
            ref = np.r_[getattr(gm, f"{prefix}constraint_forces")(*plain), getattr(gm, f"{prefix}wheel_loads")(*plain)]
            got_rhs = _call(lib, f"{prefix}rhs_k", 7, x, t, u, k)
            got_r = _call(lib, f"{prefix}reactions_k", 5, x, t, rhs[4:], u, k)
            for name, got, want in (("rhs", got_rhs, rhs), ("reactions", got_r, ref)):
                key = prefix + name
                worst[key] = max(worst.get(key, 0.0), _rel(got, want))
    assert all(w < 1e-12 for w in worst.values()), worst


@pytest.mark.parametrize("rate", [0.5, 30.0])
@pytest.mark.parametrize("prefix", ["", "motor_"])
def test_prepared_rk4_equals_the_python_rk4_and_carries_libm_sines(lib, prefix, rate):
    """twddr_<prefix>rk4_step_k (its later stages' sines turned from the first) equals the RK4 in
    Python over the NumPy rhs to 1e-12 relative after 50 steps, at pitch and yaw rates whose stage
    angle steps lie below (0.5 rad/s) and above (30 rad/s) the Taylor branch's 2^-8 rad; the sines
    it hands on (turned, step by step, by the increments) within 2e-15 of libm's of the new state;
    rate0 is the rhs at the start (1e-12)."""
    x = np.array([0.0, 0.0, 0.2, 0.1, 0.3, rate, -rate])
    u = np.array([0.4, -0.1, 2.0, 0.3]) if prefix == "" else np.array([3.0, -2.0, 2.0, 0.3])
    p = DEFAULT.as_array()
    mv = model.motor_vector()
    extra = () if prefix == "" else (mv,)
    k = _constants(lib, prefix, p, *extra)
    out, trig, rate0 = np.zeros(7), np.ascontiguousarray(_trig(x)), np.zeros(7)
    fn = getattr(lib, f"twddr_{prefix}rk4_step_k")
    fn.argtypes = [DP, DP, DP, ctypes.c_double, ctypes.c_int, DP, DP, DP]
    fn.restype = None
    xs = np.ascontiguousarray(x)
    fn(_ptr(xs), _ptr(np.ascontiguousarray(u)), _ptr(k), 1e-3, 50, _ptr(out), _ptr(trig), _ptr(rate0))
    if prefix == "":
        ref = model.rk4_step(x, u, h=1e-3, n_steps=50, use_c=False)
        ref_rate = model.generated_module().rhs(x, u, p)
    else:
        ref = model.motor_rk4_step(x, u, None, None, 1e-3, 50, use_c=False)
        ref_rate = model.generated_module().motor_rhs(x, u, p, mv)
    assert _rel(out, ref) < 1e-12
    assert np.abs(trig - _trig(out)).max() < 2e-15
    assert _rel(rate0, ref_rate) < 1e-12


@pytest.mark.parametrize("rate", [0.5, 30.0])
def test_carried_sines_stay_within_1e_14_of_libm_between_refreshes(lib, rate):
    """The sines a caller carries through TWDDR_TRIG_REFRESH one-step calls of twddr_rk4_step_k
    (as twddr_loop and engine.py's Python loop do between refreshes) stay within 1e-14 of libm's
    of each new state (the bound derive/emit/spec.py states), at a slow and a fast turn (the
    stage angle steps below and above the Taylor branch's 2^-8 rad)."""
    refresh = model.generated_module().TRIG_REFRESH
    x = np.ascontiguousarray([0.0, 0.0, 0.2, 0.1, 0.3, rate, -rate])
    u = np.ascontiguousarray([0.02, -0.02, 0.0, 0.0])
    k = _constants(lib, "", DEFAULT.as_array())
    trig = np.ascontiguousarray(_trig(x))
    fn = lib.twddr_rk4_step_k
    fn.argtypes = [DP, DP, DP, ctypes.c_double, ctypes.c_int, DP, DP, DP]
    fn.restype = None
    worst = 0.0
    for _ in range(refresh):
        fn(_ptr(x), _ptr(u), _ptr(k), 1e-3, 1, _ptr(x), _ptr(trig), None)
        worst = max(worst, float(np.abs(trig - _trig(x)).max()))
    assert worst < 1e-14, worst


def test_turn_gives_sin_and_cos_of_the_turned_angle_to_rounding(lib):
    """twddr_turn (the RK4 stages' sines): sin and cos of angle + delta within 6e-16 (under 3 ulp
    of 1) of libm's, for 20000 random angles and deltas on both sides of the Taylor branch's
    2^-8 rad. A wrong series coefficient shows here (at 1e-15) before it shows in a trajectory."""
    import math
    rng = np.random.default_rng(5)
    lib.twddr_turn.argtypes = [ctypes.c_double, ctypes.c_double, ctypes.c_double, DP, DP]
    lib.twddr_turn.restype = None
    so, co = ctypes.c_double(), ctypes.c_double()
    worst = 0.0
    for a, dlt in zip(rng.uniform(-4, 4, 20000), rng.uniform(-1, 1, 20000) * rng.choice([2.0**-8, 0.05], 20000)):
        lib.twddr_turn(math.sin(a), math.cos(a), dlt, ctypes.byref(so), ctypes.byref(co))
        worst = max(worst, abs(so.value - math.sin(a + dlt)), abs(co.value - math.cos(a + dlt)))
    assert worst < 6e-16, worst

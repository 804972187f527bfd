"""The motor-driven model (derive/motor.py, docs/conventions.md "Motors"): physics and cross-checks.

Every test uses the motor law as the conventions state it, written here once
(:func:`motor_law_torque`), and checks the generated model against the torque model, energy,
steady states and its own C and linearization.
"""

import ctypes
import subprocess
import sys
from importlib import resources

import numpy as np
import pytest

import twddr_gen.model as model
from twddr_gen.params import (DEFAULT, EXAMPLE_ROBOT, MOTOR_NAMES, Motor, ParamsError, example_motor,
                              load_params, load_robot)

RNG_SEED = 11
MOTOR = example_motor()


def motor_law_torque(state, volts, params, motor):
    """``n_g K_t (V - K_b n_g (gamma' - alpha')) / R_a`` per wheel (docs/conventions.md), the wheel
    rates from the model's inverse kinematics."""
    rates = model.wheel_rates(state[..., 4], state[..., 5], params)
    rel = rates - state[..., 6:7]
    i = (volts - motor.K_b * motor.n_g * rel) / motor.R_a
    return motor.n_g * motor.K_t * i


def random_states(n, rng):
    lo = np.array([-5, -5, -np.pi, -1.2, -2, -3, -4])
    return rng.uniform(lo, -lo, size=(n, 7))


def random_inputs(n, rng, v_max=24.0):
    return rng.uniform([-v_max, -v_max, -20, -5], [v_max, v_max, 20, 5], size=(n, 4))


def test_without_rotor_inertia_the_motor_model_is_the_torque_model_driven_by_the_motor_law():
    """J_m = 0: at 1000 random states and voltages the motor model's derivative, ground forces and
    wheel loads equal the torque model's driven by the motor-law torque (rtol 1e-10: the two are
    different arrangements of the same expressions in floating point)."""
    rng = np.random.default_rng(RNG_SEED)
    motor = Motor(**{**MOTOR.as_dict(), "J_m": 0.0})
    x, u = random_states(1000, rng), random_inputs(1000, rng)
    tau = motor_law_torque(x, u[:, :2], DEFAULT, motor)
    u_torque = np.column_stack([tau, u[:, 2:]])
    for motor_fn, torque_fn in ((model.motor_rhs, model.rhs),
                                (model.motor_constraint_forces, model.constraint_forces),
                                (model.motor_wheel_loads, model.wheel_loads)):
        np.testing.assert_allclose(motor_fn(x, u, DEFAULT, motor), torque_fn(x, u_torque, DEFAULT),
                                   rtol=1e-10, atol=1e-9)
    np.testing.assert_allclose(model.motor_outputs(x, u, DEFAULT, motor)[:, 2:], tau, rtol=1e-12, atol=1e-12)


def test_rotor_inertia_changes_the_model():
    """The check above can fail: with the example's J_m the two models differ (by more than 1 %)."""
    rng = np.random.default_rng(RNG_SEED)
    x, u = random_states(50, rng), random_inputs(50, rng)
    tau = motor_law_torque(x, u[:, :2], DEFAULT, MOTOR)
    a_motor = model.motor_rhs(x, u, DEFAULT, MOTOR)[:, 4:]
    a_torque = model.rhs(x, np.column_stack([tau, u[:, 2:]]), DEFAULT)[:, 4:]
    assert np.max(np.abs(a_motor - a_torque)) > 0.01 * np.max(np.abs(a_torque))


def test_energy_balance_of_an_ideal_motor():
    """K_t = K_b (SI): electrical power in = d/dt (T + V + T_m) + R_a i^2 + c (gamma' - alpha')^2,
    per wheel summed, at 200 random states (F_d = tau_d = 0). d/dt of the energy along the
    model's own derivative by central differences (h = 1e-6 s): relative tolerance 1e-6."""
    rng = np.random.default_rng(RNG_SEED + 1)
    motor = Motor(**{**MOTOR.as_dict(), "K_b": MOTOR.K_t})
    params = DEFAULT.replace(c=0.3)
    x = random_states(200, rng)
    u = random_inputs(200, rng)
    u[:, 2:] = 0.0
    xdot = model.motor_rhs(x, u, params, motor)
    h = 1e-6
    dE = (model.motor_energy(x + h * xdot, params, motor) - model.motor_energy(x - h * xdot, params, motor)) / (2 * h)
    i = model.motor_outputs(x, u, params, motor)[:, :2]
    rel = model.wheel_rates(x[:, 4], x[:, 5], params) - x[:, 6:7]
    p_in = np.sum(u[:, :2] * i, axis=1)
    losses = np.sum(motor.R_a * i ** 2 + params.c * rel ** 2, axis=1)
    scale = np.abs(p_in) + np.abs(losses) + np.abs(dE)
    assert np.all(np.abs(p_in - dE - losses) <= 1e-6 * scale)


def test_energy_balance_fails_when_back_emf_and_torque_constants_differ():
    """The balance above is a real check: with K_b = 2 K_t it misses by more than 1 % somewhere."""
    rng = np.random.default_rng(RNG_SEED + 1)
    motor = Motor(**{**MOTOR.as_dict(), "K_b": 2 * MOTOR.K_t})
    x, u = random_states(50, rng), random_inputs(50, rng)
    u[:, 2:] = 0.0
    xdot = model.motor_rhs(x, u, DEFAULT, motor)
    h = 1e-6
    dE = (model.motor_energy(x + h * xdot, None, motor) - model.motor_energy(x - h * xdot, None, motor)) / (2 * h)
    i = model.motor_outputs(x, u, None, motor)[:, :2]
    rel = model.wheel_rates(x[:, 4], x[:, 5]) - x[:, 6:7]
    miss = np.sum(u[:, :2] * i, axis=1) - dE - np.sum(motor.R_a * i ** 2 + DEFAULT.c * rel ** 2, axis=1)
    assert np.max(np.abs(miss)) > 0.01 * np.max(np.abs(dE))


@pytest.mark.parametrize("volts", [3.0, -12.0, 24.0])
def test_stall_torque_at_rest(volts):
    """At rest (every speed zero) each wheel gets its stall torque n_g K_t V / R_a: the current is
    V / R_a, and with J_m = 0 the accelerations are the torque model's at that torque (rtol 1e-12)."""
    stall = MOTOR.n_g * MOTOR.K_t * volts / MOTOR.R_a
    rest = np.array([0.3, -0.2, 0.5, 0.1, 0.0, 0.0, 0.0])
    out = model.motor_outputs(rest, [volts, volts, 0, 0], DEFAULT, MOTOR)
    np.testing.assert_allclose(out, [volts / MOTOR.R_a] * 2 + [stall] * 2, rtol=1e-12)
    rigid = Motor(**{**MOTOR.as_dict(), "J_m": 0.0})
    np.testing.assert_allclose(model.motor_accelerations(rest, [volts, volts, 0, 0], DEFAULT, rigid),
                               model.accelerations(rest, [stall, stall, 0, 0], DEFAULT), rtol=1e-12, atol=1e-12)


def _steady(state, volts, params, motor, t_end, h=1e-3):
    x = np.array(state, dtype=float)
    u = np.array([*volts, 0.0, 0.0])
    x_prev = x
    for _ in range(int(round(t_end / 0.1))):
        x_prev = x
        x = model.motor_rk4_step(x, u, params, motor, h=h, n_steps=100)
    return x, x_prev


def test_no_load_wheel_speed_spinning_in_place():
    """Opposite voltages spin the robot in place (alpha = 0 is kept exactly); at steady state each
    wheel turns relative to the body at n_g K_t V / (R_a c + n_g^2 K_t K_b) (rtol 1e-6 after 20 s,
    the yaw rate changing by less than 1e-9 rad/s in the last 0.1 s).

    Spinning in place is the robot's no-load test: driving straight has no steady state here,
    since a body that is not upright falls (or, with g = 0 or hanging, keeps swinging)."""
    V = 6.0
    mo, params = MOTOR, DEFAULT.replace(c=0.05)
    expected = mo.n_g * mo.K_t * V / (mo.R_a * params.c + mo.n_g ** 2 * mo.K_t * mo.K_b)
    x, x_prev = _steady(np.zeros(7), (-V, V), params, mo, t_end=20.0)
    rates = model.wheel_rates(x[4], x[5], params) - x[6]
    np.testing.assert_allclose(rates, [-expected, expected], rtol=1e-6)
    assert abs(x[5] - x_prev[5]) < 1e-9 and abs(x[3]) < 1e-12


def _c(lib_fn, *arrays, n_out):
    out = np.zeros(n_out)
    ptrs = [np.ascontiguousarray(a, dtype=float) for a in arrays]
    dp = ctypes.POINTER(ctypes.c_double)
    lib_fn(*[a.ctypes.data_as(dp) for a in ptrs], out.ctypes.data_as(dp))
    return out


def test_numpy_equals_c():
    """The generated C and NumPy motor functions agree to rtol 1e-12 (atol 1e-12) at 200 random states."""
    lib = model.c_library()
    if lib is None:
        pytest.skip("the compiled C model is not built")
    rng = np.random.default_rng(RNG_SEED + 2)
    p, mv = DEFAULT.as_array(), MOTOR.as_array()
    gm = model.generated_module()
    for x, u in zip(random_states(200, rng), random_inputs(200, rng)):
        for name, n in (("motor_rhs", 7), ("motor_accelerations", 3), ("motor_constraint_forces", 3),
                        ("motor_wheel_loads", 2), ("motor_outputs", 4)):
            np.testing.assert_allclose(_c(getattr(lib, f"twddr_{name}"), x, u, p, mv, n_out=n),
                                       getattr(gm, name)(x, u, p, mv), rtol=1e-12, atol=1e-12)
    x0, u0 = np.array([0, 0, 0, 0.1, 0.2, 0.3, -0.1]), np.array([2.0, 1.0, 0, 0])
    np.testing.assert_allclose(model.motor_rk4_step(x0, u0, None, None, 1e-3, 50, use_c=True),
                               model.motor_rk4_step(x0, u0, None, None, 1e-3, 50, use_c=False), rtol=1e-12, atol=1e-12)


def test_linearization_is_the_jacobian_of_the_motor_rhs():
    """A, B about upright rest equal central-difference Jacobians of motor_rhs (h = 1e-6;
    atol 1e-6 times the largest entry: the differences' truncation and round-off)."""
    A, B = model.motor_linear_matrices(DEFAULT, MOTOR)
    h = 1e-6
    z, u = np.zeros(7), np.zeros(4)
    A_fd = np.column_stack([(model.motor_rhs(z + e, u, None, MOTOR) - model.motor_rhs(z - e, u, None, MOTOR)) / (2 * h)
                            for e in np.eye(7) * h])
    B_fd = np.column_stack([(model.motor_rhs(z, u + e, None, MOTOR) - model.motor_rhs(z, u - e, None, MOTOR)) / (2 * h)
                            for e in np.eye(4) * h])
    np.testing.assert_allclose(A, A_fd, rtol=0, atol=1e-6 * np.abs(A).max())
    np.testing.assert_allclose(B, B_fd, rtol=0, atol=1e-6 * np.abs(B).max())
    poles = np.linalg.eigvals(A)
    assert np.sum(poles.real > 1e-9) == 1, "the motor-driven robot should have exactly one unstable pole"


def test_motor_system_labels_outputs_and_linear_system():
    """The public functions: labels as docs/conventions.md fixes them; currents and wheel torques logged
    as outputs; the linear system's outputs equal the nonlinear ones to first order (exactly: the
    outputs are linear in state and voltages; rtol 1e-12)."""
    sys_ = model.motor_system()
    assert list(sys_.state_labels) == list(model.STATES)
    assert list(sys_.input_labels) == ["V_L", "V_R", "F_d", "tau_d"]
    assert list(sys_.output_labels) == list(model.STATES) + ["i_L", "i_R", "tau_L", "tau_R"]
    x, u = np.array([0, 0, 0.2, 0.05, 0.4, 0.1, -0.2]), np.array([3.0, -1.0, 0.5, 0.1])
    np.testing.assert_allclose(sys_.dynamics(0, x, u), model.motor_rhs(x, u), rtol=1e-12)
    y = sys_.output(0, x, u)
    lin = model.motor_linear_system({"m": 2.575}, {n: getattr(MOTOR, n) for n in MOTOR_NAMES})
    np.testing.assert_allclose(lin.C[7:] @ x + lin.D[7:] @ u, y[7:], rtol=1e-12, atol=1e-12)
    assert list(lin.input_labels) == ["V_L", "V_R", "F_d", "tau_d"]


@pytest.mark.parametrize("change, pattern", [
    ({"K_t": 0.0}, r"motor\.K_t = 0 N m/A must be positive"),
    ({"R_a": -1.0}, r"motor\.R_a = -1 ohm must be positive"),
    ({"V_max": float("inf")}, r"motor\.V_max = inf is not finite"),
    ({"n_g": 0.5}, r"motor\.n_g = 0\.5 - must be >= 1"),
    ({"J_m": -1e-6}, r"motor\.J_m = -1e-06 kg m\^2 must be >= 0"),
    ({"K_b": "big"}, r"motor\.K_b = 'big' is not a number"),
])
def test_bad_motor_gives_one_line_messages(change, pattern):
    with pytest.raises(ParamsError, match=pattern) as info:
        model.motor_vector({**MOTOR.as_dict(), **change})
    assert "\n" not in str(info.value)


def _robot_file(tmp_path, motor_lines):
    f = tmp_path / "robot.toml"
    f.write_text("m = 3.0\n[motor]\n" + motor_lines)
    return f


def test_robot_file_with_motor_table(tmp_path):
    """load_params accepts a [motor] table; load_robot returns it; the table needs all six keys."""
    lines = "".join(f"{n} = {getattr(MOTOR, n)!r}\n" for n in MOTOR_NAMES)
    f = _robot_file(tmp_path, lines)
    assert load_params(f)[0].m == 3.0
    params, motor, _ = load_robot(f)
    assert motor == MOTOR and params.m == 3.0
    with pytest.raises(ParamsError, match=r"robot\.toml: motor\.J_m is missing; add `J_m = \.\.\.`"):
        load_params(_robot_file(tmp_path, lines.replace(f"J_m = {MOTOR.J_m!r}\n", "")))
    with pytest.raises(ParamsError, match=r"motor\.tau is not a motor key; valid keys are K_t"):
        load_robot(_robot_file(tmp_path, lines + "tau = 1.0\n"))
    (tmp_path / "plain.toml").write_text("m = 3.0\n")
    assert load_robot(tmp_path / "plain.toml")[1] is None


def test_params_cli_checks_the_motor_table(tmp_path):
    lines = "".join(f"{n} = {getattr(MOTOR, n)!r}\n" for n in MOTOR_NAMES)
    ok = subprocess.run([sys.executable, "-m", "twddr_gen.params", str(_robot_file(tmp_path, lines))],
                        capture_output=True, text=True)
    assert ok.returncode == 0 and "[motor]" in ok.stdout and "K_t" in ok.stdout
    bad = _robot_file(tmp_path, lines.replace("n_g = ", "n_g = 0.1 #"))
    res = subprocess.run([sys.executable, "-m", "twddr_gen.params", str(bad)], capture_output=True, text=True)
    assert res.returncode == 2 and res.stderr.count("\n") == 1 and "Traceback" not in res.stderr
    assert "motor.n_g = 0.1" in res.stderr


def test_example_robot_is_shipped_and_cites_its_datasheet():
    """The example robot file is package data; it names the motor and the numbers it took."""
    text = resources.files("twddr_gen").joinpath(EXAMPLE_ROBOT).read_text()
    assert "FAULHABER" in text and "3564 K 024 B" in text and "datasheet" in text
    assert model.motor_vector(None).tolist() == MOTOR.as_array().tolist()
    # the datasheet's k_E in mV/rpm is the file's K_b in V s/rad
    assert MOTOR.K_b == pytest.approx(2.107e-3 * 60 / (2 * np.pi), rel=1e-4)


def test_driven_plant_is_the_motor_plant_seen_through_the_inverted_law():
    """driven_linear_matrices: with V = R_a tau / (n_g K_t) + K_b n_g (gamma' - alpha') substituted
    into the motor linearization (the inversion by finite differences of motor_rhs here, h = 1e-6),
    the torque-input plant results (atol 1e-6 of the largest entry); with J_m = 0 it is the torque
    model's linear_matrices with the same c (rtol 1e-10)."""
    A, B = model.driven_linear_matrices(DEFAULT, MOTOR)
    h = 1e-6

    def f(z, tau):
        rel = model.wheel_rates(z[4], z[5], DEFAULT) - z[6]
        volts = MOTOR.R_a * np.asarray(tau[:2]) / (MOTOR.n_g * MOTOR.K_t) + MOTOR.K_b * MOTOR.n_g * rel
        return model.motor_rhs(z, np.concatenate([volts, tau[2:]]), DEFAULT, MOTOR)

    z0, u0 = np.zeros(7), np.zeros(4)
    A_fd = np.column_stack([(f(z0 + e, u0) - f(z0 - e, u0)) / (2 * h) for e in np.eye(7) * h])
    B_fd = np.column_stack([(f(z0, u0 + e) - f(z0, u0 - e)) / (2 * h) for e in np.eye(4) * h])
    np.testing.assert_allclose(A, A_fd, rtol=0, atol=1e-6 * np.abs(A).max())
    np.testing.assert_allclose(B, B_fd, rtol=0, atol=1e-6 * np.abs(B).max())
    rigid = Motor(**{**MOTOR.as_dict(), "J_m": 0.0})
    for got, want in zip(model.driven_linear_matrices(DEFAULT, rigid), model.linear_matrices(DEFAULT)):
        np.testing.assert_allclose(got, want, rtol=1e-10, atol=1e-12)

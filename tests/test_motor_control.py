"""Control through the motors: the inverted motor law, the voltage limit in the cascade, the engine."""

import json
import math
import subprocess
import sys
from importlib import resources

import numpy as np
import pytest

import twddr_gen.model as model
from twddr_gen.config.gains import TABLE1
from twddr_gen.config.profiles import load_profile
from twddr_gen.controllers.cascade import ActuatorLimits, Cascade
from twddr_gen.controllers.motor_driver import MotorDriver
from twddr_gen.params import DEFAULT, EXAMPLE_ROBOT, Motor, example_motor
from twddr_gen.closedloop.disturbances import ImpulseTrain
from twddr_gen.closedloop.engine import RunSpec, simulate

MOTOR = example_motor()


def driver_of(motor):
    return MotorDriver(motor.K_t, motor.K_b, motor.R_a, motor.n_g, motor.V_max)


def law(motor, volts, w):
    """The motor law of docs/conventions.md: wheel torque n_g K_t (V - K_b n_g w) / R_a."""
    return motor.n_g * motor.K_t * (volts - motor.K_b * motor.n_g * w) / motor.R_a


def test_voltage_inverts_the_motor_law_and_the_bounds_are_the_supply():
    """Within the bounds the voltage reproduces the torque (rtol 1e-12); the bounds are the law at
    -V_max and +V_max; outside them the voltage is clipped to the supply."""
    rng = np.random.default_rng(3)
    drv = driver_of(MOTOR)
    for w in rng.uniform(-40, 40, 200):
        lo, hi, lo2, hi2 = drv.torque_bounds(w, -w)
        assert lo == pytest.approx(law(MOTOR, -MOTOR.V_max, w), rel=1e-12)
        assert hi == pytest.approx(law(MOTOR, MOTOR.V_max, w), rel=1e-12, abs=1e-12)
        assert hi2 == pytest.approx(law(MOTOR, MOTOR.V_max, -w), rel=1e-12, abs=1e-12)
        tau = rng.uniform(lo, hi)
        assert law(MOTOR, drv.voltage(tau, w), w) == pytest.approx(tau, rel=1e-12, abs=1e-12)
        assert drv.voltage(hi + 1.0, w) == MOTOR.V_max and drv.voltage(lo - 1.0, w) == -MOTOR.V_max
    assert drv.stall_torque() == pytest.approx(MOTOR.n_g * MOTOR.K_t * MOTOR.V_max / MOTOR.R_a, rel=1e-15)
    assert drv.torque_bounds(drv.no_load_rate(), 0.0)[1] == pytest.approx(0.0, abs=1e-12)


def _cascade(limit=None):
    return Cascade(TABLE1, ActuatorLimits(torque_limit_Nm=limit))


def test_symmetric_bounds_are_the_torque_limit():
    """Bounds of +-lim on both wheels give exactly what the cascade's torque limit gives, sample by
    sample over 2000 random measurements (outputs, applied u and phi, saturation flag; the PIDs'
    anti-windup the same, so the two stay equal to the last bit)."""
    rng = np.random.default_rng(4)
    lim = 5.0
    a, b = _cascade(lim), _cascade(None)
    for _ in range(2000):
        meas = rng.normal(0, [0.2, 1.0, 1.0])
        ref = rng.normal(0, [0.5, 0.5])
        ta = a.update(ref[0], ref[1], *meas)
        tb = b.update(ref[0], ref[1], *meas, wheel_bounds=(-lim, lim, -lim, lim))
        assert ta == tb and (a.u, a.phi, a.saturated) == (b.u, b.phi, b.saturated)


def test_asymmetric_bounds_balance_first():
    """Each applied wheel torque stays in its interval; u is clipped only to what both wheels give
    together and, where that u leaves room, phi is applied whole (tolerance 1e-12 N m)."""
    rng = np.random.default_rng(5)
    c = _cascade(None)
    for _ in range(2000):
        lo_l, lo_r = rng.uniform(-8, 2, 2)
        hi_l, hi_r = lo_l + rng.uniform(0.5, 10), lo_r + rng.uniform(0.5, 10)
        meas = rng.normal(0, [0.2, 1.0, 1.0])
        tl, tr = c.update(0.0, rng.normal(0, 2), *meas, wheel_bounds=(lo_l, hi_l, lo_r, hi_r))
        assert lo_l - 1e-12 <= tl <= hi_l + 1e-12 and lo_r - 1e-12 <= tr <= hi_r + 1e-12
        assert lo_l + lo_r - 1e-12 <= c.u <= hi_l + hi_r + 1e-12
        assert tl + tr == pytest.approx(c.u, abs=1e-12) and tr - tl == pytest.approx(c.phi, abs=1e-12)


def _run(motor, use_c=None, duration=3.0, limits=None):
    settings = load_profile("recommended").settings
    cascade = Cascade(settings.gains, limits or settings.actuator, settings.sample_time_s,
                      velocity_loop=False, yaw_rate_loop=False)
    force = ImpulseTrain(period_s=10.0, width_s=0.05, first_pulse_s=0.5, amplitudes=(8.0,))
    return simulate(RunSpec(cascade, duration, DEFAULT, force=force, motor=motor, use_c=use_c, x0=[0, 0, 0, 0.05, 0, 0, 0]))


def test_motor_driven_run_c_and_python_agree_and_respect_the_supply():
    """A motor-driven run from a 0.05 rad lean: the C and Python paths agree to 1e-9; every voltage
    is within V_max; the logged torques are n_g K_t i at the sample instants (rtol 1e-9)."""
    if model.c_library() is None:
        pytest.skip("the compiled C model is not built")
    tc, tp = _run(MOTOR, use_c=True), _run(MOTOR, use_c=False)
    assert tc.path == "c-loop" and tp.path == "python"
    np.testing.assert_allclose(tc.states, tp.states, rtol=0, atol=1e-9)
    volts = tc.extras["voltages"]
    assert np.all(np.abs(volts) <= MOTOR.V_max) and not tc.fell
    wheel = MOTOR.n_g * MOTOR.K_t * tc.extras["currents"]
    np.testing.assert_allclose(tc.inputs[:, :2], wheel, rtol=1e-9, atol=1e-9)


def test_a_weak_supply_saturates_and_the_run_says_so():
    """With a 2 V supply the recovery from 0.05 rad needs more than the supply: voltages reach
    V_max exactly and the samples are flagged saturated."""
    weak = Motor(**{**MOTOR.as_dict(), "V_max": 2.0})
    tr = _run(weak, duration=1.0)
    assert math.isclose(np.abs(tr.extras["voltages"]).max(), 2.0, rel_tol=0, abs_tol=1e-12)
    assert tr.saturated.any()


def test_rigid_rotor_unlimited_supply_tracks_the_torque_driven_loop():
    """J_m = 0 and a supply that never limits: the motor-driven loop is the torque-driven loop
    except that a voltage, not a torque, is held over each 1 ms interval (the back-EMF moves the
    torque within it): the lean stays within 2e-3 rad of the torque-driven run's for 3 s."""
    rigid = Motor(**{**MOTOR.as_dict(), "J_m": 0.0, "V_max": 1e6})
    params = DEFAULT.replace(c=1.0)
    settings = load_profile("recommended").settings
    runs = []
    for motor in (rigid, None):
        cascade = Cascade(settings.gains, ActuatorLimits(), settings.sample_time_s, velocity_loop=False,
                          yaw_rate_loop=False)
        runs.append(simulate(RunSpec(cascade, 3.0, params, motor=motor, x0=[0, 0, 0, 0.05, 0, 0, 0])))
    diff = np.abs(runs[0]["alpha"] - runs[1]["alpha"]).max()
    assert diff < 2e-3 and not runs[0].fell


def test_simulate_cli_drives_a_robot_file_with_a_motor_table(tmp_path):
    """`python -m twddr_gen.simulate --params` with the example robot runs the motor-driven model:
    metrics.json carries the voltages and currents and the header names the motors."""
    robot = resources.files("twddr_gen").joinpath(EXAMPLE_ROBOT)
    out = tmp_path / "out"
    res = subprocess.run([sys.executable, "-m", "twddr_gen.simulate", "7.1", "--profile", "recommended",
                          "--params", str(robot), "--duration", "3", "--out", str(out), "--quiet"],
                         capture_output=True, text=True)
    assert res.returncode == 0, res.stderr
    entry = json.loads((out / "metrics.json").read_text())["7.1"]
    assert 0 < entry["metrics"]["max_voltage_V"] <= MOTOR.V_max and entry["metrics"]["max_current_A"] > 0
    assert "DC motors" in (out / "metrics.md").read_text()

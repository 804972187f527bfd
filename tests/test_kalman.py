"""The steady-state Kalman filter (twddr_gen.linear.estimation, run by sim.sensors.SensedLoop):
its gain against python-control's, its discrete model against an independent discretization,
its measurement model against the derived nonlinear sensors, and the loops closed on it."""

from __future__ import annotations

import dataclasses

import control as ct
import numpy as np
import pytest
import scipy.signal

import twddr_gen.model as model
from twddr_gen.config.profiles import load_profile, profile_robot
from twddr_gen.config.sensors import MPU6050, EncoderSettings, EstimatorSettings, SensorSettings
from twddr_gen.linear.estimation import KALMAN_STATES, imu_linearization, kalman_design, kalman_for
from twddr_gen.params import DEFAULT, example_motor, load_robot
from twddr_gen.closedloop.metrics import compute_metrics
from twddr_gen.closedloop.scenarios import build_scenario, run_scenario

S = load_profile("recommended").settings
KALMAN = EstimatorSettings("kalman")
ROWS = [model.STATES.index(s) for s in KALMAN_STATES[:4]]
PERFECT = SensorSettings(
    dataclasses.replace(MPU6050, gyro_noise_density=0.0, gyro_bias_random_walk=0.0, gyro_turn_on_bias=0.0,
                        gyro_lsb=0.0, accel_noise_density=0.0, accel_turn_on_bias=0.0, accel_lsb=0.0),
    EncoderSettings(counts_per_turn=2 ** 40))


def _design(motor=None, params=DEFAULT):
    return kalman_design(S.sensors, KALMAN, S.sample_time_s, params, motor)


def test_the_gain_is_the_filter_form_of_python_controls_dlqe():
    """dlqe on the design's own A, G, C, Q, R gives the predictor gain A L (1e-12 relative)
    and the a-priori covariance P; L = P C^T (C P C^T + R)^-1; the filter's poles, the
    eigenvalues of A - A L C, are inside the unit circle."""
    d = _design()
    A, C, L = (np.array(m) for m in (d.gain.A, d.gain.C, d.gain.L))
    Lp, P, E = ct.dlqe(A, d.G, C, d.Q, d.R)
    np.testing.assert_allclose(A @ L, Lp, rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(L, P @ C.T @ np.linalg.inv(C @ P @ C.T + d.R), rtol=1e-9, atol=1e-14)
    assert np.all(np.abs(np.linalg.eigvals(A - A @ L @ C)) < 1.0)
    assert np.all(np.abs(d.poles) < 1.0)


@pytest.mark.parametrize("robot", ["table1", "motor"])
def test_the_discrete_model_is_the_zero_order_hold_of_the_linear_model(robot):
    """A, B of the filter's plant block equal scipy's zero-order-hold discretization of the
    balance rows of linear_system() (or motor_linear_system() for the motor robot), 1e-10;
    the bias is a random walk (a 1 on the diagonal, no input)."""
    motor = None if robot == "table1" else example_motor()
    d = _design(motor)
    sys = model.linear_system() if motor is None else model.motor_linear_system(None, motor)
    Ac, Bc = np.asarray(sys.A)[np.ix_(ROWS, ROWS)], np.asarray(sys.B)[ROWS, :2]
    Ad, Bd, *_ = scipy.signal.cont2discrete((Ac, Bc, np.eye(4), np.zeros((4, 2))), S.sample_time_s, method="zoh")
    A, B = np.array(d.gain.A), np.array(d.gain.B)
    np.testing.assert_allclose(A[:4, :4], Ad, rtol=1e-10, atol=1e-12)
    np.testing.assert_allclose(B[:4], Bd, rtol=1e-10, atol=1e-14)
    assert A[4, 4] == 1.0 and not A[4, :4].any() and not A[:4, 4].any() and not B[4].any()
    assert d.gain.inputs == (("tau_L", "tau_R") if motor is None else ("V_L", "V_R"))


def test_the_measurement_model_is_the_derived_sensors_linearized():
    """At a small state and input (1e-4 scale) the filter's C x + D u equals the derived
    nonlinear readings: the gyro's pitch rate, the accelerometer's forward specific force
    (model.imu_readings with x' from the generated right-hand side) and the encoders' wheel
    rates relative to the body (model.wheel_rates - alpha'), to 1e-6 of each reading's size
    (second order in the perturbation)."""
    d = _design()
    C, D = np.array(d.gain.C), np.array(d.gain.D)
    rng = np.random.default_rng(3)
    for _ in range(5):
        x7 = np.zeros(7)
        x7[3:] = rng.normal(0, 1e-4, 4)
        u = np.concatenate([rng.normal(0, 1e-4, 2), [0.0, 0.0]])
        xd = model.rhs(x7, u)
        imu = model.imu_readings(x7, xd, None, S.sensors.imu.height_m)
        rates = model.wheel_rates(x7[4], x7[5]) - x7[6]
        truth = np.array([imu[1], imu[3], rates[0], rates[1]])
        lin = C @ np.concatenate([x7[ROWS], [0.0]]) + D @ u[:2]
        scale = np.abs(truth).max()
        assert np.abs(lin - truth).max() < 1e-6 * max(scale, 1.0) + 1e-10, (lin, truth)
    jx, jxd = imu_linearization(None, 0.1)
    assert jx[3, 3] == pytest.approx(-DEFAULT.g, rel=1e-9)  # -g sin(alpha) at rest
    assert jxd[3, 4] == pytest.approx(1.0, rel=1e-9)  # v' along x_B


def _run(rid, settings, params=None, motor=None):
    sc = build_scenario(rid, settings)
    tr = run_scenario(sc, settings, params, motor=motor, kalman=kalman_for(settings, params, motor))
    return tr, compute_metrics(sc, tr, settings)["metrics"]


def test_perfect_sensors_leave_a_small_error_and_the_same_run():
    """The filter designed for the MPU-6050 run on noiseless, unbiased, unquantized sensors,
    7.3a of recommended: pitch error <= 2e-3 rad RMS (measured 1.3e-3), speed <= 1e-4 m/s RMS (measured 2.8e-5; the filter's own
    error: its linear model, the disturbances it cannot see); the run holds its target as
    the exact-state run does."""
    exact, me = _run("7.3a", S)
    s = S.replace(estimator=KALMAN, sensors=PERFECT)
    sc = build_scenario("7.3a", s)
    est = run_scenario(sc, s, kalman=kalman_for(S.replace(estimator=KALMAN)))
    m = compute_metrics(sc, est, s)["metrics"]
    assert not est.fell
    assert m["pitch_estimate_rms_error_rad"] < 2e-3, m["pitch_estimate_rms_error_rad"]
    assert m["speed_estimate_rms_error_m_s"] < 1e-4, m["speed_estimate_rms_error_m_s"]
    assert m["target_held"] and me["target_held"]


def test_the_mpu6050_run_on_the_kalman_estimate_meets_the_target_and_beats_the_complementary_filter():
    """7.1 (recommended, MPU-6050 noise, 32768-count encoders): upright, pitch estimate
    <= 0.02 rad RMS and below the complementary filter's on the same seed; the pitch-rate
    estimate logged."""
    tr, m = _run("7.1", S.replace(estimator=KALMAN))
    _, mc = _run("7.1", S.replace(estimator=EstimatorSettings("complementary")))
    assert not tr.fell
    assert m["pitch_estimate_rms_error_rad"] <= 0.02
    assert m["pitch_estimate_rms_error_rad"] < mc["pitch_estimate_rms_error_rad"]
    rate_err = tr.extras["alpha_dot_hat"] - tr.states[:-1, model.STATES.index("alpha_dot")]
    assert np.sqrt(np.mean(rate_err ** 2)) < 0.05


def test_the_motor_robot_on_the_kalman_estimate():
    """The realistic profile's motor robot with the Kalman filter (voltages as its inputs),
    7.1 shortened to 4 s: upright, pitch estimate <= 0.02 rad RMS."""
    prof = load_profile("realistic")
    params, motor, _ = load_robot(profile_robot(prof))
    s = prof.settings.replace(estimator=KALMAN, run_lengths=prof.settings.run_lengths.uniform(4.0))
    tr, m = _run("7.1", s, params, motor)
    assert not tr.fell and m["pitch_estimate_rms_error_rad"] <= 0.02


def test_a_kalman_estimator_without_its_design_or_noise_is_refused_in_one_line():
    s = S.replace(estimator=KALMAN)
    with pytest.raises(ValueError, match="kalman_for") as err:
        run_scenario(build_scenario("7.1", s), s)
    assert "\n" not in str(err.value)
    assert kalman_for(S) is None  # exact states: no filter
    with pytest.raises(ValueError, match="gyro_y .* has no noise") as err:
        kalman_for(s.replace(sensors=PERFECT))
    assert "\n" not in str(err.value)

"""The sampled loop at the plant input (twddr_gen.linear.input_loop): against the tuner's own
sampled loops, the delay's exact phase, the separation principle with the Kalman filter, and the
command noise against the nonlinear loop on noisy sensors."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from twddr_gen.config.profiles import load_profile, profile_robot
from twddr_gen.config.sensors import EstimatorSettings, SensorSettings
from twddr_gen.linear.estimation import kalman_design, kalman_for
from twddr_gen.linear.input_loop import InputLoopSetup, analyse_input_loop, input_loop
from twddr_gen.linear.loops import velocity_loop, yaw_rate_loop
from twddr_gen.linear.lqr import analyse_controller, lqr_controller, plant_model
from twddr_gen.linear.sampled import sampled_closed_loop, sampled_setup
from twddr_gen.params import DEFAULT, load_robot
from twddr_gen.closedloop.scenarios import build_scenario, run_scenario

REC = load_profile("recommended").settings
REAL = load_profile("realistic")
REAL_PARAMS, REAL_MOTOR, _ = load_robot(profile_robot(REAL))


def _nonzero_eigs(A):
    z = np.linalg.eigvals(np.asarray(A, dtype=float))
    return np.sort_complex(z[np.abs(z) > 1e-9])


@pytest.mark.parametrize("robot,delay", [("table1", 0), ("motor", 0), ("table1", 2), ("motor", 1)])
def test_exact_states_close_the_tuners_sampled_loops(robot, delay):
    """Exact states: the closed loop's nonzero eigenvalues are those of the tuner's sampled
    velocity cascade and sampled yaw loop together (linear.sampled, tested against stepping the
    runtime PIDs; with the same computation delay, its shift register), 1e-8. For the motor
    robot broken at the driver's torques (the driven plant the tuner designs on)."""
    s, params, motor = (REC, DEFAULT, None) if robot == "table1" else (REAL.settings, REAL_PARAMS, REAL_MOTOR)
    closed = input_loop(InputLoopSetup(s.gains, s.sample_time_s, params, motor, delay, "none",
                                       at_torque=motor is not None), None)
    mine = _nonzero_eigs(closed.A)
    theirs = []
    for loop, gains in ((velocity_loop(s.gains.pitch, params, motor=motor), s.gains.velocity),
                        (yaw_rate_loop(params, motor), s.gains.yaw_rate)):
        st = sampled_setup(loop, s.sample_time_s)
        Phi, _ = sampled_closed_loop(st.plant_a, st.plant_b, st.measurements, st.chain(gains), s.sample_time_s,
                                     zoh=st.zoh, delay_samples=delay)
        theirs.append(np.linalg.eigvals(Phi))
    theirs = np.concatenate(theirs)
    theirs = np.sort_complex(theirs[np.abs(theirs) > 1e-9])
    assert mine.shape == theirs.shape
    # match each eigenvalue to its nearest (sorting complex pairs can interleave)
    for z in theirs:
        assert np.min(np.abs(mine - z)) < 1e-8


def test_a_delay_only_turns_the_phase_by_omega_ts_per_sample():
    """Exact states: n samples of delay multiply the loop by z^-n, so the gain crossover stays
    where it was and the phase margin drops by omega_c T_s n exactly (0.05 deg: the grid)."""
    ts = REC.sample_time_s
    r0 = analyse_input_loop(InputLoopSetup(REC.gains, ts, DEFAULT, None, 0, "none"))
    r2 = analyse_input_loop(InputLoopSetup(REC.gains, ts, DEFAULT, None, 2, "none"))
    for ch in ("balance", "yaw"):
        a, b = r0.margins[ch], r2.margins[ch]
        assert b.crossover_rad_s == pytest.approx(a.crossover_rad_s, rel=1e-3)
        assert a.pm_deg - b.pm_deg == pytest.approx(math.degrees(a.crossover_rad_s * ts * 2), abs=0.05)


def test_the_kalman_loop_obeys_the_separation_principle():
    """Closed with the Kalman filter (and a delay of one sample): its nonzero eigenvalues are the
    exact-state loop's and the filter's own (eigenvalues of A - A L C), 1e-7."""
    ts = REC.sample_time_s
    es = EstimatorSettings("kalman")
    d = kalman_design(REC.sensors, es, ts, DEFAULT, None)
    kal = input_loop(InputLoopSetup(REC.gains, ts, DEFAULT, None, 1, "kalman", REC.sensors, es, d.gain), None)
    exact = input_loop(InputLoopSetup(REC.gains, ts, DEFAULT, None, 1, "none"), None)
    expected = np.concatenate([_nonzero_eigs(exact.A), d.poles[np.abs(d.poles) > 1e-9]])
    got = _nonzero_eigs(kal.A)
    assert got.size == expected.size
    for z in expected:
        assert np.min(np.abs(got - z)) < 1e-7


@pytest.mark.parametrize("estimator", ["complementary", "kalman"])
def test_command_noise_matches_the_nonlinear_loop_on_noisy_sensors(estimator):
    """The realistic robot standing still under sensor noise alone (7.1 without its pushes, 8 s,
    the profile's MPU-6050 without its biases, the encoders, one sample of delay; the first 2 s
    left out): the standard deviation of the nonlinear run's balance command (V_L + V_R), its
    slow part taken off (a 0.2 s moving mean: the start's transient, which the slow estimator
    poles keep for seconds), is within 0.8-1.4 times the linear loop's prediction (measured 1.05
    with the complementary filter, 1.24 with the Kalman filter)."""
    s = REAL.settings
    imu = dataclasses.replace(s.sensors.imu, gyro_bias_random_walk=0.0, gyro_turn_on_bias=0.0, accel_turn_on_bias=0.0)
    s = s.replace(estimator=EstimatorSettings(estimator), sensors=SensorSettings(imu, s.sensors.encoder),
                  disturbances=s.disturbances.__class__(force_max_N=0.0, torque_max_Nm=0.0, velocity_loop=True),
                  run_lengths=s.run_lengths.uniform(8.0))
    kalman = kalman_for(s, REAL_PARAMS, REAL_MOTOR)
    tr = run_scenario(build_scenario("7.1", s), s, REAL_PARAMS, motor=REAL_MOTOR, kalman=kalman)
    assert not tr.fell
    volts = tr.extras["voltages"][2000:]
    u = volts[:, 0] + volts[:, 1]
    fast = (u - np.convolve(u, np.ones(200) / 200, mode="same"))[200:-200]
    measured = float(np.std(fast))
    r = analyse_input_loop(InputLoopSetup(s.gains, s.sample_time_s, REAL_PARAMS, REAL_MOTOR, s.delay_samples,
                                          estimator, s.sensors, s.estimator, kalman))
    predicted = r.noise["all"]["balance"]
    assert 0.8 * predicted < measured < 1.4 * predicted, (measured, predicted)


def test_bad_setups_are_refused_in_one_line():
    for kw, match in ((dict(estimator="magic"), "valid: none"), (dict(estimator="kalman"), "designed filter"),
                      (dict(delay_samples=-1), "delay_samples")):
        with pytest.raises(ValueError, match=match) as err:
            InputLoopSetup(REC.gains, REC.sample_time_s, **kw)
        assert "\n" not in str(err.value)


def test_the_lqr_loop_closes_as_its_own_analysis_and_obeys_the_separation_principle():
    """The recommended profile's LQR: on exact states without delay the closed loop's nonzero
    eigenvalues are those linear.lqr.analyse_controller finds on its own sampled plant (1e-8);
    on the Kalman filter (LQG) they are those and the filter's own (1e-7)."""
    lqr = load_profile("recommended").settings.lqr
    ts = REC.sample_time_s
    exact = input_loop(InputLoopSetup(REC.gains, ts, DEFAULT, None, 0, "none", lqr=lqr), None)
    Phi, Gamma, _ = plant_model(DEFAULT, ts, None)
    theirs = analyse_controller(lqr_controller(lqr), Phi, Gamma, "LQR").eigenvalues
    mine = _nonzero_eigs(exact.A)
    theirs = theirs[np.abs(theirs) > 1e-9]
    assert mine.size == theirs.size
    for z in theirs:
        assert np.min(np.abs(mine - z)) < 1e-8
    d = kalman_design(REC.sensors, EstimatorSettings("kalman"), ts, DEFAULT, None)
    lqg = input_loop(InputLoopSetup(REC.gains, ts, DEFAULT, None, 0, "kalman", REC.sensors, EstimatorSettings("kalman"),
                                    d.gain, lqr=lqr), None)
    expected = np.concatenate([mine, d.poles[np.abs(d.poles) > 1e-9]])
    got = _nonzero_eigs(lqg.A)
    assert got.size == expected.size
    for z in expected:
        assert np.min(np.abs(got - z)) < 1e-7
    with pytest.raises(ValueError, match="does not fit the robot") as err:
        InputLoopSetup(REC.gains, ts, REAL_PARAMS, REAL_MOTOR, lqr=lqr)
    assert "\n" not in str(err.value)

"""The loops on estimates (sim.sensors.SensedLoop in the engine): agreement with exact states
when the sensors are perfect, reproducibility, the estimate's error with the MPU-6050's
noise, and the one-line refusals."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

import twddr_gen.model as model
from twddr_gen.config.profiles import load_profile
from twddr_gen.config.sensors import MPU6050, EncoderSettings, EstimatorSettings, SensorSettings
from twddr_gen.closedloop.metrics import compute_metrics
from twddr_gen.closedloop.scenarios import build_scenario, run_scenario

S = load_profile("recommended").settings
ON = EstimatorSettings("complementary")
PERFECT = SensorSettings(
    dataclasses.replace(MPU6050, gyro_noise_density=0.0, gyro_bias_random_walk=0.0, gyro_turn_on_bias=0.0,
                        gyro_lsb=0.0, accel_noise_density=0.0, accel_turn_on_bias=0.0, accel_lsb=0.0,
                        height_m=0.0),
    EncoderSettings(counts_per_turn=2 ** 40))


def _run(rid, settings):
    sc = build_scenario(rid, settings)
    tr = run_scenario(sc, settings)
    return tr, compute_metrics(sc, tr, settings)["metrics"]


def test_perfect_sensors_leave_only_the_estimators_own_error():
    """Noiseless, unbiased, unquantized sensors at the axle height, 7.3a: the speed estimate
    (encoders plus the gyro's pitch rate) is exact to 2e-4 m/s RMS (measured 7e-5: the counts'
    one-sample difference); the pitch estimate is within 5e-3 rad RMS (measured 3.7e-3: the
    complementary filter's own error, the accelerometer compensated through a 20 ms filtered
    derivative while the robot speeds up and brakes); the run holds its target as the
    exact-state run does (both within rho_x = 0.05 m, the planner's zero region, at rest).
    In 7.1 the same filter's error is 0.014 rad RMS with perfect sensors: the 50 N pushes'
    accelerations outrun the compensation (the sensors' own noise adds almost nothing)."""
    exact, me = _run("7.3a", S)
    est, m = _run("7.3a", S.replace(estimator=ON, sensors=PERFECT))
    assert not est.fell
    assert m["speed_estimate_rms_error_m_s"] < 2e-4
    assert m["pitch_estimate_rms_error_rad"] < 5e-3
    assert m["target_held"] and me["target_held"]
    assert m["final_distance_m"] <= S.planner.rho_x and me["final_distance_m"] <= S.planner.rho_x


def test_the_mpu6050_run_is_reproducible_and_its_estimate_within_the_target():
    """7.1 with the MPU-6050's noise and the 32768-count encoders: upright, pitch estimate RMS
    error <= 0.02 rad (the sensors issue's target), the same run again with the same seed
    (bit for bit), another run with another seed."""
    s = S.replace(estimator=ON)
    a, m = _run("7.1", s)
    assert not a.fell and m["pitch_estimate_rms_error_rad"] <= 0.02, m["pitch_estimate_rms_error_rad"]
    b, _ = _run("7.1", s)
    assert np.array_equal(a.states, b.states) and np.array_equal(a.extras["imu"], b.extras["imu"])
    c, _ = _run("7.1", s.replace(seed=1))
    assert not np.array_equal(a.extras["imu"], c.extras["imu"])


def test_a_sensor_rate_other_than_the_controllers_is_refused():
    """Refused with the settings themselves (a SettingError, a ValueError), before any run."""
    with pytest.raises(ValueError, match="rate_hz") as err:
        S.replace(estimator=ON, sensors=SensorSettings(dataclasses.replace(MPU6050, rate_hz=500.0)))
    assert "\n" not in str(err.value)


def _contact_sensors_agree(duration_s: float | None):
    """Run 7.3a (its first ``duration_s`` seconds, or all of it) on the contact plant with perfect
    sensors and check its gyro and accelerometer against the derived IMU (the test below)."""
    pytest.importorskip("mujoco")
    s = S.replace(estimator=ON, sensors=dataclasses.replace(PERFECT, imu=dataclasses.replace(PERFECT.imu,
                                                                                            height_m=0.1)))
    sc = build_scenario("7.3a", s)
    if duration_s is not None:
        sc = dataclasses.replace(sc, duration_s=duration_s)
    mj = run_scenario(sc, s, plant="mujoco")
    assert not mj.fell
    X = mj.states[:-1]
    ref = model.imu_readings(X, np.zeros_like(X), None, 0.1)
    got = mj.extras["imu"]
    assert np.max(np.abs(got[:, :3] - ref[:, :3])) < 1e-4
    h, ts, n = 0.1, mj.sample_time_s, len(got)
    rolling = np.array([model.rhs(X[k], mj.inputs[k - 1]) for k in range(1, n)])
    step = np.array([model.rk4_step(X[k - 1], mj.inputs[k - 1], None, ts, 1) for k in range(1, n)])
    own = rolling.copy()
    own[:, 4:7] += (mj.states[1:n, 4:7] - step[:, 4:7]) / ts
    with_own = model.imu_readings(X[1:n], own, None, h)
    with_rolling = model.imu_readings(X[1:n], rolling, None, h)
    skip = 50  # the first samples: the tyres settle onto the ground
    assert np.max(np.abs(got[1:n, 3:] - with_own[:, 3:])[skip:]) < 0.03
    assert np.max(np.abs(got[1:n, 3] - with_rolling[:, 3])[skip:]) > 0.05
    return sc, mj, X, got


def test_the_contact_plant_reads_its_own_sensors_over_the_first_seconds():
    """The test below over 7.3a's first 3 s (the start towards the target, where the two plants'
    accelerations differ most): the gyro and the accelerometer within the same tolerances."""
    _contact_sensors_agree(3.0)


@pytest.mark.slow
def test_the_contact_plant_reads_its_own_sensors():
    """MuJoCo's own gyro and hinge-angle sensors (a site on the body axis at the IMU's
    height), perfect sensors, 7.3a where nothing slips: the gyro equals
    twddr_gen.model.imu_readings at MuJoCo's own (mapped) state to 1e-4 rad/s (measured 5e-6:
    MuJoCo's body may roll, the map drops it); at rest at the end the accelerometer reads g
    along the body axis to 1e-3 m/s^2. Along the run its accelerometer equals the derived
    specific force at MuJoCo's state *with MuJoCo's own accelerations* (the mean over each
    sample: its next state minus one RK4 step of the rolling model from this one, added to
    the rolling model's) to 0.03 m/s^2 (measured 0.015: the mean over a sample against the
    instant), while with the rolling model's accelerations it differs by more than 0.05
    m/s^2 (measured 0.11): the sensor models agree; the two plants' accelerations differ
    (README, "Sensors, delay and estimation"). With the MPU-6050 the contact plant holds
    the target on its estimates."""
    sc, mj, X, got = _contact_sensors_agree(None)
    end = got[-1]
    alpha = X[-1, 3]
    assert abs(end[3] + 9.81 * np.sin(alpha)) < 1e-3 and abs(end[5] - 9.81 * np.cos(alpha)) < 1e-3
    noisy = S.replace(estimator=ON)
    tr = run_scenario(sc, noisy, plant="mujoco")
    m = compute_metrics(sc, tr, noisy)["metrics"]
    assert not tr.fell and m["target_held"], tr.message

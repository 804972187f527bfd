"""Sensor models (twddr_gen.closedloop.sensors, twddr_gen.config.sensors): statistics, quantization, encoders, seeds.

Statistical tolerances are stated with the spread of the estimate they bound (n samples:
the standard deviation of a sample standard deviation is about sigma / sqrt(2 n), of a
lag-1 autocorrelation about 1 / sqrt(n)); each is several of those spreads wide and far
below the error a wrong model would make.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from twddr_gen.config.sensors import DEG, ENCODER_16_1, G0, MPU6050, EncoderSettings, ImuSettings
from twddr_gen.core.schema import SettingError
from twddr_gen.closedloop.sensors import encoder_angles, encoder_counts, imu_errors, measure_imu, quantize

N = 200_000
QUIET = dataclasses.replace(MPU6050, gyro_turn_on_bias=0.0, gyro_bias_random_walk=0.0, accel_turn_on_bias=0.0,
                            gyro_lsb=0.0, accel_lsb=0.0)


def test_datasheet_numbers_in_si_units():
    """MPU-6050 (PS-MPU-6000A-00 rev. 3.4): 0.005 deg/s/sqrt(Hz), 131 LSB/(deg/s), +-250 deg/s,
    400 ug/sqrt(Hz), 16384 LSB/g, +-2 g."""
    assert MPU6050.gyro_noise_density == pytest.approx(0.005 * math.pi / 180)
    assert MPU6050.gyro_lsb == pytest.approx(math.pi / 180 / 131)
    assert MPU6050.gyro_full_scale == pytest.approx(250 * DEG)
    assert MPU6050.accel_noise_density == pytest.approx(400e-6 * 9.80665)
    assert MPU6050.accel_lsb == pytest.approx(9.80665 / 16384)
    assert MPU6050.accel_full_scale == pytest.approx(2 * G0)
    assert ENCODER_16_1.counts_per_turn == 512 * 4 * 16


@pytest.mark.parametrize("which", ["gyro", "accel"])
def test_white_noise_has_the_stated_density(which):
    """Per sample std = density sqrt(rate) within 1 % (the estimate's spread: 0.16 %), every
    axis; lag-1 autocorrelation below 0.01 (spread 0.0022): white."""
    e = imu_errors(QUIET, N, seed=5)
    noise = e.gyro_noise if which == "gyro" else e.accel_noise
    density = QUIET.gyro_noise_density if which == "gyro" else QUIET.accel_noise_density
    expected = density * math.sqrt(QUIET.rate_hz)
    for k in range(3):
        assert np.std(noise[:, k]) == pytest.approx(expected, rel=0.01)
        assert abs(np.corrcoef(noise[:-1, k], noise[1:, k])[0, 1]) < 0.01
    assert abs(np.mean(noise)) < 5 * expected / math.sqrt(3 * N)


def test_gyro_bias_walks_with_the_stated_density_from_its_turn_on_value():
    """Bias increments: std B sqrt(1/f) within 1 %; the first sample is the turn-on bias; over
    2000 seeds the turn-on biases have the stated std within 5 % (spread 1.6 %)."""
    s = dataclasses.replace(MPU6050, gyro_bias_random_walk=2e-3)
    e = imu_errors(s, N, seed=9)
    steps = np.diff(e.gyro_bias, axis=0)
    assert np.std(steps) == pytest.approx(2e-3 * math.sqrt(1 / s.rate_hz), rel=0.01)
    starts = np.array([imu_errors(s, 1, seed=k).gyro_bias[0] for k in range(2000)])
    assert np.std(starts) == pytest.approx(s.gyro_turn_on_bias, rel=0.05)
    accel0 = np.array([imu_errors(s, 1, seed=k).accel_bias for k in range(2000)])
    assert np.std(accel0) == pytest.approx(s.accel_turn_on_bias, rel=0.05)


def test_streams_are_reproducible_and_independent():
    a = imu_errors(MPU6050, 1000, seed=3)
    b = imu_errors(MPU6050, 1000, seed=3)
    assert all(np.array_equal(getattr(a, f), getattr(b, f)) for f in ("gyro_bias", "gyro_noise", "accel_bias",
                                                                      "accel_noise"))
    louder = imu_errors(dataclasses.replace(MPU6050, accel_noise_density=1.0), 1000, seed=3)
    assert np.array_equal(louder.gyro_noise, a.gyro_noise) and np.array_equal(louder.gyro_bias, a.gyro_bias)
    assert not np.array_equal(imu_errors(MPU6050, 1000, seed=4).gyro_noise, a.gyro_noise)


def test_quantization_steps_and_full_scale():
    """Reports are whole LSBs (to 1e-9 of one), within half an LSB of the input, and clip at
    the full scale."""
    rng = np.random.default_rng(1)
    true = np.hstack([rng.uniform(-5, 5, (5000, 3)), rng.uniform(-25, 25, (5000, 3))])
    zero = imu_errors(QUIET, 5000, seed=0)
    zero = dataclasses.replace(zero, gyro_noise=0 * zero.gyro_noise, accel_noise=0 * zero.accel_noise)
    out = measure_imu(true, zero, MPU6050)
    for cols, lsb, fs in ((slice(0, 3), MPU6050.gyro_lsb, MPU6050.gyro_full_scale),
                          (slice(3, 6), MPU6050.accel_lsb, MPU6050.accel_full_scale)):
        steps = out[:, cols] / lsb
        assert np.max(np.abs(steps - np.round(steps))) < 1e-9
        inside = np.abs(true[:, cols]) < fs
        assert np.max(np.abs(out[:, cols][inside] - true[:, cols][inside])) <= lsb / 2 + 1e-12
        assert np.max(np.abs(out[:, cols])) <= fs + lsb / 2 and np.any(~inside)
    assert np.array_equal(quantize(np.array([0.3, -7.0]), 0.0, 5.0), np.array([0.3, -5.0]))


def test_encoder_counts_whole_turns_and_the_reading_error():
    """A whole turn relative to the body is counts_per_turn counts; the angle read back is
    within one count below the true one."""
    enc = EncoderSettings(counts_per_turn=2048)
    assert encoder_counts(np.array([2 * math.pi, -2 * math.pi, 0.0]), enc).tolist() == [2048, -2048, 0]
    rng = np.random.default_rng(2)
    angle = rng.uniform(-50, 50, 10000)
    err = angle - encoder_angles(encoder_counts(angle, enc), enc)
    assert np.all(err >= -1e-12) and np.all(err < enc.count_rad + 1e-12)


def test_bad_settings_give_one_line():
    with pytest.raises(SettingError) as err:
        ImuSettings(rate_hz=0.0)
    assert "rate_hz" in str(err.value) and "\n" not in str(err.value)
    with pytest.raises(SettingError):
        EncoderSettings(counts_per_turn=0)

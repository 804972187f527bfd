"""Estimators (twddr_gen.controllers.estimators): the complementary filter and the fixed-gain Kalman filter."""

from __future__ import annotations

import math

import control as ct
import numpy as np
import pytest

from twddr_gen.controllers.estimators import ComplementaryFilter, SteadyKalman, accel_pitch


def test_complementary_filter_paths_sum_to_one():
    """The filter is linear in (gyro, accel angle): its discrete transfer functions from the
    gyro's angle (the integrated rate) and from the accelerometer's angle, identified from
    impulse responses, sum to one at every frequency (1e-9), and the accelerometer's path
    is a first-order low pass with corner 1/tau (DC gain 1, gain 1/sqrt(2) near 1/tau)."""
    tau, ts, n = 0.5, 1e-3, 20000
    f_acc = ComplementaryFilter(tau, ts)
    h_acc = []
    for k in range(n):  # accel angle impulse: tan(alpha_acc) from (a_x, a_z) = (-sin, cos)
        a = 1.0 if k == 0 else 0.0
        h_acc.append(f_acc.update(0.0, -math.sin(a * 1e-6), math.cos(a * 1e-6)) / 1e-6)
    f_gyro = ComplementaryFilter(tau, ts)
    h_gyro = []
    for k in range(n):  # gyro angle impulse (1e-6 rad at sample 0 only): rates +1e-6/ts, then -1e-6/ts
        rate = 1e-6 / ts if k == 0 else (-1e-6 / ts if k == 1 else 0.0)
        h_gyro.append(f_gyro.update(rate, 0.0, 1.0) / 1e-6)
    for w in (0.1, 2.0, 50.0, 1000.0):
        z = np.exp(-1j * w * ts * np.arange(n))
        assert abs(np.dot(h_acc, z) + np.dot(h_gyro, z) - 1.0) < 1e-9
    dc = np.sum(h_acc)
    assert dc == pytest.approx(1.0, abs=1e-6)
    corner = abs(np.dot(h_acc, np.exp(-1j * (1 / tau) * ts * np.arange(n))))
    assert corner == pytest.approx(1 / math.sqrt(2), abs=0.01)


def test_complementary_filter_tracks_the_true_angle_with_perfect_sensors_and_rejects_a_gyro_bias():
    """True pitch 0.3 sin(2 t): with exact sensors the estimate follows within 1e-3 rad; a
    constant gyro bias b leaves a steady error tau b (the high pass of an integrated bias)."""
    tau, ts = 0.3, 1e-3
    cf = ComplementaryFilter(tau, ts)
    t = np.arange(0, 5, ts)
    alpha = 0.3 * np.sin(2 * t)
    rate = 0.6 * np.cos(2 * t)
    cf.reset(0.0)
    est = np.array([cf.update(rate[k], -9.81 * math.sin(alpha[k]), 9.81 * math.cos(alpha[k])) for k in range(len(t))])
    assert np.max(np.abs(est[1000:] - alpha[1000:])) < 1e-3
    b = 0.02
    cf.reset(0.0)
    est_b = np.array([cf.update(b, 0.0, 9.81) for _ in range(10000)])
    assert est_b[-1] == pytest.approx(tau * b, rel=1e-2)
    assert accel_pitch(-9.81 * math.sin(0.4), 9.81 * math.cos(0.4)) == pytest.approx(0.4, abs=1e-15)


def test_steady_kalman_with_python_controls_gain_converges_on_a_noisy_double_integrator():
    """A position/velocity model sampled at 10 ms, position measured with noise: the filter run
    with the filter gain of control.dlqe's solution estimates the velocity to within 4 sigma of its steady-state
    error variance (from dlqe's own P), over 20 000 samples."""
    ts = 0.01
    A = np.array([[1.0, ts], [0.0, 1.0]])
    B = np.array([[0.5 * ts ** 2], [ts]])
    C = np.array([[1.0, 0.0]])
    D = np.zeros((1, 1))
    G = B
    q, r = 1.0, 1e-4
    Lp, P, _ = ct.dlqe(A, G, C, q, r)  # the predictor's gain; P the a-priori covariance
    L = P @ C.T @ np.linalg.inv(C @ P @ C.T + r)  # the filter's gain SteadyKalman runs
    assert np.allclose(A @ L, Lp, rtol=1e-12, atol=0)
    kf = SteadyKalman(A, B, C, D, L)
    rng = np.random.default_rng(0)
    x = np.zeros(2)
    kf.reset()
    errs = []
    for _ in range(20000):
        y = C @ x + rng.normal(0, math.sqrt(r), 1)
        est = kf.update(y)
        errs.append(est - x)
        u = np.array([0.0])
        kf.predict(u)
        x = A @ x + B @ u + G[:, 0] * rng.normal(0, math.sqrt(q))
    errs = np.array(errs[1000:])
    # P from dlqe is the a-priori covariance; the a-posteriori one is (I - L C) P
    post = (np.eye(2) - L @ C) @ P
    for i in range(2):
        assert np.std(errs[:, i]) == pytest.approx(math.sqrt(post[i, i]), rel=0.03)
    with pytest.raises(ValueError, match="shapes"):
        SteadyKalman(A, B, C, D, L.T)

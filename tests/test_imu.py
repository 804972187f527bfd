"""The IMU readings (derive/imu.py, ``twddr_gen.model.imu_readings``), checked without the derivation.

Each check is independent of the symbolic derivation: gravity at rest, the centripetal
acceleration of a steady turn, and a finite-difference check along an integrated run
(scipy's solve_ivp on the generated right-hand side; the IMU point's position and the body
rotation written here from docs/conventions.md, differentiated numerically).
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp

import twddr_gen.model as model
from twddr_gen.params import DEFAULT

G = DEFAULT.g


@pytest.mark.parametrize("alpha", [0.0, 0.3, -0.7, 1.2])
def test_at_rest_the_accelerometer_reads_gravity_tilted_by_alpha(alpha):
    """At rest: gyro 0, accelerometer (-g sin(alpha), 0, g cos(alpha)) whatever h (1e-12)."""
    for h in (0.0, 0.1, 0.5):
        got = model.imu_readings([1.0, -2.0, 0.4, alpha, 0, 0, 0], np.zeros(7), None, h)
        np.testing.assert_allclose(got, [0, 0, 0, -G * math.sin(alpha), 0, G * math.cos(alpha)], atol=1e-12)


def test_in_a_steady_upright_turn_it_reads_the_centripetal_acceleration():
    """Upright, v = 1.5 m/s, theta' = 0.8 rad/s, no accelerations: the gyro reads the yaw
    rate about z_B, the accelerometer v theta' to the left (towards the centre), g up."""
    v, w = 1.5, 0.8
    got = model.imu_readings([0, 0, 2.0, 0.0, v, w, 0], [v * math.cos(2.0), v * math.sin(2.0), w, 0, 0, 0, 0],
                             None, 0.3)
    np.testing.assert_allclose(got, [0, 0, w, 0, v * w, G], atol=1e-12)


def test_batch_equals_rows_and_bad_shapes_are_refused():
    rng = np.random.default_rng(3)
    x, xd = rng.normal(size=(5, 7)), rng.normal(size=(5, 7))
    batch = model.imu_readings(x, xd, None, 0.2)
    assert batch.shape == (5, 6)
    for k in range(5):
        np.testing.assert_allclose(batch[k], model.imu_readings(x[k], xd[k], None, 0.2), rtol=1e-14)
    with pytest.raises(ValueError, match="shape"):
        model.imu_readings(np.zeros(6), np.zeros(6), None, 0.2)


def _rotation(theta, alpha):
    """R = Rz(theta) Ry(alpha) (docs/conventions.md), one 3x3 matrix per sample."""
    ct, st, ca, sa = np.cos(theta), np.sin(theta), np.cos(alpha), np.sin(alpha)
    Rz = np.array([[ct, -st, 0 * ct], [st, ct, 0 * ct], [0 * ct, 0 * ct, 1 + 0 * ct]]).transpose(2, 0, 1)
    Ry = np.array([[ca, 0 * ca, sa], [0 * ca, 1 + 0 * ca, 0 * ca], [-sa, 0 * ca, ca]]).transpose(2, 0, 1)
    return Rz @ Ry


def test_readings_match_finite_differences_along_an_integrated_run():
    """A 2 s open-loop run with smooth torques and a push (solve_ivp, rtol 1e-12): the
    accelerometer equals R^T (p'' + g z) with p'' the central second difference of the IMU
    point (h = 0.25 m), and the gyro equals vee(R^T R') from central differences of R.
    Step 1e-3 s: the differences' own error is O(dt^2) times a higher derivative, so the
    tolerance is 1e-4 of the largest range among the sensor's three axes (gyro_x, about
    -theta' sin(alpha), spans only 0.016 rad/s here; measured errors are below 1e-5 of it)."""
    h = 0.25

    def inputs(t):
        return np.array([0.3 * math.sin(2 * t), 0.3 * math.sin(2 * t) + 0.05 * math.cos(3 * t),
                         2.0 * math.exp(-((t - 0.5) / 0.1) ** 2), 0.02 * math.sin(t)])

    def f(t, x):
        return model.rhs(x, inputs(t))

    dt = 1e-3
    t = np.arange(0.0, 2.0 + dt / 2, dt)
    sol = solve_ivp(f, (0, t[-1]), [0, 0, 0, 0.05, 0, 0, 0], t_eval=t, rtol=1e-12, atol=1e-12, method="DOP853")
    assert sol.success
    X = sol.y.T
    Xd = np.array([f(tk, xk) for tk, xk in zip(t, X)])
    x, y, theta, alpha = X[:, 0], X[:, 1], X[:, 2], X[:, 3]
    p = np.stack([x + h * np.sin(alpha) * np.cos(theta), y + h * np.sin(alpha) * np.sin(theta),
                  h * np.cos(alpha)], axis=1)
    R = _rotation(theta, alpha)
    acc = (p[2:] - 2 * p[1:-1] + p[:-2]) / dt ** 2
    specific = np.einsum("nji,nj->ni", R[1:-1], acc + np.array([0, 0, G]))
    Rdot = (R[2:] - R[:-2]) / (2 * dt)
    W = np.einsum("nji,njk->nik", R[1:-1], Rdot)  # R^T R', skew
    gyro = np.stack([W[:, 2, 1], W[:, 0, 2], W[:, 1, 0]], axis=1)
    got = model.imu_readings(X[1:-1], Xd[1:-1], None, h)
    refs = np.hstack([gyro, specific])
    for k, ref in enumerate(refs.T):
        scale = np.max(np.ptp(refs[:, 3 * (k // 3):3 * (k // 3) + 3], axis=0))
        assert np.max(np.abs(got[:, k] - ref)) <= 1e-4 * scale, (model.IMU_READINGS[k],
                                                                np.max(np.abs(got[:, k] - ref)) / scale)

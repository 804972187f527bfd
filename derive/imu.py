"""The IMU on the body axis, derived from the kinematics (docs/conventions.md, "Sensors").

An IMU at height ``h`` above the axle on the body's z axis, its axes those of the body
frame B (x_B forward, y_B along the axle to the left, z_B along the body from the axle
towards the centre of mass). Its point in G is

    p = (x_c, y_c, 0) + R_GB (0, 0, h)

(the body's centre of mass is the same expression with ``L``, paper eq. 3). Nothing below
is written by hand:

* gyro: the body's angular velocity in B, ``R_GB^T vee(R_GB' R_GB^T)`` (paper eq. 25,
  :func:`derive.kinematics.angular_velocities`);
* accelerometer: the specific force in B, ``R_GB^T (p'' + (0, 0, g))``, where ``p''`` is
  the second time derivative of ``p`` along an admissible motion: the coordinate rates are
  ``q' = S(q) s`` (:func:`derive.kinematics.speed_map`, the rolling constraints built in)
  and the accelerations enter through ``s' = (v', theta'', alpha'')``.

So the readings are functions of the state and of the accelerations alone: the same
expressions serve the torque model and the motor-driven model, whichever computed ``s'``.
"""

from functools import lru_cache

import sympy as sp

from .kinematics import R_GB, angular_velocities, simp, speed_map
from .symbols import g, q, s, sd, t, to_plain, x, y

#: Height of the IMU on the body axis above the axle [m] (an argument of the generated
#: function, not a robot parameter).
h = sp.Symbol("h", real=True)


def imu_position():
    """The IMU point in G: axle midpoint + ``h`` along z_B."""
    return sp.Matrix([x, y, 0]) + R_GB * sp.Matrix([0, 0, h])


def _along_motion(expr):
    """``d/dt expr`` for ``expr(q, s)`` on an admissible motion: ``q' = S s``, ``s' = sd``."""
    qd_of_s = speed_map() * sp.Matrix(s)
    qv, sv = sp.Matrix(q), sp.Matrix(s)
    return expr.jacobian(qv) * qd_of_s + expr.jacobian(sv) * sp.Matrix(sd)


@lru_cache(maxsize=None)
def readings():
    """``(gyro_x, gyro_y, gyro_z, accel_x, accel_y, accel_z)`` in plain symbols.

    Gyro [rad/s] in terms of the state; accelerometer [m/s^2] in terms of the state and the
    accelerations ``v_dot, theta_ddot, alpha_ddot`` (:data:`derive.symbols.ACCEL`).
    """
    qd_of_s = speed_map() * sp.Matrix(s)
    on_motion = dict(zip([qi.diff(t) for qi in q], qd_of_s))
    gyro = angular_velocities()[0].xreplace(on_motion)
    p = imu_position()
    velocity = _along_motion(p)
    acceleration = _along_motion(velocity)
    specific_force = R_GB.T * (acceleration + sp.Matrix([0, 0, g]))
    out = [simp(sp.expand(e)) for e in list(gyro) + list(specific_force)]
    return tuple(to_plain(e) for e in out)

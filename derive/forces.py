"""Generalized forces, paper eq. (34)-(39), from the virtual power of each force.

``Q_i = d P / d q_i'`` where ``P`` is the power of the non-conservative forces and
inputs (docs/conventions.md, "Forces"):

- motor torque ``tau`` on each wheel about y_C, reaction ``-tau`` on the body: power
  ``tau (omega_wheel - omega_body) . y_C = tau (gamma' - alpha')``;
- viscous friction in each motor and bearing: torque ``-c (gamma' - alpha')`` on the
  wheel, reaction on the body (eq. 36-39);
- ``F_d``: horizontal force along the heading x_C at the body centre of mass (paper 7.1);
- ``tau_d``: torque about the vertical axis on the body (paper 7.2).

The paper's (34)-(37) give ``Q_1 = Q_2 = Q_4 = 0``: it never writes the disturbances of
Section 7 into the model, and (36) is garbled (``-(Q_5 = Q_6)`` for ``-(Q_5 + Q_6)``).
"""

import sympy as sp

from . import kinematics as kin
from .symbols import F_d, c, qd, tau_L, tau_R, tau_d


def generalized_forces_of(R_body, R_wheels, axle, heading, v_body, qd_all, simp):
    """``Q`` over the coordinates whose rates are ``qd_all``, for any geometry.

    Parameters
    ----------
    R_body, R_wheels : rotation matrices (to G) of the body and of the two wheels
    axle : 3x1, the wheels' spin axis in G (y_C)
    heading : 3x1, the direction of ``F_d`` in G (x_C)
    v_body : 3x1, velocity of the body's centre of mass in G
    qd_all : the coordinate rates
    simp : the canonical simplifier of that geometry's angles

    Inputs and disturbances: ``Q_i = dP/dq_i'`` with ``P`` their power. Friction is a
    torque ``-c w`` with ``w = gamma' - alpha'``: its generalized force is
    ``-c w dw/dq_i'``. :mod:`derive.loads` reuses this with heave and roll freed.
    """
    w_body = kin.angular_velocity_G(R_body, simp)
    rel = [simp((kin.angular_velocity_G(R, simp) - w_body).dot(axle)) for R in R_wheels]
    p_inputs = (tau_L * rel[0] + tau_R * rel[1] + F_d * heading.dot(v_body) + tau_d * w_body[2])
    Q = sp.Matrix([sp.diff(p_inputs, qdi) + sum(-c * wj * sp.diff(wj, qdi) for wj in rel) for qdi in qd_all])
    return simp(Q), rel, p_inputs


def _planar():
    v_body, _, _ = kin.velocities()
    return generalized_forces_of(kin.R_GB, (kin.R_GWL, kin.R_GWR), kin.y_C, kin.x_C, v_body, qd, kin.simp)


def power():
    """Power of the inputs, friction and disturbances, as a function of ``q, q'``."""
    _, rel, p_inputs = _planar()
    return sp.expand(p_inputs - c * rel[0]**2 - c * rel[1]**2)


def generalized_forces():
    """``Q`` (6 x 1) over ``q = (x, y, alpha, theta, gamma_L, gamma_R)``, eq. (34)-(39).

    In the paper's order: ``Q_3`` (eq. 36) is the pitch force, ``Q_4`` (eq. 37) the yaw one.
    """
    return _planar()[0]

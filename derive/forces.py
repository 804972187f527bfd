"""Generalized forces, paper eq. (34)-(39), from the virtual power of each force.

``Q_i = d P / d q_i'`` where ``P`` is the power of the non-conservative forces and
inputs (CONVENTIONS.md, "Forces"):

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


def _terms():
    """Relative wheel rates ``gamma' - alpha'`` and the power of the inputs and disturbances."""
    w_body = kin.angular_velocity_G(kin.R_GB)
    rel = [kin.simp((kin.angular_velocity_G(R) - w_body).dot(kin.y_C)) for R in (kin.R_GWL, kin.R_GWR)]
    v_body, _, _ = kin.velocities()
    p_inputs = (tau_L * rel[0] + tau_R * rel[1] + F_d * kin.x_C.dot(v_body)
                + tau_d * w_body[2])
    return rel, p_inputs


def power():
    """Power of the inputs, friction and disturbances, as a function of ``q, q'``."""
    rel, p_inputs = _terms()
    return sp.expand(p_inputs - c * rel[0]**2 - c * rel[1]**2)


def generalized_forces():
    """``Q`` (6 x 1) over ``q = (x, y, theta, alpha, gamma_L, gamma_R)``, eq. (34)-(39).

    Inputs and disturbances: ``Q_i = dP/dq_i'``. Friction is a torque ``-c w`` with
    ``w = gamma' - alpha'``: its generalized force is ``-c w dw/dq_i'``.
    """
    rel, p_inputs = _terms()
    Q = sp.Matrix([sp.diff(p_inputs, qdi) for qdi in qd])
    Q += sp.Matrix([sum(-c * wj * sp.diff(wj, qdi) for wj in rel) for qdi in qd])
    return kin.simp(Q)

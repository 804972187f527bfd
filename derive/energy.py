"""Energies and the Lagrangian, paper eq. (17)-(21) and (28)-(31).

Computed from the velocities and angular velocities of :mod:`derive.kinematics`; the
paper's printed (28)-(31) carry errors listed in the errata (``generated/EQUATIONS.md``).
"""

import sympy as sp

from . import kinematics as kin
from .symbols import I_x, I_y, I_z, J, K, M, g, m

#: Body inertia about its centre of mass, in B, paper eq. (20).
I_BODY = sp.diag(I_x, I_y, I_z)
#: Wheel inertia about its centre, in its own frame, paper eq. (21).
I_WHEEL = sp.diag(K, J, K)


def kinetic_energy_of(v_body, v_wheels, w_body, w_wheels):
    """``(1/2) sum m v.v + (1/2) sum omega.I omega`` of body and wheels, eq. (18)-(19).

    Angular velocities in each body's own frame (where the inertias are diagonal).
    :mod:`derive.loads` reuses this with heave and roll freed.
    """
    half = sp.Rational(1, 2)
    T = m * v_body.dot(v_body) + w_body.dot(I_BODY * w_body)
    for vw, ww in zip(v_wheels, w_wheels):
        T += M * vw.dot(vw) + ww.dot(I_WHEEL * ww)
    return half * T


def translational_energy():
    """``T_trans``, paper eq. (18): ``(1/2) m v_b.v_b + (1/2) M (v_L.v_L + v_R.v_R)``.

    The paper writes the dot product as ``v^T x v``; it is ``v^T v``.
    """
    vb, vL, vR = kin.velocities()
    return sp.Rational(1, 2) * (m * vb.dot(vb) + M * vL.dot(vL) + M * vR.dot(vR))


def rotational_energy():
    """``T_rot``, paper eq. (19): ``(1/2) omega^T I omega`` for the body and both wheels."""
    wb, wL, wR = kin.angular_velocities()
    half = sp.Rational(1, 2)
    return half * (wb.dot(I_BODY * wb) + wL.dot(I_WHEEL * wL) + wR.dot(I_WHEEL * wR))


def kinetic_energy():
    """``T = T_trans + T_rot`` (eq. 28-29), in the canonical trigonometric form of :mod:`derive.trig`."""
    vb, vL, vR = kin.velocities()
    wb, wL, wR = kin.angular_velocities()
    return kin.simp(kinetic_energy_of(vb, (vL, vR), wb, (wL, wR)))


def potential_energy():
    """``V = m g L cos(alpha)``, paper eq. (30): heights from the axle; the wheels' is constant."""
    return sp.expand(m * g * kin.body_com_position()[2])


def lagrangian():
    """``L = T - V``, paper eq. (17) and (31)."""
    return kinetic_energy() - potential_energy()

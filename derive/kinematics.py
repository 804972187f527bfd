"""Kinematics from the paper's geometry: eq. (1)-(16) and (22)-(27).

Frames (docs/conventions.md): G global, z up; C chassis, origin at the axle midpoint, x_C along
the heading, y_C to the left; B body, C rotated by ``alpha`` about y_C; W_L, W_R the
wheels, C rotated by ``gamma_L``, ``gamma_R`` about y_C. Heights are measured from the
axle.

Everything here is computed from rotation matrices and positions; nothing is copied from
a printed result. Vectors are 3x1 SymPy matrices of components in G unless a name says
otherwise.
"""

from functools import lru_cache

import sympy as sp

from .symbols import (alpha, d, gamma_L, gamma_R, L, q, qd, r, s, t, theta, v, w, a, x, y)
from .trig import reduce_trig

ANGLES = (theta, alpha, gamma_L, gamma_R)


def simp(expr):
    """Canonical form of a trigonometric polynomial in the coordinates (see :mod:`derive.trig`)."""
    return reduce_trig(expr, ANGLES)


def rot_z(angle):
    """Rotation about z: maps components in the rotated frame to the parent frame."""
    c_, s_ = sp.cos(angle), sp.sin(angle)
    return sp.Matrix([[c_, -s_, 0], [s_, c_, 0], [0, 0, 1]])


def rot_y(angle):
    """Rotation about y: maps components in the rotated frame to the parent frame.

    Its transpose maps C components to B components: that is the paper's eq. (1),
    ``^B_C R(alpha)``, which is printed correctly.
    """
    c_, s_ = sp.cos(angle), sp.sin(angle)
    return sp.Matrix([[c_, 0, s_], [0, 1, 0], [-s_, 0, c_]])


def vee(skew):
    """The vector of a skew-symmetric 3x3 matrix."""
    return sp.Matrix([skew[2, 1], skew[0, 2], skew[1, 0]])


R_GC = rot_z(theta)                 # chassis: yaw only
R_GB = R_GC * rot_y(alpha)          # body: yaw, then pitch about y_C
R_GWL = R_GC * rot_y(gamma_L)       # left wheel: yaw, then spin about y_C
R_GWR = R_GC * rot_y(gamma_R)       # right wheel

x_C = R_GC[:, 0]  # heading
y_C = R_GC[:, 1]  # to the left
z_G = sp.Matrix([0, 0, 1])


def body_com_position():
    """Body centre of mass in G, paper eq. (3): axle midpoint + L along z_B."""
    return sp.Matrix([x, y, 0]) + R_GB * sp.Matrix([0, 0, L])


def wheel_centre_positions():
    """Left and right wheel centres in G, paper eq. (4)-(5): +-d/2 along y_C."""
    mid = sp.Matrix([x, y, 0])
    return mid + (d / 2) * y_C, mid - (d / 2) * y_C


@lru_cache(maxsize=None)
def velocities():
    """Velocities of the three centres of mass in G, paper eq. (22)-(24).

    The paper's (22) prints the ``alpha_dot`` term of the x component with the wrong sign.
    """
    P_b = body_com_position()
    P_L, P_R = wheel_centre_positions()
    return P_b.diff(t), P_L.diff(t), P_R.diff(t)


def angular_velocity_G(R, simplify=None):
    """Angular velocity in G of a frame with rotation ``R`` (to G): ``vee(R' R^T)``.

    ``simplify`` is the canonical simplifier of the angles in ``R`` (default: this
    module's coordinates).
    """
    return vee((simplify or simp)(R.diff(t) * R.T))


def angular_velocity_in(R):
    """Angular velocity of a frame with rotation ``R`` (to G), components in that frame.

    ``omega^G = vee(R' R^T)``; components in the frame: ``R^T omega^G``.
    """
    return simp(R.T * angular_velocity_G(R))


@lru_cache(maxsize=None)
def angular_velocities():
    """Body in B and wheels in their own frames, paper eq. (25)-(27).

    Body: ``(-theta' sin(alpha), alpha', theta' cos(alpha))`` (25). A wheel in its own
    frame W: ``(-theta' sin(gamma), gamma', theta' cos(gamma))``; its inertia
    ``diag(K, J, K)`` is symmetric about the axle, so its energy equals that of the
    paper's (26)-(27), written in C as ``(0, gamma', theta')``.
    """
    return (angular_velocity_in(R_GB), angular_velocity_in(R_GWL), angular_velocity_in(R_GWR))


@lru_cache(maxsize=None)
def contact_point_velocities():
    """Velocities in G of the wheel material points touching the ground.

    Contact point = wheel centre - r z_G; its velocity is ``v_centre + omega x (-r z_G)``.
    """
    _, vL, vR = velocities()
    out = []
    for vc, R in ((vL, R_GWL), (vR, R_GWR)):
        out.append(simp(vc + angular_velocity_G(R).cross(-r * z_G)))
    return tuple(out)


@lru_cache(maxsize=None)
def rolling_constraints():
    """The three independent velocity constraints ``A(q) q' = 0``, paper eq. (6)-(11).

    Pure rolling: the forward (x_C) velocity of each contact point vanishes, eq. (8)-(9).
    No lateral slip: the y_C velocity of the contact points vanishes, eq. (11); it is the
    same condition for both wheels (checked here), so one row is kept.

    Returns
    -------
    list of 3 expressions, linear in q': [rolling left, rolling right, no lateral slip].
    """
    cL, cR = contact_point_velocities()
    roll_L = simp(cL.dot(x_C))
    roll_R = simp(cR.dot(x_C))
    lat_L = simp(cL.dot(y_C))
    lat_R = simp(cR.dot(y_C))
    assert simp(lat_L - lat_R) == 0, "the wheels' lateral constraints should coincide"
    return [roll_L, roll_R, lat_L]


@lru_cache(maxsize=None)
def constraint_matrix():
    """``a_{j,i} = d(constraint_j)/d(q_i')``, paper eq. (41)-(43) (3 x 6, columns in the order of ``q``)."""
    cons = rolling_constraints()
    return sp.Matrix([[sp.diff(cj, qdi) for qdi in qd] for cj in cons])


def forward_speed():
    """Forward speed along the heading, ``v = x' cos(theta) + y' sin(theta)``, paper eq. (10).

    The paper prints ``x' cos(theta) - y' sin(theta)``: a sign typo.
    """
    return sp.Matrix([x, y, 0]).diff(t).dot(x_C)


@lru_cache(maxsize=None)
def speed_basis():
    """``q' = S(q) s + S_c(q) c``: the speeds ``s`` and the constraint values ``c``.

    ``s = (v, theta_dot, alpha_dot)``; ``c_j = A_j(q) q'`` are the left-hand sides of the
    three constraints (zero on every admissible motion). Solving the six definitions for
    ``q'`` gives an invertible change of velocity variables whose first three columns
    ``S`` span the admissible velocities (``A S = 0``) and whose last three ``S_c`` are
    dual to the constraint rows (``A S_c = I``). :mod:`derive.lagrange` eliminates the
    multipliers with ``S^T`` and recovers them with ``S_c^T``.

    Returns
    -------
    S : 6x3 Matrix
    S_c : 6x3 Matrix
    """
    cvals = sp.symbols("c_1:4")
    eqs = [cj - cv for cj, cv in zip(rolling_constraints(), cvals)] + [
        forward_speed() - v,
        theta.diff(t) - w,
        alpha.diff(t) - a,
    ]
    sol = sp.solve(eqs, qd, dict=True)
    assert len(sol) == 1, "the speeds and constraint values should determine q' uniquely"
    qd_new = sp.Matrix([simp(sol[0][qdi]) for qdi in qd])
    S = qd_new.jacobian(sp.Matrix(s))
    S_c = qd_new.jacobian(sp.Matrix(cvals))
    assert simp(qd_new - S * sp.Matrix(s) - S_c * sp.Matrix(cvals)) == sp.zeros(6, 1)
    A = constraint_matrix()
    assert simp(A * S) == sp.zeros(3, 3) and simp(A * S_c) == sp.eye(3)
    return S, S_c


def speed_map():
    """``S(q)`` with ``q' = S(q) s`` on admissible motions, ``s = (v, theta_dot, alpha_dot)``."""
    return speed_basis()[0]


@lru_cache(maxsize=None)
def wheel_rates():
    """Inverse kinematics: wheel rates from ``(v, theta_dot)``, paper eq. (12)-(16) corrected.

    Derived: ``gamma_L' = (v - (d/2) theta_dot) / r``, ``gamma_R' = (v + (d/2) theta_dot) / r``.
    The paper's (15)-(16) print ``(x' + theta' d) / r`` for the left wheel and
    ``(x' - theta' d) / r`` for the right: the track appears as ``d`` instead of ``d/2``
    and the signs are swapped (a counter-clockwise turn needs the *right* wheel faster).
    """
    S = speed_map()
    qd_of_s = S * sp.Matrix(s)
    return simp(qd_of_s[4]), simp(qd_of_s[5])


__all__ = [
    "rot_y", "rot_z", "R_GB", "R_GC", "R_GWL", "R_GWR", "body_com_position",
    "wheel_centre_positions", "velocities", "angular_velocities", "rolling_constraints",
    "constraint_matrix", "forward_speed", "speed_basis", "speed_map", "wheel_rates", "x_C", "y_C", "q",
]

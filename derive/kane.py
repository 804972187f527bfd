"""A second, independent derivation with ``sympy.physics.mechanics.KanesMethod``.

Used only by the tests to prove :mod:`derive.lagrange`: it shares the parameter symbols
and nothing else (no Lagrangian, no constraint matrix, no projection). The geometry is
built with reference frames and points, the rolling constraints are the velocities of
the contact points, and Kane's equations give ``M_K u' = F_K`` for the independent speeds
``u = (v, theta_dot, alpha_dot)``.

Speeds: ``u1 = v`` (forward), ``u2 = theta_dot``, ``u3 = alpha_dot``; dependent
``u4`` (lateral speed of the axle midpoint), ``u5 = gamma_L'``, ``u6 = gamma_R'``.
"""

from functools import lru_cache

import sympy as sp
from sympy.physics import mechanics as me

from .symbols import (F_d, I_x, I_y, I_z, J, K, L, M, c, d, g, m, r, tau_L, tau_R, tau_d)


@lru_cache(maxsize=None)
def kane_model():
    """Build the model; returns ``(kane, frames_points, q, u_ind)``.

    ``frames_points`` is a dict of the frames and points (``N``, ``C``, ``B``, ``WL``,
    ``WR``, ``Bo`` body centre of mass, ``WLo``, ``WRo`` wheel centres, ``CL``, ``CR``
    contact points) for tests that check forces by Newton's laws.
    """
    xq, yq, th, al, gl, gr = me.dynamicsymbols("kx ky ktheta kalpha kgamma_L kgamma_R")
    u1, u2, u3, u4, u5, u6 = me.dynamicsymbols("ku1:7")

    N = me.ReferenceFrame("N")
    C = N.orientnew("C", "Axis", (th, N.z))
    B = C.orientnew("B", "Axis", (al, C.y))
    WL = C.orientnew("WL", "Axis", (gl, C.y))
    WR = C.orientnew("WR", "Axis", (gr, C.y))
    C.set_ang_vel(N, u2 * N.z)
    B.set_ang_vel(C, u3 * C.y)
    WL.set_ang_vel(C, u5 * C.y)
    WR.set_ang_vel(C, u6 * C.y)

    O = me.Point("O")
    O.set_vel(N, 0)
    P = O.locatenew("P", xq * N.x + yq * N.y)
    P.set_vel(N, u1 * C.x + u4 * C.y)
    Bo = P.locatenew("Bo", L * B.z)
    Bo.v2pt_theory(P, N, B)
    WLo = P.locatenew("WLo", d / 2 * C.y)
    WRo = P.locatenew("WRo", -d / 2 * C.y)
    WLo.v2pt_theory(P, N, C)
    WRo.v2pt_theory(P, N, C)
    CL = WLo.locatenew("CL", -r * C.z)
    CR = WRo.locatenew("CR", -r * C.z)
    CL.v2pt_theory(WLo, N, WL)
    CR.v2pt_theory(WRo, N, WR)

    vel_cons = [CL.vel(N).dot(C.x), CR.vel(N).dot(C.x), CL.vel(N).dot(C.y)]
    kd = [
        xq.diff() - P.vel(N).dot(N.x),
        yq.diff() - P.vel(N).dot(N.y),
        th.diff() - u2,
        al.diff() - u3,
        gl.diff() - u5,
        gr.diff() - u6,
    ]

    body = me.RigidBody("body", Bo, B, m, (me.inertia(B, I_x, I_y, I_z), Bo))
    wheel_L = me.RigidBody("wheel_L", WLo, WL, M, (me.inertia(WL, K, J, K), WLo))
    wheel_R = me.RigidBody("wheel_R", WRo, WR, M, (me.inertia(WR, K, J, K), WRo))

    fric_L = -c * (u5 - u3)
    fric_R = -c * (u6 - u3)
    loads = [
        (Bo, -m * g * N.z + F_d * C.x),
        (WLo, -M * g * N.z),
        (WRo, -M * g * N.z),
        (WL, (tau_L + fric_L) * C.y),
        (WR, (tau_R + fric_R) * C.y),
        (B, -(tau_L + fric_L + tau_R + fric_R) * C.y + tau_d * N.z),
    ]
    kane = me.KanesMethod(N, q_ind=[xq, yq, th, al, gl, gr], u_ind=[u1, u2, u3],
                          u_dependent=[u4, u5, u6], kd_eqs=kd, velocity_constraints=vel_cons)
    kane.kanes_equations([body, wheel_L, wheel_R], loads)
    frames_points = dict(N=N, C=C, B=B, WL=WL, WR=WR, P=P, Bo=Bo, WLo=WLo, WRo=WRo, CL=CL, CR=CR)
    return kane, frames_points, (xq, yq, th, al, gl, gr), (u1, u2, u3)


def kane_accelerations_function():
    """A NumPy function ``f(q1..q6, v, theta_dot, alpha_dot, tau_L, tau_R, F_d, tau_d, *p)``
    returning ``(M_K, F_K)`` with ``M_K u' = F_K`` for all six speeds (Kane's equations for
    the independent ones and the derivatives of the velocity constraints); the first
    three entries of the solution are ``(v', theta_ddot, alpha_ddot)``.

    The dependent speeds in ``F_K`` are replaced by their constraint solution
    ``u_dep = A_rs u_ind`` (lateral speed zero, wheel rates from rolling).
    """
    from .symbols import params

    kane, _, q, u_ind = kane_model()
    u_dep = kane.u[len(u_ind):]
    dep = dict(zip(u_dep, kane._Ars * sp.Matrix(u_ind)))
    Mk = kane.mass_matrix.xreplace(dep)
    Fk = kane.forcing.xreplace(dep)
    args = (*q, *u_ind, tau_L, tau_R, F_d, tau_d, *params)
    return sp.lambdify(args, [Mk, Fk], modules="numpy", cse=True)

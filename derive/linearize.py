"""Linearization about upright rest, paper eq. (53)-(57): ``A`` and ``B`` symbolic in the parameters.

The operating point is every state and input zero. The paper substitutes
``sin(alpha) ~ alpha``, ``cos(alpha) ~ 1`` (53)-(54) but keeps products of rates and
angles such as ``theta_dot^2 alpha`` in (55)-(57), which are not linear. Here the model is
the Jacobian of the nonlinear right-hand side ``f = (q-rates, M^-1 F)``: since ``F = 0``
at the operating point, ``d(M^-1 F)/dz = M^-1 dF/dz`` there, which keeps the
expressions small (PITFALLS.md: never differentiate a raw solve).
"""

from functools import lru_cache

import sympy as sp

from . import lagrange
from .symbols import INPUT, STATE


def state_space_of(Mm, F, inputs, simplify=sp.factor):
    """``A``, ``B`` of ``z' = (kinematic rates, M^-1 F)`` about upright rest, for any forcing.

    ``inputs`` are the plain input symbols (columns of ``B``); the operating point sets
    them and every state to zero. ``simplify`` is applied to every entry (``sp.factor``
    for the torque model, whose entries EQUATIONS.md prints; the motor model's many
    symbols make ``factor`` cost seconds where ``factor_terms`` is enough for code).
    """
    op = {**{s_: 0 for s_ in STATE}, **{u_: 0 for u_ in inputs}}
    assert F.xreplace(op) == sp.zeros(3, 1), "upright rest should be an equilibrium"
    M0 = Mm.xreplace(op)
    zs, us = sp.Matrix(STATE), sp.Matrix(inputs)
    kin_rows = lagrange.kinematic_rates()
    A = kin_rows.jacobian(zs).xreplace(op).col_join(M0.LUsolve(F.jacobian(zs).xreplace(op)))
    B = kin_rows.jacobian(us).xreplace(op).col_join(M0.LUsolve(F.jacobian(us).xreplace(op)))
    return A.applyfunc(simplify), B.applyfunc(simplify)


@lru_cache(maxsize=None)
def state_space():
    """``A`` (7x7) and ``B`` (7x4) of ``z' = A z + B w`` about upright rest, eq. (55)-(57) corrected.

    State order ``(x, y, theta, alpha, v, theta_dot, alpha_dot)``, inputs
    ``(tau_L, tau_R, F_d, tau_d)``.
    """
    return state_space_of(*lagrange.reduced_equations(), INPUT)

"""A geared DC motor per wheel, driven by a voltage: the motor-driven model (docs/conventions.md, "Motors").

What it models, per wheel: a permanent-magnet brushed DC motor whose stator is fixed to
the body and whose rotor drives the wheel through a gearbox of ratio ``n_g`` (rotor turns
per wheel turn, both relative to the body). The armature circuit is

.. math:: V = R_a i + L_a \\frac{di}{dt} + K_b \\omega_{rel}, \\qquad \\tau_{em} = K_t i,

with ``omega_rel = n_g (gamma' - alpha')`` the rotor's rate relative to the stator (the
standard DC-motor model, e.g. G. F. Franklin, J. D. Powell, A. Emami-Naeini, *Feedback
Control of Dynamic Systems*, Section 2.3, "Electromechanical systems"). The armature
inductance ``L_a`` is neglected, so ``i = (V - K_b n_g (gamma' - alpha')) / R_a``: the
electrical time constant ``L_a / R_a`` of the shipped example motor is well below the
1 ms control period (the README gives its value), and with it the current follows the
voltage within a fraction of a period; keeping ``i`` as a state would add two stiff poles
at ``-R_a / L_a`` for nothing the controller can see.

Into the Lagrangian of :mod:`derive.energy`, per wheel:

- the rotor's kinetic energy about its own axis, exactly (docs/conventions.md): its absolute
  spin rate is the body's rate about the axle plus ``n_g`` times the wheel's rate relative
  to the body, ``alpha' + n_g (gamma' - alpha')`` in the planar model, so
  ``T_m = J_m (alpha' + n_g (gamma' - alpha'))^2 / 2``. The rotor's mass and transverse
  inertia are part of the body's ``m, I_x, I_y, I_z``; ``J_m`` is not (it would count twice).
  The common approximation ``J_m (n_g (gamma' - alpha'))^2 / 2`` drops
  ``J_m alpha'^2 / 2 + J_m n_g alpha' (gamma' - alpha')`` (``generated/EQUATIONS.md``);
- the electromagnetic torque ``K_t i`` on the rotor and its reaction on the stator,
  through their virtual power ``K_t i n_g (gamma' - alpha')`` at frozen current: the
  wheel feels ``n_g K_t i`` relative to the body, the body the reaction;
- the viscous ``c`` of the torque model stays, as bearing and gear friction.

The torque model is untouched: the motor model is its residuals with the wheel torques
set to zero, plus the rotor's Euler-Lagrange terms, minus the electromagnetic generalized
forces; the same projection (:func:`derive.lagrange.reduce`), multiplier recovery and
normal-load model (:mod:`derive.loads`) then apply.
"""

from functools import lru_cache

import sympy as sp

from . import kinematics as kin
from . import lagrange, linearize, loads
from .symbols import (ACCEL, INPUT, MOTOR_INPUT, STATE, J_m, K_b, K_t, R_a, V_L, V_R, alpha, n_g, q, qd, s, t,
                      to_plain)

#: Frozen armature currents for the virtual power (replaced by the armature law afterwards).
_I_FROZEN = sp.symbols("i_L i_R", real=True)


def relative_rates(R_body, R_wheels, axle, simp):
    """Rate of each wheel relative to the body about the axle, ``(omega_W - omega_B) . axle``.

    In the planar model this is ``gamma' - alpha'``; :mod:`derive.loads` has it with roll.
    """
    w_body = kin.angular_velocity_G(R_body, simp)
    rel = [simp((kin.angular_velocity_G(R, simp) - w_body).dot(axle)) for R in R_wheels]
    return w_body, rel


def _rotor_energy(w_body, rel, axle):
    base = w_body.dot(axle)
    return sp.Rational(1, 2) * J_m * sum(sp.expand((base + n_g * rj) ** 2) for rj in rel)


def currents(rel):
    """Armature currents ``i = (V - K_b n_g rel) / R_a`` of the left and right motor (inductance neglected)."""
    return [(V - K_b * n_g * rj) / R_a for V, rj in zip((V_L, V_R), rel)]


def _electromagnetic_forces(rel, qd_all, simp):
    P = sum(K_t * i_j * n_g * rj for i_j, rj in zip(_I_FROZEN, rel))
    Q = sp.Matrix([sp.diff(P, qdi) for qdi in qd_all])
    return simp(Q.xreplace(dict(zip(_I_FROZEN, currents(rel)))))


def _euler_lagrange(T, coords, rates):
    return sp.Matrix([sp.diff(sp.diff(T, qdi), t) - sp.diff(T, qi) for qi, qdi in zip(coords, rates)])


@lru_cache(maxsize=None)
def _planar_rates():
    """Body angular velocity (G) and the wheels' relative rates ``gamma' - alpha'`` of the planar model."""
    return relative_rates(kin.R_GB, (kin.R_GWL, kin.R_GWR), kin.y_C, kin.simp)


@lru_cache(maxsize=None)
def rotor_energy():
    """``T_m`` of both rotors in the planar model, ``J_m (alpha' + n_g (gamma' - alpha'))^2 / 2`` each."""
    w_body, rel = _planar_rates()
    return _rotor_energy(w_body, rel, kin.y_C)


def rotor_energy_approximate():
    """The common approximation ``J_m (n_g (gamma' - alpha'))^2 / 2`` per rotor (for EQUATIONS.md only)."""
    _, rel = _planar_rates()
    return sp.Rational(1, 2) * J_m * sum(sp.expand((n_g * rj) ** 2) for rj in rel)


@lru_cache(maxsize=None)
def generalized_forces():
    """``Q_em`` over ``q = (x, y, alpha, theta, gamma_L, gamma_R)`` (planar)."""
    return _electromagnetic_forces(_planar_rates()[1], qd, kin.simp)


@lru_cache(maxsize=None)
def _extra_residuals():
    """What the motor adds to the torque model's ``E - Q`` (tau = 0): rotor terms minus ``Q_em``."""
    return kin.simp(_euler_lagrange(rotor_energy(), q, qd) - generalized_forces())


@lru_cache(maxsize=None)
def _extra_on_speeds():
    return lagrange.on_speeds(_extra_residuals())


def _torque_free(expr):
    """The torque model's result with its wheel torques set to zero (plain symbols)."""
    return expr.xreplace({INPUT[0]: 0, INPUT[1]: 0})


@lru_cache(maxsize=None)
def reduced_equations():
    """``M_m(alpha) s' = F_m`` of the motor-driven robot (plain symbols, inputs V_L, V_R, F_d, tau_d).

    The projection is linear: the torque model's ``M``, ``F`` (torques zero) plus the
    projection of the motor's extra residuals.
    """
    Mt, Ft = lagrange.reduced_equations()
    Me, Fe = lagrange.reduce(_extra_on_speeds())
    return (Mt + Me).applyfunc(sp.factor_terms), (_torque_free(Ft) + Fe).applyfunc(sp.factor_terms)


@lru_cache(maxsize=None)
def accelerations():
    """``(v', theta_ddot, alpha_ddot)`` of the motor-driven robot."""
    Mm, F = reduced_equations()
    return Mm.LUsolve(F)


def rhs():
    """The 7 state derivatives of the motor-driven robot (kinematic rates, then accelerations)."""
    return lagrange.kinematic_rates().col_join(accelerations())


@lru_cache(maxsize=None)
def constraint_forces():
    """Traction left, right and lateral force [N] (the multipliers), accelerations free.

    Linear in the residuals: the torque model's (torques zero) plus the motor's extra terms.
    """
    extra = lagrange.multipliers(_extra_on_speeds())
    return (_torque_free(lagrange.constraint_forces()) + extra).applyfunc(sp.factor_terms)


@lru_cache(maxsize=None)
def ground_forces():
    """The five ground multipliers of :mod:`derive.loads` with the motors: rotor energy and ``Q_em``
    with heave and roll freed (a spinning rotor under yaw loads one wheel more, as a wheel does).

    Linear in the residuals: the torque model's (torques zero) plus the motors' extra terms.
    """
    G = loads.geometry()
    wheels = (G["R_WL"], G["R_WR"])
    w_body, rel = relative_rates(G["R_B"], wheels, G["y_C"], loads.simp)
    T_m = loads.simp(_rotor_energy(w_body, rel, G["y_C"]))
    Q_em = _electromagnetic_forces(rel, loads.QD8, loads.simp)
    extra = loads.multipliers_on_ground(loads.on_ground(loads.euler_lagrange_of(T_m) - Q_em))
    return (_torque_free(loads.ground_forces()) + extra).applyfunc(sp.factor_terms)


def wheel_loads():
    """``(N_L, N_R)`` [N] of the motor-driven robot, accelerations free."""
    lam = ground_forces()
    return lam[3], lam[4]


@lru_cache(maxsize=None)
def mechanical_energy():
    """``T + V + T_m`` in the plain state symbols."""
    S = kin.speed_map()
    T_m = rotor_energy().xreplace(dict(zip(qd, S * sp.Matrix(s))))
    return sp.factor_terms(lagrange.mechanical_energy() + to_plain(kin.simp(T_m)))


@lru_cache(maxsize=None)
def outputs():
    """Armature currents and the electromagnetic torque referred to each wheel, plain symbols.

    ``(i_L, i_R, n_g K_t i_L, n_g K_t i_R)``: the wheel torques are those the torque model's
    ``tau_L, tau_R`` would be with ``J_m = 0`` (the rotor's inertia takes its share of them
    otherwise).
    """
    S = kin.speed_map()
    qd_s = S * sp.Matrix(s)
    rel = [to_plain(qd_s[4] - qd_s[2]), to_plain(qd_s[5] - qd_s[2])]
    assert q[2] == alpha
    i = [sp.factor_terms(e.xreplace({V_L: MOTOR_INPUT[0], V_R: MOTOR_INPUT[1]})) for e in currents(rel)]
    i = [to_plain(e) for e in i]
    return tuple(i) + tuple(n_g * K_t * ij for ij in i)


@lru_cache(maxsize=None)
def state_space():
    """``A`` (7x7), ``B`` (7x4, inputs V_L, V_R, F_d, tau_d) about upright rest."""
    return linearize.state_space_of(*reduced_equations(), MOTOR_INPUT, simplify=sp.factor_terms)


__all__ = ["rotor_energy", "rotor_energy_approximate", "generalized_forces", "reduced_equations",
           "accelerations", "rhs", "constraint_forces", "ground_forces", "wheel_loads",
           "mechanical_energy", "outputs", "state_space", "currents", "ACCEL", "STATE"]

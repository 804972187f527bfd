"""Printer of ``generated/EQUATIONS.md``: every derived equation in LaTeX, numbered as the
paper numbers it, then the errata table of :mod:`derive.errata`."""

import sympy as sp
from sympy.physics.vector.printing import vlatex

from .. import energy, forces, imu, kinematics, lagrange, linearize, loads, motor
from ..errata import ERRATA
from ..symbols import ACCEL, INPUT, MOTOR_INPUT, STATE, J_m, n_g, qd, s, to_plain
from .common import banner_lines

_NAMES = {
    STATE[2]: r"\theta", STATE[3]: r"\alpha", STATE[5]: r"\dot{\theta}", STATE[6]: r"\dot{\alpha}",
    ACCEL[0]: r"\dot{v}", ACCEL[1]: r"\ddot{\theta}", ACCEL[2]: r"\ddot{\alpha}",
    INPUT[0]: r"\tau_L", INPUT[1]: r"\tau_R", INPUT[2]: r"F_d", INPUT[3]: r"\tau_d",
    MOTOR_INPUT[0]: r"V_L", MOTOR_INPUT[1]: r"V_R",
    sp.Symbol("I_x", positive=True): r"I_x", sp.Symbol("I_y", positive=True): r"I_y",
    sp.Symbol("I_z", positive=True): r"I_z",
}


def _tex(expr):
    """LaTeX of a time-function expression (dots for rates) or a plain-symbol one."""
    return vlatex(expr, symbol_names=_NAMES)


def _eq(lhs, rhs, number):
    return f"$$ {lhs} = {_tex(rhs)} \\tag{{{number}}} $$"


def render():
    vb, vL, vR = kinematics.velocities()
    wb, wL, wR = kinematics.angular_velocities()
    # Wheels in C (rotate W components back by the spin angle), as the paper's (26)-(27).
    wL_C = kinematics.simp(kinematics.rot_y(kinematics.q[4]) * wL)
    wR_C = kinematics.simp(kinematics.rot_y(kinematics.q[5]) * wR)
    cons = kinematics.rolling_constraints()
    gl, gr = kinematics.wheel_rates()
    Q = forces.generalized_forces()
    E = lagrange.euler_lagrange_residuals()
    Amat = kinematics.constraint_matrix()
    lam = sp.Matrix(sp.symbols("lambda_1:4"))
    Mm, F = lagrange.reduced_equations()
    lamf = lagrange.constraint_forces()
    A, B = linearize.state_space()

    out = ["<!--"] + banner_lines("EQUATIONS.md: the derived equations and the errata of the paper.") + ["-->", ""]
    out += [
        "# Derived equations of motion",
        "",
        "Numbered as the paper numbers them; every expression below is printed by SymPy from",
        "the derivation in `derive/` (see the README's NOTATION). $\\theta$ is yaw, $\\alpha$",
        "pitch, $v$ the forward speed, $\\gamma_{L,R}$ the wheel angles; $\\tau_{L,R}$ the motor",
        "torques, $F_d$, $\\tau_d$ the disturbances. Where a printed equation differs, see the",
        "errata at the end.",
        "",
        "## Kinematics",
        "",
        _eq(r"P_b", kinematics.body_com_position(), 3),
        _eq(r"P_L", kinematics.wheel_centre_positions()[0], 4),
        _eq(r"P_R", kinematics.wheel_centre_positions()[1], 5),
        "",
        "Rolling without slip (forward velocity of each contact point zero) and no lateral slip:",
        "",
        f"$$ {_tex(cons[0])} = 0 \\tag{{8}} $$",
        f"$$ {_tex(cons[1])} = 0 \\tag{{9}} $$",
        _eq("v", kinematics.forward_speed(), 10),
        f"$$ {_tex(cons[2])} = 0 \\tag{{11}} $$",
        "",
        "Inverse kinematics (wheel rates from the forward speed and yaw rate):",
        "",
        _eq(r"\dot{\gamma}_L", gl, 15),
        _eq(r"\dot{\gamma}_R", gr, 16),
        "",
        "Velocities in G and angular velocities (body in B, wheels in C):",
        "",
        _eq(r"\vec v_b", vb, 22),
        _eq(r"\vec v_L", vL, 23),
        _eq(r"\vec v_R", vR, 24),
        _eq(r"\vec\omega_b^B", wb, 25),
        _eq(r"\vec\omega_L^C", wL_C, 26),
        _eq(r"\vec\omega_R^C", wR_C, 27),
        "",
        "## Energies and Lagrangian",
        "",
        _eq("T_{trans}", kinematics.simp(energy.translational_energy()), 28),
        _eq("T_{rot}", kinematics.simp(energy.rotational_energy()), 29),
        _eq("V", energy.potential_energy(), 30),
        _eq(r"\mathcal{L}", energy.lagrangian(), 31),
        "",
        "## Generalized forces and constraints",
        "",
        "Over $q = (x_c, y_c, \\alpha, \\theta, \\gamma_L, \\gamma_R)$ (eq. 32):",
        "",
        _eq("Q", Q, "34-39"),
        _eq("a_{j,i}", Amat, "41-43"),
        "",
        "## Euler-Lagrange equations with multipliers",
        "",
        "$\\frac{d}{dt}\\frac{\\partial\\mathcal L}{\\partial\\dot q_i} - \\frac{\\partial\\mathcal L}"
        "{\\partial q_i} - Q_i = \\sum_j \\lambda_j a_{j,i}$ (33, 40), row by row:",
        "",
    ]
    rhs_lam = Amat.T * lam
    # Rows follow q (derive.symbols), the paper's order: x_c, y_c, alpha, theta, gamma_L, gamma_R.
    for i, num in enumerate(("44", "45", "46", "47", "48", "49")):
        out.append(f"$$ {_tex(E[i])} = {_tex(rhs_lam[i])} \\tag{{{num}}} $$")
    out += [
        "",
        "## Reduced equations (multipliers eliminated)",
        "",
        "Projecting on the admissible velocities $\\dot q = S(q)\\,(v, \\dot\\theta, \\dot\\alpha)$ gives",
        "$M(\\alpha)\\,(\\dot v, \\ddot\\theta, \\ddot\\alpha)^T = F$, the paper's (50)-(52):",
        "",
    ]
    sd = sp.Matrix(ACCEL)
    rows = Mm * sd
    for i, num in enumerate(("50", "52", "51")):
        out.append(f"$$ {_tex(rows[i])} = {_tex(F[i])} \\tag{{{num}}} $$")
    out += [
        "",
        "with $\\dot x_c = v\\cos\\theta$, $\\dot y_c = v\\sin\\theta$.",
        "",
        "The multipliers (ground forces on the wheels: traction left, traction right along",
        "$x_C$, lateral along $y_C$ for both wheels) on the solution:",
        "",
    ]
    for i in range(3):
        out.append(f"$$ \\lambda_{i + 1} = {_tex(lamf[i])} $$")
    N_L, N_R = loads.wheel_loads()
    out += [
        "",
        "Normal loads (upward ground force on each wheel; `derive/loads.py` frees the chassis",
        "heave $z$ and roll $\\phi$ and holds them with $z \\pm \\tfrac{d}{2}\\sin\\phi + r(1 - \\cos\\phi) = 0$;",
        "the paper has none):",
        "",
        f"$$ N_L = {_tex(N_L)} $$",
        f"$$ N_R = {_tex(N_R)} $$",
        "",
        "## Linearization about upright rest",
        "",
        "State $(x, y, \\theta, \\alpha, v, \\dot\\theta, \\dot\\alpha)$, inputs"
        " $(\\tau_L, \\tau_R, F_d, \\tau_d)$; the paper's (55)-(57):",
        "",
        f"$$ A = {_tex(A)} $$",
        "",
        f"$$ B = {_tex(B)} \\tag{{55-57}} $$",
        "",
        *_motor_section(),
        *_imu_section(),
        "# Errata of the printed equations (1)-(57)",
        "",
        "Kind: *typo* is a misprint the paper's own geometry contradicts; *dynamics* means the",
        "printed form, taken as it stands, changes the model. Equations not listed agree.",
        "",
        "| eq. | printed | derived | kind |",
        "|---|---|---|---|",
    ]
    for num, printed, derived, kind in ERRATA:
        out.append(f"| {num} | {printed} | {derived} | {kind} |")
    out.append("")
    return "\n".join(out)


def _imu_section():
    """The IMU readings (derive/imu.py); the paper has no sensors."""
    r = imu.readings()
    return [
        "## The IMU on the body axis (derive/imu.py; not in the paper)",
        "",
        "At height $h$ above the axle, axes of the body frame B; gyro $\\omega_B$ (eq. 25), accelerometer",
        "the specific force $R_{GB}^T (\\ddot p + g\\,z_G)$ with $p = (x_c, y_c, 0) + R_{GB} (0, 0, h)$,",
        "differentiated along an admissible motion ($\\dot v$, $\\ddot\\theta$, $\\ddot\\alpha$ from either model):",
        "",
        f"$$ \\omega_B = {_tex(sp.Matrix(r[:3]))} $$",
        "",
        f"$$ f_B = {_tex(sp.Matrix(r[3:]))} $$",
        "",
    ]


def _motor_section():
    """The motor-driven model (derive/motor.py); the paper has none."""
    T_m = kinematics.simp(motor.rotor_energy())
    dropped = kinematics.simp(T_m - motor.rotor_energy_approximate())
    Q_em = motor.generalized_forces()
    Mm, F = motor.reduced_equations()
    Mt, Ft = lagrange.reduced_equations()
    S = kinematics.speed_map()
    T_approx_s = to_speeds(motor.rotor_energy_approximate(), S)
    M_approx = sp.hessian(T_approx_s, sp.Matrix(STATE[4:]))
    dM = (Mm - Mt - M_approx).applyfunc(sp.factor)
    rows = Mm * sp.Matrix(ACCEL)
    out = [
        "## The motor-driven model (`derive/motor.py`; the paper has none)",
        "",
        "Per wheel a DC motor: stator on the body, rotor geared to the wheel ($n_g$ rotor turns per",
        "wheel turn relative to the body), current $i = (V - K_b n_g(\\dot\\gamma - \\dot\\alpha))/R_a$",
        "(armature inductance neglected), torque $K_t i$ on the rotor, its reaction on the stator. The",
        "rotors' kinetic energy about their own axes (spin rate $\\dot\\alpha + n_g(\\dot\\gamma - \\dot\\alpha)$):",
        "",
        f"$$ T_m = {_tex(T_m)} $$",
        "",
        "The common approximation takes the spin rate as $n_g(\\dot\\gamma - \\dot\\alpha)$; it drops",
        "",
        f"$$ T_m - T_m^{{approx}} = {_tex(dropped)} $$",
        "",
        "the stator's own turning with the body: the rotors' share of the pitch inertia and a",
        "pitch-wheel coupling, smaller than the kept terms by a factor of about $2/n_g$. In the reduced mass",
        "matrix (rows and columns $v, \\dot\\theta, \\dot\\alpha$) it drops",
        "",
        f"$$ \\Delta M = {_tex(dM)} $$",
        "",
        "Generalized forces of the electromagnetic torques (virtual power $K_t i\\, n_g(\\dot\\gamma - \\dot\\alpha)$",
        "at frozen current), over $q = (x_c, y_c, \\alpha, \\theta, \\gamma_L, \\gamma_R)$; the viscous $c$",
        "stays as bearing and gear friction:",
        "",
        f"$$ Q_{{em}} = {_tex(Q_em)} $$",
        "",
        "Reduced equations with voltage inputs $(V_L, V_R, F_d, \\tau_d)$:",
        "",
    ]
    for i, name in enumerate(("v", "\\theta", "\\alpha")):
        out.append(f"$$ {_tex(rows[i])} = {_tex(F[i])} \\quad ({name}) $$")
    out += [
        "",
        "With $J_m = 0$ these are the torque model's with $\\tau_{L,R} = n_g K_t i_{L,R}$; $J_m$ adds",
        f"${_tex((Mm - Mt).applyfunc(sp.factor))}$ to $M$.",
        "",
    ]
    assert (Mm - Mt).xreplace({J_m: 0}) == sp.zeros(3, 3) and n_g in Mm.free_symbols
    return out


def to_speeds(expr, S):
    """An expression of the coordinate rates on the admissible speeds (plain symbols)."""
    return to_plain(kinematics.simp(sp.sympify(expr).xreplace(dict(zip(qd, S * sp.Matrix(s))))))

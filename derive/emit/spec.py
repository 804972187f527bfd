"""What generated/ contains: one list of functions that every printer emits alike.

Each :class:`Function` names its argument groups (the arrays of the generated
signatures, documented index by index) and its outputs (expressions in the plain symbols
of :mod:`derive.symbols`).
"""

from dataclasses import dataclass

import sympy as sp

from twddr_gen.params import MOTOR_DOCS, MOTOR_NAMES, PARAM_DOCS, PARAM_NAMES

from .. import imu, kinematics, lagrange, linearize, loads, motor
from ..symbols import ACCEL, INPUT, MOTOR_INPUT, STATE, motor_params, params, to_plain


@dataclass(frozen=True)
class ArgGroup:
    """One array argument: its name, its symbols and one doc line per index."""

    name: str
    symbols: tuple
    docs: tuple


@dataclass(frozen=True)
class Function:
    name: str
    summary: str
    args: tuple
    outputs: tuple          # expressions, row-major for matrices
    shape: tuple            # output shape, () for a scalar
    out_docs: tuple         # one line per output index (or per row for matrices)


@dataclass(frozen=True)
class Prepared:
    """Functions of one model that a simulator calls at every step, C only, sharing one table of
    parameter-only constants (:mod:`derive.emit.hoist`): ``twddr_<prefix>constants`` computes the
    table from ``const_args`` once per run; each function takes it in their place. They compute what
    the plain functions of the same names without ``_k`` compute (tests/test_generated_c.py)."""

    prefix: str             # "" (torque model) or "motor_"
    const_args: tuple       # the argument groups the constants replace
    functions: tuple        # Function, args without const_args; outputs in the plain symbols


STATE_ARG = ArgGroup("state", STATE, (
    "x, axle midpoint x in G [m]",
    "y, axle midpoint y in G [m]",
    "theta, yaw, counter-clockwise from global x [rad]",
    "alpha, pitch, > 0 tilts the body forward [rad]",
    "v, forward speed along the heading [m/s]",
    "theta_dot, yaw rate [rad/s]",
    "alpha_dot, pitch rate [rad/s]",
))
INPUT_ARG = ArgGroup("inputs", INPUT, (
    "tau_L, left motor torque on the wheel about y_C [N m]",
    "tau_R, right motor torque on the wheel about y_C [N m]",
    "F_d, disturbance force along the heading at the body centre of mass [N]",
    "tau_d, disturbance torque about the vertical on the body [N m]",
))
PARAM_ARG = ArgGroup("p", params, tuple(f"{n}, {PARAM_DOCS[n]}" for n in PARAM_NAMES))
VOLTAGE_ARG = ArgGroup("inputs", MOTOR_INPUT, (
    "V_L, left motor armature voltage [V]",
    "V_R, right motor armature voltage [V]",
    "F_d, disturbance force along the heading at the body centre of mass [N]",
    "tau_d, disturbance torque about the vertical on the body [N m]",
))
MOTOR_ARG = ArgGroup("motor", motor_params, tuple(f"{n}, {MOTOR_DOCS[n]}" for n in MOTOR_NAMES))
SPEEDS_ARG = ArgGroup("speeds", (STATE[4], STATE[5]), (
    "v, forward speed along the heading [m/s]",
    "theta_dot, yaw rate [rad/s]",
))

STATE_DOT_DOCS = tuple(f"d/dt {d.split(',')[0]}" for d in STATE_ARG.docs)
#: The state's time derivative as an argument (the IMU readings use its last three
#: entries, the accelerations; the first four follow from the state on an admissible motion).
STATE_DOT_ARG = ArgGroup("state_dot", tuple(sp.Symbol(f"d_{n}", real=True) for n in ("x", "y", "theta", "alpha"))
                         + ACCEL, STATE_DOT_DOCS[:4] + (
    "v_dot, forward acceleration [m/s^2]",
    "theta_ddot, yaw acceleration [rad/s^2]",
    "alpha_ddot, pitch acceleration [rad/s^2]",
))
ACCEL_ARG = ArgGroup("accel", ACCEL, (
    "v_dot, forward acceleration [m/s^2]",
    "theta_ddot, yaw acceleration [rad/s^2]",
    "alpha_ddot, pitch acceleration [rad/s^2]",
))
IMU_ARG = ArgGroup("imu", (imu.h,), ("h, height of the IMU on the body axis above the axle [m]",))
ACCEL_DOCS = ("v_dot, forward acceleration [m/s^2]", "theta_ddot, yaw acceleration [rad/s^2]",
              "alpha_ddot, pitch acceleration [rad/s^2]")
FORCE_DOCS = (
    "traction force of the ground on the left wheel along x_C [N] (lambda_1)",
    "traction force of the ground on the right wheel along x_C [N] (lambda_2)",
    "lateral force of the ground on both wheels together along y_C [N] (lambda_3)",
)


def functions():
    """The functions of the generated model, in the order they are printed."""
    acc = lagrange.accelerations()
    Mm, F = lagrange.reduced_equations()
    lam = lagrange.constraint_forces().xreplace(dict(zip(ACCEL, acc)))
    N_L, N_R = (e.xreplace(dict(zip(ACCEL, acc))) for e in loads.wheel_loads())
    A, B = linearize.state_space()
    wl, wr = kinematics.wheel_rates()
    wheel = [to_plain(wl), to_plain(wr)]
    S, I, P = STATE_ARG, INPUT_ARG, PARAM_ARG
    return (torque_functions(acc, Mm, F, lam, N_L, N_R, A, B, wheel, S, I, P) + motor_functions()
            + sensor_functions())


#: Steps between refreshes (from libm) of the sines and cosines a caller of the C RK4 step
#: ``twddr_rk4_step_k`` carries: each step turns them by its increments; 256 turns keep them within
#: a few 1e-15 of libm's (measured 2.2e-15; tests/test_generated_c.py bounds it at 1e-14), where
#: 100,000 without a refresh drift to ~5e-14. ``TWDDR_TRIG_REFRESH`` in C, ``TRIG_REFRESH`` in the
#: generated Python module.
TRIG_REFRESH = 256

#: The sines and cosines of the state's two angles, which the RK4 step of the prepared functions
#: carries from stage to stage (derive/emit/c_module.py) instead of calling libm at each stage.
TRIG_ARG = ArgGroup("trig", tuple(sp.Symbol(n, real=True) for n in ("sin_alpha", "cos_alpha", "sin_theta",
                                                                     "cos_theta")), (
    "sin(alpha) of the state's pitch",
    "cos(alpha)",
    "sin(theta) of the state's yaw",
    "cos(theta)",
))


def with_trig(exprs):
    """``exprs`` with ``sin``/``cos`` of the state's angles replaced by :data:`TRIG_ARG`'s symbols;
    refuses an expression in which an angle appears otherwise (``sin(2*alpha)``, ``tan``)."""
    alpha, theta = STATE[3], STATE[2]
    rep = dict(zip((sp.sin(alpha), sp.cos(alpha), sp.sin(theta), sp.cos(theta)), TRIG_ARG.symbols))
    out = tuple(sp.sympify(e).xreplace(rep) for e in exprs)
    for e in out:
        left = e.free_symbols & {alpha, theta}
        if left:
            raise ValueError(f"{sorted(map(str, left))} outside sin/cos in a prepared function: {e}")
    return out


REACTION_DOCS = FORCE_DOCS + (
    "N_L, upward force of the ground on the left wheel [N]",
    "N_R, upward force of the ground on the right wheel [N]",
)


def prepared():
    """The per-step functions of both models with their constants hoisted (:class:`Prepared`).

    ``rhs_k`` is ``rhs`` with the sines and cosines of the state's angles given (:data:`TRIG_ARG`);
    ``reactions_k`` gives the ground forces and the wheel loads from the
    state, the *accelerations* and the inputs (the multipliers of derive/lagrange.py and
    derive/loads.py before the accelerations are substituted: no mass-matrix solve, so a
    simulator that already has the accelerations, the first stage of its RK4 step, pays
    little for them).
    """
    lam = tuple(lagrange.constraint_forces())
    m_lam = tuple(motor.constraint_forces())
    S, I, V, P, Mo, A = STATE_ARG, INPUT_ARG, VOLTAGE_ARG, PARAM_ARG, MOTOR_ARG, ACCEL_ARG
    return (
        Prepared("", (P,), (
            Function("rhs_k", "twddr_rhs with the constants of twddr_constants and the state's sines and cosines.",
                     (S, TRIG_ARG, I), with_trig(lagrange.rhs()), (7,), STATE_DOT_DOCS),
            Function("reactions_k", "Ground forces and wheel loads (twddr_constraint_forces, twddr_wheel_loads) "
                     "from the state, its sines and cosines, its accelerations and the inputs.", (S, TRIG_ARG, A, I),
                     with_trig(lam + tuple(loads.wheel_loads())), (5,), REACTION_DOCS),
        )),
        Prepared("motor_", (P, Mo), (
            Function("motor_rhs_k", "twddr_motor_rhs with the constants of twddr_motor_constants and the state's "
                     "sines and cosines.", (S, TRIG_ARG, V), with_trig(motor.rhs()), (7,), STATE_DOT_DOCS),
            Function("motor_reactions_k", "Ground forces and wheel loads of the motor-driven model "
                     "(twddr_motor_constraint_forces, twddr_motor_wheel_loads) from the state, its sines and "
                     "cosines, its accelerations and the voltages.", (S, TRIG_ARG, A, V),
                     with_trig(m_lam + tuple(motor.wheel_loads())), (5,), REACTION_DOCS),
        )),
    )


def sensor_functions():
    """The IMU (derive/imu.py): readings from the state and its derivative, for either model."""
    return (
        Function("imu_readings", "Noiseless IMU readings: gyro (body angular velocity in B) and accelerometer "
                 "(specific force in B) of an IMU on the body axis at height h (derive/imu.py).",
                 (STATE_ARG, STATE_DOT_ARG, PARAM_ARG, IMU_ARG), imu.readings(), (6,),
                 ("gyro_x, body angular velocity about x_B [rad/s]",
                  "gyro_y, body angular velocity about y_B [rad/s]",
                  "gyro_z, body angular velocity about z_B [rad/s]",
                  "accel_x, specific force along x_B [m/s^2]",
                  "accel_y, specific force along y_B [m/s^2]",
                  "accel_z, specific force along z_B [m/s^2]")),
    )


def motor_functions():
    """The motor-driven model (derive/motor.py): inputs V_L, V_R, F_d, tau_d, and the motor vector."""
    acc = motor.accelerations()
    on_solution = dict(zip(ACCEL, acc))
    lam = motor.constraint_forces().xreplace(on_solution)
    N_L, N_R = (e.xreplace(on_solution) for e in motor.wheel_loads())
    A, B = motor.state_space()
    S, V, P, Mo = STATE_ARG, VOLTAGE_ARG, PARAM_ARG, MOTOR_ARG
    return (
        Function("motor_rhs", "State derivative of the motor-driven model (voltage inputs, derive/motor.py).",
                 (S, V, P, Mo), tuple(motor.rhs()), (7,), STATE_DOT_DOCS),
        Function("motor_accelerations", "Accelerations (v', theta_ddot, alpha_ddot) of the motor-driven model.",
                 (S, V, P, Mo), tuple(acc), (3,), ACCEL_DOCS),
        Function("motor_constraint_forces", "Ground forces on the wheels of the motor-driven model.",
                 (S, V, P, Mo), tuple(lam), (3,), FORCE_DOCS),
        Function("motor_wheel_loads", "Normal loads on the wheels of the motor-driven model: < 0 means the wheel lifts.",
                 (S, V, P, Mo), (N_L, N_R), (2,),
                 ("N_L, upward force of the ground on the left wheel [N]",
                  "N_R, upward force of the ground on the right wheel [N]")),
        Function("motor_outputs", "Armature currents and the electromagnetic torque referred to each wheel.",
                 (S, V, P, Mo), motor.outputs(), (4,),
                 ("i_L, left armature current [A]", "i_R, right armature current [A]",
                  "tau_L, n_g K_t i_L, left motor torque at the wheel relative to the body [N m]",
                  "tau_R, n_g K_t i_R, right motor torque at the wheel relative to the body [N m]")),
        Function("motor_energy", "Mechanical energy T + V + rotor energy [J] of the motor-driven model.",
                 (S, P, Mo), (motor.mechanical_energy(),), (), ("T + V + T_m [J]",)),
        Function("motor_linear_a", "A of the motor-driven model linearized about upright rest, row-major 7x7.",
                 (P, Mo), tuple(A), (7, 7), ("rows: d/dt of the states; columns: the states",)),
        Function("motor_linear_b", "B of the motor-driven model about upright rest, row-major 7x4 (V_L, V_R, F_d, tau_d).",
                 (P, Mo), tuple(B), (7, 4), ("rows: d/dt of the states; columns: the inputs",)),
    )


def torque_functions(acc, Mm, F, lam, N_L, N_R, A, B, wheel, S, I, P):
    """The torque model's functions (inputs tau_L, tau_R, F_d, tau_d); unchanged by the motor model."""
    return (
        Function("rhs", "State derivative f(state, inputs) of the nonlinear model, eq. (50)-(52) corrected.",
                 (S, I, P), tuple(lagrange.rhs()), (7,), STATE_DOT_DOCS),
        Function("accelerations", "Accelerations (v', theta_ddot, alpha_ddot) solved from M s' = F.",
                 (S, I, P), tuple(acc), (3,), ACCEL_DOCS),
        Function("constraint_forces", "Lagrange multipliers: the ground's forces on the wheels.",
                 (S, I, P), tuple(lam), (3,), FORCE_DOCS),
        Function("wheel_loads", "Normal loads on the wheels (derive/loads.py): < 0 means the wheel lifts.",
                 (S, I, P), (N_L, N_R), (2,),
                 ("N_L, upward force of the ground on the left wheel [N]",
                  "N_R, upward force of the ground on the right wheel [N]")),
        Function("mass_matrix", "Reduced mass matrix M(alpha) of M s' = F, row-major 3x3.",
                 (S, P), tuple(Mm), (3, 3), ("rows and columns: v, theta_dot, alpha_dot",)),
        Function("forcing", "Reduced forcing F of M s' = F.",
                 (S, I, P), tuple(F), (3,), ("v row [N]", "theta_dot row [N m]", "alpha_dot row [N m]")),
        Function("energy", "Mechanical energy T + V [J] (potential zero at the axle height).",
                 (S, P), (lagrange.mechanical_energy(),), (), ("T + V [J]",)),
        Function("linear_a", "A of the linearization about upright rest, row-major 7x7, eq. (55)-(57) corrected.",
                 (P,), tuple(A), (7, 7), ("rows: d/dt of the states; columns: the states",)),
        Function("linear_b", "B of the linearization about upright rest, row-major 7x4.",
                 (P,), tuple(B), (7, 4), ("rows: d/dt of the states; columns: the inputs",)),
        Function("wheel_rates", "Inverse kinematics: wheel spin rates from (v, theta_dot), eq. (15)-(16) corrected.",
                 (SPEEDS_ARG, P), tuple(wheel), (2,),
                 ("gamma_L', left wheel spin rate [rad/s]", "gamma_R', right wheel spin rate [rad/s]")),
    )

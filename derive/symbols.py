"""Every symbol of the derivation, defined once.

NOTATION (see the README):

- ``q = (x, y, alpha, theta, gamma_L, gamma_R)``: generalized coordinates in the order of
  the paper's eq. (32) (which prints the wheel *rates* by mistake), functions of time
  ``t``. So ``Q``, the Euler-Lagrange equations and the columns of ``a_{j,i}`` are
  numbered as the paper numbers them: (36)/(46) pitch, (37)/(47) yaw. The runtime state
  vector :data:`STATE` keeps its own order, yaw before pitch (docs/conventions.md).
- ``qd``: their time derivatives; ``qdd``: second derivatives.
- ``s = (v, theta_dot, alpha_dot)``: the independent speeds (forward speed along the
  heading, yaw rate, pitch rate). SymPy's mechanics calls them ``u``; here ``u`` is
  reserved for the paper's ``u = tau_L + tau_R``.
- ``sd``: their time derivatives, the accelerations the model solves for.
- ``inputs = (tau_L, tau_R, F_d, tau_d)``.
- ``params``: one ``Symbol`` per name of ``twddr_gen.params.PARAM_NAMES``, in that order.
- ``motor_inputs = (V_L, V_R, F_d, tau_d)`` and ``motor_params`` (``twddr_gen.params.MOTOR_NAMES``):
  the motor-driven model of :mod:`derive.motor`.

For code generation the time functions are replaced by the plain symbols of
:data:`STATE`, :data:`INPUT` and :data:`ACCEL` (:func:`to_plain`).
"""

import sympy as sp
from sympy.physics.mechanics import dynamicsymbols

from twddr_gen.params import MOTOR_NAMES, PARAM_NAMES

t = dynamicsymbols._t  # the time symbol dynamicsymbols depend on

# Generalized coordinates and their rates (functions of t), in the paper's order (eq. 32).
x, y, theta, alpha, gamma_L, gamma_R = dynamicsymbols("x y theta alpha gamma_L gamma_R", real=True)
q = (x, y, alpha, theta, gamma_L, gamma_R)
qd = tuple(qi.diff(t) for qi in q)
qdd = tuple(qi.diff(t, 2) for qi in q)

# Independent speeds (functions of t).
v, w, a = dynamicsymbols("v theta_dot alpha_dot", real=True)
s = (v, w, a)
sd = tuple(si.diff(t) for si in s)

# Inputs (functions of t, as SymPy's mechanics expects).
tau_L, tau_R, F_d, tau_d = dynamicsymbols("tau_L tau_R F_d tau_d", real=True)
inputs = (tau_L, tau_R, F_d, tau_d)

# Parameters, in the order of the generated parameter vector p.
params = tuple(sp.Symbol(n, positive=True) for n in PARAM_NAMES)
m, M, g, L, I_x, I_y, I_z, K, J, c, d, r = params

# The motor-driven model (derive/motor.py): armature voltages replace the wheel torques;
# motor constants in the order of the generated motor vector (J_m may be 0).
V_L, V_R = dynamicsymbols("V_L V_R", real=True)
motor_inputs = (V_L, V_R, F_d, tau_d)
motor_params = tuple(sp.Symbol(n, nonnegative=True) if n == "J_m" else sp.Symbol(n, positive=True)
                     for n in MOTOR_NAMES)
K_t, K_b, R_a, n_g, J_m, V_max = motor_params

# Plain symbols for generated code: the runtime state vector, inputs, accelerations.
STATE_NAMES = ("x", "y", "theta", "alpha", "v", "theta_dot", "alpha_dot")
INPUT_NAMES = ("tau_L", "tau_R", "F_d", "tau_d")
ACCEL_NAMES = ("v_dot", "theta_ddot", "alpha_ddot")
STATE = tuple(sp.Symbol(n, real=True) for n in STATE_NAMES)
INPUT = tuple(sp.Symbol(n, real=True) for n in INPUT_NAMES)
ACCEL = tuple(sp.Symbol(n, real=True) for n in ACCEL_NAMES)
MOTOR_INPUT_NAMES = ("V_L", "V_R", "F_d", "tau_d")
MOTOR_INPUT = tuple(sp.Symbol(n, real=True) for n in MOTOR_INPUT_NAMES[:2]) + INPUT[2:]

_PLAIN = dict(
    zip(sd + (x, y, theta, alpha, v, w, a) + inputs + (V_L, V_R), ACCEL + STATE + INPUT + MOTOR_INPUT[:2])
)


def to_plain(expr):
    """Replace time functions by the plain symbols of generated code (accelerations first)."""
    return sp.sympify(expr).xreplace(_PLAIN)

"""The generated model, loaded and checked: NumPy functions, python-control systems, C fast path.

This module never restates an equation: everything comes from ``generated/`` (shipped
as ``twddr_gen.generated``), which ``make derive`` writes. Every generated file is
checked against ``MANIFEST.sha256`` before use; a file that differs (edited by hand, or
half-regenerated) is refused with a message naming it and ``make derive``.

Public contract (docs/python-and-c.md): :func:`nonlinear_system` and :func:`linear_system`
with state labels ``x, y, theta, alpha, v, theta_dot, alpha_dot`` and input labels
``tau_L, tau_R, F_d, tau_d``; the motor-driven robot (docs/conventions.md, "Motors"):
:func:`motor_system` and :func:`motor_linear_system`, same states, inputs ``V_L, V_R, F_d, tau_d``.
"""

from __future__ import annotations

import ctypes
import hashlib
import importlib.util
import json
from functools import lru_cache
from importlib import resources
from types import ModuleType
from typing import Any, Mapping

import numpy as np

from .core.errors import TwddrError
from .params import MOTOR_NAMES, DEFAULT, Params, example_motor, motor_from_mapping, params_from_mapping

__all__ = [
    "STATES", "INPUTS", "CONSTRAINT_FORCES", "ModelIntegrityError", "generated_module",
    "param_vector", "rhs", "accelerations", "constraint_forces", "wheel_loads", "mass_matrix", "energy",
    "wheel_rates", "linear_matrices", "default_statespace", "nonlinear_system",
    "linear_system", "c_library", "rk4_step",
    "MOTOR_INPUTS", "MOTOR_OUTPUTS", "motor_vector", "motor_rhs", "motor_accelerations",
    "motor_constraint_forces", "motor_wheel_loads", "motor_outputs", "motor_energy",
    "motor_linear_matrices", "motor_system", "motor_linear_system", "motor_rk4_step",
    "driven_linear_matrices", "driven_linear_system",
    "IMU_READINGS", "imu_readings",
]

STATES: tuple[str, ...] = ("x", "y", "theta", "alpha", "v", "theta_dot", "alpha_dot")
INPUTS: tuple[str, ...] = ("tau_L", "tau_R", "F_d", "tau_d")
CONSTRAINT_FORCES: tuple[str, ...] = ("traction_L", "traction_R", "lateral")
MOTOR_INPUTS: tuple[str, ...] = ("V_L", "V_R", "F_d", "tau_d")
#: Outputs of :func:`motor_system` besides the states: armature currents [A] and the
#: electromagnetic torque referred to each wheel, ``n_g K_t i`` [N m].
MOTOR_OUTPUTS: tuple[str, ...] = ("i_L", "i_R", "tau_L", "tau_R")

#: The six noiseless readings of :func:`imu_readings`, in order, with their units.
IMU_READINGS: tuple[str, ...] = ("gyro_x", "gyro_y", "gyro_z", "accel_x", "accel_y", "accel_z")

_PACKAGE = "twddr_gen.generated"


class ModelIntegrityError(TwddrError, RuntimeError):
    """A generated file does not match its manifest hash."""


def _root():
    """Where the generated files are: the ``twddr_gen.generated`` package."""
    return resources.files(_PACKAGE)


@lru_cache(maxsize=None)
def _manifest() -> dict[str, str]:
    try:
        text = (_root() / "MANIFEST.sha256").read_text(encoding="utf-8")
    except FileNotFoundError:
        raise ModelIntegrityError("generated/MANIFEST.sha256 is missing; run `make derive`") from None
    entries = {}
    for line in text.splitlines():
        digest, name = line.split(maxsplit=1)
        entries[name.strip()] = digest
    return entries


def _verified_bytes(name: str) -> bytes:
    """The bytes of a generated file, refused unless they match the manifest."""
    expected = _manifest().get(name)
    if expected is None:
        raise ModelIntegrityError(f"generated/{name} is not in generated/MANIFEST.sha256; run `make derive`")
    try:
        data = (_root() / name).read_bytes()
    except FileNotFoundError:
        raise ModelIntegrityError(f"generated/{name} is missing; run `make derive`") from None
    if hashlib.sha256(data).hexdigest() != expected:
        raise ModelIntegrityError(
            f"generated/{name} does not match its sha256 in generated/MANIFEST.sha256 "
            "(edited by hand?); run `make derive` to regenerate it"
        )
    return data


@lru_cache(maxsize=None)
def generated_module() -> ModuleType:
    """The generated NumPy/math module, after checking its hash."""
    source = _verified_bytes("twddr_model.py")
    name = f"{_PACKAGE}.twddr_model"
    module = ModuleType(name)
    module.__file__ = str(_root() / "twddr_model.py")
    exec(compile(source, module.__file__, "exec"), module.__dict__)  # the verified bytes, not a re-read
    return module


def model_id() -> str:
    """sha256 of the generator's inputs, from the generated module's banner."""
    for line in _verified_bytes("twddr_model.py").decode().splitlines()[:6]:
        if "inputs sha256" in line:
            return line.rsplit(" ", 1)[-1]
    raise ModelIntegrityError("generated/twddr_model.py has no banner; run `make derive`")


def param_vector(params: Params | None = None) -> np.ndarray:
    """The parameter vector ``p`` of the generated code (Table 1 when ``params`` is None)."""
    return (DEFAULT if params is None else params).as_array()


def rhs(state: Any, inputs: Any, params: Params | None = None) -> np.ndarray:
    """State derivative of the nonlinear model; works on one state (7,) or a batch (..., 7).

    Parameters
    ----------
    state : array_like, shape (..., 7)
        ``x, y, theta, alpha, v, theta_dot, alpha_dot`` [m, m, rad, rad, m/s, rad/s, rad/s]
    inputs : array_like, shape (..., 4)
        ``tau_L, tau_R, F_d, tau_d`` [N m, N m, N, N m]
    params : Params, optional
        Robot parameters; Table 1 by default.
    """
    return generated_module().rhs(state, inputs, param_vector(params))


def accelerations(state: Any, inputs: Any, params: Params | None = None) -> np.ndarray:
    """``(v', theta_ddot, alpha_ddot)`` [m/s^2, rad/s^2, rad/s^2], shape (..., 3)."""
    return generated_module().accelerations(state, inputs, param_vector(params))


def constraint_forces(state: Any, inputs: Any, params: Params | None = None) -> np.ndarray:
    """Ground forces on the wheels [N], shape (..., 3): traction left, traction right, lateral.

    The traction forces act along the heading at each contact point; the lateral force
    is the total along y_C (its split between the wheels is not determined by a rigid
    model). Compare them with mu times the wheel loads to detect slip.
    """
    return generated_module().constraint_forces(state, inputs, param_vector(params))


def wheel_loads(state: Any, inputs: Any, params: Params | None = None) -> np.ndarray:
    """Normal loads ``(N_L, N_R)`` [N], shape (..., 2): upward ground force on each wheel.

    A load below zero means the wheel lifts; ``|traction| > mu * load`` means it slips.
    """
    return generated_module().wheel_loads(state, inputs, param_vector(params))


def mass_matrix(state: Any, params: Params | None = None) -> np.ndarray:
    """Reduced mass matrix ``M(alpha)`` of ``M s' = F``, shape (..., 3, 3)."""
    return generated_module().mass_matrix(state, param_vector(params))


def energy(state: Any, params: Params | None = None) -> np.ndarray:
    """Mechanical energy ``T + V`` [J], shape (...)."""
    return generated_module().energy(state, param_vector(params))


def imu_readings(state: Any, state_dot: Any, params: Params | None = None,
                 imu_height_m: float = 0.0) -> np.ndarray:
    """Noiseless readings of an IMU on the body axis at ``imu_height_m`` above the axle.

    ``(gyro_x, gyro_y, gyro_z, accel_x, accel_y, accel_z)`` [rad/s, m/s^2]
    (:data:`IMU_READINGS`), its axes those of the body frame B (docs/conventions.md,
    "Sensors"): the gyro reads the body's angular velocity in B,
    ``(-theta' sin(alpha), alpha', theta' cos(alpha))`` (paper eq. 25); the accelerometer
    the specific force ``R^T (a_IMU + (0, 0, g))``, ``R = Rz(theta) Ry(alpha)``, which at
    rest is ``(-g sin(alpha), 0, g cos(alpha))``. Derived in ``derive/imu.py`` from the
    kinematics along an admissible motion; the accelerometer uses ``state_dot[4:7]``
    (``v'``, ``theta''``, ``alpha''``) from whichever model computed them (torque or
    motor-driven), the gyro the state alone.

    Parameters
    ----------
    state, state_dot : array_like, shape (7,) or (n, 7)
        States (:data:`STATES`) and their time derivatives (so ``state_dot[2:4]`` equals
        ``state[5:7]``), one row per sample.
    params : Params, mapping or None
        The robot (``g`` is the only parameter the readings use); ``None``: Table 1.
    imu_height_m : float
        ``h``, the IMU's height on the body axis above the axle [m].

    Returns
    -------
    ndarray, shape (6,) or (n, 6)
    """
    x = np.asarray(state, dtype=float)
    xd = np.asarray(state_dot, dtype=float)
    if x.shape[-1:] != (7,) or xd.shape != x.shape or x.ndim > 2:
        raise ValueError(f"state {x.shape} and state_dot {xd.shape} must both have shape (7,) or (n, 7)")
    h = np.full(x.shape[:-1] + (1,), float(imu_height_m))
    return np.asarray(generated_module().imu_readings(x, xd, param_vector(params), h), dtype=float)


def wheel_rates(v: Any, theta_dot: Any, params: Params | None = None) -> np.ndarray:
    """Inverse kinematics: wheel spin rates ``(gamma_L', gamma_R')`` [rad/s] from ``v``, ``theta_dot``."""
    speeds = np.stack(np.broadcast_arrays(np.asarray(v, float), np.asarray(theta_dot, float)), axis=-1)
    return generated_module().wheel_rates(speeds, param_vector(params))


def linear_matrices(params: Params | None = None) -> tuple[np.ndarray, np.ndarray]:
    """``A`` (7x7) and ``B`` (7x4) of the linearization about upright rest."""
    gm, p = generated_module(), param_vector(params)
    return gm.linear_a(p), gm.linear_b(p)


@lru_cache(maxsize=None)
def default_statespace() -> dict[str, Any]:
    """The committed state-space data at Table 1 (``generated/statespace_default.json``)."""
    return json.loads(_verified_bytes("statespace_default.json"))


def nonlinear_system(params: Params | None = None):
    """The nonlinear model as a ``control.NonlinearIOSystem`` (outputs = the full state).

    ``dynamics(t, x, u)`` is the generated right-hand side; states and inputs are
    labelled as :data:`STATES` and :data:`INPUTS`.
    """
    import control as ct

    gm = generated_module()
    p = param_vector(params)
    f = gm.rhs_scalar

    def updfcn(t, x, u, _params):
        return np.array(f(x, u, p))

    def outfcn(t, x, u, _params):
        return np.asarray(x, dtype=float)

    return ct.NonlinearIOSystem(updfcn, outfcn, states=list(STATES), inputs=list(INPUTS),
                                outputs=list(STATES), name="twddr")


def linear_system(params: Params | None = None):
    """The linearization about upright rest as a ``control.StateSpace`` (C = I, D = 0)."""
    import control as ct

    A, B = linear_matrices(params)
    return ct.ss(A, B, np.eye(7), np.zeros((7, 4)), states=list(STATES), inputs=list(INPUTS),
                 outputs=list(STATES), name="twddr_linear")


# ---------------------------------------------------------------------------------------
# The motor-driven robot (derive/motor.py): voltage inputs, the motor vector.

MotorLike = Any  # a Motor, a mapping of the six names, or an object with them as attributes


def _as_params(params: Params | Mapping[str, float] | None) -> Params:
    if params is None:
        return DEFAULT
    if isinstance(params, Params):
        return params
    return params_from_mapping(params)[0]


def motor_vector(motor: MotorLike | None = None) -> np.ndarray:
    """The motor vector of the generated code ``(K_t, K_b, R_a, n_g, J_m, V_max)``.

    ``motor`` is a :class:`~twddr_gen.params.Motor`, a mapping of the six names or an
    object with them as attributes; None means the example motor the package ships
    (:func:`twddr_gen.params.example_motor`). Raises ``ParamsError`` (one line) when invalid.
    """
    if motor is None:
        return example_motor().as_array()
    return motor_from_mapping(motor).as_array()


def motor_rhs(state: Any, inputs: Any, params: Params | None = None, motor: MotorLike | None = None) -> np.ndarray:
    """State derivative of the motor-driven robot, shape (..., 7).

    Parameters
    ----------
    state : array_like, shape (..., 7)
        ``x, y, theta, alpha, v, theta_dot, alpha_dot``
    inputs : array_like, shape (..., 4)
        ``V_L, V_R`` armature voltages [V], ``F_d`` [N], ``tau_d`` [N m]. The voltages are
        those applied: keeping ``|V| <= V_max`` is the driver's (the controller's) job.
    params, motor
        The body (Table 1 by default) and the motor (the shipped example by default).
    """
    return generated_module().motor_rhs(state, inputs, param_vector(_as_params(params)), motor_vector(motor))


def motor_accelerations(state: Any, inputs: Any, params: Params | None = None,
                        motor: MotorLike | None = None) -> np.ndarray:
    """``(v', theta_ddot, alpha_ddot)`` of the motor-driven robot, shape (..., 3)."""
    return generated_module().motor_accelerations(state, inputs, param_vector(_as_params(params)),
                                                  motor_vector(motor))


def motor_constraint_forces(state: Any, inputs: Any, params: Params | None = None,
                            motor: MotorLike | None = None) -> np.ndarray:
    """Ground forces [N] (traction left, right, lateral) of the motor-driven robot, shape (..., 3)."""
    return generated_module().motor_constraint_forces(state, inputs, param_vector(_as_params(params)),
                                                      motor_vector(motor))


def motor_wheel_loads(state: Any, inputs: Any, params: Params | None = None,
                      motor: MotorLike | None = None) -> np.ndarray:
    """Normal loads ``(N_L, N_R)`` [N] of the motor-driven robot, shape (..., 2)."""
    return generated_module().motor_wheel_loads(state, inputs, param_vector(_as_params(params)),
                                                motor_vector(motor))


def motor_outputs(state: Any, inputs: Any, params: Params | None = None, motor: MotorLike | None = None) -> np.ndarray:
    """``(i_L, i_R, tau_L, tau_R)``: armature currents [A] and ``n_g K_t i`` at each wheel [N m]."""
    return generated_module().motor_outputs(state, inputs, param_vector(_as_params(params)), motor_vector(motor))


def motor_energy(state: Any, params: Params | None = None, motor: MotorLike | None = None) -> np.ndarray:
    """Mechanical energy ``T + V`` plus the rotors' kinetic energy [J], shape (...)."""
    return generated_module().motor_energy(state, param_vector(_as_params(params)), motor_vector(motor))


def motor_linear_matrices(params: Params | None = None, motor: MotorLike | None = None) -> tuple[np.ndarray, np.ndarray]:
    """``A`` (7x7) and ``B`` (7x4, inputs V_L, V_R, F_d, tau_d) about upright rest."""
    gm, p, mv = generated_module(), param_vector(_as_params(params)), motor_vector(motor)
    return gm.motor_linear_a(p, mv), gm.motor_linear_b(p, mv)


def motor_system(params: Params | None = None, motor: MotorLike | None = None):
    """The motor-driven robot as a ``control.NonlinearIOSystem`` (docs/conventions.md, "Motors").

    States :data:`STATES`, inputs :data:`MOTOR_INPUTS` (``V_L, V_R, F_d, tau_d``); outputs
    the states, then :data:`MOTOR_OUTPUTS`: the armature currents ``i_L, i_R`` [A] and the
    electromagnetic torque at each wheel ``tau_L, tau_R = n_g K_t i`` [N m], so that a
    simulation can log them (``control.input_output_response(sys, T, U, X0).outputs``).
    ``params=None`` is Table 1's body, ``motor=None`` the example motor the package ships.
    """
    import control as ct

    gm = generated_module()
    p = param_vector(_as_params(params))
    mv = motor_vector(motor)
    f, out = gm.motor_rhs_scalar, gm.motor_outputs_scalar

    def updfcn(t, x, u, _params):
        return np.array(f(x, u, p, mv))

    def outfcn(t, x, u, _params):
        return np.concatenate([np.asarray(x, dtype=float), out(x, u, p, mv)])

    return ct.NonlinearIOSystem(updfcn, outfcn, states=list(STATES), inputs=list(MOTOR_INPUTS),
                                outputs=list(STATES) + list(MOTOR_OUTPUTS), name="twddr_motor")


def motor_linear_system(params: Params | None = None, motor: MotorLike | None = None):
    """The motor-driven robot linearized about upright rest, a ``control.StateSpace``.

    Outputs as :func:`motor_system`'s: the states (C = I) and the currents and wheel torques,
    which are linear in the state and the voltages (their rows of C and D are read off the
    generated ``motor_outputs``).
    """
    import control as ct

    A, B = motor_linear_matrices(params, motor)
    gm, p, mv = generated_module(), param_vector(_as_params(params)), motor_vector(motor)
    C_out = np.column_stack([gm.motor_outputs(e, np.zeros(4), p, mv) for e in np.eye(7)])
    D_out = np.column_stack([gm.motor_outputs(np.zeros(7), e, p, mv) for e in np.eye(4)])
    C = np.vstack([np.eye(7), C_out])
    D = np.vstack([np.zeros((7, 4)), D_out])
    return ct.ss(A, B, C, D, states=list(STATES), inputs=list(MOTOR_INPUTS),
                 outputs=list(STATES) + list(MOTOR_OUTPUTS), name="twddr_motor_linear")


def driven_linear_matrices(params: Params | None = None, motor: MotorLike | None = None) -> tuple[np.ndarray, np.ndarray]:
    """``A`` (7x7), ``B`` (7x4, inputs tau_L, tau_R, F_d, tau_d): the motor-driven robot as a
    controller sees it through the inverted motor law, about upright rest.

    A driver that applies ``V = R_a tau / (n_g K_t) + K_b n_g (gamma' - alpha')``
    (:class:`twddr_gen.controllers.motor_driver.MotorDriver`) cancels the back-EMF, so within
    the supply limit the wheel torques are the inputs again, now acting on the body, wheels
    and rotors (the rotors' inertia ``J_m`` included exactly) with the bearing friction ``c``
    alone. This is the generated motor linearization with ``K_b = 0`` and the voltage columns
    scaled by ``R_a / (n_g K_t)``: the plant to design the cascade's loops on for a
    motor-driven robot (the same labels as :func:`linear_matrices`).
    """
    gm, p = generated_module(), param_vector(_as_params(params))
    mv = motor_vector(motor).copy()
    names = ("K_t", "K_b", "R_a", "n_g")
    k_t, _, r_a, n_g = (mv[MOTOR_NAMES.index(n)] for n in names)
    mv[MOTOR_NAMES.index("K_b")] = 0.0
    A, B = gm.motor_linear_a(p, mv), gm.motor_linear_b(p, mv)
    B = B.copy()
    B[:, :2] *= r_a / (n_g * k_t)
    return A, B


def driven_linear_system(params: Params | None = None, motor: MotorLike | None = None):
    """:func:`driven_linear_matrices` as a ``control.StateSpace`` labelled as :func:`linear_system`."""
    import control as ct

    A, B = driven_linear_matrices(params, motor)
    return ct.ss(A, B, np.eye(7), np.zeros((7, 4)), states=list(STATES), inputs=list(INPUTS),
                 outputs=list(STATES), name="twddr_driven_linear")


# ---------------------------------------------------------------------------------------
# C fast path: the generated C, compiled at install time into twddr_gen._twddr_c.

_DOUBLE_P = ctypes.POINTER(ctypes.c_double)


@lru_cache(maxsize=None)
def c_library() -> ctypes.CDLL | None:
    """The compiled generated C model, or None when it was not built or is stale.

    The library is built by ``pip install`` from ``generated/twddr_model.c``; it is used
    only when its ``twddr_model_id()`` equals the generated module's inputs hash (after
    ``make derive`` in an editable checkout, ``make derive`` rebuilds it).
    """
    spec = importlib.util.find_spec("twddr_gen._twddr_c")
    if spec is None or spec.origin is None:
        return None
    try:
        lib = ctypes.CDLL(spec.origin)
    except OSError:
        return None
    lib.twddr_model_id.restype = ctypes.c_char_p
    if lib.twddr_model_id().decode() != model_id():
        return None
    lib.twddr_rk4_step.argtypes = [_DOUBLE_P, _DOUBLE_P, _DOUBLE_P, ctypes.c_double, ctypes.c_int, _DOUBLE_P]
    lib.twddr_rk4_step.restype = None
    for name in ("rhs", "accelerations", "constraint_forces", "wheel_loads"):
        fn = getattr(lib, f"twddr_{name}")
        fn.argtypes = [_DOUBLE_P, _DOUBLE_P, _DOUBLE_P, _DOUBLE_P]
        fn.restype = None
    for name in ("motor_rhs", "motor_accelerations", "motor_constraint_forces", "motor_wheel_loads",
                 "motor_outputs"):
        fn = getattr(lib, f"twddr_{name}")
        fn.argtypes = [_DOUBLE_P, _DOUBLE_P, _DOUBLE_P, _DOUBLE_P, _DOUBLE_P]
        fn.restype = None
    lib.twddr_motor_rk4_step.argtypes = [_DOUBLE_P, _DOUBLE_P, _DOUBLE_P, _DOUBLE_P, ctypes.c_double,
                                         ctypes.c_int, _DOUBLE_P]
    lib.twddr_motor_rk4_step.restype = None
    return lib


def _rk4_python(state, inputs, p, h, n_steps):
    f = generated_module().rhs_scalar
    z = [float(v) for v in state]
    u = [float(v) for v in inputs]
    for _ in range(n_steps):
        k1 = f(z, u, p)
        k2 = f([zi + 0.5 * h * ki for zi, ki in zip(z, k1)], u, p)
        k3 = f([zi + 0.5 * h * ki for zi, ki in zip(z, k2)], u, p)
        k4 = f([zi + h * ki for zi, ki in zip(z, k3)], u, p)
        z = [zi + h / 6.0 * (a + 2.0 * b + 2.0 * c + d) for zi, a, b, c, d in zip(z, k1, k2, k3, k4)]
    return np.array(z)


def rk4_step(state: Any, inputs: Any, params: Params | None = None, h: float = 1e-3,
             n_steps: int = 1, use_c: bool | None = None) -> np.ndarray:
    """Advance one state by ``n_steps`` fixed RK4 steps of ``h`` seconds, inputs held.

    Uses the compiled C (``twddr_rk4_step``) when available, else the same scheme in
    Python over the generated ``rhs_scalar``. ``use_c=True`` demands C (RuntimeError if
    absent), ``False`` forbids it.
    """
    p = param_vector(params)
    lib = c_library() if use_c is not False else None
    if use_c and lib is None:
        raise RuntimeError("the compiled C model is not available; reinstall with a C compiler (`make venv`)")
    if lib is None:
        return _rk4_python(state, inputs, p, h, n_steps)
    z = np.ascontiguousarray(state, dtype=float).copy()
    u = np.ascontiguousarray(inputs, dtype=float)
    pp = np.ascontiguousarray(p)
    lib.twddr_rk4_step(z.ctypes.data_as(_DOUBLE_P), u.ctypes.data_as(_DOUBLE_P), pp.ctypes.data_as(_DOUBLE_P),
                       float(h), int(n_steps), z.ctypes.data_as(_DOUBLE_P))
    return z


def _motor_rk4_python(state, inputs, p, mv, h, n_steps):
    f = generated_module().motor_rhs_scalar
    z = [float(v) for v in state]
    u = [float(v) for v in inputs]
    for _ in range(n_steps):
        k1 = f(z, u, p, mv)
        k2 = f([zi + 0.5 * h * ki for zi, ki in zip(z, k1)], u, p, mv)
        k3 = f([zi + 0.5 * h * ki for zi, ki in zip(z, k2)], u, p, mv)
        k4 = f([zi + h * ki for zi, ki in zip(z, k3)], u, p, mv)
        z = [zi + h / 6.0 * (a + 2.0 * b + 2.0 * c + d) for zi, a, b, c, d in zip(z, k1, k2, k3, k4)]
    return np.array(z)


def motor_rk4_step(state: Any, inputs: Any, params: Params | None = None, motor: MotorLike | None = None,
                   h: float = 1e-3, n_steps: int = 1, use_c: bool | None = None) -> np.ndarray:
    """:func:`rk4_step` for the motor-driven robot (inputs ``V_L, V_R, F_d, tau_d``, voltages held).

    Uses the compiled ``twddr_motor_rk4_step`` when available (``use_c`` as for :func:`rk4_step`).
    """
    p = param_vector(_as_params(params))
    mv = motor_vector(motor)
    lib = c_library() if use_c is not False else None
    if use_c and lib is None:
        raise RuntimeError("the compiled C model is not available; reinstall with a C compiler (`make venv`)")
    if lib is None:
        return _motor_rk4_python(state, inputs, p, mv, h, n_steps)
    z = np.ascontiguousarray(state, dtype=float).copy()
    u = np.ascontiguousarray(inputs, dtype=float)
    pp = np.ascontiguousarray(p)
    mm = np.ascontiguousarray(mv)
    lib.twddr_motor_rk4_step(z.ctypes.data_as(_DOUBLE_P), u.ctypes.data_as(_DOUBLE_P), pp.ctypes.data_as(_DOUBLE_P),
                             mm.ctypes.data_as(_DOUBLE_P), float(h), int(n_steps), z.ctypes.data_as(_DOUBLE_P))
    return z

r"""Discrete LQR with integral action on the derived linear model, and its loop analysis.

Design model
------------
The plant is the zero-order-hold discretization at the controller's sample time :math:`T_s`
of :func:`twddr_gen.model.linear_system` (inputs ``tau_L, tau_R``), or for a robot with DC
motors of :func:`twddr_gen.model.motor_linear_system` (inputs ``V_L, V_R``: the LQR then
commands the voltages itself, the back-EMF inside the design), restricted to the states
:data:`~twddr_gen.controllers.lqr.PLANT_STATES` ``alpha, v, theta_dot, alpha_dot`` and the
two wheel inputs. ``x, y, theta`` are left out: they do not enter the dynamics of the others
at upright rest (their columns of ``A`` are zero in those rows, so the restriction of the
discretized model is the discretization of the restricted one), the set points are a speed
and a yaw rate, and ``y`` is not controllable at all (no lateral slip), so a design that
kept them would have no stabilizing solution. Two integrators of the speed and yaw-rate
errors are appended, :math:`z_{k+1} = z_k + T_s (r_k - C x_k)` (forward Euler, as the
controller runs them):

.. math::

    A_d = \begin{pmatrix} \Phi & 0 \\ -T_s C & I \end{pmatrix}, \qquad
    B_d = \begin{pmatrix} \Gamma \\ 0 \end{pmatrix}, \qquad
    K = \texttt{control.dlqr}(A_d, B_d, Q, R),

with Bryson's weights :math:`Q = \operatorname{diag}(1/x_{i,max}^2)`,
:math:`R = \operatorname{diag}(1/u_{max}^2)` from
:class:`~twddr_gen.controllers.lqr.LQRLimits`. Stabilizability is checked first (PBH test on
every eigenvalue of :math:`A_d` on or outside the unit circle).

Analysis (the same for the PID cascade, :func:`cascade_controller`)
-------------------------------------------------------------------
Each controller is written as one discrete system from the set points and the measured
plant states to the two wheel commands (:func:`lqr_controller`, :func:`cascade_controller`)
and closed around the same sampled plant (:func:`analyse_controller`): closed-loop
eigenvalues; the loop broken at each plant input in turn with the other closed,
:math:`L_i`, its classical margins (``control.stability_margins`` on its frequency response
over a grid up to the Nyquist frequency: a gain margin below 1 is a gain-reduction margin) and its disk margin (``control.disk_margins``, skew 0); both inputs
at once, a lower bound of the two-loop disk margin from the peak of
:math:`\bar\sigma((S - T)/2)` of the 2x2 loop at the plant input (python-control 0.10.2's
MIMO ``disk_margins`` needs slycot, which the toolkit does not install; an unstructured
:math:`\bar\sigma` bounds the diagonal perturbation's :math:`\mu` from above, so the margin
from below); and the unit-step responses of speed and yaw rate (the speed's undershoot is the
non-minimum-phase start: the wheels first roll back to lean the body forward).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import control as ct
import numpy as np

from .. import model
from ..controllers.cascade import PITCH_SIGN, VELOCITY_SIGN, YAW_RATE_SIGN, LoopGains
from ..controllers.lqr import INTEGRATOR_STATES, LQR_INPUTS, LQR_STATES, PLANT_STATES, LQRGains, LQRLimits
from ..controllers.pid import DEFAULT_SAMPLE_TIME_S
from ..params import Motor, Params
from .loops import LoopPlantError
from .pid import sampled_pid
from .response import StepMetrics, step_metrics

__all__ = ["DEFAULT_TORQUE_MAX_NM", "SET_POINTS", "LQRDesign", "InputMargins", "ControllerAnalysis",
           "plant_model", "augmented_model", "bryson_weights", "steady_state_inputs", "design_lqr", "lqr_controller",
           "cascade_controller", "analyse_controller", "lqr_json"]

#: Bryson's torque limit where neither the limits nor the profile give one [N m].
DEFAULT_TORQUE_MAX_NM = 10.0
#: The set points, in the order the controllers' systems take them.
SET_POINTS: tuple[str, ...] = ("v_sp", "theta_dot_sp")
_KEEP = [model.STATES.index(s) for s in PLANT_STATES]
_TRACKED = [PLANT_STATES.index("v"), PLANT_STATES.index("theta_dot")]


def plant_model(params: Params | None = None, sample_time_s: float = DEFAULT_SAMPLE_TIME_S,
                motor: Motor | None = None, driven: bool = False) -> tuple[np.ndarray, np.ndarray, tuple[str, str]]:
    """``(Phi, Gamma, inputs)``: the zero-order-hold discretization of ``linear_system()`` (or
    ``motor_linear_system()``) restricted to :data:`PLANT_STATES` and the two wheel inputs (module docstring).

    ``driven``: with a motor, ``driven_linear_system()`` instead (torque inputs through the inverted
    motor law: the plant the cascade sees)."""
    if motor is None:
        lin = model.linear_system(params)
    elif driven:
        lin = model.driven_linear_system(params, motor)
    else:
        lin = model.motor_linear_system(params, motor)
    lin = ct.ss(lin.A, lin.B, np.eye(lin.nstates), np.zeros((lin.nstates, lin.ninputs)))
    d = ct.sample_system(lin, sample_time_s, method="zoh")
    inputs = LQR_INPUTS["torque" if motor is None or driven else "voltage"]
    return np.asarray(d.A)[np.ix_(_KEEP, _KEEP)], np.asarray(d.B)[np.ix_(_KEEP, [0, 1])], inputs


def augmented_model(Phi: np.ndarray, Gamma: np.ndarray, sample_time_s: float) -> tuple[np.ndarray, np.ndarray]:
    """``(A_d, B_d)`` of the plant with the two error integrators appended (module docstring)."""
    n, m = Gamma.shape
    C = np.zeros((2, n))
    C[0, _TRACKED[0]] = C[1, _TRACKED[1]] = 1.0
    A = np.block([[Phi, np.zeros((n, 2))], [-sample_time_s * C, np.eye(2)]])
    B = np.vstack([Gamma, np.zeros((2, m))])
    return A, B


def bryson_weights(limits: LQRLimits, input_max: float) -> tuple[np.ndarray, np.ndarray]:
    """``(Q, R)`` by Bryson's rule: ``diag(1/x_max^2)`` over :data:`LQR_STATES`, ``diag(1/u_max^2)``."""
    xmax = np.array([limits.alpha_max_rad, limits.v_error_max_m_s, limits.theta_dot_error_max_rad_s,
                     limits.alpha_dot_max_rad_s, limits.v_error_integral_max_m,
                     limits.theta_dot_error_integral_max_rad])
    return np.diag(1.0 / xmax ** 2), np.eye(2) / input_max ** 2


def steady_state_inputs(Phi: np.ndarray, Gamma: np.ndarray) -> np.ndarray:
    """``N_u`` (2x2): the plant inputs that hold a unit speed, respectively yaw rate, at rest in pitch on the
    design model, from ``(Phi - I) x + Gamma u = 0`` with ``(v, theta_dot)`` given (the friction's torque:
    ``c / r`` per wheel per m/s at upright rest)."""
    n = Phi.shape[0]
    M = np.block([[Phi - np.eye(n), Gamma], [np.eye(n)[_TRACKED], np.zeros((2, Gamma.shape[1]))]])
    rhs = np.vstack([np.zeros((n, 2)), np.eye(2)])
    sol = np.linalg.solve(M, rhs) if M.shape[0] == M.shape[1] and abs(np.linalg.det(M)) > 0 else \
        np.linalg.lstsq(M, rhs, rcond=None)[0]
    return np.asarray(sol[n:])


def _check_stabilizable(A: np.ndarray, B: np.ndarray) -> None:
    n = A.shape[0]
    for lam in np.linalg.eigvals(A):
        if abs(lam) >= 1.0 - 1e-9:
            rank = np.linalg.matrix_rank(np.hstack([lam * np.eye(n) - A, B]), tol=1e-9)
            if rank < n:
                raise LoopPlantError(f"the LQR design model is not stabilizable: the mode at z = {lam:.6g} cannot be "
                                     "moved by the wheel inputs; check the robot's parameters")


@dataclass(frozen=True)
class LQRDesign:
    """One design: the model it used, its weights and gain (``lqr.json``, :func:`lqr_json`)."""

    states: tuple[str, ...]
    inputs: tuple[str, str]
    sample_time_s: float
    A_d: np.ndarray
    B_d: np.ndarray
    Q: np.ndarray
    R: np.ndarray
    K: np.ndarray
    eigenvalues: np.ndarray
    limits: LQRLimits
    input_max: float
    input_unit: str
    setpoint_weights: tuple[float, float] = (1.0, 0.0)  #: the controller's b_v, b_theta_dot (K does not depend on them)
    N_u: np.ndarray | None = None  #: steady-state commands per unit set point (feedforward), or None


    @property
    def gains(self) -> LQRGains:
        """The design as the controller's :class:`~twddr_gen.controllers.lqr.LQRGains` (a gain file's ``[lqr]``)."""
        return LQRGains(inputs="voltage" if self.inputs[0] == "V_L" else "torque", sample_time_s=self.sample_time_s,
                        K=tuple(tuple(float(k) for k in row) for row in self.K), limits=self.limits,
                        v_setpoint_weight=self.setpoint_weights[0],
                        theta_dot_setpoint_weight=self.setpoint_weights[1],
                        feedforward=() if self.N_u is None else tuple(tuple(float(k) for k in row) for row in self.N_u))


def design_lqr(params: Params | None = None, limits: LQRLimits | None = None,
               sample_time_s: float = DEFAULT_SAMPLE_TIME_S, motor: Motor | None = None,
               torque_limit_Nm: float | None = None, setpoint_weights: tuple[float, float] = (1.0, 0.0),
               feedforward: bool = True) -> LQRDesign:
    """The discrete LQR of the module docstring.

    Parameters
    ----------
    params : Params, optional
        The robot (Table 1 by default).
    limits : LQRLimits, optional
        Bryson's limits (their defaults by default).
    sample_time_s : float
        The controller's sample time [s].
    motor : Motor, optional
        Design on the motor-driven model, voltage inputs.
    torque_limit_Nm : float, optional
        The profile's torque limit: Bryson's input limit when ``limits.torque_max_Nm`` is off
        (else :data:`DEFAULT_TORQUE_MAX_NM`).
    setpoint_weights : (float, float)
        The controller's set-point weights ``b_v``, ``b_theta_dot``, kept in :attr:`LQRDesign.gains`
        (:class:`~twddr_gen.controllers.lqr.LQRGains`; they change no loop property, only the set-point path).
    feedforward : bool
        Add the design model's steady-state inputs for the set points, ``N_u r``
        (:func:`steady_state_inputs`), to the commands: the integrators then only correct what the model
        gets wrong, and the speed step overshoots less (module docstring). Changes no loop property.

    Raises
    ------
    LoopPlantError
        The design model is not stabilizable.
    """
    limits = LQRLimits() if limits is None else limits
    Phi, Gamma, inputs = plant_model(params, sample_time_s, motor)
    A, B = augmented_model(Phi, Gamma, sample_time_s)
    if motor is None:
        umax = limits.torque_max_Nm or torque_limit_Nm or DEFAULT_TORQUE_MAX_NM
        unit = "N m"
    else:
        umax = limits.voltage_max_V or motor.V_max
        unit = "V"
    Q, R = bryson_weights(limits, umax)
    _check_stabilizable(A, B)
    K, _, E = ct.dlqr(A, B, Q, R)
    return LQRDesign(LQR_STATES, inputs, float(sample_time_s), A, B, Q, R, np.asarray(K), np.asarray(E), limits,
                     float(umax), unit, (float(setpoint_weights[0]), float(setpoint_weights[1])),
                     steady_state_inputs(Phi, Gamma) if feedforward else None)


# ----------------------------------------------------------------------- controllers as systems
def lqr_controller(gains: LQRGains) -> ct.StateSpace:
    """The LQR (:class:`twddr_gen.controllers.lqr.LQR` without limits) as a discrete system:
    inputs ``v_sp, theta_dot_sp`` and :data:`PLANT_STATES`, outputs the two commands, states the integrators."""
    K = np.asarray(gains.K, dtype=float)
    ts = gains.sample_time_s
    Kp, Kz = K[:, :4], K[:, 4:]
    sel = np.zeros((2, 4))
    sel[0, _TRACKED[0]] = sel[1, _TRACKED[1]] = 1.0
    # u = -Kp (x - sel' W r) - Kz z;  z+ = z + Ts (r - sel x), W the set-point weights
    W = np.diag([gains.v_setpoint_weight, gains.theta_dot_setpoint_weight])
    A = np.eye(2)
    B = np.hstack([ts * np.eye(2), -ts * sel])
    C = -Kz
    N = np.asarray(gains.feedforward, dtype=float) if gains.feedforward else np.zeros((2, 2))
    D = np.hstack([(Kp @ sel.T + N) @ W, -Kp])
    return ct.ss(A, B, C, D, ts, inputs=list(SET_POINTS + PLANT_STATES), outputs=list(LQR_INPUTS[gains.inputs]),
                 states=list(INTEGRATOR_STATES), name="lqr")


def cascade_controller(gains: LoopGains, sample_time_s: float = DEFAULT_SAMPLE_TIME_S) -> ct.StateSpace:
    """The cascade of Fig. 9 (:class:`twddr_gen.controllers.cascade.Cascade`, every loop on, no limits) as a
    discrete system with the inputs and outputs of :func:`lqr_controller` (``alpha_dot`` unused)."""
    ts = sample_time_s
    vel = sampled_pid(gains.velocity, ts, VELOCITY_SIGN, "v_sp", "v", "alpha_ref", "velocity")
    pitch = sampled_pid(gains.pitch, ts, PITCH_SIGN, "alpha_ref", "alpha", "u", "pitch")
    yaw = sampled_pid(gains.yaw_rate, ts, YAW_RATE_SIGN, "theta_dot_sp", "theta_dot", "phi", "yaw_rate")
    mix = ct.ss(np.zeros((0, 0)), np.zeros((0, 2)), np.zeros((2, 0)), [[0.5, -0.5], [0.5, 0.5]], ts,
                inputs=["u", "phi"], outputs=["tau_L", "tau_R"], name="mix")
    sys = ct.interconnect([vel, pitch, yaw, mix], inplist=list(SET_POINTS) + ["alpha", "v", "theta_dot"],
                          outlist=["tau_L", "tau_R"], dt=ts, name="cascade")
    # as a system of all four plant states (alpha_dot not read)
    D = np.asarray(sys.D)
    B = np.asarray(sys.B)
    zero = np.zeros((B.shape[0], 1))
    return ct.ss(sys.A, np.hstack([B, zero]), sys.C, np.hstack([D, np.zeros((2, 1))]), ts,
                 inputs=list(SET_POINTS + PLANT_STATES), outputs=["tau_L", "tau_R"], name="cascade")


@dataclass(frozen=True)
class InputMargins:
    """The loop broken at one plant input, the other closed."""

    input: str
    gain_margin: float  #: ``stability_margins``' gain margin (inf: none; below 1 a gain reduction)
    phase_margin_deg: float
    gain_crossover_rad_s: float
    phase_crossover_rad_s: float
    disk_margin: float  #: ``disk_margins``' alpha (skew 0)
    disk_gain_margin_db: float
    disk_phase_margin_deg: float

    @property
    def gain_margin_db(self) -> float:
        return 20.0 * math.log10(self.gain_margin) if self.gain_margin > 0 and math.isfinite(self.gain_margin) \
            else math.inf


@dataclass(frozen=True)
class ControllerAnalysis:
    """A controller closed around the sampled plant (module docstring)."""

    label: str
    eigenvalues: np.ndarray
    stable: bool
    margins: tuple[InputMargins, ...]
    mimo_disk_margin: float  #: lower bound, both inputs at once
    mimo_disk_gain_margin_db: float
    mimo_disk_phase_margin_deg: float
    t: np.ndarray
    speed_step: np.ndarray  #: v [m/s] after a unit step of v_sp
    yaw_rate_step: np.ndarray  #: theta_dot [rad/s] after a unit step of theta_dot_sp
    speed_metrics: StepMetrics
    yaw_rate_metrics: StepMetrics
    extra: dict[str, Any] = field(default_factory=dict)


def _disk(alpha: float) -> tuple[float, float]:
    """Disk gain margin [dB] and phase margin [deg] of a balanced (skew 0) disk margin alpha."""
    if alpha >= 2.0:
        return math.inf, 90.0
    return 20.0 * math.log10((2.0 + alpha) / (2.0 - alpha)), math.degrees(2.0 * math.atan(alpha / 2.0))


def analyse_controller(controller: ct.StateSpace, Phi: np.ndarray, Gamma: np.ndarray, label: str,
                       step_s: float = 10.0, points: int = 1500) -> ControllerAnalysis:
    """Close ``controller`` (inputs set points then plant states, outputs the two plant inputs) around the
    sampled plant ``(Phi, Gamma)`` and analyse it (module docstring)."""
    ts = float(controller.dt)
    Ac, Bc, Cc, Dc = (np.asarray(m, dtype=float) for m in (controller.A, controller.B, controller.C, controller.D))
    n, nc = Phi.shape[0], Ac.shape[0]
    Br, By = Bc[:, :2], Bc[:, 2:]
    Dr, Dy = Dc[:, :2], Dc[:, 2:]
    # closed loop, states (plant, controller), inputs the set points
    Acl = np.block([[Phi + Gamma @ Dy, Gamma @ Cc], [By, Ac]])
    Bcl = np.vstack([Gamma @ Dr, Br])
    eig = np.linalg.eigvals(Acl)
    stable = bool(np.max(np.abs(eig)) < 1.0)
    # the loop at the plant input: w -> plant -> controller -> minus the command
    AL = np.block([[Phi, np.zeros((n, nc))], [By, Ac]])
    BL = np.vstack([Gamma, np.zeros((nc, 2))])
    CL = -np.hstack([Dy, Cc])
    names = tuple(controller.output_labels)
    w = np.logspace(-3, math.log10(math.pi / ts) - 1e-3, points)
    margins = []
    for i in range(2):
        j = 1 - i
        Ai = AL - np.outer(BL[:, j], CL[j])
        Li = ct.ss(Ai, BL[:, [i]], CL[[i]], 0.0, ts)
        # on the frequency response (method "frd"): the polynomial route of python-control is ill-conditioned
        # for these loops (poles at z = 1, 6 to 13 states) and gave the two mirror-image inputs different margins
        gm, pm, _, wpc, wgc, _ = ct.stability_margins(ct.frd(Li, w), method="frd")
        dm, dgm, dpm = ct.disk_margins(Li, w)
        margins.append(InputMargins(names[i], float(gm), float(pm), float(wgc), float(wpc), float(dm),
                                    float(dgm), float(dpm)))
    # both inputs: sigma_max of (S - T)/2 of the 2x2 loop
    L = ct.ss(AL, BL, CL, np.zeros((2, 2)), ts)
    resp = L(np.exp(1j * w * ts))  # (2, 2, n)
    peak = 0.0
    eye = np.eye(2)
    for k in range(resp.shape[2]):
        S = np.linalg.inv(eye + resp[:, :, k])
        peak = max(peak, float(np.linalg.svd(S - 0.5 * eye, compute_uv=False)[0]))  # (S - T)/2 = S - I/2
    mimo = 1.0 / peak if peak > 0 else math.inf
    mgm, mpm = _disk(mimo)
    # steps of the set points
    t = np.arange(int(round(step_s / ts)) + 1) * ts
    C = np.zeros((2, n + nc))
    C[0, _TRACKED[0]] = C[1, _TRACKED[1]] = 1.0
    if stable:
        cl = ct.ss(Acl, Bcl, C, np.zeros((2, 2)), ts)
        r = ct.step_response(cl, T=t)
        yv = np.asarray(r.outputs[0, 0]).ravel()
        yw = np.asarray(r.outputs[1, 1]).ravel()
        mv, mw = step_metrics(t, yv, 1.0), step_metrics(t, yw, 1.0)
    else:
        yv = yw = np.full_like(t, math.nan)
        mv = mw = StepMetrics(math.nan, math.nan, math.nan, math.nan, math.nan, math.nan)
    return ControllerAnalysis(label, eig, stable, tuple(margins), mimo, mgm, mpm, t, yv, yw, mv, mw)


def lqr_json(design: LQRDesign) -> dict[str, Any]:
    """``lqr.json``: ``states``, ``inputs``, ``sample_time_s``, ``A_d``, ``B_d``, ``Q``, ``R``, ``K`` (u = -K x),
    ``closed_loop_eigenvalues`` (``[re, im]`` pairs), ``N_u`` (the feedforward, rows the inputs, columns
    ``v_sp, theta_dot_sp``), and the limits the weights came from."""
    def mat(a: np.ndarray) -> list[list[float]]:
        return [[float(x) for x in row] for row in np.asarray(a)]

    return {
        "states": list(design.states),
        "inputs": list(design.inputs),
        "sample_time_s": design.sample_time_s,
        "A_d": mat(design.A_d),
        "B_d": mat(design.B_d),
        "Q": mat(design.Q),
        "R": mat(design.R),
        "K": mat(design.K),
        "closed_loop_eigenvalues": [[float(e.real), float(e.imag)] for e in design.eigenvalues],
        "N_u": None if design.N_u is None else mat(design.N_u),
        "bryson_limits": {**{k: v for k, v in vars(design.limits).items()}, "input_max": design.input_max,
                          "input_unit": design.input_unit},
    }

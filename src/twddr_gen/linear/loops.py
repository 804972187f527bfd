r"""The three loop plants of paper Fig. 9, built from the linear model, and their PIDs.

Notation (docs/model.md, NOTATION): the controller outputs are :math:`u = \tau_L + \tau_R`
(balance and forward motion) and :math:`\varphi = \tau_R - \tau_L` (yaw), so
:math:`\tau_L = (u - \varphi)/2`, :math:`\tau_R = (u + \varphi)/2` and the plant input
columns are

.. math::

    b_u = \tfrac12 (b_{\tau_L} + b_{\tau_R}), \qquad
    b_\varphi = \tfrac12 (b_{\tau_R} - b_{\tau_L}).

Loops, outer to inner (paper Fig. 9)::

    v_ref --(+)--> PID_v --> alpha_ref --(+)--> -PID_alpha --> u ----> [alpha, v, alpha_dot]
            -|v                              -|alpha
    theta_dot_ref --(+)--> +PID_yaw --> phi ----------------------> [theta_dot]
                    -|theta_dot

Every PID forms :math:`e = r - y` and uses **positive** gains (Table 1); a loop sign
:math:`\sigma` multiplies its output so that the feedback is negative:

.. math::

    u = \sigma_\alpha\,\mathrm{PID}_\alpha(\alpha_{ref} - \alpha),\quad
    \alpha_{ref} = \sigma_v\,\mathrm{PID}_v(v_{ref} - v),\quad
    \varphi = \sigma_{\dot\theta}\,\mathrm{PID}_{\dot\theta}(\dot\theta_{ref} - \dot\theta),

with :data:`PITCH_SIGN` = -1, :data:`VELOCITY_SIGN` = +1, :data:`YAW_RATE_SIGN` = +1.
The loop transfer function seen by a positive-gain PID is then :math:`L = C\,G` with
the *signed plant* :math:`G = \sigma P` (:attr:`Loop.signed_plant`).

PID form (paper eq. 68 with a derivative filter, as :class:`twddr_gen.controllers.pid.PID` runs it;
the linear model is :mod:`twddr_gen.linear.pid`'s):

.. math::

    c = K_P e + K_I \int e\,dt + \frac{K_D s}{T_f s + 1} w, \qquad e = r - y,

with :math:`w = -y` (derivative on the measurement, the default, as ``pid.PID``) or
:math:`w = e`. Both give the same loop transfer function
:math:`C(s) = K_P + K_I/s + K_D s/(T_f s + 1)`; they differ only in the set-point path.

Plant facts on Table 1's parameters (tested in ``tests/test_loops.py``): the pitch plant
:math:`\alpha/u = -35.8\,s / ((s + 768.6)(s - 3.99)(s + 3.95))` has one unstable pole
and a zero at the origin, which cancels the pitch PID's integrator (a constant torque
balanced by friction gives a constant speed at :math:`\alpha = 0`). So a PD alone cannot
balance this model, whatever its gains (the closed-loop polynomial keeps the plant's
negative constant term): the integrator is what stabilizes it. With the pitch loop
closed that cancelled mode is the drift of :math:`v`, and :math:`v/\alpha_{ref}`
integrates; it also has the right-half-plane zero of :math:`v/u` at +4.17 rad/s (the
wheels move back before the robot can lean forward). The yaw-rate plant is first order,
:math:`\dot\theta/\varphi = 80.3/(s + 240.9)`.
"""

from __future__ import annotations

from dataclasses import dataclass

import control as ct
import numpy as np

from .. import model
from ..controllers.cascade import PITCH_SIGN, VELOCITY_SIGN, YAW_RATE_SIGN
from ..controllers.pid import PIDGains
from ..params import Motor, Params
from .pid import LoopPlantError, pid_matrices, pid_state_space

__all__ = [
    "PITCH_SIGN",
    "VELOCITY_SIGN",
    "YAW_RATE_SIGN",
    "LoopPlantError",
    "Loop",
    "plant_matrices",
    "command_matrices",
    "balance_plant",
    "pitch_plant",
    "yaw_rate_plant",
    "velocity_plant",
    "check_controllable",
    "check_stabilizable",
    "disturbance_column",
    "pitch_loop",
    "velocity_loop",
    "yaw_rate_loop",
    "closed_loop",
    "closed_loop_matrices",
]

_BALANCE_STATES = ("alpha", "v", "alpha_dot")


@dataclass(frozen=True)
class Loop:
    """One SISO loop: its plant, sign and signal names.

    Attributes
    ----------
    name : str
        ``"pitch"``, ``"velocity"`` or ``"yaw_rate"``.
    plant : control.StateSpace
        From the command to the measurement, physical sign (``u -> alpha`` etc.).
    sign : float
        Loop sign :math:`\\sigma`: command = sigma * PID(setpoint - measurement).
    setpoint, measurement, command : str
        Signal names (``alpha_ref``, ``alpha``, ``u`` for the pitch loop).
    measurement_unit, command_unit : str
        SI units, for plots and reports.
    inner_gains : PIDGains or None
        The pitch gains closed inside the velocity plant; None for the other loops.
    inner_plant : control.StateSpace or None
        For the velocity loop, :func:`balance_plant` (u -> alpha, v, alpha_dot), the
        physical plant under both PIDs (used for the sampled-data check); else None.
    disturbance : str
        The disturbance input of the linear model that this loop rejects: ``F_d``
        (horizontal force at the body's centre of mass, paper 7.1) for pitch and
        velocity, ``tau_d`` (yaw torque, paper 7.2) for yaw rate.
    disturbance_b : ndarray
        Its input column over ``plant``'s states (zeros on controller states).
    disturbance_unit : str
    """

    name: str
    plant: ct.StateSpace
    sign: float
    setpoint: str
    measurement: str
    command: str
    measurement_unit: str
    command_unit: str
    inner_gains: PIDGains | None = None
    inner_plant: ct.StateSpace | None = None
    disturbance: str = ""
    disturbance_b: np.ndarray | None = None
    disturbance_unit: str = ""

    @property
    def signed_plant(self) -> ct.StateSpace:
        """:math:`G = \\sigma P`, the plant a positive-gain PID sees (L = C G)."""
        return ct.ss(self.plant.A, self.plant.B * self.sign, self.plant.C, self.plant.D * self.sign,
                     states=list(self.plant.state_labels), inputs=[self.command],
                     outputs=[self.measurement], name=f"{self.name}_signed_plant")


def plant_matrices(params: Params | None = None, motor: Motor | None = None) -> tuple[np.ndarray, np.ndarray]:
    """``A`` (7x7) and ``B`` (7x4, inputs ``tau_L, tau_R, F_d, tau_d``) the cascade designs on.

    Without ``motor``: the torque model's linearization, :func:`twddr_gen.model.linear_matrices`.
    With a motor (a robot file's ``[motor]`` table): the motor-driven robot as the cascade
    sees it through the inverted motor law of
    :class:`twddr_gen.controllers.motor_driver.MotorDriver`,
    :func:`twddr_gen.model.driven_linear_matrices` (back-EMF cancelled by the driver, the
    rotors' inertia and the bearing friction ``c`` kept; same labels), so every loop below
    is the loop the firmware closes on that robot within its supply limit.
    """
    if motor is None:
        return model.linear_matrices(params)
    return model.driven_linear_matrices(params, motor)


def command_matrices(params: Params | None = None, motor: Motor | None = None) -> tuple[np.ndarray, np.ndarray]:
    """``A`` (7x7) and the input columns of ``(u, phi)`` (7x2) of the linear model
    (:func:`plant_matrices`: the motor-driven one through the driver when ``motor`` is given).

    ``b_u = (b_tau_L + b_tau_R)/2``, ``b_phi = (b_tau_R - b_tau_L)/2`` (module docstring).
    """
    A, B = plant_matrices(params, motor)
    i_l, i_r = model.INPUTS.index("tau_L"), model.INPUTS.index("tau_R")
    b_u = 0.5 * (B[:, i_l] + B[:, i_r])
    b_phi = 0.5 * (B[:, i_r] - B[:, i_l])
    return A, np.column_stack([b_u, b_phi])


def disturbance_column(name: str, states: tuple[str, ...], params: Params | None = None,
                       motor: Motor | None = None) -> np.ndarray:
    """Column of the linear model's ``B`` (:func:`plant_matrices`) for input ``name`` over the
    given model states."""
    _, B = plant_matrices(params, motor)
    j = model.INPUTS.index(name)
    return np.array([B[model.STATES.index(s), j] for s in states])


def check_controllable(A: np.ndarray, B: np.ndarray, what: str, states: tuple[str, ...] = ()) -> int:
    """Raise :class:`LoopPlantError` unless ``(A, B)`` is controllable; return the rank.

    The test is Popov-Belevitch-Hautus: ``(A, B)`` is controllable iff
    ``rank [A - lambda I, B] = n`` at every eigenvalue ``lambda`` of ``A``, which is
    equivalent to ``rank control.ctrb(A, B) = n``. PBH is used because it is the
    well-conditioned form: on the velocity plant (eigenvalues from 0 to 620 1/s) the
    smallest singular value of ``ctrb`` with unit-norm columns is 1e-8 of the largest,
    close to any rank tolerance, while PBH's is 2.5e-6 of ``||[A, B]||``. Tolerance: a
    singular value below ``1e-10 ||[A, B]||_2`` counts as zero.

    Returns
    -------
    int
        The rank (= n); the smallest PBH rank over the eigenvalues.
    """
    A = np.atleast_2d(np.asarray(A, dtype=float))
    n = A.shape[0]
    B = np.asarray(B, dtype=float).reshape(n, -1)
    if n == 0:
        return 0
    scale = np.linalg.norm(np.hstack([A, B]), 2)
    tol = 1e-10 * scale if scale > 0 else 0.0
    rank = n
    bad = []
    for lam in np.linalg.eigvals(A):
        sv = np.linalg.svd(np.hstack([A - lam * np.eye(n), B]), compute_uv=False)
        r = int(np.sum(sv > tol))
        if r < n:
            rank = min(rank, r)
            bad.append(lam)
    if bad:
        names = f" (states {', '.join(states)})" if states else ""
        modes = ", ".join(f"{complex(l).real:.4g}{complex(l).imag:+.4g}j" for l in bad)
        raise LoopPlantError(
            f"{what} is not controllable{names}: PBH rank {rank} < {n} at eigenvalue(s) {modes}; "
            "check the parameters (a zero mass, radius or track?)"
        )
    return rank


def check_stabilizable(A: np.ndarray, B: np.ndarray, what: str) -> None:
    """Raise :class:`LoopPlantError` if a mode with Re >= 0 is uncontrollable (PBH test).

    Used for composed plants such as the velocity plant, where a PID zero placed on a
    stable plant pole legitimately makes that (stable) mode uncontrollable.
    """
    A = np.atleast_2d(np.asarray(A, dtype=float))
    n = A.shape[0]
    B = np.asarray(B, dtype=float).reshape(n, -1)
    scale = np.linalg.norm(np.hstack([A, B]), 2)
    for lam in np.linalg.eigvals(A):
        if lam.real < -1e-9 * max(1.0, abs(lam)):
            continue
        sv = np.linalg.svd(np.hstack([A - lam * np.eye(n), B]), compute_uv=False)
        if np.sum(sv > 1e-10 * scale) < n:
            raise LoopPlantError(
                f"{what} is not stabilizable: the mode at {lam.real:.4g}{lam.imag:+.4g}j cannot be "
                "reached from its input; change the pitch gains"
            )


def balance_plant(params: Params | None = None, motor: Motor | None = None) -> ct.StateSpace:
    """The ``(alpha, v, alpha_dot)`` subsystem driven by ``u`` (x and theta are not needed).

    Outputs are the three states. Controllability from ``u`` is checked. ``motor``: the
    motor-driven robot through the driver (:func:`plant_matrices`).
    """
    A, Bc = command_matrices(params, motor)
    idx = [model.STATES.index(s) for s in _BALANCE_STATES]
    others = [i for i in range(len(model.STATES)) if i not in idx]
    # The subsystem is closed: alpha, v, alpha_dot do not depend on x, y, theta, theta_dot.
    assert np.all(A[np.ix_(idx, others)] == 0.0), "balance states depend on x, y, theta or theta_dot"
    Ab = A[np.ix_(idx, idx)]
    bb = Bc[idx, 0:1]
    check_controllable(Ab, bb, "the balance plant (alpha, v, alpha_dot) from u", _BALANCE_STATES)
    return ct.ss(Ab, bb, np.eye(3), np.zeros((3, 1)), states=list(_BALANCE_STATES), inputs=["u"],
                 outputs=list(_BALANCE_STATES), name="balance_plant")


def pitch_plant(params: Params | None = None, motor: Motor | None = None) -> ct.StateSpace:
    """Pitch loop plant ``alpha/u`` [rad / N m], states ``alpha, v, alpha_dot``."""
    bp = balance_plant(params, motor)
    return ct.ss(bp.A, bp.B, bp.C[0:1, :], bp.D[0:1, :], states=list(_BALANCE_STATES), inputs=["u"],
                 outputs=["alpha"], name="pitch_plant")


def yaw_rate_plant(params: Params | None = None, motor: Motor | None = None) -> ct.StateSpace:
    """Yaw-rate loop plant ``theta_dot/phi`` [rad/s / N m], one state ``theta_dot``."""
    A, Bc = command_matrices(params, motor)
    i = model.STATES.index("theta_dot")
    others = [k for k in range(len(model.STATES)) if k != i]
    assert np.all(A[i, others] == 0.0), "theta_dot depends on other states"
    a = A[i:i + 1, i:i + 1]
    b = Bc[i:i + 1, 1:2]
    check_controllable(a, b, "the yaw-rate plant (theta_dot) from phi", ("theta_dot",))
    return ct.ss(a, b, [[1.0]], [[0.0]], states=["theta_dot"], inputs=["phi"], outputs=["theta_dot"],
                 name="yaw_rate_plant")


def velocity_plant(pitch_gains: PIDGains, params: Params | None = None,
                   derivative_on: str = "measurement", motor: Motor | None = None) -> ct.StateSpace:
    """Velocity loop plant ``v/alpha_ref`` [m/s / rad] with the pitch loop closed.

    ``u = PITCH_SIGN * PID_alpha(alpha_ref - alpha)`` around :func:`balance_plant`, joined
    with ``control.interconnect``. States: ``alpha, v, alpha_dot`` and the pitch PID's.
    The balance plant's controllability is checked; of the composed plant only
    stabilizability (a PID zero may cancel a stable pole).
    """
    bp = balance_plant(params, motor)
    pid = pid_state_space(pitch_gains, PITCH_SIGN, "alpha_ref", "alpha", "u", derivative_on, name="pitch")
    sys = ct.interconnect([bp, pid], inplist=["alpha_ref"], outlist=["v"], inputs=["alpha_ref"],
                          outputs=["v"], name="velocity_plant", check_unused=False)
    # interconnect prefixes state names with the subsystem name; keep the physical ones plain
    labels = [s.removeprefix("balance_plant_") for s in sys.state_labels]
    sys = ct.ss(sys.A, sys.B, sys.C, sys.D, states=labels, inputs=["alpha_ref"], outputs=["v"],
                name="velocity_plant")
    check_stabilizable(sys.A, sys.B, "the velocity plant v/alpha_ref (pitch loop closed)")
    return sys


def pitch_loop(params: Params | None = None, motor: Motor | None = None) -> Loop:
    """The pitch loop: ``alpha_ref -> u -> alpha``, sign :data:`PITCH_SIGN` (``motor``: on the
    motor-driven robot through the driver, :func:`plant_matrices`)."""
    return Loop("pitch", pitch_plant(params, motor), PITCH_SIGN, "alpha_ref", "alpha", "u", "rad", "N m",
                disturbance="F_d", disturbance_b=disturbance_column("F_d", _BALANCE_STATES, params, motor),
                disturbance_unit="N")


def velocity_loop(pitch_gains: PIDGains, params: Params | None = None,
                  derivative_on: str = "measurement", motor: Motor | None = None) -> Loop:
    """The velocity loop: ``v_ref -> alpha_ref -> v`` around the closed pitch loop."""
    plant = velocity_plant(pitch_gains, params, derivative_on, motor)
    bd = np.zeros(plant.nstates)
    bd[:3] = disturbance_column("F_d", _BALANCE_STATES, params, motor)
    return Loop("velocity", plant, VELOCITY_SIGN, "v_ref", "v", "alpha_ref", "m/s", "rad",
                inner_gains=pitch_gains, inner_plant=balance_plant(params, motor), disturbance="F_d",
                disturbance_b=bd, disturbance_unit="N")


def yaw_rate_loop(params: Params | None = None, motor: Motor | None = None) -> Loop:
    """The yaw-rate loop: ``theta_dot_ref -> phi -> theta_dot``, sign :data:`YAW_RATE_SIGN`."""
    return Loop("yaw_rate", yaw_rate_plant(params, motor), YAW_RATE_SIGN, "theta_dot_ref", "theta_dot", "phi",
                "rad/s", "N m", disturbance="tau_d",
                disturbance_b=disturbance_column("tau_d", ("theta_dot",), params, motor), disturbance_unit="N m")


def closed_loop_matrices(plant_a: np.ndarray, plant_b: np.ndarray, plant_c: np.ndarray,
                         gains: PIDGains, sign: float, derivative_on: str = "measurement"):
    """Closed loop ``setpoint -> (measurement, command)`` by state-space algebra (fast path).

    Same system as :func:`closed_loop` (a test checks it), for use inside optimizers.
    The plant must be strictly proper (D = 0). States: plant, then PID.

    Returns
    -------
    A, B, C, D : ndarray
        ``C`` and ``D`` have two rows: measurement, command.
    """
    Ak, Bk, Ck, Dk, _ = pid_matrices(gains, sign, derivative_on)
    Ap, bp, cp = (np.atleast_2d(plant_a), np.asarray(plant_b).reshape(-1, 1),
                  np.asarray(plant_c).reshape(1, -1))
    n, m = Ap.shape[0], Ak.shape[0]
    # controller: command = Ck xk + Dk[0] r + Dk[1] y,  y = cp x
    dr, dy = Dk[0, 0], Dk[0, 1]
    A = np.zeros((n + m, n + m))
    A[:n, :n] = Ap + dy * bp @ cp
    A[:n, n:] = bp @ Ck
    A[n:, :n] = Bk[:, 1:2] @ cp
    A[n:, n:] = Ak
    B = np.vstack([bp * dr, Bk[:, 0:1]])
    C = np.vstack([np.hstack([cp, np.zeros((1, m))]), np.hstack([dy * cp, Ck])])
    D = np.array([[0.0], [dr]])
    return A, B, C, D


def closed_loop(loop: Loop, gains: PIDGains, derivative_on: str = "measurement") -> ct.StateSpace:
    """Closed loop ``setpoint -> [measurement, command]`` of one loop, via ``control.interconnect``.

    Internal: every state of plant and PID is kept (no cancellation), so its poles are
    the true closed-loop eigenvalues, hidden modes included.
    """
    pid = pid_state_space(gains, loop.sign, loop.setpoint, loop.measurement, loop.command, derivative_on,
                          name=f"{loop.name}_pid")
    plant = ct.ss(loop.plant.A, loop.plant.B, loop.plant.C, loop.plant.D,
                  states=list(loop.plant.state_labels), inputs=[loop.command], outputs=[loop.measurement],
                  name=f"{loop.name}_plant")
    return ct.interconnect([plant, pid], inplist=[loop.setpoint], outlist=[loop.measurement, loop.command],
                           inputs=[loop.setpoint], outputs=[loop.measurement, loop.command],
                           name=f"{loop.name}_closed_loop")

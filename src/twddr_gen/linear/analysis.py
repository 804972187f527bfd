r"""Analysis of one PID loop: stability, margins, sensitivity, step response, sampled check.

For a loop with signed plant :math:`G = \sigma P` (:class:`twddr_gen.linear.loops.Loop`)
and the PID of paper eq. (68) with a derivative filter (:mod:`twddr_gen.linear.pid`),

.. math::

    C(s) = K_P + \frac{K_I}{s} + \frac{K_D s}{T_f s + 1}, \qquad L(s) = C(s)\,G(s),

:func:`analyse_loop` reports

* **stability** from the closed-loop poles (roots of :math:`1 + L`, and the eigenvalues
  of the state-space interconnection) *and* the Nyquist criterion: the encirclement
  count :math:`N` of :math:`-1` by :math:`L(j\omega)` (``control.nyquist_response``,
  positive clockwise) must equal :math:`-P`, :math:`P` the open-loop right-half-plane
  poles. Margins alone never decide stability (an unstable plant has a gain-reduction
  margin).
* **margins** both ways and the peak sensitivity (:mod:`.margins`), of the continuous
  loop and of the loop with the half-sample delay :math:`e^{-sT_s/2}` of the hold.
* **step response** of the set point to the measurement, with the PID as
  :class:`twddr_gen.controllers.pid.PID` runs it (derivative on the measurement, so the
  set-point path is :math:`K_P + K_I/s`): rise (10-90 %), 2 % settling, overshoot, from
  ``control.step_info``.
* **sampled-data check** (:mod:`.sampled`): spectral radius of the hold-equivalent
  closed loop under the discrete PID at :math:`T_s`.

Pole/zero cancellation at the origin (PITFALLS.md, :mod:`.transfer`). The pitch plant's
zero at :math:`s = 0` cancels the PID integrator exactly in :math:`L`; the cancelled mode
stays in the state-space interconnection and is reported as a *hidden mode* (for the
pitch loop: the speed drift at :math:`s = 0`, unobservable from :math:`\alpha`, which
the velocity loop closes).
"""

from __future__ import annotations

import math
import warnings
from dataclasses import dataclass, field
from typing import Any

import control as ct
import numpy as np

from ..controllers.pid import DEFAULT_SAMPLE_TIME_S, PIDGains
from .loops import Loop, closed_loop_matrices
from .margins import Margins, frequency_grid, loop_margins
from .pid import pid_setpoint_transfer_function, pid_transfer_function
from .response import ModalResponse, StepMetrics, step_metrics
from .sampled import sampled_spectral_radius
from .transfer import cancel_origin, closed_loop, closed_loop_poles, transfer_function
from .transfer import poles as tf_poles

__all__ = ["DISTURBANCE_PULSES", "LoopAnalysis", "analyse_loop", "loop_transfer_function"]

#: Disturbance pulses of the paper's experiments, (amplitude, width [s]): 7.1 applies
#: ``F_d`` pulses of up to 50 N lasting 5 % of a 1 s period; 7.2 applies ``tau_d`` pulses
#: of up to 20 N m (the same width is assumed; the paper gives none).
DISTURBANCE_PULSES: dict[str, tuple[float, float]] = {"F_d": (50.0, 0.05), "tau_d": (20.0, 0.05)}


def loop_transfer_function(gains: PIDGains, plant: ct.TransferFunction, name: str = "L",
                           inputs: str = "e", outputs: str = "y") -> ct.TransferFunction:
    """:math:`L = C G` with the exact origin pairs cancelled (:func:`.transfer.cancel_origin`).

    ``plant`` is the signed plant from :func:`.transfer.transfer_function`.
    """
    return cancel_origin(pid_transfer_function(gains) * plant, name, inputs, outputs)


@dataclass(frozen=True)
class LoopAnalysis:
    """Everything reported about one loop under one gain set (see the module docstring).

    Attributes
    ----------
    loop : Loop
    gains : PIDGains
    label : str
        Name of the gain set (``"Table 1"``, ``"designed"``).
    L : control.TransferFunction
        Loop transfer function :math:`L = C G`, origin pairs cancelled (input ``e``,
        output the measurement); also :attr:`loop_tf`.
    closed_loop_tf : control.TransferFunction
        The set-point-to-measurement closed loop (minimal, 2-DOF PID).
    poles : ndarray
        Closed-loop poles seen from the set point (hidden modes excluded) [1/s].
    hidden_modes : ndarray
        Eigenvalues of the full interconnection not among ``poles`` [1/s].
    open_loop_rhp : int
        Right-half-plane poles of ``L`` (P of the Nyquist criterion).
    nyquist_count : int or None
        Encirclements of -1 by ``control.nyquist_response(L)`` (N; must be -P).
    stable : bool
        Closed-loop poles in the open left half-plane, Nyquist count consistent and no
        hidden mode in the open right half-plane.
    internally_stable : bool
        Every eigenvalue of the interconnection, hidden ones included, strictly stable.
    margins : Margins
        Of the continuous loop (what ``control.stability_margins`` reports).
    margins_sampled : Margins
        Of the loop with the half-sample delay ``exp(-s T_s/2)`` of the zero-order hold,
        the usual first-order model of sampling, and the computation delay where there is
        one (``exp(-s (T_s/2 + n T_s))``); the design targets use these.
    step : StepMetrics or None
        From ``control.step_info`` (None when unstable).
    step_time, step_output : ndarray
        The step response for plots (empty when unstable).
    sampled_radius : float
        Spectral radius of the sampled-data closed loop at ``sample_time_s``.
    disturbance_peak : float
        Peak ``|measurement|`` of the linear closed loop after the paper's disturbance
        pulse (:data:`DISTURBANCE_PULSES`; for the velocity loop with both loops closed,
        for the pitch loop with the velocity loop open as in paper 7.1); nan if unstable.
    notes : tuple of str
    """

    loop: Loop
    gains: PIDGains
    label: str
    L: ct.TransferFunction
    closed_loop_tf: ct.TransferFunction
    poles: np.ndarray
    hidden_modes: np.ndarray
    open_loop_rhp: int
    nyquist_count: int | None
    stable: bool
    internally_stable: bool
    margins: Margins
    margins_sampled: Margins
    step: StepMetrics | None
    step_time: np.ndarray
    step_output: np.ndarray
    sampled_radius: float
    sample_time_s: float
    disturbance_peak: float = math.nan
    notes: tuple[str, ...] = field(default=())

    @property
    def loop_tf(self) -> ct.TransferFunction:
        """The loop transfer function :attr:`L`."""
        return self.L


def _match(full: np.ndarray, subset: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Split ``full`` into the entries nearest to ``subset`` (greedy) and the rest."""
    remaining = list(np.asarray(full, complex))
    matched = []
    for p in np.asarray(subset, complex):
        if not remaining:
            break
        j = int(np.argmin([abs(p - q) for q in remaining]))
        matched.append(remaining.pop(j))
    return np.array(matched, complex), np.array(remaining, complex)


def _stability_tol(values: np.ndarray) -> float:
    return 1e-9 * max(1.0, float(np.max(np.abs(values)))) if values.size else 1e-9


def analyse_loop(loop: Loop, gains: PIDGains, label: str = "", sample_time_s: float = DEFAULT_SAMPLE_TIME_S,
                 derivative_on: str = "measurement", plant_tf: ct.TransferFunction | None = None,
                 step_horizon_s: float | None = None, delay_samples: int = 0) -> LoopAnalysis:
    """Analyse one loop under one set of gains (stability, margins, Ms, step, sampled check).

    Parameters
    ----------
    loop : Loop
        From :mod:`twddr_gen.linear.loops`.
    gains : PIDGains
        Positive gains; the loop's sign is applied by ``loop``.
    label : str
        Name of the gain set, for reports.
    sample_time_s : float
        Controller sample time for the sampled-data check [s].
    derivative_on : {"measurement", "error"}
        PID form for the set-point path (``pid.PID`` differentiates the measurement).
    plant_tf : control.TransferFunction, optional
        Precomputed :func:`.transfer.transfer_function` of ``loop.signed_plant``.
    step_horizon_s : float, optional
        Length of the plotted step response [s]; default: 1.5 times the settling time.
    delay_samples : int
        Computation delay [samples]: the sampled margins use the delay ``T_s/2 + n T_s``
        (hold and computation) up to the Nyquist frequency ``pi/T_s``, and the sampled check
        the command ``n`` samples late.

    Returns
    -------
    LoopAnalysis
    """
    notes: list[str] = []
    G = plant_tf if plant_tf is not None else transfer_function(loop.signed_plant)
    L = loop_transfer_function(gains, G, f"L_{loop.name}", "e", loop.measurement)

    # closed-loop poles: full interconnection vs input-output (origin pairs cancelled)
    A, B, Cm, D = closed_loop_matrices(loop.plant.A, loop.plant.B, loop.plant.C, gains, loop.sign, derivative_on)
    full = np.linalg.eigvals(A) if A.size else np.zeros(0, complex)
    io_roots = closed_loop_poles(L)
    poles, hidden = _match(full, io_roots)
    tol = _stability_tol(full)
    io_stable = bool(np.all(poles.real < -tol))
    hidden_ok = bool(np.all(hidden.real <= tol))
    internally_stable = bool(np.all(full.real < -tol))
    for h in hidden:
        kind = "at the origin" if abs(h) <= tol else f"at {h.real:.4g}{h.imag:+.4g}j"
        what = " (the speed drift, unobservable from alpha; the velocity loop closes it)" \
            if loop.name == "pitch" and abs(h) <= tol else ""
        notes.append(f"hidden mode {kind}{what}")

    open_poles = tf_poles(L)
    open_rhp = int(np.sum(open_poles.real > _stability_tol(open_poles)))
    grid = frequency_grid(L)
    n_count: int | None
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        try:
            n_count = int(ct.nyquist_response(L, omega_limits=(min(grid[0] / 10.0, 1e-6), grid[-1] * 1e3),
                                              omega_num=5000).count)
        except Exception as exc:  # pragma: no cover - reported, not fatal
            n_count = None
            notes.append(f"Nyquist count failed: {exc}")
    for wmsg in caught:
        notes.append(f"nyquist_response: {wmsg.message}")
    nyquist_ok = n_count is not None and n_count == -open_rhp
    if n_count is not None and not nyquist_ok and io_stable:
        notes.append(f"Nyquist count N = {n_count} but -P = {-open_rhp}: poles and Nyquist disagree")
    stable = io_stable and hidden_ok and nyquist_ok

    margins = loop_margins(L, grid)
    delay = sample_time_s / 2.0 + delay_samples * sample_time_s
    margins_sampled = loop_margins(L, frequency_grid(L, delay=delay, nyquist=math.pi / sample_time_s), delay=delay)

    # closed loop set point -> measurement, minimal
    Lr = cancel_origin(pid_setpoint_transfer_function(gains, derivative_on) * G)
    closed_tf = closed_loop(Lr, L, loop.setpoint, loop.measurement, name=f"T_{loop.name}")

    step: StepMetrics | None = None
    t_out = np.zeros(0)
    y_out = np.zeros(0)
    modal = ModalResponse(A)
    if stable:
        sys_for_info: Any = closed_tf
        if hidden.size == 0:
            sys_for_info = ct.ss(A, B, Cm[0:1], D[0:1])
        # time vector: long enough for the slowest pole to decay by e^-8, fine enough
        # for the fastest one that matters (python-control's own choice can be too short)
        slow = float(np.min(np.abs(poles.real))) if poles.size else 1.0
        t_end = min(8.0 / slow, 1e5)
        t_info = np.linspace(0.0, t_end, 20001)
        try:
            info = ct.step_info(sys_for_info, timepts=t_info)
            step = StepMetrics.from_step_info(info)
        except IndexError:  # no 10-90 % crossing on the grid; use the modal response
            y_info, _ = modal.step(B[:, 0], Cm[0], D[0, 0], t_info)
            step = step_metrics(t_info, y_info, float(closed_tf.dcgain()))
            notes.append("control.step_info failed (IndexError); step metrics from the modal response")
        horizon = step_horizon_s or (1.5 * step.settling_time if math.isfinite(step.settling_time) else t_end)
        t_out = np.linspace(0.0, horizon, 1500)
        y_out, _ = modal.step(B[:, 0], Cm[0], D[0, 0], t_out)
    else:
        notes.append("closed loop unstable: no step metrics, margins do not apply")

    dpeak = math.nan
    if stable and loop.disturbance_b is not None and loop.disturbance in DISTURBANCE_PULSES:
        amp, width = DISTURBANCE_PULSES[loop.disturbance]
        bd = np.zeros((A.shape[0], 1))
        bd[: loop.disturbance_b.size, 0] = loop.disturbance_b
        slow = float(np.min(np.abs(poles.real))) if poles.size else 1.0
        tp = np.linspace(0.0, max(min(8.0 / slow, 1e4), 20 * width), 20001)
        yd, _ = modal.step(bd[:, 0], Cm[0], 0.0, tp)
        yd_late, _ = modal.step(bd[:, 0], Cm[0], 0.0, np.maximum(tp - width, 0.0))
        pulse = amp * (yd - np.where(tp > width, yd_late, 0.0))
        dpeak = float(np.max(np.abs(pulse)))
    radius = sampled_spectral_radius(loop, gains, sample_time_s,
                                     hidden_at_origin=int(np.sum(np.abs(hidden) <= tol)), delay_samples=delay_samples)
    if stable and radius >= 1.0:
        notes.append(f"unstable when sampled at {sample_time_s * 1e3:g} ms (|z| = {radius:.4f})")
    return LoopAnalysis(loop, gains, label, L, closed_tf, poles, hidden, open_rhp, n_count, stable,
                        internally_stable, margins, margins_sampled, step, t_out, y_out, radius, sample_time_s,
                        dpeak, tuple(notes))

r"""Sampled-data closed loops: the zero-order-hold plant under the PIDs as they run.

The plant :math:`\dot x = A x + b u` is held over each sample (zero-order hold,
``control.sample_system(..., "zoh")``). A cascade of PIDs (outer to inner, each with its
gains and loop sign) reads its measurements :math:`y_j = c_j x_k` in the same sample; the
outer PID's output is the inner one's set point and the innermost output drives the
plant. Each PID is :func:`twddr_gen.linear.pid.sampled_pid_matrices`, the discrete model
of ``PID.update``; :func:`sampled_closed_loop` joins them by matrix algebra (the design
search calls it for every candidate), and ``tests/test_tune_analysis.py`` checks it
against ``control.interconnect`` of the same discrete systems and against stepping
``controllers.pid.PID``. Spectral radius < 1 means stable when sampled.
"""

from __future__ import annotations

from typing import Callable, NamedTuple, Sequence

import control as ct
import numpy as np

from ..controllers.cascade import PITCH_SIGN
from ..controllers.pid import DEFAULT_SAMPLE_TIME_S, PIDGains
from .loops import Loop
from .pid import sampled_pid_matrices

__all__ = ["zoh_matrices", "sampled_closed_loop", "SampledSetup", "sampled_setup", "spectral_radius",
           "sampled_spectral_radius"]


def zoh_matrices(A: np.ndarray, B: np.ndarray, sample_time_s: float) -> tuple[np.ndarray, np.ndarray]:
    """``(Phi, Gamma)`` of ``x[k+1] = Phi x[k] + Gamma u[k]``: ``control.sample_system`` with a hold."""
    A = np.atleast_2d(np.asarray(A, float))
    B = np.asarray(B, float).reshape(A.shape[0], -1)
    n = A.shape[0]
    d = ct.sample_system(ct.ss(A, B, np.eye(n), np.zeros((n, B.shape[1]))), sample_time_s, method="zoh")
    return np.asarray(d.A), np.asarray(d.B)


def sampled_closed_loop(plant_a: np.ndarray, plant_b: np.ndarray, measurements: Sequence[np.ndarray],
                        chain: Sequence[tuple[PIDGains, float]], sample_time_s: float,
                        zoh: tuple[np.ndarray, np.ndarray] | None = None, delay_samples: int = 0
                        ) -> tuple[np.ndarray, np.ndarray]:
    r"""Sampled-data closed loop of a PID cascade (module docstring).

    Parameters
    ----------
    plant_a, plant_b : ndarray
        Continuous plant, one input.
    measurements : sequence of ndarray
        Output row :math:`c_j` of each PID's measurement, outer to inner.
    chain : sequence of (PIDGains, sign)
        The PIDs, outer to inner.
    sample_time_s : float
    zoh : (Phi_p, Gamma_p), optional
        Precomputed :func:`zoh_matrices` of the plant at ``sample_time_s``.
    delay_samples : int
        Computation delay: the command acts ``delay_samples`` samples after it is computed
        (:class:`twddr_gen.controllers.delay.CommandDelay`; a shift register of that many
        states after the PIDs' in ``z``).

    Returns
    -------
    Phi, Gamma : ndarray
        ``z[k+1] = Phi z[k] + Gamma r[k]`` with ``z = (x, then I, D, y_prev per PID)``.
    """
    A = np.atleast_2d(plant_a)
    n = A.shape[0]
    if zoh is None:
        zoh = zoh_matrices(A, np.asarray(plant_b, float).reshape(n, 1), sample_time_s)
    Phi_p, Gam_p = zoh
    d = int(delay_samples)
    N = n + 3 * len(chain) + d
    # every signal as a row over (state z, external set point r): signal = row @ (z, r)
    eye = np.eye(N + 1)
    rows = np.zeros((N, N + 1))
    command = eye[N]
    for j, ((gains, sign), c_row) in enumerate(zip(chain, measurements)):
        base = n + 3 * j
        pid = sampled_pid_matrices(gains, sample_time_s, sign)
        y = np.zeros(N + 1)
        y[:n] = np.asarray(c_row, float).ravel()
        z = eye[base:base + 3]
        rows[base:base + 3] = pid.A @ z + np.outer(pid.B[:, 0], command) + np.outer(pid.B[:, 1], y)
        command = pid.C[0] @ z + pid.D[0, 0] * command + pid.D[0, 1] * y
    rows[:n, :n] = Phi_p
    applied = command
    if d:  # stage 1 takes the new command, each stage the one before's; the plant the last
        first = n + 3 * len(chain)
        rows[first] = command
        for i in range(1, d):
            rows[first + i] = eye[first + i - 1]
        applied = eye[first + d - 1]
    rows[:n] += np.asarray(Gam_p).reshape(n, 1) @ applied[None, :]
    return rows[:, :N], rows[:, N]


class SampledSetup(NamedTuple):
    """What :func:`sampled_closed_loop` needs for one loop, the hold precomputed.

    ``measurements`` are the output rows outer to inner; ``chain(gains)`` gives the PID
    chain (outer to inner) for the loop's own gains.
    """

    plant_a: np.ndarray
    plant_b: np.ndarray
    measurements: list[np.ndarray]
    chain: Callable[[PIDGains], list[tuple[PIDGains, float]]]
    zoh: tuple[np.ndarray, np.ndarray]


def sampled_setup(loop: Loop, sample_time_s: float) -> SampledSetup:
    """:class:`SampledSetup` of ``loop``: the velocity loop runs the whole cascade
    (balance plant, velocity PID then pitch PID), the others their own plant and PID."""
    if loop.inner_plant is not None and loop.inner_gains is not None:
        bp = loop.inner_plant
        names = list(bp.output_labels)
        meas = [bp.C[names.index(loop.measurement)], bp.C[names.index("alpha")]]
        inner = loop.inner_gains

        def chain(g: PIDGains) -> list[tuple[PIDGains, float]]:
            return [(g, loop.sign), (inner, PITCH_SIGN)]
        a, b = bp.A, bp.B
    else:
        meas = [loop.plant.C[0]]

        def chain(g: PIDGains) -> list[tuple[PIDGains, float]]:
            return [(g, loop.sign)]
        a, b = loop.plant.A, loop.plant.B
    a = np.atleast_2d(np.asarray(a, float))
    b = np.asarray(b, float).reshape(a.shape[0], 1)
    return SampledSetup(a, b, meas, chain, zoh_matrices(a, b, sample_time_s))


def spectral_radius(Phi: np.ndarray, hidden_at_origin: int = 0) -> float:
    """Largest ``|z|`` of ``Phi``, leaving out the ``hidden_at_origin`` eigenvalues nearest 1."""
    z = np.linalg.eigvals(Phi)
    if hidden_at_origin:
        z = np.delete(z, np.argsort(np.abs(z - 1.0))[:hidden_at_origin])
    return float(np.max(np.abs(z))) if z.size else 0.0


def sampled_spectral_radius(loop: Loop, gains: PIDGains, sample_time_s: float = DEFAULT_SAMPLE_TIME_S,
                            hidden_at_origin: int = 0, setup: SampledSetup | None = None,
                            delay_samples: int = 0) -> float:
    """Largest ``|z|`` of the sampled closed loop (< 1: stable when sampled at ``T_s``).

    For the velocity loop the whole cascade is sampled (balance plant, pitch PID and
    velocity PID at the same rate, outer first, as ``controllers.cascade`` runs them).
    ``hidden_at_origin`` eigenvalues nearest ``z = 1`` are left out: the continuous
    loop's hidden modes at ``s = 0`` (equilibrium families such as the speed drift of
    the pitch loop alone), which map to ``z = 1`` exactly. ``delay_samples``: the computation
    delay (:func:`sampled_closed_loop`).
    """
    st = setup if setup is not None else sampled_setup(loop, sample_time_s)
    Phi, _ = sampled_closed_loop(st.plant_a, st.plant_b, st.measurements, st.chain(gains), sample_time_s,
                                 zoh=st.zoh, delay_samples=delay_samples)
    return spectral_radius(Phi, hidden_at_origin)

r"""Time responses of a closed loop: step metrics and the modal step response.

:class:`ModalResponse` is the one implementation of the step and impulse responses
from rest of :math:`\dot x = A x + B u`, :math:`y = C x + D u`, by modal decomposition
:math:`A = V \Lambda V^{-1}`:

.. math::

    y_{step}(t) = D + \sum_i (C v_i)(w_i^T B)\,\frac{e^{\lambda_i t} - 1}{\lambda_i},
    \qquad y_{imp}(t) = \sum_i (C v_i)(w_i^T B)\,e^{\lambda_i t},

with :math:`(e^{\lambda t}-1)/\lambda \to t` for an eigenvalue at the origin (within
:data:`ORIGIN_EIG_RTOL` of the largest). Why not ``control.step_response``: the design
search evaluates thousands of candidates with two or three responses each, and on the
velocity closed loop (7 states, 500 points) ``control.step_response`` is several times
slower than the modal form, and the modal form also gives the exact final value. The two agree
to 1e-9 (``tests/test_tune_analysis.py``). A defective :math:`A` (ill-conditioned
eigenvectors) falls back to exact zero-order-hold stepping on the uniform grid.

:func:`step_metrics` computes rise time, settling time and overshoot exactly as
``control.step_info`` does (same definitions, same numbers on the same data), for the
search, which uses a tighter settling band.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np
import scipy.linalg

__all__ = ["ORIGIN_EIG_RTOL", "StepMetrics", "step_metrics", "ModalResponse", "modal_step"]

#: Eigenvalues with ``|lambda|`` below this times ``max(1, max |lambda|)`` are at the origin.
ORIGIN_EIG_RTOL: float = 1e-9

#: Eigenvector matrices with a condition number above this are treated as defective.
MAX_EIGVEC_CONDITION: float = 1e8


@dataclass(frozen=True)
class StepMetrics:
    """Unit-step metrics with the definitions of ``control.step_info``.

    ``rise_time`` 10-90 % of the final value [s]; ``settling_time`` first time after
    which the response stays within 2 % of the final value [s] (nan if it has not
    settled within the horizon); ``overshoot`` and ``undershoot`` in percent.
    """

    rise_time: float
    settling_time: float
    overshoot: float
    undershoot: float
    final_value: float
    peak: float

    @staticmethod
    def from_step_info(info: dict[str, float]) -> "StepMetrics":
        return StepMetrics(info["RiseTime"], info["SettlingTime"], info["Overshoot"], info["Undershoot"],
                           info["SteadyStateValue"], info["Peak"])


def step_metrics(t: np.ndarray, y: np.ndarray, yfinal: float | np.ndarray, threshold: float = 0.02,
                 rise_limits: tuple[float, float] = (0.1, 0.9)) -> StepMetrics:
    """Step metrics of a sampled response, exactly as ``control.step_info`` computes them."""
    y = np.asarray(y, dtype=float)
    yfinal = float(yfinal)
    if not (math.isfinite(yfinal) and yfinal != 0.0):
        return StepMetrics(math.nan, math.nan, math.nan, math.nan, yfinal, float(np.max(np.abs(y))))
    sgn = math.copysign(1.0, yfinal)
    lo = np.nonzero(sgn * (y - rise_limits[0] * yfinal) >= 0)[0]
    hi = np.nonzero(sgn * (y - rise_limits[1] * yfinal) >= 0)[0]
    rise = float(t[hi[0]] - t[lo[0]]) if lo.size and hi.size else math.nan
    outside = np.nonzero(np.abs(y / yfinal - 1.0) >= threshold)[0]
    settled = 0 if outside.size == 0 else outside[-1] + 1
    settling = float(t[settled]) if settled < len(t) else math.nan
    dy = np.abs((sgn * y).max()) - abs(yfinal)
    overshoot = abs(100.0 * dy / yfinal) if dy > 0 else 0.0
    y_us = y[(sgn * y).argmin()]
    undershoot = -100.0 * y_us / yfinal if sgn * y_us < 0 else 0.0
    return StepMetrics(rise, settling, float(overshoot), float(undershoot), float(yfinal),
                       float(np.max(np.abs(y))))


class ModalResponse:
    """Eigen-decomposition of a closed-loop ``A``, reused for several responses.

    Parameters
    ----------
    A : ndarray, shape (n, n)
    """

    def __init__(self, A: np.ndarray) -> None:
        self.A = np.atleast_2d(np.asarray(A, dtype=float))
        n = self.A.shape[0]
        self.lam: np.ndarray
        self.V: np.ndarray
        self.lam, self.V = np.linalg.eig(self.A) if n else (np.zeros(0, complex), np.zeros((0, 0)))
        self.diagonalizable = bool(n == 0 or np.linalg.cond(self.V) < MAX_EIGVEC_CONDITION)
        self.scale = max(1.0, float(np.max(np.abs(self.lam)))) if n else 1.0
        self.at_origin = np.abs(self.lam) < ORIGIN_EIG_RTOL * self.scale

    def hidden_origin(self) -> int:
        """Number of eigenvalues at the origin."""
        return int(np.sum(self.at_origin))

    def _coef(self, b: np.ndarray, C: np.ndarray) -> np.ndarray:
        return (C @ self.V) * np.linalg.solve(self.V, np.asarray(b, dtype=complex))

    def step(self, b: np.ndarray, C: np.ndarray, d: np.ndarray | float, t: np.ndarray
             ) -> tuple[np.ndarray, Any]:
        """Unit-step response from rest and its final value.

        Parameters
        ----------
        b : ndarray, shape (n,)
            Input column.
        C : ndarray, shape (p, n) or (n,)
        d : float or ndarray, shape (p,)
            Feedthrough.
        t : ndarray
            Times [s] (uniform if ``A`` is defective).

        Returns
        -------
        y : ndarray, shape (p, len(t)) (or (len(t),) for a 1-d ``C``)
        yfinal : ndarray, shape (p,) (or float)
            Limit for t -> inf; inf where a mode that reaches the output is unstable or
            at the origin.
        """
        C2 = np.atleast_2d(np.asarray(C, dtype=float))
        d2 = np.broadcast_to(np.asarray(d, dtype=float).ravel(), (C2.shape[0],)).copy()
        t = np.asarray(t, dtype=float)
        if self.A.shape[0] == 0:
            y, yf = np.repeat(d2[:, None], len(t), axis=1), d2.copy()
        elif self.diagonalizable:
            y, yf = self._modal_step(np.asarray(b, float), C2, d2, t)
        else:
            y, yf = self._stepped(np.asarray(b, float), C2, d2, t)
        if np.ndim(C) == 1:
            return y[0], float(yf[0])
        return y, yf

    def _modal_step(self, b: np.ndarray, C: np.ndarray, d: np.ndarray, t: np.ndarray
                    ) -> tuple[np.ndarray, np.ndarray]:
        coef = self._coef(b, C)  # (p, n)
        small = self.at_origin
        lam = np.where(small, 1.0, self.lam)
        with np.errstate(over="ignore", invalid="ignore"):
            phi = np.where(small[:, None], t[None, :], np.expm1(np.outer(self.lam, t)) / lam[:, None])
        y = d[:, None] + np.real(coef @ phi)
        size = np.abs(coef)
        reaches = size > ORIGIN_EIG_RTOL * max(float(size.max()), 1e-300)
        not_decaying = self.lam.real >= -ORIGIN_EIG_RTOL * self.scale
        yfinal = d + np.real(np.sum(np.where(small[None, :], 0.0, -coef / lam), axis=1))
        yfinal = np.where(np.any(reaches & not_decaying[None, :], axis=1), math.inf, yfinal)
        return y, yfinal

    def _stepped(self, b: np.ndarray, C: np.ndarray, d: np.ndarray, t: np.ndarray
                 ) -> tuple[np.ndarray, np.ndarray]:
        n = self.A.shape[0]
        dt = float(t[1] - t[0])
        M = scipy.linalg.expm(np.block([[self.A, b.reshape(n, 1)], [np.zeros((1, n + 1))]]) * dt)
        Phi, Gam = M[:n, :n], M[:n, n]
        x = np.zeros(n)
        ys = np.empty((C.shape[0], len(t)))
        for k in range(len(t)):
            ys[:, k] = C @ x + d
            x = Phi @ x + Gam
        try:
            yfinal = d - C @ np.linalg.solve(self.A, b)
        except np.linalg.LinAlgError:
            yfinal = np.full(C.shape[0], math.inf)
        return ys, yfinal

    def impulse(self, b: np.ndarray, c: np.ndarray, t: np.ndarray) -> np.ndarray:
        """Unit-impulse response :math:`c\\,e^{At} b` of one output, shape (len(t),)."""
        with np.errstate(over="ignore"):
            return np.real(self._coef(b, np.asarray(c, float)) @ np.exp(np.outer(self.lam, t)))


def modal_step(A: np.ndarray, B: np.ndarray, C: np.ndarray, D: np.ndarray, t: np.ndarray
               ) -> tuple[np.ndarray, np.ndarray]:
    """Unit-step response from input 0 of ``(A, B, C, D)``: ``y`` (p, len(t)) and ``yfinal`` (p,)."""
    B = np.atleast_2d(np.asarray(B, float))
    D = np.atleast_2d(np.asarray(D, float))
    b = B[:, 0] if B.size else np.zeros(np.atleast_2d(A).shape[0])
    return ModalResponse(A).step(b, np.atleast_2d(C), D[:, 0], t)

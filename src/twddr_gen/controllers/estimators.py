r"""State estimators a robot's firmware runs: plain floats per sample, no allocation.

Complementary filter for pitch
------------------------------
The gyro's pitch rate integrates to an angle that drifts with the gyro bias; the
accelerometer's tilt ``atan2(-a_x, a_z)`` (at rest ``a = (-g sin(alpha), 0, g cos(alpha))``,
docs/conventions.md) has no drift but carries the robot's own acceleration and the sensor's
noise. With time constant :math:`\tau` and sample time :math:`T_s`,

.. math::

    \hat\alpha_k = a\,(\hat\alpha_{k-1} + T_s\,\omega_{y,k}) + (1 - a)\,\alpha_{acc,k},
    \qquad a = \frac{\tau}{\tau + T_s},

the discrete form of :math:`\hat\alpha = \frac{\tau s}{\tau s + 1}\frac{\omega_y}{s} +
\frac{1}{\tau s + 1}\alpha_{acc}`: the gyro path is high-passed, the accelerometer path
low-passed, and the two transfer functions sum to one (so a noiseless, bias-free pair of
sensors gives the true angle at every frequency; ``tests/test_estimators.py``).

Steady-state Kalman filter
--------------------------
:class:`SteadyKalman` runs a discrete filter with a fixed gain on a linear model,

.. math::

    \hat x_{k|k} = \hat x_{k|k-1} + L (y_k - C \hat x_{k|k-1} - D u_{k-1}), \qquad
    \hat x_{k+1|k} = A \hat x_{k|k} + B u_k,

with the matrices and the gain :math:`L` computed elsewhere
(:mod:`twddr_gen.linear.estimation` designs them with python-control from the sensor noise
figures and hands them over as a :class:`KalmanGain`, plain numbers); this module has no
python-control (the firmware's side). :math:`L` here is the *filter* gain
:math:`P C^T (C P C^T + R)^{-1}` (:math:`P` the a-priori covariance); ``control.dlqe``
returns the *predictor* gain, which is :math:`A L`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Sequence

import numpy as np

from .faults import FAULT_INPUT, FAULT_STATE, FaultRecord

__all__ = ["ComplementaryFilter", "accel_pitch", "SteadyKalman", "KalmanGain"]


Matrix = tuple[tuple[float, ...], ...]


@dataclass(frozen=True)
class KalmanGain:
    """A designed steady-state Kalman filter, as plain numbers a firmware can hold.

    ``A`` (n, n), ``B`` (n, m), ``C`` (p, n), ``D`` (p, m): the discrete model at
    ``sample_time_s`` (``x+ = A x + B u``, ``y = C x + D u_prev``); ``L`` (n, p): the filter
    gain (:class:`SteadyKalman`); ``states``, ``inputs``, ``outputs``: their labels.
    """

    A: Matrix
    B: Matrix
    C: Matrix
    D: Matrix
    L: Matrix
    sample_time_s: float
    states: tuple[str, ...]
    inputs: tuple[str, ...]
    outputs: tuple[str, ...]

    def filter(self) -> "SteadyKalman":
        """A fresh :class:`SteadyKalman` running this design."""
        return SteadyKalman(self.A, self.B, self.C, self.D, self.L)


def accel_pitch(accel_x: float, accel_z: float) -> float:
    """The pitch the accelerometer reads at rest [rad]: ``atan2(-a_x, a_z)``."""
    return math.atan2(-accel_x, accel_z)


class ComplementaryFilter:
    """Pitch from the gyro's pitch rate and the accelerometer's tilt (module docstring).

    Parameters
    ----------
    time_constant_s : float
        :math:`\\tau` [s]: below :math:`1/\\tau` the accelerometer decides, above it the gyro.
    sample_time_s : float
        :math:`T_s` [s].
    """

    def __init__(self, time_constant_s: float, sample_time_s: float) -> None:
        if not (math.isfinite(time_constant_s) and time_constant_s > 0):
            raise ValueError(f"time_constant_s = {time_constant_s!r} must be a positive number of seconds")
        if not (math.isfinite(sample_time_s) and sample_time_s > 0):
            raise ValueError(f"sample_time_s = {sample_time_s!r} must be a positive number of seconds")
        self.time_constant_s = float(time_constant_s)
        self.sample_time_s = float(sample_time_s)
        self._a = self.time_constant_s / (self.time_constant_s + self.sample_time_s)
        self.alpha = 0.0

    def reset(self, alpha: float = 0.0) -> None:
        """Start from ``alpha`` [rad] (e.g. the accelerometer's tilt at power-up)."""
        self.alpha = float(alpha)

    def update(self, gyro_y: float, accel_x: float, accel_z: float) -> float:
        """One sample: pitch rate [rad/s] and the accelerometer's x and z [m/s^2] -> pitch [rad]."""
        a = self._a
        self.alpha = a * (self.alpha + self.sample_time_s * gyro_y) + (1.0 - a) * math.atan2(-accel_x, accel_z)
        return self.alpha


class SteadyKalman:
    """A fixed-gain discrete Kalman filter (module docstring); states and outputs by index.

    Parameters
    ----------
    A, B, C, D : array_like
        The discrete model: ``x+ = A x + B u``, ``y = C x + D u`` (the input the outputs
        see is the one held over the sample before, ``u_{k-1}``).
    L : array_like
        The steady-state gain, shape (states, outputs).
    """

    def __init__(self, A: Sequence[Sequence[float]], B: Sequence[Sequence[float]], C: Sequence[Sequence[float]],
                 D: Sequence[Sequence[float]], L: Sequence[Sequence[float]]) -> None:
        self.A, self.B, self.C, self.D, self.L = (np.array(m, dtype=float) for m in (A, B, C, D, L))
        n, m = self.B.shape
        p = self.C.shape[0]
        if self.A.shape != (n, n) or self.C.shape != (p, n) or self.D.shape != (p, m) or self.L.shape != (n, p):
            raise ValueError(f"shapes A {self.A.shape}, B {self.B.shape}, C {self.C.shape}, D {self.D.shape}, "
                             f"L {self.L.shape} do not fit one model; give A (n, n), B (n, m), C (p, n), D (p, m), "
                             "L (n, p)")
        # plain floats for the per-sample arithmetic: each row times a vector summed left to right
        # (_dot), the order the C filter (csrc/twddr_control.c) uses, so the two agree bit for bit;
        # NumPy's ``@`` hands small products to the BLAS, whose kernel (chosen at run time for the
        # CPU) may sum in another order and with fused multiply-adds
        self._rows = tuple(tuple(tuple(float(v) for v in row) for row in m)
                           for m in (self.A, self.B, self.C, self.D, self.L))
        self._x: list[float] = [0.0] * n  # the prediction x_{k|k-1}
        self._u_prev: list[float] = [0.0] * m
        self._est: list[float] = [0.0] * n
        #: The latched fault (:mod:`twddr_gen.controllers.faults`): estimates NaN until :meth:`reset`.
        self.fault: FaultRecord = FaultRecord()

    @property
    def x(self) -> np.ndarray:
        """The prediction ``x_{k|k-1}``."""
        return np.array(self._x)

    @property
    def estimate(self) -> np.ndarray:
        """The last estimate ``x_{k|k}``."""
        return np.array(self._est)

    def reset(self, x0: Sequence[float] | None = None) -> None:
        """Start from the state ``x0`` (zeros by default), no input yet; the fault cleared (latched, the
        state zeros, where ``x0`` is not finite)."""
        n, m = self.B.shape
        self._x = [0.0] * n if x0 is None else [float(v) for v in x0]
        if len(self._x) != n:
            raise ValueError(f"x0 has {len(self._x)} entries; the filter has {n} states")
        self._u_prev = [0.0] * m
        self.fault.clear()
        if not all(math.isfinite(v) for v in self._x):
            self._x = [0.0] * n
            self.fault.latch(FAULT_INPUT, 0)

    def update(self, y: Sequence[float]) -> np.ndarray:
        """Correct with the measurements ``y`` of this sample; returns the estimate ``x_{k|k}`` (NaN while a
        fault is latched: a ``y`` or a result not finite)."""
        _, _, C, D, L = self._rows
        x, u = self._x, self._u_prev
        yv = [float(v) for v in y]
        if self.fault.count(0 if all(math.isfinite(v) for v in yv) else FAULT_INPUT):
            return np.full(len(x), math.nan)
        e = [yv[i] - _dot(C[i], x) - _dot(D[i], u) for i in range(len(C))]
        est = [x[i] + _dot(L[i], e) for i in range(len(x))]
        if not all(math.isfinite(v) for v in est):
            self.fault.latch(FAULT_STATE, self.fault.this())
            return np.full(len(x), math.nan)
        self._est = est
        return np.array(self._est)

    def predict(self, u: Sequence[float]) -> None:
        """Advance with the input ``u`` applied over the coming sample."""
        A, B, _, _, _ = self._rows
        if self.fault.flags:
            return
        uv = [float(v) for v in u]
        if not all(math.isfinite(v) for v in uv):
            self.fault.latch(FAULT_INPUT, self.fault.samples)
            return
        est = self._est
        x = [_dot(A[i], est) + _dot(B[i], uv) for i in range(len(A))]
        if not all(math.isfinite(v) for v in x):
            self.fault.latch(FAULT_STATE, self.fault.samples)
            return
        self._u_prev = uv
        self._x = x


def _dot(row: Sequence[float], v: Sequence[float]) -> float:
    """``row . v`` summed left to right, ``row[0] v[0] + row[1] v[1] + ...`` (the C filter's order)."""
    s = row[0] * v[0]
    for j in range(1, len(row)):
        s += row[j] * v[j]
    return s

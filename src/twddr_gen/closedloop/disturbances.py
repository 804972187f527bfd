r"""Disturbances as functions of time: the random impulse trains of paper Section 7.1-7.2.

A disturbance is any callable ``f(t) -> value`` that accepts a NumPy array of times [s]
(the engine samples it once per control interval, vectorized, before the run). The
force ``F_d`` acts along the heading at the body's centre of mass, the torque ``tau_d``
about the vertical axis on the body (docs/model.md, NOTATION).

Random draws come from a ``numpy.random.Generator`` seeded with
``(seed, stream)``: the force train uses stream :data:`FORCE_STREAM`, the yaw-torque
train :data:`TORQUE_STREAM`, so 7.5 sees the same force magnitudes as 7.1 (and then
more), and a run is reproducible from its seed alone.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Callable

import numpy as np
from numpy.typing import ArrayLike, NDArray

__all__ = ["Disturbance", "ImpulseTrain", "FORCE_STREAM", "TORQUE_STREAM", "rng_for"]

#: A disturbance: times [s] (array) -> values [N or N m] (same shape).
Disturbance = Callable[[NDArray[np.float64]], NDArray[np.float64]]

FORCE_STREAM = 1  #: random stream of the force impulses F_d
TORQUE_STREAM = 2  #: random stream of the yaw-torque impulses tau_d


def rng_for(seed: int, stream: int) -> np.random.Generator:
    """The reproducible generator of one random stream: ``default_rng([seed, stream])``."""
    return np.random.default_rng([int(seed), int(stream)])


@dataclass(frozen=True)
class ImpulseTrain:
    r"""Rectangular pulses of given amplitudes, one per period.

    .. math::

        f(t) = a_k \quad\text{for}\quad t_0 + kT \le t < t_0 + kT + w,
        \qquad f(t) = 0 \text{ otherwise},

    with period :math:`T`, width :math:`w` and start :math:`t_0`.

    Parameters
    ----------
    period_s : float
        :math:`T` [s].
    width_s : float
        :math:`w`, with :math:`0 < w < T` [s].
    first_pulse_s : float
        :math:`t_0` [s].
    amplitudes : tuple of float
        :math:`a_0, a_1, \dots` [N or N m].
    """

    period_s: float
    width_s: float
    first_pulse_s: float
    amplitudes: tuple[float, ...]

    def __post_init__(self) -> None:
        if not (0.0 < self.width_s < self.period_s):
            raise ValueError(f"width_s = {self.width_s!r} s must be in (0, period_s = {self.period_s!r} s)")
        object.__setattr__(self, "amplitudes", tuple(float(a) for a in self.amplitudes))

    @classmethod
    def random(
        cls,
        rng: np.random.Generator,
        magnitude: float,
        duration_s: float,
        period_s: float = 1.0,
        width_fraction: float = 0.05,
        first_pulse_s: float = 0.5,
    ) -> "ImpulseTrain":
        """Amplitudes uniform in ``[-magnitude, magnitude]``, one pulse per period.

        A pulse is placed at :math:`t_0 + kT` only while a whole period after it fits in
        ``duration_s`` (each pulse gets the same window to settle in).
        """
        n = max(0, int(math.floor((duration_s - first_pulse_s) / period_s + 1e-9)))
        amps = rng.uniform(-magnitude, magnitude, size=n)
        return cls(period_s, period_s * width_fraction, first_pulse_s, tuple(amps.tolist()))

    @property
    def starts_s(self) -> tuple[float, ...]:
        """Start time of each pulse [s]."""
        return tuple(self.first_pulse_s + k * self.period_s for k in range(len(self.amplitudes)))

    def pulses(self) -> list[tuple[float, float, float]]:
        """``(start [s], end [s], amplitude)`` of each pulse."""
        return [(s, s + self.width_s, a) for s, a in zip(self.starts_s, self.amplitudes)]

    def __call__(self, t: ArrayLike) -> NDArray[np.float64]:
        t = np.asarray(t, dtype=float)
        out = np.zeros_like(t)
        if not self.amplitudes:
            return out
        rel = (t - self.first_pulse_s) / self.period_s
        k = np.floor(rel).astype(np.int64)
        phase = t - (self.first_pulse_s + k * self.period_s)
        on = (k >= 0) & (k < len(self.amplitudes)) & (phase < self.width_s)
        amps = np.asarray(self.amplitudes)
        out[on] = amps[k[on]]
        return out

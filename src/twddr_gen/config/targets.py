"""Design targets of the gain tuner (``python -m twddr_gen.tune``), as a profile's ``[tune]`` table holds them."""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

from ..controllers.pid import DEFAULT_DERIVATIVE_FILTER_S, DEFAULT_SAMPLE_TIME_S
from ..core.schema import check, setting

__all__ = ["Targets"]


@dataclass(frozen=True)
class Targets:
    r"""Design targets of the tuner, all checked by :func:`check_targets`.

    Parameters
    ----------
    pm_deg : float
        Minimum phase margin [deg], every gain crossover.
    gm_db : float
        Minimum gain margin [dB], upward and (where it exists) downward.
    ms : float
        Maximum peak sensitivity ``max |1/(1 + L)|``.
    crossover_ratio : float
        Minimum ratio of the pitch loop's lowest crossover to the velocity loop's highest.
    pitch_settling_s : float
        Maximum 2 % settling time of the pitch loop's set-point step [s].
    sample_time_s : float
        Controller sample time [s] (the paper gives none; 1 ms as :mod:`twddr_gen.controllers.pid`).
    max_crossover_rad_s : float or None
        Highest allowed crossover [rad/s]; None: ``pi / (10 sample_time_s)``.
    derivative_filter_s : float
        Derivative filter time constant of designed gains [s].
    sample_delay : bool
        Check PM, GM and Ms on the loop with the half-sample delay ``exp(-s T_s/2)``
        of the zero-order hold (default), so that they hold for the sampled PID too.
    delay_samples : int
        The computation delay [samples] (the profile's ``[simulation] delay_samples``, set by
        the tuner): the margins are checked with ``exp(-s (T_s/2 + n T_s))`` and the sampled
        closed loop with the command ``n`` samples late.
    yaw_rate_max_crossover_rad_s : float or None
        Highest allowed crossover of the yaw-rate loop [rad/s]; None: as the others.
        A fast yaw loop gives yaw accelerations whose roll moment
        (:math:`m L^2 \sin\alpha \cos\alpha\,\ddot\theta`) lifts a wheel when the body leans.
    pitch_derivative_filter_s : float or None
        Derivative filter of the designed pitch PID [s]; None: ``derivative_filter_s``.
    pitch_setpoint_weight : float
        Set-point weight :math:`b` of the designed pitch PID, :math:`K_P (b r - y)`
        (held, not searched; 1 is eq. 68). It leaves every pitch margin as it is and
        removes the high-frequency path :math:`K_{P,v} K_{P,\alpha}` that the velocity
        loop otherwise sees through the pitch PID.
    robust, robust_samples, pool_samples, check_samples, robust_seed
        The robust design (``python -m twddr_gen.tune --robust``): on, how many drawn
        robots the design must hold on from the start, how many more the worst violators
        are added from (constraint generation, :func:`twddr_gen.linear.design.design_gains`),
        how many more it is only checked on, the draws' seed.
    """

    pm_deg: float = setting(45.0, "deg", "minimum phase margin, every gain crossover", gt=0, lt=90)
    gm_db: float = setting(6.0, "dB", "minimum gain margin, upward and (where it exists) downward", gt=0, lt=60)
    ms: float = setting(2.0, "", "maximum peak sensitivity max |1/(1 + L)|", gt=1, lt=100)
    crossover_ratio: float = setting(5.0, "", "minimum ratio of the pitch loop's lowest crossover to the "
                                     "velocity loop's highest", ge=1, lt=1e3)
    pitch_settling_s: float = setting(1.0, "s", "maximum 2 % settling time of the pitch set-point step",
                                      gt=0, lt=1e3)
    sample_time_s: float = setting(DEFAULT_SAMPLE_TIME_S, "s", "controller sample time", gt=0, lt=1,
                                   in_files=False)
    max_crossover_rad_s: float | None = setting(None, "rad/s", "highest allowed crossover (off: pi/(10 T_s))",
                                                gt=0)
    derivative_filter_s: float = setting(DEFAULT_DERIVATIVE_FILTER_S, "s",
                                         "derivative filter time constant of designed gains", gt=0, lt=10)
    sample_delay: bool = setting(True, doc="check margins with the zero-order hold's half-sample delay",
                                 in_files=False)
    delay_samples: int = setting(0, "", "computation delay the design holds its margins with (the profile's "
                                 "[simulation] delay_samples)", ge=0, le=1000, in_files=False)
    yaw_rate_max_crossover_rad_s: float | None = setting(None, "rad/s", "highest allowed crossover of the "
                                                         "yaw-rate loop (off: as max_crossover_rad_s)", gt=0)
    pitch_derivative_filter_s: float | None = setting(None, "s", "derivative filter of the designed pitch PID "
                                                      "(off: derivative_filter_s)", gt=0, lt=10)
    pitch_setpoint_weight: float = setting(1.0, "", "set-point weight b of the designed pitch PID, "
                                           "K_P (b r - y) (1: eq. 68)", ge=0, le=1)
    robust: bool = setting(False, doc="design for the uncertainty set (python -m twddr_gen.tune --robust)")
    robust_samples: int = setting(4, "", "robust design: drawn robots every target must hold on", ge=0, le=10000)
    pool_samples: int = setting(32, "", "robust design: drawn robots the worst violators are taken from, "
                                "round by round", ge=0, le=10000)
    check_samples: int = setting(32, "", "robust design: further drawn robots it is only checked on", ge=0,
                                le=10000)
    robust_seed: int = setting(0, "", "robust design: seed of the draws", ge=0, le=2 ** 32 - 1)

    def __post_init__(self) -> None:
        check(self)

    @property
    def loop_delay_s(self) -> float:
        """The pure delay the margins are checked with [s]: half a sample for the hold (where
        ``sample_delay``) and the computation delay."""
        return (0.5 * self.sample_time_s if self.sample_delay else 0.0) + self.delay_samples * self.sample_time_s

    @property
    def crossover_limit(self) -> float:
        """Highest allowed crossover [rad/s]."""
        if self.max_crossover_rad_s is not None:
            return float(self.max_crossover_rad_s)
        return math.pi / (10.0 * self.sample_time_s)

    def crossover_limit_for(self, loop: str) -> float:
        """Highest allowed crossover of ``loop`` (``pitch``, ``velocity``, ``yaw_rate``) [rad/s]."""
        if loop == "yaw_rate" and self.yaw_rate_max_crossover_rad_s is not None:
            return min(self.crossover_limit, float(self.yaw_rate_max_crossover_rad_s))
        return self.crossover_limit

    def derivative_filter_for(self, loop: str) -> float:
        """Derivative filter time constant of the designed gains of ``loop`` [s]."""
        if loop == "pitch" and self.pitch_derivative_filter_s is not None:
            return float(self.pitch_derivative_filter_s)
        return self.derivative_filter_s

    def setpoint_weight_for(self, loop: str) -> float:
        """Set-point weight of the designed gains of ``loop`` (only the pitch loop's is set)."""
        return self.pitch_setpoint_weight if loop == "pitch" else 1.0

    def tightened(self, f: float = 0.01) -> "Targets":
        """The targets made stricter by a fraction ``f`` (used during the search)."""
        return replace(self, pm_deg=self.pm_deg * (1 + f), gm_db=self.gm_db * (1 + f),
                       ms=1 + (self.ms - 1) * (1 - f), crossover_ratio=self.crossover_ratio * (1 + f),
                       pitch_settling_s=self.pitch_settling_s * (1 - 5 * f),
                       max_crossover_rad_s=self.crossover_limit * (1 - 3 * f),
                       yaw_rate_max_crossover_rad_s=None if self.yaw_rate_max_crossover_rad_s is None
                       else self.yaw_rate_max_crossover_rad_s * (1 - 3 * f))

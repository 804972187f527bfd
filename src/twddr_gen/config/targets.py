"""Design targets of the gain tuner (``python -m twddr_gen.tune``), as a profile's ``[tune]`` table holds them."""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

from ..controllers.pid import DEFAULT_DERIVATIVE_FILTER_S, DEFAULT_SAMPLE_TIME_S
from ..schema import check, setting

__all__ = ["Targets"]


@dataclass(frozen=True)
class Targets:
    """Design targets of the tuner, all checked by :func:`check_targets`.

    Parameters
    ----------
    pm_deg : float
        Minimum phase margin [deg], every gain crossover.
    gm_db : float
        Minimum gain margin [dB], upward and (where it exists) downward.
    ms : float
        Maximum peak sensitivity max |1/(1 + L)|.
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

    def __post_init__(self) -> None:
        check(self)

    @property
    def crossover_limit(self) -> float:
        """Highest allowed crossover [rad/s]."""
        if self.max_crossover_rad_s is not None:
            return float(self.max_crossover_rad_s)
        return math.pi / (10.0 * self.sample_time_s)

    def tightened(self, f: float = 0.01) -> "Targets":
        """The targets made stricter by a fraction ``f`` (used during the search)."""
        return replace(self, pm_deg=self.pm_deg * (1 + f), gm_db=self.gm_db * (1 + f),
                       ms=1 + (self.ms - 1) * (1 - f), crossover_ratio=self.crossover_ratio * (1 + f),
                       pitch_settling_s=self.pitch_settling_s * (1 - 5 * f),
                       max_crossover_rad_s=self.crossover_limit * (1 - 3 * f))

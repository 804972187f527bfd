"""Design targets of the gain tuner (``python -m twddr_gen.tune``), as a profile's ``[tune]`` table holds them."""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

from ..controllers.pid import DEFAULT_DERIVATIVE_FILTER_S, DEFAULT_SAMPLE_TIME_S

__all__ = ["Targets"]


@dataclass(frozen=True)
class Targets:
    """Design targets (defaults: issue 4), all checked by :func:`check_targets`.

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
        Controller sample time [s] (the paper gives none; 1 ms as ``twddr_gen.pid``).
    max_crossover_rad_s : float or None
        Highest allowed crossover [rad/s]; None: ``pi / (10 sample_time_s)``.
    derivative_filter_s : float
        Derivative filter time constant of designed gains [s].
    sample_delay : bool
        Check PM, GM and Ms on the loop with the half-sample delay ``exp(-s T_s/2)``
        of the zero-order hold (default), so that they hold for the sampled PID too.
    """

    pm_deg: float = 45.0
    gm_db: float = 6.0
    ms: float = 2.0
    crossover_ratio: float = 5.0
    pitch_settling_s: float = 1.0
    sample_time_s: float = DEFAULT_SAMPLE_TIME_S
    max_crossover_rad_s: float | None = None
    derivative_filter_s: float = DEFAULT_DERIVATIVE_FILTER_S
    sample_delay: bool = True

    def __post_init__(self) -> None:
        checks = [
            ("pm_deg", self.pm_deg, 0.0 < self.pm_deg < 90.0, "a phase margin in (0, 90) deg"),
            ("gm_db", self.gm_db, 0.0 < self.gm_db < 60.0, "a gain margin in (0, 60) dB"),
            ("ms", self.ms, 1.0 < self.ms < 100.0, "a peak sensitivity in (1, 100)"),
            ("crossover_ratio", self.crossover_ratio, 1.0 <= self.crossover_ratio < 1e3, "a ratio >= 1"),
            ("pitch_settling_s", self.pitch_settling_s, 0.0 < self.pitch_settling_s < 1e3, "a time > 0 s"),
            ("sample_time_s", self.sample_time_s, 0.0 < self.sample_time_s < 1.0, "a sample time in (0, 1) s"),
            ("derivative_filter_s", self.derivative_filter_s, 0.0 < self.derivative_filter_s < 10.0,
             "a filter time constant in (0, 10) s"),
        ]
        if self.max_crossover_rad_s is not None:
            checks.append(("max_crossover_rad_s", self.max_crossover_rad_s, self.max_crossover_rad_s > 0.0,
                           "a frequency > 0 rad/s"))
        for name, value, ok, what in checks:
            if not (isinstance(value, (int, float)) and math.isfinite(value) and ok):
                raise ValueError(f"target {name} = {value!r} is invalid; give {what}")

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

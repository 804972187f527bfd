r"""Everything a closed-loop run depends on besides the robot: one frozen settings object.

:class:`SimSettings` gathers the controller gains, the planner settings, the actuator
limits, the disturbances, the moving target and the run lengths. The defaults are the
paper's: Table 1 gains and planner, no torque limit, the disturbances of Section 7.1 and
7.2. A profile file (:mod:`twddr_gen.profiles`) maps one-to-one onto this object; nothing here is a
module-level global that a run reads behind the caller's back.

Choices the paper leaves open, and what is used (each says why):

* Impulses start at ``first_pulse_s`` = 0.5 s and repeat every ``period_s`` = 1 s; a
  pulse is placed only if a whole period after its start fits in the run, so every
  pulse has the same 1 s window in which to settle. 7.1 runs 10 s (9 pulses, as the time
  axis of Fig. 10 suggests), 7.2 runs 4.5 s (4 pulses; the paper's stated length).
* 7.2 uses the impulse shape of 7.1 (period 1 s, width 5 %); the paper gives only the
  magnitude range [-20, 20] N m.
* 7.3 runs 20 s: at the 12 m/s speed set point the 14.1 m to each target takes about
  1.2 s; 20 s leaves time to see whether the robot holds the target.
* 7.4: a circle of radius 15 m about the origin at 0.9 rad/s, i.e. 13.5 m/s along the
  circle. Faster than the 12 m/s speed set point (the paper's condition, so the target
  is never caught), while its angular rate 0.9 rad/s stays below the planner's yaw-rate
  ceiling k_b = pi/3 = 1.05 rad/s, so the desired heading *can* be followed and the
  pursuit winds through +-pi again and again (about 5.9 turns of the target in 41 s).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from typing import Any

from ..controllers.cascade import LoopGains
from ..controllers.pid import DEFAULT_SAMPLE_TIME_S
from ..controllers.planner import PlannerSettings
from .gains import TABLE1

__all__ = [
    "ActuatorLimits",
    "DisturbanceSettings",
    "MovingTargetSettings",
    "RunLengths",
    "SimSettings",
    "SettingsError",
]


class SettingsError(ValueError):
    """Invalid simulation settings; the message is one line naming the setting and fix."""


def _positive(name: str, value: Any, unit: str, allow_zero: bool = False) -> float:
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise SettingsError(f"{name} = {value!r} is not a number; give it in {unit}") from None
    ok = math.isfinite(v) and (v >= 0.0 if allow_zero else v > 0.0)
    if not ok:
        bound = ">= 0" if allow_zero else "> 0"
        raise SettingsError(f"{name} = {value!r} {unit} must be finite and {bound}")
    return v


@dataclass(frozen=True)
class ActuatorLimits:
    """Motor torque limit and the limits inside the cascade. The paper has none (the default).

    Parameters
    ----------
    torque_limit_Nm : float or None
        Per-wheel motor torque limit [N m], applied to ``tau_L`` and ``tau_R`` with
        integrator anti-windup (:class:`twddr_gen.cascade.Cascade`). ``None``: no limit.
    anti_windup : str
        Anti-windup mode of the PIDs against that limit (see :mod:`twddr_gen.pid`).
    alpha_ref_max_rad : float or None
        Lean set-point limit on the velocity PID's output [rad], in (0, pi/2), with
        that PID's anti-windup. ``None``: no limit (the paper).
    velocity_anti_windup : bool
        Conditional integration of the velocity PID while a wheel torque is clipped
        (:class:`twddr_gen.cascade.Cascade`); acts only when there is a torque limit.
    v_ref_rate_max_m_s2 : float or None
        Slew limit of the speed set point the velocity PID sees [m/s^2]
        (:class:`twddr_gen.cascade.Cascade`). ``None``: none (the paper).
    """

    torque_limit_Nm: float | None = None
    anti_windup: str = "back-calculation"
    alpha_ref_max_rad: float | None = None
    velocity_anti_windup: bool = True
    v_ref_rate_max_m_s2: float | None = None

    def __post_init__(self) -> None:
        if self.torque_limit_Nm is not None:
            object.__setattr__(
                self, "torque_limit_Nm", _positive("torque_limit_Nm", self.torque_limit_Nm, "N m")
            )
        if self.alpha_ref_max_rad is not None:
            a = _positive("alpha_ref_max_rad", self.alpha_ref_max_rad, "rad")
            if a >= 0.5 * math.pi:
                raise SettingsError(f"alpha_ref_max_rad = {a!r} rad must be below pi/2; give e.g. 0.1")
            object.__setattr__(self, "alpha_ref_max_rad", a)
        if self.v_ref_rate_max_m_s2 is not None:
            object.__setattr__(self, "v_ref_rate_max_m_s2",
                               _positive("v_ref_rate_max_m_s2", self.v_ref_rate_max_m_s2, "m/s^2"))
        if not isinstance(self.velocity_anti_windup, bool):
            raise SettingsError(
                f"velocity_anti_windup = {self.velocity_anti_windup!r} must be true or false")
        if self.anti_windup not in ("back-calculation", "clamping", "none"):
            raise SettingsError(
                f"anti_windup = {self.anti_windup!r} is unknown; use back-calculation, clamping or none"
            )


@dataclass(frozen=True)
class DisturbanceSettings:
    """Random impulse trains of paper Section 7.1 (force) and 7.2 (yaw torque).

    Parameters
    ----------
    period_s : float
        Impulse period [s]. Paper: 1 s.
    width_fraction : float
        Pulse width as a fraction of the period, in (0, 1). Paper: 5 %.
    first_pulse_s : float
        Start of the first pulse [s] (the paper does not say; 0.5 s).
    force_max_N : float
        Force magnitudes are uniform in [-force_max_N, force_max_N] [N]. Paper: 50 N.
    torque_max_Nm : float
        Yaw-torque magnitudes uniform in [-torque_max_Nm, torque_max_Nm] [N m]. Paper: 20.
    """

    period_s: float = 1.0
    width_fraction: float = 0.05
    first_pulse_s: float = 0.5
    force_max_N: float = 50.0
    torque_max_Nm: float = 20.0

    def __post_init__(self) -> None:
        _positive("period_s", self.period_s, "s")
        w = _positive("width_fraction", self.width_fraction, "(fraction of the period)")
        if w >= 1.0:
            raise SettingsError(f"width_fraction = {w!r} must be below 1 (a pulse shorter than its period)")
        _positive("first_pulse_s", self.first_pulse_s, "s", allow_zero=True)
        _positive("force_max_N", self.force_max_N, "N", allow_zero=True)
        _positive("torque_max_Nm", self.torque_max_Nm, "N m", allow_zero=True)

    @property
    def width_s(self) -> float:
        """Pulse width [s]."""
        return self.period_s * self.width_fraction


@dataclass(frozen=True)
class MovingTargetSettings:
    """The circling target of paper Section 7.4 (the paper gives neither radius nor speed).

    Parameters
    ----------
    radius_m : float
        Circle radius about the origin [m]; default 15.
    angular_speed_rad_s : float
        Angular speed about the origin [rad/s]; default 0.9 (13.5 m/s along the circle).
    """

    radius_m: float = 15.0
    angular_speed_rad_s: float = 0.9

    def __post_init__(self) -> None:
        _positive("radius_m", self.radius_m, "m")
        _positive("angular_speed_rad_s", self.angular_speed_rad_s, "rad/s")

    @property
    def speed_m_s(self) -> float:
        """Speed of the target along its circle [m/s]."""
        return self.radius_m * self.angular_speed_rad_s


@dataclass(frozen=True)
class RunLengths:
    """Simulated length of each experiment [s] (paper: 7.2 4.5 s, 7.4 41 s)."""

    force_s: float = 10.0  #: 7.1
    torque_s: float = 4.5  #: 7.2
    stationary_s: float = 20.0  #: 7.3a-d
    moving_s: float = 41.0  #: 7.4ccw, 7.4cw
    moving_disturbed_s: float = 41.0  #: 7.5

    def __post_init__(self) -> None:
        for f in ("force_s", "torque_s", "stationary_s", "moving_s", "moving_disturbed_s"):
            _positive(f, getattr(self, f), "s")

    def scaled(self, factor: float) -> "RunLengths":
        """All lengths multiplied by ``factor`` > 0."""
        factor = _positive("duration scale", factor, "(a factor)")
        return RunLengths(*(getattr(self, f) * factor for f in
                            ("force_s", "torque_s", "stationary_s", "moving_s", "moving_disturbed_s")))

    def uniform(self, duration_s: float) -> "RunLengths":
        """Every run ``duration_s`` long."""
        d = _positive("duration", duration_s, "s")
        return RunLengths(d, d, d, d, d)


@dataclass(frozen=True)
class SimSettings:
    r"""All settings of a closed-loop run except the robot's parameters.

    Parameters
    ----------
    gains : LoopGains
        The three PIDs of Fig. 9 (:mod:`twddr_gen.gains`); Table 1 by default.
    planner : PlannerSettings
        APF planner (Section 5); Table 1, no limits, by default.
    actuator : ActuatorLimits
        Motor torque limit (off by default).
    disturbances : DisturbanceSettings
        Impulse trains of 7.1 and 7.2.
    moving_target : MovingTargetSettings
        The circling target of 7.4 and 7.5.
    run_lengths : RunLengths
        Length of each experiment.
    sample_time_s : float
        Controller sample time [s]; default 1 ms (the paper gives none).
    max_step_s : float
        Largest RK4 step [s]: each control interval is split into
        ``ceil(sample_time_s / max_step_s)`` equal steps. 1 ms is stable for this stiff
        plant (RK4's limit is about 3.6 ms for its pole near -770 1/s) and accurate to
        about 1e-6 rad (tests/test_sim_engine.py).
    mu : float
        Friction coefficient for the slip flag (traction > mu x normal load); default 1.
    seed : int
        Seed of the random disturbances (numpy Generator); same seed, same run.
    """

    gains: LoopGains = TABLE1
    planner: PlannerSettings = field(default_factory=PlannerSettings)
    actuator: ActuatorLimits = field(default_factory=ActuatorLimits)
    disturbances: DisturbanceSettings = field(default_factory=DisturbanceSettings)
    moving_target: MovingTargetSettings = field(default_factory=MovingTargetSettings)
    run_lengths: RunLengths = field(default_factory=RunLengths)
    sample_time_s: float = DEFAULT_SAMPLE_TIME_S
    max_step_s: float = 1e-3
    mu: float = 1.0
    seed: int = 0

    def __post_init__(self) -> None:
        _positive("sample_time_s", self.sample_time_s, "s")
        _positive("max_step_s", self.max_step_s, "s")
        _positive("mu", self.mu, "(friction coefficient)")
        if isinstance(self.seed, bool) or not isinstance(self.seed, int) or self.seed < 0:
            raise SettingsError(f"seed = {self.seed!r} must be an integer >= 0")

    def replace(self, **changes: Any) -> "SimSettings":
        """A copy with some fields changed (validated)."""
        return replace(self, **changes)

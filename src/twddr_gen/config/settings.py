r"""Everything a closed-loop run depends on besides the robot: one frozen settings object.

:class:`SimSettings` gathers the controller gains, the planner settings, the actuator
limits, the disturbances, the moving target and the run lengths. The defaults are the
paper's: Table 1 gains and planner, no torque limit, the disturbances of Section 7.1 and
7.2. A profile file (:mod:`twddr_gen.config.profiles`) maps one-to-one onto this object; nothing here is a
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
from dataclasses import dataclass, replace
from typing import Any

from ..controllers.cascade import ActuatorLimits, LoopGains
from ..controllers.lqr import LQRGains
from ..controllers.pid import DEFAULT_SAMPLE_TIME_S
from ..controllers.planner import PlannerSettings
from ..core.schema import SettingError, check, section, setting
from .gains import TABLE1
from .sensors import EstimatorSettings, SensorSettings

#: The controllers a run can use (``[simulation] controller``).
CONTROLLERS: tuple[str, ...] = ("pid", "lqr")

__all__ = [
    "CONTROLLERS",
    "ActuatorLimits",
    "DisturbanceSettings",
    "MovingTargetSettings",
    "RunLengths",
    "SimSettings",
    "SettingError",
]


@dataclass(frozen=True)
class DisturbanceSettings:
    """Random impulse trains of paper Section 7.1 (force) and 7.2 (yaw torque).

    Force magnitudes are uniform in [-force_max_N, force_max_N], yaw-torque magnitudes in
    [-torque_max_Nm, torque_max_Nm] (paper: 50 N, 20 N m; period 1 s, width 5 %).
    ``velocity_loop`` closes the forward-velocity loop at ``v_ref = 0`` in 7.1 and 7.2, as
    a real robot standing still under pushes would run; the paper leaves the forward speed
    uncontrolled there (the default, False).
    """

    period_s: float = setting(1.0, "s", "impulse period", gt=0)
    width_fraction: float = setting(0.05, "", "pulse width as a fraction of the period", gt=0, lt=1)
    first_pulse_s: float = setting(0.5, "s", "start of the first pulse (the paper does not say)", ge=0)
    force_max_N: float = setting(50.0, "N", "largest force impulse F_d (7.1)", ge=0)
    torque_max_Nm: float = setting(20.0, "N m", "largest yaw-torque impulse tau_d (7.2)", ge=0)
    velocity_loop: bool = setting(False, doc="close the velocity loop at v_ref = 0 in 7.1 and 7.2 (false: forward "
                                  "speed uncontrolled, as the paper)")

    def __post_init__(self) -> None:
        check(self)

    @property
    def width_s(self) -> float:
        """Pulse width [s]."""
        return self.period_s * self.width_fraction


@dataclass(frozen=True)
class MovingTargetSettings:
    """The circling target of paper Section 7.4 (the paper gives neither radius nor speed)."""

    radius_m: float = setting(15.0, "m", "radius of the target's circle about the origin", gt=0)
    angular_speed_rad_s: float = setting(0.9, "rad/s", "angular speed of the target about the origin", gt=0)

    def __post_init__(self) -> None:
        check(self)

    @property
    def speed_m_s(self) -> float:
        """Speed of the target along its circle [m/s]."""
        return self.radius_m * self.angular_speed_rad_s


#: Steps of the plant a run may take (its length over the smaller of the sample time and the RK4
#: step): a bound on its memory and time. The shipped profiles' longest run is 60 s at 1 ms (6e4).
MAX_STEPS_PER_RUN = 1_000_000


@dataclass(frozen=True)
class RunLengths:
    """Simulated length of each experiment [s] (paper: 7.2 4.5 s, 7.4 41 s)."""

    force_s: float = setting(10.0, "s", "length of 7.1", gt=0)
    torque_s: float = setting(4.5, "s", "length of 7.2", gt=0)
    stationary_s: float = setting(20.0, "s", "length of 7.3a-d", gt=0)
    moving_s: float = setting(41.0, "s", "length of 7.4ccw and 7.4cw", gt=0)
    moving_disturbed_s: float = setting(41.0, "s", "length of 7.5", gt=0)

    def __post_init__(self) -> None:
        check(self)

    def scaled(self, factor: float) -> "RunLengths":
        """All lengths multiplied by ``factor`` > 0."""
        if not (isinstance(factor, (int, float)) and math.isfinite(factor) and factor > 0):
            raise SettingError("duration scale", f"= {factor!r} must be a positive number")
        return RunLengths(*(getattr(self, f) * factor for f in
                            ("force_s", "torque_s", "stationary_s", "moving_s", "moving_disturbed_s")))

    def as_items(self) -> tuple[tuple[str, float], ...]:
        """``(key, length)`` of each run, in declaration order."""
        return tuple((f, float(getattr(self, f))) for f in
                     ("force_s", "torque_s", "stationary_s", "moving_s", "moving_disturbed_s"))

    def uniform(self, duration_s: float) -> "RunLengths":
        """Every run ``duration_s`` long."""
        return RunLengths(duration_s, duration_s, duration_s, duration_s, duration_s)


@dataclass(frozen=True)
class SimSettings:
    r"""All settings of a closed-loop run except the robot's parameters.

    A profile file holds the sections as tables of the same names (``[planner]``,
    ``[actuator]``, ...; the gains as ``[gains.pitch]`` etc.) and the scalar settings
    under ``[simulation]`` (:data:`SCALARS_TABLE`).

    ``max_step_s`` is the largest RK4 step: each control interval is split into
    ``ceil(sample_time_s / max_step_s)`` equal steps. 1 ms is stable for this stiff plant
    (RK4's limit is about 3.6 ms for its pole near -770 1/s) and accurate to about 1e-6
    rad (tests/test_sim_engine.py).
    """

    gains: LoopGains = section(LoopGains, "the three PIDs of Fig. 9 (all four keys of each loop)",
                               default=TABLE1, complete=True)
    planner: PlannerSettings = section(PlannerSettings, "the APF planner of Section 5")
    actuator: ActuatorLimits = section(ActuatorLimits, "motor torque limit and the cascade's limits")
    disturbances: DisturbanceSettings = section(DisturbanceSettings, "impulse trains of 7.1 and 7.2")
    moving_target: MovingTargetSettings = section(MovingTargetSettings, "the circling target of 7.4 and 7.5")
    run_lengths: RunLengths = section(RunLengths, "length of each experiment")
    sample_time_s: float = setting(DEFAULT_SAMPLE_TIME_S, "s", "controller sample time (the paper gives none)",
                                   gt=0)
    max_step_s: float = setting(1e-3, "s", "largest RK4 step of the plant", gt=0)
    mu: float = setting(1.0, "", "friction coefficient for the slip flag (traction > mu x normal load)", gt=0)
    seed: int = setting(0, "", "seed of the random disturbances (same seed, same run)", ge=0, le=2 ** 32 - 1)
    delay_samples: int = setting(0, "", "computation delay: the controller's output from samples at t_k acts "
                                 "at t_k + delay_samples T_s (0: the paper's)", ge=0, le=1000)
    sensors: SensorSettings = section(SensorSettings, "the IMU and the wheel encoders (used when an estimator runs)")
    estimator: EstimatorSettings = section(EstimatorSettings, "what the loops read: exact states or estimates")
    controller: str = setting("pid", "", "the controller: the PID cascade of Fig. 9 (gains) or the LQR "
                              "([lqr], python -m twddr_gen.tune --method lqr)", choices=CONTROLLERS)
    lqr: LQRGains = section(LQRGains, "the LQR: its gain K (u = -K x), sample time and the Bryson limits it is "
                            "designed from")

    def __post_init__(self) -> None:
        check(self)
        for name, length in self.run_lengths.as_items():
            if not self.sample_time_s < length:
                raise SettingError("sample_time_s", f"= {self.sample_time_s!r} s is not shorter than run_lengths."
                                   f"{name} = {length!r} s: the run would be one sample; give a sample time "
                                   "far below the run's length")
            if length / min(self.sample_time_s, self.max_step_s) > MAX_STEPS_PER_RUN:
                raise SettingError("sample_time_s", f"= {self.sample_time_s!r} s with max_step_s = "
                                   f"{self.max_step_s!r} s makes run_lengths.{name} = {length!r} s "
                                   f"{length / min(self.sample_time_s, self.max_step_s):.3g} steps, more than "
                                   f"the {MAX_STEPS_PER_RUN:.0e} a run may take (its memory); give a longer "
                                   "sample time or a shorter run")
        sensed = self.estimator.kind != "none" or self.sensors != SensorSettings()
        if sensed and abs(self.sensors.imu.rate_hz * self.sample_time_s - 1.0) > 1e-9:
            raise SettingError("sensors.imu.rate_hz", f"= {self.sensors.imu.rate_hz!r} Hz must be the controller's "
                               f"rate 1/sample_time_s = {1.0 / self.sample_time_s:.6g} Hz; set them equal")
        if self.controller == "lqr":
            if not self.lqr.designed:
                raise SettingError("controller", "= 'lqr' needs an [lqr] table with K; design it with python -m "
                                   "twddr_gen.tune --method lqr (or give controller = \"pid\")")
            if abs(self.lqr.sample_time_s - self.sample_time_s) > 1e-12 * self.sample_time_s:
                raise SettingError("lqr.sample_time_s", f"= {self.lqr.sample_time_s:g} s differs from the "
                                   f"controller's sample_time_s = {self.sample_time_s:g} s; design K at the "
                                   "controller's sample time (python -m twddr_gen.tune --method lqr)")

    def replace(self, **changes: Any) -> "SimSettings":
        """A copy with some fields changed (validated)."""
        return replace(self, **changes)

    def check_designable(self) -> None:
        """Raise :class:`SettingError` where a command could not design what the settings ask for from
        them alone: the Kalman filter of ``estimator.kind = "kalman"`` weighs each sensor by its noise.

        A file's settings (a profile) are checked so when loaded; code that gives the filter's gain
        itself may run it on noiseless sensors.
        """
        if self.estimator.kind == "kalman":
            imu, f = self.sensors.imu, 1.0 / self.sample_time_s
            for key, density, lsb in (("gyro", imu.gyro_noise_density, imu.gyro_lsb),
                                      ("accel", imu.accel_noise_density, imu.accel_lsb)):
                if not density ** 2 * f + lsb ** 2 / 12.0 > 0.0:
                    raise SettingError(f"sensors.imu.{key}_noise_density", f"= {density!r} and {key}_lsb = "
                                       f"{lsb!r}: estimator kind = 'kalman' needs the {key}'s noise to weigh it; "
                                       "give a noise density or an LSB, or use kind = 'complementary'")


#: The table of a profile that holds :class:`SimSettings`' own scalar settings.
SCALARS_TABLE = "simulation"

"""Sensor settings: the IMU (gyro, accelerometer) and the wheel encoders, as a profile will hold them.

Declared with :mod:`twddr_gen.core.schema` (one-line messages, files, docs). The numbers of
:data:`MPU6050` come from the InvenSense MPU-6000/MPU-6050 Product Specification,
PS-MPU-6000A-00 rev. 3.4 (2013), sections 6.1 and 6.2, at the most sensitive ranges
(FS_SEL = 0, AFS_SEL = 0):

* gyro: full scale +-250 deg/s, 131 LSB/(deg/s); rate noise spectral density
  0.005 deg/s/sqrt(Hz) at 10 Hz; initial zero-rate output tolerance +-20 deg/s (before any
  calibration; a robot that averages the gyro at rest before it balances removes it, so
  the turn-on bias here is what is left after such a calibration: stated, not from the
  datasheet);
* accelerometer: full scale +-2 g, 16384 LSB/g; power spectral density 400 ug/sqrt(Hz)
  (AFS_SEL = 0, ODR 1 kHz); zero-g tolerance +-50 mg on x and y, +-80 mg on z (before
  calibration: 50 mg on x_B is a 0.05 rad error of the accelerometer's pitch, so a robot
  levels its accelerometer once; the turn-on bias here, 5 mg, is what is left after that:
  stated, not from the datasheet);
* output data rate up to 8 kHz (gyro), 1 kHz (accelerometer).

The datasheet gives no bias random walk; :data:`MPU6050` takes 1e-4 rad/s^2/sqrt(Hz), the
order of magnitude measured for this part (a bias instability of about 0.001 deg/s is
reported from Allan-deviation plots), and says so. The encoder of :data:`ENCODER_16_1` is
a 512-line quadrature encoder on the motor shaft (2048 counts per motor turn) behind the
example robot's 16:1 gear: 32768 counts per wheel turn.

Noise convention: a density ``N`` (units/sqrt(Hz)) of continuous white noise, sampled at
the output rate ``f`` by averaging over the sample, has the standard deviation
``N sqrt(f)`` per sample (the convention of the IMU noise models used with Allan
variance). :mod:`twddr_gen.closedloop.sensors` draws the streams.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from ..core.schema import check, section, setting

__all__ = ["ImuSettings", "EncoderSettings", "SensorSettings", "EstimatorSettings", "ESTIMATORS", "MPU6050",
           "ENCODER_16_1", "DEG", "G0"]

DEG = math.pi / 180.0
#: Standard gravity [m/s^2] (for the datasheet's g and mg).
G0 = 9.80665


@dataclass(frozen=True)
class ImuSettings:
    """One IMU: gyro and accelerometer on the body axis (docs/conventions.md, "Sensors")."""

    height_m: float = setting(0.1, "m", "height of the IMU on the body axis above the axle", ge=0)
    rate_hz: float = setting(1000.0, "Hz", "output rate of both sensors", gt=0)
    gyro_noise_density: float = setting(0.005 * DEG, "rad/s/sqrt(Hz)", "gyro white noise density", ge=0)
    gyro_bias_random_walk: float = setting(1e-4, "rad/s^2/sqrt(Hz)", "gyro bias random-walk density", ge=0)
    gyro_turn_on_bias: float = setting(0.1 * DEG, "rad/s", "standard deviation of the gyro bias at start, "
                                       "per axis", ge=0)
    gyro_full_scale: float = setting(250.0 * DEG, "rad/s", "gyro range: readings clip at +-this", gt=0)
    gyro_lsb: float = setting(DEG / 131.0, "rad/s", "gyro quantization step (0: none)", ge=0)
    accel_noise_density: float = setting(400e-6 * G0, "m/s^2/sqrt(Hz)", "accelerometer white noise density",
                                         ge=0)
    accel_turn_on_bias: float = setting(0.005 * G0, "m/s^2", "standard deviation of the accelerometer bias "
                                        "at start, per axis", ge=0)
    accel_full_scale: float = setting(2.0 * G0, "m/s^2", "accelerometer range: readings clip at +-this", gt=0)
    accel_lsb: float = setting(G0 / 16384.0, "m/s^2", "accelerometer quantization step (0: none)", ge=0)

    def __post_init__(self) -> None:
        check(self)


@dataclass(frozen=True)
class EncoderSettings:
    """The wheel encoders: each measures its wheel's angle relative to the body, gamma - alpha."""

    counts_per_turn: int = setting(32768, "", "counts per wheel turn relative to the body (after the gear)",
                                   ge=1)

    def __post_init__(self) -> None:
        check(self)

    @property
    def count_rad(self) -> float:
        """One count [rad of wheel angle relative to the body]."""
        return 2.0 * math.pi / self.counts_per_turn


@dataclass(frozen=True)
class SensorSettings:
    """The robot's sensors."""

    imu: ImuSettings = section(ImuSettings, "the IMU on the body axis")
    encoder: EncoderSettings = section(EncoderSettings, "the wheel encoders")


#: The MPU-6050 at its most sensitive ranges (module docstring), 1 kHz, 0.1 m above the axle.
MPU6050 = ImuSettings()
#: A 512-line quadrature encoder behind a 16:1 gear (module docstring).
ENCODER_16_1 = EncoderSettings()


#: What the loops can read (:class:`EstimatorSettings`).
ESTIMATORS: tuple[str, ...] = ("none", "complementary", "kalman")


@dataclass(frozen=True)
class EstimatorSettings:
    """What the cascade reads: the exact states, or estimates from the sensors.

    ``complementary``: pitch from a complementary filter of the gyro's pitch rate and the
    accelerometer's tilt (:class:`twddr_gen.controllers.estimators.ComplementaryFilter`);
    forward speed and yaw rate from the wheel encoders (the counts' change over a sample,
    the gyro's pitch rate added back for the speed, :mod:`twddr_gen.closedloop.sensors`).

    A balancing robot that accelerates leans by about ``v' / g``, and its accelerometer,
    which reads the specific force, then sees nearly no tilt at all: uncompensated, the
    complementary filter's pitch is wrong by ``v' / g`` whenever the robot speeds up or
    brakes. ``acceleration_filter_s`` > 0 takes the forward acceleration off the
    accelerometer first, ``v'`` from the encoders' speed through a filtered derivative of
    that time constant.

    ``kalman``: a steady-state Kalman filter on the derived linear model
    (:mod:`twddr_gen.linear.estimation` designs it with ``control.dlqe`` from the sensor
    noise figures and the two process-noise figures here; the firmware side runs it,
    :class:`twddr_gen.controllers.estimators.SteadyKalman`): pitch, pitch rate, forward
    speed, yaw rate and the gyro's pitch-rate bias from the gyro's pitch rate, the
    accelerometer's forward reading (its dependence on the robot's own acceleration is in the
    model, so nothing is taken off by hand) and the two encoders' wheel rates. The unknown
    disturbances are its process noise: a force on the body and a yaw torque, white, with
    the standard deviations ``process_force_N`` and ``process_torque_Nm`` per sample.
    """

    kind: str = setting("none", doc="what the loops read: none (the exact states), complementary or kalman",
                        choices=ESTIMATORS)
    pitch_time_constant_s: float = setting(1.0, "s", "time constant of the complementary filter for pitch",
                                           gt=0)
    acceleration_filter_s: float = setting(0.02, "s", "time constant of the forward acceleration from the "
                                           "encoders' speed, taken off the accelerometer (0: not compensated)", ge=0)
    process_force_N: float = setting(5.0, "N", "kalman: standard deviation of the unknown force on the body per "
                                     "sample (process noise)", gt=0, le=1e6)
    process_torque_Nm: float = setting(1.0, "N m", "kalman: standard deviation of the unknown yaw torque per "
                                       "sample (process noise)", gt=0, le=1e6)
    process_wheel_torque_Nm: float = setting(1.0, "N m", "kalman: standard deviation of each wheel's torque "
                                             "error per sample (process noise at the plant input; a motor "
                                             "robot's as the voltage of that stall torque)", ge=0, le=1e6)

    def __post_init__(self) -> None:
        check(self)

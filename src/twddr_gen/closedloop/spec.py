r"""One closed-loop run, described: :class:`RunSpec`, the single argument of :func:`.engine.simulate`.

A run is a controller on a plant for a time: the controller (the cascade of Fig. 9 or the
LQR) with its planner (eq. 58-67) and set points, the disturbances of Section 7, the robot
(Table 1's parameters, its DC motors), what sits between them on hardware (sensors,
estimator, computation delay), the plant (the derived rolling model or MuJoCo's contacts)
and how it is integrated. Both plants read the same description; the checks of its values
are made once, when it is built, so every plant refuses the same mistakes with the same
words. :meth:`RunSpec.grid` turns it into the sampled quantities every loop needs (the
sample times, the disturbances at the samples' midpoints, the target's positions).

>>> from twddr_gen.controllers.cascade import Cascade
>>> from twddr_gen.config.gains import TABLE1
>>> spec = RunSpec(Cascade(TABLE1), 2.0, v_ref=0.5)
>>> spec.grid().n                                       # control intervals of T_s = 1 ms
2000
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from typing import Any, Callable, Sequence

import numpy as np
from numpy.typing import NDArray

from .. import model
from ..config.sensors import EstimatorSettings, SensorSettings
from ..controllers.cascade import Cascade
from ..controllers.estimators import KalmanGain
from ..controllers.lqr import LQR
from ..controllers.planner import Planner, Target
from ..params import DEFAULT, Motor, Params
from .trajectory import WheelLoads, derived_wheel_loads, sample_disturbance, target_positions

__all__ = ["PLANTS", "PRECISIONS", "RunSpec", "Grid", "substeps"]

#: The plants a run can use: the derived model with its rolling constraints, and MuJoCo's robot
#: with contacts (:mod:`.contact`, optional).
PLANTS: tuple[str, ...] = ("rolling", "mujoco")
#: The C loop's controller builds (:mod:`.cloop`): the simulator's and a microcontroller's.
PRECISIONS: tuple[str, ...] = ("double", "float")


def substeps(sample_time_s: float, max_step_s: float) -> int:
    """Number of RK4 steps per control interval: ``ceil(T_s / h_max)`` (at least 1)."""
    return max(1, int(math.ceil(sample_time_s / max_step_s - 1e-9)))


@dataclass(frozen=True)
class RunSpec:
    r"""The description of one closed-loop run on the nonlinear model.

    Parameters
    ----------
    controller : Cascade or LQR
        The controller (:class:`~twddr_gen.controllers.cascade.Cascade` or
        :class:`~twddr_gen.controllers.lqr.LQR`: one interface; it gets the pitch rate too,
        the exact state's or the gyro's); its ``sample_time_s`` is the control period
        :math:`T_s`. It is reset from the initial state when the run starts.
    duration_s : float
        Length of the run [s]; ``ceil(duration_s / T_s)`` control intervals.
    params : Params
        Robot parameters; Table 1 by default.
    planner : Planner, optional
        With ``target``: the set points come from the planner every sample (eq. 58-67).
        Without a planner the set points are the constants ``v_ref``, ``theta_dot_ref``.
    target : Target or (x, y), optional
        Target, evaluated at the sample times (vectorized when it accepts arrays).
    v_ref, theta_dot_ref : float
        Constant set points [m/s], [rad/s] when there is no planner.
    force, torque : callable, optional
        ``F_d(t)`` [N] and ``tau_d(t)`` [N m], e.g. :class:`~.disturbances.ImpulseTrain`; sampled
        at each interval's midpoint and held over it.
    x0 : sequence of 7 floats, optional
        Initial state in the order of :data:`twddr_gen.model.STATES` (build it by name with
        :func:`~.trajectory.state_vector`); upright rest at the origin by default.
    mu : float
        Friction coefficient (the rolling plant's slip flag, MuJoCo's contact friction).
    motor : Motor, optional
        Drive the wheels through these DC motors (voltage-limited at ``V_max``, back-EMF,
        rotor inertia). None: the torque-driven model.
    delay_samples : int
        Computation delay: the command computed from the samples at ``t_k`` acts from
        ``t_{k + delay_samples}``; zeros before. 0: acts at once.
    sensors, estimator, sensor_seed, kalman : optional
        With an estimator other than ``"none"`` the controller reads estimates from simulated
        sensors (:class:`.sensors.SensedLoop`; noise streams seeded from ``sensor_seed``;
        ``kalman``: the designed filter of an estimator ``"kalman"``). Without: the exact states.
    plant : {"rolling", "mujoco"}
        The derived model (:mod:`.pyloop`, :mod:`.cloop`) or the robot with contacts
        (:mod:`.contact`).
    max_step_s : float
        Rolling plant: the largest RK4 step [s] (:func:`substeps`).
    timestep_s : float, optional
        MuJoCo plant: the physics step [s] (:data:`.mjcf.TIMESTEP_S` by default, rounded so
        that a whole number of steps fills a control period).
    wheel_loads : callable
        Rolling plant: normal loads per wheel for the lift and slip checks;
        :func:`~.trajectory.derived_wheel_loads` (the derived model) by default.
    use_c : bool or None
        Rolling plant: ``None``, the compiled C step when available, else Python; ``True``
        demands C (RuntimeError if absent); ``False`` forces the generated Python code.
    c_loop : bool or None
        Rolling plant: the whole loop in C (:mod:`.cloop`), or the Python loop
        (:mod:`.pyloop`, the reference). ``None``: C where it was built and can run this run
        (:func:`.cloop.unsupported`), unless ``use_c`` is False; ``True`` demands it.
    precision : {"double", "float"}
        The C loop's controller build (``"float"``: controller and estimator in single
        precision, as on a microcontroller without a double unit; the plant stays double).

    Raises
    ------
    ValueError
        At construction: a non-positive or non-finite duration, step or mu, a planner without
        target, a bad ``x0``, a negative delay, an unknown plant or precision.
    """

    controller: Cascade | LQR
    duration_s: float
    params: Params = DEFAULT
    planner: Planner | None = None
    target: Target | Sequence[float] | None = None
    v_ref: float = 0.0
    theta_dot_ref: float = 0.0
    force: Callable[..., Any] | None = None
    torque: Callable[..., Any] | None = None
    x0: Sequence[float] | None = None
    mu: float = 1.0
    motor: Motor | None = None
    delay_samples: int = 0
    sensors: SensorSettings | None = None
    estimator: EstimatorSettings | None = None
    sensor_seed: int = 0
    kalman: KalmanGain | None = None
    plant: str = "rolling"
    max_step_s: float = 1e-3
    timestep_s: float | None = None
    wheel_loads: WheelLoads = field(default=derived_wheel_loads)
    use_c: bool | None = None
    c_loop: bool | None = None
    precision: str = "double"

    def __post_init__(self) -> None:
        if self.params is None:  # None is Table 1, as everywhere else
            object.__setattr__(self, "params", DEFAULT)
        duration = float(self.duration_s)
        if not (math.isfinite(duration) and duration > 0.0):
            raise ValueError(f"duration_s = {self.duration_s!r} s must be positive and finite")
        object.__setattr__(self, "duration_s", duration)
        if not (math.isfinite(self.max_step_s) and self.max_step_s > 0.0):
            raise ValueError(f"max_step_s = {self.max_step_s!r} s must be positive and finite")
        if self.timestep_s is not None and not (math.isfinite(self.timestep_s) and self.timestep_s > 0.0):
            raise ValueError(f"timestep_s = {self.timestep_s!r} s must be positive and finite")
        if not (math.isfinite(self.mu) and self.mu > 0.0):
            raise ValueError(f"mu = {self.mu!r} must be positive and finite")
        if self.planner is not None and self.target is None:
            raise ValueError("a planner needs a target; pass target=StationaryTarget(x, y) or similar")
        if self.x0 is not None:
            z0 = [float(v) for v in self.x0]
            if len(z0) != len(model.STATES) or not all(math.isfinite(v) for v in z0):
                raise ValueError(f"x0 = {z0!r} must be 7 finite states {', '.join(model.STATES)}")
        if int(self.delay_samples) != self.delay_samples or self.delay_samples < 0:
            raise ValueError(f"delay_samples = {self.delay_samples!r} must be an integer >= 0")
        if self.plant not in PLANTS:
            raise ValueError(f"unknown plant {self.plant!r}; valid: {', '.join(PLANTS)}")
        if self.precision not in PRECISIONS:
            raise ValueError(f"unknown precision {self.precision!r}; valid: {', '.join(PRECISIONS)}")

    @property
    def sample_time_s(self) -> float:
        """The control period :math:`T_s` [s] (the controller's)."""
        return float(self.controller.sample_time_s)

    @property
    def sensing(self) -> bool:
        """Whether the controller reads simulated sensors (an estimator other than ``"none"``)."""
        return self.estimator is not None and self.estimator.kind != "none"

    def initial_state(self) -> list[float]:
        """``x0`` as 7 floats (upright rest at the origin when not given)."""
        return [0.0] * len(model.STATES) if self.x0 is None else [float(v) for v in self.x0]

    def with_(self, **changes: Any) -> "RunSpec":
        """A copy with some fields changed (checked again)."""
        return replace(self, **changes)

    def grid(self) -> "Grid":
        """The run's samples: their count, times, disturbances and target positions."""
        ts = self.sample_time_s
        n = max(1, int(math.ceil(self.duration_s / ts - 1e-9)))
        t_samples: NDArray[np.float64] = np.arange(n, dtype=float) * ts
        t_mid = t_samples + 0.5 * ts
        return Grid(n=n, t=t_samples, force=sample_disturbance(self.force, t_mid),
                    torque=sample_disturbance(self.torque, t_mid),
                    target_xy=target_positions(self.target, t_samples))


@dataclass(frozen=True)
class Grid:
    """The sampled quantities of a :class:`RunSpec` (:meth:`RunSpec.grid`)."""

    n: int  #: control intervals
    t: NDArray[np.float64]  #: sample times t_k = k T_s [s], (n,)
    force: NDArray[np.float64]  #: F_d at each interval's midpoint [N], (n,)
    torque: NDArray[np.float64]  #: tau_d at each interval's midpoint [N m], (n,)
    target_xy: NDArray[np.float64] | None  #: the target's position at t_k [m], (n, 2), or None

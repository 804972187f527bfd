r"""The experiments of paper Section 7, as runs of the closed loop.

=========  ========================================================  ==========  ===============
run id     experiment                                                figure      loops on
=========  ========================================================  ==========  ===============
7.1        force impulses F_d, period 1 s, width 5 %, U[-50, 50] N   Fig. 10     pitch
7.2        yaw-torque impulses tau_d, U[-20, 20] N m, 4.5 s          Fig. 11     pitch, yaw rate
7.3a-d     stationary targets (10,10), (-10,10), (10,-10),           Fig. 12a-d  all three
           (-10,-10)
7.4ccw/cw  target circling the origin, faster than 12 m/s, 41 s      Fig. 13/14  all three
7.5        7.4ccw with the disturbances of 7.1 and 7.2               (none)      all three
=========  ========================================================  ==========  ===============

What "uncontrolled" means (the paper, 7.1: "Forward and yaw velocity are both
uncontrolled"): in 7.1 only the pitch PID runs; the velocity loop is off
(:math:`\alpha_{ref} = 0`, so the robot balances and may drift) and the yaw-rate loop is
off (:math:`\varphi = 0`; F_d acts along the heading and excites no yaw). In 7.2 the
yaw-rate PID runs with set point 0 (Fig. 11 plots the yaw-rate error and the paper says
the error is driven to 0), the velocity loop stays off as in 7.1. With
``[disturbances] velocity_loop = true`` (a profile's choice, not the paper's) 7.1 and 7.2
close the velocity loop at :math:`v_{ref} = 0` instead, as a real robot holding its place
under pushes would; the yaw-rate loop stays as above. 7.3-7.5 run the whole
cascade with the planner's set points. Every run starts at rest, upright, at the origin,
heading along +x (the light-blue "T" of Fig. 12 sits at the origin).

The paper lists "moving target navigation with disturbances" as its fifth test but
reports no result for it; 7.5 is that test: 7.4ccw with the force impulses of 7.1 and
the yaw-torque impulses of 7.2 together (same seed streams, so the first force pulses
equal 7.1's).
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from typing import Callable, Sequence

from ..config.settings import SimSettings
from ..controllers.cascade import Cascade
from ..controllers.estimators import KalmanGain
from ..controllers.lqr import LQR
from ..controllers.planner import CircularTarget, Planner, StationaryTarget, Target
from ..params import DEFAULT, Motor, Params
from .disturbances import FORCE_STREAM, TORQUE_STREAM, ImpulseTrain, rng_for
from .engine import Trajectory, simulate, simulate_batch
from .spec import PLANTS, RunSpec

__all__ = ["SCENARIO_IDS", "STATIONARY_TARGETS", "Scenario", "build_scenario", "build_controller", "run_scenario",
           "run_scenarios", "scenario_spec"]

#: Run ids, in the paper's order.
SCENARIO_IDS: tuple[str, ...] = ("7.1", "7.2", "7.3a", "7.3b", "7.3c", "7.3d", "7.4ccw", "7.4cw", "7.5")

#: Targets of 7.3a-d, in the order of the paper's Fig. 12 [m].
STATIONARY_TARGETS: dict[str, tuple[float, float]] = {
    "7.3a": (10.0, 10.0),
    "7.3b": (-10.0, 10.0),
    "7.3c": (10.0, -10.0),
    "7.3d": (-10.0, -10.0),
}


@dataclass(frozen=True)
class Scenario:
    """One experiment, fully specified.

    Attributes
    ----------
    run_id : str
        Key in metrics.json, e.g. ``"7.3b"``.
    title : str
        One line for tables and plots.
    kind : str
        ``"force"``, ``"torque"``, ``"stationary"``, ``"moving"`` or ``"moving_disturbed"``.
    paper_figure : str
        The paper's figure this run reproduces (``""`` for 7.5).
    duration_s : float
        Run length [s].
    velocity_loop, yaw_rate_loop : bool
        Which outer loops run (the pitch loop always does).
    target : Target or None
    force, torque : ImpulseTrain or None
        ``F_d(t)`` [N] and ``tau_d(t)`` [N m].
    """

    run_id: str
    title: str
    kind: str
    paper_figure: str
    duration_s: float
    velocity_loop: bool
    yaw_rate_loop: bool
    target: Target | None = None
    force: ImpulseTrain | None = None
    torque: ImpulseTrain | None = None

    @property
    def uses_planner(self) -> bool:
        """The set points come from the planner (7.3-7.5)."""
        return self.target is not None


def _force(settings: SimSettings, duration: float) -> ImpulseTrain:
    d = settings.disturbances
    return ImpulseTrain.random(rng_for(settings.seed, FORCE_STREAM), d.force_max_N, duration,
                               d.period_s, d.width_fraction, d.first_pulse_s)


def _torque(settings: SimSettings, duration: float) -> ImpulseTrain:
    d = settings.disturbances
    return ImpulseTrain.random(rng_for(settings.seed, TORQUE_STREAM), d.torque_max_Nm, duration,
                               d.period_s, d.width_fraction, d.first_pulse_s)


def build_scenario(run_id: str, settings: SimSettings | None = None) -> Scenario:
    """The :class:`Scenario` for a run id of :data:`SCENARIO_IDS` under ``settings``.

    Raises
    ------
    KeyError
        Unknown run id (the message lists the valid ones).
    """
    s = SimSettings() if settings is None else settings
    rl = s.run_lengths
    mt = s.moving_target
    d = s.disturbances
    if run_id == "7.1":
        T = rl.force_s
        return Scenario("7.1", f"force impulses F_d in [-{d.force_max_N:g}, {d.force_max_N:g}] N",
                        "force", "Fig. 10", T, d.velocity_loop, False, force=_force(s, T))
    if run_id == "7.2":
        T = rl.torque_s
        return Scenario("7.2", f"yaw-torque impulses tau_d in [-{d.torque_max_Nm:g}, {d.torque_max_Nm:g}] N m",
                        "torque", "Fig. 11", T, d.velocity_loop, True, torque=_torque(s, T))
    if run_id in STATIONARY_TARGETS:
        x, y = STATIONARY_TARGETS[run_id]
        panel = run_id[-1]
        return Scenario(run_id, f"stationary target at ({x:g}, {y:g}) m", "stationary",
                        f"Fig. 12{panel}", rl.stationary_s, True, True, target=StationaryTarget(x, y))
    if run_id in ("7.4ccw", "7.4cw", "7.5"):
        cw = run_id == "7.4cw"
        target = CircularTarget(mt.radius_m, mt.angular_speed_rad_s, clockwise=cw)
        way = "clockwise" if cw else "counter-clockwise"
        desc = f"target circling the origin {way}, R = {mt.radius_m:g} m at {mt.speed_m_s:g} m/s"
        if run_id == "7.5":
            T = rl.moving_disturbed_s
            return Scenario("7.5", desc + ", with the impulses of 7.1 and 7.2", "moving_disturbed", "",
                            T, True, True, target=target, force=_force(s, T), torque=_torque(s, T))
        return Scenario(run_id, desc, "moving", "Fig. 14" if cw else "Fig. 13", rl.moving_s, True, True,
                        target=target)
    raise KeyError(f"unknown scenario {run_id!r}; valid: {', '.join(SCENARIO_IDS)} or all")


def build_controller(scenario: Scenario, settings: SimSettings, motor: Motor | None = None) -> Cascade | LQR:
    """The controller ``settings.controller`` names for ``scenario``: the cascade of Fig. 9 with
    ``settings.gains``, or the LQR of ``settings.lqr`` (:mod:`twddr_gen.controllers.lqr`), with the
    profile's limits and the scenario's loops.

    Raises
    ------
    ValueError
        One line: an LQR designed for voltages on a robot without a motor, or for torques on one
        with a motor (design it for the robot: ``python -m twddr_gen.tune --method lqr``).
    """
    s = settings
    if s.controller == "lqr":
        if (s.lqr.inputs == "voltage") != (motor is not None):
            have = "a motor-driven robot" if motor is not None else "a torque-driven robot (no [motor])"
            raise ValueError(f"lqr.inputs = {s.lqr.inputs!r} but the run is on {have}; design the LQR for this "
                             "robot with python -m twddr_gen.tune --method lqr")
        return LQR(s.lqr, s.actuator, s.sample_time_s, velocity_loop=scenario.velocity_loop,
                   yaw_rate_loop=scenario.yaw_rate_loop)
    return Cascade(s.gains, s.actuator, s.sample_time_s, velocity_loop=scenario.velocity_loop,
                   yaw_rate_loop=scenario.yaw_rate_loop)


def run_scenario(
    scenario: Scenario,
    settings: SimSettings | None = None,
    params: Params | None = None,
    *,
    use_c: bool | None = None,
    progress: Callable[[float, float], None] | None = None,
    progress_every_s: float = 10.0,
    motor: Motor | None = None,
    plant: str = "rolling",
    kalman: KalmanGain | None = None,
    c_loop: bool | None = None,
    precision: str = "double",
) -> Trajectory:
    """Simulate one scenario: controller (:func:`build_controller`: the cascade or the LQR) and
    planner from ``settings``, robot from ``params``
    (driven through ``motor`` when given: :func:`~twddr_gen.closedloop.engine.simulate`).

    ``plant`` is one of :data:`~.contact.PLANTS`: ``"rolling"`` (the derived model,
    :func:`.engine.simulate`, the default) or ``"mujoco"`` (the robot with contacts,
    :func:`.contact.simulate_contact`; ``use_c`` and ``max_step_s`` do not apply to it); a
    ``motor`` drives the wheels on either plant. ``kalman``: the designed filter of an
    estimator ``"kalman"`` (:func:`twddr_gen.linear.estimation.kalman_for`; designed on the
    nominal robot, so a sampled robot runs the firmware's filter).
    ``c_loop`` and ``precision``: the whole loop in
    C or the Python loop, and the C controller's build (:func:`~.engine.simulate`; rolling plant only).

    Raises
    ------
    ValueError
        An unknown plant.
    ~.contact.MujocoMissingError
        ``plant = "mujoco"`` without the ``mujoco`` package.
    """
    s = SimSettings() if settings is None else settings
    if plant not in PLANTS:
        raise ValueError(f"unknown plant {plant!r}; valid: {', '.join(PLANTS)}")
    spec = scenario_spec(scenario, s, params, motor=motor, kalman=kalman, plant=plant, use_c=use_c,
                         c_loop=c_loop, precision=precision)
    return simulate(spec, progress=progress if scenario.duration_s > progress_every_s else None,
                    progress_every_s=progress_every_s)


def run_scenarios(items: Sequence[tuple[Scenario, SimSettings, Params | None]], motor: Motor | None = None,
                  kalman: KalmanGain | None = None) -> list[Trajectory]:
    """Several ``(scenario, settings, params)`` on the rolling plant (driven through ``motor`` when
    given), the runs the C loop can run in one batch call (:func:`~.engine.simulate_batch`);
    each trajectory is :func:`run_scenario`'s."""
    specs, spent = [], []
    for scenario, s, params in items:
        t0 = time.perf_counter()
        specs.append(scenario_spec(scenario, s, params, motor=motor, kalman=kalman))
        spent.append(time.perf_counter() - t0)
    return simulate_batch(specs, spent)


def scenario_spec(scenario: Scenario, s: SimSettings, params: Params | None = None, *, motor: Motor | None = None,
                  kalman: KalmanGain | None = None, plant: str = "rolling", use_c: bool | None = None,
                  c_loop: bool | None = None, precision: str = "double") -> RunSpec:
    """The :class:`~.spec.RunSpec` of one scenario: the controller (:func:`build_controller`) and the
    planner from the settings ``s``, the scenario's target, disturbances and length, the robot
    ``params`` (Table 1 when None), driven through ``motor`` when given."""
    return RunSpec(
        build_controller(scenario, s, motor), scenario.duration_s, params if params is not None else DEFAULT,
        planner=Planner(s.planner) if scenario.uses_planner else None, target=scenario.target,
        force=scenario.force, torque=scenario.torque, mu=s.mu, motor=motor, delay_samples=s.delay_samples,
        sensors=s.sensors, estimator=s.estimator, sensor_seed=s.seed, kalman=kalman, plant=plant,
        max_step_s=s.max_step_s, use_c=use_c, c_loop=c_loop, precision=precision)

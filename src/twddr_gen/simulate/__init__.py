"""Closed-loop simulation of paper Section 7 on the generated nonlinear model.

Layout (one module per topic; nothing here imports the CLI in ``__main__``):

- :mod:`.settings`     :class:`SimSettings`: gains, planner, actuator limits, disturbances,
                       moving target, run lengths, sample time, mu, seed
- :mod:`.disturbances` the random impulse trains of 7.1/7.2, seeded per stream
- :mod:`.engine`       :func:`simulate`: sampled cascade, zero-order hold, RK4 through
                       :mod:`twddr_gen.model` (compiled C fast path, Python fallback)
- :mod:`.scenarios`    the runs 7.1 ... 7.5 (:data:`SCENARIO_IDS`, :func:`build_scenario`)
- :mod:`.metrics`      metrics with units in their names, the paper's claims, reports
- :mod:`.plots`        figures in the manner of the paper's Fig. 10-14
- :mod:`.diagnostics`  loop checks: why a gain set falls
- :mod:`.runner`       :func:`run_experiments`: runs, plots, metrics.json/.md, atomically
- :mod:`.example_gains` a stabilizing gain set for tests and the benchmark

Example
-------
>>> from twddr_gen.simulate import SimSettings, build_scenario, run_scenario
>>> traj = run_scenario(build_scenario("7.1", SimSettings()))   # doctest: +SKIP
>>> traj.message                                                 # doctest: +SKIP
'upright for the whole 10 s'
"""

from .disturbances import ImpulseTrain, rng_for
from .engine import (Trajectory, derived_wheel_loads, simulate, static_wheel_loads,
                     wheel_slip_ratio)
from .example_gains import EXAMPLE_GAINS
from .metrics import PAPER_CLAIMS, compute_metrics
from .runner import expand_scenarios, run_experiments
from .scenarios import SCENARIO_IDS, STATIONARY_TARGETS, Scenario, build_scenario, run_scenario
from .settings import (
    ActuatorLimits,
    DisturbanceSettings,
    MovingTargetSettings,
    RunLengths,
    SettingsError,
    SimSettings,
)

__all__ = [
    "ActuatorLimits",
    "DisturbanceSettings",
    "EXAMPLE_GAINS",
    "ImpulseTrain",
    "MovingTargetSettings",
    "PAPER_CLAIMS",
    "RunLengths",
    "SCENARIO_IDS",
    "STATIONARY_TARGETS",
    "Scenario",
    "SettingsError",
    "SimSettings",
    "Trajectory",
    "build_scenario",
    "compute_metrics",
    "expand_scenarios",
    "rng_for",
    "run_experiments",
    "run_scenario",
    "simulate",
    "derived_wheel_loads",
    "static_wheel_loads",
    "wheel_slip_ratio",
]

"""``python -m twddr_gen.simulate``: the command, its output folder and its plots.

Layer ``commands`` (tests/test_layers.py): nothing below imports this package. The
closed loop itself is :mod:`twddr_gen.closedloop`; the settings are :mod:`twddr_gen.config`.

- :mod:`.__main__`     the CLI
- :mod:`.runner`       :func:`run_experiments`: runs, plots, metrics.json/.md, atomically
- :mod:`.plots`        figures in the manner of the paper's Fig. 10-14
- :mod:`.diagnostics`  loop checks: why a gain set falls (linear analysis beside short runs)
- :mod:`.limits_map`   the limits map's figure, files and CLI (the map: :mod:`twddr_gen.closedloop.limits`)

The names most users want are re-exported here.

Example
-------
>>> from twddr_gen.simulate import SimSettings, build_scenario, run_scenario
>>> traj = run_scenario(build_scenario("7.1", SimSettings()))   # doctest: +SKIP
>>> traj.message                                                 # doctest: +SKIP
'upright for the whole 10 s'
"""

from ..closedloop.disturbances import ImpulseTrain, rng_for
from ..closedloop.engine import (RunSpec, Trajectory, derived_wheel_loads, simulate, static_wheel_loads,
                          wheel_slip_ratio)
from ..closedloop.metrics import PAPER_CLAIMS, compute_metrics
from ..closedloop.scenarios import SCENARIO_IDS, STATIONARY_TARGETS, Scenario, build_scenario, run_scenario
from .runner import expand_scenarios, run_experiments
from ..config.settings import (
    ActuatorLimits,
    DisturbanceSettings,
    MovingTargetSettings,
    RunLengths,
    SettingError,
    SimSettings,
)

__all__ = [
    "ActuatorLimits",
    "DisturbanceSettings",
    "ImpulseTrain",
    "MovingTargetSettings",
    "PAPER_CLAIMS",
    "RunLengths",
    "RunSpec",
    "SCENARIO_IDS",
    "STATIONARY_TARGETS",
    "Scenario",
    "SettingError",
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

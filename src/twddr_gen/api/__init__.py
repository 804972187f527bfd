"""The toolkit in a few calls: ``twddr_gen.run``, ``twddr_gen.study``, ``twddr_gen.design``.

What the commands do (``python -m twddr_gen.simulate``, ``.robust``, ``.tune``), as functions
that return results instead of writing folders. Each resolves a profile and a robot the way
the commands do: a built-in profile's name or a profile file; the robot the profile names
(``[profile] robot``), or Table 1, unless ``params`` gives a robot file or a
:class:`~twddr_gen.params.Params`.

Example
-------
>>> import twddr_gen
>>> r = twddr_gen.run("7.1", profile="recommended")          # doctest: +SKIP
>>> r.fell, r.metrics["max_abs_alpha_rad"]                    # doctest: +SKIP
(False, 0.0312...)
>>> r.trajectory["alpha"]                                     # doctest: +SKIP
array([0., ...])
"""

from __future__ import annotations

import functools
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable, Sequence

from ..config.profiles import Profile, load_profile, robot_for
from ..config.uncertainty import Uncertainty, choose_uncertainty
from ..linear.design import Design, design_gains
from ..linear.estimation import kalman_for
from ..config.gains import TABLE1
from ..core.errors import TwddrError
from ..params import Motor, Params
from ..robust.execute import execute
from ..closedloop.contact import PLANTS
from ..closedloop.engine import Trajectory
from ..closedloop.metrics import compute_metrics
from ..closedloop.scenarios import SCENARIO_IDS, build_scenario, run_scenario
from ..closedloop.study import plan_runs, run_chunk
from ..tune import robust_models

__all__ = ["ApiError", "RunResult", "run", "study", "design"]

#: What ``profile`` may be: a built-in profile's name, a profile file, or a loaded Profile.
ProfileLike = str | Path | Profile
#: What ``params`` may be: a robot file (its ``[motor]`` table drives the wheels) or parameters.
RobotLike = str | Path | Params | None


class ApiError(TwddrError, ValueError):
    """A bad argument of :func:`run`, :func:`study` or :func:`design` (one line: which, and the fix)."""


def _check_scenarios(ids: Sequence[str]) -> None:
    for sc in ids:
        if sc not in SCENARIO_IDS:
            raise ApiError(f"unknown scenario {sc!r}; valid: {', '.join(SCENARIO_IDS)}")


def _check_plant(plant: str) -> None:
    if plant not in PLANTS:
        raise ApiError(f"unknown plant {plant!r}; valid: {', '.join(PLANTS)}")


def _profile(profile: ProfileLike) -> Profile:
    return profile if isinstance(profile, Profile) else load_profile(profile)


def _robot(profile: Profile, params: RobotLike) -> tuple[Params, Motor | None]:
    """The robot a call runs: ``params`` (a file or Params), else the profile's, else Table 1."""
    if isinstance(params, Params):
        return params, None
    chosen = robot_for(profile, None if params is None else str(params))
    return chosen.params, chosen.motor


def _settings(profile: Profile, motor: Motor | None, seed: int | None, controller: str | None):
    changes: dict[str, Any] = {}
    if seed is not None:
        if int(seed) != seed or seed < 0:
            raise ApiError(f"seed = {seed!r} must be an integer >= 0")
        changes["seed"] = int(seed)
    if controller is not None:
        changes["controller"] = controller
    s = profile.settings.replace(**changes)
    if s.controller == "lqr" and (s.lqr.inputs == "voltage") != (motor is not None):
        raise ApiError(f"lqr.inputs = {s.lqr.inputs!r} does not fit the robot "
                         f"({'a motor' if motor is not None else 'no [motor]'}); design the LQR for it: "
                         "python -m twddr_gen.tune --method lqr")
    return s


@dataclass(frozen=True)
class RunResult:
    """One Section 7 run (:func:`run`).

    Attributes
    ----------
    scenario : str
        The run id (:data:`twddr_gen.closedloop.scenarios.SCENARIO_IDS`).
    fell : bool
        Whether the robot fell (``|alpha| > pi/2``) or the state diverged.
    message : str
        One line: how the run ended.
    metrics : dict
        The run's metrics: the same mapping and values as the ``metrics`` entry of
        ``python -m twddr_gen.simulate``'s ``metrics.json``.
    verdict : str
        The paper's claim for this run against the result.
    trajectory : Trajectory
        The logged run: ``trajectory["alpha"]``, ``trajectory["tau_L"]`` (columns by name,
        :data:`twddr_gen.model.STATES` and the inputs), ``trajectory.t`` [s].
    """

    scenario: str
    fell: bool
    message: str
    metrics: dict[str, Any]
    verdict: str
    trajectory: Trajectory


def run(scenario_id: str, profile: ProfileLike = "recommended", *, params: RobotLike = None, seed: int = 0,
        controller: str = "pid", plant: str = "rolling") -> RunResult:
    """Run one Section 7 scenario on the nonlinear model, as ``python -m twddr_gen.simulate``.

    Parameters
    ----------
    scenario_id : str
        ``"7.1"``, ``"7.2"``, ``"7.3a"``-``"7.3d"``, ``"7.4ccw"``, ``"7.4cw"`` or ``"7.5"``.
    profile : str, Path or Profile
        A built-in profile (``"paper"``, ``"recommended"``, ``"realistic"``) or a profile file.
    params : robot file, Params or None
        The robot; default the profile's (``[profile] robot``), else Table 1.
    seed : int
        Seed of the disturbances (and of the sensors' noise).
    controller : {"pid", "lqr"}
        The PID cascade (eq. 68, Fig. 9) or the profile's LQR.
    plant : {"rolling", "mujoco"}
        The derived model, or the robot with contacts (needs the ``mujoco`` package).

    Returns
    -------
    RunResult

    Raises
    ------
    twddr_gen.TwddrError
        A bad scenario id, profile, robot file, seed, controller or plant (one line:
        :class:`ApiError`, :class:`~twddr_gen.config.profiles.ProfileError`,
        :class:`~twddr_gen.params.ParamsError`, ...).
    """
    _check_scenarios([scenario_id])
    _check_plant(plant)
    prof = _profile(profile)
    p, motor = _robot(prof, params)
    s = _settings(prof, motor, seed, controller)
    sc = build_scenario(scenario_id, s)
    traj = run_scenario(sc, s, p, motor=motor, plant=plant, kalman=kalman_for(s, p, motor))
    entry = compute_metrics(sc, traj, s)
    return RunResult(scenario_id, bool(entry["fell"]), traj.message, entry["metrics"], entry["verdict"], traj)


def study(scenarios: Sequence[str] = ("7.1",), runs: int = 20, profile: ProfileLike = "recommended", *,
          params: RobotLike = None, seed: int = 0, controller: str | None = None, plant: str = "rolling",
          uncertainty: str | Path | Uncertainty | None = None, workers: int = 2,
          scheduler: str | None = None) -> dict[str, Any]:
    """A robustness study, as ``python -m twddr_gen.robust``: ``runs`` runs of each scenario, each
    with its own disturbance seed and a robot drawn from the uncertainty, on a Dask cluster.

    Parameters
    ----------
    scenarios : sequence of str
        Run ids (as :func:`run`).
    runs : int
        Runs per scenario.
    profile, params, controller, plant
        As :func:`run` (``controller`` None: the profile's).
    seed : int
        The study's seed: run ``i`` draws its seeds from ``SeedSequence(seed).spawn`` by index, so
        the result does not depend on the workers.
    uncertainty : file, Uncertainty, "none" or None
        The parameter uncertainty; None: the profile's ``[uncertainty]``, else the default one.
    workers, scheduler
        LocalCluster worker processes, or the address of a running Dask scheduler. A
        LocalCluster spawns its workers: call this under ``if __name__ == "__main__":``.

    Returns
    -------
    dict
        What ``summary.json`` holds, the sensitivity aside: per scenario the rates with their
        Wilson intervals and the metrics' statistics, and ``"study"`` (runs, workers, seed, ...).
    """
    if runs < 1:
        raise ApiError(f"runs = {runs} must be at least 1")
    _check_scenarios(scenarios)
    _check_plant(plant)
    prof = _profile(profile)
    nominal, motor = _robot(prof, params)
    s = _settings(prof, motor, None, controller)
    if isinstance(uncertainty, Uncertainty):
        unc, unc_text = uncertainty, "given"
    else:
        unc, unc_text = choose_uncertainty(uncertainty, prof.uncertainty, prof.name)
    t0 = time.perf_counter()
    planned = plan_runs(list(scenarios), runs, seed, unc, nominal)
    plan_s = time.perf_counter() - t0
    result = execute(planned, s, workers=workers, scheduler=scheduler,
                     task=functools.partial(run_chunk, plant=plant, motor=motor,
                                            kalman=kalman_for(s, nominal, motor)))
    return result.summary(plan_s, seed=seed, runs_per_scenario=runs, profile=prof.name, controller=s.controller,
                          plant=plant, motor=None if motor is None else motor.as_dict(), uncertainty=unc_text,
                          sampled=list(unc.names))


def design(profile: ProfileLike = "recommended", *, params: RobotLike = None, workers: int = 1,
           progress: Callable[[str, str], None] | None = None) -> Design:
    """Design the cascade's gains for a profile, as ``python -m twddr_gen.tune --profile``, writing
    nothing: on the profile's targets (``[tune]``), its robot (or ``params``), through its motors
    where the robot has a ``[motor]`` table, robust over its uncertainty where ``[tune] robust``.

    Returns
    -------
    twddr_gen.linear.design.Design
        ``.gains`` (a :class:`~twddr_gen.controllers.cascade.LoopGains`), ``.met`` and
        ``.failures()``, each loop's analysis, and ``.robust`` (the checks on the design models).
    """
    prof = _profile(profile)
    p, motor = _robot(prof, params)
    targets = prof.targets()
    models: list[tuple[str, Params]] = []
    pool: list[tuple[str, Params]] = []
    if targets.robust:
        unc, _ = choose_uncertainty(None, prof.uncertainty, prof.name)
        models, pool, _ = robust_models(unc, p, targets.robust_samples, targets.pool_samples,
                                        targets.check_samples, targets.robust_seed)
    return design_gains(p, targets, TABLE1, progress=progress, models=models, pool=pool, motor=motor,
                        workers=workers)

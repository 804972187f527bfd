"""Run a set of Section 7 experiments and write their plots and reports into a folder.

:func:`run_experiments` is what ``python -m twddr_gen.simulate`` calls after checking
its arguments. Everything is written through :func:`twddr_gen.core.output.output_folder`: into
a temporary folder beside the output folder, renamed into place only when every run, plot
and report is done, so an interrupted or failed call leaves the output folder as it was.
"""

from __future__ import annotations

import functools
import sys
from pathlib import Path
from typing import Any, Callable, Sequence, TextIO

from .. import model
from ..core.output import output_folder
from ..config.gains import TABLE1
from ..config.settings import SimSettings
from ..params import DEFAULT, Motor, Params
from ..linear.estimation import kalman_for
from ..closedloop.mjcf import TIMESTEP_S
from ..closedloop.engine import substeps
from ..closedloop.metrics import compute_metrics, format_metrics_md, write_metrics_json
from ..closedloop.scenarios import SCENARIO_IDS, build_scenario, run_scenario
from .diagnostics import describe_loop_checks, loop_checks
from .plots import plot_estimates, plot_run

__all__ = ["expand_scenarios", "run_experiments"]


def expand_scenarios(names: Sequence[str]) -> list[str]:
    """Run ids in paper order from command-line names (``all``, ``7.3`` = 7.3a-d, ``7.4`` = both).

    Raises
    ------
    KeyError
        An unknown name; the message lists the valid ones.
    """
    if not names:
        return list(SCENARIO_IDS)
    chosen: set[str] = set()
    for name in names:
        if name == "all":
            chosen.update(SCENARIO_IDS)
        elif name in SCENARIO_IDS:
            chosen.add(name)
        elif name in ("7.3", "7.4"):
            chosen.update(r for r in SCENARIO_IDS if r.startswith(name))
        else:
            raise KeyError(f"unknown scenario {name!r}; valid: {', '.join(SCENARIO_IDS)}, 7.3, 7.4 or all")
    return [r for r in SCENARIO_IDS if r in chosen]


def _limits_text(s: SimSettings) -> str:
    a, p = s.actuator, s.planner
    parts = [f"motor torque limit {'none' if a.torque_limit_Nm is None else f'{a.torque_limit_Nm:g} N m per wheel'}"]
    if a.alpha_ref_max_rad is not None:
        parts.append(f"lean set point <= {a.alpha_ref_max_rad:g} rad")
    if a.v_ref_rate_max_m_s2 is not None:
        parts.append(f"speed set-point slew <= {a.v_ref_rate_max_m_s2:g} m/s^2")
    if p.a_brake_max is not None:
        parts.append(f"braking v_sp <= sqrt(2 {p.a_brake_max:g} e)")
    if p.heading_slowdown is not None:
        parts.append(f"heading slowdown width {float(p.heading_slowdown):.3g} rad")
    if p.a_lat_max is not None:
        parts.append(f"|v theta_dot_sp| <= {p.a_lat_max:g} m/s^2")
    return "; ".join(parts)


#: How each Trajectory.path is named in the reports.
_PATHS = {"c-loop": "the whole loop in C", "c-loop-float": "the whole loop in C, float controller",
          "c": "Python loop, compiled C RK4", "python": "Python loop, Python RK4"}


def _header(settings: SimSettings, params: Params, gains_source: str, params_source: str,
            path: str, profile_name: str | None = None) -> list[str]:

    ns = substeps(settings.sample_time_s, settings.max_step_s)
    if path == "mujoco":
        plant = (f"plant: the MuJoCo model with contacts (`twddr_gen.closedloop.mjcf`, sphere tyres, mu = {settings.mu:g}), "
                 f"steps of {TIMESTEP_S * 1e3:g} ms")
    else:
        plant = (f"plant: {ns} RK4 step(s) of {settings.sample_time_s / ns * 1e3:g} ms per sample on the generated "
                 f"model (`{_PATHS.get(path, path)}`)")
    return [
        *([f"- profile: `{profile_name}` (`twddr_gen/data/profiles/` or the file given)"] if profile_name else []),
        f"- gains: {gains_source}; robot parameters: {params_source}",
        f"- controller sample time {settings.sample_time_s * 1e3:g} ms (the paper gives none); {plant}, "
        f"model id `{model.model_id()[:12]}`",
        f"- disturbance seed {settings.seed}; planner: rho_x = {settings.planner.rho_x:g} m, "
        f"v_far = {settings.planner.v_far:g} m/s, yaw-rate ceiling {settings.planner.k_b_theta:.3g} rad/s; "
        f"moving target: R = {settings.moving_target.radius_m:g} m at {settings.moving_target.speed_m_s:g} m/s",
        f"- limits: {_limits_text(settings)}",
    ]


def _declined(traj: Any) -> str:
    """``"; Python loop: <why>"`` where the C loop could not run the run (engine.simulate), else ``""``."""
    why = traj.extras.get("c_loop_declined")
    return f"; Python loop: the C loop does not run this one ({why})" if why else ""


def run_experiments(
    run_ids: Sequence[str],
    out_dir: str | Path,
    settings: SimSettings | None = None,
    params: Params | None = None,
    *,
    gains_source: str | None = None,
    params_source: str = "Table 1 (r = 0.05 m)",
    use_c: bool | None = None,
    log: TextIO | None = None,
    progress: Callable[[str, float, float], None] | None = None,
    profile_name: str | None = None,
    motor: Motor | None = None,
    plant: str = "rolling",
) -> dict[str, dict[str, Any]]:
    """Run the experiments, write ``<id>.png``, ``metrics.json`` and ``metrics.md``.

    Parameters
    ----------
    run_ids : sequence of str
        Ids of :data:`~twddr_gen.closedloop.scenarios.SCENARIO_IDS`.
    out_dir : path
        Output folder, written all at once (:func:`twddr_gen.core.output.output_folder`): on
        success its files of the same names are replaced and its other entries kept; on
        any error it is left as it was.
    settings : SimSettings, optional
    params : Params, optional
    gains_source, params_source : str
        Where the gains and parameters came from, for the report header.
    use_c : bool or None
        See :func:`~twddr_gen.closedloop.engine.simulate`.
    log : text stream, optional
        One line per finished run (default: stdout).
    progress : callable, optional
        ``progress(run_id, t_s, duration_s)`` during long runs.
    profile_name : str, optional
        Name of the profile the settings came from, for the reports.
    motor : Motor, optional
        Drive the wheels through these DC motors (the robot file's ``[motor]`` table).
    plant : str
        ``"rolling"`` (the derived model, default) or ``"mujoco"`` (contacts,
        :mod:`twddr_gen.closedloop.contact`; a ``motor`` drives it too).

    Returns
    -------
    dict
        The metrics.json content.
    """
    s = SimSettings() if settings is None else settings
    p = DEFAULT if params is None else params
    log = sys.stdout if log is None else log
    out = Path(out_dir)
    if gains_source is None:
        gains_source = "Table 1" if s.gains == TABLE1 else "custom"
    scenarios = [build_scenario(r, s) for r in run_ids]
    kalman = kalman_for(s, p, motor)  # the filter of an estimator "kalman", designed on this robot

    with output_folder(out, keep_others=True) as tmp:
        entries: dict[str, dict[str, Any]] = {}
        kinds: dict[str, str] = {}
        path_used = "c"
        for sc in scenarios:
            cb = None if progress is None else functools.partial(progress, sc.run_id)
            traj = run_scenario(sc, s, p, use_c=use_c, progress=cb, motor=motor, plant=plant, kalman=kalman)
            path_used = traj.path
            entry = compute_metrics(sc, traj, s)
            entry["config"] = {"profile": profile_name, "gains": gains_source, "params": params_source,
                               "seed": s.seed, "sample_time_s": s.sample_time_s, "plant": plant,
                               "torque_limit_Nm": s.actuator.torque_limit_Nm}
            entries[sc.run_id] = entry
            kinds[sc.run_id] = sc.kind
            plot_run(sc, traj, tmp / f"{sc.run_id}.png",
                     subtitle=f"gains: {gains_source}; {traj.message}")
            plot_estimates(sc, traj, tmp / f"{sc.run_id}_estimates.png",
                           subtitle=f"estimator {s.estimator.kind}, {s.delay_samples} sample(s) of delay")
            print(f"{sc.run_id:7s} {sc.title}: {traj.message}; {entry['verdict']} "
                  f"[{traj.wall_s:.2f} s wall, {traj.realtime_factor:.0f}x real time"
                  f"{_declined(traj)}]", file=log, flush=True)

        checks = loop_checks(s.gains, p, s.sample_time_s, s.max_step_s, use_c)
        notes = describe_loop_checks(checks, s.sample_time_s)
        unstable = [k for k, d in checks.items() if d["sampled_fell"] or d.get("continuous_stable") is False]
        if unstable:
            notes.insert(0, (
                f"With these gains ({gains_source}) the {', '.join(u.replace('_', '-') for u in unstable)} "
                "loop(s) do not stabilize the derived model, so the runs that use them fall or diverge: "
                "that is the result, not a simulator failure. The model is not adjusted to fit the paper. "
                "The project's recommended gains come from the tuner: "
                "`python -m twddr_gen.tune`, then `--gains out/tune/gains.toml`."))
        if plant == "mujoco":
            notes.append("Plant with contacts (MuJoCo): a wheel slips where its contact point slides over the "
                         "ground faster than 0.01 m/s (max_slip_speed_m_s), lifts where its tyre is more than "
                         "1 cm up; a fall includes rolling over (|roll| > pi/3). Contact settings: "
                         "`twddr_gen.closedloop.mjcf`.")
        elif any(e["metrics"].get("wheel_slipped") for e in entries.values()):
            notes.append("Where a run says it slips, the force a wheel needs exceeds mu times its normal load: "
                         "a real robot's wheel would slide there (the rigid model keeps rolling).")
        if plant != "mujoco" and any(e["metrics"].get("wheel_lifted") for e in entries.values()):
            notes.append("Where a run says a wheel lifts, its derived normal load went below zero: a real "
                         "robot would tip onto one wheel there (the model keeps both on the ground).")
        write_metrics_json(entries, tmp / "metrics.json")
        md = format_metrics_md(entries, kinds, _header(s, p, gains_source, params_source, path_used, profile_name), notes,
                               plant=plant)
        (tmp / "metrics.md").write_text(md, encoding="utf-8")
    return entries

r"""``python -m twddr_gen.report``: the paper's claims beside the three shipped profiles.

Usage::

    python -m twddr_gen.report [--out DIR] [--reuse] [--params F] [--quiet]

Runs every experiment of Section 7 with the ``paper`` profile into ``DIR/paper/``,
with the ``recommended`` profile into ``DIR/recommended/`` and with the ``realistic``
profile (its own robot, ``[profile] robot``: the motor-driven example robot) into
``DIR/realistic/`` (each: ``metrics.json``,
``metrics.md``, one PNG per run; :func:`twddr_gen.simulate.run_experiments`), then
writes ``DIR/metrics.md``: per run, the paper's claim, the ``paper`` profile's result
, the ``recommended`` and the ``realistic`` profile's results side by side, and a short summary in plain
words of which claims hold on the correctly derived model and why. ``--reuse`` reads
existing ``DIR/<profile>/metrics.json`` files instead of running again (a missing one
is still run). ``DIR`` is written all at once (:func:`twddr_gen.core.output.output_folder`):
on success the profiles' folders and ``metrics.md`` are replaced together and the
folder's other entries (``tune/``, ``limits/`` of ``make demo``) are kept; on any error
``DIR`` is left as it was. Bad input: one line on stderr, exit code 2, nothing written.

Beside each profile's column, a column "with contacts (MuJoCo)" shows the same run on the
robot with contacts (``--plant mujoco``), read from ``DIR/mujoco/<profile>/metrics.json``
where it exists (``make demo`` writes it for all of the ``paper`` and ``realistic`` profiles' runs and
the ``recommended`` profile's that are not mirror images; the other cells say "not run with contacts"),
and the summary says which verdicts change with contacts. ``--params`` gives every profile
the same robot; without it each profile runs on its own (``[profile] robot``, else Table 1).

The ``recommended`` profile also runs with its LQR (``[lqr]``, ``controller = "lqr"``) into
``DIR/recommended-lqr/``, and ``metrics.md`` ends with the two side by side (and their study
rates, from ``DIR/robust/recommended-lqr/summary.json`` where it exists).
"""

from __future__ import annotations

import contextlib
import json
import math
import os
import sys
from pathlib import Path
from typing import Any, Sequence

from ..core.errors import TwddrError
from ..core.cli import Parser, UsageError, command, fail
from ..core.output import OutputError, check_output_folder, output_folder
from ..params import DEFAULT, Motor, Params, load_robot
from ..config.profiles import Profile, load_profile, profile_robot
from ..closedloop.scenarios import SCENARIO_IDS
from ..simulate.runner import run_experiments

__all__ = ["PROFILES", "run_profiles", "format_side_by_side", "main"]

PROG = "python -m twddr_gen.report"
PROFILES: tuple[str, ...] = ("paper", "recommended", "realistic")
#: The ``recommended`` profile run with its LQR (``[lqr]``, ``controller = "lqr"``): folder and key.
LQR_RUN = "recommended-lqr"


def run_profiles(out_dir: str | Path, params: Params | None = None, reuse: bool = False,
                 quiet: bool = False, *, write_dir: str | Path | None = None, motor: Motor | None = None,
                 ) -> dict[str, tuple[Profile, dict[str, dict[str, Any]]]]:
    """Run (or read) every profile of :data:`PROFILES`; ``{name: (profile, metrics.json content)}``.

    Parameters
    ----------
    out_dir : path
        Where ``--reuse`` reads ``<profile>/metrics.json``, and where the runs are written
        unless ``write_dir`` is given.
    params : Params, optional
        Robot parameters for every profile (driven by ``motor`` when given); None: each
        profile's own robot (``[profile] robot``), else Table 1.
    reuse : bool
        Read an existing ``out_dir/<profile>/metrics.json`` instead of running.
    quiet : bool
        No progress lines.
    write_dir : path, optional
        Where the runs are written (:func:`main` passes the temporary folder that becomes
        ``out_dir``); default ``out_dir``.
    """
    out = Path(out_dir)
    dest = out if write_dir is None else Path(write_dir)

    def run_or_read(folder: str, prof: Profile, label: str, gains_source: str, profile_name: str,
                    ) -> dict[str, dict[str, Any]]:
        mj = out / folder / "metrics.json"
        if reuse and mj.is_file():  # the reused folder is carried into the new DIR by output_folder(keep_others=True)
            return dict(json.loads(mj.read_text(encoding="utf-8")))
        with contextlib.ExitStack() as stack:
            log = stack.enter_context(open(os.devnull, "w")) if quiet else sys.stdout
            if not quiet:
                print(f"{label}:", flush=True)
            robot_params, robot_motor, source = params, motor, "the parameters given"
            robot = profile_robot(prof) if params is None else None
            if robot is not None:
                robot_params, robot_motor, _ = load_robot(robot)
                source = f"{prof.robot} (the profile's robot)"
            kw: dict[str, Any] = {} if robot_params is None and robot_motor is None else {
                "params_source": source, "motor": robot_motor}
            return run_experiments(list(SCENARIO_IDS), dest / folder, prof.settings, robot_params,
                                   gains_source=gains_source, log=log, profile_name=profile_name, **kw)

    results: dict[str, tuple[Profile, dict[str, dict[str, Any]]]] = {}
    for name in PROFILES:
        prof = load_profile(name)
        results[name] = (prof, run_or_read(name, prof, f"profile {name}", f"profile {name}", name))
    # the recommended profile once more, with its LQR in place of the cascade
    prof = load_profile("recommended").replace_settings(controller="lqr")
    results[LQR_RUN] = (prof, run_or_read(LQR_RUN, prof, "profile recommended with its LQR",
                                          "profile recommended's [lqr] (the LQR)", "recommended (LQR)"))
    return results


def _cell(e: dict[str, Any] | None, plot: str | None = None) -> str:
    """One profile's cell of a run; ``plot``: the link to the run's estimates figure, shown
    where the loops read estimates."""
    if e is None:
        return "not run"
    m = e["metrics"]
    parts = [e["message"].split(" (")[0]]
    keys = ("max_abs_alpha_rad", "settling_time_s", "max_abs_yaw_rate_error_rad_s", "recovery_time_s",
            "arrival_time_s", "final_distance_m", "final_speed_m_s", "mean_distance_m",
            "yaw_setpoint_crossings", "yaw_setpoint_continuous", "max_torque_Nm", "min_normal_load_N",
            "max_current_A", "max_voltage_V", "pitch_estimate_rms_error_rad", "max_abs_pitch_estimate_error_rad",
            "speed_estimate_rms_error_m_s", "command_noise_rms_Nm", "command_noise_rms_V")
    for k in keys:
        if k in m and m[k] is not None:
            v = m[k]
            parts.append(f"{k} {('yes' if v else 'no') if isinstance(v, bool) else f'{v:.4g}'}")
    flags = [w for w, k in (("a wheel slips", "wheel_slipped"), ("a wheel lifts", "wheel_lifted")) if m.get(k)]
    parts.append("; ".join(flags) if flags else "no wheel slips or lifts")
    if "pitch_estimate_rms_error_rad" in m and plot is not None:
        parts.append(f"[estimates against the truth]({plot})")
    return "; ".join(parts).replace("|", "\\|")


def _holds(e: dict[str, Any]) -> bool:
    return e["verdict"].startswith("yes") and not e["fell"]


def _summary(results: dict[str, tuple[Profile, dict[str, dict[str, Any]]]], params: Params) -> list[str]:
    """The summary bullets; every number is computed here from ``params`` and the profiles."""
    paper_prof, paper = results["paper"]
    rec_prof, rec = results["recommended"]
    p, pl, d = params, paper_prof.settings.planner, paper_prof.settings.disturbances
    lines: list[str] = []
    fell = [r for r, e in paper.items() if e["fell"]]
    upright = [r for r, e in paper.items() if not e["fell"]]
    lines.append(
        f"- **With the paper's own settings** (Table 1 gains, {pl.v_far:g} m/s, no limits; seed "
        f"{paper_prof.settings.seed}, one run each) {len(upright)} of {len(paper)} runs stay upright "
        f"({', '.join(upright) or 'none'})" + (f"; {', '.join(fell)} fall or diverge" if fell else "") + ". "
        "On the correctly derived model Table 1's velocity-loop gains do not stabilize the cascade "
        "(closed-loop pole in the right half plane, `python -m twddr_gen.tune`), and its yaw-rate gains "
        f"are unstable when sampled at {paper_prof.settings.sample_time_s * 1e3:g} ms, so every run that "
        "closes those loops fails; only the pitch loop of Table 1 works, which is why 7.1 (pitch loop "
        "alone) survives.")
    hold_torque = 2.0 * p.c * pl.v_far / p.r
    brake = pl.v_far ** 2 / (2.0 * pl.rho_x)
    lean = rec_prof.settings.actuator.alpha_ref_max_rad or 0.1
    sideways = pl.v_far * pl.k_b_theta
    lift = p.g * (0.5 * p.d) / (p.r + p.L)
    lines.append(
        f"- **The paper's planner settings are not physical** for this robot whatever the gains: holding "
        f"{pl.v_far:g} m/s against c = {p.c:g} N m s/rad per wheel takes 2 c v / r = {hold_torque:.3g} N m "
        f"of motor torque; stopping from {pl.v_far:g} m/s within rho_x = {pl.rho_x:g} m needs about "
        f"{brake:.3g} m/s^2 of braking (leaning {lean:g} rad holds about g tan {lean:g} = "
        f"{p.g * math.tan(lean):.2g} m/s^2); {pl.v_far:g} m/s at {pl.k_b_theta:.3g} rad/s of yaw rate is "
        f"{sideways:.3g} m/s^2 sideways, while a wheel lifts at about g (d/2)/(r + L) = {lift:.3g} m/s^2.")
    ok = [r for r, e in rec.items() if not e["fell"]]
    held = [r for r, e in rec.items() if e["metrics"].get("target_held")]
    s = rec_prof.settings
    dist = [r for r, e in rec.items() if e["metrics"].get("wheel_slipped") or e["metrics"].get("wheel_lifted")]
    lim = s.actuator.torque_limit_Nm
    limit_text = ("no torque limit" if lim is None else
                  f"torque limit {lim:g} N m per wheel, so v_max = tau_max r / c = {lim * p.r / p.c:.3g} m/s"
                  if p.c > 0 else f"torque limit {lim:g} N m per wheel")
    lines.append(
        f"- **With the `recommended` profile** ({limit_text}; v_far {s.planner.v_far:g} m/s; braking, "
        f"heading and lateral-acceleration limits; gains designed by the tuner"
        + (" for the robot's uncertainty" if rec_prof.tune.get("robust") else "")
        + ("; the velocity loop closed at v_ref = 0 in 7.1 and 7.2 (the paper leaves it open)"
           if s.disturbances.velocity_loop else "")
        + f"; seed {s.seed}, one run "
        f"each) {len(ok)} of {len(rec)} runs stay upright; stationary targets held (<= 0.1 m, <= 0.05 m/s "
        f"at the end): {', '.join(held) or 'none'}; the moving target is pursued with a continuous yaw "
        "set point. So for this seed what Section 7 sets out to show, balance under impulses, reaching "
        "and holding targets and pursuit through +-pi, "
        + ("holds on the correct model once the set points stay within what this robot's motors "
           "and ground contact can deliver (the limits above). One seed is not a verdict: how often the "
           "profile fails over other seeds and uncertain parameters takes a study of many runs."
           if len(ok) == len(rec) else
           f"holds on the correct model only in part: {', '.join(r for r in rec if r not in ok)} fall "
           "even within those limits."))
    if dist:
        static_load = 0.5 * (p.m + 2.0 * p.M) * p.g
        need = d.torque_max_Nm / (0.5 * p.d)
        lines.append(
            f"- Under the paper's disturbance magnitudes ({d.force_max_N:g} N, {d.torque_max_Nm:g} N m) a wheel "
            f"slips or lifts in {', '.join(dist)} even with the recommended profile: a {d.torque_max_Nm:g} N m "
            f"yaw-torque impulse needs {d.torque_max_Nm:g} / (d/2) = {need:.3g} N of differential traction "
            f"(F_R - F_L), about {need / (2.0 * s.mu * static_load):.2g} times the 2 mu N = "
            f"{2.0 * s.mu * static_load:.3g} N that mu = {s.mu:g} and the {static_load:.3g} N static load per "
            "wheel give. The rigid model keeps rolling; a real robot would skid there.")
    if "realistic" in results:
        lines += _realistic_summary(*results["realistic"])
    claims = [r for r, e in paper.items() if _holds(e)]
    lines.append(f"- Runs whose paper claim the `paper` profile reproduces: {', '.join(claims) or 'none'}; "
                 f"the `recommended` profile: {', '.join(r for r, e in rec.items() if _holds(e)) or 'none'}.")
    return lines


def _realistic_summary(prof: Profile, runs: dict[str, dict[str, Any]]) -> list[str]:
    """The bullet of the ``realistic`` profile: outcome, peak currents and voltages, from its runs."""
    ok = [r for r, e in runs.items() if not e["fell"]]
    cur = {r: e["metrics"].get("max_current_A") for r, e in runs.items()}
    vol = [e["metrics"].get("max_voltage_V") for e in runs.values()]
    known = {r: c for r, c in cur.items() if c is not None}
    text = (f"- **With the `realistic` profile** (robot `{prof.robot or 'Table 1'}`: DC motors driven by voltages, "
            "gains designed by the tuner on the motor-driven plant"
            + ("; the velocity loop closed at v_ref = 0 in 7.1 and 7.2" if prof.settings.disturbances.velocity_loop
               else "") + f"; seed {prof.settings.seed}) {len(ok)} of {len(runs)} runs stay upright")
    if known:
        worst = max(known, key=lambda r: known[r])
        text += (f"; the largest armature current is {known[worst]:.3g} A ({worst}), the largest voltage "
                 f"{max(v for v in vol if v is not None):.3g} V")
    else:
        text += " (run without motors: no currents recorded)"
    return [text + "."]


#: Where ``make demo`` puts each profile's short study (``out/robust/<profile>/summary.json``).
STUDY_FOLDER = "robust"


def read_studies(out_dir: str | Path) -> dict[str, dict[str, Any]]:
    """The study summaries found under ``out_dir/robust/<profile>/summary.json``."""
    found = {}
    for name in PROFILES + (LQR_RUN,):
        f = Path(out_dir) / STUDY_FOLDER / name / "summary.json"
        if f.is_file():
            found[name] = json.loads(f.read_text(encoding="utf-8"))
    return found


#: Where ``make demo`` puts each profile's runs with contacts (``out/mujoco/<profile>/metrics.json``).
CONTACT_FOLDER = "mujoco"


def read_contact_runs(out_dir: str | Path) -> dict[str, dict[str, dict[str, Any]]]:
    """The runs with contacts found under ``out_dir/mujoco/<profile>/metrics.json``."""
    found = {}
    for name in PROFILES:
        f = Path(out_dir) / CONTACT_FOLDER / name / "metrics.json"
        if f.is_file():
            found[name] = json.loads(f.read_text(encoding="utf-8"))
    return found


def _word(e: dict[str, Any]) -> str:
    """The verdict's first word (yes, partly, no, or "(no claim)" runs: upright / fell)."""
    if e["verdict"].startswith("("):
        return "fell" if e["fell"] else "upright"
    return e["verdict"].split(":")[0]


def _changes(rolling: dict[str, Any] | None, contacts: dict[str, Any] | None) -> bool:
    return rolling is not None and contacts is not None and (
        rolling["fell"] != contacts["fell"] or _word(rolling) != _word(contacts))


def _contact_cell(e: dict[str, Any] | None, rolling: dict[str, Any] | None) -> str:
    if e is None:
        return "not run with contacts"
    m = e["metrics"]
    parts = [("**changes**: " if _changes(rolling, e) else "") + e["verdict"]]
    slip = m.get("max_slip_speed_m_s")
    if slip is not None:
        parts.append(f"max slip {slip:.3g} m/s" + (" (skids)" if m.get("wheel_slipped") else ""))
    roll = m.get("max_abs_roll_rad")
    if roll is not None:
        parts.append(f"max roll {roll:.3g} rad")
    if m.get("wheel_lifted"):
        parts.append(f"a wheel lifts (a tyre {m.get('max_tyre_lift_m', float('nan')):.3g} m up)")
    return "; ".join(parts).replace("|", "\\|")


def _contact_summary(results: dict[str, tuple[Profile, dict[str, dict[str, Any]]]],
                     contacts: dict[str, dict[str, dict[str, Any]]]) -> list[str]:
    if not contacts:
        return []
    parts = []
    for name, runs in contacts.items():
        rolling = results[name][1] if name in results else {}
        changed = [f"{rid} ({_word(rolling[rid])} -> {_word(e)}"
                   + (f", {e['message'].split(' (')[0]}" if e["fell"] else "")
                   + (f", max slip {e['metrics']['max_slip_speed_m_s']:.3g} m/s"
                      if e["metrics"].get("wheel_slipped") else "")
                   + (f", a tyre {e['metrics'].get('max_tyre_lift_m', float('nan')):.3g} m up"
                      if e["metrics"].get("wheel_lifted") else "") + ")"
                   for rid, e in runs.items() if rid in rolling and _changes(rolling[rid], e)]
        same = [rid for rid, e in runs.items() if rid in rolling and not _changes(rolling[rid], e)]
        skids = [f"{rid} ({e['metrics']['max_slip_speed_m_s']:.3g} m/s)" for rid, e in runs.items()
                 if rid in rolling and rolling[rid]["metrics"].get("wheel_slipped")
                 and e["metrics"].get("wheel_slipped") and not e["fell"] and not _changes(rolling[rid], e)]
        parts.append(f"`{name}`: " + (f"changes in {'; '.join(changed)}" if changed else "no verdict changes")
                     + (f"; the same in {', '.join(same)}" if same else "")
                     + (f", though where the rolling model flagged slip the wheels do skid: {', '.join(skids)}"
                        if skids else ""))
    return [
        "- **With contacts** (the same runs on the MuJoCo model of the robot, `--plant mujoco`: wheels that "
        "can skid and lift, a body that can roll over; columns \"with contacts\" below) the verdicts change "
        "where the rolling model needed more friction than the ground gives: " + ". ".join(parts) + "."]


def _study_cell(summary: dict[str, Any] | None, rid: str) -> str:
    if summary is None or rid not in summary:
        return "-"
    e = summary[rid]
    parts = []
    for key, label in (("upright_rate", "upright"), ("valid_rate", "valid"), ("held_rate", "held")):
        if key in e:
            lo, hi = e[key.replace("_rate", "_ci95")]
            parts.append(f"{label} {100 * e[key]:.0f} % [{100 * lo:.0f}, {100 * hi:.0f}]")
    return f"{'; '.join(parts)} of {e['runs']}"


def _rates_section(studies: dict[str, dict[str, Any]], order: list[str]) -> list[str]:
    if not studies:
        return ["", "## Rates over many runs", "",
                "One seed is not a result: `python -m twddr_gen.robust --out out/robust/<profile>` (as `make demo` "
                "does) gives the rates, and this report shows them beside the single runs.", ""]
    lines = ["", "## Rates over many runs (`python -m twddr_gen.robust`)", "",
             "The single runs above are seed 0 at the nominal robot. Over many disturbance seeds and sampled "
             "robots, with 95 % Wilson intervals (`valid`: no wheel lifts or slips anywhere in the run):", "",
             "| run | " + " | ".join(f"`{n}` profile" for n in studies) + " |",
             "|---|" + "---|" * len(studies)]
    for rid in order:
        lines.append(f"| {rid} | " + " | ".join(_study_cell(s, rid) for s in studies.values()) + " |")
    for name, s in studies.items():
        st = s.get("study", {})
        lines.append("")
        lines.append(f"`{name}`: {st.get('runs_per_scenario', '?')} runs per scenario, study seed {st.get('seed', '?')}, "
                     f"uncertainty: {st.get('uncertainty', '?')} (`{STUDY_FOLDER}/{name}/report.md`).")
    return lines + [""]


def format_side_by_side(results: dict[str, tuple[Profile, dict[str, dict[str, Any]]]],
                        params: Params = DEFAULT, studies: dict[str, dict[str, Any]] | None = None,
                        contacts: dict[str, dict[str, dict[str, Any]]] | None = None) -> str:
    """The text of ``out/metrics.md`` (module docstring)."""
    paper = results["paper"][1]
    rec = results["recommended"][1]
    real = results["realistic"][1] if "realistic" in results else {}
    contacts = contacts or {}
    c_paper, c_rec, c_real = contacts.get("paper", {}), contacts.get("recommended", {}), contacts.get("realistic", {})
    lines = ["# Section 7: the paper's claims, the `paper`, `recommended` and `realistic` profiles", "",
             "Each profile's own report, plots and metrics.json: [paper/metrics.md](paper/metrics.md), "
             "[recommended/metrics.md](recommended/metrics.md), [realistic/metrics.md](realistic/metrics.md). "
             "Same derived model; `paper` and `recommended` on the same robot "
             f"({'Table 1, r = 0.05 m' if params == DEFAULT else 'the parameters given'}), `realistic` on its own "
             "(`[profile] robot`: Table 1's body on geared DC motors, voltage-limited); the profiles "
             "differ in gains, planner, limits and run lengths "
             "(`twddr_gen/data/profiles/`).", "", "## Summary", ""]
    lines += _summary(results, params)
    lines += _contact_summary(results, contacts)
    lines += ["", "## Per run", "",
              "| run | paper's figure | paper's claim | `paper` profile | agrees? | `paper` with contacts (MuJoCo) | "
              "`recommended` profile | agrees? | `recommended` with contacts (MuJoCo) | `realistic` profile "
              "(motor-driven) | agrees? | `realistic` with contacts (MuJoCo) |",
              "|---|---|---|---|---|---|---|---|---|---|---|---|"]
    order = list(dict.fromkeys(list(paper) + list(rec)))
    for rid in order:
        e_p, e_r = paper.get(rid), rec.get(rid)
        e = e_p or e_r
        assert e is not None
        lines.append(f"| {rid} | {e['paper_figure'] or '-'} | {e['paper_claim']} | {_cell(e_p)} | "
                     f"{e_p['verdict'] if e_p else '-'} | {_contact_cell(c_paper.get(rid), e_p)} | {_cell(e_r)} | "
                     f"{e_r['verdict'] if e_r else '-'} | {_contact_cell(c_rec.get(rid), e_r)} | "
                     f"{_cell(real.get(rid), f'realistic/{rid}_estimates.png')} | "
                     f"{real[rid]['verdict'] if rid in real else '-'} | "
                     f"{_contact_cell(c_real.get(rid), real.get(rid)) if rid in real else '-'} |")
    lines += ["", "Definitions as in `twddr_gen.closedloop.metrics`: settling and recovery use a 2 % band of each "
              "pulse's peak held until the next pulse; a stationary target is held when the run ends within "
              "0.1 m of it at <= 0.05 m/s; a wheel slips where the horizontal force it needs exceeds mu times "
              "its derived normal load, and lifts where that load is below zero. With contacts (MuJoCo, "
              "`twddr_gen.closedloop.contact`): a wheel skids where its contact point slides faster than 0.01 m/s, "
              "lifts where its tyre is more than 1 cm up, and a fall includes rolling over.", ""]
    lines += _rates_section(studies or {}, order)
    lines += _lqr_section(results, studies or {}, order)
    return "\n".join(lines)


def _lqr_section(results: dict[str, tuple[Profile, dict[str, dict[str, Any]]]], studies: dict[str, dict[str, Any]],
                 order: list[str]) -> list[str]:
    """The ``recommended`` profile with its PID cascade and with its LQR, side by side."""
    if LQR_RUN not in results:
        return []
    pid, lqr = results["recommended"][1], results[LQR_RUN][1]
    lines = ["## The `recommended` profile: PID cascade and LQR side by side", "",
             "The same profile (limits, planner, disturbances, seed) with the cascade of Fig. 9 and with the LQR "
             "of its `[lqr]` table (`python -m twddr_gen.tune --method lqr`, `--controller lqr`; "
             "[recommended-lqr/metrics.md](recommended-lqr/metrics.md)).", "",
             "| run | PID cascade | agrees? | LQR | agrees? |", "|---|---|---|---|---|"]
    for rid in order:
        a, b = pid.get(rid), lqr.get(rid)
        lines.append(f"| {rid} | {_cell(a)} | {a['verdict'] if a else '-'} | {_cell(b)} | "
                     f"{b['verdict'] if b else '-'} |")
    if "recommended" in studies and LQR_RUN in studies:
        lines += ["", "Over many runs (the same seeds and sampled robots for both; 95 % Wilson intervals):", "",
                  "| run | PID cascade | LQR |", "|---|---|---|"]
        for rid in order:
            if rid in studies["recommended"] or rid in studies[LQR_RUN]:
                lines.append(f"| {rid} | {_study_cell(studies['recommended'], rid)} | "
                             f"{_study_cell(studies[LQR_RUN], rid)} |")
    return lines + [""]


@command(PROG)
def main(argv: Sequence[str] | None = None) -> int:
    """Entry point; returns the exit code."""
    p = Parser(prog=PROG, description="Section 7 with the paper, recommended and realistic profiles side by side.")
    p.add_argument("--out", default="out", metavar="DIR", help="output folder (default out)")
    p.add_argument("--reuse", action="store_true", help="read existing DIR/<profile>/metrics.json")
    p.add_argument("--params", metavar="F", help="robot parameter TOML file for every profile (default: each "
                   "profile's [profile] robot, else Table 1, r = 0.05 m)")
    p.add_argument("--quiet", action="store_true", help="no progress lines")
    try:
        args = p.parse_args(argv)
        params, motor, _ = load_robot(args.params) if args.params else (None, None, [])
        out = Path(args.out)
        try:
            check_output_folder(out)
        except OutputError as exc:
            raise UsageError(f"--out {exc}") from None
    except TwddrError as exc:
        return fail(PROG, str(exc))
    with output_folder(out, keep_others=True) as tmp:
        results = run_profiles(out, params, reuse=args.reuse, quiet=args.quiet, write_dir=tmp, motor=motor)
        (tmp / "metrics.md").write_text(format_side_by_side(results, params or DEFAULT, read_studies(out),
                                                            read_contact_runs(out)), encoding="utf-8")
    print(f"wrote {out / 'metrics.md'} and " + ", ".join(f"{out / n}/" for n in PROFILES + (LQR_RUN,)))
    return 0

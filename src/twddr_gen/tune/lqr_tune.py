"""``python -m twddr_gen.tune --method lqr``: the LQR design, its report beside the PID cascade's, its files.

Writes into the output folder (all or nothing, :func:`twddr_gen.core.output.output_folder`):

``lqr.json``
    :func:`twddr_gen.linear.lqr.lqr_json`: ``states``, ``inputs``, ``sample_time_s``, ``A_d``,
    ``B_d``, ``Q``, ``R``, ``K`` (u = -K x), ``closed_loop_eigenvalues``.
``gains.toml``
    The ``[lqr]`` table (:func:`twddr_gen.config.gains.write_lqr_gains`), which
    ``python -m twddr_gen.simulate --gains F --controller lqr`` reads.
``profile.toml``
    The profile with its ``[lqr]`` replaced by the design (the shipped ``recommended`` holds it).
``report.md``, ``lqr_steps.png``
    Closed-loop eigenvalues, the gain, the margins at the plant input (each input broken in
    turn, disk margins), the speed and yaw-rate step responses, the same for the profile's PID
    cascade beside it, and a check on the nonlinear model (7.1, 7.3a with both controllers).
"""

from __future__ import annotations

import json
import math
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Callable

import numpy as np

from ..core.output import output_folder
from ..config.gains import write_lqr_gains
from ..config.profiles import Profile, write_profile
from ..config.settings import SimSettings
from ..controllers.lqr import LQR_STATES
from ..linear.estimation import kalman_for
from ..linear.lqr import (ControllerAnalysis, LQRDesign, analyse_controller, cascade_controller, design_lqr,
                          lqr_controller, lqr_json, plant_model)
from ..model import model_id
from ..params import Motor, Params
from ..closedloop.metrics import compute_metrics
from ..closedloop.scenarios import build_scenario, run_scenario
from .input_loop_report import input_loop_rows, input_loop_section, plot_input_loops

__all__ = ["LQRTuneResult", "run_lqr_tune", "write_lqr_outputs", "NONLINEAR_CHECKS"]

#: The runs of the report's nonlinear check, with both controllers.
NONLINEAR_CHECKS: tuple[str, ...] = ("7.1", "7.3a")


@dataclass(frozen=True)
class LQRTuneResult:
    """What the LQR tuning computed."""

    design: LQRDesign
    lqr: ControllerAnalysis
    pid: ControllerAnalysis
    params: Params
    params_source: str
    motor: Motor | None
    settings: SimSettings
    profile_name: str
    checks: list[tuple[str, str, dict]]  #: (run, controller, metrics.json entry)
    seconds: float


def run_lqr_tune(params: Params, settings: SimSettings, profile_name: str, params_source: str,
                 motor: Motor | None = None, progress: Callable[[str], None] | None = None) -> LQRTuneResult:
    """Design the LQR for ``settings`` (its ``lqr.limits``, sample time and torque limit) on ``params``
    (through ``motor``), analyse it and the profile's PID cascade on the same plant, run the nonlinear checks.

    Raises
    ------
    twddr_gen.linear.loops.LoopPlantError
        The design model is not stabilizable.
    """
    say = progress or (lambda line: None)
    t0 = time.perf_counter()
    ts = settings.sample_time_s
    design = design_lqr(params, settings.lqr.limits, ts, motor, settings.actuator.torque_limit_Nm,
                        (settings.lqr.v_setpoint_weight, settings.lqr.theta_dot_setpoint_weight))
    rho = float(np.max(np.abs(design.eigenvalues)))
    say(f"LQR designed with control.dlqr at T_s = {ts:g} s on the "
        + ("torque" if motor is None else "motor-driven (voltage)") + f" model: largest |z| = {rho:.6f}")
    Phi, Gamma, _ = plant_model(params, ts, motor)
    lqr = analyse_controller(lqr_controller(design.gains), Phi, Gamma, "LQR")
    # the cascade commands torques; through a motor it sees the plant behind the inverted motor law
    Phi_t, Gamma_t, _ = plant_model(params, ts, motor, driven=True)
    pid = analyse_controller(cascade_controller(settings.gains, ts), Phi_t, Gamma_t, "PID cascade")
    say("loops at the plant input analysed: LQR disk margin "
        + ", ".join(f"{m.input} {m.disk_margin:.3g}" for m in lqr.margins)
        + "; PID cascade " + ", ".join(f"{m.input} {m.disk_margin:.3g}" for m in pid.margins))
    checks = []
    for rid in NONLINEAR_CHECKS:
        for label, s in (("LQR", settings.replace(controller="lqr", lqr=design.gains)),
                         ("PID", settings.replace(controller="pid"))):
            sc = build_scenario(rid, s)
            traj = run_scenario(sc, s, params, motor=motor, kalman=kalman_for(s, params, motor))
            checks.append((rid, label, compute_metrics(sc, traj, s)))
    say("nonlinear checks " + ", ".join(NONLINEAR_CHECKS) + " with both controllers done")
    return LQRTuneResult(design, lqr, pid, params, params_source, motor, settings, profile_name, checks,
                         time.perf_counter() - t0)


def _f(x: float | None, digits: int = 3) -> str:
    if x is None or (isinstance(x, float) and math.isnan(x)):
        return "-"
    if isinstance(x, float) and math.isinf(x):
        return "inf"
    return f"{x:.{digits}g}"


def _margin_rows(a: ControllerAnalysis) -> list[str]:
    rows = []
    for m in a.margins:
        gm = "none" if not (m.phase_crossover_rad_s > 0) else (
            f"{m.gain_margin_db:.1f} dB at {m.phase_crossover_rad_s:.3g} rad/s"
            + (" (gain reduction)" if m.gain_margin < 1 else ""))
        rows.append(f"| {a.label} | {m.input} | {gm} | {m.phase_margin_deg:.1f} deg at "
                    f"{m.gain_crossover_rad_s:.3g} rad/s | {m.disk_margin:.3f} | +-{m.disk_gain_margin_db:.1f} dB, "
                    f"+-{m.disk_phase_margin_deg:.1f} deg |")
    rows.append(f"| {a.label} | both at once (lower bound) | - | - | {a.mimo_disk_margin:.3f} | "
                f"+-{a.mimo_disk_gain_margin_db:.1f} dB, +-{a.mimo_disk_phase_margin_deg:.1f} deg |")
    return rows


def _poles(a: np.ndarray, ts: float) -> str:
    """Discrete eigenvalues as s = ln(z)/T_s, sorted by real part (z = 0, a one-sample state, said so)."""
    z = np.asarray(a, dtype=complex)
    zero = int(np.sum(np.abs(z) < 1e-12))
    s = np.log(z[np.abs(z) >= 1e-12]) / ts
    s = s[np.argsort(s.real)]
    text = ", ".join(f"{x.real:.4g}" + (f" {'+' if x.imag >= 0 else '-'} {abs(x.imag):.3g}j" if abs(x.imag) > 1e-9
                                         else "") for x in s)
    return text + (f"; and {zero} at z = 0 (one-sample states: the PIDs' previous measurements)" if zero else "")


def lqr_report_section(r: LQRTuneResult) -> str:
    """The markdown of the LQR report (also a section of a PID report)."""
    d = r.design
    ts = d.sample_time_s
    unit = d.input_unit
    lim = d.limits
    inputs = ", ".join(d.inputs)
    krows = ["| input | " + " | ".join(LQR_STATES) + " |", "|---|" + "---|" * len(LQR_STATES)]
    krows += [f"| {name} | " + " | ".join(f"{k:.4g}" for k in row) + " |" for name, row in zip(d.inputs, d.K)]
    step_rows = ["| controller | step | rise [s] | settling (2 %) [s] | overshoot [%] | undershoot [%] |",
                 "|---|---|---|---|---|---|"]
    for a in (r.lqr, r.pid):
        for what, m in (("speed v_sp 0 -> 1 m/s", a.speed_metrics), ("yaw rate 0 -> 1 rad/s", a.yaw_rate_metrics)):
            step_rows.append(f"| {a.label} | {what} | {_f(m.rise_time)} | {_f(m.settling_time)} | "
                             f"{_f(m.overshoot)} | {_f(m.undershoot)} |")
    check_rows = ["| run | controller | result | max \\|alpha\\| [rad] | final distance [m] | max \\|tau\\| [N m] | "
                  "wheel slipped | wheel lifted |", "|---|---|---|---|---|---|---|---|"]
    for rid, label, entry in r.checks:
        m = entry["metrics"]
        check_rows.append(f"| {rid} | {label} | {entry['message']} | {_f(m['max_abs_alpha_rad'])} | "
                          f"{_f(m.get('final_distance_m'))} | {_f(m['max_torque_Nm'])} | "
                          f"{'yes' if m['wheel_slipped'] else 'no'} | {'yes' if m['wheel_lifted'] else 'no'} |")
    plant = ("`model.linear_system()` (inputs tau_L, tau_R)" if r.motor is None else
             "`model.motor_linear_system()` (inputs V_L, V_R: the LQR commands the voltages; the cascade is "
             "analysed on `model.driven_linear_system()`, the plant behind the inverted motor law it commands "
             "torques through)")
    lines = [
        f"Discrete LQR (`control.dlqr`) at T_s = {ts:g} s on the zero-order-hold discretization of {plant}, "
        f"states {', '.join(d.states[:4])} and the integrals of the speed and yaw-rate errors "
        "(`twddr_gen.linear.lqr`; x, y, theta are not fed back: the set points are a speed and a yaw rate, and y "
        f"is not controllable). Robot: {r.params_source}; profile `{r.profile_name}`.",
        "",
        "Bryson's weights, Q = diag(1/x_max^2), R = diag(1/u_max^2), from the profile's `[lqr.limits]`: "
        f"lean {lim.alpha_max_rad:g} rad, lean rate {lim.alpha_dot_max_rad_s:g} rad/s, speed error "
        f"{lim.v_error_max_m_s:g} m/s, yaw-rate error {lim.theta_dot_error_max_rad_s:g} rad/s, speed-error integral "
        f"{lim.v_error_integral_max_m:g} m, yaw-rate-error integral {lim.theta_dot_error_integral_max_rad:g} rad, "
        f"input {d.input_max:g} {unit} ({inputs}).",
        "",
        "### Gain (u = -K x)",
        "",
        *krows,
        "",
        "### Closed-loop eigenvalues (as s = ln(z)/T_s [1/s])",
        "",
        f"- LQR (`control.dlqr`; largest |z| = {np.max(np.abs(d.eigenvalues)):.6f}): {_poles(d.eigenvalues, ts)}",
        f"- PID cascade of the profile (largest |z| = {np.max(np.abs(r.pid.eigenvalues)):.6f}, "
        f"{'stable' if r.pid.stable else 'UNSTABLE'}): {_poles(r.pid.eigenvalues, ts)}",
        "",
        "### Margins at the plant input",
        "",
        "Each input broken in turn with the other closed (`control.stability_margins`; a gain margin below 0 dB "
        "is a gain-reduction margin; none where the phase never crosses -180 deg) and its disk margin "
        "(`control.disk_margins`, balanced, skew 0: the gain and phase variations that may act together). Both "
        "inputs at once: a lower bound of the two-loop disk margin, 1 / max sigma_max((S - T)/2) of the 2x2 loop "
        "at the plant input (python-control's MIMO `disk_margins` needs slycot, not installed).",
        "",
        "| controller | loop broken at | gain margin | phase margin | disk margin alpha | disk gain, phase |",
        "|---|---|---|---|---|---|",
        *_margin_rows(r.lqr),
        *_margin_rows(r.pid),
        "",
        "### Step responses on the closed linear loop (`lqr_steps.png`)",
        "",
        "The speed's undershoot is the non-minimum-phase start: the wheels roll back first to lean the body "
        "forward. (In the simulator the set point is slew-limited where the profile says so; here it is a step.)",
        "",
        *step_rows,
        "",
        "### On the nonlinear model",
        "",
        f"The profile's settings (limits, seed {r.settings.seed}, run lengths) with each controller "
        "(`twddr_gen.closedloop.scenarios.run_scenario`):",
        "",
        *check_rows,
        "",
    ]
    return "\n".join(lines)


def _plot_steps(r: LQRTuneResult, path: Path) -> None:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 2, figsize=(10, 3.6), constrained_layout=True)
    for a, style in ((r.lqr, "-"), (r.pid, "--")):
        axes[0].plot(a.t, a.speed_step, style, label=a.label)
        axes[1].plot(a.t, a.yaw_rate_step, style, label=a.label)
    axes[0].set(xlabel="t [s]", ylabel=r"$v$ [m/s]", title=r"speed after a 1 m/s step of $v_{sp}$")
    axes[1].set(xlabel="t [s]", ylabel=r"$\dot\theta$ [rad/s]", title=r"yaw rate after a 1 rad/s step")
    axes[1].set_xlim(0, 3)
    for ax in axes:
        ax.grid(True, alpha=0.3)
        ax.legend()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def write_lqr_outputs(r: LQRTuneResult, out_dir: str | Path, command: str, profile: Profile | None = None
                      ) -> Path:
    """Write ``lqr.json``, ``gains.toml``, ``report.md``, ``lqr_steps.png``, ``lqr_loop_at_input.png``
    (and ``profile.toml``), all or nothing."""
    out_dir = Path(out_dir)
    # the LQR as the firmware runs it: with the delay, each estimator (LQG on the Kalman filter)
    rows = input_loop_rows(r.settings.gains, r.settings, r.params, r.motor, lqr=r.design.gains)
    plant_input = input_loop_section(r.settings.gains, r.settings, r.params, r.motor, rows=rows, lqr=r.design.gains)
    comment = (f"Designed by `{command}` for {r.params_source}; Bryson limits in [lqr.limits], input limit "
               f"{r.design.input_max:g} {r.design.input_unit}.")
    with output_folder(out_dir) as tmp:
        (tmp / "lqr.json").write_text(json.dumps(lqr_json(r.design), indent=2) + "\n", encoding="utf-8")
        write_lqr_gains(tmp / "gains.toml", r.design.gains, comment=comment)
        if profile is not None:
            write_profile(tmp / "profile.toml", profile, comment=comment)
        _plot_steps(r, tmp / "lqr_steps.png")
        plot_input_loops(rows, tmp / "lqr_loop_at_input.png",
                         "the LQR at the plant input, balance channel: exact states, delay, estimators")
        text = "\n".join([
            "# LQR design report (twddr-gen)", "",
            f"Command: `{command}`. Model {model_id()}. Wall time {r.seconds:.1f} s.", "",
            "## LQR beside the PID cascade", "",
            lqr_report_section(r),
            "![steps](lqr_steps.png)", "",
            f"## {plant_input.title}", "", plant_input.body,
            "![loop at the plant input](lqr_loop_at_input.png)", ""])
        (tmp / "report.md").write_text(text, encoding="utf-8")
    return out_dir

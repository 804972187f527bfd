"""Figures and the markdown report of ``python -m twddr_gen.tune``.

Extending the report: :func:`render_report` takes ``extra_sections``, a sequence of
:class:`Section` (title, markdown body), appended after the loop sections and before
the method. A later closed-loop simulation check (paper 7.1) plugs in there without
touching this module::

    result = run_tune(...)                      # twddr_gen.tune.run_tune
    write_outputs(result, out_dir, extra_sections=[Section("Experiment 7.1", body)])

Figures use matplotlib's object API with the Agg canvas (no pyplot, no display).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Sequence

import control as ct
import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from ..config.settings import SimSettings
from ..controllers.cascade import PITCH_SIGN, VELOCITY_SIGN, YAW_RATE_SIGN, LoopGains
from ..controllers.pid import PIDGains
from ..linear.analysis import DISTURBANCE_PULSES, LoopAnalysis
from ..linear.margins import frequency_grid
from ..linear.transfer import dc_limit
from ..linear.design import Design, ModelSetCheck, TargetCheck, Targets
from ..params import DEFAULT, Motor, Params
from ..closedloop.metrics import compute_metrics
from ..closedloop.scenarios import build_scenario, run_scenario

__all__ = ["Section", "TuneResult", "loop_figures", "render_report", "fmt_poles", "closed_loop_71_section"]

_LOOP_TITLES = {
    "pitch": "Pitch loop: alpha_ref -> u -> alpha",
    "velocity": "Forward velocity loop: v_ref -> alpha_ref -> v (pitch loop closed)",
    "yaw_rate": "Yaw-rate loop: theta_dot_ref -> phi -> theta_dot",
}
_STYLES = ("-", "--", ":", "-.")
_COLORS = ("tab:blue", "tab:red", "tab:green", "tab:purple")


@dataclass(frozen=True)
class Section:
    """An extra report section: a title (``##`` heading) and a markdown body."""

    title: str
    body: str


@dataclass(frozen=True)
class TuneResult:
    """Everything ``python -m twddr_gen.tune`` computed, for the report and the files.

    Attributes
    ----------
    params : Params
    params_source : str
        ``"Table 1 (defaults)"`` or the file name.
    defaulted : tuple of str
        Parameter keys the file left out (Table 1's values used).
    targets : Targets
    baseline_label : str
        ``"Table 1"`` or the gain file analysed instead.
    baseline_gains : LoopGains
    baseline : (pitch, velocity, yaw_rate) LoopAnalysis
    baseline_checks : tuple of TargetCheck
    design : Design
    seconds : dict
        Wall time per step [s].
    model_id : str
    motor : Motor or None
        The robot's DC motor (a robot file's ``[motor]`` table): the design is then on the
        plant the cascade sees through the inverted motor law; None, the torque model.
    """

    params: Params
    params_source: str
    defaulted: tuple[str, ...]
    targets: Targets
    baseline_label: str
    baseline_gains: LoopGains
    baseline: tuple[LoopAnalysis, ...]
    baseline_checks: tuple[TargetCheck, ...]
    design: Design
    seconds: dict[str, float] = field(default_factory=dict)
    model_id: str = ""
    motor: Motor | None = None


# ------------------------------------------------------------------------------ helpers
def _f(x: float | None, digits: int = 3) -> str:
    if x is None:
        return "-"
    if isinstance(x, (float, np.floating)):
        if math.isnan(x):
            return "-"
        if math.isinf(x):
            return "inf" if x > 0 else "-inf"
    return f"{x:.{digits}g}"


def fmt_poles(poles: np.ndarray, digits: int = 3) -> str:
    """Closed-loop poles, one of each conjugate pair as ``a±bj``, slowest last."""
    out = []
    for p in sorted(np.asarray(poles, complex), key=lambda z: (-abs(z.real), -abs(z.imag))):
        if p.imag < -1e-9 * max(1.0, abs(p)):
            continue
        if abs(p.imag) <= 1e-9 * max(1.0, abs(p)):
            out.append(_f(p.real, digits))
        else:
            out.append(f"{_f(p.real, digits)}±{_f(abs(p.imag), digits)}j")
    return ", ".join(out)


def _cell(text: str) -> str:
    """A markdown table cell: pipes escaped."""
    return str(text).replace("|", "\\|")


def _table_row(cells: Sequence[str]) -> str:
    return "| " + " | ".join(_cell(c) for c in cells) + " |"


def _radius(x: float) -> str:
    return f"{x:.4f}" if x < 10 else _f(x)


def _margin_cells(a: LoopAnalysis, sampled: bool = False) -> list[str]:
    if not a.stable:
        return ["-", "-", "-", "-", "-"]
    m = a.margins_sampled if sampled else a.margins
    if sampled and not m.valid:
        return ["n/a", "n/a", "n/a: |L| >= 1 at pi/T_s", "-", "n/a"]
    up = f"{_f(m.gm_up_db)} @ {_f(m.w_gm_up)}" if math.isfinite(m.gm_up) else "none (inf)"
    down = f"{_f(m.gm_down_db)} @ {_f(m.w_gm_down)}" if m.gm_down is not None else "none"
    pm = f"{_f(m.pm)} @ {_f(m.w_pm)}" if m.gain_crossovers else "none"
    wc = ", ".join(_f(w) for w in m.gain_crossovers) or "-"
    return [up, down, pm, wc, _f(m.ms)]


def _row(a: LoopAnalysis) -> str:
    g = a.gains
    stab = ("yes" if a.stable else "**no**") + f" (N={a.nyquist_count}, P={a.open_loop_rhp})"
    st = a.step
    step = [_f(st.rise_time), _f(st.settling_time), _f(st.overshoot)] if st else ["-", "-", "-"]
    cells = [a.loop.name, a.label, _f(g.kp, 4), _f(g.ki, 4), _f(g.kd, 4), _f(g.derivative_filter_s * 1e3),
             _f(g.setpoint_weight), stab] + _margin_cells(a) + step + [fmt_poles(a.poles), _radius(a.sampled_radius)]
    return _table_row(cells)


# ------------------------------------------------------------------------------ figures
def _save(fig: Figure, path: Path) -> None:
    FigureCanvasAgg(fig)
    fig.savefig(path, dpi=110)


def _root_locus(ax, a: LoopAnalysis, zoom: float | None) -> None:
    L = a.loop_tf
    gains = np.concatenate([np.logspace(-4, 0, 300, endpoint=False), np.logspace(0, 4, 300)])
    try:
        loci = ct.root_locus_map(L, gains=gains).loci
        ax.plot(loci.real, loci.imag, color="0.55", lw=0.9)
    except Exception:  # pragma: no cover - a locus that python-control cannot sort
        pass
    open_poles, open_zeros = a.L.poles(), a.L.zeros()
    ax.plot(open_poles.real, open_poles.imag, "x", color="k", ms=7, label="open-loop poles")
    if open_zeros.size:
        ax.plot(open_zeros.real, open_zeros.imag, "o", mfc="none", color="k", ms=7, label="open-loop zeros")
    cl = a.poles
    ax.plot(cl.real, cl.imag, "s", color="tab:red" if not a.stable else "tab:blue", ms=6,
            label="closed-loop poles (current gains)")
    ax.axvline(0.0, color="k", lw=0.6)
    ax.axhline(0.0, color="k", lw=0.6)
    pts = np.concatenate([cl, open_poles, open_zeros])
    if zoom is None:
        r = float(np.max(np.abs(pts))) * 1.15 if pts.size else 1.0
    else:
        r = zoom
    inside = pts[np.abs(pts) <= r]
    right = max(0.35 * r, 1.2 * float(np.max(inside.real))) if inside.size else 0.35 * r
    ax.set_xlim(-r, right)
    ax.set_ylim(-0.7 * r, 0.7 * r)
    ax.set_xlabel("Re s [1/s]")
    ax.set_ylabel("Im s [rad/s]")
    ax.grid(True, lw=0.3)


def _dominant_radius(a: LoopAnalysis) -> float:
    p = np.asarray(a.poles, complex)
    if p.size == 0:
        return 1.0
    slow = np.sort(np.abs(p))
    return float(max(4.0 * slow[min(len(slow) - 1, 1)], 1e-3))


def loop_figures(analyses: Sequence[LoopAnalysis], out_dir: Path, loop: str) -> dict[str, str]:
    """Root-locus, Bode and step PNGs of one loop, every gain set on the same figure.

    Returns ``{"root_locus": file name, "bode": ..., "step": ...}`` relative to ``out_dir``.
    """
    out_dir = Path(out_dir)
    files = {}
    unit_y, unit_u = analyses[0].loop.measurement_unit, analyses[0].loop.command_unit

    # root locus: one column per gain set, full view and zoom on the dominant poles
    fig = Figure(figsize=(5.2 * len(analyses), 8.0), layout="constrained")
    axes = fig.subplots(2, len(analyses), squeeze=False)
    for j, a in enumerate(analyses):
        _root_locus(axes[0, j], a, None)
        axes[0, j].set_title(f"{a.label}: root locus of L = C G (gain k from 1e-4 to 1e4)", fontsize=9)
        _root_locus(axes[1, j], a, _dominant_radius(a))
        axes[1, j].set_title(f"{a.label}: zoom on the slow closed-loop poles", fontsize=9)
    axes[0, 0].legend(fontsize=7, loc="lower left")
    fig.suptitle(_LOOP_TITLES[loop], fontsize=10)
    files["root_locus"] = f"{loop}_root_locus.png"
    _save(fig, out_dir / files["root_locus"])

    # Bode of L with margins and crossovers marked
    fig = Figure(figsize=(8.0, 6.5), layout="constrained")
    ax_m, ax_p = fig.subplots(2, 1, sharex=True)
    for j, a in enumerate(analyses):
        L = a.L
        w = frequency_grid(L, 100)
        Lw = L(1j * w)
        style, color = _STYLES[j % 4], _COLORS[j % 4]
        ax_m.semilogx(w, 20 * np.log10(np.abs(Lw)), style, color=color, label=a.label)
        ax_p.semilogx(w, np.degrees(np.unwrap(np.angle(Lw))), style, color=color, label=a.label)
        m = a.margins
        if not a.stable:
            continue
        for wc, pm in zip(m.gain_crossovers, m.phase_margins):
            ax_m.plot(wc, 0.0, "o", color=color)
            ph = float(np.degrees(np.unwrap(np.angle(L(1j * np.array([w[0], wc])))))[-1])
            ax_p.plot(wc, ph, "o", color=color)
            ax_p.annotate(f"PM {pm:.1f} deg\n@ {wc:.3g} rad/s", (wc, ph), fontsize=7, color=color,
                          xytext=(5, 5), textcoords="offset points")
        for w180, k in zip(m.phase_crossovers, m.gain_factors):
            if not (math.isfinite(w180) and w180 > 0):
                continue
            mag = 20 * math.log10(abs(complex(L(1j * w180))))
            ax_m.plot(w180, mag, "v", color=color)
            ax_m.annotate(f"GM {20 * math.log10(k):+.1f} dB\n@ {w180:.3g} rad/s", (w180, mag), fontsize=7,
                          color=color, xytext=(5, -20), textcoords="offset points")
        if m.gm_down is not None and m.w_gm_down == 0.0:
            ax_m.annotate(f"{a.label}: GM down {m.gm_down_db:.1f} dB at w = 0 (L(0) = {dc_limit(L):.3g})",
                          (w[0], 20 * math.log10(abs(dc_limit(L)))), fontsize=7, color=color,
                          xytext=(5, 8), textcoords="offset points")
    ax_m.axhline(0.0, color="k", lw=0.6)
    ax_p.axhline(-180.0, color="k", lw=0.6)
    ax_m.set_ylabel("|L(jw)| [dB]")
    ax_p.set_ylabel("arg L(jw) [deg]")
    ax_p.set_xlabel("w [rad/s]")
    ax_m.legend(fontsize=8)
    ax_m.grid(True, which="both", lw=0.3)
    ax_p.grid(True, which="both", lw=0.3)
    fig.suptitle(f"{_LOOP_TITLES[loop]}: loop transfer function (continuous)", fontsize=10)
    files["bode"] = f"{loop}_bode.png"
    _save(fig, out_dir / files["bode"])

    # closed-loop step responses
    fig = Figure(figsize=(8.0, 4.8), layout="constrained")
    ax = fig.subplots()
    shown = False
    for j, a in enumerate(analyses):
        style, color = _STYLES[j % 4], _COLORS[j % 4]
        if not a.stable or a.step is None or a.step_time.size == 0:
            ax.plot([], [], style, color=color, label=f"{a.label}: unstable, no step response")
            continue
        st = a.step
        ax.plot(a.step_time, a.step_output, style, color=color,
                label=f"{a.label}: rise {st.rise_time:.3g} s, settling {st.settling_time:.3g} s, "
                      f"overshoot {st.overshoot:.3g} %")
        ax.axhline(st.final_value, color=color, lw=0.5)
        ax.axhspan(st.final_value * 0.98, st.final_value * 1.02, color=color, alpha=0.08)
        if math.isfinite(st.settling_time):
            ax.axvline(st.settling_time, color=color, lw=0.6, ls=":")
        shown = True
    ax.set_xlabel("t [s]")
    ax.set_ylabel(f"{analyses[0].loop.measurement} [{unit_y}] per unit set-point step")
    ax.grid(True, lw=0.3)
    ax.legend(fontsize=8)
    if not shown:
        ax.text(0.5, 0.5, "no stable closed loop", transform=ax.transAxes, ha="center")
    fig.suptitle(f"{_LOOP_TITLES[loop]}\nclosed-loop unit step of {analyses[0].loop.setpoint} "
                 f"(PID derivative on the measurement; command {analyses[0].loop.command} in {unit_u})",
                 fontsize=9)
    files["step"] = f"{loop}_step.png"
    _save(fig, out_dir / files["step"])
    return files


# ------------------------------------------------------------------------------- report
_HEADER = ("| loop | gains | Kp | Ki | Kd | T_f [ms] | b | stable (Nyquist) | GM up [dB @ rad/s] | "
           "GM down [dB @ rad/s] | PM [deg @ rad/s] | crossovers [rad/s] | Ms | rise [s] | "
           "settling [s] | overshoot [%] | closed-loop poles [1/s] | sampled max \\|z\\| |")


def _checks_table(result: TuneResult) -> list[str]:
    base = {(c.loop, c.name): c for c in result.baseline_checks}
    des = {(c.loop, c.name): c for d in result.design.loops for c in d.checks}
    keys = list(dict.fromkeys(list(des) + list(base)))
    lines = [f"| loop | target | {result.baseline_label} | designed |", "|---|---|---|---|"]
    for k in keys:
        def cell(c: TargetCheck | None) -> str:
            if c is None:
                return "-"
            return ("ok: " if c.ok else "**FAIL**: ") + c.text
        lines.append(_table_row([k[0], k[1], cell(base.get(k)), cell(des.get(k))]))
    return lines


def _summary(result: TuneResult) -> list[str]:
    lines = []
    for a in result.baseline:
        if not a.stable:
            lines.append(f"- **{a.loop.name}**, {result.baseline_label} gains: **unstable** on this model "
                         f"(closed-loop poles {fmt_poles(a.poles)}; Nyquist N = {a.nyquist_count}, "
                         f"P = {a.open_loop_rhp}).")
            continue
        m = a.margins
        gm = []
        if math.isfinite(m.gm_up):
            gm.append(f"GM up {_f(m.gm_up_db)} dB")
        if m.gm_down is not None:
            gm.append(f"GM down {_f(m.gm_down_db)} dB (gain reduction)")
        extra = ""
        if a.sampled_radius >= 1.0:
            extra = f"; **unstable when sampled at {a.sample_time_s * 1e3:g} ms** (|z| = {a.sampled_radius:.3g})"
        st = a.step
        assert st is not None, "a stable loop has a step response"
        lines.append(f"- **{a.loop.name}**, {result.baseline_label} gains: stable, PM {_f(m.pm)} deg at "
                     f"{_f(m.w_pm)} rad/s, {', '.join(gm) or 'no finite GM'}, Ms {_f(m.ms)}; step: rise "
                     f"{_f(st.rise_time)} s, settling {_f(st.settling_time)} s, overshoot {_f(st.overshoot)} %"
                     f"{extra}.")
    d = result.design
    if d.met:
        lines.append("- **Designed gains meet every target** (table below).")
    else:
        lines.append("- **The design does not meet every target.** Failed (best gains found):")
        for c in d.failures():
            lines.append(f"  - {c.loop}: {c.name}: {c.text}")
    return lines


def render_report(result: TuneResult, figures: dict[str, dict[str, str]],
                  extra_sections: Sequence[Section] = (), gains_file: str = "gains.toml",
                  command: str = "python -m twddr_gen.tune") -> str:
    """The markdown text of ``report.md``.

    Parameters
    ----------
    result : TuneResult
    figures : dict
        ``{loop: {"root_locus": file, "bode": file, "step": file}}`` (:func:`loop_figures`).
    extra_sections : sequence of Section
        Appended after the loop sections (e.g. a nonlinear closed-loop check).
    gains_file : str
        Name of the written gain file.
    command : str
        The command line that produced the report.
    """
    tg = result.targets
    d = result.design
    lines = ["# twddr-gen: PID loop analysis and design", ""]
    lines += [f"Produced by `{command}`.", ""]
    src = result.params_source
    if result.defaulted and src != "Table 1 (defaults)":
        src += f" (defaulted to Table 1: {', '.join(result.defaulted)})"
    lines += [f"- Parameters: {src}. Model id `{result.model_id[:16]}`.",
              *([motor_line(result.motor)] if result.motor is not None else []),
              f"- Controller sample time T_s = {tg.sample_time_s * 1e3:g} ms (the paper gives none); derivative "
              f"filter T_f = {tg.derivative_filter_s * 1e3:g} ms for the designed gains"
              + (f" ({tg.pitch_derivative_filter_s * 1e3:g} ms for the pitch loop)"
                 if tg.pitch_derivative_filter_s is not None else "")
              + " (the paper gives none either; Table 1's gains are analysed with 5 ms). Set-point weight b of "
              f"the designed pitch PID, K_P (b r - y): {tg.pitch_setpoint_weight:g} (1 is eq. 68; b changes no "
              "margin, only the set-point path).",
              f"- Targets: PM >= {tg.pm_deg:g} deg, GM >= {tg.gm_db:g} dB both ways where they exist, "
              f"Ms <= {tg.ms:g}, pitch crossover >= {tg.crossover_ratio:g} x velocity crossover, pitch settling "
              f"< {tg.pitch_settling_s:g} s; for the sampled controller: PM, GM and Ms with the half-sample "
              f"delay exp(-s T_s/2){'' if tg.sample_delay else ' (off)'}"
              + (f" and the computation delay of {tg.delay_samples} sample{'s' if tg.delay_samples > 1 else ''} "
                 f"(exp(-s {tg.delay_samples} T_s); the sampled closed loop with it too)" if tg.delay_samples else "")
              + ", every crossover <= "
              f"{_f(tg.crossover_limit)} rad/s"
              + (f" (yaw rate <= {_f(tg.crossover_limit_for('yaw_rate'))} rad/s)"
                 if tg.yaw_rate_max_crossover_rad_s is not None else "")
              + ", sampled closed loop stable.",
              f"- Designed gains written to `{gains_file}` (`python -m twddr_gen.simulate --gains {gains_file}`).",
              ""]
    lines += ["## Summary", ""] + _summary(result) + [""]
    lines += ["## Results", "",
              "Margins of the continuous loop transfer function L = C G (as `control.stability_margins` "
              "defines them). GM up: factor by which the loop gain may rise; GM down: factor (negative dB) "
              "to which it may fall before instability, the margin that matters for the open-loop unstable "
              "pitch plant. Stability is decided by the closed-loop poles and the Nyquist count "
              "(N = -P), never by margins. Step metrics by `control.step_info` (2 % settling, 10-90 % "
              "rise, overshoot over the final value).", "", _HEADER,
              "|" + "---|" * (_HEADER.replace("\\|", "").count("|") - 1)]
    for b, dl in zip(result.baseline, d.loops):
        lines += [_row(b), _row(dl.analysis)]
    lines += ["", "Margins with the half-sample delay exp(-s T_s/2) of the zero-order hold"
              + (f" and the computation delay exp(-s {tg.delay_samples} T_s)" if tg.delay_samples else "")
              + " (what the design targets use):", "",
              "| loop | gains | GM up [dB @ rad/s] | GM down [dB @ rad/s] | PM [deg @ rad/s] | crossovers "
              "[rad/s] | Ms | disturbance pulse peak |", "|---|---|---|---|---|---|---|---|"]
    for b, dl in zip(result.baseline, d.loops):
        for a in (b, dl.analysis):
            amp, width = DISTURBANCE_PULSES.get(a.loop.disturbance, (math.nan, math.nan))
            peak = (f"{_f(a.disturbance_peak)} {a.loop.measurement_unit} ({a.loop.disturbance} {amp:g} "
                    f"{a.loop.disturbance_unit} for {width * 1e3:g} ms)") if a.stable else "-"
            lines.append(_table_row([a.loop.name, a.label] + _margin_cells(a, sampled=True) + [peak]))
    lines += ["", "## Target checks", ""] + _checks_table(result) + [""]
    for dl, b in zip(d.loops, result.baseline):
        name = dl.loop
        lines += [f"## {_LOOP_TITLES[name]}", ""]
        figs = figures.get(name, {})
        for kind, caption in (("root_locus", "Root locus"), ("bode", "Bode"), ("step", "Step")):
            if kind in figs:
                lines.append(f"![{caption}, {name}]({figs[kind]})")
        lines.append("")
        for a in (b, dl.analysis):
            notes = list(a.notes)
            if a.nyquist_count is None:
                notes.append("Nyquist count not available")
            elif a.nyquist_count == -a.open_loop_rhp:
                notes.append(f"Nyquist: N = {a.nyquist_count} encirclements of -1, P = {a.open_loop_rhp} "
                             "open-loop RHP poles: N = -P, no closed-loop RHP pole")
            else:
                notes.append(f"Nyquist: N = {a.nyquist_count}, P = {a.open_loop_rhp}: Z = N + P = "
                             f"{a.nyquist_count + a.open_loop_rhp} closed-loop RHP poles")
            lines.append(f"- {a.label}: " + "; ".join(notes) + ".")
        lines.append(f"- Designed: {dl.evaluations} cost evaluations in the search.")
        lines.append("")
    for sec in extra_sections:
        lines += [f"## {sec.title}", "", sec.body.rstrip(), ""]
    lines += ["## Conventions and method", "",
              f"- Loop signs (`twddr_gen.controllers.cascade`): u = {PITCH_SIGN:+g} PID_alpha(alpha_ref - alpha), "
              f"alpha_ref = {VELOCITY_SIGN:+g} PID_v(v_ref - v), phi = {YAW_RATE_SIGN:+g} "
              "PID_yaw(theta_dot_ref - theta_dot); tau_L = (u - phi)/2, tau_R = (u + phi)/2. Gains are positive.",
              "- PID (paper eq. 68 with a filter): C(s) = Kp + Ki/s + Kd s/(T_f s + 1); as `twddr_gen.controllers.pid.PID` "
              "runs it, the derivative acts on the measurement, so the set point sees b Kp + Ki/s.",
              "- Velocity plant v/alpha_ref includes the pitch loop closed by the same gain set's pitch gains.",
              "- The pitch plant alpha/u has a zero at s = 0 that cancels the PID integrator; the cancelled "
              "mode (the speed drift) is a hidden mode of the pitch loop at s = 0, unobservable from alpha and "
              "closed by the velocity loop; the velocity loop is required to be stable in every mode.",
              "- Sampled check: plant under a zero-order hold, PIDs discretized as `pid.PID` does "
              "(backward-Euler filter, forward-Euler integrator), outer loop first, at T_s.",
              "- Design method: see `twddr_gen.tune.design` (staged ITAE minimization over log-gains with the "
              "targets as penalty constraints; pitch first, velocity behind the pitch loop, a joint "
              "cascade refinement, velocity again behind the final pitch loop, yaw rate).", ""]
    st = d.stage_gains
    if st:
        lines.append("Intermediate stages: " + "; ".join(
            f"{k}: ({_f(g.kp, 4)}, {_f(g.ki, 4)}, {_f(g.kd, 4)})" for k, g in st.items()
            if isinstance(g, PIDGains)) + ".")
        lines.append("")
    if result.seconds:
        lines.append("Run time: " + ", ".join(f"{k} {v:.1f} s" for k, v in result.seconds.items()) + ".")
        lines.append("")
    return "\n".join(lines)


def motor_line(motor: Motor) -> str:
    """One report line: the design is on the motor-driven plant, with the motor's numbers."""
    c_emf = motor.n_g ** 2 * motor.K_t * motor.K_b / motor.R_a
    return (f"- Plant: **motor-driven** (the robot file's `[motor]` table: K_t = {motor.K_t:g} N m/A, "
            f"K_b = {motor.K_b:g} V s/rad, R_a = {motor.R_a:g} ohm, n_g = {motor.n_g:g}, J_m = {motor.J_m:g} kg m^2, "
            f"V_max = {motor.V_max:g} V; stall torque n_g K_t V_max / R_a = "
            f"{motor.n_g * motor.K_t * motor.V_max / motor.R_a:.3g} N m per wheel, back-EMF damping "
            f"n_g^2 K_t K_b / R_a = {c_emf:.3g} N m s/rad per wheel). Every loop is designed and analysed on "
            "the plant the cascade sees through the inverted motor law, `model.driven_linear_matrices` "
            "(the driver cancels the back-EMF; the rotors' inertia J_m n_g^2 stays); the supply limit is "
            "not in the linear loops (the 7.1 check below runs with it).")


def closed_loop_71_section(gain_sets: Sequence[tuple[str, LoopGains]], params: Params,
                           settings=None, profile_name: str = "paper", motor: Motor | None = None) -> Section:
    """The issue-4 check: experiment 7.1 on the nonlinear model with each gain set.

    Runs :func:`twddr_gen.simulate.run_scenario` for run 7.1 (force impulses, velocity and
    yaw loops off) under ``settings`` (a :class:`~twddr_gen.simulate.SimSettings`, e.g. a
    profile's, with its torque limit, seed and run length) with each ``(label, gains)``
    and tabulates its metrics beside the paper's claim (max |alpha| 0.47 rad, settling
    0.85 s).
    """

    base = SimSettings() if settings is None else settings
    rows = ["| gains | result | max \\|alpha\\| [rad] | settling [s] | pulses settled | max \\|tau\\| [N m] "
            "| max force/(mu load) | wheel slipped | wheel lifted |",
            "|---|---|---|---|---|---|---|---|---|",
            "| paper's claim (Fig. 10) | upright | 0.47 | 0.85 | - | - | - | - | - |"]
    for label, gains in gain_sets:
        s = base.replace(gains=gains)
        sc = build_scenario("7.1", s)
        traj = run_scenario(sc, s, params, motor=motor)
        m = compute_metrics(sc, traj, s)["metrics"]
        rows.append(_table_row([label, traj.message, _f(m["max_abs_alpha_rad"]), _f(m.get("settling_time_s")),
                                str(m.get("pulses_settled", "-")), _f(m["max_torque_Nm"]),
                                _f(m.get("max_traction_over_load")), "yes" if m["wheel_slipped"] else "no",
                                "yes" if m["wheel_lifted"] else "no"]))
    lim = base.actuator.torque_limit_Nm
    body = "\n".join([
        f"Experiment 7.1 (force impulses of up to {base.disturbances.force_max_N:g} N, period "
        f"{base.disturbances.period_s:g} s, width {base.disturbances.width_fraction:.0%}; "
        + ("the velocity loop closed at v_ref = 0 ([disturbances] velocity_loop), the yaw loop off"
           if base.disturbances.velocity_loop else
           "forward and yaw velocity uncontrolled, so only the pitch loop runs")
        + f") on the nonlinear derived model{'' if motor is None else ' driven through its DC motors'}, "
        f"{base.run_lengths.force_s:g} s, seed {base.seed}, profile `{profile_name}` (motor torque limit "
        f"{'none' if lim is None else f'{lim:g} N m per wheel'}"
        + ("" if motor is None else f", supply {motor.V_max:g} V") + "). Settling: the longest over the pulses of "
        "the time until |alpha - alpha(pulse start)| stays within 2 % of the pulse's peak (at least 1 mrad) "
        "until the next pulse (`twddr_gen.simulate.metrics`).", "", *rows, ""])
    return Section("Nonlinear closed-loop check: experiment 7.1 with both gain sets", body)


def robust_section(design: ModelSetCheck, check: ModelSetCheck | None, how: str) -> Section:
    """The robust design's report section: per target, its worst case over the design
    models and over the check models (fresh samples the design never saw)."""
    lines = [how, ""]
    lines += ["| model | values that differ from Table 1 | every target |", "|---|---|---|"]
    for m in design.models + (check.models if check else ()):
        lines.append(f"| {m.label} | {_model_values(m.params)} | {'yes' if m.met else '**no**'} |")
    lines += ["", "Worst case of each target (the model where it has the largest violation; "
              "where every model meets it, the first model's value is shown):", ""]
    head = "| loop | target | design models: worst | at | fails on |"
    if check:
        head += " check models: worst | at | fails on |"
    lines += [head, "|" + "---|" * (head.count("|") - 1)]
    checked = {(c.loop, c.name): (c, label, n) for c, label, n in check.worst()} if check else {}
    for c, label, n in design.worst():
        cells = [c.loop, c.name, ("" if c.ok else "**FAIL** ") + c.text, label, f"{n} of {len(design.models)}"]
        if check:
            cc = checked.get((c.loop, c.name))
            cells += ([("" if cc[0].ok else "**FAIL** ") + cc[0].text, cc[1], f"{cc[2]} of {len(check.models)}"]
                      if cc else ["-", "-", "-"])
        lines.append(_table_row(cells))
    return Section("Robust design: every model of the uncertainty set", "\n".join(lines))


def _model_values(p: Params) -> str:
    d = p.as_dict()
    nominal = DEFAULT.as_dict()
    changed = [f"{k} = {v:.4g}" for k, v in d.items() if v != nominal[k]]
    return ", ".join(changed) if changed else "Table 1 (nominal)"

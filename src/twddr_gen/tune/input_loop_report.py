"""The tuner report's section "At the plant input": the designed gains with the computation
delay, each estimator and the sensors' noise (:mod:`twddr_gen.linear.input_loop`)."""

from __future__ import annotations

import math
from pathlib import Path
from typing import Sequence

import control as ct
import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from ..config.sensors import EstimatorSettings
from ..config.settings import SimSettings
from ..controllers.cascade import LoopGains
from ..controllers.lqr import LQRGains
from ..linear.estimation import KALMAN_OUTPUTS, kalman_design
from ..linear.input_loop import CHANNELS, InputLoopResult, InputLoopSetup, analyse_input_loop, input_loop
from ..params import Motor, Params
from .report import Section

__all__ = ["input_loop_rows", "input_loop_section", "plot_input_loops"]

_SENSOR_NAMES = {"gyro_y": "gyro", "accel_x": "accelerometer", "wheel_rate_L": "left encoder",
                 "wheel_rate_R": "right encoder"}


def input_loop_rows(gains: LoopGains, settings: SimSettings, params: Params, motor: Motor | None = None,
                    lqr: LQRGains | None = None) -> list[tuple[str, InputLoopResult]]:
    """The configurations the section shows, each analysed: exact states without delay (the
    design's own loop; for a motor-driven robot also broken at the torques the driver is asked
    for, the loop the tuner designs), exact states with the profile's delay (one sample where it has none),
    and with that delay each estimator on the profile's sensors (the Kalman filter designed
    from the profile's estimator settings). ``lqr``: the LQR instead of the cascade (LQG where
    it reads the Kalman filter)."""
    ts = settings.sample_time_s
    delay = settings.delay_samples or 1
    es = settings.estimator
    kalman = kalman_design(settings.sensors, es if es.kind == "kalman" else EstimatorSettings(
        "kalman", process_force_N=es.process_force_N, process_torque_Nm=es.process_torque_Nm,
        process_wheel_torque_Nm=es.process_wheel_torque_Nm), ts, params, motor).gain
    rows = []
    if motor is not None and lqr is None:
        rows.append(("exact states, no delay, broken at the torques the driver is asked for (the tuner's loop)",
                     analyse_input_loop(InputLoopSetup(gains, ts, params, motor, 0, "none", settings.sensors, es,
                                                       at_torque=True))))
    for label, d, est in (("exact states, no delay", 0, "none"),
                          (f"exact states, {delay} sample{'s' if delay > 1 else ''} delay", delay, "none"),
                          (f"complementary filter, {delay} sample delay", delay, "complementary"),
                          (f"Kalman filter, {delay} sample delay", delay, "kalman")):
        setup = InputLoopSetup(gains, ts, params, motor, d, est, settings.sensors, es,
                               kalman if est == "kalman" else None, lqr=lqr)
        rows.append((label + (" (the profile's)" if est == es.kind and d == settings.delay_samples else ""),
                     analyse_input_loop(setup)))
    return rows


def _db(x: float | None) -> str:
    if x is None:
        return "none"
    return "inf" if not math.isfinite(x) else f"{20 * math.log10(x):+.1f}"


def _n(x: float) -> str:
    return "0" if abs(x) < 1e-9 else f"{x:.3g}"


def _row(label: str, r: InputLoopResult) -> str:
    cells = [label]
    for ch in CHANNELS:
        m = r.margins[ch]
        cells += [f"{_db(m.gm_up)} / {_db(m.gm_down)}", f"{m.pm_deg:.1f} at {m.crossover_rad_s:.3g}", f"{m.ms:.2f}"]
    cells.append(f"{r.spectral_radius:.6f}" + ("" if r.spectral_radius < 1 else " **unstable**"))
    return "| " + " | ".join(cells) + " |"


def input_loop_section(gains: LoopGains, settings: SimSettings, params: Params, motor: Motor | None = None,
                       rows: Sequence[tuple[str, InputLoopResult]] | None = None,
                       lqr: LQRGains | None = None) -> Section:
    """The section (module docstring): margins per channel, the closed loop's spectral radius,
    and the command noise each sensor causes; of the cascade with ``gains``, or of the LQR
    ``lqr``."""
    rows = list(rows) if rows is not None else input_loop_rows(gains, settings, params, motor, lqr)
    unit = rows[-1][1].unit
    what = "voltages" if motor is not None else "torques"
    if lqr is not None:
        what = "voltages" if lqr.inputs == "voltage" else "torques"
    lines = [
        ("The LQR" if lqr is not None else "The designed gains")
        + " as the firmware runs them: one discrete-time linear model at the sample time "
        f"({settings.sample_time_s * 1e3:g} ms) of the zero-order-hold plant, the sensors' linear model, the "
        "estimator, the three PIDs exactly as they run, "
        + ("the motor driver (inverted motor law with the encoders' back-EMF), " if motor is not None and lqr is None
           else "")
        + "and the computation delay (`twddr_gen.linear.input_loop`). The loop is broken at the plant input "
        f"(the wheel {what}) in the balance channel (the sum of the two wheels' commands) and in the yaw "
        "channel (their difference), the other closed; gain margins up / down in dB, the smallest phase "
        "margin [deg] at its crossover [rad/s], the peak sensitivity; stability from the closed loop's "
        "spectral radius (< 1). An estimator's model input is what the controller itself applied, so a "
        "model-based estimator (the Kalman filter) is not told of an error injected at the plant input: "
        "its margins there are what a wrong motor constant or a sagging supply would meet.", "",
        "| configuration | balance: GM up / down [dB] | PM [deg] at [rad/s] | Ms | yaw: GM up / down [dB] "
        "| PM [deg] at [rad/s] | Ms | closed-loop spectral radius |",
        "|---|---|---|---|---|---|---|---|"]
    lines += [_row(label, r) for label, r in rows]
    lines += ["", f"Command noise from sensor noise alone (standard deviation [{unit}], white sensor noise of the "
              "profile's sensors: white noise density and quantization of the gyro and the accelerometer, "
              "each encoder's count over a sample as white noise, which it is only while the wheels turn; "
              "the discrete Lyapunov equation of the closed loop):", "",
              "| configuration | sensor | balance (sum) | yaw (difference) | one wheel |", "|---|---|---|---|---|"]
    for label, r in rows:
        if label.startswith("exact"):
            continue
        for sensor in (*KALMAN_OUTPUTS, "all"):
            n = r.noise[sensor]
            lines.append(f"| {label} | {_SENSOR_NAMES.get(sensor, 'all together')} | {_n(n['balance'])} | "
                         f"{_n(n['yaw'])} | {_n(n['wheel'])} |")
    title = "At the plant input: delay, estimators and command noise"
    if lqr is not None:
        title += " (the LQR; on the Kalman filter: LQG)"
    return Section(title, "\n".join(lines) + "\n")


def plot_input_loops(rows: Sequence[tuple[str, InputLoopResult]], path: str | Path, title: str = "") -> Path:
    """The loop transfer ``L`` at the plant input in the balance channel of each configuration of
    ``rows`` (:func:`input_loop_rows`): magnitude [dB] and phase [deg] against frequency [rad/s]
    up to Nyquist, as PNG at ``path``."""
    path = Path(path)
    fig = Figure(figsize=(8, 6.5))
    ax_m, ax_p = fig.subplots(2, 1, sharex=True)
    for label, r in rows:
        G = input_loop(r.setup, "balance")
        ts = float(G.dt)
        w = np.logspace(-2.0, math.log10(math.pi / ts), 800)
        L = np.asarray(ct.frequency_response(-G, w).complex, dtype=complex).reshape(-1)
        ax_m.semilogx(w, 20.0 * np.log10(np.abs(L)), lw=1.0, label=label)
        ax_p.semilogx(w, np.degrees(np.unwrap(np.angle(L))), lw=1.0)
    ax_m.axhline(0.0, color="k", lw=0.6)
    for k in range(-4, 3):
        ax_p.axhline(-180.0 + 360.0 * k, color="k", lw=0.4, ls=":")
    ax_m.set_ylabel("|L| [dB]")
    ax_p.set_ylabel("phase of L [deg]")
    ax_p.set_xlabel("frequency [rad/s]")
    ax_m.legend(loc="best", fontsize=7)
    for a in (ax_m, ax_p):
        a.grid(True, alpha=0.3)
    fig.suptitle(title or "loop at the plant input, balance channel", fontsize=10)
    fig.tight_layout()
    FigureCanvasAgg(fig)
    fig.savefig(path, dpi=110)
    return path

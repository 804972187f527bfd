r"""Figures of the Section 7 runs, in the manner of the paper's Fig. 10-14.

* force impulses (Fig. 10): pitch :math:`\alpha` [rad] and :math:`F_d` [N] against time;
* yaw-torque impulses (Fig. 11): yaw-rate error [rad/s] and :math:`\tau_d` [N m];
* targets (Fig. 12-14): the x-y path (green), the target (red circle) or its path (pink),
  the start pose (light-blue "T") and the end pose (dark-blue "T"); axes in metres,
  equal scale;
* 7.5: the path beside pitch/force and yaw-rate error/torque;
* a run whose loops read estimates: ``<run>_estimates.png``, the pitch and forward speed
  estimates against the truth and the pitch estimate's error (:func:`plot_estimates`).

A "T" is the axle (the bar, through the axle midpoint) and the heading (the stem).
Figures are drawn with matplotlib's object API on an Agg canvas: no pyplot state and no
display needed.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
from matplotlib.axes import Axes
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from ..closedloop.engine import Trajectory
from ..closedloop.scenarios import Scenario

__all__ = ["plot_run", "plot_estimates"]

_PATH = "tab:green"
_TARGET = "tab:red"
_TARGET_PATH = "hotpink"
_START = "lightskyblue"
_END = "navy"


def _fell_marker(ax: Axes, traj: Trajectory) -> None:
    ax.set_xlim(0.0, traj.duration_s)  # the planned length: a run that stopped early shows it
    if traj.fell and traj.fall_time_s is not None:
        ax.axvline(traj.fall_time_s, color="k", ls="--", lw=0.8)
        ax.text(0.02, 0.95, traj.message, transform=ax.transAxes, va="top", ha="left", fontsize=8,
                bbox=dict(facecolor="white", alpha=0.8, lw=0))


def _autoscale(ax: Axes, y: np.ndarray) -> None:
    """A symmetric-log axis once a divergence has left physical values (|y| > 1e4)."""
    y = np.abs(y[np.isfinite(y)])
    if y.size and y.max() > 1e4:
        ax.set_yscale("symlog", linthresh=1.0)


def _pitch_axes(ax_a: Axes, ax_f: Axes, traj: Trajectory, short: bool = False) -> None:
    n = len(traj.inputs)
    rows = traj.upright_rows
    ax_a.plot(traj.t[:rows], traj.alpha[:rows], lw=1.0, color="tab:blue")
    _autoscale(ax_a, traj.alpha[:rows])
    ax_a.set_ylabel(r"$\alpha$ [rad]" if short else r"pitch $\alpha$ [rad]")
    ax_a.grid(True, alpha=0.3)
    _fell_marker(ax_a, traj)
    ax_f.step(traj.t[:n], traj["F_d"], where="post", lw=1.0, color="tab:orange")
    ax_f.set_ylabel(r"$F_d$ [N]" if short else r"force $F_d$ [N]")
    ax_f.set_xlabel("time t [s]")
    ax_f.grid(True, alpha=0.3)


def _yaw_axes(ax_e: Axes, ax_t: Axes, traj: Trajectory, short: bool = False) -> None:
    n = len(traj.inputs)
    err = traj.theta_dot_sp - traj["theta_dot"][:n]
    ax_e.plot(traj.t[:n], err, lw=1.0, color="tab:blue")
    _autoscale(ax_e, err)
    ax_e.set_ylabel(r"$\dot\theta_{sp} - \dot\theta$ [rad/s]" if short
                    else r"yaw-rate error $\dot\theta_{sp} - \dot\theta$ [rad/s]")
    ax_e.grid(True, alpha=0.3)
    _fell_marker(ax_e, traj)
    ax_t.step(traj.t[:n], traj["tau_d"], where="post", lw=1.0, color="tab:orange")
    ax_t.set_ylabel(r"$\tau_d$ [N m]" if short else r"torque $\tau_d$ [N m]")
    ax_t.set_xlabel("time t [s]")
    ax_t.grid(True, alpha=0.3)


def _tee(ax: Axes, x: float, y: float, theta: float, size: float, color: str, label: str) -> None:
    """The robot's pose as a "T": bar along the axle, stem along the heading."""
    c, s = math.cos(theta), math.sin(theta)
    half = 0.5 * size
    ax.plot([x + half * s, x - half * s], [y - half * c, y + half * c], color=color, lw=3,
            solid_capstyle="butt", label=label)
    ax.plot([x, x + size * c], [y, y + size * s], color=color, lw=3, solid_capstyle="butt")


def _path_axes(ax: Axes, traj: Trajectory, scenario: Scenario) -> None:
    rows = traj.upright_rows
    xy = np.column_stack([traj["x"][:rows], traj["y"][:rows]])
    ax.plot(xy[:, 0], xy[:, 1], color=_PATH, lw=1.2, label="robot path")
    moving = scenario.kind != "stationary"
    if traj.target is not None and len(traj.target):
        if moving:
            ax.plot(traj.target[:, 0], traj.target[:, 1], color=_TARGET_PATH, lw=1.0, label="target path")
            ax.plot(*traj.target[-1], "o", ms=8, mfc="none", mec=_TARGET, label="target at the end")
        else:
            ax.plot(*traj.target[0], "o", ms=12, mfc="none", mec=_TARGET, mew=2, label="target")
    pts = np.vstack([xy, traj.target]) if traj.target is not None and len(traj.target) else xy
    span = float(np.ptp(pts[:, 0]) + np.ptp(pts[:, 1])) / 2.0 if len(pts) > 1 else 1.0
    size = max(0.04 * span, 0.3)
    _tee(ax, *traj.pose(0), size, _START, "start pose")
    _tee(ax, *traj.pose(rows - 1), size, _END, "end pose")
    ax.set_aspect("equal", adjustable="datalim")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.grid(True, alpha=0.3)
    ax.legend(loc="best", fontsize=7)
    if traj.fell:
        ax.text(0.02, 0.02, traj.message, transform=ax.transAxes, fontsize=8)


def plot_run(scenario: Scenario, traj: Trajectory, path: str | Path, subtitle: str = "") -> Path:
    """Draw one run's figure (module docstring) and save it as PNG at ``path``."""
    path = Path(path)
    kind = scenario.kind
    title = f"{scenario.run_id}: {scenario.title}"
    if scenario.paper_figure:
        title += f"  (paper {scenario.paper_figure})"
    if kind in ("force", "torque"):
        fig = Figure(figsize=(8, 5.5))
        ax1, ax2 = fig.subplots(2, 1, sharex=True)
        (_pitch_axes if kind == "force" else _yaw_axes)(ax1, ax2, traj)
    elif kind in ("stationary", "moving"):
        fig = Figure(figsize=(7, 6.5))
        _path_axes(fig.subplots(1, 1), traj, scenario)
    else:
        fig = Figure(figsize=(13, 6.5))
        gs = fig.add_gridspec(4, 2, width_ratios=(1.1, 1.0))
        _path_axes(fig.add_subplot(gs[:, 0]), traj, scenario)
        a1 = fig.add_subplot(gs[0, 1])
        a2 = fig.add_subplot(gs[1, 1], sharex=a1)
        a3 = fig.add_subplot(gs[2, 1], sharex=a1)
        a4 = fig.add_subplot(gs[3, 1], sharex=a1)
        _pitch_axes(a1, a2, traj, short=True)
        _yaw_axes(a3, a4, traj, short=True)
        for a in (a1, a2, a3):
            a.set_xlabel("")
    fig.suptitle(title + (f"\n{subtitle}" if subtitle else ""), fontsize=10)
    fig.tight_layout()
    FigureCanvasAgg(fig)
    fig.savefig(path, dpi=110)
    return path


def plot_estimates(scenario: Scenario, traj: Trajectory, path: str | Path, subtitle: str = "") -> Path | None:
    """A run on estimates (``traj.extras["alpha_hat"]``): the pitch and the forward speed the loops
    read against the true ones, and the pitch estimate's error, as PNG at ``path``; None (nothing
    written) for a run on exact states."""
    if "alpha_hat" not in traj.extras:
        return None
    path = Path(path)
    n = min(len(traj.extras["alpha_hat"]), len(traj.inputs))
    t = traj.t[:n]
    fig = Figure(figsize=(8, 7))
    ax1, ax2, ax3 = fig.subplots(3, 1, sharex=True)
    alpha = traj.alpha[:n]
    alpha_hat = traj.extras["alpha_hat"][:n]
    ax1.plot(t, alpha, lw=1.0, color="tab:blue", label=r"true $\alpha$")
    ax1.plot(t, alpha_hat, lw=0.8, color="tab:orange", alpha=0.8, label=r"estimate $\hat\alpha$")
    ax1.set_ylabel("pitch [rad]")
    ax1.legend(loc="best", fontsize=7)
    err = alpha_hat - alpha
    rms = float(np.sqrt(np.mean(err ** 2))) if n else math.nan
    ax2.plot(t, err, lw=0.8, color="tab:red")
    ax2.set_ylabel(r"$\hat\alpha - \alpha$ [rad]")
    ax2.text(0.01, 0.95, f"RMS {rms:.3g} rad", transform=ax2.transAxes, va="top", fontsize=8,
             bbox=dict(facecolor="white", alpha=0.8, lw=0))
    ax3.plot(t, traj["v"][:n], lw=1.0, color="tab:blue", label="true $v$")
    ax3.plot(t, traj.extras["v_hat"][:n], lw=0.8, color="tab:orange", alpha=0.8, label=r"estimate $\hat v$")
    ax3.set_ylabel("forward speed [m/s]")
    ax3.set_xlabel("time t [s]")
    ax3.legend(loc="best", fontsize=7)
    for a in (ax1, ax2, ax3):
        a.grid(True, alpha=0.3)
    _fell_marker(ax1, traj)
    fig.suptitle(f"{scenario.run_id}: what the loops read" + (f"\n{subtitle}" if subtitle else ""), fontsize=10)
    fig.tight_layout()
    FigureCanvasAgg(fig)
    fig.savefig(path, dpi=110)
    return path

r"""Metrics of the Section 7 runs, the paper's claims beside them, and the two reports.

Definitions (every key carries its unit):

``max_abs_alpha_rad``
    Largest :math:`|\alpha|` over the run.
``settling_time_s`` (runs with force impulses)
    For each pulse, the time from the pulse's start until :math:`|\alpha - \alpha_0|`
    stays inside the band for the rest of the pulse's window (until the next pulse, or
    the end of the run), where :math:`\alpha_0` is the pitch at the pulse's start. The
    band is :data:`BAND_FRACTION` (2 %) of the pulse's peak :math:`|\alpha - \alpha_0|`,
    but at least :data:`ALPHA_BAND_FLOOR_RAD`. The metric is the longest over the pulses;
    ``None`` if some pulse never settles (``pulses_settled`` says how many did).
``max_abs_yaw_rate_error_rad_s``, ``recovery_time_s`` (runs with yaw-torque impulses)
    Yaw-rate error :math:`e = \dot\theta_{sp} - \dot\theta`; recovery as the settling
    above, on :math:`e`, with floor :data:`YAW_BAND_FLOOR_RAD_S`.
``max_abs_tau_d_Nm``
    Largest yaw-torque pulse applied before the run ended (the paper: "disturbance
    magnitudes reaching a value of 17.5 N m").
``final_distance_m``, ``arrival_time_s``, ``min_distance_m``, ``final_speed_m_s`` (targets)
    Distance from the axle midpoint to the target; arrival is the first time the
    distance is at most the planner's :math:`\rho_x` (where the speed set point drops
    to :math:`v_{near}`).
``target_held``, ``held_from_s`` (stationary targets)
    Whether the run ends with the robot within :data:`HOLD_DISTANCE_M` (0.1 m) of the
    target at a speed of at most :data:`HOLD_SPEED_M_S` (0.05 m/s), and the time from
    which both hold until the end (``None`` if they do not hold at the end).
``mean_distance_m`` (moving target)
    Time average of the distance.
``yaw_setpoint_crossings``, ``max_yaw_setpoint_step_rad``, ``yaw_setpoint_continuous``
    How often the desired yaw passed an odd multiple of :math:`\pi` (the cut of atan2),
    the largest change of :math:`\theta_{des}` between samples, and whether that change
    stayed below :math:`\pi/2` (a jump of the unwound atan2 would be about :math:`2\pi`).
``max_traction_over_load``, ``wheel_slipped``, ``first_slip_s``
    Largest horizontal ground force a wheel needs over :math:`\mu N` (traction and its
    share of the lateral force, :func:`~twddr_gen.closedloop.engine.wheel_slip_ratio`),
    whether it exceeded 1, and when first. :math:`N` is the derived normal load
    (``normal_load`` = ``"derived"``).
``min_normal_load_N``, ``wheel_lifted``, ``first_lift_s``
    Smallest normal load on either wheel, whether it went below zero (the wheel would
    leave the ground), and when first.
``max_torque_Nm``
    Largest :math:`|\tau_L|, |\tau_R|`.
``max_voltage_V``, ``max_current_A``
    Motor-driven runs only: largest armature voltage and current of either motor.
``pitch_estimate_rms_error_rad``, ``max_abs_pitch_estimate_error_rad``, ``speed_estimate_rms_error_m_s``
    Runs whose loops read estimates (an estimator other than ``none``): the pitch
    estimate's RMS and largest error against the true pitch, the speed estimate's RMS error.
``command_noise_rms_Nm`` (``command_noise_rms_V`` for a motor-driven run)
    Runs on estimates: the RMS over both wheels of the command's fast part, the command
    minus its centred 10 ms moving mean: what lies above about 50 Hz, far above every loop's
    crossover (<= 60 rad/s), which sensor noise feeds and the loops' own motion hardly
    reaches (a pulse's edge adds a little). The tuner's report gives the linear prediction of
    the whole command noise from each sensor (section "At the plant input").
``max_slip_speed_m_s``, ``max_abs_roll_rad``, ``max_tyre_lift_m`` (the MuJoCo plant only)
    Largest measured slip of either wheel (its contact point's speed over the ground),
    largest :math:`|\varphi|` (the axle's tilt out of the horizontal) and the largest
    height of a tyre above the ground (:mod:`twddr_gen.closedloop.contact`). On that plant
    ``wheel_slipped`` means a measured slip above 0.01 m/s, ``wheel_lifted`` a tyre more
    than 1 cm up, ``max_traction_over_load`` the contact's tangential force over
    :math:`\mu N` (at most 1) and ``min_normal_load_N`` the smallest contact normal force.
"""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any, Sequence

import numpy as np

from ..config.settings import SimSettings
from .engine import Trajectory
from .scenarios import Scenario

__all__ = [
    "BAND_FRACTION",
    "ALPHA_BAND_FLOOR_RAD",
    "YAW_BAND_FLOOR_RAD_S",
    "HOLD_DISTANCE_M",
    "HOLD_SPEED_M_S",
    "PAPER_CLAIMS",
    "settling_times",
    "compute_metrics",
    "format_metrics_md",
    "write_metrics_json",
]

BAND_FRACTION = 0.02  #: settling band, fraction of each pulse's peak deviation
ALPHA_BAND_FLOOR_RAD = 1e-3  #: smallest pitch band [rad]
YAW_BAND_FLOOR_RAD_S = 1e-3  #: smallest yaw-rate band [rad/s]
HOLD_DISTANCE_M = 0.1  #: a stationary target is held within this distance [m] ...
HOLD_SPEED_M_S = 0.05  #: ... at no more than this speed [m/s]

#: What the paper claims per experiment (values in the metric's unit, or words).
PAPER_CLAIMS: dict[str, dict[str, Any]] = {
    "force": {"fell": False, "max_abs_alpha_rad": 0.47, "settling_time_s": 0.85},
    "torque": {"fell": False, "max_abs_tau_d_Nm": 17.5,
               "recovery_time_s": "rapid, immediate response"},
    "stationary": {"fell": False, "reaches_target": True},
    "moving": {"fell": False, "yaw_setpoint_continuous": True,
               "pursuit": "follows the target through +-pi, never reaches it"},
    "moving_disturbed": {},
}

_CLAIM_TEXT: dict[str, str] = {
    "force": "upright; max |alpha| 0.47 rad; settling 0.85 s",
    "torque": "upright; handles impulses up to 17.5 N m; yaw-rate error driven to 0 rapidly",
    "stationary": "reaches the target, upright",
    "moving": "pursues the target through +-pi (continuous yaw set point), upright",
    "moving_disturbed": "listed in Section 7's introduction; no result reported",
}


def _r(x: float | None, nd: int = 4) -> float | None:
    if x is None or not math.isfinite(x):
        return None
    return float(round(x, nd)) if abs(x) >= 1e-3 else float(f"{x:.4g}")


def settling_times(
    t: np.ndarray,
    signal: np.ndarray,
    starts: Sequence[float],
    end_s: float,
    floor: float,
    fraction: float = BAND_FRACTION,
    run_end_s: float | None = None,
) -> list[float | None]:
    """Settling time of ``signal`` after each pulse start (module docstring) [s].

    Parameters
    ----------
    t, signal : ndarray
        Sample times [s] and values (same length).
    starts : sequence of float
        Pulse start times [s]; each window runs to the next start, the last to ``end_s``.
    end_s : float
        End of the last window [s].
    floor : float
        Smallest band, in the signal's unit.
    fraction : float
        Band as a fraction of the window's peak deviation.
    run_end_s : float, optional
        Where the record ends [s] (default ``t[-1]``); a window that runs past it (the
        robot fell inside it) gives ``None``.

    Returns
    -------
    list of float or None
        One per pulse that started before ``t[-1]``; ``None`` where the signal does not
        stay in the band until its window ends (or the run ended first).
    """
    out: list[float | None] = []
    run_end = float(t[-1]) if run_end_s is None else float(run_end_s)
    bounds = list(starts) + [end_s]
    index = np.searchsorted(t, np.asarray(bounds, dtype=float) - 1e-12).tolist()  # every window's, at once
    for s0, s1, i0, i1 in zip(bounds[:-1], bounds[1:], index[:-1], index[1:]):
        if s0 >= run_end:
            break
        seg = signal[i0:i1]
        if seg.size == 0 or run_end < s1 - 1e-9:
            out.append(None)  # the run ended inside this window
            continue
        dev = np.abs(seg - signal[i0])
        band = max(fraction * float(dev.max()), floor)
        outside = np.nonzero(dev > band)[0]
        if outside.size == 0:
            out.append(0.0)
        elif outside[-1] == seg.size - 1:
            out.append(None)
        else:
            out.append(float(t[i0 + outside[-1] + 1] - s0))
    return out


def _longest(values: list[float | None]) -> float | None:
    if not values or any(v is None for v in values):
        return None
    return max(v for v in values if v is not None)


def _crossings(theta_des: np.ndarray) -> int:
    th = theta_des[np.isfinite(theta_des)]
    if th.size < 2:
        return 0
    branch = np.floor((th + math.pi) / (2.0 * math.pi))
    return int(np.count_nonzero(np.diff(branch)))


def compute_metrics(scenario: Scenario, traj: Trajectory, settings: SimSettings) -> dict[str, Any]:
    """The metrics.json entry of one run: status, timing, metrics, the paper's claim."""
    m: dict[str, Any] = {}
    rows = traj.upright_rows  # metrics stop before the row that ends a fall
    t = traj.t[:rows]
    n = len(traj.inputs)
    ts = traj.t[:n]
    alpha = traj["alpha"][:rows]
    x, y, speed = traj["x"], traj["y"], traj["v"]
    m["max_abs_alpha_rad"] = _r(float(np.max(np.abs(alpha))) if alpha.size else 0.0)
    m["max_torque_Nm"] = _r(max(float(np.max(np.abs(traj["tau_L"]))), float(np.max(np.abs(traj["tau_R"]))))
                            if n else 0.0)
    if "voltages" in traj.extras and n:  # a motor-driven run
        m["max_voltage_V"] = _r(float(np.max(np.abs(traj.extras["voltages"]))))
        m["max_current_A"] = _r(float(np.max(np.abs(traj.extras["currents"]))))
    if "alpha_hat" in traj.extras and n:  # the loops ran on estimates (sim.sensors.SensedLoop)
        err = traj.extras["alpha_hat"] - traj["alpha"][:n]
        m["pitch_estimate_rms_error_rad"] = _r(float(np.sqrt(np.mean(err ** 2))))
        m["max_abs_pitch_estimate_error_rad"] = _r(float(np.max(np.abs(err))))
        m["speed_estimate_rms_error_m_s"] = _r(float(np.sqrt(np.mean((traj.extras["v_hat"] - traj["v"][:n]) ** 2))))
        cmd = traj.extras["voltages"] if "voltages" in traj.extras else traj.inputs[:, :2]
        w = max(1, int(round(0.01 / traj.sample_time_s)))
        if len(cmd) > 2 * w:
            kernel = np.ones(w) / w
            fast = np.column_stack([c - np.convolve(c, kernel, mode="same") for c in cmd.T])[w:-w]
            key = "command_noise_rms_V" if "voltages" in traj.extras else "command_noise_rms_Nm"
            m[key] = _r(float(np.sqrt(np.mean(fast ** 2))))
    end_s = traj.duration_s
    kind = scenario.kind

    if scenario.force is not None:
        starts = list(scenario.force.starts_s)
        st = settling_times(t, alpha, starts, end_s, ALPHA_BAND_FLOOR_RAD)
        m["settling_time_s"] = _r(_longest(st))
        m["settling_band"] = (f"|alpha - alpha(pulse start)| <= max({BAND_FRACTION:.0%} of the pulse's peak, "
                              f"{ALPHA_BAND_FLOOR_RAD:g} rad) until the next pulse")
        m["pulses_settled"] = f"{sum(v is not None for v in st)}/{len(starts)}"
        applied = [a for s0, a in zip(starts, scenario.force.amplitudes) if s0 < t[-1]]
        m["max_abs_force_N"] = _r(max((abs(a) for a in applied), default=0.0))

    if scenario.torque is not None:
        err = traj.theta_dot_sp - traj["theta_dot"][:n]
        m["max_abs_yaw_rate_error_rad_s"] = _r(float(np.max(np.abs(err))) if n else 0.0)
        starts = list(scenario.torque.starts_s)
        rec = settling_times(ts, err, starts, end_s, YAW_BAND_FLOOR_RAD_S, run_end_s=float(t[-1])) if n else []
        m["recovery_time_s"] = _r(_longest(rec))
        m["recovery_band"] = (f"|e - e(pulse start)| <= max({BAND_FRACTION:.0%} of the pulse's peak, "
                              f"{YAW_BAND_FLOOR_RAD_S:g} rad/s) until the next pulse")
        m["pulses_recovered"] = f"{sum(v is not None for v in rec)}/{len(starts)}"
        applied = [a for s0, a in zip(starts, scenario.torque.amplitudes) if s0 < t[-1]]
        m["max_abs_tau_d_Nm"] = _r(max((abs(a) for a in applied), default=0.0))

    if scenario.target is not None and traj.target is not None and n:
        dist = np.hypot(traj.target[:, 0] - x[:n], traj.target[:, 1] - y[:n])
        tgt_end = np.asarray(scenario.target.position(float(t[-1])), dtype=float)
        final = float(np.hypot(tgt_end[0] - x[rows - 1], tgt_end[1] - y[rows - 1]))
        m["final_distance_m"] = _r(final)
        m["min_distance_m"] = _r(float(dist.min()))
        rho = settings.planner.rho_x
        if kind == "stationary":
            hit = np.nonzero(dist <= rho)[0]
            m["arrival_time_s"] = _r(float(ts[hit[0]])) if hit.size else None
            m["arrival_radius_m"] = rho
            m["final_speed_m_s"] = _r(abs(float(speed[rows - 1])))
            ok = (dist <= HOLD_DISTANCE_M) & (np.abs(speed[:n]) <= HOLD_SPEED_M_S)
            held = bool(ok[-1]) and not traj.fell and final <= HOLD_DISTANCE_M
            m["target_held"] = held
            bad = np.nonzero(~ok)[0]
            m["held_from_s"] = (_r(float(ts[bad[-1] + 1])) if bad.size else 0.0) if held else None
        else:
            m["mean_distance_m"] = _r(float(dist.mean()))
            th = traj.theta_des
            steps = np.abs(np.diff(th[np.isfinite(th)]))
            m["yaw_setpoint_crossings"] = _crossings(th)
            m["max_yaw_setpoint_step_rad"] = _r(float(steps.max()) if steps.size else 0.0)
            m["yaw_setpoint_continuous"] = bool(steps.size == 0 or steps.max() < 0.5 * math.pi)

    ratio = traj.traction_over_load
    m["max_traction_over_load"] = _r(float(np.nanmax(ratio)) if ratio.size else 0.0)
    m["wheel_slipped"] = bool(traj.slipped.any())
    m["first_slip_s"] = _r(float(ts[np.argmax(traj.slipped)])) if traj.slipped.any() else None
    loads = traj.wheel_loads
    m["min_normal_load_N"] = _r(float(loads.min())) if loads.size else None
    m["wheel_lifted"] = bool(traj.lifted.any())
    m["first_lift_s"] = _r(float(ts[np.argmax(traj.lifted)])) if traj.lifted.any() else None
    m["normal_load"] = traj.wheel_loads_kind
    m["mu"] = traj.mu
    plant = str(traj.extras.get("plant", "rolling"))
    if plant == "mujoco":
        slip = np.asarray(traj.extras["slip_speed_m_s"])
        roll = np.asarray(traj.extras["roll_rad"])[:rows]
        lift = np.asarray(traj.extras["tyre_height_m"])
        m["max_slip_speed_m_s"] = _r(float(slip.max()) if slip.size else 0.0)
        m["max_abs_roll_rad"] = _r(float(np.abs(roll).max()) if roll.size else 0.0)
        m["max_tyre_lift_m"] = _r(max(0.0, float(lift.max())) if lift.size else 0.0)

    return {
        "title": scenario.title,
        "paper_figure": scenario.paper_figure,
        "fell": bool(traj.fell),
        "fall_time_s": _r(traj.fall_time_s),
        "end_reason": traj.end_reason,
        "message": traj.message,
        "duration_s": _r(traj.duration_s),
        "simulated_s": _r(traj.simulated_s),
        "wall_s": float(f"{traj.wall_s:.4g}"),
        "realtime_factor": float(f"{traj.realtime_factor:.4g}"),
        "integrator": traj.path,
        "plant": plant,
        "metrics": m,
        "paper": PAPER_CLAIMS.get(kind, {}),
        "paper_claim": _CLAIM_TEXT.get(kind, ""),
        "verdict": _verdict(kind, traj, m),
    }


def _verdict(kind: str, traj: Trajectory, m: dict[str, Any]) -> str:
    """Plain words: does this run reproduce the paper's claim?"""
    if traj.fell:
        what = "diverged" if traj.end_reason == "non-finite" else "fell"
        when = traj.fall_time_s if traj.fall_time_s is not None else float("nan")
        return f"no: {what} at t = {when:.2f} s" if when >= 0.1 else f"no: {what} at t = {when:.3g} s"
    parts: list[str] = []
    if kind == "force":
        a = m["max_abs_alpha_rad"]
        parts.append(f"upright; max |alpha| {a:.3g} rad ({'within' if a <= 0.47 else 'beyond'} the paper's 0.47)")
        st = m["settling_time_s"]
        parts.append(f"settling {st:.3g} s vs 0.85" if st is not None else
                     f"{m['pulses_settled']} pulses settle to the 2 % band before the next pulse")
        ok = a <= 0.47 and st is not None
        return ("yes: " if ok else "partly: ") + "; ".join(parts)
    if kind == "torque":
        tau = m["max_abs_tau_d_Nm"]
        rec = m["recovery_time_s"]
        parts.append(f"upright through impulses up to {tau:.3g} N m (paper: 17.5)")
        parts.append(f"recovery {rec:.3g} s" if rec is not None else
                     f"{m['pulses_recovered']} pulses recover to the 2 % band before the next pulse")
        return ("yes: " if rec is not None else "partly: ") + "; ".join(parts)
    if kind == "stationary":
        arr = m.get("arrival_time_s")
        if arr is None:
            return f"no: upright but never within {m['arrival_radius_m']:g} m (closest {m['min_distance_m']:.3g} m)"
        held = m["target_held"]
        return (f"{'yes' if held else 'partly'}: within {m['arrival_radius_m']:g} m at t = {arr:.3g} s; "
                f"final distance {m['final_distance_m']:.3g} m, speed {m['final_speed_m_s']:.3g} m/s"
                + (f" (held from {m['held_from_s']:.3g} s)" if held else
                   f" (not held: needs <= {HOLD_DISTANCE_M:g} m at <= {HOLD_SPEED_M_S:g} m/s)"))
    if kind in ("moving", "moving_disturbed"):
        cont = m["yaw_setpoint_continuous"]
        cr = m["yaw_setpoint_crossings"]
        s = (f"upright; yaw set point crosses +-pi {cr} times, "
             f"{'continuous' if cont else 'with jumps'}; mean distance {m['mean_distance_m']:.3g} m")
        if kind == "moving_disturbed":
            return "(no claim) " + s
        return ("yes: " if cont and cr > 0 else "partly: ") + s
    return ""


def write_metrics_json(entries: dict[str, dict[str, Any]], path: str | Path) -> Path:
    """Write metrics.json: ``{run id: entry}`` in run order, sorted keys inside entries."""
    path = Path(path)
    path.write_text(json.dumps(entries, indent=2, allow_nan=False) + "\n", encoding="utf-8")
    return path


def _fmt(v: Any) -> str:
    if v is None:
        return "-"
    if isinstance(v, bool):
        return "yes" if v else "no"
    if isinstance(v, float):
        return f"{v:.4g}"
    return str(v)


_MD_KEYS: dict[str, tuple[str, ...]] = {
    "force": ("max_abs_alpha_rad", "settling_time_s", "pulses_settled", "max_abs_force_N"),
    "torque": ("max_abs_yaw_rate_error_rad_s", "recovery_time_s", "pulses_recovered", "max_abs_tau_d_Nm"),
    "stationary": ("arrival_time_s", "final_distance_m", "min_distance_m", "final_speed_m_s", "target_held",
                   "held_from_s"),
    "moving": ("mean_distance_m", "final_distance_m", "yaw_setpoint_crossings", "yaw_setpoint_continuous"),
    "moving_disturbed": ("max_abs_alpha_rad", "settling_time_s", "max_abs_yaw_rate_error_rad_s",
                         "recovery_time_s", "mean_distance_m", "yaw_setpoint_continuous"),
}


def format_metrics_md(
    entries: dict[str, dict[str, Any]],
    kinds: dict[str, str],
    header_lines: Sequence[str] = (),
    notes: Sequence[str] = (),
    plant: str = "rolling",
) -> str:
    """metrics.md: one row per run with the paper's claim beside this model's result.

    ``plant = "mujoco"`` titles it for the model with contacts and adds the measured slip
    and roll to each row.
    """
    where = "the MuJoCo model with contacts" if plant == "mujoco" else "the derived model"
    lines = [f"# Section 7 on {where}: the paper's claims and this simulation", ""]
    lines += list(header_lines)
    lines += ["", "| run | paper's figure | paper's claim | this model | agrees? | wall [s] | x real time |",
              "|---|---|---|---|---|---:|---:|"]
    for rid, e in entries.items():
        m = e["metrics"]
        keys = _MD_KEYS.get(kinds[rid], ())
        ours = [e["message"].split(" (")[0].split(";")[0]]
        ours += [f"{k} = {_fmt(m.get(k))}" for k in keys if k in m]
        ours.append(f"max_torque_Nm = {_fmt(m.get('max_torque_Nm'))}")
        ours.append(f"max force/(mu load) = {_fmt(m.get('max_traction_over_load'))}"
                    + (" (slips)" if m.get("wheel_slipped") else "")
                    + (f"; a wheel lifts (min load {_fmt(m.get('min_normal_load_N'))} N)" if m.get("wheel_lifted") else ""))
        if "max_slip_speed_m_s" in m:
            ours.append(f"max slip {_fmt(m['max_slip_speed_m_s'])} m/s; max |roll| {_fmt(m['max_abs_roll_rad'])} rad")
        lines.append(
            f"| {rid} | {e['paper_figure'] or '-'} | {e['paper_claim']} | {'; '.join(ours)} | "
            f"{e['verdict']} | {e['wall_s']:.3g} | {e['realtime_factor']:.0f} |"
        )
    lines.append("")
    lines += ["Definitions: settling and recovery use a band of 2 % of each pulse's peak deviation "
              "(at least 1 mrad or 1 mrad/s) held until the next pulse; arrival is the first time within "
              "rho_x of the target; force/(mu load) compares the horizontal force each wheel needs "
              "(traction and its share of the lateral force) with mu times its derived normal load; "
              "a wheel lifts where its load is below zero. Full definitions: "
              "`twddr_gen.closedloop.metrics`.", ""]
    if notes:
        lines += ["## Notes", ""] + [f"- {n}" for n in notes] + [""]
    return "\n".join(lines)

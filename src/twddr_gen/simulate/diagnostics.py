r"""Loop checks: is each PID loop of the cascade stable on this model, and if not, why?

Two views of each loop (pitch; velocity around the closed pitch loop; yaw rate):

* **continuous**: the closed-loop poles of the linear loop with the continuous PID
  (:func:`twddr_gen.linear.loops.closed_loop`); a pole with positive real part means the loop
  is unstable whatever the sample rate.
* **sampled, nonlinear**: a small step on the nonlinear model with the discrete PIDs at
  the configured sample time (:func:`twddr_gen.closedloop.engine.simulate`): 0.01 rad of
  initial pitch for the pitch loop, a 0.01 m/s speed step for the velocity loop, a
  0.01 rad/s yaw-rate step for the yaw-rate loop, each for :data:`CHECK_SECONDS`.
  A loop that is stable in continuous time can still diverge when sampled if its
  fastest closed-loop pole :math:`p` has :math:`|p| T_s` of order 1 or more.

These are what ``metrics.md`` reports in its notes, so that a fall in Section 7 comes with
the reason. The tuner (``twddr_gen.tune``) does the full analysis and design.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from ..controllers.cascade import Cascade
from ..linear import loops
from ..params import DEFAULT, Params
from ..closedloop.engine import RunSpec, simulate, state_vector

__all__ = ["CHECK_SECONDS", "loop_checks", "describe_loop_checks"]

CHECK_SECONDS = 3.0  #: length of each small-step run [s]


def _continuous(loop_name: str, gains: Any, params: Params | None) -> dict[str, Any]:
    try:
        if loop_name == "pitch":
            lp, g = loops.pitch_loop(params), gains.pitch
        elif loop_name == "velocity":
            lp, g = loops.velocity_loop(gains.pitch, params), gains.velocity
        else:
            lp, g = loops.yaw_rate_loop(params), gains.yaw_rate
        poles = np.linalg.eigvals(loops.closed_loop(lp, g).A)
    except (loops.LoopPlantError, ValueError, np.linalg.LinAlgError) as exc:
        return {"continuous_stable": None, "continuous_note": str(exc).splitlines()[0]}
    # A pole at the origin is the pitch loop's drift of v (the PID integrator cancels a
    # plant zero at 0): marginal, not unstable.
    moving = poles[np.abs(poles) > 1e-6]
    max_re = float(moving.real.max()) if moving.size else 0.0
    fastest = float(np.abs(poles).max()) if poles.size else 0.0
    unstable = sorted(float(p.real) for p in moving if p.real >= 0.0 and p.imag >= 0.0)
    return {"continuous_stable": bool(max_re < 0.0), "continuous_max_real_1_s": max_re,
            "continuous_unstable_poles_1_s": unstable, "fastest_pole_1_s": fastest}


def _sampled(loop_name: str, gains: Any, params: Params | None, sample_time_s: float,
             max_step_s: float, use_c: bool | None) -> dict[str, Any]:
    if loop_name == "pitch":
        c = Cascade(gains, sample_time_s=sample_time_s, velocity_loop=False, yaw_rate_loop=False)
        tr = simulate(RunSpec(c, CHECK_SECONDS, params or DEFAULT, x0=state_vector(alpha=0.01), max_step_s=max_step_s, use_c=use_c))
        step, err = 0.01, tr["alpha"]
    elif loop_name == "velocity":
        c = Cascade(gains, sample_time_s=sample_time_s, yaw_rate_loop=False)
        tr = simulate(RunSpec(c, CHECK_SECONDS, params or DEFAULT, v_ref=0.01, max_step_s=max_step_s, use_c=use_c))
        step, err = 0.01, 0.01 - tr["v"]
    else:
        c = Cascade(gains, sample_time_s=sample_time_s, velocity_loop=False)
        tr = simulate(RunSpec(c, CHECK_SECONDS, params or DEFAULT, theta_dot_ref=0.01, max_step_s=max_step_s, use_c=use_c))
        step, err = 0.01, 0.01 - tr["theta_dot"]
    out: dict[str, Any] = {"sampled_fell": tr.fell, "sampled_message": tr.message}
    if not tr.fell:
        out["sampled_final_error_fraction"] = float(abs(err[-1]) / step)
    return out


def loop_checks(gains: Any, params: Params | None = None, sample_time_s: float = 1e-3,
                max_step_s: float = 1e-3, use_c: bool | None = None) -> dict[str, dict[str, Any]]:
    """Both checks for each loop: ``{"pitch": {...}, "velocity": {...}, "yaw_rate": {...}}``."""
    out = {}
    for name in ("pitch", "velocity", "yaw_rate"):
        d = _continuous(name, gains, params)
        d.update(_sampled(name, gains, params, sample_time_s, max_step_s, use_c))
        fp = d.get("fastest_pole_1_s")
        if fp is not None:
            d["fastest_pole_times_Ts"] = fp * sample_time_s
        out[name] = d
    return out


def describe_loop_checks(checks: dict[str, dict[str, Any]], sample_time_s: float) -> list[str]:
    """Plain sentences, one per loop, for metrics.md."""
    names = {"pitch": "pitch loop", "velocity": "velocity loop (pitch loop closed inside)",
             "yaw_rate": "yaw-rate loop"}
    lines = []
    for key, d in checks.items():
        cont = d.get("continuous_stable")
        if cont is None:
            c_txt = f"continuous loop not analysed ({d.get('continuous_note', '')})"
        elif cont:
            c_txt = (f"continuous closed loop stable (slowest moving pole at "
                     f"{d['continuous_max_real_1_s']:.3g} 1/s, fastest |p| = {d['fastest_pole_1_s']:.3g} 1/s)")
        else:
            re_txt = ", ".join(f"+{r:.3g}" for r in d["continuous_unstable_poles_1_s"])
            c_txt = f"continuous closed loop UNSTABLE (poles with Re = {re_txt} 1/s)"
        if d["sampled_fell"]:
            s_txt = f"sampled at {sample_time_s * 1e3:g} ms on the nonlinear model, a small step: {d['sampled_message']}"
            if cont and d.get("fastest_pole_times_Ts", 0.0) > 1.0:
                s_txt += (f" -- the sampling breaks it: |p| T_s = {d['fastest_pole_times_Ts']:.3g}, "
                          "far beyond what a 1-sample delay allows")
        else:
            frac = d.get("sampled_final_error_fraction", math.nan)
            s_txt = (f"sampled at {sample_time_s * 1e3:g} ms on the nonlinear model, a small step: upright, "
                     f"error after {CHECK_SECONDS:g} s = {frac:.1%} of the step")
        lines.append(f"{names[key]}: {c_txt}; {s_txt}.")
    return lines

"""PID loop analysis and design for the three loops of paper Fig. 9.

Modules
-------
analysis
    One loop under one gain set: stability (poles and Nyquist count), margins both ways,
    Ms, step metrics, hidden modes, sampled-data check.
design
    :class:`Targets`, :func:`check_targets`, :func:`design_gains` (staged ITAE
    minimization with the targets as constraints), :func:`analyse_gains`.
report
    Figures and ``report.md``; :class:`Section` for extra report sections.
__main__
    The CLI, ``python -m twddr_gen.tune``.

Programmatic use:

>>> from twddr_gen.tune import run_tune, write_outputs, Section
>>> result = run_tune()                              # doctest: +SKIP (Table 1 params and gains)
>>> write_outputs(result, "out/tune", extra_sections=[Section("Title", "markdown")])  # doctest: +SKIP
"""

from __future__ import annotations

import time
from pathlib import Path
from typing import Callable, Sequence

import numpy as np

from ..core.output import output_folder
from ..config.gains import TABLE1, write_gains
from ..config.profiles import Profile, write_profile
from ..controllers.cascade import LoopGains
from ..linear.analysis import LoopAnalysis, Margins, StepMetrics, analyse_loop
from ..config.targets import Targets
from ..config.uncertainty import Uncertainty
from ..linear.design import Design, TargetCheck, analyse_gains, check_targets, design_gains
from ..model import model_id
from ..params import DEFAULT, Motor, Params
from .report import Section, TuneResult, loop_figures, render_report

__all__ = [
    "Targets",
    "TargetCheck",
    "LoopAnalysis",
    "Margins",
    "StepMetrics",
    "Design",
    "Section",
    "TuneResult",
    "analyse_loop",
    "analyse_gains",
    "check_targets",
    "design_gains",
    "robust_models",
    "run_tune",
    "write_outputs",
]


def robust_models(uncertainty: Uncertainty, nominal: Params, n_design: int, n_pool: int, n_check: int, seed: int
                  ) -> tuple[list[tuple[str, Params]], list[tuple[str, Params]], list[tuple[str, Params]]]:
    """The design models (both ends of ``c`` when it is uncertain, then ``n_design``
    draws), the pool (``n_pool`` further draws) and the check models (``n_check`` more),
    labelled. Draw ``i`` comes from ``SeedSequence(seed, spawn_key=(i,))``: no draw is in
    two sets."""
    design: list[tuple[str, Params]] = []
    for name, dist in uncertainty.entries:
        if name == "c":
            lo, hi = dist.bounds(nominal.c)
            design += [(f"c = {lo:.3g}", nominal.replace(c=lo)), (f"c = {hi:.3g}", nominal.replace(c=hi))]
    draws = []
    for i in range(n_design + n_pool + n_check):
        robot, _ = uncertainty.sample(nominal, np.random.default_rng(np.random.SeedSequence(seed, spawn_key=(i,))))
        draws.append((f"draw {i}", robot))
    return design + draws[:n_design], draws[n_design:n_design + n_pool], draws[n_design + n_pool:]


def run_tune(params: Params | None = None, targets: Targets | None = None, baseline: LoopGains | None = None,
             baseline_label: str = "Table 1", params_source: str = "Table 1 (defaults)",
             defaulted: Sequence[str] = (),
             progress: Callable[[str], None] | None = None,
             start: LoopGains | None = None,
             models: Sequence[tuple[str, Params]] = (),
             pool: Sequence[tuple[str, Params]] = (),
             motor: Motor | None = None, workers: int = 1) -> TuneResult:
    """Analyse a baseline gain set (Table 1 by default), then design gains; no files written.

    Parameters
    ----------
    params : Params, optional
        Robot parameters; Table 1 by default.
    targets : Targets, optional
    baseline : LoopGains, optional
        Gains to analyse first and to start the design from; :data:`twddr_gen.config.gains.TABLE1`.
    baseline_label : str
        Their name in the report.
    params_source, defaulted
        For the report: where the parameters came from and which keys were defaulted.
    progress : callable, optional
        Called with one line of text per finished loop analysis and design stage.
    start : LoopGains, optional
        Extra starting point of the design search; default ``baseline``. A profile's
        tuning passes Table 1 here, so that the designed gains depend only on the robot
        and the targets, not on the gains the profile held before.
    models : sequence of (label, Params)
        A robust design: every target must also hold on each of these models
        (:func:`twddr_gen.linear.design.design_gains`).
    pool : sequence of (label, Params)
        Robust design: robots the worst violators join the design models from.
    motor : Motor, optional
        The robot's DC motor (:func:`twddr_gen.params.load_robot`): the baseline is analysed
        and the gains designed on the plant the cascade sees through the inverted motor law
        (:func:`twddr_gen.model.driven_linear_matrices`), every robust model with the same
        motor. None: the torque model.
    workers : int
        Processes the robust design evaluates its models in (``design_gains``'s ``workers``).

    Raises
    ------
    twddr_gen.linear.pid.LoopPlantError
        A loop plant is uncontrollable (or a PID improper).
    """

    params = params or DEFAULT
    targets = targets or Targets()
    baseline = baseline or TABLE1
    say = progress or (lambda line: None)
    seconds: dict[str, float] = {}
    t0 = time.perf_counter()
    if motor is not None:
        say(f"motor-driven plant: n_g = {motor.n_g:g}, K_t = {motor.K_t:g} N m/A, K_b = {motor.K_b:g} V s/rad, "
            f"R_a = {motor.R_a:g} ohm, J_m = {motor.J_m:g} kg m^2, V_max = {motor.V_max:g} V; loops designed "
            "through the inverted motor law (model.driven_linear_matrices)")
    analyses, checks = analyse_gains(baseline, params, targets, baseline_label, motor)
    seconds["analysis"] = time.perf_counter() - t0
    for a in analyses:
        if a.stable:
            m = a.margins
            gm = f"GM up {m.gm_up_db:.1f} dB" if m.gm_up != float("inf") else "GM up inf"
            if m.gm_down is not None:
                gm += f", GM down {m.gm_down_db:.1f} dB"
            text = (f"stable, PM {m.pm:.1f} deg at {m.w_pm:.3g} rad/s, {gm}, Ms {m.ms:.3g}"
                    + (f", UNSTABLE when sampled (|z| = {a.sampled_radius:.3g})" if a.sampled_radius >= 1 else ""))
        else:
            text = f"UNSTABLE (closed-loop poles up to Re = {max(a.poles.real):.3g} 1/s)"
        say(f"{a.loop.name}: {baseline_label} gains: {text}")
    t1 = time.perf_counter()
    design = design_gains(params, targets, baseline if start is None else start,
                          progress=lambda loop, msg: say(f"{loop}: {msg}"), models=models, pool=pool,
                          motor=motor, workers=workers)
    seconds["design"] = time.perf_counter() - t1
    for dl in design.loops:
        a = dl.analysis
        m = a.margins_sampled
        fails = [c for c in dl.checks if not c.ok]
        status = "meets every target" if not fails else "FAILS " + "; ".join(c.text for c in fails)
        say(f"{dl.loop}: designed kp={dl.gains.kp:.4g} ki={dl.gains.ki:.4g} kd={dl.gains.kd:.4g}: "
            f"PM {m.pm:.1f} deg, Ms {m.ms:.3g}, crossover {a.margins.crossover:.3g} rad/s: {status}")
    return TuneResult(params, params_source, tuple(defaulted), targets, baseline_label, baseline, analyses,
                      checks, design, seconds, model_id(), motor)


def write_outputs(result: TuneResult, out_dir: str | Path, extra_sections: Sequence[Section] = (),
                  command: str = "python -m twddr_gen.tune", profile: Profile | None = None) -> Path:
    """Write ``report.md``, the PNGs and ``gains.toml`` into ``out_dir``, all or nothing.

    With ``profile`` (a :class:`twddr_gen.config.profiles.Profile`, normally the tuned profile
    with the designed gains) also ``profile.toml``.

    Written with :func:`twddr_gen.core.output.output_folder`: into a temporary folder beside
    ``out_dir``, renamed into place at the end; an existing ``out_dir`` is replaced (as a
    whole) only then. On any error the temporary folder is removed and ``out_dir`` is left
    as it was.

    Raises
    ------
    twddr_gen.core.output.OutputError
        ``out_dir`` exists and is not a folder, or is the current directory (an
        :class:`OSError`, raised before anything is written).

    Returns
    -------
    Path
        ``out_dir``.
    """
    out_dir = Path(out_dir)
    with output_folder(out_dir) as tmp:
        t0 = time.perf_counter()
        figures = {}
        for b, dl in zip(result.baseline, result.design.loops):
            figures[dl.loop] = loop_figures([b, dl.analysis], tmp, dl.loop)
        d = result.design
        tg = result.targets
        comment = (f"Designed by `{command}` for {result.params_source}.\n"
                   f"Targets: PM >= {tg.pm_deg:g} deg, GM >= {tg.gm_db:g} dB, Ms <= {tg.ms:g}, "
                   f"crossover ratio >= {tg.crossover_ratio:g}, pitch settling < {tg.pitch_settling_s:g} s, "
                   f"T_s = {tg.sample_time_s:g} s.\n"
                   + ("Every target met." if d.met else
                      "NOT every target met: " + "; ".join(f"{c.loop} {c.text}" for c in d.failures())))
        write_gains(tmp / "gains.toml", d.gains, comment=comment)
        if profile is not None:
            write_profile(tmp / "profile.toml", profile, comment=comment)
        result.seconds["report"] = time.perf_counter() - t0
        text = render_report(result, figures, extra_sections, "gains.toml", command)
        (tmp / "report.md").write_text(text, encoding="utf-8")
    return out_dir

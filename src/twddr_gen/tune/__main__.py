"""``python -m twddr_gen.tune``: analyse Table 1's gains, design new ones, write a report.

Usage::

    python -m twddr_gen.tune [--method pid|lqr] [--profile paper|recommended|FILE] [--params F] [--out DIR]
                             [--pm DEG] [--gm DB] [--ms X] [--gains F] [--ratio X]
                             [--settling S] [--sample-time S] [--max-crossover W] [--quiet]
                             [--robust [--uncertainty F] [--robust-samples N] [--pool-samples N] [--check-samples N]
                              [--robust-seed S]] [--workers N]

Writes ``DIR/report.md`` (default ``out/tune``), root-locus, Bode and step PNGs per
loop, ``DIR/gains.toml`` (the designed gains, in the format
``python -m twddr_gen.simulate --gains`` reads) and ``DIR/profile.toml`` (the profile
with its gains replaced by the designed ones; ``twddr_gen/data/profiles/recommended.toml``
is that file for ``--profile recommended``). The report ends with the nonlinear
closed-loop check of experiment 7.1 under the profile's settings with both gain sets.
Everything is written into a temporary directory and moved into place at the end, so
``DIR`` is never half-written.

``--method lqr`` designs the LQR of :mod:`twddr_gen.linear.lqr` instead (Bryson limits from the
profile's ``[lqr.limits]``, its sample time and torque limit) and writes ``lqr.json``,
``gains.toml`` (an ``[lqr]`` table), ``profile.toml`` and ``report.md`` with the profile's PID
cascade beside it (:mod:`twddr_gen.tune.lqr_tune`); the PID design options do not apply.

With ``--profile`` (default ``paper``): the design targets come from the profile's
``[tune]`` table and its sample time, the analysed gain set is the profile's gains,
and the design search starts from Table 1 (so the result depends only on the robot and
the targets). ``--gains`` and the target options override the profile's values.

The robot: ``--params FILE``, else the profile's ``[profile] robot``, else Table 1. A robot
file with a ``[motor]`` table (:func:`twddr_gen.params.load_robot`) is designed for on the
plant the cascade sees through the inverted motor law
(:func:`twddr_gen.model.driven_linear_matrices`); the progress lines and the report say so,
with the motor's numbers, and the 7.1 check runs through the motors. A bad ``[motor]`` table
is bad input (exit 2).

With ``--robust`` the design is made for the robot's uncertainty (``--uncertainty FILE``,
else the profile's ``[uncertainty]``, else the study defaults of
:data:`twddr_gen.config.uncertainty.DEFAULT_UNCERTAINTY`): every target must hold on the
nominal robot, on the two ends of the friction range ``c`` (the pitch plant's gain goes as
``1/c``: the least known parameter moves the loops most) and on ``--robust-samples``
robots drawn from the uncertainty; the report's section "Robust design" gives the worst
case of each target over these and over ``--check-samples`` further draws the design
never saw.

Exit codes
----------
0
    Done; the designed gains meet every target.
2
    Bad input (unreadable or invalid parameter or gain file, a bad option value, an
    uncontrollable plant, an unusable output directory): one line on stderr, nothing
    written.
3
    Done, but no gains found meet every target: the report and ``gains.toml`` hold the
    closest gains found, and stderr names each failed target with its value.
"""

from __future__ import annotations

import argparse
import dataclasses
import math
import os
import shlex
import sys
import time
from pathlib import Path
from typing import Any, Sequence

from ..core.errors import TwddrError
from ..core.cli import Parser, UsageError, command, fail
from ..core.output import check_output_folder
from ..core.schema import SettingError
from ..config.gains import TABLE1, load_gains
from ..config.profiles import ProfileError, load_profile, profile_robot
from ..controllers.pid import DEFAULT_SAMPLE_TIME_S
from ..config.uncertainty import UncertaintyError, choose_uncertainty
from ..linear.design import check_models
from ..linear.loops import LoopPlantError
from ..params import DEFAULT, Motor, Params, load_robot
from . import robust_models, run_tune, write_outputs
from .lqr_tune import run_lqr_tune, write_lqr_outputs
from .input_loop_report import input_loop_section
from .report import Section, closed_loop_71_section, robust_section

EXIT_OK = 0
EXIT_TARGETS_NOT_MET = 3

PROG = "python -m twddr_gen.tune"
#: Bounds of the robust design's draws (each a model every candidate is evaluated on) and its processes.
MAX_SAMPLES = 10000
MAX_WORKERS = 256


class _BadInput(TwddrError):
    pass


def _number(name: str, lo: float, hi: float, what: str, lo_open: bool = True):
    def parse(text: str) -> float:
        try:
            x = float(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{name} {text!r} is not a number; give {what}") from None
        ok = math.isfinite(x) and (x > lo if lo_open else x >= lo) and x < hi
        if not ok:
            raise argparse.ArgumentTypeError(f"{name} {text} is out of range; give {what}")
        return x
    return parse


def build_parser() -> argparse.ArgumentParser:
    p = Parser(prog=PROG, description=(
        "Analyse the three PID loops of the two-wheeled robot (pitch, forward velocity, yaw rate) "
        "with Table 1's gains on the linear model, design gains that meet the targets, and write "
        "report.md, PNGs and gains.toml."),
        epilog="Exit codes: 0 every target met; 2 bad input (one line on stderr, nothing written); "
               "3 no gains meet every target (closest written, failures on stderr).")
    p.add_argument("--method", choices=("pid", "lqr"), default="pid",
                   help="pid (default): design the cascade's three PIDs; lqr: a discrete LQR with integral action "
                        "(Bryson limits from the profile's [lqr.limits]), reported beside the profile's PIDs")
    p.add_argument("--profile", metavar="P", default=None,
                   help="paper (default), recommended, realistic or a profile TOML file: design targets, sample time, "
                        "the gains analysed and the settings of the 7.1 check")
    p.add_argument("--params", metavar="F", help="TOML robot file, with a [motor] table for a motor-driven robot "
                   "(default: the profile's [profile] robot, else paper Table 1)")
    p.add_argument("--out", metavar="DIR", default="out/tune", help="output directory (default: out/tune)")
    p.add_argument("--gains", metavar="F", help="gain file to analyse (and start from) instead of Table 1")
    p.add_argument("--pm", metavar="DEG", type=_number("--pm", 0, 90, "a phase margin in (0, 90) deg"),
                   default=None, help="minimum phase margin [deg] (default 45)")
    p.add_argument("--gm", metavar="DB", type=_number("--gm", 0, 60, "a gain margin in (0, 60) dB"),
                   default=None, help="minimum gain margin, both ways where they exist [dB] (default 6)")
    p.add_argument("--ms", metavar="X", type=_number("--ms", 1, 100, "a peak sensitivity in (1, 100)"),
                   default=None, help="maximum peak sensitivity Ms (default 2)")
    p.add_argument("--ratio", metavar="X", type=_number("--ratio", 1, 1e3, "a ratio in [1, 1000)", False),
                   default=None, help="minimum pitch/velocity crossover ratio (default 5)")
    p.add_argument("--settling", metavar="S", type=_number("--settling", 0, 1e3, "a time > 0 s"),
                   default=None, help="maximum pitch settling time [s] (default 1)")
    p.add_argument("--sample-time", metavar="S", type=_number("--sample-time", 0, 1, "a time in (0, 1) s"),
                   default=None, help="controller sample time [s] (default 0.001, as twddr_gen.controllers.pid)")
    p.add_argument("--max-crossover", metavar="W", type=_number("--max-crossover", 0, 1e9, "a frequency > 0"),
                   default=None, help="highest allowed crossover [rad/s] (default pi/(10 T_s))")
    p.add_argument("--robust", action="store_true",
                   help="design for the uncertainty set: every target on the nominal robot, both ends of c and "
                        "--robust-samples drawn robots; worst cases in the report")
    p.add_argument("--uncertainty", metavar="F",
                   help="with --robust: uncertainty file (default: the profile's [uncertainty], else masses and "
                        "lengths +-20 %%, c 0.3-1.5, body moments +-20 %%)")
    p.add_argument("--robust-samples", metavar="N", type=_count("--robust-samples", 0, MAX_SAMPLES), default=None,
                   help="with --robust: drawn robots the design must hold on (default: the profile's, else 4)")
    p.add_argument("--pool-samples", metavar="N", type=_count("--pool-samples", 0, MAX_SAMPLES), default=None,
                   help="with --robust: drawn robots the worst violators join the design from (default: the "
                        "profile's, else 32)")
    p.add_argument("--check-samples", metavar="N", type=_count("--check-samples", 0, MAX_SAMPLES), default=None,
                   help="with --robust: further drawn robots the design is only checked on (default: the "
                        "profile's, else 32)")
    p.add_argument("--robust-seed", metavar="S", type=_count("--robust-seed", 0, 2 ** 32 - 1), default=None,
                   help="with --robust: seed of the draws (default: the profile's, else 0)")
    p.add_argument("--workers", metavar="N", type=_count("--workers", 1, MAX_WORKERS), default=os.cpu_count() or 1,
                   help="a robust design's (--robust, or a profile's [tune] robust): processes its models are "
                        f"evaluated in (default: one per core, {os.cpu_count() or 1} here); the design is the same "
                        "with any number")
    p.add_argument("--quiet", action="store_true", help="no progress lines")
    return p


def _count(name: str, lo: int, hi: int):
    def parse(text: str) -> int:
        try:
            n = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{name} {text!r} is not an integer; give an integer >= {lo}") from None
        if n < lo:
            raise argparse.ArgumentTypeError(f"{name} {n} is out of range; give an integer >= {lo}")
        if n > hi:
            raise argparse.ArgumentTypeError(f"{name} {n} is above {hi}; give an integer from {lo} to {hi}")
        return n
    return parse


@command(PROG)
def main(argv: Sequence[str] | None = None) -> int:
    """Run the CLI; returns the exit code (module docstring)."""
    try:
        args = build_parser().parse_args(argv)
    except UsageError as exc:
        return fail(PROG, f"{exc}; see --help")
    t_start = time.perf_counter()

    def say(line: str) -> None:
        if not args.quiet:
            print(f"[{time.perf_counter() - t_start:5.1f} s] {line}", flush=True)

    try:
        try:
            profile = load_profile(args.profile or "paper")
        except ProfileError as exc:
            raise _BadInput(str(exc)) from None
        given = {"pm_deg": args.pm, "gm_db": args.gm, "ms": args.ms, "crossover_ratio": args.ratio,
                 "pitch_settling_s": args.settling, "max_crossover_rad_s": args.max_crossover,
                 "robust": True if args.robust else None, "robust_samples": args.robust_samples,
                 "pool_samples": args.pool_samples, "check_samples": args.check_samples,
                 "robust_seed": args.robust_seed, "sample_time_s": args.sample_time}
        overrides: dict[str, Any] = {k: v for k, v in given.items() if v is not None}
        if not args.profile:  # the paper's targets at the default sample time, no computation delay
            overrides.setdefault("sample_time_s", DEFAULT_SAMPLE_TIME_S)
            overrides["delay_samples"] = 0
        try:
            targets = profile.targets(**overrides)
        except ValueError as exc:
            raise _BadInput(str(exc)) from None
        try:  # the 7.1 check and the LQR run the profile at the design's sample time: refused now, not after it
            profile.settings.replace(sample_time_s=targets.sample_time_s,
                                     max_step_s=min(profile.settings.max_step_s, targets.sample_time_s))
        except SettingError as exc:
            what = "--sample-time" if args.sample_time is not None else "the design's sample time"
            raise _BadInput(f"{what} {targets.sample_time_s:g} s does not fit profile {profile.name}: {exc}") from None
        try:
            motor: Motor | None = None
            robot = args.params or profile_robot(profile)
            if robot:
                params, motor, defaulted = load_robot(robot)
                source = str(args.params) if args.params else f"robot {profile.robot} (the profile's [profile] robot)"
                if motor is not None:
                    source += " with DC motors (the design is on the motor-driven plant)"
            else:
                params, defaulted, source = DEFAULT, [], "Table 1 (defaults)"
            if args.profile and profile.settings.gains != TABLE1:
                baseline, label = profile.settings.gains, f"profile {profile.name}"
            else:
                baseline, label = None, "Table 1"
            if args.gains:
                baseline, label = load_gains(args.gains), f"given ({Path(args.gains).name})"
                for name, g in baseline:
                    if g.kd != 0.0 and g.derivative_filter_s <= 0.0:
                        raise _BadInput(f"{args.gains}: {name}.derivative_filter_s = 0 with kd = {g.kd:g}: "
                                        "the tuner needs a filtered derivative; give derivative_filter_s > 0")
        except TwddrError as exc:
            raise _BadInput(str(exc)) from None
        out = Path(args.out)
        if out.exists() and not out.is_dir():
            raise _BadInput(f"--out {out} exists and is not a directory; give a directory")
        parent = out.parent if str(out.parent) else Path(".")
        if parent.exists() and not parent.is_dir():
            raise _BadInput(f"--out {out}: {parent} is not a directory")
        try:
            parent.mkdir(parents=True, exist_ok=True)
        except OSError as exc:
            raise _BadInput(f"--out {out}: cannot create {parent} ({exc.strerror})") from None
        try:
            check_output_folder(out)
        except TwddrError as exc:
            raise _BadInput(f"--out {exc}") from None

        if args.method == "lqr":
            pid_only = [name for name, value in (("--pm", args.pm), ("--gm", args.gm), ("--ms", args.ms),
                                                 ("--ratio", args.ratio), ("--settling", args.settling),
                                                 ("--max-crossover", args.max_crossover),
                                                 ("--robust", args.robust or None), ("--uncertainty", args.uncertainty),
                                                 ("--robust-samples", args.robust_samples),
                                                 ("--pool-samples", args.pool_samples),
                                                 ("--check-samples", args.check_samples),
                                                 ("--robust-seed", args.robust_seed)) if value is not None]
            if pid_only:
                raise _BadInput(f"{', '.join(pid_only)} apply to --method pid only; the LQR's limits are the "
                                "profile's [lqr.limits]")
            sample_time = targets.sample_time_s
            settings = profile.settings.replace(sample_time_s=sample_time,
                                                max_step_s=min(profile.settings.max_step_s, sample_time),
                                                lqr=dataclasses.replace(profile.settings.lqr, sample_time_s=sample_time,
                                                                        K=()),
                                                controller="pid")
            if baseline is not None:
                settings = settings.replace(gains=baseline)
            try:
                lres = run_lqr_tune(params, settings, profile.name, source, motor, progress=say)
            except LoopPlantError as exc:
                raise _BadInput(str(exc)) from None
            command = " ".join(["python -m twddr_gen.tune"] + [shlex.quote(a) for a in
                                                               (argv if argv is not None else sys.argv[1:])])
            designed = profile.replace_settings(lqr=lres.design.gains)
            try:
                write_lqr_outputs(lres, out, command, designed)
            except OSError as exc:
                raise _BadInput(f"--out {out}: cannot write ({exc.strerror or exc})") from None
            say(f"wrote {out / 'report.md'}, {out / 'lqr.json'}, {out / 'gains.toml'}, {out / 'profile.toml'} in "
                f"{time.perf_counter() - t_start:.1f} s")
            return EXIT_OK

        design_models: list[tuple[str, Params]] = []
        pool: list[tuple[str, Params]] = []
        check_models_: list[tuple[str, Params]] = []
        how = ""
        if targets.robust:
            try:
                uncertainty, unc_text = choose_uncertainty(args.uncertainty, profile.uncertainty, profile.name)
                if not uncertainty.entries:
                    raise _BadInput("--robust: the uncertainty is empty; give --uncertainty FILE with ranges")
                design_models, pool, check_models_ = robust_models(
                    uncertainty, params, targets.robust_samples, targets.pool_samples, targets.check_samples,
                    targets.robust_seed)
            except UncertaintyError as exc:
                raise _BadInput(str(exc)) from None
            how = (f"Uncertainty: {unc_text}. Design models: the nominal robot and {len(design_models)} more "
                   f"(both ends of c where it is uncertain, and {targets.robust_samples} draws, seed "
                   f"{targets.robust_seed}); every target must hold on each. Then up to 3 rounds of "
                   f"constraint generation: the 2 robots of a pool of {len(pool)} further draws that violate the "
                   "targets most join the design models and the design is refined. Check models: "
                   f"{len(check_models_)} further draws the design never saw, checked only.")
            say(f"robust design on {len(design_models) + 1} models, checked on {len(check_models_)} more")
        elif args.uncertainty or args.robust_samples is not None or args.check_samples is not None \
                or args.robust_seed is not None or args.pool_samples is not None:
            raise _BadInput("--uncertainty, --robust-samples, --check-samples and --robust-seed need --robust; "
                            "add --robust or leave them out")
        try:
            result = run_tune(params, targets, baseline, label, source, defaulted, progress=say,
                              start=TABLE1 if args.profile else None, models=design_models, pool=pool,
                              motor=motor, workers=args.workers)
        except LoopPlantError as exc:
            raise _BadInput(str(exc)) from None
        extra: list[Section] = []
        if targets.robust and result.design.robust is not None:
            checked = (check_models(result.design.gains, check_models_, targets, motor, args.workers)
                       if check_models_ else None)
            if checked is not None:
                say(f"checked on {len(check_models_)} further draws: " + (
                    "every target holds on each" if checked.met else
                    f"{sum(not m.met for m in checked.models)} fail a target"))
            extra.append(robust_section(result.design.robust, checked, how))
        command = " ".join(["python -m twddr_gen.tune"] + [shlex.quote(a) for a in
                                                           (argv if argv is not None else sys.argv[1:])])
        sim = profile.settings.replace(sample_time_s=targets.sample_time_s,
                                       max_step_s=min(profile.settings.max_step_s, targets.sample_time_s))
        section = closed_loop_71_section([(label, result.baseline_gains), ("designed", result.design.gains)],
                                         params, sim, profile.name, motor)
        say("7.1 closed-loop check with both gain sets done")
        extra.append(input_loop_section(result.design.gains, sim, params, motor))
        say("loops at the plant input with the delay and the estimators done")
        designed_profile = profile.replace_settings(gains=result.design.gains)
        try:
            write_outputs(result, out, extra_sections=extra + [section], command=command,
                          profile=designed_profile)
        except OSError as exc:
            raise _BadInput(f"--out {out}: cannot write ({exc.strerror or exc})") from None
    except _BadInput as exc:
        return fail(PROG, str(exc))
    say(f"wrote {out / 'report.md'}, {out / 'gains.toml'}, {out / 'profile.toml'} and 9 PNGs "
        f"in {time.perf_counter() - t_start:.1f} s")
    if not result.design.met:
        for c in result.design.failures():
            sys.stderr.write(f"{PROG}: target not met: {c.loop}: {c.name}: {c.text} (closest found)\n")
        return EXIT_TARGETS_NOT_MET
    return EXIT_OK


if __name__ == "__main__":
    raise SystemExit(main())

"""``python -m twddr_gen.robust``: the command line of a robustness study.

Usage::

    python -m twddr_gen.robust [SCENARIO ...|all] [--runs N] [--seed S] [--profile P]
                               [--params F] [--uncertainty F|none] [--scheduler ADDRESS]
                               [--workers N] [--out DIR] [--plant rolling|mujoco] [--controller pid|lqr] [--quiet]
    python -m twddr_gen.robust roa [--profile P] [--params F] [--out DIR] [--grid N]

Runs every scenario ``--runs`` times (run ``i`` of every scenario shares its disturbance
seed and its sampled robot), on a LocalCluster of ``--workers`` processes or on the
cluster at ``--scheduler``, and writes runs.csv, summary.json, report.md and the PNGs
into ``--out`` (default ``out/robust``) at once. The robot's uncertainty: ``--uncertainty
FILE``, else the profile's ``[uncertainty]``, else
:data:`twddr_gen.config.uncertainty.DEFAULT_UNCERTAINTY`; ``--uncertainty none`` studies
the disturbance seeds alone. ``--plant mujoco`` runs every run on the robot with contacts
(:mod:`twddr_gen.closedloop.contact`) instead of the rolling model.

Exit codes: 0 done; 2 bad input (one line on stderr, nothing written); 130 interrupted
(nothing written).
"""

from __future__ import annotations

import functools
import os
import sys
import time
from pathlib import Path
from typing import Sequence

from ..core.errors import TwddrError
from ..core.cli import Parser, UsageError, command, fail
from ..core.output import OutputError, check_output_folder
from ..config.profiles import DEFAULT_PROFILE, load_profile, robot_for
from ..config.settings import CONTROLLERS
from ..core.schema import SettingError
from ..config.uncertainty import choose_uncertainty
from ..closedloop.contact import MISSING_MESSAGE, PLANTS, check_robot, mujoco_available
from ..linear.estimation import kalman_for
from ..closedloop.scenarios import SCENARIO_IDS
from ..closedloop.study import plan_runs, run_chunk
from .execute import SchedulerError, check_scheduler, execute
from .outputs import write_study
from .roa_output import roa_main

__all__ = ["PROG", "main"]

PROG = "python -m twddr_gen.robust"
#: Runs per scenario a study may take (``--runs``): 9 scenarios of it take hours on two cores.
MAX_RUNS = 100_000
#: LocalCluster worker processes (``--workers``).
MAX_WORKERS = 256


def _parser() -> Parser:
    p = Parser(prog=PROG, description="Robustness of a profile: Monte-Carlo over disturbance seeds and the "
               "robot's parameters, on Dask.")
    p.add_argument("scenarios", nargs="*", metavar="SCENARIO", help=f"{', '.join(SCENARIO_IDS)} or all (default all)")
    p.add_argument("--runs", type=int, default=100, metavar="N", help="runs per scenario (default 100)")
    p.add_argument("--seed", type=int, default=0, metavar="S", help="study seed (default 0)")
    p.add_argument("--profile", default=DEFAULT_PROFILE, metavar="P",
                   help="paper (default), recommended, realistic or a file")
    p.add_argument("--params", metavar="F", help="nominal robot (TOML, with [motor] for a motor-driven robot; "
                   "default: the profile's [profile] robot, else Table 1)")
    p.add_argument("--uncertainty", metavar="F|none", help="uncertainty file, or none (default: the profile's "
                   "[uncertainty], else masses and lengths +-20 %%, c 0.3-1.5, body moments +-20 %%)")
    p.add_argument("--scheduler", metavar="ADDRESS", help="a running Dask scheduler, tcp://host:port "
                   "(default: a LocalCluster)")
    p.add_argument("--workers", type=int, default=os.cpu_count() or 1, metavar="N",
                   help="LocalCluster worker processes (default: one per core)")
    p.add_argument("--out", default="out/robust", metavar="DIR", help="output folder (default out/robust)")
    p.add_argument("--controller", choices=CONTROLLERS, default=None,
                   help="pid: the cascade; lqr: the profile's [lqr] (default: the profile's [simulation] controller)")
    p.add_argument("--plant", choices=PLANTS, default="rolling",
                   help="rolling: the derived model (default); mujoco: the robot with contacts (MuJoCo)")
    p.add_argument("--quiet", action="store_true", help="no progress lines")
    return p


def _scenarios(names: Sequence[str]) -> list[str]:
    if not names or list(names) == ["all"]:
        return list(SCENARIO_IDS)
    for n in names:
        if n not in SCENARIO_IDS:
            raise UsageError(f"unknown scenario {n!r}; give {', '.join(SCENARIO_IDS)}, all or roa")
    return list(dict.fromkeys(names))


@command(PROG)
def main(argv: Sequence[str] | None = None) -> int:
    """Run the command; returns the exit code (module docstring)."""
    argv = list(sys.argv[1:] if argv is None else argv)
    if argv[:1] == ["roa"]:
        return roa_main(argv[1:])
    try:
        args = _parser().parse_args(argv)
        scenarios = _scenarios(args.scenarios)
        if args.runs < 1:
            raise UsageError(f"--runs {args.runs} must be at least 1")
        if args.runs > MAX_RUNS:
            raise UsageError(f"--runs {args.runs} is above {MAX_RUNS} runs per scenario; give at most {MAX_RUNS} "
                             "(a study's rates are within 0.3 % at that many)")
        if not 0 <= args.seed < 2 ** 32:
            raise UsageError(f"--seed {args.seed} must be an integer in [0, {2 ** 32 - 1}]")
        if not 1 <= args.workers <= MAX_WORKERS:
            raise UsageError(f"--workers {args.workers} must be from 1 to {MAX_WORKERS}")
        if args.scheduler is not None:
            check_scheduler(args.scheduler)
        if args.plant == "mujoco" and not mujoco_available():
            raise UsageError(MISSING_MESSAGE)
        try:
            check_output_folder(args.out)
        except OutputError as exc:
            raise UsageError(f"--out {exc}") from None
        profile = load_profile(args.profile)
        chosen = robot_for(profile, args.params)  # --params overrides the profile's [profile] robot
        nominal, motor = chosen.params, chosen.motor
        uncertainty, unc_text = choose_uncertainty(args.uncertainty, profile.uncertainty, profile.name)
        if args.plant == "mujoco":
            try:
                check_robot(nominal, profile.settings.mu, motor)
            except ValueError as exc:
                raise UsageError(f"--plant mujoco: {args.params or 'the robot'}: {exc}") from None
        t_plan = time.perf_counter()
        settings = profile.settings
        if args.controller is not None:
            try:
                settings = settings.replace(controller=args.controller)
            except SettingError as exc:
                raise UsageError(f"--controller {args.controller}: {exc}") from None
        if settings.controller == "lqr" and (settings.lqr.inputs == "voltage") != (motor is not None):
            raise UsageError(f"lqr.inputs = {settings.lqr.inputs!r} does not fit the robot; design the LQR for it: "
                             "python -m twddr_gen.tune --method lqr")
        kalman = kalman_for(settings, nominal, motor)  # the firmware's filter, on the nominal robot
        runs = plan_runs(scenarios, args.runs, args.seed, uncertainty, nominal)
        plan_s = time.perf_counter() - t_plan
    except TwddrError as exc:  # the toolkit's every user-facing error (twddr_gen.core.errors)
        return fail(PROG, str(exc))

    last = [0.0]

    def progress(done: int, total: int, elapsed: float) -> None:
        now = time.perf_counter()
        if args.quiet or (now - last[0] < 1.0 and done < total):
            return
        last[0] = now
        left = elapsed / done * (total - done) if done else float("nan")
        print(f"[{elapsed:6.1f} s] {done}/{total} runs, about {left:.0f} s left", file=sys.stderr, flush=True)

    try:
        result = execute(runs, settings, workers=args.workers, scheduler=args.scheduler, progress=progress,
                         task=functools.partial(run_chunk, plant=args.plant, motor=motor, kalman=kalman))
    except SchedulerError as exc:
        return fail(PROG, str(exc))
    except KeyboardInterrupt:
        print(f"{PROG}: interrupted; nothing written", file=sys.stderr)
        return 130
    summary = result.summary(plan_s, seed=args.seed, runs_per_scenario=args.runs, profile=profile.name,
                             controller=settings.controller, plant=args.plant,
                             motor=None if motor is None else motor.as_dict(), uncertainty=unc_text,
                             sampled=list(uncertainty.names))
    profile_arg = args.profile if args.profile in ("paper", "recommended") else str(Path(args.profile))
    if args.controller is not None:  # the replay commands run the same controller
        profile_arg += f" --controller {args.controller}"
    sampled = list(runs[0].sampled) if runs and runs[0].sampled else []
    try:
        written = write_study(args.out, runs, result.rows, summary, sampled=sampled, profile_arg=profile_arg,
                              title=f"Robustness of the `{profile.name}` profile"
                              + (" with the LQR" if settings.controller == "lqr" else "")
                              + f": {args.runs} runs per scenario"
                              + (" with contacts (MuJoCo)" if args.plant == "mujoco" else "")
                              + ("" if motor is None else f", driven by DC motors (n_g = {motor.n_g:g})"),
                              plant=args.plant, motor=motor, params_arg=args.params)
    except KeyboardInterrupt:
        print(f"{PROG}: interrupted; nothing written", file=sys.stderr)
        return 130
    if not args.quiet:
        for sc in scenarios:
            e = summary[sc]
            lo, hi = e["upright_ci95"]
            print(f"{sc:7s} upright {100 * e['upright_rate']:5.1f} % [{100 * lo:.1f}, {100 * hi:.1f}]  "
                  f"valid {100 * e['valid_rate']:5.1f} %" +
                  (f"  held {100 * e['held_rate']:5.1f} %" if "held_rate" in e else ""))
        print(f"wrote {len(written)} files to {args.out}/ ({len(result.rows)} runs in "
              f"{summary['study']['wall_s']:.2f} s on {result.workers} workers)")
    return 0

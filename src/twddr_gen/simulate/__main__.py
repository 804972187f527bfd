"""``python -m twddr_gen.simulate``: the experiments of paper Section 7, plots and metrics.

Usage::

    python -m twddr_gen.simulate [SCENARIO ...|all] [--profile paper|recommended|FILE]
                                 [--params F] [--gains F] [--seed N] [--out DIR]
                                 [--sample-time S] [--duration-scale X | --duration S]
                                 [--mu MU] [--integrator auto|c|python]
                                 [--plant rolling|mujoco] [--controller pid|lqr]

SCENARIO is a run id (7.1, 7.2, 7.3a-7.3d, 7.4ccw, 7.4cw, 7.5), 7.3 or 7.4 for the
group, or ``all`` (the default). The profile (:mod:`twddr_gen.config.profiles`; default
``paper``) gives gains, planner, limits, disturbances, run lengths, sample time, mu and
seed; ``--gains``, ``--seed``, ``--sample-time``, ``--mu`` and the duration options
override its parts, ``--params`` gives the robot (default: the profile's ``[profile] robot``,
else Table 1). ``--plant mujoco`` runs the same
controller, planner and disturbances against the robot as a MuJoCo model with contacts
(:mod:`twddr_gen.closedloop.contact`; needs ``pip install '.[mujoco]'``) instead of the derived
rolling model (``rolling``, the default); a robot file with a ``[motor]`` table is driven
through its motors on either plant. ``--controller lqr`` runs the LQR of the profile's
``[lqr]`` (or of a ``--gains`` file's, as ``python -m twddr_gen.tune --method lqr`` writes it)
in place of the cascade (:mod:`twddr_gen.controllers.lqr`). Writes ``<id>.png``, ``metrics.json``
and ``metrics.md`` into DIR (default ``out/<profile name>``). Bad input (an unknown
scenario, a malformed profile, gains or parameter file, a non-positive sample time or
duration) gives one line on stderr and exit code 2, and nothing is written.
"""

from __future__ import annotations

import argparse
import math
import sys
from typing import Sequence

from ..core.errors import TwddrError
from .. import model
from ..core.cli import Parser, UsageError, command, fail
from ..core.output import OutputError, check_output_folder
from ..config.gains import TABLE1, load_gain_file
from ..config.settings import CONTROLLERS
from ..config.profiles import DEFAULT_PROFILE, load_profile, robot_for
from ..core.schema import SettingError
from ..closedloop.contact import MISSING_MESSAGE, PLANTS, check_robot, mujoco_available
from .runner import expand_scenarios, run_experiments

PROG = "python -m twddr_gen.simulate"


def _parser() -> argparse.ArgumentParser:
    p = Parser(prog=PROG, description="Closed-loop experiments of paper Section 7 on the derived model.")
    p.add_argument("scenarios", nargs="*", metavar="SCENARIO",
                   help="7.1 7.2 7.3a 7.3b 7.3c 7.3d 7.4ccw 7.4cw 7.5, 7.3, 7.4 or all (default all)")
    p.add_argument("--profile", default=DEFAULT_PROFILE, metavar="P",
                   help="paper (default: Table 1, no limits), recommended, realistic (a motor-driven robot) or a "
                        "profile TOML file")
    p.add_argument("--params", metavar="F",
                   help="robot parameter TOML file, with [motor] for a motor-driven robot (default: the profile's "
                        "[profile] robot, else Table 1, r = 0.05 m)")
    p.add_argument("--gains", metavar="F", help="gain TOML file as twddr_gen.tune writes it (default: the profile's)")
    p.add_argument("--controller", choices=CONTROLLERS, default=None,
                   help="pid: the cascade of Fig. 9; lqr: the LQR of the profile's (or --gains') [lqr] table "
                        "(default: the profile's [simulation] controller, pid in the shipped ones)")
    p.add_argument("--seed", type=int, default=None, metavar="N",
                   help="seed of the random disturbances (default: the profile's)")
    p.add_argument("--out", default=None, metavar="DIR", help="output folder (default out/<profile name>)")
    p.add_argument("--sample-time", type=float, default=None, metavar="S",
                   help="controller sample time in s (default: the profile's, 0.001 in both shipped ones)")
    g = p.add_mutually_exclusive_group()
    g.add_argument("--duration-scale", type=float, metavar="X", help="multiply every run length by X")
    g.add_argument("--duration", type=float, metavar="S", help="make every run S seconds long")
    p.add_argument("--mu", type=float, default=None,
                   help="friction coefficient for the slip flag (default: the profile's, 1)")
    p.add_argument("--integrator", choices=("auto", "c", "python"), default="auto",
                   help="the whole loop in C (auto: where built and the run allows: the cascade or the LQR, exact "
                        "states or the complementary or Kalman estimator, a delay of at most 16 samples; elsewhere "
                        "the Python loop with the C RK4) or the "
                        "Python loop, the reference (python: with the Python RK4)")
    p.add_argument("--plant", choices=PLANTS, default="rolling",
                   help="rolling: the derived model (default); mujoco: the robot with contacts (MuJoCo), "
                        "where wheels can slip, lift and the robot roll over")
    p.add_argument("--quiet", action="store_true", help="no progress lines")
    return p


@command(PROG)
def main(argv: Sequence[str] | None = None) -> int:
    """Entry point; returns the exit code."""
    try:
        args = _parser().parse_args(argv)
    except UsageError as exc:
        return fail(PROG, str(exc))
    try:
        run_ids = expand_scenarios(args.scenarios)
    except KeyError as exc:
        return fail(PROG, exc.args[0])
    for name, value in (("--sample-time", args.sample_time), ("--duration", args.duration),
                        ("--duration-scale", args.duration_scale), ("--mu", args.mu)):
        if value is not None and not (math.isfinite(value) and value > 0.0):
            return fail(PROG, f"{name} {value:g} must be a positive number")
    if args.seed is not None and not 0 <= args.seed < 2 ** 32:
        return fail(PROG, f"--seed {args.seed} must be an integer in [0, {2 ** 32 - 1}]")
    if args.plant == "mujoco" and not mujoco_available():
        return fail(PROG, MISSING_MESSAGE)
    try:
        profile = load_profile(args.profile)
        chosen = robot_for(profile, args.params)  # --params overrides the profile's [profile] robot
        robot, params, motor, defaulted = chosen.path, chosen.params, chosen.motor, chosen.defaulted
        gains, lqr = (load_gain_file(args.gains) if args.gains else (None, None))
        gains = gains or profile.settings.gains
        lqr = lqr or profile.settings.lqr
    except TwddrError as exc:
        return fail(PROG, str(exc))
    base = profile.settings
    try:
        lengths = base.run_lengths
        if args.duration is not None:
            lengths = lengths.uniform(args.duration)
        elif args.duration_scale is not None:
            lengths = lengths.scaled(args.duration_scale)
        changes: dict = {"gains": gains, "run_lengths": lengths, "lqr": lqr}
        if args.controller is not None:
            changes["controller"] = args.controller
        if args.sample_time is not None:
            changes.update(sample_time_s=args.sample_time, max_step_s=min(base.max_step_s, args.sample_time))
        if args.mu is not None:
            changes["mu"] = args.mu
        if args.seed is not None:
            changes["seed"] = args.seed
        settings = base.replace(**changes)
        if settings.controller == "lqr" and (settings.lqr.inputs == "voltage") != (motor is not None):
            return fail(PROG, f"lqr.inputs = {settings.lqr.inputs!r} does not fit the robot "
                        f"({'a motor' if motor is not None else 'no [motor]'}); design the LQR for it: python -m "
                        "twddr_gen.tune --method lqr")
    except (SettingError, ValueError) as exc:
        return fail(PROG, str(exc))
    if args.plant == "mujoco":
        try:
            check_robot(params, settings.mu, motor)
        except ValueError as exc:
            return fail(PROG, f"--plant mujoco: {args.params or 'the robot'}: {exc}")
    out = args.out if args.out is not None else f"out/{profile.name}"
    try:
        check_output_folder(out)
    except OutputError as exc:
        return fail(PROG, f"--out {exc}")
    use_c = {"auto": None, "c": True, "python": False}[args.integrator]
    if use_c:

        if model.c_library() is None:
            return fail(PROG, "--integrator c: the compiled C model is not built; reinstall with a C compiler")

    if defaulted and args.params:
        print(f"{args.params}: {', '.join(defaulted)} not given, using Table 1's values", file=sys.stderr)
    if settings.controller == "lqr":
        gains_source = f"LQR ({args.gains or f'profile {profile.name}'}'s [lqr], twddr_gen.controllers.lqr)"
    elif args.gains:
        gains_source = f"{args.gains}"
    elif gains == TABLE1:
        gains_source = "Table 1 (derivative filter 5 ms)"
    else:
        gains_source = f"profile {profile.name}"
    params_source = args.params or (f"{profile.robot} (the profile's robot)" if robot else "Table 1 (r = 0.05 m)")
    if motor is not None:
        params_source += (f" with DC motors (n_g = {motor.n_g:g}, V_max = {motor.V_max:g} V; "
                          "torque demands become voltages through the inverted motor law)")
        if args.plant == "mujoco":
            params_source += "; with contacts the rotor is MuJoCo's joint armature n_g^2 J_m (twddr_gen.closedloop.mjcf)"

    def progress(rid: str, t: float, d: float) -> None:
        if not args.quiet:
            print(f"  {rid}: {t:.0f}/{d:.0f} s simulated", file=sys.stderr, flush=True)

    run_experiments(run_ids, out, settings, params, gains_source=gains_source,
                    params_source=params_source, use_c=use_c, progress=progress, profile_name=profile.name,
                    motor=motor, plant=args.plant)
    extra = (f" (and {len(run_ids)} of the estimates against the truth)"
             if settings.estimator.kind != "none" else "")
    print(f"wrote {len(run_ids)} plot(s){extra}, metrics.json and metrics.md to {out}/")
    return 0


if __name__ == "__main__":
    sys.exit(main())

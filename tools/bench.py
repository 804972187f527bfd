"""``python -m tools.bench``: how fast the closed-loop simulation runs, and why.

The benchmark is the paper's longest run, the 41 s moving-target pursuit (7.4ccw) at
1 kHz control (41,000 control steps, one RK4 step of 1 ms each). It prints:

1. wall time and real-time factor (simulated seconds per wall second) of the whole loop in
   C (:mod:`twddr_gen.closedloop.cloop`, the default; its float-controller build too) beside the
   Python loop (the reference: one compiled C RK4 step per control step, via ctypes), best
   and median of a few alternated repetitions;
   and the ``realtime_factor`` that ``python -m twddr_gen.simulate`` writes to ``metrics.json``
   for the same run, each in a fresh process (cold caches, first calls, fresh memory); and,
   where valgrind is installed, the instructions a step of the C loop takes (callgrind, inside
   ``twddr_loop_advance``: the same count whatever else the host does, where its timings drift);
2. the same for the fallback (RK4 in Python over the generated pure-Python right-hand
   side), and for the fast path with the planner's NumPy ``Planner.update`` instead of
   the engine's float version, to show what each choice buys;
3. the same run on the plant with contacts (MuJoCo, ``--plant mujoco``: 10 MuJoCo steps
   of 0.1 ms per control step), when MuJoCo is installed, beside the rolling model's;
4. the cost of each part of one control step (timeit), and a cProfile summary of one
   fast-path run.

Table 1's gains cannot be timed on this run: their velocity loop makes the robot fall
within milliseconds. The benchmark runs the ``recommended`` profile (its gains, limits
and moving target), or another profile given with ``--profile``, with the gains of a
file given with ``--gains`` if one is.

Usage::

    python -m tools.bench [--profile P] [--gains F] [--repeat N] [--fresh N] [--no-fallback]
                              [--no-mujoco] [--no-profile] [--no-callgrind]
"""

from __future__ import annotations

import argparse
import cProfile
import ctypes
import io
import json
import pstats
import re
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
import timeit
from pathlib import Path
from typing import Any, Sequence

from twddr_gen.core.errors import TwddrError
from twddr_gen import model
from .benchdata import Figure, save
from .hoststat import StealMeter
from twddr_gen.config.gains import load_gains
from twddr_gen.config.profiles import load_profile
from twddr_gen.config.settings import SimSettings
from twddr_gen.controllers.cascade import Cascade
from twddr_gen.controllers.planner import Planner
from twddr_gen.closedloop import cloop
from twddr_gen.closedloop.contact import mujoco_available
from twddr_gen.closedloop.engine import Trajectory
from twddr_gen.closedloop.scenarios import build_scenario, run_scenario

RUN_ID = "7.4ccw"
#: The real-time factor the whole loop in C aims at on this run.
TARGET_RTF = 5000.0
#: The label of the compiled loop's line.
_C_LOOP = "whole loop in C (the default)"


def _run(settings: SimSettings, use_c: bool | None, plant: str = "rolling", c_loop: bool | None = None,
         precision: str = "double") -> Trajectory:
    """One run of :data:`RUN_ID` under ``settings`` (the profile's cascade, limits and planner)."""
    return run_scenario(build_scenario(RUN_ID, settings), settings, use_c=use_c, plant=plant, c_loop=c_loop,
                        precision=precision)


def _line(label: str, walls: list[float], sim_s: float, message: str) -> str:
    best = min(walls)
    med = statistics.median(walls)
    return (f"  {label:44s} wall {best:7.3f} s (median {med:.3f}, n={len(walls)})   "
            f"{sim_s / best:7.0f}x real time (median {sim_s / med:.0f}x)   [{message}]")


def _rhs_in_c(lib: Any, p: Any, rounds: int = 9) -> tuple[str, dict[str, list[float]]]:
    """One right-hand side in C, torque model against motor model: 100,000 RK4 steps in one call
    (so that ctypes costs nothing), best of 9 alternated runs, divided by the 4 right-hand sides
    of a step."""
    steps = 100_000
    x0 = (0.0, 0.0, 0.2, 0.05, 0.3, 0.1, -0.1)
    mv = (ctypes.c_double * 6)(*model.motor_vector().tolist())
    h, ns = ctypes.c_double(1e-6), ctypes.c_int(steps)
    torque, motor = lib["twddr_rk4_step"], lib["twddr_motor_rk4_step"]
    torque.restype = motor.restype = None
    u_t = (ctypes.c_double * 4)(0.5, 0.4, 0.0, 0.0)
    u_v = (ctypes.c_double * 4)(3.0, 2.0, 0.0, 0.0)
    calls = (("torque", lambda z: torque(z, u_t, p, h, ns, z)), ("motor", lambda z: motor(z, u_v, p, mv, h, ns, z)))
    times: dict[str, list[float]] = {"torque": [], "motor": []}
    for _ in range(rounds):  # alternated, so that a busy machine slows both alike; the best of each
        for name, call in calls:
            z = (ctypes.c_double * 7)(*x0)
            t0 = time.perf_counter()
            call(z)
            times[name].append(time.perf_counter() - t0)
    best = {name: min(ts) / (4 * steps) for name, ts in times.items()}
    per_rhs_ns = {name: [1e9 * x / (4 * steps) for x in ts] for name, ts in times.items()}
    return (f"  C right-hand side: torque model {best['torque'] * 1e9:5.1f} ns, motor model "
            f"{best['motor'] * 1e9:5.1f} ns ({best['motor'] / best['torque']:.2f}x)"), per_rhs_ns


def _fresh_line(profile: str, gains: str | None, count: int) -> tuple[str, list[float]]:
    """The run as ``python -m twddr_gen.simulate`` makes it, each time in a fresh process: the
    ``realtime_factor`` of its ``metrics.json`` (its wall time: the call that sets the C loop up,
    runs it and assembles the trajectory), best and median of ``count``."""
    factors = []
    with tempfile.TemporaryDirectory() as tmp:
        cmd = [sys.executable, "-m", "twddr_gen.simulate", RUN_ID, "--profile", profile, "--out", tmp, "--quiet"]
        if gains:
            cmd += ["--gains", gains]
        for _ in range(count):
            subprocess.run(cmd, check=True, capture_output=True)
            factors.append(json.loads((Path(tmp) / "metrics.json").read_text())[RUN_ID]["realtime_factor"])
    return (f"  {'fresh process: simulate, its metrics.json':44s} {max(factors):7.0f}x real time best, median "
            f"{statistics.median(factors):.0f}x (n={count})"), factors


#: One run of the benchmark in a child process (argv: profile, gains file or "").
_ONE_RUN = (
    "import sys\n"
    "from tools.bench import _run\n"
    "from twddr_gen.config.gains import load_gains\n"
    "from twddr_gen.config.profiles import load_profile\n"
    "s = load_profile(sys.argv[1]).settings\n"
    "s = s.replace(gains=load_gains(sys.argv[2])) if sys.argv[2] else s\n"
    "_run(s, use_c=True, c_loop=True)\n"
)


def _callgrind_line(profile: str, gains: str | None, best_wall_s: float | None = None) -> tuple[str, float | None]:
    """Instructions per control step of the C loop: one run under ``valgrind --tool=callgrind``,
    counting inside ``twddr_loop_advance`` only (the loop, everything it calls, libm included).
    With ``best_wall_s`` (the C loop's best run), also the instructions a nanosecond that run
    retired: the count does not change with the host, so this figure shows the host's speed
    (its set-up and assembly counted in, so a little low)."""
    if shutil.which("valgrind") is None:
        return "  instructions a step (callgrind): valgrind not installed, not counted", None
    with tempfile.TemporaryDirectory() as tmp:
        cmd = ["valgrind", "--tool=callgrind", "--collect-atstart=no", "--toggle-collect=twddr_loop_advance",
               f"--callgrind-out-file={Path(tmp) / 'cg.out'}", sys.executable, "-c", _ONE_RUN, profile, gains or ""]
        res = subprocess.run(cmd, capture_output=True, text=True)
    found = re.search(r"Collected : (\d+)", res.stderr)
    if res.returncode != 0 or found is None:
        return f"  instructions a step (callgrind): valgrind failed (exit {res.returncode}), not counted", None
    settings = load_profile(profile).settings
    steps = round(build_scenario(RUN_ID, settings).duration_s / settings.sample_time_s)
    per_step = int(found.group(1)) / steps
    rate = "" if best_wall_s is None else (f"; the best run above: {per_step * steps / best_wall_s * 1e-9:.1f} "
                                           "a ns, fewer on a slower host")
    return (f"  {'instructions a step of the C loop (callgrind)':44s} {per_step:7.0f} "
            f"(twddr_loop_advance and all it calls, {steps} steps){rate}"), per_step


def _parts(gains: Any, quick: bool = False) -> tuple[list[str], list[Figure]]:
    """Cost of each part of one control step, in microseconds per call (5 timeit repeats; ``quick``:
    one repeat of a tenth as many calls, to check that the bench runs)."""
    n = 10_000 if quick else 100_000
    repeat = 1 if quick else 5
    out: list[str] = []
    figs: list[Figure] = []

    def timed(name: str, label: str, fn: Any, number: int, scale: float = 1e6, unit: str = "us") -> None:
        samples = [scale * x / number for x in timeit.repeat(fn, number=number, repeat=repeat)]
        figs.append(Figure(name, label, unit, samples))
        out.append(f"  {label:46s}{min(samples):7.2f} {unit}")

    lib = model.c_library()
    if lib is not None:
        f = lib["twddr_rk4_step"]
        f.restype = None
        z = (ctypes.c_double * 7)(0, 0, 0, 0.01, 0, 0, 0)
        u = (ctypes.c_double * 4)()
        p = (ctypes.c_double * 12)(*model.param_vector().tolist())
        h, one = ctypes.c_double(1e-3), ctypes.c_int(1)
        timed("rk4_ctypes_us", "C RK4 step via ctypes (4 right-hand sides)", lambda: f(z, u, p, h, one, z), n)
        line, per_rhs = _rhs_in_c(lib, p, rounds=1 if quick else 9)
        out.append(line)
        figs.append(Figure("rhs_torque_ns", "one right-hand side in C, torque model", "ns", per_rhs["torque"]))
        figs.append(Figure("rhs_motor_ns", "one right-hand side in C, motor model", "ns", per_rhs["motor"]))
    zl = [0.0, 0.0, 0.0, 0.01, 0.0, 0.0, 0.0]
    timed("python_rk4_us", "Python RK4 step (model.rk4_step, use_c=False)",
          lambda: model.rk4_step(zl, (0.0, 0.0, 0.0, 0.0), use_c=False), n // 20)
    c = Cascade(gains)
    c.reset()
    timed("cascade_us", "Cascade.update (3 PIDs)", lambda: c.update(1.0, 0.1, 0.01, 0.5, 0.05), n)
    pl = Planner()
    timed("planner_us", "Planner.step (floats)", lambda: pl.step(10.0, 5.0, 1.0, 2.0, 0.3, 1.0), n)
    return out, figs


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point; returns the exit code."""
    ap = argparse.ArgumentParser(prog="python -m tools.bench", description=__doc__.splitlines()[0])
    ap.add_argument("--profile", metavar="P", default="recommended",
                    help="profile to time (default: recommended)")
    ap.add_argument("--gains", metavar="F", help="gain file (default: the profile's gains)")
    ap.add_argument("--repeat", type=int, default=15,
                    help="repetitions of the fast path (default 15: the host's speed drifts)")
    ap.add_argument("--fresh", type=int, default=5, metavar="N",
                    help="runs of `python -m twddr_gen.simulate` in fresh processes (default 5; 0: none)")
    ap.add_argument("--no-fallback", action="store_true", help="skip the slow Python path")
    ap.add_argument("--no-mujoco", action="store_true", help="skip the plant with contacts (MuJoCo)")
    ap.add_argument("--no-profile", action="store_true", help="skip the cProfile summary")
    ap.add_argument("--no-callgrind", action="store_true", help="skip the instruction count (valgrind)")
    ap.add_argument("--quick", action="store_true", help="time the parts of a step once, briefly (a smoke test)")
    ap.add_argument("--save", action="store_true",
                    help="save the figures to docs/bench/sim.json (make bench does; then python -m tools.benchdata)")
    args = ap.parse_args(argv)
    try:
        profile = load_profile(args.profile)
        gains = load_gains(args.gains) if args.gains else profile.settings.gains
    except TwddrError as exc:
        print(f"python -m tools.bench: error: {exc}", file=sys.stderr)
        return 2
    settings = profile.settings.replace(gains=gains)
    sc = build_scenario(RUN_ID, settings)
    lib = model.c_library()
    steps = round(sc.duration_s / settings.sample_time_s)
    print(f"benchmark: {RUN_ID}, {sc.title}; {sc.duration_s:g} s at "
          f"{1 / settings.sample_time_s:g} Hz control = {steps} steps; "
          f"profile {profile.name}, gains: {args.gains or 'the profile' + chr(39) + 's'}")
    print(f"compiled C model: {'loaded' if lib is not None else 'NOT available (fallback only)'}")
    print("wall time of the simulation itself (loop and ground forces; no start-up, no plotting):")
    figures: list[Figure] = []
    steal_percent = None
    run_how = f"{RUN_ID} ({sc.duration_s:g} s simulated), profile {profile.name}, real-time factor of each run"
    if lib is not None:
        kinds: list[tuple[str, str, dict[str, Any], float | None]] = [
            ("python_loop_rtf", "Python loop: C RK4 step + float planner", {"c_loop": False}, None)]
        if cloop.library() is not None:
            kinds.insert(0, ("c_loop_rtf", _C_LOOP, {"c_loop": True}, TARGET_RTF))
        if cloop.library("float") is not None:
            kinds.insert(1, ("c_loop_float_rtf", "whole loop in C, float controller",
                             {"c_loop": True, "precision": "float"}, None))
        walls: dict[str, list[float]] = {label: [] for _, label, _, _ in kinds}
        last: dict[str, Trajectory] = {}
        with StealMeter() as steal:
            for _ in range(max(1, args.repeat)):  # alternated, so that a busy machine slows all alike
                for _, label, kw, _ in kinds:
                    last[label] = _run(settings, use_c=True, **kw)
                    walls[label].append(last[label].wall_s)
            for name, label, _, target in kinds:
                print(_line(label, walls[label], last[label].simulated_s, last[label].message))
                figures.append(Figure(name, f"{RUN_ID}: {label}", "x",
                                      [last[label].simulated_s / w for w in walls[label]], better="higher",
                                      target=target, how=run_how + " (alternated repetitions)"))
            if args.fresh > 0 and cloop.library() is not None:
                line, factors = _fresh_line(args.profile, args.gains, args.fresh)
                print(line)
                figures.append(Figure("fresh_rtf", f"{RUN_ID}: `python -m twddr_gen.simulate` in a fresh process",
                                      "x", factors, better="higher", target=TARGET_RTF,
                                      how="the realtime_factor of its metrics.json (set-up, run, assembly)"))
        print(steal.line())
        steal_percent = steal.percent
        if cloop.library() is not None:
            c_walls = walls.get(_C_LOOP)
            per_step = None
            if not args.no_callgrind:
                line, per_step = _callgrind_line(args.profile, args.gains, min(c_walls) if c_walls else None)
                print(line)
            if c_walls:
                figures.append(Figure("c_loop_step_us", f"{RUN_ID}: one control step of the C loop", "us",
                                      [1e6 * w / steps for w in c_walls], instructions=per_step,
                                      how="the C loop's wall time over its steps; instructions: callgrind inside "
                                          "twddr_loop_advance (everything it calls, libm included)"))
    if not args.no_fallback or lib is None:
        tr = _run(settings, use_c=False)
        print(_line("fallback: Python RK4 (generated rhs_scalar)", [tr.wall_s], tr.simulated_s, tr.message))
        figures.append(Figure("fallback_rtf", f"{RUN_ID}: fallback, Python RK4 over the generated code", "x",
                              [tr.simulated_s / tr.wall_s], better="higher", how="no C compiler: one run"))
    if not args.no_mujoco:
        if mujoco_available():
            runs = [_run(settings, use_c=None, plant="mujoco") for _ in range(max(1, min(3, args.repeat)))]
            print(_line("with contacts: MuJoCo, 10 steps of 0.1 ms", [r.wall_s for r in runs], runs[-1].simulated_s,
                        runs[-1].message))
            figures.append(Figure("mujoco_rtf", f"{RUN_ID}: with contacts (MuJoCo, 10 steps of 0.1 ms a period)",
                                  "x", [r.simulated_s / r.wall_s for r in runs], better="higher"))
        else:
            print("  with contacts: MuJoCo not installed (pip install '.[mujoco]'), not timed")
    print("cost of the parts of one control step:")
    lines, part_figures = _parts(gains, quick=args.quick)
    for line in lines:
        print(line)
    figures += part_figures
    if not args.no_profile:
        prof = cProfile.Profile()
        prof.enable()
        _run(settings, use_c=True if lib is not None else False, c_loop=False)
        prof.disable()
        buf = io.StringIO()
        pstats.Stats(prof, stream=buf).sort_stats("tottime").print_stats(10)
        text = buf.getvalue()
        start = text.find("   ncalls")
        print("cProfile of one run of the Python loop, top 10 by own time (under the profiler everything is "
              "slower; the ctypes call is counted in simulate's own time):")
        print(text[start:].rstrip() if start >= 0 else text.rstrip())
    if args.save:
        save("sim", "Simulation speed (`make bench`)", "make bench", figures, steal_percent=steal_percent)
    return 0


if __name__ == "__main__":
    sys.exit(main())

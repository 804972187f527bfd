r"""``python -m twddr_gen.firmware``: the C controller's configuration and test vectors for a firmware build.

The controller a robot runs is the C library in ``src/twddr_gen/csrc/twddr_control.[ch]``
(hand-written C99, no allocation, no globals, no I/O). This command writes, into ``--out``:

``twddr_config.h``
    The structs of a profile's controller, filled by the Python side from the same
    :class:`~twddr_gen.controllers.cascade.Cascade` and
    :class:`~twddr_gen.controllers.planner.Planner` objects the simulator runs
    (:mod:`twddr_gen.sim.cloop`), as C99 designated initializers:
    ``TWDDR_CASCADE`` (the whole cascade of Fig. 9, the velocity and yaw-rate loops on),
    ``TWDDR_PLANNER`` (eq. 58-67), ``TWDDR_SAMPLE_TIME_S``, and, for the software-in-the-loop
    program, the robot's parameter vector ``TWDDR_PARAMS`` and the RK4 step. No parser in C:
    every number is the one the Python controller uses, printed to round trip
    (``repr``); a float build (``-DTWDDR_FLOAT``) rounds each to the nearest float.
``vectors.txt``
    Test vectors from a run of the Python loop (the reference): at each control step the
    controller's inputs (target, pose, measured pitch, speed and yaw rate) and its outputs
    (the planner's set points, the cascade's wheel torques), one line each, so that a user
    can replay them on their own target and build (``csrc/firmware/twddr_replay.c``; ``make
    firmware`` does it for the double and the float build). The run is stationary target
    7.3a on the torque-driven robot with exact states and no computation delay (what the
    controller itself computes, without sensors; the estimator is tested in
    ``tests/test_cloop.py``).

Usage::

    python -m twddr_gen.firmware [--profile P] [--duration S] [--out DIR]
"""

from __future__ import annotations

import ctypes
import math
from pathlib import Path
from typing import Any, Sequence

import numpy as np

from . import model
from ._cli import Parser, UsageError, fail
from ._output import OutputError, check_output_folder, output_folder
from .config.profiles import ProfileError, load_profile, profile_robot
from .controllers.cascade import Cascade
from .controllers.planner import Planner
from .params import DEFAULT, load_robot
from .sim import cloop
from .sim.engine import simulate, substeps
from .sim.scenarios import build_scenario

__all__ = ["VECTOR_COLUMNS", "VECTOR_RUN", "c_initializer", "config_header", "vectors", "main"]

PROG = "python -m twddr_gen.firmware"
#: The run the test vectors come from.
VECTOR_RUN = "7.3a"
#: Columns of vectors.txt: inputs of the controller, then its outputs.
VECTOR_COLUMNS: tuple[str, ...] = ("target_x", "target_y", "x", "y", "theta", "alpha", "v", "theta_dot",
                                   "v_sp", "theta_dot_sp", "tau_L", "tau_R")


def _literal(value: float) -> str:
    """A C double literal that parses back to ``value`` exactly (``repr``), or HUGE_VAL."""
    if math.isinf(value):
        return "HUGE_VAL" if value > 0 else "-HUGE_VAL"
    text = repr(float(value))
    return text if any(ch in text for ch in ".en") else text + ".0"


def c_initializer(struct: Any, indent: int = 4) -> str:
    """A ctypes struct of :mod:`twddr_gen.sim.cloop` as a C99 designated initializer (nested)."""
    pad = " " * indent
    lines = []
    for name, ftype in struct._fields_:
        value = getattr(struct, name)
        if isinstance(value, ctypes.Structure):
            lines.append(f"{pad}.{name} = {c_initializer(value, indent + 4)},")
        elif isinstance(value, (ctypes.Array, ctypes._Pointer)):
            continue  # buffers and state arrays: zero
        elif ftype in (ctypes.c_int, ctypes.c_int64, ctypes.c_uint8):
            lines.append(f"{pad}.{name} = {int(value)},")
        else:
            lines.append(f"{pad}.{name} = {_literal(value)},")
    return "{\n" + "\n".join(lines) + "\n" + " " * (indent - 4) + "}"


def _controller(settings: Any) -> tuple[Cascade, Planner]:
    cascade = Cascade(settings.gains, settings.actuator, settings.sample_time_s, velocity_loop=True, yaw_rate_loop=True)
    return cascade, Planner(settings.planner)


def config_header(profile_name: str, settings: Any, params: Any) -> str:
    """The text of ``twddr_config.h`` for a profile's settings and robot (module docstring)."""
    S = cloop._structs(ctypes.c_double)
    cascade, planner = _controller(settings)
    cs, ps = S["Cascade"](), S["Planner"]()
    cloop._fill_cascade(cs, cascade)
    cloop._fill_planner(ps, planner)
    ts = settings.sample_time_s
    nsub = substeps(ts, settings.max_step_s)
    p = ", ".join(_literal(v) for v in model.param_vector(params).tolist())
    return "\n".join([
        f"/* twddr_config.h: the controller of profile {profile_name!r}, written by `{PROG}`.",
        " * Do not edit: rerun the command (or `make firmware`). Every number is the Python controller's",
        " * (twddr_gen.sim.cloop fills the structs from the Cascade and Planner the simulator runs). */",
        "#ifndef TWDDR_CONFIG_H",
        "#define TWDDR_CONFIG_H",
        "",
        "#include <math.h>",
        "#include \"twddr_control.h\"",
        "",
        f"#define TWDDR_SAMPLE_TIME_S {_literal(ts)} /* controller period T_s [s] */",
        f"#define TWDDR_N_SUB {nsub} /* RK4 steps per period in the software-in-the-loop plant */",
        f"#define TWDDR_MODEL_ID \"{model.model_id()}\" /* the generated model the SIL plant must be */",
        "",
        "/* The cascade of Fig. 9, all three loops on (reset it with twddr_cascade_reset before a run). */",
        f"static const twddr_cascade TWDDR_CASCADE = {c_initializer(cs)};",
        "",
        "/* The planner of eq. (58)-(67) (reset it with twddr_planner_reset). */",
        f"static const twddr_planner TWDDR_PLANNER = {c_initializer(ps)};",
        "",
        "/* The robot's parameter vector of the generated model (model.param_vector), for the SIL plant. */",
        f"static const double TWDDR_PARAMS[12] = {{{p}}};",
        "",
        "#endif /* TWDDR_CONFIG_H */",
        "",
    ])


def vectors(settings: Any, params: Any, duration_s: float) -> np.ndarray:
    """Test vectors (rows of :data:`VECTOR_COLUMNS`) from the Python loop on :data:`VECTOR_RUN`."""
    sc = build_scenario(VECTOR_RUN, settings)
    cascade, planner = _controller(settings)
    tr = simulate(cascade, duration_s, params, planner=planner, target=sc.target, mu=settings.mu,
                  max_step_s=settings.max_step_s, c_loop=False)
    n = len(tr.inputs)
    z = tr.states[:n]
    assert tr.target is not None, "a planner run logs its target"
    cols = [tr.target[:, 0], tr.target[:, 1]] + [z[:, model.STATES.index(k)] for k in
                                                  ("x", "y", "theta", "alpha", "v", "theta_dot")]
    cols += [tr.v_sp, tr.theta_dot_sp, tr.input("tau_L"), tr.input("tau_R")]
    return np.column_stack(cols)


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point; returns the exit code (2 on bad input, nothing written)."""
    ap = Parser(prog=PROG, description=__doc__.splitlines()[0])
    ap.add_argument("--profile", default="recommended", help="profile (default: recommended)")
    ap.add_argument("--duration", type=float, default=5.0, metavar="S",
                    help=f"seconds of {VECTOR_RUN} in the test vectors (default 5)")
    ap.add_argument("--out", default="out/firmware", help="output folder (default out/firmware)")
    try:
        args = ap.parse_args(argv)
    except UsageError as exc:
        return fail(PROG, str(exc))
    if not (math.isfinite(args.duration) and 0 < args.duration <= 600):
        return fail(PROG, f"--duration {args.duration:g} must be in (0, 600] s")
    try:
        profile = load_profile(args.profile)
        path = profile_robot(profile)
    except ProfileError as exc:
        return fail(PROG, str(exc))
    params = load_robot(path)[0] if path else DEFAULT
    try:
        check_output_folder(args.out)
    except OutputError as exc:
        return fail(PROG, f"--out {exc}")
    s = profile.settings
    rows = vectors(s, params, args.duration)
    with output_folder(Path(args.out), keep_others=True) as tmp:
        (tmp / "twddr_config.h").write_text(config_header(profile.name, s, params), encoding="utf-8")
        with open(tmp / "vectors.txt", "w", encoding="utf-8") as f:
            f.write(f"# {len(rows)} control steps of {VECTOR_RUN}, profile {profile.name}, Python loop; "
                    f"columns: {' '.join(VECTOR_COLUMNS)}\n")
            np.savetxt(f, rows, fmt="%.17g")
    print(f"wrote twddr_config.h and vectors.txt ({len(rows)} steps of {VECTOR_RUN}) to {args.out}/")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

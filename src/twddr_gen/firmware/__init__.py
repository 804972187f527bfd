r"""``python -m twddr_gen.firmware``: the C controller's configuration and test vectors for a firmware build.

The controller a robot runs is the C library in ``src/twddr_gen/csrc/twddr_control.[ch]``
(hand-written C99, no allocation, no globals, no I/O). This command writes, into ``--out``:

``twddr_config.h``
    The structs of a profile's controller, filled by the Python side from the same
    :class:`~twddr_gen.controllers.cascade.Cascade` and
    :class:`~twddr_gen.controllers.planner.Planner` objects the simulator runs
    (:mod:`twddr_gen.closedloop.cloop`), as C99 designated initializers:
    ``TWDDR_CASCADE`` (the whole cascade of Fig. 9, the velocity and yaw-rate loops on),
    ``TWDDR_PLANNER`` (eq. 58-67), ``TWDDR_SAMPLE_TIME_S``; ``TWDDR_LQR`` (the profile's
    ``[lqr]``, :class:`~twddr_gen.controllers.lqr.LQR`, where it is designed: ``TWDDR_HAS_LQR``
    is 1) and ``TWDDR_KALMAN`` (the steady-state Kalman filter designed for the profile's robot
    and sensors, :func:`twddr_gen.linear.estimation.kalman_design`, whatever its ``[estimator]``
    kind; ``TWDDR_HAS_KALMAN`` is 0 where its sensors have no noise to design it from); and, for
    the software-in-the-loop program, the robot's parameter vector ``TWDDR_PARAMS`` and the RK4
    step. No parser in C:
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
``vectors_lqr.txt``
    The same for the LQR (where designed): its inputs add the pitch rate (:data:`LQR_VECTOR_COLUMNS`).
``vectors_kalman.txt``
    The Kalman filter's: 7.3a with the cascade on the filter's estimates (the profile's
    sensors, seed and delay, on the torque-driven robot), at each step the IMU's six readings,
    the two encoder counts and the wheel commands held over the step before in, the estimates
    out (:data:`KALMAN_VECTOR_COLUMNS`); ``twddr_replay VECTORS RTOL kalman`` runs
    ``twddr_kalman_update`` on them.

Usage::

    python -m twddr_gen.firmware [--profile P] [--duration S] [--out DIR]
"""

from __future__ import annotations

import ctypes
import dataclasses
import math
from pathlib import Path
from typing import Any, Sequence

import numpy as np

from .. import model
from ..core.cli import Parser, UsageError, command, fail
from ..core.errors import TwddrError
from ..core.output import OutputError, check_output_folder, output_folder
from ..config.profiles import load_profile, profile_robot
from ..config.sensors import G0
from ..core.schema import safe_name
from ..controllers.cascade import Cascade
from ..controllers.estimators import KalmanGain
from ..controllers.lqr import LQR
from ..controllers.planner import Planner
from ..linear.estimation import kalman_design
from ..params import DEFAULT, load_robot
from ..closedloop import cloop
from ..closedloop.engine import simulate, substeps
from ..closedloop.scenarios import build_scenario

__all__ = ["VECTOR_COLUMNS", "LQR_VECTOR_COLUMNS", "KALMAN_VECTOR_COLUMNS", "VECTOR_RUN", "c_initializer",
           "config_header", "kalman_gain", "vectors", "lqr_vectors", "kalman_vectors", "main"]

PROG = "python -m twddr_gen.firmware"
#: The run the test vectors come from.
VECTOR_RUN = "7.3a"
#: Columns of vectors.txt: inputs of the controller, then its outputs.
VECTOR_COLUMNS: tuple[str, ...] = ("target_x", "target_y", "x", "y", "theta", "alpha", "v", "theta_dot",
                                   "v_sp", "theta_dot_sp", "tau_L", "tau_R")
#: Columns of vectors_lqr.txt: the LQR's inputs (the pitch rate too), then its outputs.
LQR_VECTOR_COLUMNS: tuple[str, ...] = ("target_x", "target_y", "x", "y", "theta", "alpha", "v", "theta_dot",
                                       "alpha_dot", "v_sp", "theta_dot_sp", "tau_L", "tau_R")
#: Columns of vectors_kalman.txt: the filter's inputs (IMU, encoder counts, the commands held over the
#: step before), then its estimates.
KALMAN_VECTOR_COLUMNS: tuple[str, ...] = ("gyro_x", "gyro_y", "gyro_z", "accel_x", "accel_y", "accel_z", "count_L",
                                          "count_R", "u_L_before", "u_R_before", "alpha_hat", "v_hat",
                                          "theta_dot_hat", "alpha_dot_hat")


def _literal(value: float) -> str:
    """A C double literal that parses back to ``value`` exactly (``repr``), or HUGE_VAL."""
    if math.isinf(value):
        return "HUGE_VAL" if value > 0 else "-HUGE_VAL"
    text = repr(float(value))
    return text if any(ch in text for ch in ".en") else text + ".0"


def c_initializer(struct: Any, indent: int = 4) -> str:
    """A ctypes struct of :mod:`twddr_gen.closedloop.cloop` as a C99 designated initializer (nested)."""
    pad = " " * indent
    lines = []
    for name, ftype in struct._fields_:
        value = getattr(struct, name)
        if isinstance(value, ctypes.Structure):
            lines.append(f"{pad}.{name} = {c_initializer(value, indent + 4)},")
        elif (isinstance(value, ctypes.Array) and value._type_ in (ctypes.c_double, ctypes.c_float)
              and any(v != 0.0 for v in value)):  # a configuration array (gains, matrices)
            lines.append(f"{pad}.{name} = {{{', '.join(_literal(v) for v in value)}}},")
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


def _lqr(settings: Any) -> LQR | None:
    return LQR(settings.lqr, settings.actuator, settings.sample_time_s) if settings.lqr.designed else None


def kalman_gain(settings: Any, params: Any, motor: Any = None) -> KalmanGain | None:
    """The steady-state Kalman filter for the profile's robot and sensors (module docstring), or None
    where its sensors have no noise to design it from."""
    try:
        return kalman_design(settings.sensors, settings.estimator, settings.sample_time_s, params, motor).gain
    except ValueError:
        return None


def config_header(profile_name: str, settings: Any, params: Any, motor: Any = None) -> str:
    """The text of ``twddr_config.h`` for a profile's settings and robot (module docstring)."""
    S = cloop._structs(ctypes.c_double)
    cascade, planner = _controller(settings)
    cs, ps = S["Cascade"](), S["Planner"]()
    cloop._fill_cascade(cs, cascade)
    cloop._fill_planner(ps, planner)
    lqr = _lqr(settings)
    extra = ["", f"#define TWDDR_HAS_LQR {int(lqr is not None)} /* 1: TWDDR_LQR is the profile's [lqr] */"]
    if lqr is not None:
        ls = S["LQR"]()
        cloop._fill_lqr(ls, lqr)
        what = "voltages V_L, V_R [V]" if lqr.voltage else "wheel torques tau_L, tau_R [N m]"
        extra += [f"/* The LQR of [lqr], commanding {what} (reset it with twddr_lqr_reset). */",
                  f"static const twddr_lqr TWDDR_LQR = {c_initializer(ls)};"]
    gain = kalman_gain(settings, params, motor)
    extra += ["", f"#define TWDDR_HAS_KALMAN {int(gain is not None)} /* 1: TWDDR_KALMAN is designed */"]
    if gain is not None:
        ks = S["Kalman"]()
        cloop._fill_kalman(ks, gain)
        ks.ts, ks.count_rad = settings.sample_time_s, settings.sensors.encoder.count_rad
        ks.r, ks.d, ks.g0 = float(params.r), float(params.d), G0
        extra += ["/* The steady-state Kalman filter for this robot and its sensors (states "
                  + ", ".join(gain.states) + "; inputs " + ", ".join(gain.inputs) + "),",
                  " * designed by twddr_gen.linear.estimation.kalman_design (reset it with twddr_kalman_reset). */",
                  f"static const twddr_kalman TWDDR_KALMAN = {c_initializer(ks)};"]
    ts = settings.sample_time_s
    nsub = substeps(ts, settings.max_step_s)
    p = ", ".join(_literal(v) for v in model.param_vector(params).tolist())
    return "\n".join([
        f"/* twddr_config.h: the controller of profile '{safe_name(profile_name)}', written by `{PROG}`.",
        " * Do not edit: rerun the command (or `make firmware`). Every number is the Python controller's",
        " * (twddr_gen.closedloop.cloop fills the structs from the Cascade and Planner the simulator runs). */",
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
        *extra,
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


def lqr_vectors(settings: Any, params: Any, duration_s: float) -> np.ndarray:
    """Test vectors (rows of :data:`LQR_VECTOR_COLUMNS`) from the Python loop's LQR on :data:`VECTOR_RUN`."""
    lqr = _lqr(settings)
    assert lqr is not None, "the profile's [lqr] is designed"
    sc = build_scenario(VECTOR_RUN, settings)
    tr = simulate(lqr, duration_s, params, planner=Planner(settings.planner), target=sc.target, mu=settings.mu,
                  max_step_s=settings.max_step_s, c_loop=False)
    n = len(tr.inputs)
    z = tr.states[:n]
    assert tr.target is not None, "a planner run logs its target"
    cols = [tr.target[:, 0], tr.target[:, 1]] + [z[:, model.STATES.index(k)] for k in
                                                  ("x", "y", "theta", "alpha", "v", "theta_dot", "alpha_dot")]
    cols += [tr.v_sp, tr.theta_dot_sp, tr.input("tau_L"), tr.input("tau_R")]
    return np.column_stack(cols)


def kalman_vectors(settings: Any, params: Any, gain: KalmanGain, duration_s: float) -> np.ndarray:
    """Test vectors (rows of :data:`KALMAN_VECTOR_COLUMNS`) from the Python loop on :data:`VECTOR_RUN` with the
    cascade on the Kalman filter ``gain`` (designed for the torque-driven robot): its readings, the commands
    held over the step before (zeros before the first) and its estimates."""
    s = settings.replace(estimator=dataclasses.replace(settings.estimator, kind="kalman"))
    sc = build_scenario(VECTOR_RUN, s)
    cascade, planner = _controller(s)
    tr = simulate(cascade, duration_s, params, planner=planner, target=sc.target, mu=s.mu, max_step_s=s.max_step_s,
                  delay_samples=s.delay_samples, sensors=s.sensors, estimator=s.estimator, sensor_seed=s.seed,
                  kalman=gain, c_loop=False)
    n = len(tr.inputs)
    held = np.vstack([np.zeros((1, 2)), tr.inputs[:n - 1, :2]])
    e = tr.extras
    return np.column_stack([e["imu"], e["encoder_counts"].astype(float), held, e["alpha_hat"], e["v_hat"],
                            e["theta_dot_hat"], e["alpha_dot_hat"]])


def _write_vectors(path: Path, rows: np.ndarray, what: str, columns: Sequence[str]) -> None:
    with open(path, "w", encoding="utf-8") as f:
        f.write(f"# {len(rows)} control steps of {what}; columns: {' '.join(columns)}\n")
        np.savetxt(f, rows, fmt="%.17g")


@command(PROG)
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
        check_output_folder(args.out)
    except OutputError as exc:
        return fail(PROG, f"--out {exc}")
    try:
        profile = load_profile(args.profile)
        path = profile_robot(profile)
        params = load_robot(path)[0] if path else DEFAULT  # the torque-driven robot (module docstring)
    except TwddrError as exc:
        return fail(PROG, str(exc))
    s = profile.settings
    rows = vectors(s, params, args.duration)
    lqr_rows = lqr_vectors(s, params, args.duration) if s.lqr.designed else None
    gain = kalman_gain(s, params)
    kalman_rows = kalman_vectors(s, params, gain, args.duration) if gain is not None else None
    what = f"{VECTOR_RUN}, profile {profile.name}, Python loop"
    with output_folder(Path(args.out), keep_others=True) as tmp:
        (tmp / "twddr_config.h").write_text(config_header(profile.name, s, params), encoding="utf-8")
        _write_vectors(tmp / "vectors.txt", rows, what, VECTOR_COLUMNS)
        if lqr_rows is not None:
            _write_vectors(tmp / "vectors_lqr.txt", lqr_rows, what + ", the LQR", LQR_VECTOR_COLUMNS)
        if kalman_rows is not None:
            _write_vectors(tmp / "vectors_kalman.txt", kalman_rows, what + ", the cascade on the Kalman filter",
                           KALMAN_VECTOR_COLUMNS)
    files = ["vectors.txt"] + (["vectors_lqr.txt"] if lqr_rows is not None else []) + (
        ["vectors_kalman.txt"] if kalman_rows is not None else [])
    print(f"wrote twddr_config.h and {', '.join(files)} ({len(rows)} steps of {VECTOR_RUN}) to {args.out}/")
    return 0

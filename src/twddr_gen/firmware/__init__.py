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
    step; the complementary estimator ``TWDDR_ESTIMATOR`` (with its reading tests), the motor driver
    ``TWDDR_MOTOR_DRIVER`` of a robot with a ``[motor]`` table, and what the profile runs
    (``TWDDR_PROFILE_LQR``, ``TWDDR_PROFILE_ESTIMATOR``, ``TWDDR_DELAY_SAMPLES``); each as a
    constant-expression initializer ``NAME_INIT`` beside a ``static const`` object ``NAME``. No parser in C:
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

    python -m twddr_gen.firmware [--profile P] [--duration S] [--out DIR] [--precision double|float] [--header-only]

``--precision float`` writes the float configuration: every literal the controller reads is a float
literal (``f``), so that a ``-DTWDDR_FLOAT`` build with ``-Wconversion -Wdouble-promotion`` is clean; it
refuses (``#error``) a build of another type. The double configuration also builds for float (each
literal rounded to the nearest float), without ``-Wconversion``.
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
from ..config.profiles import load_profile, robot_for
from ..config.sensors import G0
from ..core.schema import safe_name
from ..controllers.cascade import Cascade
from ..controllers.estimators import KalmanGain
from ..controllers.lqr import LQR
from ..controllers.motor_driver import MotorDriver
from ..controllers.planner import Planner
from ..linear.estimation import kalman_design
from ..closedloop import cloop
from ..closedloop.engine import RunSpec, simulate, substeps
from ..closedloop.scenarios import build_scenario

__all__ = ["VECTOR_COLUMNS", "LQR_VECTOR_COLUMNS", "KALMAN_VECTOR_COLUMNS", "VECTOR_RUN", "c_initializer",
           "config_header", "kalman_gain", "vectors", "lqr_vectors", "kalman_vectors", "main"]

PROG = "python -m twddr_gen.firmware"
#: The exported estimator's plausibility tests: a reading clipped at full scale, or the gyro's three readings
#: repeating, this many samples in a row is a fault [samples] (50 ms at 1 kHz).
PERSIST_SAMPLES = 50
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


#: ``--precision``: the configuration's floating-point type (the controller's ``twddr_real``).
PRECISIONS: tuple[str, ...] = ("double", "float")


def _literal(value: float, precision: str = "double") -> str:
    """A C literal of ``precision`` that parses back to ``value`` rounded to that type exactly (``repr``;
    float: the shortest decimal of the nearest float, with ``f``), or HUGE_VAL / HUGE_VALF."""
    if math.isinf(value):
        text = "HUGE_VALF" if precision == "float" else "HUGE_VAL"
        return text if value > 0 else "-" + text
    text = repr(float(value)) if precision == "double" else str(np.float32(value))
    text = text if any(ch in text for ch in ".en") else text + ".0"
    return text + ("f" if precision == "float" else "")


def c_initializer(struct: Any, indent: int = 4, precision: str = "double") -> str:
    """A ctypes struct of :mod:`twddr_gen.closedloop.cloop` as a C99 designated initializer (nested), its
    floating-point fields as literals of ``precision`` (``f`` suffixes for float)."""
    pad = " " * indent
    lines = []
    for name, ftype in struct._fields_:
        value = getattr(struct, name)
        if isinstance(value, ctypes.Structure):
            lines.append(f"{pad}.{name} = {c_initializer(value, indent + 4, precision)},")
        elif (isinstance(value, ctypes.Array) and value._type_ in (ctypes.c_double, ctypes.c_float)
              and any(v != 0.0 for v in value)):  # a configuration array (gains, matrices)
            lines.append(f"{pad}.{name} = {{{', '.join(_literal(v, precision) for v in value)}}},")
        elif isinstance(value, (ctypes.Array, ctypes._Pointer)):
            continue  # buffers and state arrays: zero
        elif ftype in (ctypes.c_int, ctypes.c_int64, ctypes.c_uint8, ctypes.c_uint32):
            lines.append(f"{pad}.{name} = {int(value)},")
        else:
            lines.append(f"{pad}.{name} = {_literal(value, precision)},")
    return "{\n" + "\n".join(lines) + "\n" + " " * (indent - 4) + "}"


def _object(ctype: str, name: str, struct: Any, precision: str) -> list[str]:
    """``#define NAME_INIT {...}`` (a constant expression: ``static twddr_x x = NAME_INIT;`` at file scope,
    C99 6.7.8p4) and ``static const ctype NAME = NAME_INIT;``."""
    body = c_initializer(struct, precision=precision).splitlines()
    width = max(len(line) for line in body) + 1
    macro = [f"#define {name}_INIT \\"] + [line.ljust(width) + "\\" for line in body[:-1]] + [body[-1]]
    return macro + [f"static const {ctype} {name} = {name}_INIT;"]


def _plausibility(dst: Any, sensors: Any) -> None:
    """The firmware's reading tests (``persist_samples`` in a row): a reading at its sensor's full scale
    (clipped), and the gyro repeating its three readings (stuck) where its noise moves its LSB every sample;
    32-bit encoder counters."""
    imu = sensors.imu
    noisy = imu.gyro_noise_density * math.sqrt(imu.rate_hz) >= imu.gyro_lsb > 0
    dst.gyro_max, dst.accel_max = imu.gyro_full_scale, imu.accel_full_scale
    dst.persist_samples, dst.counter_bits = (PERSIST_SAMPLES if noisy else 0), 32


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


def config_header(profile_name: str, settings: Any, params: Any, motor: Any = None, precision: str = "double",
                  drive: Any = None) -> str:
    """The text of ``twddr_config.h`` for a profile's settings and robot (module docstring); ``precision``
    ``"float"``: every literal the controller reads a float literal (``f``), the plant's own (``TWDDR_PARAMS``,
    the SIL sensors' constants) double. ``motor``: the Kalman filter's design for the motor-driven robot
    (voltage inputs); ``drive``: the robot's [motor] for ``TWDDR_MOTOR_DRIVER`` (the command writes it, with
    the torque-driven filter its test vectors replay)."""
    if precision not in PRECISIONS:
        raise ValueError(f"precision = {precision!r}; pass one of {', '.join(PRECISIONS)}")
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
                  *_object("twddr_lqr", "TWDDR_LQR", ls, precision)]
    gain = kalman_gain(settings, params, motor)
    extra += ["", f"#define TWDDR_HAS_KALMAN {int(gain is not None)} /* 1: TWDDR_KALMAN is designed */"]
    if gain is not None:
        ks = S["Kalman"]()
        cloop._fill_kalman(ks, gain)
        ks.ts, ks.count_rad = settings.sample_time_s, settings.sensors.encoder.count_rad
        ks.r, ks.d, ks.g0 = float(params.r), float(params.d), G0
        _plausibility(ks, settings.sensors)
        extra += ["/* The steady-state Kalman filter for this robot and its sensors (states "
                  + ", ".join(gain.states) + "; inputs " + ", ".join(gain.inputs) + "),",
                  " * designed by twddr_gen.linear.estimation.kalman_design (reset it with twddr_kalman_reset). */",
                  *_object("twddr_kalman", "TWDDR_KALMAN", ks, precision)]
    es = S["Estimator"]()
    cloop._fill_estimator(es, settings.estimator, settings.sensors, settings.sample_time_s, params)
    imu = settings.sensors.imu
    _plausibility(es, settings.sensors)
    extra += ["", "/* The complementary estimator of [estimator] and [sensors] (reset it with twddr_estimator_reset). */",
              *_object("twddr_estimator", "TWDDR_ESTIMATOR", es, precision),
              f"#define TWDDR_IMU_HEIGHT_M {_literal(imu.height_m)} /* IMU above the axle [m] (the SIL sensors) */",
              f"#define TWDDR_GYRO_LSB {_literal(imu.gyro_lsb)} /* [rad/s] */",
              f"#define TWDDR_ACCEL_LSB {_literal(imu.accel_lsb)} /* [m/s^2] */",
              f"#define TWDDR_COUNT_RAD {_literal(settings.sensors.encoder.count_rad)} /* one encoder count [rad] */"]
    kind = {"none": 0, "complementary": 1, "kalman": 2}.get(settings.estimator.kind, 0)
    extra += ["", "/* What the profile runs: its controller, its estimator, its computation delay, its motors. */",
              f"#define TWDDR_PROFILE_LQR {int(settings.controller == 'lqr')} /* 1: TWDDR_LQR, 0: TWDDR_CASCADE */",
              f"#define TWDDR_PROFILE_ESTIMATOR {kind} /* 0: the exact states, 1: TWDDR_ESTIMATOR, 2: TWDDR_KALMAN */",
              f"#define TWDDR_DELAY_SAMPLES {int(settings.delay_samples)} /* twddr_delay_reset(&d, TWDDR_DELAY_SAMPLES) */",
              "#if TWDDR_DELAY_SAMPLES > TWDDR_DELAY_MAX",
              "#error \"the profile's delay_samples is above TWDDR_DELAY_MAX\"",
              "#endif",
              f"#define TWDDR_HAS_MOTOR {int(drive is not None)} /* 1: TWDDR_MOTOR_DRIVER is the robot's [motor] */"]
    if drive is not None:
        drv = MotorDriver(drive.K_t, drive.K_b, drive.R_a, drive.n_g, drive.V_max)
        ds = S["Driver"](drv._gain, drv._emf, drv.V_max)
        extra += ["/* The robot's motors: torque demands to armature voltages (twddr_motor_command). */",
                  *_object("twddr_motor_driver", "TWDDR_MOTOR_DRIVER", ds, precision)]
    ts = settings.sample_time_s
    nsub = substeps(ts, settings.max_step_s)
    p = ", ".join(_literal(v) for v in model.param_vector(params).tolist())
    real_kind = {"double": 2, "float": 1}[precision]
    guard = [] if precision == "double" else [
        "#if TWDDR_REAL_KIND != 1",
        "#error \"this twddr_config.h is the float configuration (--precision float): build with -DTWDDR_FLOAT\"",
        "#endif"]
    return "\n".join([
        f"/* twddr_config.h: the controller of profile '{safe_name(profile_name)}' ({precision}), written by `{PROG}`.",
        " * Do not edit: rerun the command (or `make firmware`). Every number is the Python controller's",
        " * (twddr_gen.closedloop.cloop fills the structs from the Cascade and Planner the simulator runs). */",
        "#ifndef TWDDR_CONFIG_H",
        "#define TWDDR_CONFIG_H",
        "",
        "#include <math.h>",
        "#include \"twddr_control.h\"",
        *guard,
        f"#define TWDDR_CONFIG_REAL_KIND {real_kind} /* the type of its literals (TWDDR_REAL_KIND: 1 float, 2 double) */",
        "",
        f"#define TWDDR_SAMPLE_TIME_S {_literal(ts, precision)} /* controller period T_s [s] */",
        f"#define TWDDR_N_SUB {nsub} /* RK4 steps per period in the software-in-the-loop plant */",
        f"#define TWDDR_MODEL_ID \"{model.model_id()}\" /* the generated model the SIL plant must be */",
        "",
        "/* The cascade of Fig. 9, all three loops on (reset it with twddr_cascade_reset before a run). */",
        *_object("twddr_cascade", "TWDDR_CASCADE", cs, precision),
        "",
        "/* The planner of eq. (58)-(67) (reset it with twddr_planner_reset). */",
        *_object("twddr_planner", "TWDDR_PLANNER", ps, precision),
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
    tr = simulate(RunSpec(cascade, duration_s, params, planner=planner, target=sc.target, mu=settings.mu,
                          max_step_s=settings.max_step_s, c_loop=False))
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
    tr = simulate(RunSpec(lqr, duration_s, params, planner=Planner(settings.planner), target=sc.target, mu=settings.mu,
                          max_step_s=settings.max_step_s, c_loop=False))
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
    tr = simulate(RunSpec(cascade, duration_s, params, planner=planner, target=sc.target, mu=s.mu, max_step_s=s.max_step_s,
                          delay_samples=s.delay_samples, sensors=s.sensors, estimator=s.estimator, sensor_seed=s.seed,
                          kalman=gain, c_loop=False))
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
    ap.add_argument("--precision", default="double", choices=PRECISIONS,
                    help="the literals of twddr_config.h: double (default) or float (f suffixes, for -DTWDDR_FLOAT)")
    ap.add_argument("--header-only", action="store_true", help="write twddr_config.h alone (no test vectors)")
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
        chosen = robot_for(profile)  # the vectors: torque-driven (module docstring)
        params, motor = chosen.params, chosen.motor
    except TwddrError as exc:
        return fail(PROG, str(exc))
    s = profile.settings
    if args.header_only:
        with output_folder(Path(args.out), keep_others=True) as tmp:
            (tmp / "twddr_config.h").write_text(config_header(profile.name, s, params, precision=args.precision, drive=motor),
                                                encoding="utf-8")
        print(f"wrote twddr_config.h ({args.precision}) to {args.out}/")
        return 0
    rows = vectors(s, params, args.duration)
    lqr_rows = lqr_vectors(s, params, args.duration) if s.lqr.designed else None
    gain = kalman_gain(s, params)
    kalman_rows = kalman_vectors(s, params, gain, args.duration) if gain is not None else None
    what = f"{VECTOR_RUN}, profile {profile.name}, Python loop"
    with output_folder(Path(args.out), keep_others=True) as tmp:
        (tmp / "twddr_config.h").write_text(config_header(profile.name, s, params, precision=args.precision, drive=motor), encoding="utf-8")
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

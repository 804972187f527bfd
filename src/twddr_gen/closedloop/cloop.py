r"""The whole closed loop in C: the structs of ``csrc/twddr_control.h`` and ``csrc/twddr_loop.h`` filled from Python.

:func:`twddr_gen.closedloop.engine.simulate` runs a scenario either in its Python loop (the
reference, and the fallback where no compiler exists) or, through this module, in one call
into the compiled ``twddr_loop_advance`` (controller, planner, command delay, motor driver,
simulated sensors and complementary estimator, the generated RK4 step, fall detection),
logging into NumPy arrays that become the same :class:`~twddr_gen.closedloop.engine.Trajectory`.

No second parser: every number in the C structs is read from the objects the Python loop
runs (:class:`~twddr_gen.controllers.cascade.Cascade` and its three
:class:`~twddr_gen.controllers.pid.PID`, or :class:`~twddr_gen.controllers.lqr.LQR`,
:class:`~twddr_gen.controllers.planner.Planner`,
:class:`~twddr_gen.controllers.motor_driver.MotorDriver`, the sensor and estimator settings),
the PIDs' per-sample constants themselves (not recomputed), so the double build does the
Python loop's arithmetic. The random draws (IMU noise and bias) are
:func:`~twddr_gen.closedloop.sensors.imu_errors`'s arrays, the same the Python loop adds.

The controller is the cascade (:class:`~twddr_gen.controllers.cascade.Cascade`) or the LQR
(:class:`~twddr_gen.controllers.lqr.LQR`, torque or voltage commands, through the same motor
driver as the Python loop's ``MotorDriver.sampler``); the estimator ``"none"``,
``"complementary"`` or ``"kalman"`` (the steady-state filter of
:class:`~twddr_gen.controllers.estimators.SteadyKalman`, its matrices copied from the run's
:class:`~twddr_gen.controllers.estimators.KalmanGain`). What the C loop does not run
(:func:`unsupported` says which and why; ``simulate`` then takes the Python loop): another
controller class (a subclass included), another estimator, a computation delay above
:data:`DELAY_MAX` samples, a non-finite initial state.

Two builds: ``double`` (``twddr_gen._twddr_c``, the simulator's) and ``float``
(``twddr_gen._twddr_c_float``: the controller and estimator in ``float`` as on a
microcontroller without a double-precision unit; the plant stays double), for the float
build's divergence.
"""

from __future__ import annotations

import ctypes
import importlib.util
import math
import time
from contextlib import contextmanager
from contextvars import ContextVar
from dataclasses import dataclass
from functools import lru_cache
from typing import Any, Callable, Iterator, Sequence

import numpy as np
from numpy.typing import NDArray

from .. import model
from ..config.sensors import G0, EstimatorSettings, SensorSettings
from ..controllers.cascade import Cascade, _demand_sign
from ..controllers.estimators import KalmanGain
from ..controllers.lqr import LQR
from ..controllers.motor_driver import MotorDriver
from ..controllers.pid import PID
from ..controllers.planner import Planner
from ..params import Motor, Params
from .sensors import checked_kalman, imu_errors
from .spec import PRECISIONS, Grid, RunSpec, substeps
from .trajectory import INPUT_INDEX, Trajectory, derived_wheel_loads, end_message, loads_kind, wheel_slip_ratio

__all__ = ["PRECISIONS", "DELAY_MAX", "RUNNING", "FELL", "NON_FINITE", "library", "unsupported", "LoopRun",
           "prepare", "execute", "start", "Pending", "assemble", "Recycler", "recycling"]

#: Largest computation delay the C pipeline holds [samples] (``TWDDR_DELAY_MAX``).
DELAY_MAX = 16
#: ``twddr_loop.reason`` values (``TWDDR_REFUSED``: a delay out of range; :func:`unsupported` keeps such runs
#: from the C loop).
RUNNING, FELL, NON_FINITE, REFUSED = 0, 1, 2, 3
_NX, _NU, _NP, _NM = len(model.STATES), len(model.INPUTS), 12, 6
_TAU_L, _TAU_R = INPUT_INDEX["tau_L"], INPUT_INDEX["tau_R"]
_MODULES = {"double": "twddr_gen._twddr_c", "float": "twddr_gen._twddr_c_float"}
_AW = {"none": 0, "back-calculation": 1, "clamping": 2}
#: ``twddr_loop.controller`` and ``twddr_loop.estimator_kind`` values.
_CONTROLLERS = {Cascade: 0, LQR: 1}
_ESTIMATORS = {"complementary": 0, "kalman": 1}
#: The Kalman filter's fixed sizes (``TWDDR_KALMAN_NX``, ``_NY``, ``_NU``).
_KX, _KY, _KU = 5, 4, 2
_D = ctypes.c_double
_PD = ctypes.POINTER(ctypes.c_double)
_PI64 = ctypes.POINTER(ctypes.c_int64)


@lru_cache(maxsize=None)
def _structs(real: Any) -> dict[str, Any]:
    """The ctypes mirrors of the C structs for one ``twddr_real`` (field for field, in order)."""

    class Fault(ctypes.Structure):
        _fields_ = [("flags", ctypes.c_uint32), ("sample", ctypes.c_uint32), ("samples", ctypes.c_uint32)]

    class Pid(ctypes.Structure):
        _fields_ = [(n, real) for n in ("kp", "one_minus_b", "ki_ts", "d_keep", "d_gain", "ts_over_tt", "lo", "hi")]
        _fields_ += [("has_limits", ctypes.c_int), ("mode", ctypes.c_int), ("integral", real),
                     ("derivative", real), ("y_prev", real), ("has_y_prev", ctypes.c_int)]
        _fields_ += [(n, real) for n in ("raw_p", "raw_i", "raw_d", "raw_v", "raw_u")]
        _fields_ += [("refused", ctypes.c_int)]

    class CascadeS(ctypes.Structure):
        _fields_ = [("pitch", Pid), ("velocity", Pid), ("yaw_rate", Pid), ("velocity_loop", ctypes.c_int),
                    ("yaw_rate_loop", ctypes.c_int), ("has_torque_limit", ctypes.c_int), ("torque_limit", real),
                    ("velocity_anti_windup", ctypes.c_int), ("has_dv_max", ctypes.c_int), ("dv_max", real),
                    ("demand_sign", real), ("v_ref", real), ("alpha_ref", real), ("u", real), ("phi", real),
                    ("saturated", ctypes.c_int), ("fault", Fault)]

    class PlannerS(ctypes.Structure):
        _fields_ = [("soft", ctypes.c_int)] + [(n, real) for n in ("rho", "v_far", "v_near", "k_a", "k_b",
                                                                    "k_a_theta", "k_b_theta")]
        _fields_ += [("has_heading", ctypes.c_int), ("heading", real), ("heading_scale", real), ("has_brake", ctypes.c_int),
                     ("a_brake", real), ("has_lat", ctypes.c_int), ("a_lat", real), ("v_floor", real),
                     ("theta_des", real), ("fault", Fault)]

    class Delay(ctypes.Structure):
        _fields_ = [("samples", ctypes.c_int), ("head", ctypes.c_int), ("queue", (real * 4) * DELAY_MAX)]

    class Driver(ctypes.Structure):
        _fields_ = [("gain", real), ("emf", real), ("v_max", real)]

    class Estimator(ctypes.Structure):
        _fields_ = [(n, real) for n in ("a", "ts", "tau_a", "count_rad", "r", "d", "g0", "gyro_max", "accel_max")]
        _fields_ += [("persist_samples", ctypes.c_int), ("counter_bits", ctypes.c_int)]
        _fields_ += [(n, real) for n in ("alpha", "v_lp")]
        _fields_ += [("has_v_lp", ctypes.c_int), ("started", ctypes.c_int), ("prev_counts", ctypes.c_int64 * 2),
                     ("gyro_last", real * 3), ("gyro_same", ctypes.c_int), ("clip_same", ctypes.c_int), ("fault", Fault)]

    class LQRS(ctypes.Structure):
        _fields_ = [("kl", real * 6), ("kr", real * 6), ("bv", real), ("bw", real), ("nl", real * 2),
                    ("nr", real * 2), ("ts", real), ("voltage", ctypes.c_int), ("has_torque_limit", ctypes.c_int),
                    ("torque_limit", real), ("has_dv_max", ctypes.c_int), ("dv_max", real), ("v_ref", real),
                    ("z_v", real), ("z_w", real), ("u", real), ("phi", real), ("saturated", ctypes.c_int),
                    ("fault", Fault)]

    class Kalman(ctypes.Structure):
        _fields_ = [("A", real * (_KX * _KX)), ("B", real * (_KX * _KU)), ("C", real * (_KY * _KX)),
                    ("D", real * (_KY * _KU)), ("L", real * (_KX * _KY))]
        _fields_ += [(n, real) for n in ("ts", "count_rad", "r", "d", "g0", "gyro_max", "accel_max")]
        _fields_ += [("persist_samples", ctypes.c_int), ("counter_bits", ctypes.c_int)]
        _fields_ += [("x", real * _KX), ("u", real * _KU), ("est", real * _KX), ("started", ctypes.c_int),
                     ("prev_counts", ctypes.c_int64 * 2), ("gyro_last", real * 3), ("gyro_same", ctypes.c_int), ("clip_same", ctypes.c_int),
                     ("fault", Fault)]

    class Loop(ctypes.Structure):
        _fields_ = [("n", ctypes.c_int), ("n_sub", ctypes.c_int), ("h", _D), ("ts", _D), ("plant", ctypes.c_int),
                    ("p", _D * _NP), ("motor", _D * _NM), ("has_planner", ctypes.c_int), ("v_ref", _D),
                    ("theta_dot_ref", _D), ("sensed", ctypes.c_int), ("imu_height", _D), ("gyro_lsb", _D),
                    ("gyro_full_scale", _D), ("accel_lsb", _D), ("accel_full_scale", _D), ("count_rad", _D), ("mu", _D),
                    ("controller", ctypes.c_int), ("cascade", CascadeS), ("lqr", LQRS),
                    ("estimator_kind", ctypes.c_int), ("kalman", Kalman), ("planner", PlannerS), ("delay", Delay), ("driver", Driver),
                    ("estimator", Estimator)]
        _fields_ += [(n, _PD) for n in ("target", "f_d", "tau_d", "gyro_bias", "gyro_noise", "accel_bias",
                                        "accel_noise", "states", "inputs", "t", "torques", "v_sp", "theta_dot_sp",
                                        "theta_des", "alpha_ref", "alpha_hat", "v_hat", "theta_dot_hat", "alpha_dot_hat",
                                        "imu")]
        _fields_ += [("counts", _PI64)]
        _fields_ += [(n, _PD) for n in ("forces", "loads", "currents", "ratio")]
        _fields_ += [("flags", ctypes.POINTER(ctypes.c_uint8)), ("torque_limit", _D), ("v_max", _D)]
        _fields_ += [("k", ctypes.c_int), ("end", ctypes.c_int), ("reason", ctypes.c_int), ("phi", _D * 2),
                     ("phid", _D * 2), ("constants", _PD), ("trig", _D * 4)]

    return {"Fault": Fault, "Pid": Pid, "Cascade": CascadeS, "LQR": LQRS, "Kalman": Kalman, "Planner": PlannerS, "Delay": Delay,
            "Driver": Driver, "Estimator": Estimator, "Loop": Loop, "real": real}


@lru_cache(maxsize=None)
def library(precision: str = "double") -> ctypes.CDLL | None:
    """The compiled loop of one build (:data:`PRECISIONS`), or None where it was not built or is stale.

    Stale: its ``twddr_model_id()`` is not the generated module's (after ``make derive``
    without a rebuild), or its structs do not have the sizes of this module's mirrors.
    """
    if precision not in _MODULES:
        raise ValueError(f"precision = {precision!r}; pass one of {', '.join(PRECISIONS)}")
    spec = importlib.util.find_spec(_MODULES[precision])
    if spec is None or spec.origin is None:
        return None
    try:
        lib = ctypes.CDLL(spec.origin)
        lib.twddr_model_id.restype = ctypes.c_char_p
        if lib.twddr_model_id().decode() != model.model_id():
            return None
        size = lib.twddr_control_real_size()
    except (OSError, AttributeError):
        return None
    real = {8: ctypes.c_double, 4: ctypes.c_float}.get(size)
    if real is None or (precision == "double") != (size == 8):
        return None
    s = _structs(real)
    if lib.twddr_loop_size() != ctypes.sizeof(s["Loop"]):
        return None
    lp = ctypes.POINTER(s["Loop"])
    lib.twddr_loop_start.argtypes = [lp]
    lib.twddr_loop_start.restype = None
    lib.twddr_loop_advance.argtypes = [lp, ctypes.c_int]
    lib.twddr_loop_advance.restype = ctypes.c_int
    lib.twddr_loop_batch.argtypes = [lp, ctypes.c_int]
    lib.twddr_loop_batch.restype = ctypes.c_int
    lib.twddr_loop_constants_size.restype = ctypes.c_int
    return lib


def unsupported(cascade: Any, estimator: EstimatorSettings | None, delay_samples: int,
                x0: Sequence[float]) -> str | None:
    """Why the C loop cannot run this run (one phrase), or None when it can."""
    if type(cascade) not in _CONTROLLERS:
        return f"the controller is a {type(cascade).__name__}, not the cascade or the LQR"
    if estimator is not None and estimator.kind != "none" and estimator.kind not in _ESTIMATORS:
        return f"estimator {estimator.kind!r} (the C loop has none, {' and '.join(_ESTIMATORS)})"
    if not 0 <= int(delay_samples) <= DELAY_MAX:
        return f"a delay of {delay_samples} samples (the C loop holds at most {DELAY_MAX})"
    if not all(math.isfinite(float(v)) for v in x0):
        return "a non-finite initial state"
    return None


def _fill_pid(dst: Any, pid: PID) -> None:
    """The C PID from the Python one: its per-sample constants themselves (pid.py, ``PID.__init__``)."""
    dst.kp = pid._kp
    dst.one_minus_b = pid._one_minus_b
    dst.ki_ts = pid._ki_ts
    dst.d_keep = pid._d_keep
    dst.d_gain = pid._d_gain
    dst.ts_over_tt = pid._ts_over_tt
    lims = pid.output_limits
    dst.has_limits = lims is not None
    dst.lo, dst.hi = lims if lims is not None else (0.0, 0.0)
    dst.mode = pid._mode


def _fill_cascade(dst: Any, c: Cascade) -> None:
    _fill_pid(dst.pitch, c.pitch_pid)
    _fill_pid(dst.velocity, c.velocity_pid)
    _fill_pid(dst.yaw_rate, c.yaw_rate_pid)
    dst.velocity_loop = c.velocity_loop
    dst.yaw_rate_loop = c.yaw_rate_loop
    dst.has_torque_limit = c.torque_limit_Nm is not None
    dst.torque_limit = c.torque_limit_Nm or 0.0
    dst.velocity_anti_windup = c.velocity_anti_windup
    dst.has_dv_max = c._dv_max is not None
    dst.dv_max = c._dv_max or 0.0
    dst.demand_sign = _demand_sign(c.gains.pitch)


def _fill_lqr(dst: Any, c: LQR) -> None:
    """The C LQR from the Python one: its per-sample constants themselves (lqr.py, ``LQR.__init__``)."""
    dst.kl[:] = list(c._kl)
    dst.kr[:] = list(c._kr)
    dst.bv, dst.bw = c._bv, c._bw
    dst.nl[:] = list(c._nl)
    dst.nr[:] = list(c._nr)
    dst.ts = c.sample_time_s
    dst.voltage = c.voltage
    dst.has_torque_limit = c.torque_limit_Nm is not None
    dst.torque_limit = c.torque_limit_Nm or 0.0
    dst.has_dv_max = c._dv_max is not None
    dst.dv_max = c._dv_max or 0.0


def _fill_kalman(dst: Any, gain: KalmanGain) -> None:
    """The C Kalman filter's matrices from a design (row-major; estimators.py ``KalmanGain``)."""
    shapes = {"A": (_KX, _KX), "B": (_KX, _KU), "C": (_KY, _KX), "D": (_KY, _KU), "L": (_KX, _KY)}
    for name, shape in shapes.items():
        m = np.asarray(getattr(gain, name), dtype=float)
        if m.shape != shape:
            raise ValueError(f"the Kalman filter's {name} is {m.shape[0]} x {m.shape[1]}; the C filter holds "
                             f"{shape[0]} x {shape[1]} (states {', '.join(gain.states)})")
        getattr(dst, name)[:] = m.ravel().tolist()


def _fill_estimator(e: Any, estimator: EstimatorSettings, sensors: SensorSettings, ts: float, params: Params) -> None:
    """The C complementary estimator as :class:`~.sensors.SensedLoop` runs it: its plausibility tests off (the
    simulated sensors clip and quantize, so a reading at full scale or a repeated one is no fault there)."""
    tau = float(estimator.pitch_time_constant_s)
    e.a = tau / (tau + float(ts))  # ComplementaryFilter._a
    e.ts = float(ts)
    e.tau_a = float(estimator.acceleration_filter_s)
    e.count_rad = sensors.encoder.count_rad
    e.r, e.d, e.g0 = float(params.r), float(params.d), G0
    e.gyro_max = e.accel_max = 0.0
    e.persist_samples = e.counter_bits = 0


def _fill_planner(dst: Any, p: Planner) -> None:
    dst.soft = p._soft
    dst.rho, dst.v_far, dst.v_near, dst.k_a, dst.k_b = p._rho, p._v_far, p._v_near, p._k_a, p._k_b
    dst.k_a_theta, dst.k_b_theta = p._k_a_theta, p._k_b_theta
    dst.has_heading, dst.heading, dst.heading_scale = p._heading is not None, p._heading or 0.0, p._heading_scale
    dst.has_brake, dst.a_brake = p._a_brake is not None, p._a_brake or 0.0
    dst.has_lat, dst.a_lat = p._a_lat is not None, p._a_lat or 0.0
    dst.v_floor = p._v_floor


_POINTERS: dict[np.dtype[Any], Any] = {np.dtype(np.int64): _PI64, np.dtype(np.uint8): ctypes.POINTER(ctypes.c_uint8),
             np.dtype(np.float64): _PD}


def _ptr(a: NDArray[Any] | None) -> Any:
    if a is None:
        return None
    return ctypes.cast(a.ctypes.data, _POINTERS[a.dtype])


@dataclass
class LoopRun:
    """One run prepared for the C loop: its struct and the arrays it reads and writes.

    After :func:`execute`, ``end`` (completed intervals) and ``reason`` (:data:`RUNNING`,
    :data:`FELL`, :data:`NON_FINITE`) say how it ended; the arrays hold the logs.
    """

    loop: Any
    lib: ctypes.CDLL
    arrays: dict[str, NDArray[Any]]
    sensed: bool
    motor: bool
    end: int = 0
    reason: int = RUNNING
    started: bool = False

    def __getitem__(self, name: str) -> NDArray[Any]:
        return self.arrays[name]


def prepare(cascade: Cascade | LQR, n: int, n_sub: int, h: float, params: Params, z0: Sequence[float], *,
            planner: Planner | None, target_xy: NDArray[np.float64] | None, v_ref: float, theta_dot_ref: float,
            f_d: NDArray[np.float64], tau_d: NDArray[np.float64], motor: Motor | None, delay_samples: int,
            sensors: SensorSettings | None, estimator: EstimatorSettings | None, sensor_seed: int,
            loads: bool = True, mu: float = 1.0, precision: str = "double",
            kalman: KalmanGain | None = None) -> LoopRun:
    """A run for the C loop from the objects and arrays ``simulate`` builds (module docstring).

    ``loads``: compute the derived wheel loads and the slip ratio with friction ``mu`` in C
    (False when the run uses another ``wheel_loads`` function). Raises RuntimeError where
    the build is missing; ValueError (one line, as :class:`~.sensors.SensedLoop`) for an estimator
    ``"kalman"`` without its design ``kalman`` or designed at another sample time.
    """
    lib = library(precision)
    if lib is None:
        raise RuntimeError(f"the compiled C loop ({precision}) is not available; reinstall with a C compiler "
                           "(`make venv`)")
    s = _structs({"double": ctypes.c_double, "float": ctypes.c_float}[precision])
    L = s["Loop"]()
    ts = cascade.sample_time_s
    L.n, L.n_sub, L.h, L.ts = n, n_sub, h, ts
    L.plant = 0 if motor is None else 1
    L.p[:] = model.param_vector(params).tolist()
    if motor is not None:
        L.motor[:] = model.motor_vector(motor).tolist()
        drv = MotorDriver(motor.K_t, motor.K_b, motor.R_a, motor.n_g, motor.V_max)
        L.driver.gain, L.driver.emf, L.driver.v_max = drv._gain, drv._emf, drv.V_max
    L.has_planner = planner is not None
    L.v_ref, L.theta_dot_ref = float(v_ref), float(theta_dot_ref)
    L.controller = _CONTROLLERS[type(cascade)]
    if isinstance(cascade, LQR):
        _fill_lqr(L.lqr, cascade)
    else:
        _fill_cascade(L.cascade, cascade)
    if planner is not None:
        _fill_planner(L.planner, planner)
    L.delay.samples = int(delay_samples)
    # Every row below the run's end is written by the C loop (the rest is never read): empty, not zeros.
    layout: dict[str, tuple[tuple[int, ...], Any]] = {
        "states": ((n + 1, _NX), np.float64), "inputs": ((n, _NU), np.float64), "v_sp": ((n,), np.float64),
        "theta_dot_sp": ((n,), np.float64), "theta_des": ((n,), np.float64), "alpha_ref": ((n,), np.float64),
        "forces": ((n, 3), np.float64), "flags": ((n,), np.uint8),
        "constants": ((lib.twddr_loop_constants_size(),), np.float64),
        "t": ((n + 1,), np.float64),
        # filled by engine's assembly: u = tau_L + tau_R and phi = tau_R - tau_L
        "u": ((n,), np.float64), "phi": ((n,), np.float64)}
    if loads:
        layout.update(loads=((n, 2), np.float64), ratio=((n, 2), np.float64))
        L.mu = float(mu)
    if motor is not None:
        layout.update(torques=((n, 2), np.float64), currents=((n, 2), np.float64))
    sensed = estimator is not None and estimator.kind != "none"
    if sensed:
        layout.update(alpha_hat=((n,), np.float64), v_hat=((n,), np.float64), theta_dot_hat=((n,), np.float64),
                      alpha_dot_hat=((n,), np.float64), imu=((n, 6), np.float64), counts=((n, 2), np.int64))
    a = _arena(layout)
    a["states"][0] = z0
    a["f_d"] = np.ascontiguousarray(f_d, dtype=float)
    a["tau_d"] = np.ascontiguousarray(tau_d, dtype=float)
    L.torque_limit = cascade.torque_limit_Nm or 0.0
    if target_xy is not None:  # the planner's input, read in place (simulate computed it for this run)
        a["target"] = np.ascontiguousarray(target_xy, dtype=float)
    if motor is not None:
        L.v_max = float(motor.V_max)
    if sensed:
        assert estimator is not None
        sensors = sensors or SensorSettings()
        imu = sensors.imu
        if abs(imu.rate_hz * ts - 1.0) > 1e-9:  # as SensedLoop
            raise ValueError(f"sensors.imu.rate_hz = {imu.rate_hz:g} Hz must be the controller's rate "
                             f"1/sample_time_s = {1.0 / ts:g} Hz; set them equal")
        err = imu_errors(imu, n, sensor_seed)
        a.update(gyro_bias=np.ascontiguousarray(err.gyro_bias), gyro_noise=np.ascontiguousarray(err.gyro_noise),
                 accel_bias=np.ascontiguousarray(err.accel_bias), accel_noise=np.ascontiguousarray(err.accel_noise))
        L.sensed = 1
        L.imu_height = imu.height_m
        L.gyro_lsb, L.gyro_full_scale = imu.gyro_lsb, imu.gyro_full_scale
        L.accel_lsb, L.accel_full_scale = imu.accel_lsb, imu.accel_full_scale
        L.count_rad = sensors.encoder.count_rad
        _fill_estimator(L.estimator, estimator, sensors, ts, params)
        L.estimator_kind = _ESTIMATORS[estimator.kind]
        if estimator.kind == "kalman":  # as SensedLoop
            kf = L.kalman
            _fill_kalman(kf, checked_kalman(kalman, ts))
            kf.ts, kf.count_rad = float(ts), sensors.encoder.count_rad
            kf.r, kf.d, kf.g0 = float(params.r), float(params.d), G0
    for name, arr in a.items():
        if name not in ("u", "phi") and (name != "target" or planner is not None):
            setattr(L, name, _ptr(arr))
    return LoopRun(L, lib, a, sensed, motor is not None)


def _arena(layout: dict[str, tuple[tuple[int, ...], Any]]) -> dict[str, NDArray[Any]]:
    """The run's arrays as views of one allocation, 64-byte aligned each.

    One block instead of a dozen, and a block of 4 MB or more (a long run's: 7 MB for the 41 s
    run) starts on a 2 MB boundary and spans whole 2 MB pages, which NumPy advises the kernel to
    back with transparent huge pages: a handful of page faults instead of ~2000 first touches
    of 4 kB pages, which cost a fresh process about a third of the loop's own time here. Inside
    :func:`recycling`, the block is one the caller has released (no fresh pages at all). The
    views keep the block alive as long as any of them is.
    """
    offsets, total = {}, 0
    for name, (shape, dtype) in layout.items():
        offsets[name] = total
        total += -(-math.prod(shape) * np.dtype(dtype).itemsize // 64) * 64
    align = _HUGE if total >= 2 * _HUGE else 64
    span = -(-total // align) * align
    pool = _RECYCLER.get()
    block = np.empty(span + align, dtype=np.uint8) if pool is None else pool.take(span + align)
    start = (-block.ctypes.data) % align
    return {name: np.ndarray(shape, dtype=dtype, buffer=block, offset=start + offsets[name])
            for name, (shape, dtype) in layout.items()}


#: A transparent huge page on x86-64 [bytes].
_HUGE = 2 * 1024 * 1024


class Recycler:
    """The blocks of :func:`recycling`: handed out by ``take``, reusable after ``release``."""

    def __init__(self) -> None:
        self._free: list[NDArray[np.uint8]] = []
        self._lent: list[NDArray[np.uint8]] = []

    def take(self, nbytes: int) -> NDArray[np.uint8]:
        """A block of at least ``nbytes`` bytes: the smallest released one that is large enough, else a new one."""
        fits = [i for i, b in enumerate(self._free) if b.nbytes >= nbytes]
        if fits:
            block = self._free.pop(min(fits, key=lambda i: self._free[i].nbytes))
        else:
            block = np.empty(nbytes, dtype=np.uint8)
        self._lent.append(block)
        return block

    def release(self) -> None:
        """Every block taken so far may be handed out again: the caller holds no array of those runs."""
        self._free += self._lent
        self._lent = []


#: The recycler of the current :func:`recycling` context (context-local), or None.
_RECYCLER: ContextVar[Recycler | None] = ContextVar("twddr_recycler", default=None)


@contextmanager
def recycling() -> Iterator[Recycler]:
    """Runs prepared inside reuse the memory of earlier ones once the caller calls ``release()``.

    For a caller that drops each batch's trajectories before it simulates the next (a study
    chunk, :func:`~twddr_gen.closedloop.study.run_chunk`): a fresh block for every run costs the
    kernel's first touch of each of its pages (a 10 s run's 2 MB, about 500 page faults, as
    long as the loop itself here); a released block is already mapped. After ``release()``,
    the arrays of the runs before it are overwritten by the next runs: read what you need
    first.
    """
    pool = Recycler()
    token = _RECYCLER.set(pool)
    try:
        yield pool
    finally:
        _RECYCLER.reset(token)


def execute(runs: Sequence[LoopRun], k_stop: int | None = None) -> None:
    """Run prepared runs to the end (or, for one run, to interval ``k_stop`` and back: call again).

    Several runs go in one call (``twddr_loop_batch``) where they share a build; each run's
    ``end`` and ``reason`` are set when it is finished.
    """
    if k_stop is not None:
        (run,) = runs
        if not run.started:
            run.lib.twddr_loop_start(ctypes.byref(run.loop))
            run.started = True
        run.lib.twddr_loop_advance(ctypes.byref(run.loop), int(k_stop))
        run.end, run.reason = run.loop.end, run.loop.reason
        return
    groups: dict[int, list[LoopRun]] = {}
    for r in runs:
        groups.setdefault(id(r.lib), []).append(r)
    for group in groups.values():
        Loop = type(group[0].loop)
        batch = (Loop * len(group))(*(r.loop for r in group))
        group[0].lib.twddr_loop_batch(batch, len(group))
        for r, done in zip(group, batch):
            r.loop = done
            r.end, r.reason = done.end, done.reason


# --------------------------------------------------------------- a whole run
def start(spec: RunSpec, grid: Grid, *, progress: Callable[[float, float], None] | None = None,
          progress_every_s: float = 5.0, defer: list["Pending"] | None = None) -> "Trajectory | Pending":
    """Run ``spec`` (rolling plant) in the C loop; ``grid`` is ``spec.grid()``.

    The ground forces, the derived loads, the slip ratios, the saturation, slip and lift flags
    and a motor run's currents come from the C side, at each sample as the loop runs (the
    forces and loads from the RK4 step's first stage, ``twddr_reactions_k``: the Python loop's
    post-processing quantities by another formula, equal to rounding; with another
    ``wheel_loads`` function, the loads, ratios and those two flags are NumPy's). With
    ``defer`` (a list) and no ``progress``, the run is only prepared: a :class:`Pending` is
    appended to ``defer`` and returned, for :func:`execute` to run with others.
    """
    cascade = spec.controller
    ts = cascade.sample_time_s
    n = grid.n
    nsub = substeps(ts, spec.max_step_s)
    t_wall0 = time.perf_counter()
    derived = spec.wheel_loads is derived_wheel_loads
    run = prepare(cascade, n, nsub, ts / nsub, spec.params, spec.initial_state(), planner=spec.planner,
                  target_xy=grid.target_xy, v_ref=spec.v_ref, theta_dot_ref=spec.theta_dot_ref, f_d=grid.force,
                  tau_d=grid.torque, motor=spec.motor, delay_samples=spec.delay_samples, sensors=spec.sensors,
                  estimator=spec.estimator, sensor_seed=spec.sensor_seed, loads=derived, mu=spec.mu,
                  precision=spec.precision, kalman=spec.kalman)
    if progress is None:
        if defer is not None:
            pending = Pending(run, spec, grid, time.perf_counter() - t_wall0)
            defer.append(pending)
            return pending
        execute([run])
    else:
        chunk = max(1, int(round(progress_every_s / ts)))
        k0 = 0
        while True:
            k0 = min(n, k0 + chunk)
            execute([run], k_stop=k0)
            if run.reason != RUNNING or k0 >= n:
                break
            progress(k0 * ts, n * ts)
    return assemble(run, spec, grid, t_wall0=t_wall0)


@dataclass
class Pending:
    """A C-loop run prepared by :func:`start` with ``defer``, not yet run."""

    run: LoopRun
    spec: RunSpec
    grid: Grid
    spent_s: float  #: wall time spent on it so far [s]

    def trajectory(self, share_s: float) -> Trajectory:
        """Its Trajectory once run; ``share_s``: its share of the batch call's wall time [s]."""
        return assemble(self.run, self.spec, self.grid, spent_s=self.spent_s + share_s, t_wall0=time.perf_counter())


def assemble(run: LoopRun, spec: RunSpec, grid: Grid, *, t_wall0: float, spent_s: float = 0.0) -> Trajectory:
    """The :class:`~.trajectory.Trajectory` of a finished C-loop run, as the Python loop
    (:func:`.pyloop.run`) would give it; its wall time is ``spent_s`` plus the time since ``t_wall0``."""
    params, motor, wheel_loads, mu, precision = spec.params, spec.motor, spec.wheel_loads, spec.mu, spec.precision
    ts, n, target_xy = spec.sample_time_s, grid.n, grid.target_xy
    end = run.end
    reason = {RUNNING: "completed", FELL: "fell", NON_FINITE: "non-finite"}[run.reason]
    a = run.arrays
    states = a["states"][: end + 1]
    inputs = a["inputs"][:end]
    extras: dict[str, Any] = {}
    if run.sensed:
        extras.update(alpha_hat=a["alpha_hat"][:end], v_hat=a["v_hat"][:end],
                      theta_dot_hat=a["theta_dot_hat"][:end], imu=a["imu"][:end],
                      encoder_counts=a["counts"][:end], alpha_dot_hat=a["alpha_dot_hat"][:end])
    if motor is not None:
        plant_inputs = inputs
        inputs = inputs.copy()
        inputs[:, [_TAU_L, _TAU_R]] = a["torques"][:end]
        extras["voltages"] = plant_inputs[:, [_TAU_L, _TAU_R]].copy()
        extras["currents"] = a["currents"][:end]
    if "loads" in a:
        loads = a["loads"][:end]
    else:
        loads = np.asarray(wheel_loads(states[:end], inputs, params), dtype=float).reshape(end, 2)
    forces = a["forces"][:end]
    flags = a["flags"][:end]  # bit 0 saturated, bit 1 slipped, bit 2 lifted (the C side's, as below)
    saturated: NDArray[np.bool_] = (flags & 1).astype(np.bool_)
    if "ratio" in a:
        ratio = a["ratio"][:end]
        slipped: NDArray[np.bool_] = (flags & 2).astype(np.bool_)
        lifted: NDArray[np.bool_] = (flags & 4).astype(np.bool_)
    else:
        ratio = wheel_slip_ratio(forces, loads, mu) if end > 0 else np.zeros((0, 2))
        slipped = np.asarray((ratio > 1.0).any(axis=1), dtype=np.bool_)
        lifted = np.asarray((loads < 0.0).any(axis=1), dtype=np.bool_)
    # the times (the C loop's k * T_s), u and phi in the run's block (cloop._arena): no fresh pages
    t: NDArray[np.float64] = a["t"][: end + 1]
    u = np.add(inputs[:, _TAU_L], inputs[:, _TAU_R], out=a["u"][:end])
    phi = np.subtract(inputs[:, _TAU_R], inputs[:, _TAU_L], out=a["phi"][:end])
    wall = spent_s + time.perf_counter() - t_wall0
    fall_time, message = end_message(reason, float(t[end]), n * ts)
    sim_s = float(t[-1])
    kind = loads_kind(wheel_loads)
    return Trajectory(
        t=t, states=states, inputs=inputs, v_sp=a["v_sp"][:end], theta_dot_sp=a["theta_dot_sp"][:end],
        theta_des=a["theta_des"][:end], alpha_ref=a["alpha_ref"][:end], u=u, phi=phi,
        saturated=saturated, target=None if target_xy is None else a["target"][:end],
        ground_forces=forces, wheel_loads=loads, wheel_loads_kind=kind, mu=float(mu),
        traction_over_load=ratio, slipped=slipped, lifted=lifted, fell=reason != "completed",
        fall_time_s=fall_time, end_reason=reason, message=message, wall_s=wall,
        realtime_factor=(sim_s / wall) if wall > 0 else math.inf,
        path="c-loop" if precision == "double" else "c-loop-float", sample_time_s=ts, duration_s=n * ts,
        extras=extras)

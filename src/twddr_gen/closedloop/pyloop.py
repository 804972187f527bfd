r"""The rolling plant's closed loop in Python: the reference the C loop (:mod:`.cloop`) must equal.

One control interval :math:`[t_k, t_{k+1})`, :math:`t_k = k T_s`:

1. read the state :math:`z_k` (``x, y, theta, alpha, v, theta_dot, alpha_dot``), or the
   estimates of simulated sensors (:class:`.sensors.SensedLoop`);
2. the planner (if any) gives :math:`v_{sp}, \dot\theta_{sp}` from the pose and the
   target at :math:`t_k` (eq. 58-67); the controller gives :math:`\tau_L, \tau_R`
   (through the motor driver, the voltages), delayed by the computation delay;
3. the inputs :math:`(\tau_L, \tau_R, F_d, \tau_d)` are held over the interval
   (zero-order hold); the disturbances are sampled at the interval's midpoint;
4. :math:`z_{k+1}` = ``n_sub`` RK4 steps of :math:`h = T_s / n_{sub}` of the generated model:
   one call into the compiled ``twddr_rk4_step_k`` (``path = "c"``), or
   :func:`twddr_gen.model.rk4_step` over the generated pure-Python right-hand side
   (``path = "python"``).

After the run the ground forces, the derived loads and the slip and lift flags are evaluated
at every sample from the logged state and held input.
"""

from __future__ import annotations

import ctypes
import gc
import math
import time
from typing import Any, Callable

import numpy as np
from numpy.typing import NDArray

from .. import model
from ..config.sensors import SensorSettings
from ..controllers.delay import CommandDelay
from ..controllers.motor_driver import MotorDriver
from .sensors import SensedLoop
from .spec import Grid, RunSpec, substeps
from .trajectory import (HALF_PI, INPUT_INDEX, STATE_INDEX, Trajectory, at_supply, derived_wheel_loads,
                         end_message, loads_kind, wheel_slip_ratio)

__all__ = ["run"]

_NX = len(model.STATES)
_NU = len(model.INPUTS)
# columns the loop and the post-processing read (names, never bare numbers)
_X, _Y, _THETA, _ALPHA, _V, _THETA_DOT, _ALPHA_DOT = (
    STATE_INDEX[k] for k in ("x", "y", "theta", "alpha", "v", "theta_dot", "alpha_dot"))
_TAU_L, _TAU_R, _F_D, _TAU_D = (INPUT_INDEX[k] for k in ("tau_L", "tau_R", "F_d", "tau_d"))


def _view(buf: Any) -> NDArray[np.float64]:
    """A flat float64 view of a ctypes array of doubles (no copy: the C step writes into it)."""
    return np.frombuffer(memoryview(buf).cast("B"), dtype=np.float64)


def run(spec: RunSpec, grid: Grid, *, progress: Callable[[float, float], None] | None = None,
        progress_every_s: float = 5.0, declined: str | None = None) -> Trajectory:
    """Run ``spec`` (rolling plant) in the Python loop; ``grid`` is ``spec.grid()``.

    ``progress(t_s, duration_s)`` is called every ``progress_every_s`` simulated seconds;
    ``declined``: why the C loop, wanted, did not run (logged in ``extras["c_loop_declined"]``).
    Never raises on a fall or a non-finite state: see ``fell`` and ``message``.

    Raises
    ------
    RuntimeError
        ``spec.use_c`` is True and the compiled C model is not available.
    """
    cascade, params, motor, mu = spec.controller, spec.params, spec.motor, spec.mu
    planner, wheel_loads, delay_samples = spec.planner, spec.wheel_loads, spec.delay_samples
    ts = cascade.sample_time_s
    n = grid.n
    nsub = substeps(ts, spec.max_step_s)
    h = ts / nsub
    z0 = spec.initial_state()
    lib = model.c_library() if spec.use_c is not False else None
    if spec.use_c and lib is None:
        raise RuntimeError("the compiled C model is not available; reinstall with a C compiler (`make venv`)")
    f_d, tau_d, target_xy = grid.force, grid.torque, grid.target_xy
    v_ref, theta_dot_ref = spec.v_ref, spec.theta_dot_ref

    # ---------------------------------------------------------------- buffers
    # One row per sample; the C step reads row k and writes row k + 1 in place.
    RowX = ctypes.c_double * _NX
    RowU = ctypes.c_double * _NU
    S = (RowX * (n + 1))()
    S[0][:] = z0  # type: ignore[assignment]  # ctypes takes floats for c_double
    U = (RowU * n)()
    inp = _view(U).reshape(n, _NU)
    inp[:, _F_D] = f_d
    inp[:, _TAU_D] = tau_d
    pv = model.param_vector(params).tolist()
    P = (ctypes.c_double * len(pv))(*pv)
    h_c = ctypes.c_double(h)
    nsub_c = ctypes.c_int(nsub)
    VSP = [float(v_ref)] * n  # constant set points unless a planner overwrites them
    WSP = [float(theta_dot_ref)] * n
    THD = [math.nan] * n
    AREF = [0.0] * n  # u, phi and saturation follow from the applied torques afterwards

    driver = None if motor is None else MotorDriver(motor.K_t, motor.K_b, motor.R_a, motor.n_g, motor.V_max)
    mvec = None if motor is None else model.motor_vector(motor).tolist()
    MV = None if mvec is None else (ctypes.c_double * len(mvec))(*mvec)
    TQ = [(0.0, 0.0)] * n  # the commanded wheel torques of a motor-driven run

    if lib is not None:
        # A fresh function object (model's prototype is untouched), called with ctypes
        # arrays and no argtypes, so no argument is converted on the way in (docs/benchmarks.md
        # gives the speed).
        rk4: Any = lib["twddr_rk4_step_k" if motor is None else "twddr_motor_rk4_step_k"]
        rk4.argtypes = None
        rk4.restype = None
        # the C loop's plant step exactly (twddr_rk4_step_k): the prepared constants K once per
        # run, the state's sines TRIG carried from step to step and refreshed from libm every
        # TRIG_REFRESH samples, no first-stage derivative (None)
        trig_fn: Any = lib["twddr_trig"]
        trig_fn.argtypes = None
        trig_fn.restype = None
        TRIG: Any = (ctypes.c_double * 4)()
        K: Any = (ctypes.c_double * int(lib["twddr_loop_constants_size"]()))()
        constants: Any = lib["twddr_constants" if motor is None else "twddr_motor_constants"]
        constants.argtypes = None
        constants.restype = None
        if motor is None:
            constants(P, K)
        else:
            constants(P, MV, K)
        path = "c"
    else:  # the same call, on the generated pure-Python code (no carried sines)
        def rk4_python(row: Any, u: Any, _k: Any, _h: Any, _ns: Any, nxt: Any, _trig: Any, _rate: Any) -> None:
            try:
                if motor is None:
                    nxt[:] = model.rk4_step(row[:], u[:], params, h, nsub, use_c=False).tolist()
                else:
                    nxt[:] = model.motor_rk4_step(row[:], u[:], params, motor, h, nsub, use_c=False).tolist()
            except (OverflowError, ValueError):
                # Python floats raise where C's give inf or NaN (x**2 beyond 1e308, sin(inf)): a
                # diverging state, which the loop then ends as the C step's would, "non-finite"
                nxt[:] = [math.nan] * _NX

        rk4 = rk4_python
        K = TRIG = trig_fn = None
        path = "python"
    refresh = model.generated_module().TRIG_REFRESH

    plan = planner
    if planner is not None:
        assert target_xy is not None  # RunSpec refuses a planner without target
        planner.reset(z0[_THETA])
        TX = target_xy[:, 0].tolist()
        TY = target_xy[:, 1].tolist()

    cascade.reset(alpha=z0[_ALPHA], v=z0[_V], theta_dot=z0[_THETA_DOT])
    ctrl = cascade.update
    v_ref = float(v_ref)
    w_ref = float(theta_dot_ref)

    chunk = max(1, int(round(progress_every_s / ts)))
    end = n  # number of completed intervals
    reason = "completed"
    pstep: Any = plan.step if plan is not None else None
    # The loop allocates only small tuples; the cyclic garbage collector would walk the
    # whole heap (matplotlib's objects included) every few thousand of them for nothing.
    gc_was_enabled = gc.isenabled()
    gc.disable()
    t_wall0 = time.perf_counter()
    k0 = 0
    row = S[0]
    # the state and input columns as locals (names, at the cost of nothing in the loop)
    ix, iy, ith, ial, iv, iw, iad = _X, _Y, _THETA, _ALPHA, _V, _THETA_DOT, _ALPHA_DOT
    itl, itr = _TAU_L, _TAU_R
    wrates = model.generated_module().wheel_rates_scalar
    drive: Any = None if driver is None else driver.sampler(cascade)
    late = CommandDelay(delay_samples, 4) if delay_samples else None
    sensed = None
    if spec.sensing:
        assert spec.estimator is not None
        sensed = SensedLoop(spec.sensors or SensorSettings(), spec.estimator, params, ts, n, spec.sensor_seed, motor,
                            spec.kalman)
    read = None if sensed is None else sensed.read
    no_input = [0.0] * _NU
    try:
        while k0 < n and reason == "completed":
            k1 = min(n, k0 + chunk)
            for k in range(k0, k1):
                if trig_fn is not None and k % refresh == 0:
                    trig_fn(row, TRIG)
                if read is None:
                    al = row[ial]
                    v = row[iv]
                    w = row[iw]
                    ad = row[iad]
                else:
                    al, v, w, wl_enc, wr_enc = read(k, row, U[k - 1] if k else no_input)
                    ad = sensed.alpha_dot_hat[k]  # type: ignore[union-attr]  # the estimated pitch rate (LQR)
                    if k == 0:  # the controller starts from what it reads (no derivative kick)
                        cascade.reset(alpha=al, v=v, theta_dot=w)
                if plan is not None:
                    vsp, wsp = pstep(TX[k], TY[k], row[ix], row[iy], row[ith], v)
                    VSP[k] = vsp
                    WSP[k] = wsp
                    THD[k] = plan.theta_des
                else:
                    vsp = v_ref
                    wsp = w_ref
                u = U[k]
                nxt = S[k + 1]
                if driver is None:
                    tl, tr = ctrl(vsp, wsp, al, v, w, alpha_dot=ad)
                    if late is not None:
                        tl, tr, _, _ = late((tl, tr, 0.0, 0.0))
                    u[itl] = tl
                    u[itr] = tr
                    rk4(row, u, K, h_c, nsub_c, nxt, TRIG, None)
                else:
                    if read is None:
                        rl, rr = wrates((v, w), pv)
                        wl_enc, wr_enc = rl - ad, rr - ad
                    tl, tr, vl, vr = drive(ctrl, vsp, wsp, al, v, w, wl_enc, wr_enc, ad)
                    if late is not None:
                        tl, tr, vl, vr = late((tl, tr, vl, vr))
                    u[itl] = vl
                    u[itr] = vr
                    TQ[k] = (tl, tr)
                    rk4(row, u, K, h_c, nsub_c, nxt, TRIG, None)
                AREF[k] = cascade.alpha_ref
                row = nxt
                a = nxt[ial]
                if not (-HALF_PI <= a <= HALF_PI):
                    end = k + 1
                    reason = "fell" if math.isfinite(a) else "non-finite"
                    break
            if reason == "completed":
                block = _view(S)[_NX * k0:_NX * (k1 + 1)]
                if not np.isfinite(block).all():
                    end = k1
                    reason = "non-finite"
            k0 = k1
            if progress is not None and reason == "completed" and k0 < n:
                progress(k0 * ts, n * ts)
    finally:
        if gc_was_enabled:
            gc.enable()

    states_all = _view(S).reshape(n + 1, _NX)
    if reason == "non-finite":
        # the record ends at the last finite state
        finite = np.isfinite(states_all[: end + 1]).all(axis=1)
        end = int(np.argmin(finite)) - 1
    states = states_all[: end + 1].copy()
    inputs = _view(U).reshape(n, _NU)[:end].copy()
    extras: dict[str, Any] = {}
    if declined:
        extras["c_loop_declined"] = declined
    if sensed is not None:
        extras.update(sensed.logs(end))
    plant_inputs = inputs
    if motor is not None:
        plant_inputs = inputs.copy()  # V_L, V_R, F_d, tau_d
        inputs[:, [_TAU_L, _TAU_R]] = np.array(TQ[:end], dtype=float).reshape(end, 2)
        extras["voltages"] = plant_inputs[:, [_TAU_L, _TAU_R]].copy()
        extras["currents"] = (np.asarray(model.motor_outputs(states[:end], plant_inputs, params, motor),
                                         dtype=float).reshape(end, 4)[:, :2])

    if motor is None:
        loads = np.asarray(wheel_loads(states[:end], inputs, params), dtype=float).reshape(end, 2)
    elif wheel_loads is derived_wheel_loads:
        loads = np.asarray(model.motor_wheel_loads(states[:end], plant_inputs, params, motor),
                           dtype=float).reshape(end, 2)
    else:
        loads = np.asarray(wheel_loads(states[:end], inputs, params), dtype=float).reshape(end, 2)
    if end > 0 and motor is None:
        forces = np.asarray(model.constraint_forces(states[:end], inputs, params), dtype=float).reshape(end, 3)
    elif end > 0:
        forces = np.asarray(model.motor_constraint_forces(states[:end], plant_inputs, params, motor),
                            dtype=float).reshape(end, 3)
    else:
        forces = np.zeros((0, 3))
    ratio = wheel_slip_ratio(forces, loads, mu) if end > 0 else np.zeros((0, 2))
    slipped: NDArray[np.bool_] = np.asarray((ratio > 1.0).any(axis=1), dtype=np.bool_)  # (0,) when end = 0
    lifted: NDArray[np.bool_] = np.asarray((loads < 0.0).any(axis=1), dtype=np.bool_)
    lim = cascade.torque_limit_Nm
    if lim is None:
        saturated: NDArray[np.bool_] = np.zeros(end, dtype=np.bool_)
    else:  # the cascade clips to exactly +-lim
        saturated = np.asarray((np.abs(inputs[:, [_TAU_L, _TAU_R]]) >= lim).any(axis=1), dtype=np.bool_)
    if motor is not None:  # or the driver is at its supply voltage
        saturated = np.asarray(saturated | at_supply(extras["voltages"], motor), dtype=np.bool_)
    wall = time.perf_counter() - t_wall0

    t: NDArray[np.float64] = np.arange(end + 1, dtype=float) * ts
    fall_time, message = end_message(reason, float(t[end]), n * ts)
    sim_s = float(t[-1])
    kind = loads_kind(wheel_loads)
    return Trajectory(
        t=t,
        states=states,
        inputs=inputs,
        v_sp=np.array(VSP[:end]),
        theta_dot_sp=np.array(WSP[:end]),
        theta_des=np.array(THD[:end]),
        alpha_ref=np.array(AREF[:end]),
        u=inputs[:, _TAU_L] + inputs[:, _TAU_R],
        phi=inputs[:, _TAU_R] - inputs[:, _TAU_L],
        saturated=saturated,
        target=None if target_xy is None else target_xy[:end].copy(),
        ground_forces=forces,
        wheel_loads=loads,
        wheel_loads_kind=kind,
        mu=float(mu),
        traction_over_load=ratio,
        slipped=slipped,
        lifted=lifted,
        fell=reason != "completed",
        fall_time_s=fall_time,
        end_reason=reason,
        message=message,
        wall_s=wall,
        realtime_factor=(sim_s / wall) if wall > 0 else math.inf,
        path=path,
        sample_time_s=ts,
        duration_s=n * ts,
        extras=extras,
    )

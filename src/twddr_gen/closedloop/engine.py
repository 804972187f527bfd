r"""Closed-loop simulation: :func:`simulate` runs one :class:`~.spec.RunSpec` on its plant.

The rolling plant runs in the C loop (:mod:`.cloop`, one call into ``twddr_loop_advance``)
where it was built and can run the run, else in the Python loop (:mod:`.pyloop`, the
reference the C loop equals); the plant with contacts in :mod:`.contact` (MuJoCo). All fill
the same :class:`~.trajectory.Trajectory`.

The plant is the generated nonlinear model, reached only through :mod:`twddr_gen.model`
(no equation of motion is written here). One control interval :math:`[t_k, t_{k+1})`,
:math:`t_k = k T_s`:

1. read the state :math:`z_k` (``x, y, theta, alpha, v, theta_dot, alpha_dot``);
2. the planner (if any) gives :math:`v_{sp}, \dot\theta_{sp}` from the pose and the
   target at :math:`t_k`; the cascade gives :math:`\tau_L, \tau_R`;
3. the inputs :math:`(\tau_L, \tau_R, F_d, \tau_d)` are held over the interval
   (zero-order hold); the disturbances are sampled at the interval's midpoint
   :math:`t_k + T_s/2`, so a pulse edge on the sample grid is never ambiguous;
4. :math:`z_{k+1}` = ``n_sub`` RK4 steps of :math:`h = T_s / n_{sub}`,
   :math:`n_{sub} = \lceil T_s / h_{max}\rceil`.

Fast path: step 4 is one call into the compiled C ``twddr_rk4_step`` per control
interval, reading and writing the state log in place (pre-allocated ctypes buffers, no
NumPy on scalars in the loop). Fallback: :func:`twddr_gen.model.rk4_step` with
``use_c=False`` (the same RK4 over the generated pure-Python right-hand side). Both run
the same loop body; ``tests/test_sim_engine.py`` shows they agree to 1e-9.

The planner runs through :meth:`~twddr_gen.controllers.planner.Planner.step`, its computation on
plain floats (no NumPy on scalars in the loop).

A motor-driven robot (``motor=``, a robot file's ``[motor]`` table): the plant is the
generated motor-driven model (inputs ``V_L, V_R, F_d, tau_d``, ``twddr_motor_rk4_step``).
Each sample the wheels' rates relative to the body (the encoders' reading; the generated
inverse kinematics of the measured state) give the torques the supply allows
(:meth:`~twddr_gen.controllers.motor_driver.MotorDriver.torque_bounds`), the cascade applies
them as its torque limit (balance first, anti-windup), and the driver inverts the motor law
into the voltages held over the interval (one call,
:meth:`~twddr_gen.controllers.motor_driver.MotorDriver.command`, the same on the contact
plant). ``inputs`` then logs the commanded wheel torques
(the motor's at the sample instant; the back-EMF changes them within the interval), and
``extras["voltages"]`` and ``extras["currents"]`` the voltages and the currents at each
sample; ground forces and loads come from the motor-driven model.

A run ends early, without raising, when the robot falls (:math:`|\alpha| > \pi/2`) or
the state stops being finite; :attr:`Trajectory.message` says when ("fell at t =
3.41 s").

Ground forces: after the run the generated constraint forces (traction per wheel,
total lateral) and the derived normal loads (``derive/loads.py``) are evaluated at every
sample from the logged state and held input. A wheel **lifts** where its load is below
zero and **slips** where the horizontal force it needs exceeds mu times its load
(:func:`wheel_slip_ratio`).
"""

from __future__ import annotations

import time
from typing import Callable, Sequence

from .. import model
from . import cloop, contact, pyloop
from .spec import PLANTS, PRECISIONS, Grid, RunSpec, substeps
from .trajectory import (INPUT_INDEX, STATE_INDEX, Trajectory, WheelLoads, at_supply, derived_wheel_loads,
                         end_message, state_vector, static_wheel_loads, wheel_slip_ratio)

__all__ = [
    "RunSpec",
    "Grid",
    "PLANTS",
    "PRECISIONS",
    "simulate",
    "simulate_batch",
    "substeps",
    # what a run records (.trajectory), named here for the callers of simulate
    "Trajectory",
    "STATE_INDEX",
    "INPUT_INDEX",
    "state_vector",
    "WheelLoads",
    "derived_wheel_loads",
    "static_wheel_loads",
    "wheel_slip_ratio",
    "end_message",
    "at_supply",
]


def simulate(spec: RunSpec, *, progress: Callable[[float, float], None] | None = None,
             progress_every_s: float = 5.0) -> Trajectory:
    """Run the closed loop that ``spec`` describes on its plant.

    Parameters
    ----------
    spec : RunSpec
        The run: controller, set points or planner and target, disturbances, robot, sensors,
        delay, plant and integrator (:class:`~.spec.RunSpec`; its values were checked when it
        was built).
    progress : callable, optional
        ``progress(t_s, duration_s)`` called every ``progress_every_s`` simulated seconds.

    Returns
    -------
    Trajectory
        Never raises on a fall or a non-finite state: see ``fell`` and ``message``. The rolling
        plant's ``path`` says which loop ran it: ``"c-loop"`` (or ``"c-loop-float"``), else
        ``"c"`` (the Python loop on the compiled RK4 step) or ``"python"``; where the C loop was
        wanted and could not run, ``extras["c_loop_declined"]`` says why.

    Raises
    ------
    RuntimeError
        ``spec.use_c`` or ``spec.c_loop`` is True and what it demands cannot run.
    ~.contact.MujocoMissingError
        ``plant = "mujoco"`` without the ``mujoco`` package.
    """
    return _simulate(spec, progress, progress_every_s, None)  # type: ignore[return-value]


def _simulate(spec: RunSpec, progress: Callable[[float, float], None] | None, progress_every_s: float,
              defer: list[cloop.Pending] | None) -> Trajectory | cloop.Pending:
    if spec.plant == "mujoco":
        return contact.simulate_contact(spec, progress=progress, progress_every_s=progress_every_s)
    grid = spec.grid()
    declined = None  # why the C loop, wanted, did not run (logged in extras)
    if spec.c_loop is not False and spec.use_c is not False and model.c_library() is not None:
        why = declined = cloop.unsupported(spec.controller, spec.estimator, spec.delay_samples,
                                           spec.initial_state())
        if why is None and cloop.library(spec.precision) is not None:
            return cloop.start(spec, grid, progress=progress, progress_every_s=progress_every_s, defer=defer)
        if spec.c_loop:
            raise RuntimeError(f"the C loop cannot run this run: {why or 'it is not built'}; "
                               "pass c_loop=None for the Python loop where it cannot")
    return pyloop.run(spec, grid, progress=progress, progress_every_s=progress_every_s, declined=declined)


def simulate_batch(specs: Sequence[RunSpec], spent_s: Sequence[float] | None = None) -> list[Trajectory]:
    """Several runs of :func:`simulate`, the C-loop ones in one call.

    Each run is set up as :func:`simulate` sets it up; those the C loop runs go together into
    one ``twddr_loop_batch`` call (:func:`.cloop.execute`), the others run as they would
    alone. The trajectories are those of the runs one by one (``tests/test_cloop.py``); each
    run's ``wall_s`` is its own setup and assembly plus its share of the batch call, in
    proportion to its control intervals, plus ``spent_s[i]`` (the caller's time on run ``i``
    before).
    """
    pending: list[cloop.Pending] = []
    results: list[Trajectory | cloop.Pending] = []
    for i, spec in enumerate(specs):
        t0 = time.perf_counter()
        r = _simulate(spec, None, 5.0, pending)
        if isinstance(r, cloop.Pending):
            r.spent_s = time.perf_counter() - t0 + (spent_s[i] if spent_s is not None else 0.0)
        results.append(r)
    t0 = time.perf_counter()
    cloop.execute([p.run for p in pending])
    batch_s = time.perf_counter() - t0
    steps = sum(max(1, p.run.end) for p in pending) or 1
    return [r.trajectory(batch_s * max(1, r.run.end) / steps) if isinstance(r, cloop.Pending) else r
            for r in results]

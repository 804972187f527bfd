r"""The closed loop on a plant with real contacts: the robot as a MuJoCo model.

The rolling plant (:mod:`.engine`) assumes the wheels roll without slipping and the body
cannot roll; it flags where the forces it needs break those assumptions but keeps
rolling. This plant drops them: the robot of :func:`twddr_gen.closedloop.mjcf.mjcf_xml` (a free
body, two wheels on hinges, sphere tyres touching the ground through friction ``mu``)
runs in MuJoCo, driven by the same controller, planner and disturbances, so a run can
skid, lift a wheel and roll over.

One control interval :math:`[t_k, t_{k+1})` is that of :mod:`.engine`: read the state
(mapped to the rolling model's seven, :func:`rolling_state`), planner and cascade, hold
the wheel torques (``ctrl``) and the disturbances over the interval (zero-order hold;
the disturbances sampled at the interval's midpoint), then ``T_s / dt`` MuJoCo steps of
``dt`` = :data:`twddr_gen.closedloop.mjcf.TIMESTEP_S`. The disturbances act as in the derived model
(``derive/forces.py``): ``F_d`` horizontal along the heading at the body's centre of
mass, ``tau_d`` about the vertical on the body, both through ``xfrc_applied`` (world
frame, at the body's centre of mass), the heading read at :math:`t_k`.

States from MuJoCo (free joint ``qpos = (x, y, z, q_w, q_x, q_y, q_z)``, MuJoCo's
quaternion with the scalar first; ``qvel = (v_G, omega_B)``, linear velocity of the body
origin in the world frame, angular velocity in the **body** frame): the orientation is
decomposed as :math:`R = R_z(\theta) R_x(\varphi) R_y(\alpha)` (yaw, then roll about
the heading, then pitch about the axle), so that with :math:`\varphi = 0` it is the
derived model's :math:`R_z(\theta) R_y(\alpha)`, and :math:`\varphi` is the tilt of the
axle out of the horizontal (:math:`\varphi > 0` raises the left wheel). With
:math:`\omega = R\,\omega_B` and the axle :math:`a = R e_y`,

.. math::

    \dot\varphi = \omega \cdot h, \qquad
    \dot\theta = \frac{\omega_z - \sin\varphi\,(\omega\cdot a)}{\cos^2\varphi}, \qquad
    \dot\alpha = \omega\cdot a - \dot\theta \sin\varphi, \qquad
    v = v_G \cdot h,

with the heading :math:`h = (\cos\theta, \sin\theta, 0)`; :math:`\theta` is unwound
(continuous, like the derived model's).

What is measured (per control interval, at its end): each tyre's normal load and
tangential force (``mj_contactForce``), the **slip** of each wheel (the horizontal speed
of the tyre's material point at the contact, :math:`v_c + \omega_w \times (0, 0, -r)`,
relative to the ground), the height of each tyre's lowest point above the ground and the
roll :math:`\varphi`. A wheel **slips** where its slip exceeds :data:`SLIP_SPEED_M_S`
(0.01 m/s; on runs that do not slip the measured slip is at most 0.005 m/s, in 7.1 of
every shipped profile and the candidate: the integration error of the 0.1 ms step) and
**lifts** where its tyre is more than
:data:`LIFT_HEIGHT_M` (1 cm) above the ground. A tyre may carry no load without lifting:
MuJoCo's soft, convex contact model pushes a *sliding* contact apart (in 7.2, with the
wheels skidding at 5 m/s, the axle hops by up to 5 mm and a tyre is unloaded in a third
of the samples; a real wheel skidding sideways would not hop), so a load of zero alone
is not taken as a lift; ``min_normal_load_N`` still reports it. A run ends when the
robot falls: :math:`|\alpha| > \pi/2` as on the rolling plant, or when it rolls over,
:math:`|\varphi| >` :data:`ROLL_FALL_RAD` (:math:`\pi/3`): past the static tipping angle
:math:`\arctan((d/2)/(L + r))` (0.17 rad for Table 1) gravity rolls it further, and
nothing a two-wheeler's motors do brings it back from six times that angle (the Euler
rates of the state map would also grow without bound towards :math:`\pi/2`).

A motor-driven robot (``motor=``, a robot file's ``[motor]`` table) runs the MJCF of
:func:`twddr_gen.closedloop.mjcf.mjcf_xml` with that motor: the rotor as joint armature
:math:`n_g^2 J_m` (what that drops: :mod:`twddr_gen.closedloop.mjcf`) and per wheel an actuator whose
control is the armature voltage and whose force, in every MuJoCo step, is the motor law
:math:`n_g K_t (V - K_b n_g (\dot\gamma - \dot\alpha)) / R_a` at that step's relative
wheel rate (MuJoCo's hinge velocity), so the back-EMF acts within the control period as in
the derived model. Each sample the controller's torque demands go through the same driver
as on the rolling plant (:meth:`~twddr_gen.controllers.motor_driver.MotorDriver.command`:
the supply's torque intervals at the measured relative wheel rates given to the cascade,
with its anti-windup, then the inverted motor law); here the rates are the hinges'
velocities, what the encoders measure, whether or not the wheels roll. The voltages are
held over the period. ``inputs`` logs the commanded wheel torques, ``extras["voltages"]``
and ``extras["currents"]`` the voltages and the currents at each sample, as the rolling
plant does.

MuJoCo (the optional extra ``pip install '.[mujoco]'``) is imported on first use only:
the rest of the package works without it, and :func:`require_mujoco` says how to get it.
"""

from __future__ import annotations

import gc
import math
import time
from typing import Any, Callable, Sequence

import numpy as np
from numpy.typing import NDArray

from ..core.errors import TwddrError
from .. import model
from . import mjcf
from ..config.sensors import SensorSettings
from ..controllers.delay import CommandDelay
from ..controllers.motor_driver import MotorDriver
from ..params import DEFAULT, Motor, Params
from .spec import PLANTS, RunSpec
from .trajectory import HALF_PI, Trajectory, at_supply, end_message
from .sensors import SensedLoop

__all__ = [
    "PLANTS",
    "SLIP_SPEED_M_S",
    "LIFT_HEIGHT_M",
    "ROLL_FALL_RAD",
    "MISSING_MESSAGE",
    "MujocoMissingError",
    "mujoco_available",
    "require_mujoco",
    "ContactModel",
    "check_robot",
    "rolling_state",
    "simulate_contact",
]

#: A wheel slips where its contact point slides faster than this over the ground [m/s].
SLIP_SPEED_M_S = 0.01
#: The robot has rolled over (fallen onto its side) where ``|roll|`` exceeds this [rad].
ROLL_FALL_RAD = math.pi / 3
#: A wheel lifts where its tyre's lowest point is higher than this above the ground [m]
#: (module docstring: a sliding tyre hops by up to about 5 mm in MuJoCo).
LIFT_HEIGHT_M = 0.01
#: What to tell a user who asks for the MuJoCo plant without the package.
MISSING_MESSAGE = ("--plant mujoco needs the mujoco package, which is not installed; "
                   "install it with: pip install '.[mujoco]'")

_STATES = len(model.STATES)
_IX, _IY, _ITH, _IAL, _IV, _IW, _IAD = (model.STATES.index(k) for k in
                                        ("x", "y", "theta", "alpha", "v", "theta_dot", "alpha_dot"))


class MujocoMissingError(TwddrError, RuntimeError):
    """The MuJoCo plant was asked for and the ``mujoco`` package is not installed."""


_MUJOCO: Any = None


def require_mujoco() -> Any:
    """The ``mujoco`` module, imported on first use.

    Raises
    ------
    MujocoMissingError
        It is not installed; the message (:data:`MISSING_MESSAGE`) names the fix.
    """
    global _MUJOCO
    if _MUJOCO is None:
        try:
            import mujoco  # the optional extra: imported here, on first use, not with the package
        except ImportError:
            raise MujocoMissingError(MISSING_MESSAGE) from None
        _MUJOCO = mujoco
    return _MUJOCO


def mujoco_available() -> bool:
    """Whether the ``mujoco`` package can be imported."""
    try:
        require_mujoco()
    except MujocoMissingError:
        return False
    return True


# ------------------------------------------------------------------ state mapping
def _rotation(quat: NDArray[np.float64]) -> NDArray[np.float64]:
    """Rotation matrices (..., 3, 3) of MuJoCo quaternions (..., 4) ``(w, x, y, z)``."""
    q = np.asarray(quat, dtype=float)
    q = q / np.linalg.norm(q, axis=-1, keepdims=True)
    w, x, y, z = q[..., 0], q[..., 1], q[..., 2], q[..., 3]
    return np.stack([
        np.stack([1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)], axis=-1),
        np.stack([2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)], axis=-1),
        np.stack([2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)], axis=-1),
    ], axis=-2)


def rolling_state(qpos: Sequence[float] | NDArray[np.float64],
                  qvel: Sequence[float] | NDArray[np.float64]) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    r"""The rolling model's state and the roll from MuJoCo's ``qpos``, ``qvel`` (module docstring).

    Parameters
    ----------
    qpos : array (..., 9)
        ``x, y, z, q_w, q_x, q_y, q_z, gamma_L, gamma_R`` (the free joint, then the hinges).
    qvel : array (..., 8)
        ``v_G (3, world), omega_B (3, body frame), gamma_L' - alpha', gamma_R' - alpha'``.

    Returns
    -------
    state : ndarray (..., 7)
        ``x, y, theta, alpha, v, theta_dot, alpha_dot``; ``theta`` in (-pi, pi] (unwind a
        series with ``numpy.unwrap``).
    roll : ndarray (..., 2)
        Roll :math:`\varphi` [rad] (> 0 raises the left wheel) and its rate [rad/s].
    """
    qp = np.asarray(qpos, dtype=float)
    qv = np.asarray(qvel, dtype=float)
    R = _rotation(qp[..., 3:7])
    axle = R[..., :, 1]
    bz = R[..., :, 2]
    roll = np.arcsin(np.clip(axle[..., 2], -1.0, 1.0))
    theta = np.arctan2(-axle[..., 0], axle[..., 1])
    ct, st = np.cos(theta), np.sin(theta)
    sr, cr = np.sin(roll), np.cos(roll)
    # heading h and the chassis normal n = Rz(theta) Rx(roll) e_z
    h_dot_b = ct * bz[..., 0] + st * bz[..., 1]
    n_dot_b = st * sr * bz[..., 0] - ct * sr * bz[..., 1] + cr * bz[..., 2]
    alpha = np.arctan2(h_dot_b, n_dot_b)
    omega = np.einsum("...ij,...j->...i", R, qv[..., 3:6])
    w_a = np.einsum("...i,...i->...", omega, axle)
    w_h = ct * omega[..., 0] + st * omega[..., 1]
    theta_dot = (omega[..., 2] - sr * w_a) / np.maximum(cr * cr, 1e-12)
    alpha_dot = w_a - theta_dot * sr
    v = ct * qv[..., 0] + st * qv[..., 1]
    state = np.stack([qp[..., 0], qp[..., 1], theta, alpha, v, theta_dot, alpha_dot], axis=-1)
    return state, np.stack([roll, w_h], axis=-1)


def _qpos_qvel(z: Sequence[float], params: Params) -> tuple[list[float], list[float]]:
    """MuJoCo ``qpos``, ``qvel`` of a rolling state (no roll, both wheels on the ground, rolling)."""
    x, y, th, al, v, w, ad = (float(z[i]) for i in (_IX, _IY, _ITH, _IAL, _IV, _IW, _IAD))
    ch, sh, ca, sa = math.cos(0.5 * th), math.sin(0.5 * th), math.cos(0.5 * al), math.sin(0.5 * al)
    quat = [ch * ca, -sh * sa, ch * sa, sh * ca]  # Rz(theta) Ry(alpha), scalar first
    half = 0.5 * params.d
    # body angular velocity in B, eq. (25); hinge rates gamma' - alpha' from pure rolling
    qvel = [v * math.cos(th), v * math.sin(th), 0.0, -w * math.sin(al), ad, w * math.cos(al),
            (v - half * w) / params.r - ad, (v + half * w) / params.r - ad]
    return [x, y, params.r, *quat, 0.0, 0.0], qvel


class ContactModel:
    """The compiled MuJoCo model of a robot and its data (one run at a time).

    Parameters
    ----------
    params : Params, optional
        The robot; Table 1 by default.
    mu : float
        Tyre-ground friction coefficient.
    timestep_s : float, optional
        MuJoCo's step [s]; :data:`twddr_gen.closedloop.mjcf.TIMESTEP_S` by default.
    motor : Motor, optional
        The wheels driven through these DC motors (:func:`twddr_gen.closedloop.mjcf.mjcf_xml`): the
        controls are then the voltages ``V_L, V_R``.
    imu_height_m : float, optional
        Add MuJoCo's own IMU and hinge-angle sensors (:func:`twddr_gen.closedloop.mjcf.mjcf_xml`).

    Raises
    ------
    MujocoMissingError
        MuJoCo is not installed.
    ValueError
        MuJoCo rejects the model (for example wheel inertias ``K, J`` that violate the
        triangle inequality); the message is MuJoCo's, on one line.
    """

    def __init__(self, params: Params | None = None, mu: float = 1.0, timestep_s: float | None = None,
                 motor: Motor | None = None, imu_height_m: float | None = None) -> None:
        mj = require_mujoco()
        self.mj = mj
        self.params = DEFAULT if params is None else params
        self.mu = float(mu)
        self.motor = motor
        xml = mjcf.mjcf_xml(self.params, mu=self.mu, motor=motor, imu_height_m=imu_height_m)
        if timestep_s is not None:
            xml = xml.replace(f'timestep="{mjcf.TIMESTEP_S!r}"', f'timestep="{float(timestep_s)!r}"', 1)
        try:
            self.model = mj.MjModel.from_xml_string(xml)
        except ValueError as exc:
            raise ValueError("MuJoCo rejects the robot's model: " + " ".join(str(exc).split())) from None
        self.data = mj.MjData(self.model)
        self.timestep_s = float(self.model.opt.timestep)
        obj = mj.mjtObj
        self.body_id = mj.mj_name2id(self.model, obj.mjOBJ_BODY, mjcf.BODY)
        self.tyre_ids = tuple(mj.mj_name2id(self.model, obj.mjOBJ_GEOM, g) for g in mjcf.TYRES)
        #: the velocity index of each wheel hinge (gamma_L, gamma_R): the relative wheel rates
        self.hinge_dofs = tuple(int(self.model.jnt_dofadr[mj.mj_name2id(self.model, obj.mjOBJ_JOINT, j)])
                                for j in mjcf.JOINTS)

    def reset(self, z0: Sequence[float]) -> None:
        """Put the robot in the rolling state ``z0`` (7 floats), wheels on the ground."""
        mj = self.mj
        mj.mj_resetData(self.model, self.data)
        qpos, qvel = _qpos_qvel(z0, self.params)
        self.data.qpos[:] = qpos
        self.data.qvel[:] = qvel
        mj.mj_forward(self.model, self.data)

    def contacts(self, out: NDArray[np.float64]) -> None:
        """Each tyre's contact force on the wheel in the world frame into ``out`` (2, 3) [N] (zero if none)."""
        mj, d = self.mj, self.data
        out[:] = 0.0
        f6 = self._f6
        for i in range(d.ncon):
            con = d.contact[i]
            g1, g2 = con.geom1, con.geom2
            if g2 in self.tyre_ids:
                w, sign = self.tyre_ids.index(g2), 1.0
            elif g1 in self.tyre_ids:
                w, sign = self.tyre_ids.index(g1), -1.0
            else:
                continue
            mj.mj_contactForce(self.model, d, i, f6)
            fr = con.frame  # rows: normal (from geom1 to geom2), tangent 1, tangent 2
            out[w] += sign * (f6[0] * fr[0:3] + f6[1] * fr[3:6] + f6[2] * fr[6:9])

    _f6 = np.zeros(6)


def check_robot(params: Params | None = None, mu: float = 1.0, motor: Motor | None = None) -> None:
    """Compile the robot's MuJoCo model once, so that a command can reject a robot up front.

    Raises
    ------
    MujocoMissingError
        MuJoCo is not installed.
    ValueError
        MuJoCo rejects the model; one line, MuJoCo's reason (for example wheel inertias
        with ``J > 2 K``, which no rigid wheel has).
    """
    ContactModel(params, mu, motor=motor)


def _slip_speeds(qpos: NDArray[np.float64], qvel: NDArray[np.float64], params: Params) -> NDArray[np.float64]:
    """Horizontal speed of each tyre's lowest point over the ground [m/s], shape (n, 2)."""
    R = _rotation(qpos[:, 3:7])
    omega_b = np.einsum("nij,nj->ni", R, qvel[:, 3:6])
    axle = R[:, :, 1]
    down = np.array([0.0, 0.0, -params.r])
    out = np.empty((len(qpos), 2))
    for i, side in enumerate((1.0, -1.0)):
        offset = 0.5 * params.d * side * axle
        v_centre = qvel[:, 0:3] + np.cross(omega_b, offset)
        omega_w = omega_b + qvel[:, 6 + i:7 + i] * axle
        v_point = v_centre + np.cross(omega_w, down)
        out[:, i] = np.hypot(v_point[:, 0], v_point[:, 1])
    return out


def _tyre_heights(qpos: NDArray[np.float64], params: Params) -> NDArray[np.float64]:
    """Height of each tyre's lowest point above the ground [m], shape (n, 2) (a sphere's: centre - r)."""
    axle_z = _rotation(qpos[:, 3:7])[:, 2, 1]
    half = 0.5 * params.d
    return np.column_stack([qpos[:, 2] + half * axle_z, qpos[:, 2] - half * axle_z]) - params.r


def simulate_contact(spec: RunSpec, *, progress: Callable[[float, float], None] | None = None,
                     progress_every_s: float = 5.0) -> Trajectory:
    r"""Run ``spec`` on the MuJoCo model (:func:`.engine.simulate` calls it for ``plant = "mujoco"``).

    ``spec.max_step_s``, ``use_c``, ``c_loop``, ``precision`` and ``wheel_loads`` have no
    meaning here; ``spec.timestep_s`` is the physics step (:data:`twddr_gen.closedloop.mjcf.TIMESTEP_S`
    by default, rounded so that a whole number of steps fills a control period).
    ``progress(t_s, duration_s)`` is called every ``progress_every_s`` simulated seconds.

    Returns
    -------
    Trajectory
        As the rolling plant's, with ``path = "mujoco"``; ``ground_forces`` (traction of
        each wheel along the heading, lateral along the horizontal axle) and
        ``wheel_loads`` are MuJoCo's contact forces, ``traction_over_load`` the tangential
        force over ``mu`` times the load (at most 1: friction cannot give more),
        ``slipped`` where a wheel's measured slip exceeds :data:`SLIP_SPEED_M_S`,
        ``lifted`` where a tyre is more than :data:`LIFT_HEIGHT_M` above the ground,
        ``wheel_loads_kind = "mujoco contact"``. ``extras`` holds ``plant``
        (``"mujoco"``), ``roll_rad`` (n+1,), ``slip_speed_m_s`` (n, 2),
        ``tyre_height_m`` (n, 2), ``axle_height_m`` (n+1,), ``timestep_s``, and driven
        through ``motor``: ``voltages`` (n, 2) [V] and ``currents`` (n, 2) [A] at each
        sample (``inputs`` then holds the commanded wheel torques; ``saturated`` also
        where a voltage is at ``V_max``).

    Raises
    ------
    MujocoMissingError
        MuJoCo is not installed.
    """
    cascade, params, motor, mu = spec.controller, spec.params, spec.motor, spec.mu
    planner, estimator, kalman = spec.planner, spec.estimator, spec.kalman
    sensors, sensor_seed, delay_samples = spec.sensors, spec.sensor_seed, spec.delay_samples
    v_ref, theta_dot_ref, timestep_s = spec.v_ref, spec.theta_dot_ref, spec.timestep_s
    grid = spec.grid()
    ts = cascade.sample_time_s
    n = grid.n
    dt0 = mjcf.TIMESTEP_S if timestep_s is None else float(timestep_s)
    nsub = max(1, int(math.ceil(ts / dt0 - 1e-9)))
    z0 = spec.initial_state()

    sensing = estimator is not None and estimator.kind != "none"
    sensor_set = sensors or SensorSettings()
    plant = ContactModel(params, mu, ts / nsub, motor, sensor_set.imu.height_m if sensing else None)
    mj, mm, d = plant.mj, plant.model, plant.data
    plant.reset(z0)
    step = mj.mj_step

    f_d = grid.force.tolist()
    tau_d = grid.torque.tolist()
    target_xy = grid.target_xy

    QP = np.empty((n + 1, mm.nq))
    QV = np.empty((n + 1, mm.nv))
    QP[0] = d.qpos
    QV[0] = d.qvel
    S = np.empty((n + 1, _STATES))
    S[0] = z0
    ROLL = np.zeros(n + 1)
    U = np.zeros((n, 4))
    FC = np.zeros((n, 2, 3))
    VSP = [float(v_ref)] * n
    WSP = [float(theta_dot_ref)] * n
    THD = [math.nan] * n
    AREF = [0.0] * n
    driver = None if motor is None else MotorDriver(motor.K_t, motor.K_b, motor.R_a, motor.n_g, motor.V_max)
    drive: Any = None if driver is None else driver.sampler(cascade)
    VOLT = np.zeros((n, 2))
    AMP = np.zeros((n, 2))

    if planner is not None:
        assert target_xy is not None
        planner.reset(z0[_ITH])
        TX = target_xy[:, 0].tolist()
        TY = target_xy[:, 1].tolist()
    cascade.reset(alpha=z0[_IAL], v=z0[_IV], theta_dot=z0[_IW])
    ctrl = cascade.update
    pstep: Any = planner.step if planner is not None else None
    v_ref_f, w_ref_f = float(v_ref), float(theta_dot_ref)

    qpos, qvel, uctl, xfrc = d.qpos, d.qvel, d.ctrl, d.xfrc_applied[plant.body_id]
    chunk = max(1, int(round(progress_every_s / ts)))
    theta_prev = z0[_ITH]
    reason = "completed"
    end = n
    fc_row = np.zeros((2, 3))
    gc_was_enabled = gc.isenabled()
    gc.disable()
    # MuJoCo prints a warning when it resets a diverged simulation; the run reports that itself
    # ("state not finite"), so the warning is silenced during the run and restored after it.
    warning_handler = mj.get_mju_user_warning()
    mj.set_mju_user_warning(lambda text: None)
    t_wall0 = time.perf_counter()
    # the rolling state of the current sample, as plain floats
    x, y, th, al, v, w, ad = (z0[i] for i in (_IX, _IY, _ITH, _IAL, _IV, _IW, _IAD))
    # the wheels' rates relative to the body (the hinges' velocities: what the encoders read)
    iwl, iwr = plant.hinge_dofs
    wl, wr = float(qvel[iwl]), float(qvel[iwr])
    sin, cos, atan2, asin = math.sin, math.cos, math.atan2, math.asin
    late = CommandDelay(delay_samples, 4) if delay_samples else None
    sensed = SensedLoop(sensor_set, estimator, plant.params, ts, n, sensor_seed, motor, kalman) \
        if sensing and estimator is not None else None
    forward = mj.mj_forward
    try:
        for k in range(n):
            if sensed is not None:  # the loops read estimates from MuJoCo's own sensors
                forward(mm, d)  # accelerations at this state under the controls held so far
                sd = d.sensordata
                al_c, v_c, w_c, wl_c, wr_c = sensed.estimate(k, (sd[0], sd[1], sd[2], sd[3], sd[4], sd[5]),
                                                             (sd[6], sd[7]), (uctl[0], uctl[1]))
                ad_c = sensed.alpha_dot_hat[k]  # the estimator's pitch rate (an LQR needs it)
                if k == 0:
                    cascade.reset(alpha=al_c, v=v_c, theta_dot=w_c)
            else:
                al_c, v_c, w_c, wl_c, wr_c, ad_c = al, v, w, wl, wr, ad
            if planner is not None:
                vsp, wsp = pstep(TX[k], TY[k], x, y, th, v_c)
                VSP[k] = vsp
                WSP[k] = wsp
                THD[k] = planner.theta_des
            else:
                vsp, wsp = v_ref_f, w_ref_f
            if drive is None:
                tl, tr = ctrl(vsp, wsp, al_c, v_c, w_c, alpha_dot=ad_c)
                if late is not None:
                    tl, tr, _, _ = late((tl, tr, 0.0, 0.0))
                uctl[0] = tl
                uctl[1] = tr
            else:
                tl, tr, vl, vr = drive(ctrl, vsp, wsp, al_c, v_c, w_c, wl_c, wr_c, ad_c)
                if late is not None:
                    tl, tr, vl, vr = late((tl, tr, vl, vr))
                uctl[0] = vl
                uctl[1] = vr
                VOLT[k] = (vl, vr)
                AMP[k] = (driver.current(vl, wl), driver.current(vr, wr))  # type: ignore[union-attr]
            U[k, 0] = tl
            U[k, 1] = tr
            AREF[k] = cascade.alpha_ref
            fk, tk = f_d[k], tau_d[k]
            if fk or tk or xfrc[0] or xfrc[1] or xfrc[5]:
                xfrc[0] = fk * cos(th)
                xfrc[1] = fk * sin(th)
                xfrc[5] = tk
            U[k, 2] = fk
            U[k, 3] = tk
            step(mm, d, nsub)
            if d.time < (k + 0.5) * ts:  # MuJoCo reset the data after a non-finite acceleration
                end, reason = k, "non-finite"
                break
            plant.contacts(fc_row)
            FC[k] = fc_row
            qp = qpos.tolist()
            qv = qvel.tolist()
            QP[k + 1] = qp
            QV[k + 1] = qv
            # the rolling state (module docstring), on floats: R = Rz(theta) Rx(roll) Ry(alpha)
            qw, qx, qy, qz = qp[3:7]
            nq = 1.0 / math.sqrt(qw * qw + qx * qx + qy * qy + qz * qz)
            qw, qx, qy, qz = qw * nq, qx * nq, qy * nq, qz * nq
            ax, ay, az = 2 * (qx * qy - qw * qz), 1 - 2 * (qx * qx + qz * qz), 2 * (qy * qz + qw * qx)
            bx, by, bz = 2 * (qx * qz + qw * qy), 2 * (qy * qz - qw * qx), 1 - 2 * (qx * qx + qy * qy)
            roll = asin(max(-1.0, min(1.0, az)))
            thw = atan2(-ax, ay)
            dth = thw - theta_prev
            th = theta_prev + dth - 2.0 * math.pi * round(dth / (2.0 * math.pi))
            theta_prev = th
            ct, st, sr, cr = cos(th), sin(th), sin(roll), cos(roll)
            al = atan2(ct * bx + st * by, st * sr * bx - ct * sr * by + cr * bz)
            # omega = R omega_B; R's columns are (.., axle a, body z b); first column = a x b
            cx, cy, cz = ay * bz - az * by, az * bx - ax * bz, ax * by - ay * bx
            wbx, wby, wbz = qv[3], qv[4], qv[5]
            ox = cx * wbx + ax * wby + bx * wbz
            oy = cy * wbx + ay * wby + by * wbz
            oz = cz * wbx + az * wby + bz * wbz
            wa = ox * ax + oy * ay + oz * az
            w = (oz - sr * wa) / max(cr * cr, 1e-12)
            ad = wa - w * sr
            x, y = qp[0], qp[1]
            v = ct * qv[0] + st * qv[1]
            wl, wr = qv[iwl], qv[iwr]
            S[k + 1] = (x, y, th, al, v, w, ad)
            ROLL[k + 1] = roll
            if not (-HALF_PI <= al <= HALF_PI and -ROLL_FALL_RAD <= roll <= ROLL_FALL_RAD):
                end = k + 1
                finite = all(math.isfinite(q) for q in qp)
                reason = ("rolled" if abs(roll) > ROLL_FALL_RAD else "fell") if finite else "non-finite"
                break
            if progress is not None and (k + 1) % chunk == 0 and k + 1 < n:
                progress((k + 1) * ts, n * ts)
    finally:
        mj.set_mju_user_warning(warning_handler)
        if gc_was_enabled:
            gc.enable()
    wall = time.perf_counter() - t_wall0

    if reason == "non-finite":
        rows_ok = np.isfinite(S[: end + 1]).all(axis=1)
        end = int(np.argmin(rows_ok)) - 1 if not rows_ok.all() else end
    states = S[: end + 1].copy()
    inputs = U[:end].copy()
    fc = FC[:end]
    heading = states[1:end + 1, _ITH] if end > 0 else np.zeros(0)
    hx, hy = np.cos(heading), np.sin(heading)
    loads = np.clip(fc[:, :, 2], 0.0, None)
    traction = fc[:, :, 0] * hx[:, None] + fc[:, :, 1] * hy[:, None]
    lateral_each = -fc[:, :, 0] * hy[:, None] + fc[:, :, 1] * hx[:, None]
    forces = np.column_stack([traction, lateral_each.sum(axis=1)]) if end > 0 else np.zeros((0, 3))
    tangential = np.hypot(traction, lateral_each)
    with np.errstate(divide="ignore", invalid="ignore"):
        ratio = np.where(loads > 0.0, tangential / (mu * np.where(loads > 0.0, loads, 1.0)), 0.0)
    slip = _slip_speeds(QP[1:end + 1], QV[1:end + 1], params) if end > 0 else np.zeros((0, 2))
    slip = np.where(loads > 0.0, slip, 0.0)  # an unloaded wheel's speed is no slip
    lift = _tyre_heights(QP[1:end + 1], params) if end > 0 else np.zeros((0, 2))
    slipped: NDArray[np.bool_] = np.asarray((slip > SLIP_SPEED_M_S).any(axis=1), dtype=np.bool_)
    lifted: NDArray[np.bool_] = np.asarray((lift > LIFT_HEIGHT_M).any(axis=1), dtype=np.bool_)
    lim = cascade.torque_limit_Nm
    if lim is None:
        saturated: NDArray[np.bool_] = np.zeros(end, dtype=np.bool_)
    else:
        saturated = np.asarray((np.abs(inputs[:, :2]) >= lim).any(axis=1), dtype=np.bool_)
    extras: dict[str, Any] = {"plant": "mujoco", "roll_rad": ROLL[: end + 1].copy(), "slip_speed_m_s": slip,
                              "tyre_height_m": lift, "axle_height_m": QP[: end + 1, 2].copy(),
                              "timestep_s": plant.timestep_s}
    if motor is not None:
        extras["voltages"] = VOLT[:end].copy()
        extras["currents"] = AMP[:end].copy()
        saturated = np.asarray(saturated | at_supply(extras["voltages"], motor), dtype=np.bool_)
    if sensed is not None:
        extras.update(sensed.logs(end))

    t: NDArray[np.float64] = np.arange(end + 1, dtype=float) * ts
    fall_time, message = end_message("fell" if reason == "rolled" else reason, float(t[end]), n * ts,
                                     "rolled over: |roll| > pi/3" if reason == "rolled" else "|alpha| > pi/2")
    if reason == "rolled":
        reason = "fell"
    sim_s = float(t[-1])
    return Trajectory(
        t=t,
        states=states,
        inputs=inputs,
        v_sp=np.array(VSP[:end]),
        theta_dot_sp=np.array(WSP[:end]),
        theta_des=np.array(THD[:end]),
        alpha_ref=np.array(AREF[:end]),
        u=inputs[:, 0] + inputs[:, 1],
        phi=inputs[:, 1] - inputs[:, 0],
        saturated=saturated,
        target=None if target_xy is None else target_xy[:end].copy(),
        ground_forces=forces,
        wheel_loads=loads,
        wheel_loads_kind="mujoco contact",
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
        path="mujoco",
        sample_time_s=ts,
        duration_s=n * ts,
        extras=extras,
    )

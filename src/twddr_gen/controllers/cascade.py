r"""The cascaded PID controller of paper Fig. 9: pitch, forward velocity and yaw rate.

Three discrete PIDs (:class:`twddr_gen.controllers.pid.PID`, paper eq. 68) run at one sample time
:math:`T_s` (default 1 ms; the paper gives none)::

    v_ref ──► PID_v ──► alpha_ref ──► PID_alpha ──► u   ┐
    theta_dot_ref ──────────────────► PID_yaw   ──► phi ┴─► tau_L = (u - phi)/2
                                                            tau_R = (u + phi)/2
                                                  [torque limit, optional: u before phi]

Sign convention (fixed by the project; the constants below).
Every loop forms :math:`e = r - y` and uses the positive gains of Table 1:

.. math::

    \alpha_{ref} &= +\mathrm{PID}_v(v_{ref} - v), \\
    u &= -\mathrm{PID}_\alpha(\alpha_{ref} - \alpha), \\
    \varphi &= +\mathrm{PID}_{\dot\theta}(\dot\theta_{ref} - \dot\theta), \\
    \tau_L &= (u - \varphi)/2, \qquad \tau_R = (u + \varphi)/2
    \quad\text{(so } u = \tau_L + \tau_R,\ \varphi = \tau_R - \tau_L).

The minus sign on the pitch loop is physics, not a choice: :math:`\alpha > 0` leans the
body forward, and the wheels must then be driven forward (:math:`u > 0`) to get back
under it; a forward lean (:math:`\alpha_{ref} > 0`) is what accelerates the robot
forward, hence the plus sign on the velocity loop.

Loops that are switched off (paper Section 7.1: "forward and yaw velocity are both
uncontrolled") are simply not run: ``velocity_loop=False`` holds
:math:`\alpha_{ref} = 0` (the pitch loop balances upright and the robot may drift);
``yaw_rate_loop=False`` holds :math:`\varphi = 0` (equal torques, no yaw command).

Motor torque limit (off by default, as in the paper)
----------------------------------------------------
With ``torque_limit_Nm`` = :math:`\tau_{max}` each wheel torque must stay in
:math:`[-\tau_{max}, \tau_{max}]`. Since :math:`\max(|\tau_L|, |\tau_R|) = (|u| +
|\varphi|)/2`, a wheel saturates exactly when :math:`|u| + |\varphi| > 2\tau_{max}`. Then
**balance comes first**: the two wheels together can give :math:`|u| \le 2\tau_{max}`,
and the yaw command gets what is left,

.. math::

    u_s = \operatorname{sat}_{2\tau_{max}}(u), \qquad
    \varphi_s = \operatorname{sat}_{2\tau_{max} - |u_s|}(\varphi), \qquad
    \tau_L = (u_s - \varphi_s)/2, \quad \tau_R = (u_s + \varphi_s)/2,

where :math:`\operatorname{sat}_c` clips to :math:`[-c, c]`. So :math:`u` is applied in full
whenever two wheels can give it, and :math:`\varphi` is scaled back first. Clipping each
wheel on its own instead would take torque away from :math:`u` for a turn (with
:math:`u = 150`, :math:`\varphi = 30`, :math:`\tau_{max} = 80` N m it applies
:math:`u_s = 140`): the pitch loop would lose 10 N m of balance torque to a turn, which
costs a fall where a slower turn costs only time. The pitch and yaw-rate PIDs are
told the applied :math:`u_s` and :math:`\varphi_s` (through
:meth:`~twddr_gen.controllers.pid.PID.track`) so that their integrators do not wind up
(back-calculation or clamping, as each PID is configured).

Per-wheel torque intervals (a voltage-limited DC motor)
-------------------------------------------------------
:meth:`Cascade.update` also takes this sample's intervals :math:`[lo_L, hi_L]`,
:math:`[lo_R, hi_R]` (``wheel_bounds``), what a motor on a supply :math:`V_{max}` allows at
its wheel's speed (:class:`~twddr_gen.controllers.motor_driver.MotorDriver`); they need not
be symmetric and move with the speed. They are applied as the torque limit is, within it:
balance first, :math:`u_s = \operatorname{clip}(u, lo_L + lo_R, hi_L + hi_R)`, then
:math:`\varphi` clipped so that both wheels stay in their intervals (:func:`_share_within`),
the PIDs told the applied values and the velocity integrator held as below. With
:math:`\pm\tau_{max}` on both wheels this is the torque limit exactly (tested).

The velocity loop's output is a pitch set point, which no actuator limits directly, but
its integrator winds up all the same while the wheels saturate: the inner loop cannot
follow :math:`\alpha_{ref}`, the speed error persists and
:math:`\int (v_{ref} - v)\,dt` grows. Two measures against that (both off in the
paper's settings, where nothing saturates):

* **conditional integration** (``velocity_anti_windup=True``, the default): in a sample
  in which a wheel saturates, the velocity PID's integrator keeps the value it had
  before the sample (its increment :math:`K_I T_s e_k` is discarded) **only if that
  increment would raise the demanded torque in the direction already saturated**
  (:meth:`~twddr_gen.controllers.pid.PID.hold_integral` with :math:`\sigma =
  \mathrm{VELOCITY\_SIGN}\cdot\mathrm{PITCH\_SIGN}\cdot\operatorname{sign}(K_{P,\alpha})
  \cdot\operatorname{sign}(u)`; an increment keeping the sign of :math:`\sigma` is held).

  Which sign of the velocity error raises the demanded :math:`u`: an increment
  :math:`\Delta I_v` raises :math:`\alpha_{ref}` by :math:`\mathrm{VELOCITY\_SIGN}\,\Delta
  I_v` and so changes the demanded :math:`u = -\mathrm{PID}_\alpha(\alpha_{ref} -
  \alpha)` by :math:`-K_{P,\alpha}\Delta I_v` at once, and the pitch integrator keeps
  moving it the same way (:math:`-K_{I,\alpha}\Delta I_v` per second) for as long as
  :math:`\alpha` does not follow. So a **negative** velocity error, :math:`v_{ref} < v`
  (brake: lean back), raises the demanded :math:`u`: to lean back the wheels must first
  drive forward, past the centre of mass. With :math:`u > 0` saturated (a wheel at
  :math:`+\tau_{max}`), integrating :math:`v_{ref} - v < 0` is held: the wheels cannot
  drive further forward, the lean back cannot start, and the integrator would only
  store the error, to be released as a deep back-swing once the wheels come out of
  saturation (the push test of ``tests/test_limits.py``). :math:`v_{ref} - v > 0` keeps
  integrating: it lowers the demand and helps leave the saturation. Mirrored for
  :math:`u < 0`. Only after the lean has been reached does the sign reverse (a held
  forward lean needs forward torque, against friction at a steady speed: the closed
  pitch loop's step response from :math:`\alpha_{ref}` to :math:`u` starts at
  :math:`-K_{P,\alpha}` and ends positive, the non-minimum-phase start of every lean);
  that is the plant's response once the loop is closed again, not what the controller
  stores while its output is clipped, and the lean set-point limit below bounds what it
  can store in that direction. Where only the yaw command is scaled back,
  :math:`\operatorname{sign}(u)` is still the direction in which the saturated wheel's
  demand grows (more :math:`|u|` leaves less for :math:`\varphi`);
* **lean set-point limit** ``alpha_ref_max_rad`` = :math:`\alpha_{max}`: the velocity
  PID's output is saturated to :math:`[-\alpha_{max}, \alpha_{max}]` with that PID's own
  anti-windup (``anti_windup``), so that the robot is never asked to lean further than
  it can hold; the steady acceleration this permits is about
  :math:`g \tan\alpha_{max}`.

Speed set-point rate limit (off by default, as in the paper)
-------------------------------------------------------------
With ``v_ref_rate_max_m_s2`` = :math:`a_{ref}` the speed set point that the velocity
PID sees is slew-limited, :math:`|v^*_{ref,k} - v^*_{ref,k-1}| \le a_{ref} T_s`, starting
from the measured speed at :meth:`Cascade.reset`. Why: the velocity PID's proportional
term turns a set-point step :math:`\Delta v` into a lean step :math:`K_P \Delta v`, and
the pitch PID turns that into a torque step; with r = 0.05 m every 1 N m of sudden wheel
torque asks the ground for 20 N of traction, more than mu times the 14.7 N each wheel
carries. A planner whose speed set point jumps from 0 to :math:`v_{far}` at the start
would make the wheels slip; ramping it at a physical acceleration does not.

References
----------
J. Moritz, M. Musa, U. Wejinya, "Design and Modeling of a Two-wheeled Differential
Drive Robot", Section 6, eq. (68), Fig. 9, Table 1.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields
from typing import Any, Iterator

from ..core.schema import check, section, setting
from .faults import (FAULT_ALPHA, FAULT_BOUNDS, FAULT_SETPOINT, FAULT_STATE, FAULT_THETA_DOT, FAULT_V, FaultRecord,
                     finite_flags)
from .pid import ANTI_WINDUP_MODES, DEFAULT_SAMPLE_TIME_S, PID, AntiWindup, PIDGains

__all__ = [
    "LOOP_NAMES",
    "PITCH_SIGN",
    "VELOCITY_SIGN",
    "YAW_RATE_SIGN",
    "LoopGains",
    "ActuatorLimits",
    "NO_LIMITS",
    "Cascade",
    "as_loop_gains",
]

#: The three loops of Fig. 9, in file and design order (pitch first; velocity needs its gains).
LOOP_NAMES: tuple[str, ...] = ("pitch", "velocity", "yaw_rate")

#: Pitch loop sign: ``u = -PID_alpha(alpha_ref - alpha)``. Positive ``u`` (wheel torque
#: forward) pitches the body *backwards* (``B[alpha_dot, u] < 0`` on the model: the
#: reaction torque on the body), so a forward lean (alpha > alpha_ref, e < 0) must give
#: u > 0: drive the wheels forward, back under the centre of mass.
PITCH_SIGN: float = -1.0

#: Velocity loop sign: ``alpha_ref = +PID_v(v_ref - v)``. Leaning forward is what speeds
#: the robot up: with the pitch loop closed, ``v/alpha_ref`` integrates with a positive
#: low-frequency gain (``lim s v/alpha_ref > 0``).
VELOCITY_SIGN: float = 1.0

#: Yaw-rate loop sign: ``phi = +PID_yaw(theta_dot_ref - theta_dot)``. ``phi = tau_R - tau_L
#: > 0`` turns counter-clockwise, i.e. raises ``theta_dot`` (``B[theta_dot, phi] > 0``).
YAW_RATE_SIGN: float = 1.0


@dataclass(frozen=True)
class LoopGains:
    """The gains of the three loops of paper Fig. 9.

    Parameters
    ----------
    pitch : PIDGains
        ``alpha`` [rad] -> ``u`` [N m].
    velocity : PIDGains
        ``v`` [m/s] -> ``alpha_ref`` [rad].
    yaw_rate : PIDGains
        ``theta_dot`` [rad/s] -> ``phi`` [N m].

    Notes
    -----
    Any object with these three attributes is accepted by :class:`Cascade`.
    """

    pitch: PIDGains = section(PIDGains, "alpha [rad] -> u = tau_L + tau_R [N m]", required=True)
    velocity: PIDGains = section(PIDGains, "v [m/s] -> alpha_ref [rad]", required=True)
    yaw_rate: PIDGains = section(PIDGains, "theta_dot [rad/s] -> phi = tau_R - tau_L [N m]", required=True)

    def __post_init__(self) -> None:
        check(self)

    def __iter__(self) -> Iterator[tuple[str, PIDGains]]:
        """``(loop name, gains)`` pairs in :data:`LOOP_NAMES` order."""
        return iter((name, getattr(self, name)) for name in LOOP_NAMES)

    def __getitem__(self, name: str) -> PIDGains:
        if name not in LOOP_NAMES:
            raise KeyError(f"{name!r} is not a loop; loops are {', '.join(LOOP_NAMES)}")
        return getattr(self, name)

    def replace(self, **changes: PIDGains) -> "LoopGains":
        """A copy with some loops' gains replaced."""
        return LoopGains(**{**{n: getattr(self, n) for n in LOOP_NAMES}, **changes})


assert tuple(f.name for f in fields(LoopGains)) == LOOP_NAMES

def _demand_sign(pitch: PIDGains) -> float:
    """Sign of the change of the demanded ``u`` per unit increase of ``alpha_ref``, now.

    ``u = PITCH_SIGN * PID_alpha(alpha_ref - alpha)``: ``PITCH_SIGN * sign(b K_P)`` (or of
    ``K_I`` for a loop whose set point has no proportional path, ``b K_P = 0``); -1 for
    every positive gain set.
    """
    kb = pitch.kp * pitch.setpoint_weight
    k = kb if kb != 0.0 else pitch.ki
    return PITCH_SIGN * (1.0 if k > 0.0 else (-1.0 if k < 0.0 else 0.0))


def _share_torque(u: float, phi: float, limit: float) -> tuple[float, float]:
    r"""Applied ``(u_s, phi_s)`` [N m] under a per-wheel limit, balance first.

    :math:`u_s = \operatorname{sat}_{2\tau_{max}}(u)`,
    :math:`\varphi_s = \operatorname{sat}_{2\tau_{max} - |u_s|}(\varphi)`, so that
    :math:`|u_s| + |\varphi_s| \le 2\tau_{max}`, i.e. both wheels within
    :math:`\pm\tau_{max}` (module docstring). Returns ``(u, phi)`` themselves (the same
    floats) when they fit.

    Parameters
    ----------
    u, phi : float
        Demanded :math:`u = \tau_L + \tau_R` and :math:`\varphi = \tau_R - \tau_L` [N m].
    limit : float
        Per-wheel limit :math:`\tau_{max} > 0` [N m].

    Returns
    -------
    (float, float)
        :math:`(u_s, \varphi_s)` [N m].
    """
    both = 2.0 * limit
    u_s = both if u > both else (-both if u < -both else u)
    left = both - abs(u_s)
    phi_s = left if phi > left else (-left if phi < -left else phi)
    return u_s, phi_s


def _share_within(u: float, phi: float, lo_l: float, hi_l: float, lo_r: float,
                  hi_r: float) -> tuple[float, float]:
    r"""Applied ``(u_s, phi_s)`` [N m] for per-wheel intervals ``[lo_L, hi_L]``, ``[lo_R, hi_R]``, balance first.

    The generalization of :func:`_share_torque` to limits that differ between the wheels and
    need not be symmetric (a voltage-limited motor's, which move with the wheel's speed):
    :math:`u_s = \operatorname{clip}(u, lo_L + lo_R, hi_L + hi_R)`, then :math:`\varphi` clipped to
    the interval in which both :math:`\tau_L = (u_s - \varphi)/2` and :math:`\tau_R = (u_s + \varphi)/2`
    stay within their bounds, :math:`[\max(u_s - 2hi_L, 2lo_R - u_s), \min(u_s - 2lo_L, 2hi_R - u_s)]`,
    never empty for such a :math:`u_s`. With :math:`\pm\tau_{max}` on both wheels it is
    :func:`_share_torque`.
    """
    u_lo, u_hi = lo_l + lo_r, hi_l + hi_r
    u_s = u_hi if u > u_hi else (u_lo if u < u_lo else u)
    p_lo = max(u_s - 2.0 * hi_l, 2.0 * lo_r - u_s)
    p_hi = min(u_s - 2.0 * lo_l, 2.0 * hi_r - u_s)
    phi_s = p_hi if phi > p_hi else (p_lo if phi < p_lo else phi)
    return u_s, phi_s


def _intersect(lo: float, hi: float, lim: float | None) -> tuple[float, float]:
    """``[lo, hi]`` within ``[-lim, lim]``; where they do not meet, the motor's bound nearest to it."""
    if lim is None:
        return lo, hi
    a, b = max(lo, -lim), min(hi, lim)
    if a > b:  # the motor cannot get inside the torque limit at this speed (back-EMF braking)
        a = b = hi if hi < -lim else lo
    return a, b


def as_loop_gains(gains: Any) -> LoopGains:
    """The three loops' gains as a :class:`LoopGains`.

    Accepts a ``LoopGains`` (what :func:`twddr_gen.config.gains.load_gains` returns;
    Table 1's are :data:`twddr_gen.config.gains.TABLE1`) or any object with ``pitch``,
    ``velocity`` and ``yaw_rate`` attributes holding
    :class:`~twddr_gen.controllers.pid.PIDGains`.
    """
    if isinstance(gains, LoopGains):
        return gains
    try:
        parts = (gains.pitch, gains.velocity, gains.yaw_rate)
    except AttributeError:
        raise TypeError(
            f"gains = {gains!r} has no pitch/velocity/yaw_rate; pass LoopGains or load_gains(path)"
        ) from None
    for name, g in zip(("pitch", "velocity", "yaw_rate"), parts):
        if not isinstance(g, PIDGains):
            raise TypeError(f"gains.{name} = {g!r} is not a PIDGains")
    return LoopGains(*parts)


@dataclass(frozen=True)
class ActuatorLimits:
    """The motor torque limit and the limits inside the cascade (a profile's ``[actuator]``).

    The paper has none of them: every limit is off by default. The module docstring says
    what each does; :class:`Cascade` applies them.
    """

    torque_limit_Nm: float | None = setting(None, "N m", "per-wheel motor torque limit", gt=0)
    anti_windup: AntiWindup = setting("back-calculation", doc="anti-windup of the PIDs against the limits",
                                      choices=ANTI_WINDUP_MODES)
    alpha_ref_max_rad: float | None = setting(None, "rad", "lean set-point limit on the velocity PID's output",
                                              gt=0, lt=0.5 * math.pi)
    velocity_anti_windup: bool = setting(True, doc="conditional integration of the velocity PID while a wheel "
                                         "torque is clipped")
    v_ref_rate_max_m_s2: float | None = setting(None, "m/s^2", "slew limit of the speed set point", gt=0)

    def __post_init__(self) -> None:
        check(self)


#: No limit of any kind (the paper's setting).
NO_LIMITS = ActuatorLimits()


class Cascade:
    r"""The controller of paper Fig. 9 (see the module docstring for the loop signs).

    Parameters
    ----------
    gains : LoopGains
        The three loops' gains (Table 1's: :data:`twddr_gen.config.gains.TABLE1`).
    limits : ActuatorLimits
        Torque limit, anti-windup mode, lean set-point limit, conditional integration of
        the velocity PID, speed set-point slew limit; default none (the paper).
    sample_time_s : float
        Controller sample time :math:`T_s` [s]; default 1 ms (the paper gives none).
    velocity_loop : bool
        Run the forward-velocity PID; if False, :math:`\alpha_{ref} = 0`.
    yaw_rate_loop : bool
        Run the yaw-rate PID; if False, :math:`\varphi = 0`.

    ``anti_windup = "none"`` also turns off the velocity loop's conditional integration
    (a fully wound-up reference case).

    Raises
    ------
    ValueError
        One line: non-positive sample time (the limits validate themselves).
    """

    def __init__(
        self,
        gains: LoopGains,
        limits: ActuatorLimits = NO_LIMITS,
        sample_time_s: float = DEFAULT_SAMPLE_TIME_S,
        velocity_loop: bool = True,
        yaw_rate_loop: bool = True,
    ) -> None:
        self.gains: LoopGains = as_loop_gains(gains)
        if not isinstance(limits, ActuatorLimits):
            raise TypeError(f"limits = {limits!r} is not an ActuatorLimits; pass ActuatorLimits(...)")
        self.limits: ActuatorLimits = limits
        anti_windup = limits.anti_windup
        alpha_ref_max_rad = limits.alpha_ref_max_rad
        v_ref_rate_max_m_s2 = limits.v_ref_rate_max_m_s2
        self.torque_limit_Nm: float | None = limits.torque_limit_Nm
        self.alpha_ref_max_rad: float | None = alpha_ref_max_rad
        self.v_ref_rate_max_m_s2: float | None = v_ref_rate_max_m_s2
        self.velocity_anti_windup: bool = limits.velocity_anti_windup and anti_windup != "none"
        self.velocity_loop: bool = bool(velocity_loop)
        self.yaw_rate_loop: bool = bool(yaw_rate_loop)
        self.pitch_pid = PID(self.gains.pitch, sample_time_s, anti_windup=anti_windup)
        # alpha_ref = VELOCITY_SIGN * PID_v, VELOCITY_SIGN = +1: the limit is symmetric anyway.
        vel_limits = None if alpha_ref_max_rad is None else (-alpha_ref_max_rad, alpha_ref_max_rad)
        self.velocity_pid = PID(self.gains.velocity, sample_time_s, output_limits=vel_limits,
                                      anti_windup=anti_windup)
        self.yaw_rate_pid = PID(self.gains.yaw_rate, sample_time_s, anti_windup=anti_windup)
        self.sample_time_s: float = self.pitch_pid.sample_time
        self._dv_max = None if v_ref_rate_max_m_s2 is None else v_ref_rate_max_m_s2 * self.sample_time_s
        self.v_ref: float = 0.0  #: speed set point the velocity PID saw last sample [m/s]
        self._pitch = self.pitch_pid.update
        self._velocity = self.velocity_pid.update if self.velocity_loop else None
        self._yaw = self.yaw_rate_pid.update if self.yaw_rate_loop else None
        # Last sample, for logging without allocating a tuple per step.
        self.alpha_ref: float = 0.0
        self.u: float = 0.0
        self.phi: float = 0.0
        self.saturated: bool = False
        #: The latched fault (:mod:`twddr_gen.controllers.faults`): zero torque until :meth:`reset`.
        self.fault: FaultRecord = FaultRecord()

    def reset(self, alpha: float = 0.0, v: float = 0.0, theta_dot: float = 0.0) -> None:
        """Start a run from the measured ``alpha`` [rad], ``v`` [m/s], ``theta_dot`` [rad/s].

        Integrators and derivative filters are cleared; each derivative differences
        against the first measurement (no derivative kick on the first sample). The fault is
        cleared, or latched at sample 0 where a measurement is not finite (the state then zeros).
        """
        bad = finite_flags(((alpha, FAULT_ALPHA), (v, FAULT_V), (theta_dot, FAULT_THETA_DOT)))
        self.pitch_pid.reset(measurement=alpha)
        self.velocity_pid.reset(measurement=v)
        self.yaw_rate_pid.reset(measurement=theta_dot)
        self.v_ref = float(v) if not bad & FAULT_V else 0.0
        self.fault.clear()
        self.fault.latch(bad, 0)
        self.alpha_ref = 0.0
        self.u = 0.0
        self.phi = 0.0
        self.saturated = False

    def update(
        self, v_ref: float, theta_dot_ref: float, alpha: float, v: float, theta_dot: float,
        wheel_bounds: tuple[float, float, float, float] | None = None, alpha_dot: float = 0.0,
    ) -> tuple[float, float]:
        r"""One controller sample: set points and measurements -> ``(tau_L, tau_R)`` [N m].

        Parameters
        ----------
        v_ref : float
            Forward-speed set point [m/s] (ignored when the velocity loop is off).
        theta_dot_ref : float
            Yaw-rate set point [rad/s] (ignored when the yaw-rate loop is off).
        alpha, v, theta_dot : float
            Measured pitch [rad], forward speed [m/s], yaw rate [rad/s].
        wheel_bounds : (lo_L, hi_L, lo_R, hi_R), optional
            This sample's wheel-torque intervals [N m] besides the torque limit, e.g. what a
            voltage-limited motor allows at its speed
            (:meth:`~twddr_gen.controllers.motor_driver.MotorDriver.torque_bounds`). They are
            applied as the torque limit is (balance first, the same anti-windup), within it.
        alpha_dot : float
            Pitch rate [rad/s]: not used (the pitch PID differentiates ``alpha``); taken so that
            every controller has one interface (:class:`~twddr_gen.controllers.lqr.LQR` needs it).

        Returns
        -------
        (float, float)
            Applied wheel torques ``tau_L, tau_R`` [N m], after the limit if one is set.
            ``alpha_ref``, ``u``, ``phi`` (the applied values) and ``saturated`` (a
            wheel reached the limit) of the sample are left as attributes.

        Notes
        -----
        Under the torque limit the balance command comes first (module docstring):
        :math:`u` is clipped only to :math:`\pm 2\tau_{max}`, what two wheels can give,
        and the yaw command :math:`\varphi` only to what is left,
        :math:`|\varphi| \le 2\tau_{max} - |u|`. The pitch and yaw-rate PIDs are told
        the applied values (:meth:`~twddr_gen.controllers.pid.PID.track`); the velocity
        PID's integrator is held only where its increment would ask for more torque in
        the saturated direction (:meth:`~twddr_gen.controllers.pid.PID.hold_integral`
        with :math:`\sigma = \mathrm{VELOCITY\_SIGN}\cdot\operatorname{sign}(u)`).
        """
        vel = self._velocity
        t = v_ref + theta_dot_ref + alpha + v + theta_dot
        bad = 0
        if t - t != 0.0:  # one test for the usual sample; which input, only when one is not finite
            bad = finite_flags(((v_ref, FAULT_SETPOINT), (theta_dot_ref, FAULT_SETPOINT), (alpha, FAULT_ALPHA),
                                (v, FAULT_V), (theta_dot, FAULT_THETA_DOT)))
        if wheel_bounds is not None and not all(math.isfinite(b) for b in wheel_bounds):
            bad |= FAULT_BOUNDS
        if self.fault.count(bad):
            return self._safe()
        dv = self._dv_max
        if dv is not None:
            prev = self.v_ref
            v_ref = prev + dv if v_ref > prev + dv else (prev - dv if v_ref < prev - dv else v_ref)
            self.v_ref = v_ref
        alpha_ref = VELOCITY_SIGN * vel(v_ref, v) if vel is not None else 0.0
        u = PITCH_SIGN * self._pitch(alpha_ref, alpha)
        yaw = self._yaw
        phi = YAW_RATE_SIGN * yaw(theta_dot_ref, theta_dot) if yaw is not None else 0.0
        tau_l = 0.5 * (u - phi)
        tau_r = 0.5 * (u + phi)
        if (self.pitch_pid.refused or (vel is not None and self.velocity_pid.refused)
                or (yaw is not None and self.yaw_rate_pid.refused) or not (math.isfinite(tau_l) and math.isfinite(tau_r))):
            self.fault.latch(FAULT_STATE, self.fault.this())
            return self._safe()
        self.alpha_ref = alpha_ref
        lim = self.torque_limit_Nm
        clipped = False
        if wheel_bounds is not None:
            lo_l, hi_l = _intersect(wheel_bounds[0], wheel_bounds[1], lim)
            lo_r, hi_r = _intersect(wheel_bounds[2], wheel_bounds[3], lim)
            if tau_l > hi_l or tau_l < lo_l or tau_r > hi_r or tau_r < lo_r:
                u_dem = u
                u, phi = _share_within(u, phi, lo_l, hi_l, lo_r, hi_r)
                tau_l = min(max(0.5 * (u - phi), lo_l), hi_l)
                tau_r = min(max(0.5 * (u + phi), lo_r), hi_r)
                clipped = True
        elif lim is not None and (tau_l > lim or tau_l < -lim or tau_r > lim or tau_r < -lim):
            u_dem = u
            u, phi = _share_torque(u, phi, lim)
            # |u| + |phi| <= 2 lim holds exactly; the halves may round one ulp past lim.
            tau_l = min(max(0.5 * (u - phi), -lim), lim)
            tau_r = min(max(0.5 * (u + phi), -lim), lim)
            clipped = True
        if clipped:
            # Tell the PIDs the applied outputs (track() ignores an unchanged one).
            self.pitch_pid.track(u / PITCH_SIGN)
            if yaw is not None:
                self.yaw_rate_pid.track(phi / YAW_RATE_SIGN)
            if vel is not None and self.velocity_anti_windup:
                # An increment dI raises alpha_ref by VELOCITY_SIGN dI and the demanded u by
                # _demand_sign * VELOCITY_SIGN dI: held if that is towards sign(u_dem).
                # the saturated direction: where u was cut, else (only phi cut) the sign of u
                over = u_dem - u if u_dem != u else u_dem
                towards = 1.0 if over > 0.0 else (-1.0 if over < 0.0 else 0.0)
                self.velocity_pid.hold_integral(VELOCITY_SIGN * _demand_sign(self.gains.pitch) * towards)
            self.saturated = True
        else:
            self.saturated = False
        self.u = u
        self.phi = phi
        return tau_l, tau_r

    def _safe(self) -> tuple[float, float]:
        """A latched fault's sample: zero torque, no state moves."""
        self.alpha_ref = self.u = self.phi = 0.0
        self.saturated = False
        return 0.0, 0.0

    def __repr__(self) -> str:
        return (
            f"Cascade({self.gains!r}, {self.limits!r}, sample_time_s={self.sample_time_s!r}, "
            f"velocity_loop={self.velocity_loop!r}, yaw_rate_loop={self.yaw_rate_loop!r})"
        )

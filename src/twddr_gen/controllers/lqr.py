r"""Discrete LQR state feedback with integral action: what a firmware runs beside the cascade.

The gain :math:`K` is designed elsewhere (:mod:`twddr_gen.linear.lqr`, ``python -m twddr_gen.tune
--method lqr``: ``control.dlqr`` on the zero-order-hold discretization of the derived linear
model, Bryson weights from :class:`LQRLimits`); this module runs it on plain floats, one
sample at a time, with no NumPy in :meth:`LQR.update`.

State and law
-------------
The feedback state, in the column order of :data:`LQR_STATES`, is

.. math::

    x = (\alpha,\ v - b_v v_{sp},\ \dot\theta - b_{\dot\theta} \dot\theta_{sp},\ \dot\alpha,\ z_v,\ z_{\dot\theta}),
    \qquad z_{v,k+1} = z_{v,k} + T_s (v_{sp,k} - v_k), \quad
    z_{\dot\theta,k+1} = z_{\dot\theta,k} + T_s (\dot\theta_{sp,k} - \dot\theta_k),

the four plant states that matter for balance, speed and turning (in the contract's order)
and the forward-Euler integrals of the speed and yaw-rate errors (so a constant set point
is tracked with no steady error, whatever the friction), and

.. math:: (u_L, u_R) = N_u W r - K x , \qquad r = (v_{sp}, \dot\theta_{sp}),\ W = \operatorname{diag}(b_v, b_{\dot\theta}),

the wheel torques :math:`\tau_L, \tau_R` [N m] (``inputs = "torque"``) or, for a design on
the motor-driven model, the armature voltages :math:`V_L, V_R` [V] (``inputs = "voltage"``;
:meth:`~twddr_gen.controllers.motor_driver.MotorDriver.command_voltages` gives them the
supply's bounds and reports the wheel torques). ``x, y, theta`` are not fed back: the set
points are a speed and a yaw rate (the planner's, as for the cascade), position and heading
are the planner's business, and the lateral position is not even controllable (no lateral
slip). The set points enter the integrators and, weighted by :math:`b_v, b_{\dot\theta}`
(``v_setpoint_weight``, ``theta_dot_setpoint_weight``; a two-degree-of-freedom form like the
PIDs' set-point weight, which changes no loop property), the speed and yaw-rate states and the
feedforward :math:`N_u` (``feedforward``: the design model's steady-state commands per unit
set point, :func:`twddr_gen.linear.lqr.steady_state_inputs`; at upright rest the friction's
:math:`c/r` per wheel per m/s), so that the integrators only correct what the model gets
wrong. Without the feedforward the integrators must build up the friction's torque
themselves, and the linear speed step of the recommended design overshoots by 72 % (139 % at
:math:`c = 1.5`) instead of 20 % (65 %); over 50 sampled robots 7.3a stayed upright in 82 %
instead of 94 % (docs/lqr.md). Defaults: the speed
as an error (:math:`b_v = 1`: the slew-limited speed set point is followed promptly; with
0 the recommended profile's 7.3a ends 0.16 m from its target, outside rho_x), the yaw rate
through the integrator only (:math:`b_{\dot\theta} = 0`: the planner's yaw-rate set point
steps at the start of a run, and with :math:`b_{\dot\theta} = 1` that step asked for 7.4
times the traction friction gives in the first sample of 7.3a).

Saturation and anti-windup
--------------------------
The commands are limited as the cascade's are (:mod:`twddr_gen.controllers.cascade`): per
wheel to the torque limit and, through a motor, to this sample's intervals, **balance
first** (:math:`u = u_L + u_R` clipped to what two wheels give, then :math:`\varphi = u_R -
u_L` to what is left). Anti-windup is **conditional integration** (clamping): in a sample
in which a command was cut, each integrator's increment :math:`T_s e` is discarded if it
would push the demanded :math:`u` or :math:`\varphi` further in the direction in which it
was cut (its change of :math:`u` is :math:`-(K_{L,j} + K_{R,j}) T_s e`, of :math:`\varphi`
:math:`-(K_{R,j} - K_{L,j}) T_s e`); increments that lead out of the saturation are kept. The
speed set point's slew limit (``v_ref_rate_max_m_s2``) is applied as in the cascade; the lean
set-point limit has no counterpart (there is no lean set point).

Loops switched off (paper 7.1: speed and yaw uncontrolled) do not exist for a state feedback:
``K`` is one design on every state, and without its speed columns the closed loop is unstable
(largest ``|z|`` 1.0010 for the default design: checked), so ``velocity_loop`` and
``yaw_rate_loop`` are accepted for the cascade's interface and ignored; in 7.1 and 7.2 the LQR
holds the speed (and yaw rate) at their set points 0, as the cascade does with
``[disturbances] velocity_loop = true`` (the ``recommended`` profile's setting).

The interface is the cascade's (:class:`~twddr_gen.controllers.cascade.Cascade`): ``reset``,
``update(v_sp, theta_dot_sp, alpha, v, theta_dot, wheel_bounds, alpha_dot=...)``,
``sample_time_s``, ``torque_limit_Nm``, ``alpha_ref`` (0: no lean set point), ``u``,
``phi``, ``saturated``; the pitch rate :math:`\dot\alpha` must be given (the exact state or an
estimate: the gyro's pitch rate, a Kalman filter's).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from ..core.schema import SettingError, check, section, setting
from .cascade import NO_LIMITS, ActuatorLimits, _intersect, _share_within
from .faults import (FAULT_ALPHA, FAULT_ALPHA_DOT, FAULT_BOUNDS, FAULT_CONFIG, FAULT_SETPOINT, FAULT_STATE,
                     FAULT_THETA_DOT, FAULT_V, FaultRecord, finite_flags)
from .pid import DEFAULT_SAMPLE_TIME_S

__all__ = ["PLANT_STATES", "INTEGRATOR_STATES", "LQR_STATES", "LQR_INPUTS", "LQRLimits", "LQRGains", "LQR"]

#: The plant states fed back, names of :data:`twddr_gen.model.STATES`, in its order.
PLANT_STATES: tuple[str, ...] = ("alpha", "v", "theta_dot", "alpha_dot")
#: The integrator states: integrals of the speed error [m] and of the yaw-rate error [rad].
INTEGRATOR_STATES: tuple[str, ...] = ("v_error_integral", "theta_dot_error_integral")
#: Columns of ``K``.
LQR_STATES: tuple[str, ...] = PLANT_STATES + INTEGRATOR_STATES
#: Rows of ``K`` by ``inputs``: the contract's input names.
LQR_INPUTS: dict[str, tuple[str, str]] = {"torque": ("tau_L", "tau_R"), "voltage": ("V_L", "V_R")}


@dataclass(frozen=True)
class LQRLimits:
    r"""Bryson's rule: the largest acceptable value of each state and input.

    :math:`Q = \operatorname{diag}(1/x_{i,max}^2)`, :math:`R = \operatorname{diag}(1/u_{max}^2)`:
    a state at its limit costs as much as an input at its limit. Defaults: what a user of a
    balancing robot would state first (a lean of 0.1 rad, about 6 deg; a lean rate of 1 rad/s;
    0.5 m/s of speed error; 0.5 rad/s of yaw-rate error; 0.5 m behind the speed set point's
    path; 0.25 rad behind its heading); the input's limit is the robot's (the profile's torque
    limit, or the motor's supply) unless given.
    """

    alpha_max_rad: float = setting(0.1, "rad", "largest acceptable lean", gt=0, lt=0.5 * math.pi)
    alpha_dot_max_rad_s: float = setting(1.0, "rad/s", "largest acceptable lean rate", gt=0, le=1e3)
    v_error_max_m_s: float = setting(0.5, "m/s", "largest acceptable speed error", gt=0, le=1e3)
    theta_dot_error_max_rad_s: float = setting(0.5, "rad/s", "largest acceptable yaw-rate error", gt=0, le=1e3)
    v_error_integral_max_m: float = setting(0.5, "m", "largest acceptable integral of the speed error", gt=0,
                                            le=1e3)
    theta_dot_error_integral_max_rad: float = setting(0.25, "rad", "largest acceptable integral of the yaw-rate "
                                                      "error", gt=0, le=1e3)
    torque_max_Nm: float | None = setting(None, "N m", "largest acceptable wheel torque (off: the profile's "
                                          "[actuator] torque_limit_Nm, else 10 N m)", gt=0, le=1e4)
    voltage_max_V: float | None = setting(None, "V", "largest acceptable armature voltage of a motor-driven "
                                          "robot (off: the motor's V_max)", gt=0, le=1e4)

    def __post_init__(self) -> None:
        check(self)


@dataclass(frozen=True)
class LQRGains:
    r"""An LQR design: ``u = -K x`` (module docstring), as a gain file's or profile's ``[lqr]`` table.

    ``K`` is empty until designed (``python -m twddr_gen.tune --method lqr``); its columns
    are :data:`LQR_STATES`, its rows the inputs of :data:`LQR_INPUTS` ``[inputs]``.
    """

    inputs: str = setting("torque", "", "what K commands: wheel torques tau_L, tau_R [N m] or a motor-driven "
                          "robot's voltages V_L, V_R [V]", choices=tuple(LQR_INPUTS))
    sample_time_s: float = setting(DEFAULT_SAMPLE_TIME_S, "s", "sample time of the design (must be the "
                                   "controller's)", gt=0)
    K: tuple[tuple[float, ...], ...] = setting((), "", "gain (2 rows: the inputs; 6 columns: alpha, v, "
                                               "theta_dot, alpha_dot, v_error_integral, "
                                               "theta_dot_error_integral), u = -K x", kind="matrix")
    v_setpoint_weight: float = setting(1.0, "", "weight b_v of the speed set point in the speed state, v - b_v "
                                       "v_sp (1: error feedback; 0: the set point through the integrator only)",
                                       ge=0, le=1)
    theta_dot_setpoint_weight: float = setting(0.0, "", "weight b_w of the yaw-rate set point in the yaw-rate "
                                               "state, theta_dot - b_w theta_dot_sp (0: through the integrator only)",
                                               ge=0, le=1)
    feedforward: tuple[tuple[float, ...], ...] = setting(
        (), "", "N_u: the design model's steady-state commands per unit set point (2 rows: the inputs; 2 columns: "
        "v_sp, theta_dot_sp), added to -K x (empty: none)", kind="matrix")
    limits: LQRLimits = section(LQRLimits, "Bryson limits of the design (python -m twddr_gen.tune --method lqr "
                                "reads them)")

    def __post_init__(self) -> None:
        check(self)
        if self.K and (len(self.K) != 2 or len(self.K[0]) != len(LQR_STATES)):
            raise SettingError("K", f"has {len(self.K)} x {len(self.K[0])} entries; give 2 rows "
                               f"({', '.join(LQR_INPUTS[self.inputs])}) of {len(LQR_STATES)} "
                               f"({', '.join(LQR_STATES)})")
        if self.feedforward and (len(self.feedforward) != 2 or len(self.feedforward[0]) != 2):
            raise SettingError("feedforward", f"has {len(self.feedforward)} x {len(self.feedforward[0])} entries; "
                               "give 2 rows (the inputs) of 2 (v_sp, theta_dot_sp)")

    @property
    def designed(self) -> bool:
        """``K`` is given."""
        return bool(self.K)


class LQR:
    r"""The LQR of the module docstring, with the cascade's interface.

    Parameters
    ----------
    gains : LQRGains
        A designed ``K`` and its sample time.
    limits : ActuatorLimits
        Torque limit (``torque_limit_Nm``), speed set-point slew limit; the others do not apply.
    sample_time_s : float
        Controller sample time [s]; must equal ``gains.sample_time_s`` (the design is for one).
    velocity_loop, yaw_rate_loop : bool
        Accepted for the cascade's interface and ignored: every state is fed back (module docstring).

    Raises
    ------
    ValueError
        One line: ``K`` not designed, or designed for another sample time.
    """

    def __init__(self, gains: LQRGains, limits: ActuatorLimits = NO_LIMITS,
                 sample_time_s: float = DEFAULT_SAMPLE_TIME_S, velocity_loop: bool = True,
                 yaw_rate_loop: bool = True) -> None:
        if not isinstance(gains, LQRGains) or not gains.designed:
            raise ValueError("the LQR has no gain K; design one with python -m twddr_gen.tune --method lqr")
        if not (sample_time_s > 0 and abs(sample_time_s - gains.sample_time_s) <= 1e-12 * sample_time_s):
            raise ValueError(f"lqr.sample_time_s = {gains.sample_time_s:g} s but the controller runs at "
                             f"{sample_time_s:g} s; design K at the controller's sample time")
        self.gains = gains
        self.limits = limits
        self.sample_time_s: float = float(sample_time_s)
        self.voltage: bool = gains.inputs == "voltage"
        self.torque_limit_Nm: float | None = limits.torque_limit_Nm
        self.velocity_loop, self.yaw_rate_loop = bool(velocity_loop), bool(yaw_rate_loop)  # ignored (module docstring)
        self._kl = tuple(gains.K[0])
        self._kr = tuple(gains.K[1])
        self._bv, self._bw = gains.v_setpoint_weight, gains.theta_dot_setpoint_weight
        nu = gains.feedforward or ((0.0, 0.0), (0.0, 0.0))
        self._nl = (self._bv * nu[0][0], self._bw * nu[0][1])  # the set points' direct path, weighted as in x
        self._nr = (self._bv * nu[1][0], self._bw * nu[1][1])
        rate = limits.v_ref_rate_max_m_s2
        self._dv_max = None if rate is None else rate * self.sample_time_s
        self.v_ref = 0.0
        self.z_v = 0.0  #: integral of the speed error [m]
        self.z_w = 0.0  #: integral of the yaw-rate error [rad]
        self.alpha_ref = 0.0  #: no lean set point (logged as 0)
        self.u = 0.0
        self.phi = 0.0
        self.saturated = False
        #: The latched fault (:mod:`twddr_gen.controllers.faults`): zero commands until :meth:`reset`.
        self.fault: FaultRecord = FaultRecord()

    def reset(self, alpha: float = 0.0, v: float = 0.0, theta_dot: float = 0.0) -> None:
        """Start a run: integrators cleared, the speed set point's slew starting from ``v`` [m/s]; the fault
        cleared (latched at sample 0 where ``v`` is not finite, the slew then from 0)."""
        bad = finite_flags(((v, FAULT_V),))
        self.fault.clear()
        self.fault.latch(bad, 0)
        self.v_ref = 0.0 if bad else float(v)
        self.z_v = self.z_w = 0.0
        self.u = self.phi = 0.0
        self.saturated = False

    def update(self, v_ref: float, theta_dot_ref: float, alpha: float, v: float, theta_dot: float,
               wheel_bounds: tuple[float, float, float, float] | None = None,
               alpha_dot: float | None = None) -> tuple[float, float]:
        """One sample: set points and measurements -> the commands ``(u_L, u_R)`` (torques [N m] or voltages [V]).

        ``wheel_bounds`` ``(lo_L, hi_L, lo_R, hi_R)``: this sample's intervals of the commands
        (a motor's, in the commands' unit), within the torque limit for a torque design.
        ``alpha_dot`` [rad/s] is required.
        """
        if alpha_dot is None:
            raise TypeError("LQR.update needs alpha_dot (the pitch rate, exact or estimated)")
        t = v_ref + theta_dot_ref + alpha + v + theta_dot + alpha_dot
        bad = 0
        if t - t != 0.0:  # one test for the usual sample; which input, only when one is not finite
            bad = finite_flags(((v_ref, FAULT_SETPOINT), (theta_dot_ref, FAULT_SETPOINT), (alpha, FAULT_ALPHA),
                                (v, FAULT_V), (theta_dot, FAULT_THETA_DOT), (alpha_dot, FAULT_ALPHA_DOT)))
        if wheel_bounds is not None and not all(math.isfinite(b) for b in wheel_bounds):
            bad |= FAULT_BOUNDS
        if not (self.sample_time_s > 0.0 and math.isfinite(self.sample_time_s)):
            bad |= FAULT_CONFIG
        if self.fault.count(bad):
            return self._safe()
        dv = self._dv_max
        if dv is not None:
            prev = self.v_ref
            v_ref = prev + dv if v_ref > prev + dv else (prev - dv if v_ref < prev - dv else v_ref)
            self.v_ref = v_ref
        ev = v_ref - v
        ew = theta_dot_ref - theta_dot
        zv, zw = self.z_v, self.z_w
        kl, kr = self._kl, self._kr
        bv, bw = self._bv, self._bw
        nl, nr = self._nl, self._nr
        ul = (nl[0] * v_ref + nl[1] * theta_dot_ref
              - (kl[0] * alpha + kl[1] * (v - bv * v_ref) + kl[2] * (theta_dot - bw * theta_dot_ref)
                 + kl[3] * alpha_dot + kl[4] * zv + kl[5] * zw))
        ur = (nr[0] * v_ref + nr[1] * theta_dot_ref
              - (kr[0] * alpha + kr[1] * (v - bv * v_ref) + kr[2] * (theta_dot - bw * theta_dot_ref)
                 + kr[3] * alpha_dot + kr[4] * zv + kr[5] * zw))
        u = ul + ur
        phi = ur - ul
        lim = None if self.voltage else self.torque_limit_Nm
        ts = self.sample_time_s
        dzv = ts * ev
        dzw = ts * ew
        t = u + phi + (zv + dzv) + (zw + dzw)
        if t - t != 0.0 and not (math.isfinite(u) and math.isfinite(phi) and math.isfinite(zv + dzv)
                                 and math.isfinite(zw + dzw)):
            self.fault.latch(FAULT_STATE, self.fault.this())
            return self._safe()
        clipped = False
        if wheel_bounds is not None or lim is not None:
            if wheel_bounds is None:
                assert lim is not None
                lo_l, hi_l, lo_r, hi_r = -lim, lim, -lim, lim
            else:
                lo_l, hi_l = _intersect(wheel_bounds[0], wheel_bounds[1], lim)
                lo_r, hi_r = _intersect(wheel_bounds[2], wheel_bounds[3], lim)
            if ul > hi_l or ul < lo_l or ur > hi_r or ur < lo_r:
                u_s, phi_s = _share_within(u, phi, lo_l, hi_l, lo_r, hi_r)
                ul = min(max(0.5 * (u_s - phi_s), lo_l), hi_l)
                ur = min(max(0.5 * (u_s + phi_s), lo_r), hi_r)
                su = u - u_s  # > 0: u was cut from above
                sp = phi - phi_s
                # conditional integration: drop an increment that drives a cut command further
                if dzv:
                    du, dp = -(kl[4] + kr[4]) * dzv, -(kr[4] - kl[4]) * dzv
                    if du * su > 0.0 or dp * sp > 0.0:
                        dzv = 0.0
                if dzw:
                    du, dp = -(kl[5] + kr[5]) * dzw, -(kr[5] - kl[5]) * dzw
                    if du * su > 0.0 or dp * sp > 0.0:
                        dzw = 0.0
                u, phi = u_s, phi_s
                clipped = True
        self.z_v = zv + dzv
        self.z_w = zw + dzw
        self.saturated = clipped
        self.u = u
        self.phi = phi
        return ul, ur

    def _safe(self) -> tuple[float, float]:
        """A latched fault's sample: zero commands (torques, or 0 V), no state moves."""
        self.u = self.phi = 0.0
        self.saturated = False
        return 0.0, 0.0

    def __repr__(self) -> str:
        return (f"LQR({self.gains!r}, {self.limits!r}, sample_time_s={self.sample_time_s!r}, "
                f"velocity_loop={self.velocity_loop!r}, yaw_rate_loop={self.yaw_rate_loop!r})")

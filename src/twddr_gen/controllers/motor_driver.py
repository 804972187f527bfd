r"""Torque demands to armature voltages: the DC-motor law inverted with the measured wheel rate.

What a firmware runs between the cascade and a motor driver (H-bridge, PWM duty
:math:`V / V_{max}`). Per wheel, with :math:`\omega = \dot\gamma - \dot\alpha` the wheel's
rate relative to the body (what a wheel encoder measures, docs/conventions.md "Sensors") and the
motor law of docs/conventions.md, "Motors" (armature inductance neglected),

.. math::

    \tau = n_g K_t \frac{V - K_b n_g \omega}{R_a}
    \quad\Longleftrightarrow\quad
    V = \frac{R_a}{n_g K_t}\,\tau + K_b n_g \omega .

The supply bounds :math:`|V| \le V_{max}`, so at the rate :math:`\omega` the wheel torques
that can be had are

.. math::

    \tau \in \left[\frac{n_g K_t}{R_a}(-V_{max} - K_b n_g \omega),\;
                   \frac{n_g K_t}{R_a}(V_{max} - K_b n_g \omega)\right],

an interval that moves with the speed (back-EMF): at the no-load rate
:math:`V_{max}/(K_b n_g)` no forward torque is left. :meth:`MotorDriver.torque_bounds` gives
these intervals to the cascade, which applies them as it applies its torque limit (balance
first, then the yaw command; the PIDs told the applied values, the velocity integrator held;
:class:`~twddr_gen.controllers.cascade.Cascade`), so the voltage limit has the same
anti-windup as the other limits. :meth:`MotorDriver.voltage` then inverts the law exactly.
:meth:`MotorDriver.command` is the whole sample (bounds, cascade, voltages), the one every
plant's loop calls (:mod:`twddr_gen.closedloop.engine`, :mod:`twddr_gen.closedloop.contact`).

This module imports nothing but the standard library (the controllers' rule): the motor's
constants come in as floats.
"""

from __future__ import annotations

import math
from typing import Callable

__all__ = ["MotorDriver"]


class MotorDriver:
    """The inverted motor law and the supply limit of one pair of identical motors.

    Parameters
    ----------
    K_t : float
        Torque constant [N m/A] (at the rotor).
    K_b : float
        Back-EMF constant [V s/rad] (at the rotor).
    R_a : float
        Armature resistance [ohm].
    n_g : float
        Gear ratio, rotor turns per wheel turn relative to the body.
    V_max : float
        Supply voltage [V]: the driver applies ``|V| <= V_max``.
    """

    __slots__ = ("K_t", "K_b", "R_a", "n_g", "V_max", "_gain", "_emf")

    def __init__(self, K_t: float, K_b: float, R_a: float, n_g: float, V_max: float) -> None:
        for name, value in (("K_t", K_t), ("K_b", K_b), ("R_a", R_a), ("n_g", n_g), ("V_max", V_max)):
            if not (value > 0.0):
                raise ValueError(f"{name} = {value!r} must be positive")
        self.K_t, self.K_b, self.R_a, self.n_g, self.V_max = (float(K_t), float(K_b), float(R_a),
                                                              float(n_g), float(V_max))
        self._gain = self.n_g * self.K_t / self.R_a   # wheel torque per volt across the resistance [N m/V]
        self._emf = self.K_b * self.n_g              # back-EMF per wheel rate [V s/rad]

    def stall_torque(self) -> float:
        """``n_g K_t V_max / R_a``: the largest torque per wheel, at rest [N m]."""
        return self._gain * self.V_max

    def no_load_rate(self) -> float:
        """``V_max / (K_b n_g)``: the wheel rate relative to the body at which no torque is left [rad/s]."""
        return self.V_max / self._emf

    def torque_bounds(self, w_L: float, w_R: float) -> tuple[float, float, float, float]:
        """``(lo_L, hi_L, lo_R, hi_R)``: the wheel torques [N m] the supply allows at the relative
        rates ``w_L, w_R`` [rad/s] (module docstring)."""
        g, e, vm = self._gain, self._emf, self.V_max
        bl, br = e * w_L, e * w_R
        return g * (-vm - bl), g * (vm - bl), g * (-vm - br), g * (vm - br)

    def voltage(self, tau: float, w: float) -> float:
        """The armature voltage [V] that gives the wheel torque ``tau`` [N m] at the relative rate
        ``w`` [rad/s], ``R_a tau / (n_g K_t) + K_b n_g w``, within ``[-V_max, V_max]`` (a torque
        inside :meth:`torque_bounds` is reproduced exactly; the clip only removes rounding); 0 V (the
        motor short-circuited: braking) where ``tau`` or ``w`` is not finite."""
        if not (math.isfinite(tau) and math.isfinite(w)):
            return 0.0
        v = tau / self._gain + self._emf * w
        vm = self.V_max
        return vm if v > vm else (-vm if v < -vm else v)

    def command(self, update: Callable[..., tuple[float, float]], v_sp: float, theta_dot_sp: float,
                alpha: float, v: float, theta_dot: float, w_L: float, w_R: float,
                alpha_dot: float = 0.0) -> tuple[float, float, float, float]:
        """One sample through the motors: ``(tau_L, tau_R, V_L, V_R)`` [N m, N m, V, V].

        ``update`` is the controller's (:meth:`~twddr_gen.controllers.cascade.Cascade.update`, or a
        torque-commanding :class:`~twddr_gen.controllers.lqr.LQR`'s), called with the set points,
        the measurements, the torque intervals the supply allows at the measured relative wheel
        rates ``w_L, w_R`` [rad/s] (:meth:`torque_bounds`) and the pitch rate ``alpha_dot``
        [rad/s]; its wheel torques become the voltages of :meth:`voltage`.
        """
        tl, tr = update(v_sp, theta_dot_sp, alpha, v, theta_dot, self.torque_bounds(w_L, w_R), alpha_dot=alpha_dot)
        return tl, tr, self.voltage(tl, w_L), self.voltage(tr, w_R)

    def voltage_bounds(self, w_L: float, w_R: float, torque_limit: float | None = None
                       ) -> tuple[float, float, float, float]:
        """``(lo_L, hi_L, lo_R, hi_R)``: the voltages [V] the supply allows, within those that keep the wheel
        torque inside ``+-torque_limit`` [N m] at the relative rates ``w_L, w_R`` [rad/s] (when one is given
        and can be met; else the supply's bound nearest to it)."""
        vm = self.V_max
        if torque_limit is None:
            return -vm, vm, -vm, vm
        d = torque_limit / self._gain
        out = []
        for w in (w_L, w_R):
            e = self._emf * w
            lo, hi = max(-vm, e - d), min(vm, e + d)
            if lo > hi:
                lo = hi = vm if e - d > vm else -vm
            out += [lo, hi]
        return out[0], out[1], out[2], out[3]

    def command_voltages(self, update: Callable[..., tuple[float, float]], v_sp: float, theta_dot_sp: float,
                         alpha: float, v: float, theta_dot: float, w_L: float, w_R: float,
                         alpha_dot: float = 0.0, torque_limit: float | None = None
                         ) -> tuple[float, float, float, float]:
        """One sample of a controller that commands voltages (an :class:`~twddr_gen.controllers.lqr.LQR`
        designed on the motor-driven model): ``(tau_L, tau_R, V_L, V_R)``.

        ``update`` gets the voltage intervals of :meth:`voltage_bounds` as its ``wheel_bounds`` and
        returns ``(V_L, V_R)``; the wheel torques are the motor law's at the measured rates,
        ``n_g K_t (V - K_b n_g w) / R_a``.
        """
        vl, vr = update(v_sp, theta_dot_sp, alpha, v, theta_dot, self.voltage_bounds(w_L, w_R, torque_limit),
                        alpha_dot=alpha_dot)
        g, e = self._gain, self._emf
        # the motor law's torques; 0 where a rate is not finite (the controller's fault gave 0 V)
        tl = g * (vl - e * w_L) if math.isfinite(w_L) else 0.0
        tr = g * (vr - e * w_R) if math.isfinite(w_R) else 0.0
        return tl, tr, vl, vr

    def sampler(self, controller: object) -> Callable[..., tuple[float, float, float, float]]:
        """The one-sample function for ``controller``, called as
        ``f(update, v_sp, theta_dot_sp, alpha, v, theta_dot, w_L, w_R, alpha_dot)``: :meth:`command` for a
        controller of wheel torques, :meth:`command_voltages` (within its ``torque_limit_Nm``) for one whose
        ``voltage`` attribute is true."""
        if not getattr(controller, "voltage", False):
            return self.command
        limit = getattr(controller, "torque_limit_Nm", None)

        def sample(update: Callable[..., tuple[float, float]], v_sp: float, theta_dot_sp: float, alpha: float,
                   v: float, theta_dot: float, w_L: float, w_R: float, alpha_dot: float = 0.0
                   ) -> tuple[float, float, float, float]:
            return self.command_voltages(update, v_sp, theta_dot_sp, alpha, v, theta_dot, w_L, w_R, alpha_dot, limit)

        return sample

    def current(self, V: float, w: float) -> float:
        """The armature current [A] at the voltage ``V`` [V] and the relative wheel rate ``w``
        [rad/s]: ``(V - K_b n_g w) / R_a`` (inductance neglected)."""
        return (V - self._emf * w) / self.R_a

    def __repr__(self) -> str:
        return (f"MotorDriver(K_t={self.K_t!r}, K_b={self.K_b!r}, R_a={self.R_a!r}, n_g={self.n_g!r}, "
                f"V_max={self.V_max!r})")

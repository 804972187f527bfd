r"""Artificial-potential-field planner of paper Section 5, eq. (58)-(67) and Fig. 7.

The planner turns the robot's pose and a target position into the two set points of
the cascade of Fig. 9: the forward speed :math:`v_{sp}` (for the velocity PID) and the
yaw rate :math:`\dot\theta_{sp}` (for the yaw-rate PID). It also returns the desired
yaw :math:`\theta_{des}` it steers towards.

Pipeline of :meth:`Planner.update`::

    e = target - (x, y)                                  eq. (59)
    F = truncated cone (Fig. 7) or paraboloid+cone field eq. (62)-(63)
    v_sp = ||F||                                         eq. (64)
    theta_des = atan2(F_y, F_x), wound up                eq. (65)-(67)
    e_theta = theta_des - theta, wrapped to (-pi, pi]    the short way; theta_des stays continuous
    theta_dot_sp = angular field of e_theta              Table 1: rho_theta, k_a, k_b
    optional limits (off by default): heading slowdown, braking, lateral acceleration

Notation: :math:`e` is the position error (target minus axle midpoint, paper eq. 59),
:math:`\rho` a threshold distance, :math:`k_a` the paraboloid gain, :math:`k_b` the cone
gain. Positions in m, speeds in m/s, angles in rad, yaw counter-clockwise from global x.

References
----------
J. Moritz, M. Musa, U. Wejinya, "Design and Modeling of a Two-wheeled Differential
Drive Robot", Section 5, eq. (58)-(67), Fig. 7, Table 1.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Literal, NamedTuple, Protocol, runtime_checkable

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ..core.schema import SettingError, check, setting
from .faults import FAULT_POSE, FAULT_SETPOINT, FAULT_STATE, FAULT_V, FaultRecord, finite_flags

__all__ = [
    "attractive_potential",
    "attractive_field",
    "truncated_cone_potential",
    "truncated_cone_field",
    "angular_field",
    "wind_up",
    "Target",
    "StationaryTarget",
    "CircularTarget",
    "PlannerSettings",
    "PlannerOutput",
    "Planner",
]

_TWO_PI = 2.0 * math.pi
_INV_TWO_PI = 1.0 / _TWO_PI  # a product instead of a division in the wind-up (the round is the same)


# --------------------------------------------------------------------------- fields
def _as_error(e: ArrayLike) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    e = np.asarray(e, dtype=float)
    if e.shape[-1:] != (2,):
        raise ValueError(f"e has shape {e.shape}; pass an array of shape (..., 2) [m]")
    return e, np.linalg.norm(e, axis=-1)


def _check_positive(name: str, value: float, unit: str) -> float:
    value = float(value)
    if not (math.isfinite(value) and value > 0.0):
        raise ValueError(f"{name} = {value!r} {unit} must be positive and finite; pass a value > 0")
    return value


def attractive_potential(e: ArrayLike, k_a: float, rho: float) -> NDArray[np.float64]:
    r"""Attractive potential :math:`U_a`, paper eq. (58), made continuous with eq. (61).

    .. math::

        U_a(e) = \begin{cases}
            \tfrac12 k_a \|e\|^2, & \|e\| \le \rho,\\
            k_b \|e\| - \tfrac12 k_b \rho, & \|e\| > \rho,
        \end{cases}
        \qquad k_b = \rho k_a \;\text{(eq. 61)}.

    **Differs from the paper.** As printed, eq. (58) has :math:`U_a = k_b\|e\|` outside
    :math:`\rho`; continuity of :math:`U_a` (eq. 60) would then need
    :math:`k_b = \rho k_a / 2`, while eq. (61) states :math:`k_b = \rho k_a`, which is
    continuity of the *gradient* (the velocity field of eq. 62). Subtracting the
    constant :math:`k_b\rho/2` outside :math:`\rho` changes no gradient, keeps eq. (61)
    and (62) exactly, and makes both :math:`U_a` and :math:`\nabla U_a` continuous at
    :math:`\rho`.

    Parameters
    ----------
    e : array_like, shape (..., 2)
        Position error, target minus robot, eq. (59) [m].
    k_a : float
        Paraboloid gain [1/s] (the field is a velocity).
    rho : float
        Threshold distance :math:`\rho > 0` [m].

    Returns
    -------
    ndarray, shape (...)
        :math:`U_a` [m^2/s].
    """
    e, n = _as_error(e)
    k_a = float(k_a)
    rho = _check_positive("rho", rho, "m")
    k_b = rho * k_a
    return np.where(n <= rho, 0.5 * k_a * n**2, k_b * n - 0.5 * k_b * rho)


def attractive_field(e: ArrayLike, k_a: float, rho: float) -> NDArray[np.float64]:
    r"""Attractive velocity field :math:`F_a = -\nabla U_a`, paper eq. (62).

    .. math::

        F_a(e) = \begin{cases}
            k_a e, & \|e\| \le \rho,\\
            k_b \, e / \|e\|, & \|e\| > \rho,
        \end{cases}
        \qquad k_b = \rho k_a.

    The gradient is with respect to the robot position; since :math:`e` = target minus
    robot, :math:`-\nabla_{x} U_a = \nabla_e U_a`. The field points at the target, its
    magnitude is :math:`\min(k_a\|e\|, k_b)`: a "soft landing" capped at :math:`k_b`.

    Parameters
    ----------
    e : array_like, shape (..., 2)
        Position error, eq. (59) [m].
    k_a : float
        Paraboloid gain [1/s].
    rho : float
        Threshold distance [m].

    Returns
    -------
    ndarray, shape (..., 2)
        Velocity :math:`(v_x, v_y)` in the global frame, eq. (63) [m/s].
    """
    e, n = _as_error(e)
    k_a = float(k_a)
    rho = _check_positive("rho", rho, "m")
    k_b = rho * k_a
    inside = (n <= rho)[..., None]
    safe_n = np.where(n > 0.0, n, 1.0)[..., None]
    return np.where(inside, k_a * e, k_b * e / safe_n)


def truncated_cone_potential(
    e: ArrayLike, v_far: float, rho: float, v_near: float = 0.0
) -> NDArray[np.float64]:
    r"""Truncated-cone potential of paper Fig. 7, continuous at :math:`\rho`.

    .. math::

        U(e) = \begin{cases}
            v_{near} \|e\|, & \|e\| \le \rho,\\
            v_{far} (\|e\| - \rho) + v_{near}\rho, & \|e\| > \rho.
        \end{cases}

    With Table 1's :math:`v_{near} = 0` the section inside :math:`\rho` is flat ("the
    truncated section is equal to zero"). Its gradient jumps at :math:`\rho`: that is the
    paper's choice, so that a robot chasing a target keeps a constant speed set point.

    Parameters
    ----------
    e : array_like, shape (..., 2)
        Position error [m].
    v_far, v_near : float
        Speeds outside and inside :math:`\rho` [m/s].
    rho : float
        Threshold distance :math:`\rho_x` [m].

    Returns
    -------
    ndarray, shape (...)
        :math:`U` [m^2/s].
    """
    e, n = _as_error(e)
    rho = _check_positive("rho", rho, "m")
    return np.where(n <= rho, v_near * n, v_far * (n - rho) + v_near * rho)


def truncated_cone_field(
    e: ArrayLike, v_far: float, rho: float, v_near: float = 0.0
) -> NDArray[np.float64]:
    r"""Velocity field of the truncated cone of paper Fig. 7 (gradient of :func:`truncated_cone_potential`).

    .. math::

        F(e) = \begin{cases}
            v_{near}\, e/\|e\|, & 0 < \|e\| \le \rho,\\
            v_{far}\, e/\|e\|, & \|e\| > \rho,
        \end{cases}
        \qquad F(0) = 0.

    So the speed set point of eq. (64), :math:`{}^c v_x = \|F\|`, is :math:`v_{far}` = 12
    m/s outside :math:`\rho_x` = 0.5 m and :math:`v_{near}` = 0 inside (Table 1).

    Parameters
    ----------
    e : array_like, shape (..., 2)
        Position error [m].
    v_far, v_near : float
        Speeds outside and inside :math:`\rho` [m/s].
    rho : float
        Threshold distance :math:`\rho_x` [m].

    Returns
    -------
    ndarray, shape (..., 2)
        Velocity :math:`(v_x, v_y)` in the global frame [m/s].
    """
    e, n = _as_error(e)
    rho = _check_positive("rho", rho, "m")
    speed = np.where(n > rho, float(v_far), np.where(n > 0.0, float(v_near), 0.0))
    safe_n = np.where(n > 0.0, n, 1.0)
    return e * (speed / safe_n)[..., None]


def angular_field(e_theta: ArrayLike, k_a: float, rho: float) -> NDArray[np.float64]:
    r"""Yaw-rate set point from the yaw error: the 1-D paraboloid/cone field.

    The paper applies the shape of eq. (58)-(62) to the angle (Table 1's angular
    threshold and angular gains):

    .. math::

        \dot\theta_{sp} = \begin{cases}
            k_a e_\theta, & |e_\theta| \le \rho_\theta,\\
            k_b \operatorname{sign}(e_\theta), & |e_\theta| > \rho_\theta,
        \end{cases}
        \qquad k_b = \rho_\theta k_a,

    continuous at :math:`\pm\rho_\theta` and saturating at :math:`\pm k_b`. Table 1:
    :math:`\rho_\theta = \pi/50`, :math:`k_a = 50/3` 1/s, so :math:`k_b = \pi/3` rad/s.

    Parameters
    ----------
    e_theta : array_like
        Yaw error [rad]. :class:`Planner` passes :math:`\theta_{des} - \theta` wrapped
        to :math:`(-\pi, \pi]` (the short way round, see :meth:`Planner.step`); the
        function itself applies no wrap.
    k_a : float
        Gain inside the threshold [1/s].
    rho : float
        Angular threshold :math:`\rho_\theta > 0` [rad].

    Returns
    -------
    ndarray
        :math:`\dot\theta_{sp}` [rad/s], same shape as ``e_theta``.
    """
    e_theta = np.asarray(e_theta, dtype=float)
    rho = _check_positive("rho", rho, "rad")
    k_a = float(k_a)
    k_b = abs(rho * k_a)
    return np.clip(k_a * e_theta, -k_b, k_b)


def wind_up(angle: float, previous: float) -> float:
    r"""Wind an ``atan2`` angle up to the continuous branch nearest ``previous``, eq. (66)-(67).

    .. math::

        \theta_{des} = \theta_{atan2} + 2\pi\,\operatorname{round}\!\left(
            \frac{\theta_{prev} - \theta_{atan2}}{2\pi}\right).

    The paper detects the jump of ``atan2`` at :math:`\pm\pi` from the step difference
    :math:`\theta_{des}(t_{n+1}) - \theta_{des}(t_n)` (eq. 66) and adds :math:`2\pi` when
    the desired yaw is turning positively, subtracts it when negatively (eq. 67). Adding
    the multiple of :math:`2\pi` that lands nearest the previous value does exactly that
    whenever the true change per sample is below :math:`\pi`, and also handles several
    crossings, a first sample far from zero, and the case where the raw difference is
    exactly at the cut, without the paper's test for ":math:`\theta_{des} = N\pi`".

    Parameters
    ----------
    angle : float
        New raw angle, e.g. from ``atan2`` [rad].
    previous : float
        Previous continuous (wound-up) angle [rad].

    Returns
    -------
    float
        ``angle + 2 pi k`` with the integer ``k`` that minimises the distance to
        ``previous`` [rad].
    """
    return float(angle + _TWO_PI * round((previous - angle) * _INV_TWO_PI))


# -------------------------------------------------------------------------- targets
@runtime_checkable
class Target(Protocol):
    """Anything with a position as a function of time: ``position(t) -> (2,)`` [m]."""

    def position(self, t: float) -> NDArray[np.float64]:
        """Target position ``(x, y)`` in the global frame at time ``t`` [s] -> [m]."""
        ...


@dataclass(frozen=True)
class StationaryTarget:
    """A target that does not move (paper Section 7.3, e.g. ``StationaryTarget(10, 10)``).

    Parameters
    ----------
    x, y : float
        Position in the global frame [m].
    """

    x: float
    y: float

    def position(self, t: ArrayLike = 0.0) -> NDArray[np.float64]:
        """``(x, y)`` [m] for any ``t`` [s]; shape ``(2,)``, or ``t.shape + (2,)`` for an array."""
        t = np.asarray(t, dtype=float)
        return np.broadcast_to(np.array([self.x, self.y], dtype=float), t.shape + (2,)).copy()


@dataclass(frozen=True)
class CircularTarget:
    r"""A target on a circle at constant angular speed (paper Section 7.4, Fig. 13-14).

    .. math::

        p(t) = c + R\,(\cos\varphi(t), \sin\varphi(t)), \qquad
        \varphi(t) = \varphi_0 + s\,\omega t, \quad s = -1 \text{ if clockwise else } +1.

    The paper gives neither radius nor speed, only that the target is faster than the
    robot's speed set point (12 m/s).

    Parameters
    ----------
    radius : float
        :math:`R \ge 0` [m].
    angular_speed : float
        :math:`\omega \ge 0` [rad/s], a magnitude; the direction is ``clockwise``.
    center : (float, float)
        :math:`c` [m], default the origin.
    phase : float
        :math:`\varphi_0` [rad], angle at ``t = 0`` from global x.
    clockwise : bool
        Direction of motion seen from above (+z); default counter-clockwise.
    """

    radius: float
    angular_speed: float
    center: tuple[float, float] = (0.0, 0.0)
    phase: float = 0.0
    clockwise: bool = False

    def __post_init__(self) -> None:
        if not (math.isfinite(self.radius) and self.radius >= 0.0):
            raise ValueError(f"radius = {self.radius!r} m must be >= 0 and finite")
        if not (math.isfinite(self.angular_speed) and self.angular_speed >= 0.0):
            raise ValueError(
                f"angular_speed = {self.angular_speed!r} rad/s must be >= 0; "
                "use clockwise=True for clockwise motion"
            )
        object.__setattr__(self, "center", (float(self.center[0]), float(self.center[1])))

    @property
    def speed(self) -> float:
        """Speed along the circle, :math:`R\\omega` [m/s]."""
        return self.radius * self.angular_speed

    def angle(self, t: ArrayLike) -> NDArray[np.float64]:
        """:math:`\\varphi(t)` [rad], continuous in ``t`` [s]."""
        s = -1.0 if self.clockwise else 1.0
        return self.phase + s * self.angular_speed * np.asarray(t, dtype=float)

    def position(self, t: ArrayLike) -> NDArray[np.float64]:
        """:math:`p(t)` [m]; shape ``(2,)``, or ``t.shape + (2,)`` for an array ``t`` [s]."""
        phi = self.angle(t)
        return np.stack(
            [self.center[0] + self.radius * np.cos(phi), self.center[1] + self.radius * np.sin(phi)],
            axis=-1,
        )

    def velocity(self, t: ArrayLike) -> NDArray[np.float64]:
        """:math:`\\dot p(t)` [m/s], same shape as :meth:`position`."""
        s = -1.0 if self.clockwise else 1.0
        phi = self.angle(t)
        w = s * self.angular_speed * self.radius
        return np.stack([-w * np.sin(phi), w * np.cos(phi)], axis=-1)


# ------------------------------------------------------------------------- settings
@dataclass(frozen=True)
class PlannerSettings:
    r"""Planner gains (paper Table 1) and optional physical limits (all off by default).

    Parameters
    ----------
    rho_x : float
        Distance threshold :math:`\rho_x` [m]. Table 1: 0.5.
    v_near, v_far : float
        Speed set point inside / outside :math:`\rho_x` [m/s]. Table 1:
        :math:`(\dot x_{near}, \dot x_{far})` = (0, 12).
    speed_field : {"truncated_cone", "soft_landing"}
        ``"truncated_cone"`` (default, the paper's final choice, Fig. 7):
        :func:`truncated_cone_field`, speed :math:`v_{far}` outside :math:`\rho_x`,
        :math:`v_{near}` inside. ``"soft_landing"``: the paraboloid+cone field of eq.
        (62), :func:`attractive_field` with :math:`k_b = v_{far}` and
        :math:`k_a = v_{far}/\rho_x`, speed :math:`\min(k_a\|e\|, v_{far})`
        (``v_near`` unused).
    rho_theta : float
        Angular threshold :math:`\rho_\theta` [rad]. Table 1: :math:`\pi/50`.
    k_a_theta, k_b_theta : float
        Angular set-point gains [1/s], [rad/s]. Table 1: :math:`(50/3, \pi/3)`. They must
        satisfy :math:`k_b = \rho_\theta k_a` (eq. 61 applied to the angle; Table 1 does:
        :math:`\pi/50 \cdot 50/3 = \pi/3`).
    a_brake_max : float or None
        Braking limit [m/s^2]. When set, :math:`v_{sp} \le \sqrt{2 a_{brake} \|e\|}`, the
        highest speed from which a constant deceleration :math:`a_{brake}` stops at the
        target. Off (``None``) in the paper.
    heading_slowdown : float, bool or None
        Width :math:`w \in (0, \pi]` [rad] of a speed reduction with heading error. When
        set, :math:`v_{sp} \leftarrow v_{sp} \max\left(0, \cos\frac{\pi\,
        \bar e_\theta}{2 w}\right)` for :math:`|\bar e_\theta| < w`, and 0 beyond, where
        :math:`\bar e_\theta` is the yaw error wrapped to :math:`(-\pi, \pi]` (the
        physical misalignment). ``True`` means :math:`w = \pi/2`, i.e.
        :math:`v_{sp} \leftarrow v_{sp}\max(0, \cos e_\theta)`. Off in the paper.
    a_lat_max : float or None
        Lateral-acceleration limit [m/s^2]. When set,
        :math:`|\dot\theta_{sp}| \le a_{lat} / \max(|v|, v_\epsilon)` with the measured
        forward speed :math:`v` and :math:`v_\epsilon` = ``lateral_speed_floor``, so
        :math:`|v\,\dot\theta_{sp}| \le a_{lat}`. Off in the paper.
    lateral_speed_floor : float
        :math:`v_\epsilon > 0` [m/s] of the lateral limit, only to avoid division by zero.

    Raises
    ------
    twddr_gen.core.schema.SettingError
        (a ``ValueError``) Non-positive thresholds, negative speeds,
        :math:`k_b \ne \rho_\theta k_a`, non-positive limits, or unknown ``speed_field``.
    """

    rho_x: float = setting(0.5, "m", "distance threshold rho_x of the speed field", gt=0)
    v_near: float = setting(0.0, "m/s", "speed set point inside rho_x", ge=0)
    v_far: float = setting(12.0, "m/s", "speed set point outside rho_x", ge=0)
    speed_field: Literal["truncated_cone", "soft_landing"] = setting(
        "truncated_cone", doc="speed field: Fig. 7's truncated cone or eq. (62)",
        choices=("truncated_cone", "soft_landing"))
    rho_theta: float = setting(math.pi / 50.0, "rad", "angular threshold rho_theta", gt=0)
    k_a_theta: float = setting(50.0 / 3.0, "1/s", "angular set-point gain k_a", gt=0)
    k_b_theta: float = setting(math.pi / 3.0, "rad/s", "angular set-point ceiling k_b = rho_theta k_a", gt=0)
    a_brake_max: float | None = setting(None, "m/s^2", "braking limit: v_sp <= sqrt(2 a |e|)", gt=0)
    heading_slowdown: float | bool | None = setting(
        None, "rad", "width of the speed reduction with heading error (true: pi/2)", gt=0,
        le=math.pi, or_bool=True)
    a_lat_max: float | None = setting(None, "m/s^2", "lateral-acceleration limit on the yaw-rate set point", gt=0)
    lateral_speed_floor: float = setting(1e-3, "m/s", "speed floor of the lateral limit (no division by 0)", gt=0)

    def __post_init__(self) -> None:
        check(self)
        if not math.isclose(self.k_b_theta, self.rho_theta * self.k_a_theta, rel_tol=1e-9):
            raise SettingError(
                "k_b_theta", f"= {self.k_b_theta:g} rad/s breaks continuity k_b = rho_theta k_a "
                f"= {self.rho_theta * self.k_a_theta:g}; set k_b_theta = rho_theta * k_a_theta")
        if self.heading_slowdown is True:
            object.__setattr__(self, "heading_slowdown", math.pi / 2.0)
        elif self.heading_slowdown is False:
            object.__setattr__(self, "heading_slowdown", None)


class PlannerOutput(NamedTuple):
    """Set points of one planner step."""

    v_sp: float  #: forward-speed set point [m/s]
    theta_dot_sp: float  #: yaw-rate set point [rad/s]
    theta_des: float  #: desired yaw, continuous (wound up) [rad]


# -------------------------------------------------------------------------- planner
class Planner:
    r"""APF planner of paper Section 5: pose and target to speed and yaw-rate set points.

    One :meth:`update` per control sample:

    1. :math:`e = p_{target}(t) - (x, y)` (eq. 59).
    2. :math:`F` from ``settings.speed_field`` (Fig. 7 truncated cone by default, or eq.
       62); :math:`v_{sp} = \|F\|` (eq. 64).
    3. :math:`\theta_{des}` = :func:`wind_up` (atan2(F_y, F_x), previous
       :math:`\theta_{des}`) (eq. 65-67). Where :math:`F = 0` (inside the truncated
       section, or at the target) eq. (65) has no direction; the previous
       :math:`\theta_{des}` is held rather than taking ``atan2(0, 0) = 0``, so the
       robot does not turn when it stops.
    4. :math:`e_\theta` = :math:`\theta_{des} - \theta` wrapped to :math:`(-\pi, \pi]`
       (both angles are continuous; the robot's :math:`\theta` is the integrated yaw),
       and :math:`\dot\theta_{sp}` = :func:`angular_field` (:math:`e_\theta`). The same
       :math:`e_\theta` feeds the heading slowdown. The robot turns the short way
       towards :math:`\theta_{des}`, while :math:`\theta_{des}` itself stays the
       continuous, wound-up set point of eq. (65)-(67), which never jumps by
       :math:`2\pi` at :math:`\pm\pi` (see :meth:`step` for why).
    5. Optional limits, in this order: heading slowdown, braking (:math:`\min`), lateral
       acceleration on :math:`\dot\theta_{sp}` (see :class:`PlannerSettings`).

    Parameters
    ----------
    settings : PlannerSettings, optional
        Default: Table 1, no limits.
    """

    def __init__(self, settings: PlannerSettings | None = None) -> None:
        s = PlannerSettings() if settings is None else settings
        self.settings: PlannerSettings = s
        self.theta_des: float = 0.0
        # Constants of step(), on plain floats (the simulation calls it every sample).
        self._soft = s.speed_field == "soft_landing"
        self._rho = float(s.rho_x)
        self._v_far = float(s.v_far)
        self._v_near = float(s.v_near)
        self._k_a = float(s.v_far / s.rho_x)  # the soft-landing field's k_a (k_b = rho k_a)
        self._k_b = self._rho * self._k_a
        self._k_a_theta = float(s.k_a_theta)
        self._k_b_theta = abs(float(s.rho_theta) * self._k_a_theta)
        self._heading = None if s.heading_slowdown is None else float(s.heading_slowdown)
        self._heading_scale = 0.0 if self._heading is None else 0.5 * math.pi / self._heading
        self._a_brake = None if s.a_brake_max is None else float(s.a_brake_max)
        self._a_lat = None if s.a_lat_max is None else float(s.a_lat_max)
        self._v_floor = float(s.lateral_speed_floor)
        #: The latched fault (:mod:`twddr_gen.controllers.faults`): set points 0 until :meth:`reset`.
        self.fault: FaultRecord = FaultRecord()
        self.reset()

    def reset(self, theta0: float = 0.0) -> None:
        """Start a run: the wind-up begins at the robot's initial yaw ``theta0`` [rad]; the fault cleared
        (latched at sample 0, ``theta_des`` 0, where ``theta0`` is not finite)."""
        bad = finite_flags(((theta0, FAULT_POSE),))
        self.theta_des = 0.0 if bad else float(theta0)
        self.fault.clear()
        self.fault.latch(bad, 0)

    def field(self, e: ArrayLike) -> NDArray[np.float64]:
        """The velocity field of ``settings.speed_field`` at position error ``e`` [m] -> [m/s]."""
        s = self.settings
        if s.speed_field == "soft_landing":
            return attractive_field(e, s.v_far / s.rho_x, s.rho_x)
        return truncated_cone_field(e, s.v_far, s.rho_x, s.v_near)

    def update(
        self,
        t: float,
        x: float,
        y: float,
        theta: float,
        v: float,
        target_xy: ArrayLike | Target,
    ) -> PlannerOutput:
        r"""One planner step.

        Parameters
        ----------
        t : float
            Time [s]; used to evaluate ``target_xy`` when it is a :class:`Target`.
        x, y : float
            Axle midpoint in the global frame [m].
        theta : float
            Robot yaw, continuous (not wrapped) [rad].
        v : float
            Measured forward speed [m/s] (used only by the lateral limit).
        target_xy : array_like of shape (2,), or Target
            Target position [m], or a :class:`Target` whose ``position(t)`` is used.

        Returns
        -------
        PlannerOutput
            ``(v_sp [m/s], theta_dot_sp [rad/s], theta_des [rad])``.
        """
        if isinstance(target_xy, Target):
            target = np.asarray(target_xy.position(t), dtype=float)
        else:
            target = np.asarray(target_xy, dtype=float)
        v_sp, theta_dot_sp = self.step(float(target[0]), float(target[1]), float(x), float(y),
                                       float(theta), float(v))
        return PlannerOutput(v_sp, theta_dot_sp, self.theta_des)

    def step(self, tx: float, ty: float, x: float, y: float, theta: float, v: float) -> tuple[float, float]:
        r"""One planner step on plain floats: target ``(tx, ty)`` [m], pose, speed [m/s] ->
        ``(v_sp [m/s], theta_dot_sp [rad/s])``; :attr:`theta_des` is updated.

        The computation of :meth:`update` (the steps of the class docstring), without
        arrays, so that the simulation loop can call it every sample;
        ``tests/test_sim_engine.py`` checks it against the array functions
        :func:`truncated_cone_field`, :func:`attractive_field` and :func:`angular_field`.

        Notes
        -----
        **Yaw error: the short way.** Both the angular field and the heading slowdown
        use one yaw error,

        .. math::

            e_\theta = \theta_{des} - \theta - 2\pi\,\operatorname{round}\!\left(
                \frac{\theta_{des} - \theta}{2\pi}
            \right) \in [-\pi, \pi],

        the misalignment between the heading and the direction of the field. The two
        angles themselves stay continuous: :math:`\theta` is the integrated yaw, and
        :math:`\theta_{des}` is wound up by eq. (65)-(67) (:func:`wind_up`), so the logged
        set point never jumps at :math:`\pm\pi`. What a user expects from a pursuit is
        that the robot turns towards the target by the smaller angle: when the target
        has circled the robot once more than the robot has turned,
        :math:`\theta_{des} - \theta = 2\pi + 0.01`, the heading is 0.01 rad off, so the
        robot should drive on at nearly full speed with a small correction, not stop
        and turn a whole circle back. Feeding the unwrapped difference to the angular
        field (as a literal reading of the paper's wind-up would) asks for that extra
        turn, and feeding it to one limit but not the other made the slowdown say "full
        speed" while the yaw-rate set point said "spin". Exactly at
        :math:`|e_\theta| = \pi` the direction of the turn is a tie; ``math.remainder``
        breaks it (to :math:`+\pi` or :math:`-\pi`), and once the robot turns either way the
        error moves away from the tie, so the choice does not chatter.
        """
        t = tx + ty + x + y + theta + v
        bad = 0
        if t - t != 0.0:  # one test for the usual sample; which input, only when one is not finite
            bad = finite_flags(((tx, FAULT_SETPOINT), (ty, FAULT_SETPOINT), (x, FAULT_POSE), (y, FAULT_POSE),
                                (theta, FAULT_POSE), (v, FAULT_V)))
        if self.fault.count(bad):
            return 0.0, 0.0  # stop, do not turn; theta_des held
        theta_des = self.theta_des
        ex = tx - x
        ey = ty - y
        # sqrt of the sum of squares, not math.hypot: Python's hypot is its own algorithm and
        # differs from C's in the last bit now and then, and the C loop must give the same bits
        n = math.sqrt(ex * ex + ey * ey)
        # eq. (64), the field's magnitude, in closed form: both fields point along the error, with
        # |F| = k_a n inside rho and k_b outside for eq. (62), v_near and v_far for the cone of
        # Fig. 7 (0 where the error vanishes); no vector to build, no second square root
        if self._soft:
            v_sp = self._k_a * n if n <= self._rho else self._k_b
        else:
            v_sp = self._v_far if n > self._rho else (self._v_near if n > 0.0 else 0.0)
        if v_sp > 0.0:  # eq. (65)-(67); where the field vanishes the heading is held
            # both fields are the error vector times a factor >= 0 (> 0 here): atan2 of the
            # error is the field's direction, and needs neither the square root nor the division
            theta_des = wind_up(math.atan2(ey, ex), theta_des)
        e_theta = math.remainder(theta_des - theta, _TWO_PI)  # the short way (Notes)
        w = self._k_a_theta * e_theta
        kb = self._k_b_theta
        w_sp = kb if w > kb else (-kb if w < -kb else w)
        if self._heading is not None:
            wid = self._heading
            a = abs(e_theta)
            v_sp *= math.cos(a * self._heading_scale) if a < wid else 0.0  # cos(pi/2 a / wid)
        if self._a_brake is not None:
            v_sp = min(v_sp, math.sqrt(2.0 * self._a_brake * n))
        if self._a_lat is not None:
            cap = self._a_lat / max(abs(v), self._v_floor)
            w_sp = min(max(w_sp, -cap), cap)
        t = v_sp + w_sp + theta_des
        if t - t != 0.0 and not (math.isfinite(v_sp) and math.isfinite(w_sp) and math.isfinite(theta_des)):
            self.fault.latch(FAULT_STATE, self.fault.this())
            return 0.0, 0.0
        self.theta_des = theta_des
        return v_sp, w_sp

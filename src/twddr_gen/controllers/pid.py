r"""Discrete PID controller of paper eq. (68), with derivative filter, saturation and anti-windup.

The paper writes the textbook continuous PID (eq. 68),

.. math::

    u(t) = K_P e(t) + K_I \int_0^t e(\tau)\,d\tau + K_D \frac{de(t)}{dt},
    \qquad e = r - y,

and gives the gains of its three loops in Table 1, but no sample time, no derivative
filter, no output limit and no anti-windup. A controller that runs at a sample rate
needs all four. This module fixes them, says how, and keeps the paper's form as the
special case ``derivative_filter_s = 0``, ``output_limits = None``, continuous time.

Controller form
---------------
.. math::

    u = \operatorname{sat}(v), \qquad
    v = K_P (b r - y) + I + D, \qquad
    \dot I = K_I e + \frac{1}{T_t}(u - v), \qquad
    T_f \dot D + D = -K_D \dot y .

* The derivative acts on the **measurement** ``y``, not on the error: for a constant set
  point the two are equal (:math:`\dot e = -\dot y`), but a set-point step gives no
  derivative kick. The loop transfer function (stability margins) is that of eq. (68)
  with the filter, :func:`twddr_gen.linear.pid.pid_transfer_function`; only the set-point path differs
  (:func:`twddr_gen.linear.pid.pid_2dof_transfer_functions`).
* :math:`b` (``setpoint_weight``, default 1: eq. 68) weighs the set point in the
  proportional term only (Astrom and Hagglund's set-point weighting, a two-degree-of-freedom
  PID). The loop transfer function, and so every stability margin, does not depend on
  :math:`b`; the set-point path :math:`C_r = b K_P + K_I/s` does. :math:`b < 1` softens a
  set-point step without slowing the rejection of disturbances. In the cascade the
  pitch set point is the velocity loop's output: with :math:`b = 1` the velocity loop
  sees a high-frequency path of gain :math:`K_{P,v} K_{P,\alpha}` through the pitch PID,
  which is what limits it on a plant of uncertain friction (``python -m twddr_gen.tune
  --robust``).
* :math:`T_f` (``derivative_filter_s``) is a first-order low-pass on the derivative so
  that the high-frequency gain is :math:`K_D/T_f` instead of infinite.
* The :math:`(u - v)/T_t` term is back-calculation anti-windup, active only while the
  output saturates (:math:`u \ne v`).

Discretization (sample time :math:`T_s`, sample index :math:`k`)
----------------------------------------------------------------
.. math::

    D_k &= \frac{T_f D_{k-1} - K_D (y_k - y_{k-1})}{T_f + T_s}
        &&\text{(backward Euler: stable for every } T_f \ge 0\text{)}\\
    v_k &= K_P (b r_k - y_k) + I_k + D_k, \qquad u_k = \operatorname{sat}(v_k) \\
    I_{k+1} &= I_k + K_I T_s e_k + \frac{T_s}{T_t}(u_k - v_k)
        &&\text{(forward Euler)}

Backward Euler is used for the derivative because Tustin puts the filter's pole at
:math:`z = (2T_f - T_s)/(2T_f + T_s)`, which rings (negative pole) for :math:`T_f < T_s/2`
and sits on the unit circle for :math:`T_f = 0`; backward Euler's pole
:math:`T_f/(T_f+T_s)` lies in :math:`[0, 1)` for every :math:`T_f \ge 0`. Forward Euler for
the integrator makes :math:`I_k` depend on past errors only, so the output needs no
algebraic loop and the anti-windup term can use the saturated output of the same sample
(Astrom and Hagglund's computer implementation). Both are first-order accurate: the
closed loop approaches the continuous one as :math:`O(T_s)`.

Anti-windup modes (``anti_windup``)
-----------------------------------
``"back-calculation"`` (default)
    As above, with tracking time constant :math:`T_t` = ``tracking_time_s``. Default
    rule (Astrom and Hagglund, "T_t between T_d and T_i, e.g. their geometric mean"):
    :math:`T_t = \sqrt{T_i T_d} = \sqrt{K_D / K_I}` when :math:`K_D \ne 0`,
    :math:`T_t = T_i = K_P / K_I` for a PI, and :math:`T_t = T_s` for a pure I
    controller; in every case :math:`T_t \ge T_s` (the discrete tracking loop
    :math:`1 - T_s/T_t` stays in :math:`[0, 1)`). Table 1 gives
    :math:`T_t` = 0.126 s (pitch), 0.316 s (velocity), 1 s (yaw rate).
``"clamping"``
    Conditional integration: the integrator is frozen on a sample where the output
    saturates *and* the error would drive it further into saturation
    (:math:`\operatorname{sign}(K_I e) = \operatorname{sign}(v - u)`).
``"none"``
    Integrate always (the textbook wind-up; kept so that a test can show it).

Without ``output_limits`` the three modes are identical.

References
----------
J. Moritz, M. Musa, U. Wejinya, "Design and Modeling of a Two-wheeled Differential
Drive Robot", Section 6, eq. (68), Table 1.

K. J. Astrom, T. Hagglund, *Advanced PID Control*, ISA, 2006, Sections 3.3-3.5
(derivative on measurement, filtering, back-calculation, discretization).
"""

from __future__ import annotations

import math
from dataclasses import MISSING, dataclass
from typing import Literal, NamedTuple

from ..core.schema import check, setting

__all__ = [
    "DEFAULT_DERIVATIVE_FILTER_S",
    "DEFAULT_SAMPLE_TIME_S",
    "ANTI_WINDUP_MODES",
    "PIDGains",
    "PIDTerms",
    "PID",
    "default_tracking_time",
]

#: Time constant T_f of the derivative filter for Table 1 gains [s]. The paper gives
#: none. 5 ms puts the filter corner at 200 rad/s (32 Hz), above the bandwidth of the
#: balance loop and five samples at the default 1 kHz rate, and keeps the pitch loop's
#: high-frequency gain K_D/T_f = 31.7/0.005 = 6340 N m/rad finite.
DEFAULT_DERIVATIVE_FILTER_S: float = 0.005

#: Controller sample time [s]. The paper gives none; 1 kHz is a common rate for a
#: balancing robot's inner loop.
DEFAULT_SAMPLE_TIME_S: float = 1e-3

#: Accepted values of ``PID(anti_windup=...)``.
ANTI_WINDUP_MODES: tuple[str, ...] = ("back-calculation", "clamping", "none")

AntiWindup = Literal["back-calculation", "clamping", "none"]


def _check_finite(name: str, value: float) -> float:  # for the PID's own arguments
    try:
        value = float(value)
    except (TypeError, ValueError):
        raise ValueError(f"{name} = {value!r} is not a number; pass a finite float") from None
    if not math.isfinite(value):
        raise ValueError(f"{name} = {value!r} is not finite; pass a finite float")
    return value


@dataclass(frozen=True)
class PIDGains:
    r"""Gains of one PID loop, paper eq. (68), plus the derivative filter.

    Parameters
    ----------
    kp : float
        Proportional gain :math:`K_P` [output unit / measurement unit].
    ki : float
        Integral gain :math:`K_I` [output unit / (measurement unit s)].
    kd : float
        Derivative gain :math:`K_D` [output unit s / measurement unit].
    derivative_filter_s : float
        Time constant :math:`T_f \ge 0` of the first-order derivative filter [s]; 0 means
        an unfiltered derivative. The paper gives none; the default is
        :data:`DEFAULT_DERIVATIVE_FILTER_S`.
    setpoint_weight : float
        Weight :math:`b \in [0, 1]` of the set point in the proportional term,
        :math:`K_P (b r - y)`; 1 (default) is eq. (68). A gain file may leave it out.

    Notes
    -----
    Gains are the positive numbers of Table 1; the sign that makes each loop's feedback
    negative is the cascade's (:data:`twddr_gen.controllers.cascade.PITCH_SIGN` etc.).

    Raises
    ------
    twddr_gen.core.schema.SettingError
        A value that is not a finite number >= 0 (a ``ValueError``).
    """

    kp: float = setting(MISSING, doc="proportional gain K_P", ge=0)
    ki: float = setting(MISSING, doc="integral gain K_I", ge=0)
    kd: float = setting(MISSING, doc="derivative gain K_D", ge=0)
    derivative_filter_s: float = setting(DEFAULT_DERIVATIVE_FILTER_S, "s",
                                         "time constant T_f of the derivative filter Kd s/(T_f s + 1)", ge=0)
    setpoint_weight: float = setting(1.0, "", "set-point weight b of the proportional term, K_P (b r - y) "
                                     "(1: eq. 68)", ge=0, le=1, may_omit=True)

    def __post_init__(self) -> None:
        check(self)

    @property
    def integral_time(self) -> float:
        """:math:`T_i = K_P / K_I` [s]; ``inf`` without integral action."""
        return math.inf if self.ki == 0.0 else self.kp / self.ki

    @property
    def derivative_time(self) -> float:
        """:math:`T_d = K_D / K_P` [s]; ``inf`` if :math:`K_P = 0` and :math:`K_D \\ne 0`."""
        if self.kd == 0.0:
            return 0.0
        return math.inf if self.kp == 0.0 else self.kd / self.kp


def default_tracking_time(gains: PIDGains, sample_time: float = DEFAULT_SAMPLE_TIME_S) -> float:
    r"""Default back-calculation tracking time constant :math:`T_t` [s].

    .. math::

        T_t = \max\left(T_s,\;
        \begin{cases}
            \sqrt{T_i T_d} = \sqrt{|K_D / K_I|}, & K_D \ne 0,\ K_I \ne 0,\\
            T_i = |K_P / K_I|, & K_D = 0,\ K_P \ne 0,\ K_I \ne 0,\\
            T_s, & \text{otherwise (pure I, or no integrator)}.
        \end{cases}\right)

    Note :math:`\sqrt{T_i T_d} = \sqrt{K_D/K_I}` does not involve :math:`K_P`.

    Parameters
    ----------
    gains : PIDGains
    sample_time : float
        :math:`T_s` [s], the lower bound.

    Returns
    -------
    float
        :math:`T_t` [s].
    """
    if gains.ki != 0.0 and gains.kd != 0.0:
        tt = math.sqrt(abs(gains.kd / gains.ki))
    elif gains.ki != 0.0 and gains.kp != 0.0:
        tt = abs(gains.kp / gains.ki)
    else:
        tt = sample_time
    return max(tt, sample_time)


class PIDTerms(NamedTuple):
    """The parts of the last output, for logging and tests (all in output units)."""

    p: float  #: proportional term K_P (b r_k - y_k)
    i: float  #: integrator state I_k used in this sample
    d: float  #: filtered derivative term D_k (on the measurement)
    unsaturated: float  #: v_k = p + i + d
    output: float  #: u_k = sat(v_k)


class PID:
    r"""Discrete PID of paper eq. (68): derivative on measurement, filter, saturation, anti-windup.

    See the module docstring for the equations and the discretization. Call
    :meth:`update` once per sample, every ``sample_time`` seconds.

    Parameters
    ----------
    gains : PIDGains
        :math:`K_P, K_I, K_D, T_f`.
    sample_time : float
        :math:`T_s > 0` [s]. The paper gives none; default
        :data:`DEFAULT_SAMPLE_TIME_S` = 1 ms.
    output_limits : (float, float) or None
        ``(lo, hi)`` saturation of the output, ``lo < hi`` (either may be infinite).
        ``None`` (default, as in the paper): no saturation.
    anti_windup : {"back-calculation", "clamping", "none"}
        How the integrator behaves while the output saturates; default
        back-calculation.
    tracking_time_s : float or None
        Back-calculation tracking time constant :math:`T_t \ge T_s` [s]. ``None``:
        :func:`default_tracking_time`.

    Raises
    ------
    ValueError
        One line naming the argument and the fix: non-positive or non-finite
        ``sample_time``, ``lo >= hi`` or NaN limits, unknown ``anti_windup``,
        ``tracking_time_s`` below ``sample_time``.

    Examples
    --------
    >>> pid = PID(PIDGains(2.0, 1.0, 0.1), sample_time=0.01, output_limits=(-5, 5))
    >>> pid.reset(measurement=0.0)
    >>> u = pid.update(setpoint=1.0, measurement=0.0)   # 2.0: P only, no kick
    """

    def __init__(
        self,
        gains: PIDGains,
        sample_time: float = DEFAULT_SAMPLE_TIME_S,
        output_limits: tuple[float, float] | None = None,
        anti_windup: AntiWindup = "back-calculation",
        tracking_time_s: float | None = None,
    ) -> None:
        if not isinstance(gains, PIDGains):
            raise ValueError(f"gains = {gains!r} is not a PIDGains; pass PIDGains(kp, ki, kd)")
        self.gains: PIDGains = gains

        try:
            ts = float(sample_time)
        except (TypeError, ValueError):
            ts = math.nan
        if not (math.isfinite(ts) and ts > 0.0):
            raise ValueError(
                f"sample_time = {sample_time!r} s is not a positive finite number; pass e.g. 1e-3"
            )
        self.sample_time: float = ts

        if output_limits is None:
            self.output_limits: tuple[float, float] | None = None
        else:
            try:
                lo, hi = (float(v) for v in output_limits)
            except (TypeError, ValueError):
                raise ValueError(
                    f"output_limits = {output_limits!r} is not a pair; pass (lo, hi) or None"
                ) from None
            if math.isnan(lo) or math.isnan(hi) or not lo < hi:
                raise ValueError(
                    f"output_limits = ({lo!r}, {hi!r}) needs lo < hi; pass (lo, hi) with lo < hi or None"
                )
            self.output_limits = (lo, hi)

        if anti_windup not in ANTI_WINDUP_MODES:
            raise ValueError(
                f"anti_windup = {anti_windup!r} is unknown; pass one of {', '.join(ANTI_WINDUP_MODES)}"
            )
        self.anti_windup: str = anti_windup

        if tracking_time_s is None:
            tt = default_tracking_time(gains, ts)
        else:
            tt = _check_finite("tracking_time_s", tracking_time_s)
            if tt < ts:
                raise ValueError(
                    f"tracking_time_s = {tt!r} s is below sample_time = {ts!r} s; "
                    "pass tracking_time_s >= sample_time or None"
                )
        self.tracking_time_s: float = tt

        # Derivative update coefficients (backward Euler of T_f D' + D = -K_D y').
        tf_ = gains.derivative_filter_s
        self._d_keep = tf_ / (tf_ + ts)
        self._d_gain = gains.kd / (tf_ + ts)

        # Per-sample constants of update() (kept out of the hot path).
        self._kp = gains.kp
        self._one_minus_b = 1.0 - gains.setpoint_weight  # 0 for eq. (68): K_P e exactly
        self._ki_ts = gains.ki * ts
        self._ts_over_tt = ts / self.tracking_time_s
        self._mode = {"back-calculation": 1, "clamping": 2}.get(self.anti_windup, 0)

        self._integral = 0.0
        self._derivative = 0.0
        self._y_prev: float | None = None
        self._raw: tuple[float, float, float, float, float] = (0.0, 0.0, 0.0, 0.0, 0.0)
        #: True when the last :meth:`update` refused its sample (an input or a result not finite):
        #: nothing stored, the output 0 (the cascade latches the fault).
        self.refused: bool = False
        self.reset()

    # ------------------------------------------------------------------ state
    @property
    def integral(self) -> float:
        """Integrator state :math:`I` that the next :meth:`update` uses [output unit]."""
        return self._integral

    @property
    def derivative(self) -> float:
        """Filtered derivative term :math:`D` of the last sample [output unit]."""
        return self._derivative

    @property
    def last_terms(self) -> PIDTerms:
        """P, I, D, unsaturated and saturated output of the last :meth:`update`."""
        return PIDTerms(*self._raw)

    def reset(
        self,
        measurement: float | None = None,
        output: float = 0.0,
        setpoint: float | None = None,
    ) -> None:
        """Clear the state, optionally for a bumpless start.

        Parameters
        ----------
        measurement : float or None
            The measurement :math:`y_{-1}` the derivative differences against. ``None``
            (default): take the first :meth:`update`'s measurement, so the first sample
            gives no derivative kick either.
        output : float
            The output the next :meth:`update` should give if called with ``setpoint``
            and ``measurement`` (bumpless transfer): the integrator is set to
            ``output - K_P (b setpoint - measurement)``. Default 0.
        setpoint : float or None
            Set point for the bumpless computation; ``None``: the integrator is set to
            ``output`` (for ``b = 1`` the same as a set point equal to ``measurement``).
        """
        self._derivative = 0.0
        self.refused = False
        if measurement is not None and not math.isfinite(float(measurement)):
            measurement = setpoint = None  # not finite: difference against the first update's own
        self._y_prev = None if measurement is None else float(measurement)
        if measurement is None or setpoint is None:
            p = 0.0  # the integrator is set to ``output`` (cleared by default)
        else:
            p = self.gains.kp * (self.gains.setpoint_weight * float(setpoint) - float(measurement))
        self._integral = float(output) - p
        self._raw = (0.0, self._integral, 0.0, float(output), float(output))

    # ----------------------------------------------------------------- update
    def update(self, setpoint: float, measurement: float) -> float:
        r"""Advance one sample: read :math:`r_k, y_k`, return :math:`u_k`.

        Parameters
        ----------
        setpoint : float
            :math:`r_k`, in the measurement's unit.
        measurement : float
            :math:`y_k`.

        Returns
        -------
        float
            :math:`u_k = \operatorname{sat}(K_P e_k + I_k + D_k)`.

        Notes
        -----
        The constants are precomputed and the :class:`PIDTerms` record is built only
        when :attr:`last_terms` is read, so that a closed loop in Python stays fast
        (``make bench`` measures it).
        """
        r = float(setpoint)
        y = float(measurement)
        self.refused = True
        t = r + y
        if t - t != 0.0 and not (math.isfinite(r) and math.isfinite(y)):
            return 0.0  # nothing stored
        yp = self._y_prev
        if yp is None:
            yp = y
        e = r - y
        p = self._kp * (e - self._one_minus_b * r)
        d = self._d_keep * self._derivative - self._d_gain * (y - yp)
        i = self._integral
        v = p + i + d
        lims = self.output_limits
        u = v if lims is None else min(max(v, lims[0]), lims[1])
        di = self._ki_ts * e
        mode = self._mode
        if mode == 1:
            di += self._ts_over_tt * (u - v)
        elif mode == 2:
            if u != v and di * (v - u) > 0.0:
                di = 0.0
        ni = i + di
        t = v + d + ni
        if t - t != 0.0 and not (math.isfinite(v) and math.isfinite(d) and math.isfinite(ni)):
            return 0.0  # a result not finite: nothing stored
        self.refused = False
        self._integral = ni
        self._derivative = d
        self._y_prev = y
        self._raw = (p, i, d, v, u)
        return u

    def hold_integral(self, direction: float | None = None) -> bool:
        r"""Discard the integrator change of the last :meth:`update` if it pushes into saturation.

        Conditional integration for a loop whose output no actuator limits directly but
        which cannot be followed while something downstream saturates (the cascade's
        velocity loop while the wheels saturate). Called right after :meth:`update`
        (and :meth:`track`, if used), it puts the integrator back to the value that
        sample started from, so that sample adds nothing to :math:`\int e\,dt`, when

        .. math::

            (I_{k+1} - I_k)\,\sigma > 0,

        with :math:`\sigma` = ``direction``: the sign of an integrator change that
        would drive the downstream saturation further (the caller knows the sign of
        the path from this integrator to the saturated signal). A change of the other
        sign leads out of the saturation and is kept.

        Parameters
        ----------
        direction : float or None
            :math:`\sigma`; only its sign matters, and 0 holds nothing. ``None``
            (default): hold whatever the sign (unconditional).

        Returns
        -------
        bool
            True if the change was discarded.
        """
        i = self._raw[1]
        if direction is None or (self._integral - i) * direction > 0.0:
            self._integral = i
            return True
        return False

    def track(self, applied: float) -> None:
        r"""Tell the PID that ``applied``, not its own output, acted in the last sample.

        For an actuator limit that acts downstream of the PID (in the cascade the
        torque limit acts on each wheel, a mix of two PIDs' outputs): corrects the last
        integrator update as :meth:`update` would have with that output.
        Back-calculation adds :math:`\frac{T_s}{T_t}(u^{applied}_k - u_k)`; clamping
        undoes the sample's :math:`K_I T_s e_k` when it drives further into the
        saturation; ``"none"`` only records the value.
        """
        p, i, d, v, u = self._raw
        applied = float(applied)
        if applied == u or not math.isfinite(applied):
            return
        if self._mode == 1:
            self._integral += self._ts_over_tt * (applied - u)
        elif self._mode == 2:
            di = self._integral - i
            if di * (v - applied) > 0.0:
                self._integral = i
        self._raw = (p, i, d, v, applied)

    def __repr__(self) -> str:
        return (
            f"PID({self.gains!r}, sample_time={self.sample_time!r}, "
            f"output_limits={self.output_limits!r}, anti_windup={self.anti_windup!r}, "
            f"tracking_time_s={self.tracking_time_s!r})"
        )

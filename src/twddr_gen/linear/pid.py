r"""The linear model of the runtime PID of paper eq. (68), continuous and sampled.

The runtime controller is :class:`twddr_gen.controllers.pid.PID`. This module is the
one place that states its linear model; every loop, closed loop and sampled-data check
of :mod:`twddr_gen.linear` is built from the functions below.

Continuous model (inputs set point :math:`r` and measurement :math:`y`, output
:math:`c`, loop sign :math:`\sigma`)
--------------------------------------------------------------------------------

.. math::

    c = \sigma\left(K_P (b r - y) + K_I \int e\,dt + \frac{K_D s}{T_f s + 1} w\right),
    \qquad e = r - y,

with :math:`w = -y` (derivative on the measurement, what ``PID`` runs) or :math:`w = e`.
States: the integral of :math:`e` (only if :math:`K_I \ne 0`) and the derivative filter
(only if :math:`K_D \ne 0`). From the measurement the controller is always

.. math::

    C(s) = K_P + \frac{K_I}{s} + \frac{K_D s}{T_f s + 1}
         = \frac{(K_P T_f + K_D) s^2 + (K_P + K_I T_f) s + K_I}{T_f s^2 + s},

and from the set point :math:`C_r(s) = b K_P + K_I/s` (derivative on the measurement) or
:math:`C(s) - (1 - b) K_P` (derivative on the error); :math:`b` is the set-point weight
(``PIDGains.setpoint_weight``, 1 in eq. 68).

Sampled model (what ``PID.update`` computes at :math:`T_s`, no saturation)
---------------------------------------------------------------------------
State :math:`z_k = (I_k, D_{k-1}, y_{k-1})`, inputs :math:`(r_k, y_k)`:

.. math::

    D_k &= \tfrac{T_f}{T_f + T_s} D_{k-1} - \tfrac{K_D}{T_f + T_s}(y_k - y_{k-1})
        &&\text{(backward Euler)}\\
    c_k &= \sigma (K_P (b r_k - y_k) + I_k + D_k), \qquad
    I_{k+1} = I_k + K_I T_s e_k &&\text{(forward Euler)}

so that :math:`z_{k+1} = A_d z_k + B_d (r_k, y_k)`, :math:`c_k = C_d z_k + D_d (r_k, y_k)`.
``tests/test_pid.py`` steps ``PID`` and this model side by side (agreement 1e-12).

References
----------
J. Moritz, M. Musa, U. Wejinya, "Design and Modeling of a Two-wheeled Differential
Drive Robot", Section 6, eq. (68).
"""

from __future__ import annotations

from typing import NamedTuple

import control
import numpy as np

from ..core.errors import TwddrError
from ..controllers.pid import DEFAULT_SAMPLE_TIME_S, PIDGains

__all__ = [
    "DERIVATIVE_ON",
    "LoopPlantError",
    "PIDMatrices",
    "pid_matrices",
    "pid_state_space",
    "pid_coefficients",
    "pid_transfer_function",
    "pid_setpoint_transfer_function",
    "pid_2dof_transfer_functions",
    "sampled_pid_matrices",
    "sampled_pid",
]

#: Accepted values of ``derivative_on``.
DERIVATIVE_ON: tuple[str, ...] = ("measurement", "error")


class LoopPlantError(TwddrError, ValueError):
    """A loop or its PID has no usable linear model (uncontrollable plant, improper PID).

    Defined here, at the bottom of the layer, so that :mod:`twddr_gen.linear.pid` and :mod:`twddr_gen.linear.loops` raise
    the same error; :mod:`.loops` re-exports it.
    """


class PIDMatrices(NamedTuple):
    """State-space matrices of a PID with inputs ``(r, y)`` and one output.

    Shapes ``A`` (n, n), ``B`` (n, 2), ``C`` (1, n), ``D`` (1, 2); ``states`` names
    the ``n`` states.
    """

    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    D: np.ndarray
    states: list[str]


def _check(gains: PIDGains, derivative_on: str) -> None:
    if derivative_on not in DERIVATIVE_ON:
        raise LoopPlantError(f"derivative_on = {derivative_on!r}; use 'measurement' or 'error'")
    if gains.kd != 0.0 and not gains.derivative_filter_s > 0.0:
        raise LoopPlantError(
            f"derivative_filter_s = {gains.derivative_filter_s!r} s with kd = {gains.kd!r} makes the PID "
            "improper; give derivative_filter_s > 0 (e.g. 0.005)"
        )


def pid_matrices(gains: PIDGains, sign: float = 1.0, derivative_on: str = "measurement") -> PIDMatrices:
    r"""Continuous PID of eq. (68) with the derivative filter, inputs ``(r, y)``, output ``sign * c``.

    .. math::

        \dot x_i = e, \quad \dot x_f = (w - x_f)/T_f, \quad
        c = K_P e + K_I x_i + \frac{K_D}{T_f}(w - x_f),

    :math:`e = r - y`, :math:`w = -y` (``"measurement"``) or :math:`e` (``"error"``).

    Parameters
    ----------
    gains : PIDGains
    sign : float
        Loop sign :math:`\sigma` multiplying the output.
    derivative_on : {"measurement", "error"}

    Returns
    -------
    PIDMatrices
        ``states`` is ``["integral"]``, ``["filter"]``, both or none.

    Raises
    ------
    LoopPlantError
        ``kd != 0`` with ``derivative_filter_s == 0`` (improper), or a bad ``derivative_on``.
    """
    _check(gains, derivative_on)
    kp, ki, kd, tf_ = gains.kp, gains.ki, gains.kd, gains.derivative_filter_s
    e_row = np.array([1.0, -1.0])
    w_row = np.array([0.0, -1.0]) if derivative_on == "measurement" else e_row
    names: list[str] = []
    n = int(ki != 0.0) + int(kd != 0.0)
    A = np.zeros((n, n))
    B = np.zeros((n, 2))
    C = np.zeros((1, n))
    D = (kp * np.array([gains.setpoint_weight, -1.0])).reshape(1, 2)
    k = 0
    if ki != 0.0:
        B[k] = e_row
        C[0, k] = ki
        names.append("integral")
        k += 1
    if kd != 0.0:
        A[k, k] = -1.0 / tf_
        B[k] = w_row / tf_
        C[0, k] = -kd / tf_
        D = D + (kd / tf_) * w_row
        names.append("filter")
    return PIDMatrices(A, B, sign * C, sign * D, names)


def pid_state_space(gains: PIDGains, sign: float = 1.0, setpoint: str = "r", measurement: str = "y",
                    command: str = "u", derivative_on: str = "measurement", name: str = "pid"
                    ) -> control.StateSpace:
    """:func:`pid_matrices` as a python-control system, inputs ``[setpoint, measurement]``.

    State labels are ``integral`` and ``filter`` (``control.interconnect`` prefixes them
    with ``name``).
    """
    m = pid_matrices(gains, sign, derivative_on)
    return control.ss(m.A, m.B, m.C, m.D, states=list(m.states) or 0,
                      inputs=[setpoint, measurement], outputs=[command], name=name)


def pid_transfer_function(gains: PIDGains) -> control.TransferFunction:
    r"""Continuous error-driven PID of eq. (68) with the derivative filter, :math:`C(s)`.

    The controller in the loop transfer function :math:`L = C P` (module docstring); the
    coefficients are written out so that roots at the origin are exact (an integrator is
    a trailing zero of the denominator). Without integral action the pole at the origin
    is left out, without derivative action the filter factor :math:`T_f s + 1` (it
    cancels; as :func:`pid_state_space`, which then has no filter state). With :math:`T_f = 0` the result is improper (:math:`K_D s` unfiltered):
    python-control stores it but cannot simulate it. ``tests/test_loops.py`` checks it
    against :func:`pid_state_space`.

    Returns
    -------
    control.TransferFunction
        SISO, input ``e`` (error ``r - y``), output ``u``.
    """
    num, den = pid_coefficients(gains)
    return control.tf(num, den, inputs="e", outputs="u", name="pid")


def pid_coefficients(gains: PIDGains) -> tuple[np.ndarray, np.ndarray]:
    """Numerator and denominator of :func:`pid_transfer_function` (highest power first), no object built."""
    kp, ki, kd, tf_ = gains.kp, gains.ki, gains.kd, gains.derivative_filter_s
    if kd == 0.0:  # no derivative: the filter factor (T_f s + 1) cancels, leave it out
        num, den = ([kp, ki], [1.0, 0.0]) if ki != 0.0 else ([kp], [1.0])
    elif ki != 0.0:
        num = [kp * tf_ + kd, kp + ki * tf_, ki]
        den = [tf_, 1.0, 0.0]
    else:
        num = [kp * tf_ + kd, kp]
        den = [tf_, 1.0]
    return np.array(_trim(num), float), np.array(_trim(den), float)


def pid_setpoint_transfer_function(gains: PIDGains, derivative_on: str = "measurement"
                                   ) -> control.TransferFunction:
    r"""The set-point path :math:`C_r(s)`: :math:`b K_P + K_I/s`, or :math:`C(s) - (1 - b) K_P` for ``"error"``."""
    _check(gains, derivative_on)
    if derivative_on == "error":
        c = pid_transfer_function(gains) - (1.0 - gains.setpoint_weight) * gains.kp
    else:
        kp, ki = gains.kp * gains.setpoint_weight, gains.ki
        c = control.tf(_trim([kp, ki]), [1.0, 0.0]) if ki != 0.0 else control.tf([kp], [1.0])
    return control.tf(c.num[0][0], c.den[0][0], inputs="r", outputs="u", name="pid_r")


def pid_2dof_transfer_functions(
    gains: PIDGains,
) -> tuple[control.TransferFunction, control.TransferFunction]:
    r"""Set-point and measurement paths of the implemented PID, :math:`u = C_r r - C_y y`.

    .. math::

        C_r(s) = b K_P + \frac{K_I}{s}, \qquad
        C_y(s) = K_P + \frac{K_I}{s} + \frac{K_D s}{T_f s + 1} = C(s).

    The closed loop with plant :math:`P` is :math:`Y/R = P C_r / (1 + P C_y)`.

    Returns
    -------
    c_r, c_y : control.TransferFunction
        ``c_r``: input ``r``, output ``u``; ``c_y``: input ``y``, output ``u``, sign as
        written above (``u = c_r r - c_y y``).
    """
    c = pid_transfer_function(gains)
    c_y = control.tf(c.num[0][0], c.den[0][0], inputs="y", outputs="u", name="pid_y")
    return pid_setpoint_transfer_function(gains), c_y


def sampled_pid_matrices(gains: PIDGains, sample_time_s: float = DEFAULT_SAMPLE_TIME_S,
                         sign: float = 1.0) -> PIDMatrices:
    r"""The PID exactly as ``PID.update`` runs it at :math:`T_s` (module docstring, no saturation).

    Parameters
    ----------
    gains : PIDGains
    sample_time_s : float
        :math:`T_s` [s].
    sign : float
        Loop sign :math:`\sigma` multiplying the output.

    Returns
    -------
    PIDMatrices
        States ``["integral", "derivative", "measurement_prev"]``
        (:math:`I_k, D_{k-1}, y_{k-1}`), inputs ``(r_k, y_k)``.
    """
    ts = float(sample_time_s)
    tf_ = gains.derivative_filter_s
    keep = tf_ / (tf_ + ts)  # as PID._d_keep
    dgain = gains.kd / (tf_ + ts)  # as PID._d_gain
    ki_ts = gains.ki * ts
    A = np.array([[1.0, 0.0, 0.0], [0.0, keep, dgain], [0.0, 0.0, 0.0]])
    B = np.array([[ki_ts, -ki_ts], [0.0, -dgain], [0.0, 1.0]])
    C = sign * np.array([[1.0, keep, dgain]])
    D = sign * np.array([[gains.kp * gains.setpoint_weight, -gains.kp - dgain]])
    return PIDMatrices(A, B, C, D, ["integral", "derivative", "measurement_prev"])


def sampled_pid(gains: PIDGains, sample_time_s: float = DEFAULT_SAMPLE_TIME_S, sign: float = 1.0,
                setpoint: str = "r", measurement: str = "y", command: str = "u", name: str = "pid"
                ) -> control.StateSpace:
    """:func:`sampled_pid_matrices` as a discrete python-control system (``dt = T_s``)."""
    m = sampled_pid_matrices(gains, sample_time_s, sign)
    return control.ss(m.A, m.B, m.C, m.D, sample_time_s, states=list(m.states),
                      inputs=[setpoint, measurement], outputs=[command], name=name)


def _trim(coeffs: list[float]) -> list[float]:
    """Drop leading zero coefficients (keep at least one)."""
    i = 0
    while i < len(coeffs) - 1 and coeffs[i] == 0.0:
        i += 1
    return coeffs[i:]

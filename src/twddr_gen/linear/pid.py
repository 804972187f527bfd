r"""Linear models of the discrete PID of :mod:`twddr_gen.controllers.pid` (paper eq. 68).

The runtime controller is :class:`twddr_gen.controllers.pid.PID`; this module gives the
tuner the linear systems that describe it, as python-control objects.
"""

from __future__ import annotations

import control

from ..controllers.pid import PIDGains

__all__ = ["pid_transfer_function", "pid_2dof_transfer_functions"]


def pid_transfer_function(gains: PIDGains) -> control.TransferFunction:
    r"""Continuous error-driven PID of eq. (68) with the derivative filter, :math:`C(s)`.

    .. math::

        C(s) = K_P + \frac{K_I}{s} + \frac{K_D s}{T_f s + 1}
             = \frac{(K_P T_f + K_D) s^2 + (K_P + K_I T_f) s + K_I}{T_f s^2 + s}.

    This is the controller in the loop transfer function :math:`L = C P` seen by the
    measurement (the derivative on the measurement changes only the set-point path), so
    it is what the tuner uses for margins. Without integral action (:math:`K_I = 0`) the
    pole at the origin is left out. With :math:`T_f = 0` the result is improper
    (:math:`K_D s` unfiltered); python-control stores it but cannot simulate it.

    Parameters
    ----------
    gains : PIDGains

    Returns
    -------
    control.TransferFunction
        SISO, input ``e`` (error ``r - y``), output ``u``.
    """
    kp, ki, kd, tf_ = gains.kp, gains.ki, gains.kd, gains.derivative_filter_s
    if ki != 0.0:
        num = [kp * tf_ + kd, kp + ki * tf_, ki]
        den = [tf_, 1.0, 0.0]
    else:
        num = [kp * tf_ + kd, kp]
        den = [tf_, 1.0]
    return control.tf(_trim(num), _trim(den), inputs="e", outputs="u", name="pid")


def pid_2dof_transfer_functions(
    gains: PIDGains,
) -> tuple[control.TransferFunction, control.TransferFunction]:
    r"""Set-point and measurement paths of the implemented PID, :math:`u = C_r r - C_y y`.

    .. math::

        C_r(s) = K_P + \frac{K_I}{s}, \qquad
        C_y(s) = K_P + \frac{K_I}{s} + \frac{K_D s}{T_f s + 1} = C(s).

    The closed loop with plant :math:`P` is :math:`Y/R = P C_r / (1 + P C_y)`.

    Parameters
    ----------
    gains : PIDGains

    Returns
    -------
    c_r, c_y : control.TransferFunction
        ``c_r``: input ``r``, output ``u``; ``c_y``: input ``y``, output ``u``, sign as
        written above (``u = c_r r - c_y y``).
    """
    kp, ki = gains.kp, gains.ki
    if ki != 0.0:
        c_r = control.tf(_trim([kp, ki]), [1.0, 0.0], inputs="r", outputs="u", name="pid_r")
    else:
        c_r = control.tf([kp], [1.0], inputs="r", outputs="u", name="pid_r")
    c = pid_transfer_function(gains)
    c_y = control.tf(c.num[0][0], c.den[0][0], inputs="y", outputs="u", name="pid_y")
    return c_r, c_y


def _trim(coeffs: list[float]) -> list[float]:
    """Drop leading zero coefficients (keep at least one)."""
    i = 0
    while i < len(coeffs) - 1 and coeffs[i] == 0.0:
        i += 1
    return coeffs[i:]



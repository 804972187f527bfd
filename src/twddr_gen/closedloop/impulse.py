r"""One impulse on the closed loop, and whether the robot survives it (for the limits map).

The experiment of :mod:`twddr_gen.closedloop.limits` (the largest single impulse the closed loop
survives, per motor torque limit): one pulse of

* ``kind="force"``: :math:`F_d` [N] of 7.1's shape, a horizontal force along the heading
  at the body's centre of mass, width ``period_s * width_fraction`` (1 s x 5 % = 50 ms
  in the paper), with the loops of run 7.1 (pitch only, by default);
* ``kind="torque"``: :math:`\tau_d` [N m] of 7.2's shape (same width), a torque about
  the vertical axis on the body, with the loops of run 7.2 (pitch and yaw rate, by
  default).

Which loops run is taken from :func:`~twddr_gen.closedloop.scenarios.build_scenario` for "7.1"
and "7.2" under the same :class:`~twddr_gen.config.settings.SimSettings`, and the run
itself goes through :func:`~twddr_gen.closedloop.scenarios.run_scenario`, so a profile that
changes the cascade (anti-windup, loops) changes the map the same way.

One run (:func:`impulse_run`)
-----------------------------
The robot starts at rest, upright; the pulse starts at ``disturbances.first_pulse_s``
(0.5 s, as in 7.1) and the run ends ``recovery_s`` (3 s) after the pulse ends, i.e.
3.55 s in all with the paper's shape. The torque limit is set through the settings
object (:func:`with_torque_limit`), which validates it.

What "survives" means (``criterion``, :func:`judge`)
----------------------------------------------------
``"upright"`` (the default)
    The run did not fall (:math:`|\alpha| \le \pi/2` throughout), every state stayed
    finite, and at the end of the recovery window the pitch and the yaw rate are back
    within :math:`|\alpha| \le` ``upright_band_rad`` (0.05 rad, 2.9 deg) and
    :math:`|\dot\theta| \le` ``yaw_rate_band_rad_s`` (0.05 rad/s): a robot still
    leaning 50 deg when the window closes has not recovered, even if it has not fallen
    yet (with a torque limit, the runs just above the threshold are such slow falls).
``"grounded"``
    ``"upright"``, and no wheel's derived normal load went below zero at any sample
    (:attr:`Trajectory.lifted`). The model keeps both wheels on the ground and has no
    roll freedom, so past a lift its prediction is void: a real robot would tip onto one
    wheel (yaw torque) or hop (force).
``"grip"``
    ``"grounded"``, and no wheel needed more horizontal force than ``mu`` times its load
    (:attr:`Trajectory.slipped`, ``mu`` from the settings): the rigid rolling model holds.

On this model, which has no roll freedom, the yaw torque cannot tip the robot in pitch:
started upright at rest, :math:`\alpha \equiv 0` is invariant under :math:`\tau_d`
(every pitch term it excites, centrifugal or gyroscopic, carries :math:`\sin\alpha` or
acts about the roll axis, which the wheels hold). So the ``"upright"`` threshold of the
torque is unbounded (reported as ``>= hi``). Nor does a wheel lift: the robot spins in
place (:math:`v` stays 0 by the same symmetry) about the vertical through its centre of
mass, and the two wheels turn in opposite senses, so their gyroscopic roll moments
cancel. What remains is slip: the ground must supply the traction that spins the wheels
against the viscous friction :math:`c` and the motors, so the ``"grip"`` threshold is
small and hardly depends on the torque limit.

Sign of the impulse
-------------------
Both disturbances are symmetric: the robot is symmetric front-to-back about the axle
(the body's centre of mass is on the vertical through the axle at rest) and left-to-right,
each PID is odd in its error, starts from zero and the limit is symmetric. Reflecting
the force run through the plane of the axle maps the run of :math:`F` onto that of
:math:`-F` (:math:`\alpha, v, x, \tau \mapsto -\alpha, -v, -x, -\tau`); mirroring the
torque run left-to-right maps :math:`\tau_d` onto :math:`-\tau_d`
(:math:`\theta, \dot\theta \mapsto -\theta, -\dot\theta`, :math:`\tau_L \leftrightarrow
\tau_R`, the loads swap wheels). Hence survival does not depend on the sign and the
search uses positive magnitudes only; ``tests/test_limits_map.py`` checks the mirrored
trajectories agree to 1e-9.

What limits the force (7.1's loops)
-----------------------------------
In 7.1 the forward speed is uncontrolled: after the pulse the pitch loop rights the body
and the robot rolls on at whatever speed that leaves, with :math:`\alpha = 0` and the
motors supplying the viscous friction, :math:`\tau = c\,v/r` per wheel. A limited motor
can hold that only up to :math:`v_{max} = \tau_{max} r / c` (0.1 m/s for 2 N m on Table 1,
c = 1 N m s/rad); a faster drift tips the body forward and it falls, slowly. So with 7.1's
loops the survivable force grows in proportion to the torque limit, until lift, slip or
the pitch loop's own range take over. With the velocity loop closed (``loops="all"``)
the drift is braked and the threshold changes; its slow settling then also counts
against the band at the end of the window.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

import numpy as np

from ..config.settings import SimSettings
from ..params import Params
from .disturbances import ImpulseTrain
from .engine import Trajectory
from .scenarios import build_scenario, run_scenario

__all__ = [
    "KINDS",
    "CRITERIA",
    "LOOPS",
    "PAPER_MAGNITUDES",
    "DEFAULT_RECOVERY_S",
    "DEFAULT_UPRIGHT_BAND_RAD",
    "DEFAULT_YAW_RATE_BAND_RAD_S",
    "RunOutcome",
    "check_kind",
    "check_criterion",
    "check_loops",
    "with_torque_limit",
    "impulse_run",
    "judge",
]

#: Disturbance kinds: the run whose loops and pulse shape are used, and the unit.
KINDS: dict[str, tuple[str, str]] = {"force": ("7.1", "N"), "torque": ("7.2", "N m")}

#: Survival criteria, weakest first (module docstring).
CRITERIA: tuple[str, ...] = ("upright", "grounded", "grip")

#: Which loops run: those of 7.1 / 7.2 ("scenario"), or the whole cascade ("all").
LOOPS: tuple[str, ...] = ("scenario", "all")

#: The paper's largest magnitudes: 7.1 force [N], 7.2 yaw torque [N m].
PAPER_MAGNITUDES: dict[str, float] = {"force": 50.0, "torque": 20.0}

DEFAULT_RECOVERY_S: float = 3.0  #: window after the pulse [s]
DEFAULT_UPRIGHT_BAND_RAD: float = 0.05  #: |alpha| at the end of the window [rad]
DEFAULT_YAW_RATE_BAND_RAD_S: float = 0.05  #: |theta_dot| at the end of the window [rad/s]


def check_kind(kind: str) -> str:
    """``kind`` if it is one of :data:`KINDS`, else ValueError naming the choices."""
    if kind not in KINDS:
        raise ValueError(f"kind = {kind!r} is unknown; use 'force' or 'torque'")
    return kind


def check_criterion(criterion: str) -> str:
    """``criterion`` if it is one of :data:`CRITERIA`, else ValueError naming the choices."""
    if criterion not in CRITERIA:
        raise ValueError(f"criterion = {criterion!r} is unknown; use {', '.join(CRITERIA)}")
    return criterion


def check_loops(loops: str) -> str:
    """``loops`` if it is one of :data:`LOOPS`, else ValueError naming the choices."""
    if loops not in LOOPS:
        raise ValueError(f"loops = {loops!r} is unknown; use 'scenario' (7.1's / 7.2's loops) or 'all'")
    return loops


def with_torque_limit(settings: SimSettings, torque_limit_Nm: float | None) -> SimSettings:
    """``settings`` with the per-wheel torque limit replaced [N m] (``None``: no limit).

    The limit is validated by the settings object itself
    (:class:`~twddr_gen.controllers.cascade.ActuatorLimits`): a bad one raises
    :class:`~twddr_gen.core.schema.SettingError` (a ValueError, one line).
    """
    return settings.replace(actuator=dataclasses.replace(settings.actuator, torque_limit_Nm=torque_limit_Nm))


def impulse_run(
    kind: str,
    magnitude: float,
    torque_limit_Nm: float | None,
    settings: SimSettings,
    params: Params | None = None,
    *,
    recovery_s: float = DEFAULT_RECOVERY_S,
    loops: str = "scenario",
) -> Trajectory:
    r"""One closed-loop run with a single impulse of 7.1's (force) or 7.2's (torque) shape.

    Parameters
    ----------
    kind : {"force", "torque"}
    magnitude : float
        Pulse amplitude, signed: :math:`F_d` [N] or :math:`\tau_d` [N m].
    torque_limit_Nm : float or None
        Per-wheel motor torque limit [N m]; replaces ``settings.actuator``'s limit
        (``None``: no limit), through :func:`with_torque_limit`. The anti-windup mode
        stays the settings'.
    settings : SimSettings
        Gains, sample time, RK4 step, mu and the pulse shape (``disturbances.period_s``,
        ``width_fraction``, ``first_pulse_s``).
    params : Params, optional
        Robot parameters (Table 1 by default).
    recovery_s : float
        Simulated time after the end of the pulse [s].
    loops : {"scenario", "all"}
        ``"scenario"``: the loops of run 7.1 (force) or 7.2 (torque) as
        :func:`~twddr_gen.closedloop.scenarios.build_scenario` sets them; ``"all"``: the
        whole cascade, velocity and yaw-rate loops with set points 0.

    Returns
    -------
    Trajectory
        Of ``first_pulse_s + width + recovery_s`` seconds (shorter if it fell).
    """
    check_kind(kind)
    check_loops(loops)
    s = with_torque_limit(settings, torque_limit_Nm)
    if not (math.isfinite(recovery_s) and recovery_s > 0.0):
        raise ValueError(f"recovery_s = {recovery_s!r} s must be positive and finite")
    magnitude = float(magnitude)
    if not math.isfinite(magnitude):
        raise ValueError(f"magnitude = {magnitude!r} must be finite")
    d = s.disturbances
    pulse = ImpulseTrain(d.period_s, d.width_s, d.first_pulse_s, (magnitude,))
    base = build_scenario(KINDS[kind][0], s)
    scenario = dataclasses.replace(
        base,
        duration_s=d.first_pulse_s + d.width_s + recovery_s,
        force=pulse if kind == "force" else None,
        torque=pulse if kind == "torque" else None,
    )
    if loops == "all":
        scenario = dataclasses.replace(scenario, velocity_loop=True, yaw_rate_loop=True)
    return run_scenario(scenario, s, params)


@dataclass(frozen=True)
class RunOutcome:
    """What :func:`judge` needs from one run (a few numbers instead of the whole record).

    Attributes
    ----------
    magnitude : float
        Signed pulse amplitude [N or N m].
    end_reason : str
        ``"completed"``, ``"fell"`` or ``"non-finite"`` (:class:`Trajectory`).
    final_alpha_rad, final_yaw_rate_rad_s : float
        Pitch [rad] and yaw rate [rad/s] at the end of the run (of the last finite state).
    max_abs_alpha_rad : float
        Largest pitch before any fall [rad].
    lifted, slipped : bool
        Some wheel's load went below zero / some wheel needed more than mu times its load.
    """

    magnitude: float
    end_reason: str
    final_alpha_rad: float
    final_yaw_rate_rad_s: float
    max_abs_alpha_rad: float
    lifted: bool
    slipped: bool

    @classmethod
    def of(cls, traj: Trajectory, magnitude: float = math.nan) -> "RunOutcome":
        """Summarize a :class:`Trajectory`."""
        alpha = traj["alpha"]
        up = alpha[: traj.upright_rows]
        return cls(float(magnitude), traj.end_reason, float(alpha[-1]), float(traj["theta_dot"][-1]),
                   float(np.abs(up).max()) if len(up) else 0.0,
                   bool(traj.lifted.any()), bool(traj.slipped.any()))


def judge(run: Trajectory | RunOutcome, criterion: str = "upright",
          upright_band_rad: float = DEFAULT_UPRIGHT_BAND_RAD,
          yaw_rate_band_rad_s: float = DEFAULT_YAW_RATE_BAND_RAD_S) -> tuple[bool, str]:
    r"""Whether a run survived under ``criterion`` (module docstring), and why not.

    Parameters
    ----------
    run : Trajectory or RunOutcome
    criterion : {"upright", "grounded", "grip"}
    upright_band_rad : float
        :math:`|\alpha|` at the end must be within this [rad].
    yaw_rate_band_rad_s : float
        :math:`|\dot\theta|` at the end must be within this [rad/s] (the runs hold a
        yaw-rate set point of 0, or none at all for 7.1's loops where the force excites
        no yaw).

    Returns
    -------
    (bool, str)
        ``(True, "survived")`` or ``(False, reason)``, reason one of ``"fell"``,
        ``"non-finite"``, ``"not back within band"``, ``"wheel lifted"``,
        ``"wheel slipped"`` (the first that applies, in this order).
    """
    check_criterion(criterion)
    o = run if isinstance(run, RunOutcome) else RunOutcome.of(run)
    if o.end_reason != "completed":
        return False, o.end_reason
    if not (abs(o.final_alpha_rad) <= upright_band_rad and abs(o.final_yaw_rate_rad_s) <= yaw_rate_band_rad_s):
        return False, "not back within band"
    if criterion in ("grounded", "grip") and o.lifted:
        return False, "wheel lifted"
    if criterion == "grip" and o.slipped:
        return False, "wheel slipped"
    return True, "survived"

r"""The robot as a MuJoCo model: MJCF text written from a parameter set (no MuJoCo needed).

:func:`mjcf_xml` writes the same robot the derived model describes (docs/conventions.md:
frames, inertias, forces) as an MJCF document for MuJoCo, where the wheels touch the
ground through contacts with friction instead of the rolling constraints, and the body
is free in all six degrees of freedom (it can roll, lift a wheel, skid and fall over).
It only writes text; :mod:`twddr_gen.closedloop.contact` compiles and runs it. For Table 1
``make derive`` commits its output as ``generated/twddr_mujoco.xml`` (same banner and
manifest as the other generated files; a test checks the two agree).

The model
---------
- ``body``: a free joint (``root``); the body frame's origin is the axle midpoint, its
  axes those of B (x forward, y left along the axle, z along the body towards the centre
  of mass), so MuJoCo's free-joint position is ``(x_c, y_c, r)`` upright. Mass ``m``,
  inertia ``diag(I_x, I_y, I_z)`` about the centre of mass at ``(0, 0, L)`` in B.
  Heights: the ground is ``z = 0``, the axle at ``z = r`` (the derived model measures
  heights from the axle). The body has no collision geometry (a run ends when it falls).
- ``wheel_L`` at ``(0, +d/2, 0)`` and ``wheel_R`` at ``(0, -d/2, 0)`` in B, each on a
  hinge ``gamma_L`` / ``gamma_R`` about +y (``gamma > 0`` rolls forward): mass ``M``,
  inertia ``diag(K, J, K)`` about its centre (eq. 21), joint ``damping = c``: MuJoCo's
  joint damping is the torque ``-c (gamma' - alpha')`` on the wheel with its reaction on
  the body, exactly the viscous friction of ``derive/forces.py`` (eq. 36-39).
- actuators ``tau_L``, ``tau_R``: ``motor`` on each hinge, gear 1, control range
  unlimited (the controller applies its own torque limit). A hinge force acts on the
  wheel and, reversed, on the body: the motor of docs/conventions.md.
- the disturbances ``F_d`` and ``tau_d`` are not part of the model: the plant applies
  them each control period through ``xfrc_applied`` on ``body`` (world frame, at the
  body's centre of mass), as the derived model does.

With DC motors (``motor=``, a robot file's ``[motor]`` table)
-------------------------------------------------------------
- each wheel hinge gets ``armature = n_g^2 J_m`` (MuJoCo's joint armature: the rotor's
  inertia reflected through the gear, added to the hinge's diagonal of the mass matrix);
  ``damping`` stays ``c`` (bearing and gear friction).
- actuators ``V_L``, ``V_R``: ``general`` on each hinge, control the armature voltage
  (``ctrlrange`` ``+-V_max``), gain ``n_g K_t / R_a`` and an affine bias
  ``-n_g^2 K_t K_b / R_a`` times the hinge velocity, so the hinge torque is the motor law
  ``n_g K_t (V - K_b n_g (gamma' - alpha')) / R_a`` of docs/conventions.md "Motors" at the
  current relative wheel rate in every MuJoCo step (``implicitfast`` takes the back-EMF's
  velocity derivative implicitly, as it does the damping). The plant holds ``V`` over the
  control period; the back-EMF acts within it, as in the derived model.

**What the armature drops.** The rotor spins at ``alpha' + n_g w`` (``w = gamma' - alpha'``,
the hinge's velocity), so its energy is ``J_m (alpha' + n_g w)^2 / 2`` (derived model,
generated/EQUATIONS.md "The motor-driven model"); the armature keeps only
``n_g^2 J_m w^2 / 2``. Dropped: ``J_m alpha'^2 / 2 + J_m n_g alpha' w``, i.e. in MuJoCo's
coordinates (body pitch rate, each hinge rate) the mass-matrix entries ``J_m`` per rotor on
the pitch diagonal and ``n_g J_m`` on each pitch-hinge coupling. For the example robot
(``data/robots/motor_example.toml``, ``n_g = 16``, ``J_m = 3.4e-6 kg m^2``), at upright rest:

============================  ===================  ================  ==================
entry                         MuJoCo keeps         derived adds      relative
============================  ===================  ================  ==================
pitch, pitch                  0.51598 kg m^2       2 J_m = 6.8e-6    1.3e-5
pitch, hinge (each wheel)     J = 2.651e-4         n_g J_m = 5.44e-5 20.5 % (4.8 % of
                                                                     the hinge diagonal)
hinge, hinge (each wheel)     J + n_g^2 J_m        0                 -
                              = 1.1355e-3
============================  ===================  ================  ==================

The coupling is what matters: accelerating a rotor relative to the body pushes the body
back by ``n_g J_m w'`` more than MuJoCo says. Measured on 7.1 with the example robot's 16:1
design (docs/motors.md, velocity loop closed), all on the rolling model: the exact rotor
against the armature approximation (the derived model of the robot whose kinetic energy is
the armature's: rotor ``n_g J_m / (n_g - 1)``, wheel ``J - n_g^2 J_m / (n_g - 1)``, body
``I_y + n_g J_m``; ``tests/test_mujoco.py``) differ by at most 0.47 % of the pitch's range
(0.40 % of the pitch rate's, 0.30 % of the speed's). So MuJoCo agrees with the exact derived
model to 0.65 % of a range (7.1; a straight drive 0.40 %), and with the armature-equivalent
one to 0.19 % (0.11 %), the contact plant's own error, as for the torque robot. Also absent
from the armature (joint space only): the rotor's gyroscopic moment, its spin momentum
turned by the yaw rate, ``J_m n_g w theta'`` about the heading (5e-4 N m at 0.5 m/s and
1 rad/s, a fifth of the wheel's own ``J gamma' theta'``). An exact rotor in MuJoCo would be
a body on its own hinge tied to the wheel's by a joint equality (a soft constraint, stiff at
``n_g = 16``), not chosen.

Contact settings, and why
-------------------------
geometry: a **sphere** of radius ``r`` per wheel (``condim = 3``: sliding friction
    ``mu`` in both tangent directions, no torsional or rolling friction). A sphere
    touches a plane at one point straight below its centre whatever the wheel's pitch
    or spin, which is the derived model's thin wheel touching at one point; MuJoCo's
    cylinder-plane contact is a set of rim points whose number and place jump as the
    wheel tilts, and adds a spin-resisting torque (a contact patch) that the rolling
    model does not have. The sphere differs from a thin disc only when the body rolls
    (a disc's centre drops as ``r cos(roll)``, a sphere's does not): second order in roll.
friction: ``mu`` (1 by default, the profiles' ``mu``) on both the tyres and the ground
    (MuJoCo takes the larger of the two, so this is ``mu``).
cone: **elliptic**: the tangential force is bounded by ``mu N`` in any direction, the
    Coulomb circle that :func:`twddr_gen.closedloop.engine.wheel_slip_ratio` checks (a pyramid
    would allow ``sqrt(2) mu N`` diagonally).
solver: **Newton** (MuJoCo's default, exact for this small problem) with tolerance
    1e-10, and **no no-slip pass** (``noslip_iterations = 0``). MuJoCo's contacts are soft
    and let a loaded wheel creep; with the stiff contacts below the creep is already
    negligible (7.1: median measured slip 5e-5 m/s). The no-slip pass (10 iterations,
    tried) changed no state of 7.1 or 7.4ccw by more than 1e-5 of its range, cost 25 %
    more time, and in 7.2 broke the robot's left-right symmetry: the robot spinning in
    place rolled by 0.27 rad with it, by 5e-11 rad without.
stiffness: ``solref = (0.002 s, 1)`` (time constant 2 ms, critically damped; MuJoCo asks
    for at least two time steps) and ``solimp = (0.99, 0.999, 0.001)``: at rest a tyre sinks
    0.5 um into the ground (measured), so the wheel rolls on its radius ``r`` to 1e-5;
    MuJoCo's defaults (0.02 s; 0.9, 0.95) let it sink 0.43 mm, a 0.9 % smaller radius, and
    so 0.9 % less distance per wheel turn than the rolling model.
time step: **0.1 ms** (ten steps per 1 ms control period, twenty per contact time
    constant). MuJoCo's integrators are first order: on 7.1 of the ``recommended``
    profile (before its revision) the largest difference from the rolling model (its pitch rate) is 0.15 % of
    the signal's range at 0.1 ms, 0.3 % at 0.2 ms, 0.8 % at 0.5 ms and 1.5 % at 1 ms, so
    0.1 ms keeps the agreement well inside the 1 % of ``tests/test_mujoco.py``, at about
    14x real time.
integrator: **implicitfast**: the joint damping ``c`` on the wheel's small axial inertia
    ``J`` is stiff (the derived model's pole near -770 1/s); implicitfast treats damping
    implicitly (like MuJoCo's ``Euler``) and also the velocity derivatives of the forces
    it can, at the cost of one factorization per step.

Everything numeric is written with ``repr`` of the float (the shortest text that reads
back to the same number), so the output is byte-identical for the same inputs.
"""

from __future__ import annotations

import math
from typing import Sequence

from ..params import DEFAULT, Motor, Params

__all__ = [
    "TIMESTEP_S",
    "NOSLIP_ITERATIONS",
    "SOLREF",
    "SOLIMP",
    "BODY",
    "WHEELS",
    "TYRES",
    "JOINTS",
    "ACTUATORS",
    "MOTOR_ACTUATORS",
    "mjcf_xml",
]

#: Physics time step [s] (the contact settings of the module docstring).
TIMESTEP_S = 1e-4
#: MuJoCo's no-slip iterations (removes the soft contacts' creep).
NOSLIP_ITERATIONS = 0
#: Contact ``solref`` (time constant [s], damping ratio) and ``solimp``.
SOLREF = (0.002, 1.0)
SOLIMP = (0.99, 0.999, 0.001)
#: Names in the model, for the plant that reads it.
BODY = "body"
WHEELS = ("wheel_L", "wheel_R")
TYRES = ("tyre_L", "tyre_R")
JOINTS = ("gamma_L", "gamma_R")
ACTUATORS = ("tau_L", "tau_R")
#: The actuators of a motor-driven robot: their control is the armature voltage [V].
MOTOR_ACTUATORS = ("V_L", "V_R")


def _f(x: float) -> str:
    """A float as MJCF text: shortest round-trip repr (``0.15``, ``0.004641``, ``1e-10``)."""
    x = float(x)
    if not math.isfinite(x):
        raise ValueError(f"{x!r} is not a finite number")
    return repr(x + 0.0)  # + 0.0: no "-0.0"


def _v(*xs: float) -> str:
    return " ".join(_f(x) for x in xs)


def _comment(lines: Sequence[str]) -> list[str]:
    for ln in lines:
        if "--" in ln:
            raise ValueError(f"an XML comment line may not contain '--': {ln!r}")
    return [f"<!-- {ln} -->" if ln else "<!-- -->" for ln in lines]


def mjcf_xml(params: Params | None = None, *, mu: float = 1.0, comment_lines: Sequence[str] = (),
             motor: Motor | None = None, imu_height_m: float | None = None) -> str:
    r"""MJCF text of the robot with ``params`` (Table 1 by default) and friction ``mu``.

    Parameters
    ----------
    params : Params, optional
        The robot (:class:`twddr_gen.params.Params`); Table 1 by default.
    mu : float
        Coulomb friction coefficient between the tyres and the ground (> 0).
    comment_lines : sequence of str
        Lines written as XML comments before the model (``make derive`` puts its banner
        there); none by default.
    motor : Motor, optional
        Drive the wheels through these DC motors (module docstring, "With DC motors"):
        joint ``armature = n_g^2 J_m``, actuators ``V_L``, ``V_R`` whose control is the
        voltage and whose force is the motor law. None (the default): torque actuators
        ``tau_L``, ``tau_R``, and the text does not depend on this argument at all.
    imu_height_m : float, optional
        Add the sensors (docs/conventions.md, "Sensors"): a site ``imu`` on the body axis at
        this height above the axle, its axes the body's, with a ``gyro`` and an
        ``accelerometer`` (MuJoCo's: the site's angular velocity and its linear
        acceleration minus gravity, in the site frame), and ``jointpos`` sensors of the two
        hinges (each wheel's angle relative to the body, what an encoder counts); in
        ``sensordata`` in that order (3 + 3 + 1 + 1). None (the default): no sensors, and
        the text does not depend on this argument.

    Returns
    -------
    str
        The document, ``\n`` line ends, ending in a newline. The module docstring gives
        the model and the contact settings.

    Raises
    ------
    ValueError
        A non-positive or non-finite ``mu``.
    """
    p = DEFAULT if params is None else params
    mu = float(mu)
    if not (math.isfinite(mu) and mu > 0.0):
        raise ValueError(f"mu = {mu!r} must be positive and finite")
    half = 0.5 * p.d
    # the wheel hinge's extra attributes and the actuators: torque (no motor) or the motor law
    armature = "" if motor is None else f' armature="{_f(motor.n_g ** 2 * motor.J_m)}"'
    if motor is None:
        actuators = [f'    <motor name="{a}" joint="{j}" gear="1"/>' for a, j in zip(ACTUATORS, JOINTS)]
    else:
        gain = motor.n_g * motor.K_t / motor.R_a  # wheel torque per volt [N m/V]
        emf = -gain * motor.K_b * motor.n_g       # back-EMF torque per relative wheel rate [N m s/rad]
        actuators = [f'    <general name="{a}" joint="{j}" gear="1" gainprm="{_f(gain)}" biastype="affine" '
                     f'biasprm="{_v(0.0, 0.0, emf)}" ctrlrange="{_v(-motor.V_max, motor.V_max)}"/>'
                     for a, j in zip(MOTOR_ACTUATORS, JOINTS)]
    lines = [
        '<?xml version="1.0" encoding="utf-8"?>',
        *_comment(comment_lines),
        '<mujoco model="twddr">',
        '  <compiler angle="radian" inertiafromgeom="false" autolimits="true"/>',
        f'  <option timestep="{_f(TIMESTEP_S)}" gravity="{_v(0.0, 0.0, -p.g)}" integrator="implicitfast" '
        f'cone="elliptic" solver="Newton" tolerance="1e-10" noslip_iterations="{NOSLIP_ITERATIONS}"/>',
        '  <default>',
        f'    <geom condim="3" friction="{_v(mu, 0.0, 0.0)}" solref="{_v(*SOLREF)}" solimp="{_v(*SOLIMP)}"/>',
        '    <default class="visual">',
        '      <geom contype="0" conaffinity="0" group="1"/>',
        '    </default>',
        '  </default>',
        '  <worldbody>',
        '    <geom name="ground" type="plane" size="0 0 1"/>',
        f'    <body name="{BODY}" pos="{_v(0.0, 0.0, p.r)}">',
        '      <freejoint name="root"/>',
        f'      <inertial pos="{_v(0.0, 0.0, p.L)}" mass="{_f(p.m)}" diaginertia="{_v(p.I_x, p.I_y, p.I_z)}"/>',
        f'      <geom name="body_shape" class="visual" type="capsule" fromto="{_v(0.0, 0.0, 0.0, 0.0, 0.0, 2.0 * p.L)}" '
        f'size="{_f(0.25 * p.d)}"/>',
    ]
    if imu_height_m is not None:
        lines.append(f'      <site name="imu" pos="{_v(0.0, 0.0, float(imu_height_m))}"/>')
    for wheel, joint, tyre, y in zip(WHEELS, JOINTS, TYRES, (half, -half)):
        lines += [
            f'      <body name="{wheel}" pos="{_v(0.0, y, 0.0)}">',
            f'        <joint name="{joint}" type="hinge" axis="0 1 0" damping="{_f(p.c)}"{armature}/>',
            f'        <inertial pos="0 0 0" mass="{_f(p.M)}" diaginertia="{_v(p.K, p.J, p.K)}"/>',
            f'        <geom name="{tyre}" type="sphere" size="{_f(p.r)}"/>',
            '      </body>',
        ]
    lines += [
        '    </body>',
        '  </worldbody>',
        '  <actuator>',
        *actuators,
        '  </actuator>',
    ]
    if imu_height_m is not None:
        lines += ['  <sensor>', '    <gyro name="gyro" site="imu"/>', '    <accelerometer name="accel" site="imu"/>',
                  *[f'    <jointpos name="encoder_{j[-1]}" joint="{j}"/>' for j in JOINTS], '  </sensor>']
    lines += ['</mujoco>']
    return "\n".join(lines) + "\n"

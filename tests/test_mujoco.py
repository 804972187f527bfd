"""The robot with contacts (MuJoCo): the model, the state map, and agreement with the rolling model.

Agreement: where no wheel slips or lifts (the rolling model's assumptions hold), every
state of the MuJoCo run stays within AGREE (1 %) of that state's range over the run
(states whose range is below 1e-6 are compared against 1e-6 instead: y and theta on a
straight drive). Where the rolling model flags slip (the paper's 20 N m yaw impulses),
the two disagree by far more. The MuJoCo plant's own first-order integration error at
0.1 ms is about 0.3 % of a range (``twddr_gen.closedloop.mjcf``), so 1 % can fail.

The example motor robot (its 16:1 design, README "DC motors"): MuJoCo's joint armature
n_g^2 J_m drops the rotor's J_m alpha'^2/2 + J_m n_g alpha' (gamma' - alpha'); against the
exact derived motor model each state stays within MOTOR_AGREE (1 %; the approximation alone
is 0.47 % of the pitch's range in 7.1), and against the derived model of the robot whose
kinetic energy is the armature's within ARMATURE_AGREE (0.5 %), as the torque robot does.

Tests that need MuJoCo skip only where it is not installed (``make venv`` and CI install
it: the ``mujoco`` extra).
"""

from __future__ import annotations

import dataclasses
import json
import math
import subprocess
import sys
from importlib import resources
from pathlib import Path

import numpy as np
import pytest

from twddr_gen.closedloop import mjcf
from twddr_gen.config.profiles import load_profile
from twddr_gen.controllers.cascade import Cascade, LoopGains
from twddr_gen.controllers.pid import PIDGains
from twddr_gen.params import DEFAULT, EXAMPLE_ROBOT, load_robot
from twddr_gen.robust.outputs import _params_toml
from twddr_gen.closedloop import contact
from twddr_gen.closedloop.engine import RunSpec, simulate
from twddr_gen.closedloop.metrics import compute_metrics
from twddr_gen.closedloop.scenarios import build_scenario, run_scenario

ROOT = Path(__file__).resolve().parents[1]
AGREE = 0.01  #: agreement: largest difference over the signal's range
STATE_NAMES = ("x", "y", "theta", "alpha", "v", "theta_dot", "alpha_dot")


def _mujoco():
    return pytest.importorskip("mujoco")  # a fallback only: make venv and CI install the extra


@pytest.fixture(scope="module")
def recommended():
    return load_profile("recommended").settings


# --------------------------------------------------------------------------- MJCF text
def test_runtime_writer_gives_the_committed_model_for_table1():
    """generated/twddr_mujoco.xml is exactly mjcf_xml(Table 1) under its banner (else: make derive)."""
    committed = (ROOT / "generated" / "twddr_mujoco.xml").read_text(encoding="utf-8")
    banner = [ln[len("<!-- "):-len(" -->")] for ln in committed.splitlines() if ln.startswith("<!-- ")]
    assert any("DO NOT EDIT" in ln for ln in banner)
    assert mjcf.mjcf_xml(DEFAULT, mu=1.0, comment_lines=banner) == committed


def test_writer_is_deterministic_and_carries_every_parameter():
    p = DEFAULT.replace(m=3.25, L=0.31, I_z=0.006, d=0.2, r=0.06, c=0.4)
    a, b = mjcf.mjcf_xml(p, mu=0.7), mjcf.mjcf_xml(p, mu=0.7)
    assert a == b
    for text in ('mass="3.25"', 'pos="0.0 0.0 0.31"', 'diaginertia="0.1278 0.1248 0.006"', 'pos="0.0 0.1 0.0"',
                 'pos="0.0 -0.1 0.0"', 'size="0.06"', 'damping="0.4"', 'friction="0.7 0.0 0.0"'):
        assert text in a, text
    with pytest.raises(ValueError, match="mu"):
        mjcf.mjcf_xml(p, mu=0.0)


def test_compiled_model_has_the_robots_masses_inertias_and_joints():
    mj = _mujoco()
    p = DEFAULT
    m = mj.MjModel.from_xml_string(mjcf.mjcf_xml(p))
    body = mj.mj_name2id(m, mj.mjtObj.mjOBJ_BODY, mjcf.BODY)
    wheels = [mj.mj_name2id(m, mj.mjtObj.mjOBJ_BODY, w) for w in mjcf.WHEELS]
    assert m.body_mass[body] == pytest.approx(p.m, rel=1e-12)
    assert m.body_subtreemass[body] == pytest.approx(p.m + 2 * p.M, rel=1e-12)
    assert sorted(m.body_inertia[body]) == pytest.approx(sorted([p.I_x, p.I_y, p.I_z]), rel=1e-12)
    assert m.body_ipos[body] == pytest.approx([0.0, 0.0, p.L], abs=1e-12)
    for w, y in zip(wheels, (0.5 * p.d, -0.5 * p.d)):
        assert m.body_pos[w] == pytest.approx([0.0, y, 0.0], abs=1e-12)
        assert sorted(m.body_inertia[w]) == pytest.approx(sorted([p.K, p.J, p.K]), rel=1e-12)
    assert list(m.dof_damping[6:]) == pytest.approx([p.c, p.c], rel=1e-12)
    assert list(m.actuator_gear[:, 0]) == [1.0, 1.0]
    assert not m.actuator_ctrllimited.any()
    assert m.opt.timestep == mjcf.TIMESTEP_S
    assert m.opt.cone == mj.mjtCone.mjCONE_ELLIPTIC
    committed = mj.MjModel.from_xml_path(str(ROOT / "generated" / "twddr_mujoco.xml"))  # loads as committed
    assert (committed.nq, committed.nv, committed.nu) == (m.nq, m.nv, m.nu) == (9, 8, 2)


# ------------------------------------------------------------------------- the state map
def test_state_map_round_trips_and_its_rates_are_the_derivatives_of_its_angles():
    """rolling_state(qpos_qvel(z)) = z to 1e-12; and theta', alpha', roll' from omega_B match a
    finite difference of the angles after one MuJoCo position integration (quaternion and
    body-frame angular velocity conventions), to 1e-6."""
    mj = _mujoco()
    rng = np.random.default_rng(3)
    m = mj.MjModel.from_xml_string(mjcf.mjcf_xml())
    for _ in range(20):
        z = [*rng.uniform(-2, 2, 2), rng.uniform(-3, 3), rng.uniform(-1.2, 1.2), *rng.uniform(-2, 2, 3)]
        qpos, qvel = contact._qpos_qvel(z, DEFAULT)
        got, roll = contact.rolling_state(qpos, qvel)
        assert got == pytest.approx(z, abs=1e-12)
        assert roll == pytest.approx([0.0, 0.0], abs=1e-12)
        # a rolled orientation too: perturb the angular velocity, integrate a small step
        qp = np.array(qpos)
        qv = np.array(qvel)
        qv[3:6] += rng.uniform(-1, 1, 3)
        h = 1e-7
        nxt = qp.copy()
        mj.mj_integratePos(m, nxt, qv, h)
        s0, r0 = contact.rolling_state(qp, qv)
        s1, r1 = contact.rolling_state(nxt, qv)
        assert (s1[2] - s0[2]) / h == pytest.approx(s0[5], abs=1e-5)  # theta'
        assert (s1[3] - s0[3]) / h == pytest.approx(s0[6], abs=1e-5)  # alpha'
        assert (r1[0] - r0[0]) / h == pytest.approx(r0[1], abs=1e-5)  # roll'


def test_contact_forces_carry_the_weight_and_accelerate_the_centre_of_mass():
    """At rest the tyres carry (m/2 + M) g each (1e-4: the soft contact still settles); under constant wheel torques the contact
    forces equal total mass x the centre of mass's acceleration (MuJoCo's own subtree velocity),
    to 1e-3 of the force: the extraction's signs and frames are right."""
    mj = _mujoco()
    cm = contact.ContactModel()
    cm.reset([0.0] * 7)  # upright rest: an equilibrium (unstable, but exact without a disturbance)
    m, d = cm.model, cm.data
    fc = np.zeros((2, 3))
    mj.mj_step(m, d, 200)
    cm.contacts(fc)
    assert fc[:, 2] == pytest.approx([(0.5 * DEFAULT.m + DEFAULT.M) * DEFAULT.g] * 2, rel=1e-4)
    cm.reset([0.0, 0.0, 0.0, 0.05, 0.0, 0.0, 0.0])
    vel, force = [], []
    for _ in range(200):
        d.ctrl[:] = [0.3, 0.2]
        mj.mj_step(m, d, 10)
        mj.mj_subtreeVel(m, d)
        cm.contacts(fc)
        vel.append(d.subtree_linvel[cm.body_id][:2].copy())
        force.append(fc.sum(axis=0)[:2].copy())
    acc = np.gradient(np.array(vel), 1e-3, axis=0) * m.body_subtreemass[cm.body_id]
    f = np.array(force)
    assert np.abs(acc[20:-1] - f[20:-1]).max() <= 1e-3 * np.abs(f[20:-1]).max() + 1e-6


# ---------------------------------------------------------------- agreement, closed loop
def _agreement(a, b):
    """Largest |difference| / range of each state over the common rows."""
    n = min(len(a.states), len(b.states))
    out = {}
    for i, name in enumerate(STATE_NAMES):
        rng = max(float(np.ptp(a.states[:n, i])), 1e-6)
        out[name] = float(np.abs(a.states[:n, i] - b.states[:n, i]).max()) / rng
    return out


def _cascade(s, velocity=True, yaw=True):
    return Cascade(s.gains, s.actuator, s.sample_time_s, velocity_loop=velocity, yaw_rate_loop=yaw)


@pytest.mark.parametrize("name, kw", [
    ("straight drive", dict(v_ref=0.5)),
    ("gentle turn", dict(v_ref=0.5, theta_dot_ref=0.5)),
])
def test_agrees_with_the_rolling_model_driving_without_slip(recommended, name, kw):
    _mujoco()
    a = simulate(RunSpec(_cascade(recommended), 5.0, **kw))
    b = simulate(RunSpec(_cascade(recommended), 5.0, plant="mujoco", **kw))
    assert not a.fell and not b.fell
    assert not a.slipped.any() and not b.slipped.any() and not b.lifted.any()
    frac = _agreement(a, b)
    assert max(frac.values()) <= AGREE, (name, frac)


@pytest.mark.parametrize("run_id, duration", [("7.1", None), ("7.4ccw", 12.0)])
def test_agrees_with_the_rolling_model_on_section7_runs_without_slip(recommended, run_id, duration):
    """7.1 (force impulses up to 50 N, which mu = 1 carries) and the first 12 s of 7.4ccw (the
    planner turning after a moving target)."""
    _mujoco()
    s = recommended if duration is None else recommended.replace(
        run_lengths=recommended.run_lengths.uniform(duration))
    sc = build_scenario(run_id, s)
    a = run_scenario(sc, s)
    b = run_scenario(sc, s, plant="mujoco")
    assert not a.fell and not b.fell
    assert not a.slipped.any() and not b.slipped.any() and not b.lifted.any()
    frac = _agreement(a, b)
    assert max(frac.values()) <= AGREE, frac
    m = compute_metrics(sc, b, s)
    assert m["plant"] == "mujoco"
    assert m["metrics"]["max_slip_speed_m_s"] < contact.SLIP_SPEED_M_S
    assert m["metrics"]["max_abs_roll_rad"] < 1e-3


def test_disagrees_where_the_rolling_model_flags_slip(recommended):
    """7.2 with the paper's 20 N m yaw impulses: the rolling model needs over 7 x the friction
    and keeps rolling; with contacts the wheels skid (measured slip > 1 m/s) and the
    yaw-rate error is over 5 x the rolling model's."""
    _mujoco()
    sc = build_scenario("7.2", recommended)
    a = run_scenario(sc, recommended)
    b = run_scenario(sc, recommended, plant="mujoco")
    ma = compute_metrics(sc, a, recommended)["metrics"]
    mb = compute_metrics(sc, b, recommended)["metrics"]
    assert ma["wheel_slipped"] and ma["max_traction_over_load"] > 1.0
    assert mb["wheel_slipped"] and mb["max_slip_speed_m_s"] > 1.0
    assert mb["max_abs_yaw_rate_error_rad_s"] > 5.0 * ma["max_abs_yaw_rate_error_rad_s"]
    assert max(_agreement(a, b).values()) > 10 * AGREE


# ------------------------------------------------------------------------------- the CLI
def test_cli_without_mujoco_says_how_to_install_it(tmp_path):
    out = tmp_path / "out"
    code = ("import sys; sys.modules['mujoco'] = None\n"
            "from twddr_gen.simulate.__main__ import main\n"
            f"sys.exit(main(['7.1', '--plant', 'mujoco', '--out', {str(out)!r}]))")
    res = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert res.returncode == 2
    lines = res.stderr.strip().splitlines()
    assert len(lines) == 1 and "mujoco" in lines[0] and "pip install '.[mujoco]'" in lines[0]
    assert not out.exists()


def test_cli_plant_mujoco_writes_the_contact_metrics(tmp_path):
    _mujoco()
    out = tmp_path / "out"
    res = subprocess.run([sys.executable, "-m", "twddr_gen.simulate", "7.1", "--profile", "recommended",
                          "--plant", "mujoco", "--duration", "1.5", "--out", str(out), "--quiet"],
                         capture_output=True, text=True)
    assert res.returncode == 0, res.stderr
    e = json.loads((out / "metrics.json").read_text())["7.1"]
    assert e["plant"] == "mujoco" and e["integrator"] == "mujoco" and not e["fell"]
    for key in ("max_slip_speed_m_s", "max_abs_roll_rad", "max_abs_alpha_rad", "wheel_slipped", "wheel_lifted",
                "min_normal_load_N", "max_traction_over_load"):
        assert key in e["metrics"], key
    assert math.isfinite(e["metrics"]["max_slip_speed_m_s"])
    assert "MuJoCo" in (out / "metrics.md").read_text()


# ----------------------------------------------------------------------- the study (robust)
def test_robust_study_passes_the_plant_to_every_run(tmp_path):
    """A one-run study of 7.2 with --plant mujoco: its rows carry the contact metrics (the
    wheels skid: measured slip > 1 m/s), the summary and the replay commands name the plant."""
    _mujoco()
    out = tmp_path / "study"
    res = subprocess.run([sys.executable, "-m", "twddr_gen.robust", "7.2", "--runs", "1", "--workers", "1",
                          "--profile", "recommended", "--uncertainty", "none", "--plant", "mujoco",
                          "--out", str(out), "--quiet"], capture_output=True, text=True)
    assert res.returncode == 0, res.stderr
    summary = json.loads((out / "summary.json").read_text())
    assert summary["study"]["plant"] == "mujoco"
    assert summary["7.2"]["valid_rate"] == 0.0
    assert summary["7.2"]["percentiles"]["max_slip_speed_m_s"]["p50"] > 1.0
    assert "--plant mujoco" in (out / "report.md").read_text()


def test_robust_without_mujoco_says_how_to_install_it(tmp_path):
    out = tmp_path / "study"
    code = ("import sys; sys.modules['mujoco'] = None\n"
            "from twddr_gen.robust.cli import main\n"
            f"sys.exit(main(['7.1', '--runs', '1', '--plant', 'mujoco', '--out', {str(out)!r}]))")
    res = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert res.returncode == 2
    assert len(res.stderr.strip().splitlines()) == 1 and "pip install '.[mujoco]'" in res.stderr
    assert not out.exists()


def test_cli_rejects_a_robot_mujoco_cannot_build(tmp_path):
    """A wheel with J > 2 K (no rigid wheel has it; the rolling model does not care) is one line
    naming the file and MuJoCo's reason, exit 2, nothing written."""
    _mujoco()
    robot = tmp_path / "robot.toml"
    robot.write_text("J = 0.02\n")
    out = tmp_path / "out"
    res = subprocess.run([sys.executable, "-m", "twddr_gen.simulate", "7.1", "--plant", "mujoco", "--params",
                          str(robot), "--out", str(out)], capture_output=True, text=True)
    assert res.returncode == 2
    err = [ln for ln in res.stderr.strip().splitlines() if "error" in ln]
    assert len(err) == 1 and str(robot) in err[0] and "inertia" in err[0]
    assert not out.exists()


# --------------------------------------------------------------------------- DC motors
#: The example motor robot's 16:1 design (README "DC motors"), test-local: filters 5 ms.
MOTOR_GAINS = LoopGains(pitch=PIDGains(3.5165, 0.56728, 0.44392, 0.005),
                        velocity=PIDGains(0.093191, 1.8652e-08, 0.0025693, 0.005),
                        yaw_rate=PIDGains(0.12701, 0.70089, 0.0, 0.005))
#: Motor robot against the derived motor model: each state within 1 % of its range. The
#: armature approximation alone (the exact rotor against MuJoCo's n_g^2 J_m, both on the
#: rolling model) moves 7.1 by 0.47 % of alpha's range; the plant's own error is about 0.2 %.
MOTOR_AGREE = 0.01
#: The same robot against the derived model with the armature's kinetic energy (see
#: _armature_equivalent): the plant's own error only, as for the torque robot (0.38 % in 7.1
#: of the recommended profile); 0.3 % measured, 0.5 % allowed.
ARMATURE_AGREE = 0.005


@pytest.fixture(scope="module")
def motor_robot():
    params, motor, _ = load_robot(str(resources.files("twddr_gen").joinpath(EXAMPLE_ROBOT)))
    assert motor is not None
    return params, motor


@pytest.fixture(scope="module")
def motor_settings(recommended):
    return recommended.replace(gains=MOTOR_GAINS)


def _armature_equivalent(params, motor):
    r"""The derived motor model's robot whose kinetic energy is MuJoCo's armature approximation.

    The rotor's exact energy J_m (a' + n_g w)^2 / 2 (w = gamma' - alpha') against the armature's
    n_g^2 J_m w^2 / 2: a rotor J_m' = n_g J_m / (n_g - 1), a wheel J' = J - n_g^2 J_m / (n_g - 1)
    and a body I_y' = I_y + n_g J_m give the same coefficients of w^2, a' w and a'^2 as the
    wheel J, the body I_y and the armature (the mjcf module docstring has the terms).
    """
    ng, jm = motor.n_g, motor.J_m
    return (params.replace(J=params.J - ng ** 2 * jm / (ng - 1.0), I_y=params.I_y + ng * jm),
            dataclasses.replace(motor, J_m=ng * jm / (ng - 1.0)))


def _current_agreement(a, b):
    """Largest |difference| of the currents over the range of the rolling run's currents."""
    n = min(len(a.inputs), len(b.inputs))
    ca, cb = a.extras["currents"][:n], b.extras["currents"][:n]
    return float(np.abs(ca - cb).max()) / float(np.ptp(ca))


def test_motor_model_has_the_armature_and_the_motor_law(motor_robot):
    """With a Motor: hinge armature n_g^2 J_m, damping c; the actuator's force at a voltage and a
    hinge rate is n_g K_t (V - K_b n_g w) / R_a (MuJoCo's own evaluation, rtol 1e-12)."""
    mj = _mujoco()
    params, motor = motor_robot
    assert mjcf.mjcf_xml(params) == mjcf.mjcf_xml(params, motor=None)
    pm = contact.ContactModel(params, motor=motor)
    mm, d = pm.model, pm.data
    for j in mjcf.JOINTS:
        jid = mj.mj_name2id(mm, mj.mjtObj.mjOBJ_JOINT, j)
        dof = mm.jnt_dofadr[jid]
        assert mm.dof_armature[dof] == pytest.approx(motor.n_g ** 2 * motor.J_m, rel=1e-12)
        assert mm.dof_damping[dof] == pytest.approx(params.c, rel=1e-12)
    assert [mj.mj_id2name(mm, mj.mjtObj.mjOBJ_ACTUATOR, i) for i in range(mm.nu)] == list(mjcf.MOTOR_ACTUATORS)
    pm.reset([0.0] * 7)
    rng = np.random.default_rng(7)
    for _ in range(20):
        volts, rates = rng.uniform(-motor.V_max, motor.V_max, 2), rng.uniform(-30.0, 30.0, 2)
        d.ctrl[:] = volts
        d.qvel[list(pm.hinge_dofs)] = rates
        mj.mj_forward(mm, d)
        law = motor.n_g * motor.K_t * (volts - motor.K_b * motor.n_g * rates) / motor.R_a
        np.testing.assert_allclose(d.actuator_force, law, rtol=1e-12, atol=1e-12)


@pytest.mark.parametrize("run_id", ["straight", "7.1"])
def test_motor_robot_agrees_with_the_derived_motor_model_without_slip(motor_robot, motor_settings, run_id):
    """A straight drive at 0.5 m/s (5 s) and 7.1 (its 50 N impulses, velocity loop closed):
    nothing slips or lifts; every state within MOTOR_AGREE of its range, the currents within
    1 % of theirs; the same largest voltage and current to 1 %."""
    _mujoco()
    params, motor = motor_robot
    s = motor_settings
    if run_id == "straight":
        def run(plant):
            return simulate(RunSpec(_cascade(s), 5.0, params, v_ref=0.5, motor=motor, plant=plant))
        a, b = run("rolling"), run("mujoco")
    else:
        sc = build_scenario("7.1", s)
        a = run_scenario(sc, s, params, motor=motor)
        b = run_scenario(sc, s, params, motor=motor, plant="mujoco")
    assert not a.fell and not b.fell
    assert not a.slipped.any() and not b.slipped.any() and not b.lifted.any()
    frac = _agreement(a, b)
    assert max(frac.values()) <= MOTOR_AGREE, frac
    assert _current_agreement(a, b) <= 0.01
    for key in ("voltages", "currents"):
        assert np.abs(b.extras[key]).max() == pytest.approx(np.abs(a.extras[key]).max(), rel=0.01), key
    assert np.abs(b.extras["voltages"]).max() <= motor.V_max


def test_armature_approximation_is_the_whole_difference(motor_robot, motor_settings):
    """7.1: MuJoCo agrees with the derived model of the armature-equivalent robot
    (_armature_equivalent) within ARMATURE_AGREE, as the torque robot does, and with J_m = 0 (no
    rotor: nothing is approximated) within the same; against the exact rotor it differs by more
    (the dropped J_m alpha'^2/2 + J_m n_g alpha' (gamma' - alpha'), 0.47 % of alpha's range)."""
    _mujoco()
    params, motor = motor_robot
    s = motor_settings
    sc = build_scenario("7.1", s)
    mujoco_run = run_scenario(sc, s, params, motor=motor, plant="mujoco")
    p_eq, m_eq = _armature_equivalent(params, motor)
    eq = _agreement(run_scenario(sc, s, p_eq, motor=m_eq), mujoco_run)
    assert max(eq.values()) <= ARMATURE_AGREE, eq
    exact = _agreement(run_scenario(sc, s, params, motor=motor), mujoco_run)
    assert max(exact.values()) > 2.0 * max(eq.values()), (exact, eq)
    no_rotor = dataclasses.replace(motor, J_m=0.0)
    zero = _agreement(run_scenario(sc, s, params, motor=no_rotor),
                      run_scenario(sc, s, params, motor=no_rotor, plant="mujoco"))
    assert max(zero.values()) <= ARMATURE_AGREE, zero


def test_cli_plant_mujoco_drives_a_motor_robot(tmp_path):
    """simulate --plant mujoco with the example motor robot: exit 0, voltage and current metrics."""
    _mujoco()
    out = tmp_path / "out"
    robot = resources.files("twddr_gen").joinpath(EXAMPLE_ROBOT)
    res = subprocess.run([sys.executable, "-m", "twddr_gen.simulate", "7.1", "--profile", "recommended",
                          "--params", str(robot), "--plant", "mujoco", "--duration", "1.5", "--out", str(out),
                          "--quiet"], capture_output=True, text=True)
    assert res.returncode == 0, res.stderr
    e = json.loads((out / "metrics.json").read_text())["7.1"]
    assert e["plant"] == "mujoco"
    for key in ("max_voltage_V", "max_current_A", "max_slip_speed_m_s"):
        assert math.isfinite(e["metrics"][key]), key
    assert 0.0 < e["metrics"]["max_voltage_V"] <= 24.0


def test_robust_study_drives_a_motor_robot_on_either_plant(tmp_path):
    """robust --params MOTOR_ROBOT --plant mujoco: every run through the motors (the rows carry the
    voltage metric, at most V_max), the summary names the motor, the replay names the robot file;
    a sampled robot's file keeps the [motor] table (read back by load_robot)."""
    _mujoco()
    robot = str(resources.files("twddr_gen").joinpath(EXAMPLE_ROBOT))
    out = tmp_path / "study"
    res = subprocess.run([sys.executable, "-m", "twddr_gen.robust", "7.1", "--runs", "1", "--workers", "1",
                          "--profile", "recommended", "--uncertainty", "none", "--plant", "mujoco",
                          "--params", robot, "--out", str(out), "--quiet"], capture_output=True, text=True)
    assert res.returncode == 0, res.stderr
    summary = json.loads((out / "summary.json").read_text())
    params, motor = load_robot(robot)[:2]
    assert summary["study"]["motor"] == motor.as_dict()
    assert 0.0 < summary["7.1"]["percentiles"]["max_voltage_V"]["p50"] <= motor.V_max
    assert f"--params {robot} --plant mujoco" in (out / "report.md").read_text()
    sampled = tmp_path / "sampled.toml"
    sampled.write_text(_params_toml(params.replace(m=3.0), motor))
    again = load_robot(sampled)
    assert again[0].m == 3.0 and again[1] == motor

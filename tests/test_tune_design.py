"""Design (twddr_gen.linear.design): targets, Table 1's verdict, a perturbed robot."""

from __future__ import annotations

import math
from dataclasses import replace

import control as ct
import numpy as np
import pytest

from twddr_gen import model
from twddr_gen.config.gains import TABLE1
from twddr_gen.controllers.cascade import PITCH_SIGN, VELOCITY_SIGN, YAW_RATE_SIGN, LoopGains
from twddr_gen.params import DEFAULT, load_params
from twddr_gen.config.targets import Targets
from twddr_gen.controllers.pid import PIDGains
from twddr_gen.linear import design as dsg
from twddr_gen.linear.design import analyse_gains, design_gains


def test_targets_validation_and_defaults():
    t = Targets()
    assert (t.pm_deg, t.gm_db, t.ms, t.crossover_ratio, t.pitch_settling_s) == (45.0, 6.0, 2.0, 5.0, 1.0)
    assert t.crossover_limit == pytest.approx(math.pi / (10 * 1e-3))
    tight = t.tightened(0.01)
    assert tight.pm_deg > t.pm_deg and tight.ms < t.ms and tight.pitch_settling_s < t.pitch_settling_s
    for bad in (dict(pm_deg=-1.0), dict(ms=0.5), dict(gm_db=float("nan")), dict(sample_time_s=0.0)):
        with pytest.raises(ValueError) as err:
            Targets(**bad)
        assert "\n" not in str(err.value) and next(iter(bad)) in str(err.value)


def test_table1_verdict_on_the_model():
    # what Table 1's gains do on the derived model (reported in out/tune/report.md)
    (ap, av, ay), checks = analyse_gains(TABLE1)
    by = {(c.loop, c.name): c for c in checks}
    assert ap.stable and by[("pitch", "phase margin")].ok
    assert not by[("pitch", "pitch settling")].ok  # 1.39 s > 1 s
    assert ap.step.settling_time == pytest.approx(1.39, abs=0.01)
    assert not av.stable and not by[("velocity", "stable")].ok
    assert ay.stable and not by[("yaw_rate", "sampled stability")].ok


def _assert_margins_are_python_controls(params, loops, targets, at_zero=False):
    """Each loop's sampled margins against python-control alone on a Pade-delayed loop built in
    this file from model.linear_system() (:func:`_pade_margins`). Tolerances: PM 0.05 deg, GM
    and Ms 0.1 % (the 6th-order Pade approximant is exact to 1e-9 rad below pi/T_s; the slack
    is for the roots of the 10th-order polynomials stability_margins solves). ``loops``:
    (loop name, gains, analysis) triples. ``at_zero``: a gain-reduction margin the toolkit finds
    exactly at w = 0 (where the pitch plant's zero at the origin meets the integrator, L(0) is
    finite and negative) and python-control's stability_margins does not report is not compared."""
    gains = LoopGains(*(g for _, g, _ in loops))
    ref = _pade_margins(params, gains, targets)
    for name, _, analysis in loops:
        pm, gm_up, gm_down, ms = ref[name]
        m = analysis.margins_sampled
        assert m.pm == pytest.approx(pm, abs=0.05), name
        assert m.ms == pytest.approx(ms, rel=1e-3), name
        assert (m.gm_up == gm_up == math.inf) or m.gm_up == pytest.approx(gm_up, rel=1e-3), name
        down = m.gm_down
        if at_zero and down is not None and m.w_gm_down == 0.0 and gm_down is None:
            down = None  # the w = 0 crossing the toolkit reads off L(0); stability_margins finds none there
        assert (down is None and gm_down is None) or down == pytest.approx(gm_down, rel=1e-3), name
    return ref


def test_margins_of_shipped_gains_are_python_controls():
    """The fast tier's sibling of the perturbed-robot design below: the recommended profile's
    shipped gains on Table 1's robot, analysed by the toolkit (refined margins of the sampled
    loop), against python-control alone on the Pade-delayed loops, at the same tolerances."""
    from twddr_gen.config.profiles import load_profile
    gains = load_profile("recommended").settings.gains
    targets = Targets()
    analyses, _ = analyse_gains(gains, DEFAULT, targets)
    ref = _assert_margins_are_python_controls(DEFAULT, [(a.loop.name, getattr(gains, a.loop.name), a)
                                                        for a in analyses], targets, at_zero=True)
    assert all(ref[name][0] > 30.0 for name in ("pitch", "velocity", "yaw_rate"))  # a real margin, not 0


@pytest.mark.slow
def test_perturbed_robot_meets_targets_or_says_which_not(tmp_path):
    # a heavier robot with a higher centre of mass, from a user's file (L x 1.5, m x 2)
    path = tmp_path / "robot.toml"
    path.write_text(f"L = {DEFAULT.L * 1.5!r}\nm = {DEFAULT.m * 2!r}\n")
    params, defaulted = load_params(path)
    assert params.L == pytest.approx(0.58425) and "L" not in defaulted
    targets = Targets()
    d = design_gains(params, targets, TABLE1)
    if d.met:
        ref = _assert_margins_are_python_controls(params, [(dl.loop, dl.gains, dl.analysis) for dl in d.loops],
                                                  targets)
        for dl in d.loops:
            pm, gm_up, gm_down, ms = ref[dl.loop]
            # the targets hold on python-control's own numbers
            assert pm >= targets.pm_deg and ms <= targets.ms, dl.loop
            assert gm_up == math.inf or 20 * math.log10(gm_up) >= targets.gm_db, dl.loop
            assert gm_down is None or 20 * math.log10(gm_down) <= -targets.gm_db, dl.loop
        assert d.velocity.analysis.internally_stable
    else:  # a clear statement of each failed target with its value
        for c in d.failures():
            assert c.text and any(ch.isdigit() for ch in c.text) and c.violation > 0
        pytest.fail("the design did not meet every target on the perturbed robot: "
                    + "; ".join(f"{c.loop} {c.text}" for c in d.failures()))


# ------------------------------------------------------------ independent margin check
def _pade_margins(params, gains, targets):
    """Margins of the designed loops by python-control alone on a Pade-delayed loop.

    Built here from ``model.linear_system()`` (not from linear/loops.py or linear/pid.py):
    the balance states (alpha, v, alpha_dot) driven by u = tau_L + tau_R (tau_L = tau_R = u/2),
    the yaw-rate state by phi = tau_R - tau_L, the PID of eq. (68) written out as transfer
    functions, the half-sample delay as a 6th-order Pade approximant (phase error < 1e-9 rad
    below the Nyquist frequency pi/T_s), and ``control.stability_margins`` for the margins.
    Returns {loop: (pm_deg, gm_up, gm_down or None, ms)}; crossings above pi/T_s are left out
    (the delay model of sampling ends there) and a crossing below 1e-3 rad/s counts as the
    w = 0 crossing (the rounding residue of the pitch plant's zero at the origin).
    """
    sys = model.linear_system(params)
    st, ins = list(sys.state_labels), list(sys.input_labels)
    bal = [st.index(n) for n in ("alpha", "v", "alpha_dot")]
    i_l, i_r = ins.index("tau_L"), ins.index("tau_R")
    A = sys.A[np.ix_(bal, bal)]
    b_u = 0.5 * (sys.B[bal, i_l] + sys.B[bal, i_r]).reshape(3, 1)
    k = st.index("theta_dot")
    a_y, b_y = sys.A[k:k + 1, k:k + 1], 0.5 * (sys.B[k, i_r] - sys.B[k, i_l]) * np.ones((1, 1))
    pade = ct.tf(*ct.pade(targets.sample_time_s / 2.0, 6))

    def pid(g):  # C(s) = Kp + Ki/s + Kd s/(Tf s + 1), and the set-point path b Kp + Ki/s
        s = ct.tf("s")
        return g.kp + g.ki / s + g.kd * s / (g.derivative_filter_s * s + 1), g.setpoint_weight * g.kp + g.ki / s

    def margins(L):
        w_nyq = math.pi / targets.sample_time_s
        gm, pm, sm, wpc, wgc, wms = (np.atleast_1d(x) for x in ct.stability_margins(L, returnall=True))
        # a phase crossing where |L| > 1e9 is the integrators' limit at s -> 0 (round-off of a
        # cancelled origin pair puts one there), not a margin: the toolkit reports none either
        keep = (wpc < w_nyq) & (gm > 1e-9)
        gm, wpc = gm[keep], wpc[keep]
        pm = pm[wgc < w_nyq]
        up = gm[gm > 1.0]
        down = gm[gm < 1.0]
        return (float(np.min(pm)), float(np.min(up)) if up.size else math.inf,
                float(np.max(down)) if down.size else None, float(1.0 / np.min(sm)))

    out = {}
    c_alpha, cr_alpha = pid(gains.pitch)
    p_alpha = ct.ss(A, b_u, [[1.0, 0.0, 0.0]], [[0.0]])
    out["pitch"] = margins(ct.minreal(PITCH_SIGN * c_alpha * ct.tf(p_alpha) * pade, verbose=False))
    # v/alpha_ref with the pitch loop closed: u = sigma (Cr alpha_ref - C alpha)
    p_bal = ct.ss(A, b_u, [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0]], [[0.0], [0.0]], inputs=["u"], outputs=["alpha", "v"])
    cy = ct.tf2ss(PITCH_SIGN * c_alpha, inputs="alpha", outputs="uy")
    cr = ct.tf2ss(PITCH_SIGN * cr_alpha, inputs="alpha_ref", outputs="ur")
    junction = ct.summing_junction(inputs=["ur", "-uy"], output="u")
    g_v = ct.interconnect([p_bal, cy, cr, junction], inplist=["alpha_ref"], outlist=["v"])
    c_v, _ = pid(gains.velocity)
    out["velocity"] = margins(ct.minreal(VELOCITY_SIGN * c_v * ct.tf(ct.ss(g_v)) * pade, verbose=False))
    c_y, _ = pid(gains.yaw_rate)
    out["yaw_rate"] = margins(ct.minreal(YAW_RATE_SIGN * c_y * ct.tf(ct.ss(a_y, b_y, 1.0, 0.0)) * pade,
                                         verbose=False))
    return out


def test_models_evaluated_in_a_worker_process_give_this_processs_parts():
    """A robust design's models evaluated through worker processes (design._Spread, the
    tuner's ``--workers``) give the parts this process computes, exactly (repr of every
    cost, violation, metric and margin, bit for bit): the design cannot depend on the
    number of workers. Three models (nominal, heavier, lighter with a lower c), the
    committed-style gains and an unstable pitch candidate, every loop."""
    tight = Targets().tightened(0.01)
    robots = [DEFAULT, replace(DEFAULT, m=DEFAULT.m * 1.2), replace(DEFAULT, m=DEFAULT.m * 0.8, c=0.4)]
    here = [dsg._Evaluator(p, tight) for p in robots]
    pitch = PIDGains(344.2, 1823.0, 0.0, tight.derivative_filter_s)
    unstable = PIDGains(1.0, 1.0, 0.0, tight.derivative_filter_s)
    velocity = PIDGains(0.1237, 0.07462, 0.002983, tight.derivative_filter_s)
    yaw = PIDGains(0.001458, 8.503, 0.01593, tight.derivative_filter_s)
    cases = [("pitch", (pitch, tight.crossover_limit)), ("pitch", (unstable, tight.crossover_limit)),
             ("velocity", (pitch, velocity)), ("velocity", (unstable, velocity)), ("yaw", (yaw,))]
    spread = dsg._Spread(2)
    try:
        for kind, args in cases:
            local = dsg._parts_of(here, kind, args)
            remote = spread.parts(here, kind, args)
            assert [repr(p) for p in remote] == [repr(p) for p in local], kind
        assert any(p.unstable for p in dsg._parts_of(here, "pitch", (unstable, tight.crossover_limit)))
    finally:
        spread.close()
    # the full checks of a gain set on each model (check_models), in worker processes and here
    gains = LoopGains(pitch, velocity, yaw)
    labelled = [(f"robot {i}", p) for i, p in enumerate(robots)]
    assert repr(dsg.check_models(gains, labelled, workers=2)) == repr(dsg.check_models(gains, labelled))

"""Loop analysis (twddr_gen.linear.analysis) against python-control and textbook answers."""

from __future__ import annotations

import math

import control as ct
import numpy as np
import pytest
from scipy.linalg import expm

from twddr_gen.linear import loops
from twddr_gen.config.gains import TABLE1
from twddr_gen.controllers.pid import PID, PIDGains
from twddr_gen.linear.analysis import analyse_loop
from twddr_gen.linear.margins import frequency_grid, loop_margins
from twddr_gen.linear.pid import pid_transfer_function, sampled_pid
from twddr_gen.linear.response import StepMetrics, modal_step, step_metrics
from twddr_gen.linear.sampled import sampled_closed_loop, zoh_matrices
from twddr_gen.linear.transfer import origin_order, transfer_function


def _toy_loop(A, B, sign=1.0) -> loops.Loop:
    plant = ct.ss(A, B, [[1.0] + [0.0] * (np.atleast_2d(A).shape[0] - 1)], [[0.0]], inputs=["c"], outputs=["y"])
    return loops.Loop("toy", plant, sign, "r", "y", "c", "1", "1")


def test_textbook_margins_agree_with_control():
    # L = 1/(s(s+1)(s+2)): GM = 6 (15.56 dB) at sqrt(2) rad/s (textbook); the rest against
    # control.stability_margins. Tolerance 1e-9 (both refine roots to machine precision).
    L = ct.tf([1.0], [1.0, 3.0, 2.0, 0.0])
    m = loop_margins(L)
    assert m.gm_up == pytest.approx(6.0, rel=1e-9)
    assert m.gm_up_db == pytest.approx(20 * math.log10(6.0), rel=1e-9)
    assert m.w_gm_up == pytest.approx(math.sqrt(2.0), rel=1e-9)
    assert m.gm_down is None
    gm, pm, sm, wpc, wgc, wms = ct.stability_margins(ct.tf([1.0], [1.0, 3.0, 2.0, 0.0]))
    assert m.gm_up == pytest.approx(gm, rel=1e-9) and m.pm == pytest.approx(pm, rel=1e-9)
    assert m.w_pm == pytest.approx(wgc, rel=1e-9) and m.ms == pytest.approx(1.0 / sm, rel=1e-7)
    assert m.w_ms == pytest.approx(wms, rel=1e-5)
    # the fast (interpolating) path used inside the optimizer: 0.1 deg, 0.5 %
    f = loop_margins(L, frequency_grid(L, 40), refine=False)
    assert abs(f.pm - m.pm) < 0.1 and f.gm_up == pytest.approx(m.gm_up, rel=5e-3)
    assert f.ms == pytest.approx(m.ms, rel=5e-3)


def test_unstable_plant_gain_reduction_margin():
    # G = 1/(s - 1), PI 2 + 1/s: L = (2s + 1)/(s(s - 1)). Closed loop s^2 + (2k - 1)s + k:
    # stable iff k > 1/2, so the margin is a gain *reduction* to 0.5 (-6.02 dB) at 1/sqrt(2).
    loop = _toy_loop([[1.0]], [[1.0]])
    a = analyse_loop(loop, PIDGains(2.0, 1.0, 0.0))
    assert a.stable and a.open_loop_rhp == 1 and a.nyquist_count == -1
    m = a.margins
    assert m.gm_down == pytest.approx(0.5, rel=1e-9) and m.w_gm_down == pytest.approx(1 / math.sqrt(2), rel=1e-9)
    assert m.gm_up == math.inf
    gm, pm, *_ = ct.stability_margins(a.loop_tf)
    assert gm == pytest.approx(m.gm_down, rel=1e-9) and pm == pytest.approx(m.pm, rel=1e-9)
    assert np.allclose(np.sort_complex(a.poles), np.sort_complex(np.roots([1, 1, 1])), atol=1e-9)
    # below the margin (k = 0.2 of the gains): unstable, and the Nyquist count says so
    b = analyse_loop(loop, PIDGains(0.4, 0.2, 0.0))
    assert not b.stable and b.step is None
    assert b.nyquist_count + b.open_loop_rhp == int(np.sum(b.poles.real > 0)) == 2


def test_step_metrics_agree_with_step_info():
    # identical definitions: same data, same numbers (1e-12)
    T = ct.feedback(ct.tf([1.0], [1.0, 3.0, 2.0, 0.0]), 1)
    t = np.linspace(0, 30, 3001)
    resp = ct.step_response(T, t)
    info = ct.step_info(resp.outputs, t, yfinal=1.0)
    mine = step_metrics(t, resp.outputs, 1.0)
    assert mine == StepMetrics(info["RiseTime"], info["SettlingTime"], info["Overshoot"], info["Undershoot"], 1.0,
                               info["Peak"])
    # the modal step response used in the optimizer matches control.step_response (1e-9)
    ss = ct.ss(T)
    y, yf = modal_step(ss.A, ss.B, ss.C, ss.D, t)
    assert np.allclose(y[0], resp.outputs, atol=1e-9) and yf[0] == pytest.approx(1.0, rel=1e-12)


def test_analysis_step_uses_step_info():
    # analyse_loop's metrics come from control.step_info; its plotted response agrees (grid 1e-3 s)
    a = analyse_loop(loops.yaw_rate_loop(), PIDGains(3.0, 1000.0, 0.0))
    sm = step_metrics(a.step_time, a.step_output, a.step.final_value)
    assert a.step.settling_time == pytest.approx(sm.settling_time, abs=2 * (a.step_time[1] - a.step_time[0]))
    assert a.step.overshoot == pytest.approx(sm.overshoot, abs=0.05)


def test_pitch_table1_nyquist_and_hidden_drift():
    # one open-loop RHP pole, one counter-clockwise encirclement; the integrator-zero pair at
    # s = 0 is cancelled exactly and shows up as a hidden mode; GM down equals control's value
    lp = loops.pitch_loop()
    a = analyse_loop(lp, TABLE1.pitch)
    assert a.stable and not a.internally_stable
    assert a.open_loop_rhp == 1 and a.nyquist_count == -1
    assert origin_order(a.L) == 0 and np.min(np.abs(a.L.poles())) > 1.0 and np.min(np.abs(a.L.zeros())) > 1.0
    assert a.hidden_modes.size == 1 and abs(a.hidden_modes[0]) < 1e-9
    gm, *_ = ct.stability_margins(a.loop_tf, returnall=True)
    assert a.margins.gm_down == pytest.approx(gm[0], rel=1e-9)
    assert a.margins.w_gm_down == 0.0 and a.margins.gm_up == math.inf
    # the naive product keeps the residue PITFALLS.md warns about: a pole at 0 next to a zero ~1e-12
    naive = pid_transfer_function(TABLE1.pitch) * ct.tf(lp.signed_plant)
    assert np.min(np.abs(ct.poles(naive))) == 0.0 and 0 < np.min(np.abs(ct.zeros(naive))) < 1e-9


def test_python_control_minreal_keeps_the_origin_residue():
    # Why linear.transfer exists: TransferFunction.minreal's tolerance near the origin is
    # 1000 eps (absolute), so the pair survives, and stability_margins then puts the w = 0
    # crossing of the pitch loop at a few micro-rad/s. On the exact transfer function of
    # linear.transfer both python-control and linear.margins report it where it is.
    lp = loops.pitch_loop()
    naive = (pid_transfer_function(TABLE1.pitch) * ct.tf(lp.signed_plant)).minreal()
    assert np.min(np.abs(ct.poles(naive))) == 0.0 and 0 < np.min(np.abs(ct.zeros(naive))) < 1e-9
    _, _, _, wpc_naive, _, _ = ct.stability_margins(naive, returnall=True)
    assert 0.0 < np.min(wpc_naive) < 1e-3
    a = analyse_loop(lp, TABLE1.pitch)
    gm, pm, sm, wpc, wgc, wms = ct.stability_margins(a.L, returnall=True)
    assert np.min(wpc) == 0.0 and a.margins.w_gm_down == 0.0
    assert a.margins.gm_down == pytest.approx(gm[np.argmin(wpc)], rel=1e-9)
    assert a.margins.pm == pytest.approx(np.min(pm), rel=1e-9)
    assert a.margins.ms == pytest.approx(1.0 / np.min(sm), rel=1e-7)


def test_table1_velocity_unstable_and_yaw_sampled_unstable():
    av = analyse_loop(loops.velocity_loop(TABLE1.pitch), TABLE1.velocity)
    assert not av.stable and np.sum(av.poles.real > 0) == 2
    ay = analyse_loop(loops.yaw_rate_loop(), TABLE1.yaw_rate)
    assert ay.stable and ay.sampled_radius > 1.0
    assert ay.margins.crossover > 1e4  # K_D / T_f = 200 N m s/rad of high-frequency gain


def test_velocity_loop_internal_stability_includes_the_drift():
    av = analyse_loop(loops.velocity_loop(TABLE1.pitch), PIDGains(0.1, 0.1, 1e-4))
    assert av.stable and av.internally_stable and av.hidden_modes.size == 0


def test_transfer_function_matches_frequency_response():
    P = loops.velocity_loop(TABLE1.pitch).plant
    Z = transfer_function(P)
    assert origin_order(Z) == 1  # the drift mode becomes the velocity plant's integrator
    for w in (1e-2, 1.0, 4.17, 300.0):
        s = 1j * w
        ref = (P.C @ np.linalg.solve(s * np.eye(P.nstates) - P.A, P.B))[0, 0]
        assert abs(complex(Z(s)) - ref) <= 1e-8 * abs(ref)


def test_sampled_closed_loop_replays_pid_class():
    # the linear sampled model equals pid.PID driving the zero-order-hold plant (1e-9)
    for loop, chain in ((loops.yaw_rate_loop(), [(PIDGains(3.0, 900.0, 0.002), loops.YAW_RATE_SIGN)]),
                        (loops.velocity_loop(TABLE1.pitch), [(PIDGains(0.1, 0.1, 1e-3), loops.VELOCITY_SIGN),
                                                            (TABLE1.pitch, loops.PITCH_SIGN)])):
        ts = 1e-3
        if loop.inner_plant is not None:
            P = loop.inner_plant
            meas = [P.C[1], P.C[0]]
        else:
            P = loop.plant
            meas = [P.C[0]]
        Phi, Gam = sampled_closed_loop(P.A, P.B, meas, chain, ts)
        # the same loop joined by control.interconnect from the discrete systems (1e-12)
        Pd = ct.sample_system(ct.ss(P.A, P.B, np.vstack(meas), 0, inputs=["u"],
                                    outputs=[f"y{j}" for j in range(len(meas))], name="plant"), ts, "zoh")
        names = ["r"] + [f"c{j}" for j in range(len(chain) - 1)] + ["u"]
        blocks = [sampled_pid(g, ts, sign, names[j], f"y{j}", names[j + 1], name=f"pid{j}")
                  for j, (g, sign) in enumerate(chain)]
        cl = ct.interconnect([Pd, *blocks], inplist=["r"], outlist=["y0"], inputs=["r"], outputs=["y0"])
        ref_eigs = np.sort_complex(np.linalg.eigvals(cl.A))
        assert np.allclose(np.sort_complex(np.linalg.eigvals(Phi)), ref_eigs, atol=1e-9)
        Ad_ref, _ = zoh_matrices(P.A, P.B, ts)
        n = P.nstates
        M = np.zeros((n + 1, n + 1))
        M[:n, :n], M[:n, n:] = P.A, P.B
        E = expm(M * ts)
        Ad, Bd = E[:n, :n], E[:n, n:]
        assert np.allclose(Ad_ref, Ad, rtol=1e-12, atol=1e-14)
        pids = [PID(g, ts) for g, _ in chain]
        x = np.zeros(n)
        z = np.zeros(Phi.shape[0])
        r = 0.3
        for _ in range(400):
            cmd = r
            for (g, sign), pid, c in zip(chain, pids, meas):
                cmd = sign * pid.update(cmd, float(c @ x))
            x = Ad @ x + Bd[:, 0] * cmd
            z = Phi @ z + Gam * r
            assert np.allclose(z[:n], x, rtol=1e-9, atol=1e-12)

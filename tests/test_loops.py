"""Loop plants of paper Fig. 9 (twddr_gen.linear.loops): signs from the model, structure, PID blocks."""

from __future__ import annotations

import control as ct
import numpy as np
import pytest

from twddr_gen import model
from twddr_gen.linear import loops
from twddr_gen.config.gains import TABLE1
from twddr_gen.controllers.pid import PIDGains
from twddr_gen.linear.pid import pid_2dof_transfer_functions, pid_matrices, pid_state_space, pid_transfer_function


def _cl_poles(loop: loops.Loop, gains: PIDGains, sign: float) -> np.ndarray:
    A, *_ = loops.closed_loop_matrices(loop.plant.A, loop.plant.B, loop.plant.C, gains, sign)
    return np.linalg.eigvals(A)


def test_command_columns_are_half_sum_and_half_difference():
    # exact: u = tau_L + tau_R, phi = tau_R - tau_L (docs/conventions.md)
    A, B = model.linear_matrices()
    A2, Bc = loops.command_matrices()
    assert np.array_equal(A, A2)
    assert np.array_equal(Bc[:, 0], 0.5 * (B[:, 0] + B[:, 1]))
    assert np.array_equal(Bc[:, 1], 0.5 * (B[:, 1] - B[:, 0]))


def test_pitch_sign_from_the_model():
    # positive u pitches the body backwards, so the pitch feedback needs sign -1
    _, Bc = loops.command_matrices()
    assert Bc[model.STATES.index("alpha_dot"), 0] < 0.0
    assert loops.PITCH_SIGN == np.sign(Bc[model.STATES.index("alpha_dot"), 0])
    # Table 1's PID with the loop sign stabilizes the open-loop unstable pitch plant; the other
    # sign cannot. A PD alone cannot for either sign: alpha/u has a zero at s = 0, so the
    # closed-loop polynomial keeps the plant's negative constant term (integral action is needed).
    lp = loops.pitch_loop()
    assert np.sum(np.linalg.eigvals(lp.plant.A).real > 0) == 1, "the pitch plant should have one unstable pole"
    assert np.max(_cl_poles(lp, TABLE1.pitch, loops.PITCH_SIGN).real) < 1e-9  # hidden drift mode at 0
    assert np.max(_cl_poles(lp, TABLE1.pitch, -loops.PITCH_SIGN).real) > 1.0
    for sign in (1.0, -1.0):
        assert np.max(_cl_poles(lp, PIDGains(250.0, 0.0, 31.7), sign).real) > 0.0


def test_velocity_sign_from_the_model():
    # with the pitch loop closed, v/alpha_ref integrates with a positive low-frequency gain
    lv = loops.velocity_loop(TABLE1.pitch)
    P = lv.plant
    for w in (1e-4, 1e-3):
        s = 1j * w
        g = (P.C @ np.linalg.solve(s * np.eye(P.nstates) - P.A, P.B) + P.D)[0, 0]
        assert abs((s * g).imag) < 1e-3 * abs(s * g)
        assert (s * g).real * loops.VELOCITY_SIGN > 0.0
    # a small proportional velocity gain closes a stable loop with the sign, not without
    small = PIDGains(0.01, 0.0, 0.0)
    assert np.max(_cl_poles(lv, small, loops.VELOCITY_SIGN).real) < 0.0
    assert np.max(_cl_poles(lv, small, -loops.VELOCITY_SIGN).real) > 0.0


def test_yaw_rate_sign_from_the_model():
    _, Bc = loops.command_matrices()
    b = Bc[model.STATES.index("theta_dot"), 1]
    assert b > 0.0 and loops.YAW_RATE_SIGN == np.sign(b)
    ly = loops.yaw_rate_loop()
    p = PIDGains(5.0, 0.0, 0.0)  # large enough that the wrong sign beats the yaw damping
    assert np.max(_cl_poles(ly, p, loops.YAW_RATE_SIGN).real) < 0.0
    assert np.max(_cl_poles(ly, p, -loops.YAW_RATE_SIGN).real) > 0.0


def test_pitch_plant_structure():
    # alpha/u: one RHP pole, a zero at the origin; v/u: zeros at +-4.17 rad/s (Table 1)
    P = loops.pitch_plant()
    poles = np.linalg.eigvals(P.A)
    assert np.sum(poles.real > 0) == 1
    z = ct.zeros(P)
    assert np.min(np.abs(z)) < 1e-9 * np.max(np.abs(poles))
    bp = loops.balance_plant()
    zv = ct.zeros(ct.ss(bp.A, bp.B, bp.C[1:2], bp.D[1:2]))
    assert np.allclose(np.sort(zv.real), [-4.1708, 4.1708], atol=1e-3)
    assert P.state_labels == ["alpha", "v", "alpha_dot"] and P.input_labels == ["u"]
    assert P.output_labels == ["alpha"]


def test_yaw_rate_plant_is_first_order():
    P = loops.yaw_rate_plant()
    assert P.nstates == 1 and P.A[0, 0] < 0 and P.B[0, 0] > 0
    assert P.input_labels == ["phi"] and P.output_labels == ["theta_dot"]


def test_controllability_check():
    # PBH agrees with control.ctrb's rank on the well-conditioned plants, and rejects a bad pair
    for P in (loops.pitch_plant(), loops.yaw_rate_plant()):
        assert loops.check_controllable(P.A, P.B, "plant") == P.nstates
        assert np.linalg.matrix_rank(ct.ctrb(P.A, P.B)) == P.nstates
    with pytest.raises(loops.LoopPlantError, match="not controllable"):
        loops.check_controllable(np.diag([1.0, 2.0]), np.array([[1.0], [0.0]]), "toy")
    with pytest.raises(loops.LoopPlantError, match="not stabilizable"):
        loops.check_stabilizable(np.diag([-1.0, 2.0]), np.array([[1.0], [0.0]]), "toy")
    loops.check_stabilizable(np.diag([-1.0, 2.0]), np.array([[0.0], [1.0]]), "toy")  # stable mode unreached: ok


def test_fast_closed_loop_equals_interconnect():
    # closed_loop_matrices (numpy) is the same system as control.interconnect builds
    for loop, g in ((loops.pitch_loop(), TABLE1.pitch), (loops.velocity_loop(TABLE1.pitch), PIDGains(0.1, 0.1, 1e-4)),
                    (loops.yaw_rate_loop(), TABLE1.yaw_rate)):
        ref = loops.closed_loop(loop, g)
        A, B, C, D = loops.closed_loop_matrices(loop.plant.A, loop.plant.B, loop.plant.C, g, loop.sign)
        scale = max(1.0, np.abs(ref.A).max())
        assert np.allclose(A, ref.A, atol=1e-12 * scale)
        assert np.allclose(B, ref.B, atol=1e-12 * scale) and np.allclose(C, ref.C) and np.allclose(D, ref.D)
        assert ref.input_labels == [loop.setpoint] and ref.output_labels == [loop.measurement, loop.command]


@pytest.mark.parametrize("gains", [PIDGains(250.0, 2000.0, 31.7), PIDGains(1.0, 0.0, 2.0), PIDGains(3.0, 7.0, 0.0),
                                   PIDGains(2.0, 0.0, 0.0)])
def test_pid_block_matches_pid_transfer_functions(gains):
    # error path with derivative on the error = C(s); with derivative on the measurement the
    # set point sees C_r = Kp + Ki/s and the measurement -C(s) (pid_2dof_transfer_functions)
    w = np.array([0.01, 0.3, 7.0, 150.0, 4000.0])
    c = pid_transfer_function(gains)
    c_r, c_y = pid_2dof_transfer_functions(gains)
    on_err = pid_state_space(gains, 1.0, "r", "y", "c", derivative_on="error")
    on_meas = pid_state_space(gains, 1.0, "r", "y", "c")
    for x in w:
        s = 1j * x
        fe, fm = on_err(s), on_meas(s)  # (1, 2): columns r, y
        ref_c = complex(c(s))
        assert abs(fe[0, 0] - ref_c) <= 1e-10 * abs(ref_c)
        assert abs(fe[0, 1] + ref_c) <= 1e-10 * abs(ref_c)
        assert abs(fm[0, 0] - complex(c_r(s))) <= 1e-10 * abs(complex(c_r(s)))
        assert abs(fm[0, 1] + complex(c_y(s))) <= 1e-10 * abs(complex(c_y(s)))
    neg = pid_state_space(gains, -1.0, "r", "y", "c")
    assert np.allclose(neg(1j)[0], -on_meas(1j)[0])


def test_improper_pid_is_refused():
    with pytest.raises(loops.LoopPlantError, match="improper"):
        pid_matrices(PIDGains(1.0, 1.0, 1.0, derivative_filter_s=0.0))

"""Physics tests of the derived model: exact identities, invariants, a second derivation.

Layers (STYLE.md): exact symbolic identities on the derivation; agreement with an
independent Kane derivation at random states, inputs and parameter sets; invariants of
the generated model (energy, symmetry, Jacobian, mass matrix).
"""

import numpy as np
import pytest
import sympy as sp
from scipy.integrate import solve_ivp

import twddr_gen.model as model
from twddr_gen.params import DEFAULT, PARAM_NAMES

from derive import kinematics, lagrange, linearize
from derive.symbols import INPUT, STATE, params

RNG = np.random.default_rng(20261213)


def random_params(rng, n):
    """``n`` parameter vectors within a factor of ~3 of Table 1, body inertias physical."""
    base = DEFAULT.as_array()
    out = base * rng.uniform(0.3, 3.0, size=(n, base.size))
    ix, iy = out[:, 4], out[:, 5]
    out[:, 6] = np.minimum(out[:, 6], 0.9 * (ix + iy))  # triangle inequality for I_z
    return out


def random_states(rng, n, scale=1.0):
    lo = np.array([-5, -5, -np.pi, -1.2, -3, -3, -3]) * scale
    return rng.uniform(lo, -lo, size=(n, 7))


# --- exact identities of the derivation ------------------------------------------------

def test_body_angular_velocity_is_eq_25():
    """Body angular velocity in B is (-theta' sin(alpha), alpha', theta' cos(alpha)), eq. (25)."""
    wb, _, _ = kinematics.angular_velocities()
    from derive.symbols import alpha as al, theta as th  # by name: q is in the paper's order (eq. 32)
    expected = sp.Matrix([-th.diff() * sp.sin(al), al.diff(), th.diff() * sp.cos(al)])
    assert kinematics.simp(wb - expected) == sp.zeros(3, 1)


def test_wheel_rates_correct_paper_15_16():
    """Inverse kinematics: gamma_L' = (v - d/2 theta')/r, gamma_R' = (v + d/2 theta')/r (not (15)-(16))."""
    from derive.symbols import d, r, v, w
    gl, gr = kinematics.wheel_rates()
    assert sp.simplify(gl - (v - d / 2 * w) / r) == 0
    assert sp.simplify(gr - (v + d / 2 * w) / r) == 0


def test_reduced_mass_matrix_entries():
    """M(alpha) entries pin the errata of (50)-(52): 2K (not 3K), I_y (not I_z) in pitch."""
    m, M, g, L, I_x, I_y, I_z, K, J, c, d, r = params
    al = STATE[3]
    Mm, _ = lagrange.reduced_equations()
    expected = sp.Matrix([
        [m + 2 * M + 2 * J / r**2, 0, m * L * sp.cos(al)],
        [0, I_z * sp.cos(al)**2 + (I_x + m * L**2) * sp.sin(al)**2 + 2 * K + d**2 / 2 * (M + J / r**2), 0],
        [m * L * sp.cos(al), 0, I_y + m * L**2],
    ])
    assert sp.simplify(Mm - expected) == sp.zeros(3, 3)


def test_reduced_forcing_yaw_input_has_the_track():
    """The yaw input enters as d (tau_R - tau_L) / (2 r) (the paper's (52) lacks d)."""
    _, F = lagrange.reduced_equations()
    d, r = params[10], params[11]
    tau_L, tau_R = INPUT[0], INPUT[1]
    assert sp.simplify(sp.diff(F[1], tau_R) - d / (2 * r)) == 0
    assert sp.simplify(sp.diff(F[1], tau_L) + d / (2 * r)) == 0
    # centripetal term of the forward equation is m L sin(alpha) (alpha'^2 + theta'^2), eq. (50)
    m, L = params[0], params[3]
    al, w, a = STATE[3], STATE[5], STATE[6]
    assert sp.simplify(sp.diff(F[0], a, 2) / 2 - m * L * sp.sin(al)) == 0
    assert sp.simplify(sp.diff(F[0], w, 2) / 2 - m * L * sp.sin(al)) == 0


def test_linearization_is_linear_and_yaw_decouples():
    """A has no entries coupling yaw with pitch/forward motion (the paper's (57) keeps alpha terms)."""
    A, B = linearize.state_space()
    pitch_rows, yaw_row = (4, 6), 5
    for i in pitch_rows:
        assert A[i, 5] == 0 and A[i, 2] == 0
    assert all(A[yaw_row, j] == 0 for j in (3, 4, 6))
    assert all(not e.has(*STATE) for e in A) and all(not e.has(*INPUT) for e in B)


# --- the second, independent derivation (Kane) -------------------------------------------

@pytest.fixture(scope="module")
def kane_fn():
    from derive import kane
    return kane.kane_accelerations_function()


def test_kane_and_lagrange_agree(kane_fn):
    """1000 random states, inputs and parameter sets: both derivations give the same
    accelerations to 1e-12 relative (norm-wise, per sample)."""
    n = 1000
    ps = random_params(RNG, n)
    xs = random_states(RNG, n)
    us = RNG.uniform(-5, 5, size=(n, 4))
    gam = RNG.uniform(-np.pi, np.pi, size=(n, 2))
    ours = model.generated_module().accelerations(xs, us, ps)
    worst = 0.0
    for i in range(n):
        q6 = (*xs[i, :4], *gam[i])
        Mk, Fk = kane_fn(*q6, *xs[i, 4:], *us[i], *ps[i])
        theirs = np.linalg.solve(np.asarray(Mk, float), np.asarray(Fk, float).ravel())[:3]
        worst = max(worst, np.max(np.abs(theirs - ours[i])) / np.max(np.abs(theirs)))
    assert worst < 1e-12, f"Kane and Lagrange differ by {worst:.2e} relative"


def test_constraint_forces_obey_newton(kane_fn):
    """The multipliers are the ground forces: they satisfy the wheel spin balance
    J gamma'' = tau - c (gamma' - alpha') - r lambda and the horizontal momentum balance of
    the whole robot (accelerations of the centres of mass from Kane's kinematics)."""
    from derive import kane
    k, fp, q, u_ind = kane.kane_model()
    N, C = fp["N"], fp["C"]
    udots = [ui.diff() for ui in k.u]
    acc_exprs = []
    for pt in ("Bo", "WLo", "WRo"):
        a_pt = fp[pt].acc(N)
        acc_exprs += [a_pt.dot(C.x), a_pt.dot(C.y)]
    dep = dict(zip(k.u[3:], k._Ars * sp.Matrix(u_ind)))
    dep_dot = dict(zip(udots[3:], (k._Ars * sp.Matrix(udots[:3]))))
    kin_dd = k.kindiffdict()
    acc_exprs = [e.xreplace(kin_dd).xreplace(dep_dot).xreplace(dep) for e in acc_exprs]
    f_acc = sp.lambdify((*q, *u_ind, *udots[:3], *params), acc_exprs, modules="numpy")
    n = 200
    ps = random_params(RNG, n)
    xs = random_states(RNG, n)
    us = RNG.uniform(-5, 5, size=(n, 4))
    gm = model.generated_module()
    acc = gm.accelerations(xs, us, ps)
    lam = gm.constraint_forces(xs, us, ps)
    for i in range(n):
        m, M, J, c, d, r = ps[i, [0, 1, 8, 9, 10, 11]]
        v, w, a = xs[i, 4:]
        vd, wd, ad = acc[i]
        tau_L, tau_R, F_d, _ = us[i]
        # wheel spin balances about the axle
        gl_dd, gr_dd = (vd - d / 2 * wd) / r, (vd + d / 2 * wd) / r
        gl_d, gr_d = (v - d / 2 * w) / r, (v + d / 2 * w) / r
        scale = max(1.0, abs(tau_L), abs(tau_R), np.abs(lam[i]).max() * r)
        assert abs(J * gl_dd - (tau_L - c * (gl_d - a) - r * lam[i, 0])) < 1e-10 * scale
        assert abs(J * gr_dd - (tau_R - c * (gr_d - a) - r * lam[i, 1])) < 1e-10 * scale
        # momentum balance: forward and lateral
        ab_x, ab_y, aL_x, aL_y, aR_x, aR_y = f_acc(*xs[i, :4], 0.0, 0.0, v, w, a, vd, wd, ad, *ps[i])
        fwd = m * ab_x + M * (aL_x + aR_x)
        lat = m * ab_y + M * (aL_y + aR_y)
        fscale = max(1.0, abs(fwd), abs(lat), abs(F_d))
        assert abs(lam[i, 0] + lam[i, 1] + F_d - fwd) < 1e-9 * fscale
        assert abs(lam[i, 2] - lat) < 1e-9 * fscale


# --- invariants of the generated model ---------------------------------------------------

def test_energy_conserved_without_friction_and_inputs():
    """c = 0, no inputs: T + V is constant to 1e-8 relative over 5 s (DOP853, rtol 1e-12),
    from a state with pitch, yaw rate and forward speed all nonzero."""
    p = DEFAULT.replace(c=0.0)
    gm, pv = model.generated_module(), p.as_array()
    x0 = np.array([0.0, 0.0, 0.3, 0.4, 0.8, 1.5, -0.5])
    zero = [0.0] * 4
    sol = solve_ivp(lambda t, x: gm.rhs_scalar(x, zero, pv), (0, 5), x0, method="DOP853",
                    rtol=1e-12, atol=1e-12, dense_output=False, t_eval=np.linspace(0, 5, 201))
    assert sol.success
    E = gm.energy(sol.y.T, pv)
    # the state actually moves: the body falls over and swings
    assert np.ptp(sol.y[3]) > 1.0
    drift = np.max(np.abs(E - E[0])) / abs(E[0])
    assert drift < 1e-8, f"energy drifts by {drift:.2e} relative"


def test_energy_balance_with_friction_and_inputs():
    """dE/dt equals the power of motors, friction and disturbances (derive.forces.power)."""
    from derive import forces
    from derive.symbols import to_plain
    S = kinematics.speed_map()
    P = forces.power().xreplace(dict(zip(kinematics.qd, S * sp.Matrix(lagrange.s))))
    P = sp.lambdify((STATE, INPUT, params), to_plain(P), modules="numpy")
    gm = model.generated_module()
    xs = random_states(RNG, 50)
    us = RNG.uniform(-5, 5, size=(50, 4))
    pv = DEFAULT.as_array()
    for x, u in zip(xs, us):
        h = 1e-6
        f = gm.rhs(x, u, pv)
        dE = (gm.energy(x + h * f, pv) - gm.energy(x - h * f, pv)) / (2 * h)
        assert dE == pytest.approx(P(x, u, pv), rel=1e-6, abs=1e-6)


def test_mass_matrix_symmetric_positive_definite():
    """M(alpha) is symmetric positive definite at random states and parameter sets."""
    n = 500
    M = model.generated_module().mass_matrix(random_states(RNG, n), random_params(RNG, n))
    assert np.allclose(M, np.swapaxes(M, -1, -2), rtol=0, atol=0)
    assert np.all(np.linalg.eigvalsh(M) > 0)


def test_linear_model_is_the_jacobian():
    """A, B equal central finite differences of the nonlinear rhs at upright rest (1e-7 rel)."""
    A, B = model.linear_matrices()
    f = lambda x, u: model.rhs(x, u)  # noqa: E731
    x0, u0 = np.zeros(7), np.zeros(4)
    h = 1e-6
    Afd = np.column_stack([(f(x0 + e, u0) - f(x0 - e, u0)) / (2 * h) for e in np.eye(7) * h])
    Bfd = np.column_stack([(f(x0, u0 + e) - f(x0, u0 - e)) / (2 * h) for e in np.eye(4) * h])
    assert np.allclose(A, Afd, rtol=1e-7, atol=1e-7 * np.abs(A).max())
    assert np.allclose(B, Bfd, rtol=1e-7, atol=1e-7 * np.abs(B).max())


def test_mirror_symmetry_and_translation_invariance():
    """Swapping tau_L and tau_R negates the yaw acceleration and keeps forward and pitch
    accelerations (with yaw rate and tau_d negated too, the mirror image); the
    accelerations do not depend on x, y, theta."""
    gm, pv = model.generated_module(), DEFAULT.as_array()
    xs = random_states(RNG, 300)
    us = RNG.uniform(-5, 5, size=(300, 4))
    xs[:, 5] = 0.0  # straight motion, so the mirror of the state is the state itself
    us[:, 3] = 0.0
    a = gm.accelerations(xs, us, pv)
    a_sw = gm.accelerations(xs, us[:, [1, 0, 2, 3]], pv)
    np.testing.assert_allclose(a_sw[:, 1], -a[:, 1], rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(a_sw[:, [0, 2]], a[:, [0, 2]], rtol=1e-12, atol=1e-12)
    # full mirror with yaw motion: theta_dot -> -theta_dot, tau_d -> -tau_d
    xs2 = random_states(RNG, 300)
    us2 = RNG.uniform(-5, 5, size=(300, 4))
    xm, um = xs2.copy(), us2[:, [1, 0, 2, 3]].copy()
    xm[:, 5] *= -1
    um[:, 3] *= -1
    b, bm = gm.accelerations(xs2, us2, pv), gm.accelerations(xm, um, pv)
    np.testing.assert_allclose(bm[:, 1], -b[:, 1], rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(bm[:, [0, 2]], b[:, [0, 2]], rtol=1e-12, atol=1e-12)
    moved = xs2.copy()
    moved[:, :3] = RNG.uniform(-50, 50, size=(300, 3))
    np.testing.assert_array_equal(gm.accelerations(moved, us2, pv), b)
    np.testing.assert_array_equal(gm.constraint_forces(moved, us2, pv), gm.constraint_forces(xs2, us2, pv))


def test_open_loop_poles_and_controllability():
    """Default parameters: the pitch/forward subsystem (alpha, v, alpha_dot) has exactly one
    unstable real pole and is controllable from u = tau_L + tau_R; yaw (theta, theta_dot)
    is controllable from phi = tau_R - tau_L."""
    A, B = model.linear_matrices()
    b_u = (B[:, 0] + B[:, 1]) / 2
    b_phi = (B[:, 1] - B[:, 0]) / 2
    idx = [3, 4, 6]
    Ap, bp = A[np.ix_(idx, idx)], b_u[idx]
    poles = np.linalg.eigvals(Ap)
    unstable = poles[poles.real > 1e-9]
    assert len(unstable) == 1 and abs(unstable[0].imag) < 1e-12, f"pitch poles {poles}"
    ctrb = np.column_stack([np.linalg.matrix_power(Ap, k) @ bp for k in range(3)])
    assert np.linalg.matrix_rank(ctrb) == 3
    iy = [2, 5]
    Ay, by = A[np.ix_(iy, iy)], b_phi[iy]
    assert np.linalg.matrix_rank(np.column_stack([by, Ay @ by])) == 2
    # u does not move yaw, phi does not move pitch: the decoupling of the linear model
    assert np.all(b_u[iy] == 0) and np.all(b_phi[idx] == 0)


def test_statics_upright_constraint_forces_vanish():
    """At upright rest with no input the ground exerts no traction or lateral force."""
    np.testing.assert_array_equal(model.constraint_forces(np.zeros(7), np.zeros(4)), np.zeros(3))


def test_steady_turn_lateral_force():
    """A steady upright turn (alpha = 0, constant v and theta_dot): the lateral ground force
    is the centripetal force (m + 2M) v theta_dot."""
    x = np.array([0, 0, 0, 0.0, 1.2, 0.8, 0.0])
    gm, pv = model.generated_module(), DEFAULT.as_array()
    # inputs that hold v and theta_dot: cancel friction
    c, d, r = DEFAULT.c, DEFAULT.d, DEFAULT.r
    u = 2 * c * x[4] / r
    phi = c * d * x[5] / r
    tau = np.array([(u - phi) / 2, (u + phi) / 2, 0, 0])
    acc = gm.accelerations(x, tau, pv)
    assert np.allclose(acc, 0, atol=1e-12)
    lam = gm.constraint_forces(x, tau, pv)
    assert lam[2] == pytest.approx((DEFAULT.m + 2 * DEFAULT.M) * 1.2 * 0.8, rel=1e-12)


def test_statespace_json_matches_the_model():
    """The committed JSON equals A, B at Table 1 (15 significant digits) and lists the poles."""
    ss = model.default_statespace()
    A, B = model.linear_matrices()
    np.testing.assert_allclose(ss["A"], A, rtol=1e-13, atol=1e-13)
    np.testing.assert_allclose(ss["B"], B, rtol=1e-13, atol=1e-13)
    assert ss["states"] == list(model.STATES) and ss["inputs"] == list(model.INPUTS)
    assert ss["parameters"] == DEFAULT.as_dict()
    eig = sorted(np.linalg.eigvals(A), key=lambda z: (z.real, z.imag))
    got = [complex(e["re"], e["im"]) for e in ss["open_loop_eigenvalues"]]
    np.testing.assert_allclose(got, eig, rtol=1e-9, atol=1e-9)
    assert list(PARAM_NAMES) == list(ss["parameters"])


# --- wheel loads (derive/loads.py) --------------------------------------------------------

def test_freed_model_reproduces_the_planar_ground_forces():
    """With heave and roll freed and held, the traction and lateral multipliers equal the
    planar model's exactly (symbolic identity): the extension changes nothing else."""
    from derive import loads
    lam8, lam6 = loads.ground_forces(), lagrange.constraint_forces()
    for i in range(3):
        assert sp.simplify(lam8[i] - lam6[i]) == 0


def test_wheel_loads_statics():
    """At rest, upright, each wheel carries (m/2 + M) g (1e-12 relative)."""
    loads = model.wheel_loads(np.zeros(7), np.zeros(4))
    expected = (DEFAULT.m / 2 + DEFAULT.M) * DEFAULT.g
    np.testing.assert_allclose(loads, [expected, expected], rtol=1e-12)
    # vertical Newton balance at random states: N_L + N_R = (m + 2M) g + m z_b'' with the
    # body's height z_b = L cos(alpha), so z_b'' = -L (sin(alpha) alpha'' + cos(alpha) alpha'^2)
    xs = random_states(RNG, 200)
    us = RNG.uniform(-5, 5, size=(200, 4))
    acc = model.accelerations(xs, us)
    al, ad = xs[:, 3], xs[:, 6]
    zdd = -DEFAULT.L * (np.sin(al) * acc[:, 2] + np.cos(al) * ad**2)
    total = model.wheel_loads(xs, us).sum(axis=-1)
    expected_total = (DEFAULT.m + 2 * DEFAULT.M) * DEFAULT.g + DEFAULT.m * zdd
    np.testing.assert_allclose(total, expected_total, rtol=1e-10, atol=1e-10)


def test_wheel_loads_steady_turn_hand_balance():
    """Steady upright turn: N_L + N_R = weight, and the roll moment balance about the ground
    line, (d/2)(N_L - N_R) = -[m (r + L) + 2 M r + 2 J / r] v theta_dot, written by hand
    from d'Alembert forces of the body and wheels and the wheels' gyroscopic moment."""
    P = DEFAULT
    v, w = 1.5, 0.9
    x = np.array([0, 0, 0, 0.0, v, w, 0.0])
    u = 2 * P.c * v / P.r
    phi = P.c * P.d * w / P.r
    tau = [(u - phi) / 2, (u + phi) / 2, 0, 0]
    assert np.allclose(model.accelerations(x, tau), 0, atol=1e-12)
    N_L, N_R = model.wheel_loads(x, tau)
    assert N_L + N_R == pytest.approx((P.m + 2 * P.M) * P.g, rel=1e-12)
    moment = -(P.m * (P.r + P.L) + 2 * P.M * P.r + 2 * P.J / P.r) * v * w
    assert P.d / 2 * (N_L - N_R) == pytest.approx(moment, rel=1e-12)
    assert N_L < N_R  # the inner (left) wheel unloads in a counter-clockwise turn


def test_wheel_lifts_in_a_fast_tight_turn():
    """At 12 m/s and pi/3 rad/s (the paper's top set points) the inner wheel lifts."""
    P = DEFAULT
    v, w = 12.0, np.pi / 3
    x = np.array([0, 0, 0, 0.0, v, w, 0.0])
    tau = [(2 * P.c * v / P.r - P.c * P.d * w / P.r) / 2, (2 * P.c * v / P.r + P.c * P.d * w / P.r) / 2, 0, 0]
    N_L, _ = model.wheel_loads(x, tau)
    assert N_L < 0

"""Loops as arrays (twddr_gen.linear.transfer, .margins, .pid): the design search's coefficient
path against the python-control objects the report shows, on every model of the recommended
profile's robust design.

Tolerances: the coefficients and the search's (interpolating, delayed) margins are the same
numbers bit for bit (the same operations in the same order; any difference would move the
design's Nelder-Mead steps); the refined margins of the arrays equal
``control.stability_margins`` to 1e-9 relative (crossover frequencies, phase margins, gain
margins; both refine roots to machine precision) and the peak sensitivity to 1e-7 (a bounded
scalar minimization against python-control's), as tests/test_tune_analysis.py states them.
"""

from __future__ import annotations

import math

import control as ct
import numpy as np
import pytest

from twddr_gen.config.profiles import load_profile, profile_robot
from twddr_gen.config.uncertainty import choose_uncertainty
from twddr_gen.controllers.pid import PIDGains
from twddr_gen.linear import loops
from twddr_gen.linear.analysis import loop_transfer_function
from twddr_gen.linear.margins import frequency_grid, loop_margins, loop_response
from twddr_gen.linear.pid import pid_coefficients, pid_transfer_function
from twddr_gen.linear.search import CountedObjective, grid_then_simplex, log_start, natural_scale, prune_kd
from twddr_gen.linear.transfer import (closed_loop_poles, invariant_zeros, loop_coefficients, plant_coefficients,
                                       roots, siso_coefficients, transfer_function)
from twddr_gen.params import DEFAULT, load_robot
from twddr_gen.tune import robust_models


#: The pool robots the recommended design's constraint generation adds to its design models (its
#: report's "Robust design" table lists them).
ADDED_FROM_POOL = ("draw 7", "draw 17", "draw 29", "draw 16")


def _design_models():
    """The recommended profile's robot and every design model of its robust design (both ends of
    c, its drawn robots, the pool robots it adds), with its shipped gains and targets."""
    profile = load_profile("recommended")
    targets = profile.targets()
    robot = profile_robot(profile)
    params, motor = (load_robot(robot)[:2]) if robot else (DEFAULT, None)
    uncertainty, _ = choose_uncertainty(None, profile.uncertainty, profile.name)
    design, pool, _ = robust_models(uncertainty, params, targets.robust_samples, targets.pool_samples,
                                    targets.check_samples, targets.robust_seed)
    added = [m for m in pool if m[0] in ADDED_FROM_POOL]
    assert len(added) == len(ADDED_FROM_POOL)
    return [("nominal", params)] + design + added, profile.settings.gains, targets, motor


MODELS, GAINS, TARGETS, MOTOR = _design_models()


def _loops(params):
    """(name, loop, gains) of the three loops of the shipped gains on one robot."""
    return [("pitch", loops.pitch_loop(params, MOTOR), GAINS.pitch),
            ("velocity", loops.velocity_loop(GAINS.pitch, params, motor=MOTOR), GAINS.velocity),
            ("yaw_rate", loops.yaw_rate_loop(params, MOTOR), GAINS.yaw_rate)]


def _same(a: tuple[np.ndarray, np.ndarray], b: tuple[np.ndarray, np.ndarray]) -> bool:
    return all(x.shape == y.shape and np.array_equal(x, y) for x, y in zip(a, b))


@pytest.mark.parametrize("gains", [PIDGains(250.0, 2000.0, 31.7), PIDGains(1.0, 0.0, 2.0), PIDGains(3.0, 7.0, 0.0),
                                   PIDGains(2.0, 0.0, 0.0), PIDGains(0.1, 0.13, 7.7e-5, 0.004)])
def test_pid_coefficients_are_the_transfer_functions(gains):
    # exact: the same list of numbers
    assert _same(pid_coefficients(gains), siso_coefficients(pid_transfer_function(gains)))


def test_invariant_zeros_are_control_zeros():
    # the velocity plant (7 states, a zero in the right half-plane): control.zeros without the object, exact
    p = loops.velocity_loop(GAINS.pitch, MODELS[0][1], motor=MOTOR).plant
    ours = invariant_zeros(p.A, p.B, p.C, p.D)
    theirs = np.asarray(ct.zeros(p), complex)
    assert ours.shape == theirs.shape and np.array_equal(ours, theirs)


@pytest.mark.parametrize("index", range(len(MODELS)))
def test_arrays_are_the_objects_and_margins_are_control_margins(index):
    label, params = MODELS[index]
    delay = TARGETS.loop_delay_s
    nyquist = math.pi / TARGETS.sample_time_s
    for name, loop, gains in _loops(params):
        G = transfer_function(loop.signed_plant)
        plant = plant_coefficients(loop.signed_plant.A, loop.signed_plant.B, loop.signed_plant.C,
                                   loop.signed_plant.D)
        assert _same(plant, siso_coefficients(G)), (label, name)
        L_obj = loop_transfer_function(gains, G)
        L = loop_coefficients(pid_coefficients(gains), plant)
        assert _same(L, siso_coefficients(L_obj)), (label, name)
        assert np.array_equal(closed_loop_poles(L), closed_loop_poles(L_obj))
        # the search's fast margins (40 points per decade, interpolated, with the loop delay): bit for bit
        w = frequency_grid(L, 40, delay=delay, nyquist=nyquist)
        assert np.array_equal(w, frequency_grid(L_obj, 40, delay=delay, nyquist=nyquist))
        assert np.array_equal(loop_response(L, 1j * w, delay), loop_response(L_obj, 1j * w, delay))
        assert loop_margins(L, w, refine=False, delay=delay) == loop_margins(L_obj, w, refine=False, delay=delay)
        # the refined margins of the arrays against control.stability_margins of the object
        m = loop_margins(L)
        gm, pm, sm, wpc, wgc, wms = (np.atleast_1d(np.asarray(x, float))
                                     for x in ct.stability_margins(L_obj, returnall=True))
        assert np.sort(m.gain_crossovers) == pytest.approx(np.sort(wgc), rel=1e-9), (label, name)
        assert m.pm == pytest.approx(float(np.min(pm)), rel=1e-9), (label, name)
        # Ms is the supremum over w, and |S| -> 1 as w -> inf for a strictly proper L; python-control
        # reports the smallest |1 + L| at a finite frequency
        ms_ct = 1.0 / float(np.min(sm))
        assert m.ms == pytest.approx(max(ms_ct, 1.0) if len(L[1]) > len(L[0]) else ms_ct, rel=1e-7), (label, name)
        up = gm[gm > 1.0]
        down = gm[(gm < 1.0) & (gm > 0.0)]
        assert m.gm_up == (pytest.approx(float(np.min(up)), rel=1e-9) if up.size else math.inf), (label, name)
        if m.gm_down is None:
            assert down.size == 0, (label, name)
        else:
            assert m.gm_down == pytest.approx(float(np.max(down)), rel=1e-9), (label, name)


def test_roots_are_numpy_roots():
    # exact: the same companion matrix and eigenvalue call (real and complex roots, roots at the
    # origin from trailing zeros, leading zeros, a constant, all zeros)
    rng = np.random.default_rng(3)
    cases = [rng.normal(size=n) for n in range(1, 9)] + [np.array([0.0, 0.0, 2.0, 3.0, 0.0, 0.0]),
                                                         np.array([5.0]), np.zeros(3), np.array([1.0, 0.0, 4.0])]
    for p in cases:
        ours, theirs = roots(p), np.roots(p)
        assert ours.dtype == theirs.dtype and np.array_equal(ours, theirs), p


def test_search_finds_a_known_minimum_and_prunes_a_useless_derivative():
    # The 3-gain search of the design (linear.search) on a cost whose minimum is known: a quadratic
    # in log-gains around (ln 2, ln 30, ln 0.01), its grid centred two decades off on every axis.
    # Nelder-Mead's tolerances (xatol 1e-3 in log-gain) bound the error: 5e-3 in each log-gain.
    # Every grid point and simplex vertex is counted once (the cache), and a derivative gain that
    # changes nothing is set to exactly 0 by prune_kd.
    target = np.log([2.0, 30.0, 0.01])
    f = CountedObjective(lambda x: float(np.sum((x - target) ** 2)))
    x = grid_then_simplex(f, target + math.log(100.0), log_start(PIDGains(1.0, 10.0, 0.1)))
    assert np.max(np.abs(x - target)) < 5e-3
    assert f.evaluations >= 7 ** 3 and f.evaluations == len(f.cache)
    assert log_start(PIDGains(1.0, 1.0, 0.0)) == []

    def cost(g: PIDGains) -> tuple[float, bool]:
        return (g.kp - 2.0) ** 2 + (g.ki - 30.0) ** 2, True  # kd plays no part

    assert prune_kd(cost, PIDGains(2.0, 30.0, 1e-9)).kd == 0.0
    assert prune_kd(lambda g: ((g.kd - 0.5) ** 2, True), PIDGains(2.0, 30.0, 0.5)).kd == 0.5  # kd = 0 costs 0.25
    # the natural scale of 1/(s + 4): w_n = 4, K_P = |G(4j)|^-1 = 4 sqrt(2), K_I = K_P w_n, K_D = K_P / w_n
    kp = 4.0 * math.sqrt(2.0)
    assert np.allclose(natural_scale(ct.tf([1.0], [1.0, 4.0])), np.log([kp, kp * 4.0, kp / 4.0]), rtol=0, atol=1e-12)

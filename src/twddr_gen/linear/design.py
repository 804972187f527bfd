r"""Design of the three PID loops against stated targets, for any parameter set.

Method
------
Gains :math:`(K_P, K_I, K_D)` are searched in log space (they stay positive and every
decade weighs the same); the derivative filter :math:`T_f` is held
(``Targets.derivative_filter_s``, 5 ms by default). Costs are integral-error (ITAE)
costs of closed-loop responses, :math:`\int_0^{T_h} t\,|e(t)|\,dt`, computed exactly by
modal decomposition of the closed loop with the PID as :class:`twddr_gen.controllers.pid.PID` runs
it (derivative on the measurement). The targets are constraints, handled as an exact
penalty: :math:`J = \sum \ln(\text{ITAE}) + W \sum_j \max(0, v_j)`, :math:`W = 100`,
:math:`v_j` each target's normalized violation; an unstable closed loop costs
:math:`10^3` plus its largest real part (normalized). Targets are tightened by 1 %
during the search so that the final check, made with the full analysis
(:func:`twddr_gen.linear.analysis.analyse_loop`: refined margins, ``control.step_info``,
Nyquist count), passes on the real targets. Horizons :math:`T_h`: pitch 3 times the
settling target; velocity :math:`100/z` (:math:`z` below); yaw rate
:math:`25/\min(\omega_{max}, |p|)`, :math:`p` the yaw plant's pole. Set-point errors are
normalized by the final value (the pitch loop's final value is not 1: its integrator is
cancelled by the plant's zero at the origin).

A 3-gain search is a coarse grid of :math:`7^3` points, one decade apart, around the
plant's natural gain scales (:math:`\omega_n` = geometric mean of its nonzero pole and
zero magnitudes, :math:`K_P^0 = 1/|G(j\omega_n)|`, :math:`K_I^0 = K_P^0 \omega_n`,
:math:`K_D^0 = K_P^0/\omega_n`) plus the given start (Table 1 by default), then
Nelder-Mead (``scipy.optimize.minimize``) from the best points. A derivative gain the
search drives towards 0 is set to exactly 0 when that costs nothing (a PI is then
reported as a PI). Nothing depends on the default parameters.

Stages (paper Fig. 9 is a cascade):

1. **Pitch**, alone: cost ITAE of the normalized set-point step plus ITAE of the pitch
   response to an impulse of ``F_d`` (the pitch loop's job in paper 7.1), with the pitch
   targets and its crossover held below :math:`r\,z`, :math:`z` the right-half-plane
   zero of :math:`v/u` (4.17 rad/s on Table 1), :math:`r` the crossover ratio.
2. **Velocity**, on :math:`v/\alpha_{ref}` with the pitch loop closed by the stage-1
   gains: cost ITAE of the set-point step plus ITAE of :math:`v` after a step of
   ``F_d``; velocity targets, including :math:`\omega_{c,v} \le \min\omega_{c,\alpha}/r`.
3. **Cascade refinement** of the six pitch and velocity gains together from stage 2's
   result, cost as in stage 2 (the cascade's job: track :math:`v_{ref}`, reject
   ``F_d``) and every pitch and velocity target as a constraint. This fixes the pitch
   gains.
4. **Velocity** again, alone, with the pitch loop closed by the final pitch gains (the
   3-gain search, started also from stage 3's velocity gains; the better one is kept).
5. **Yaw rate**, alone: ITAE of the set-point step plus ITAE of :math:`\dot\theta`
   after a step of ``tau_d``.

6. **Robust design** (``models`` given): every stage above runs on the nominal model and
   the design models at once, each target's violation the largest over the models
   (minimax) and the cost the mean; then constraint generation over a ``pool`` of drawn
   robots: the ``per_round`` robots that violate the targets most join the design set
   and stages 3-5 are refined from the current gains by Nelder-Mead, until no pool robot
   violates a target or ``rounds`` rounds are done. A finite design set is only as good
   as its worst member: the design sits on its active constraints there, and a robot
   slightly worse fails; the pool finds those robots at the cost of a fast evaluation
   each. Robots the design never saw (the tuner's check draws) tell whether it holds.

Why stages 1 and 3 (measured on Table 1's parameters): the pitch loop alone is best with
a crossover at the sampling limit and :math:`K_P \approx 6600` N m/rad; but ``pid.PID``
applies :math:`K_P` to the set point, so :math:`v/\alpha_{ref}` then has a
high-frequency gain :math:`\approx 17.4 K_P / \omega` on top of its right-half-plane
zero, and the best velocity loop behind it crosses over at 0.035 rad/s (settling in
about 4 minutes). Holding the pitch crossover near :math:`r z` and refining both loops
together gives a velocity crossover near 2 rad/s with every target met.

Targets (:class:`Targets`, defaults): phase margin >= 45 deg; gain margins
>= 6 dB both ways where they exist (upward, and downward for the open-loop unstable
pitch plant); Ms <= 2; pitch crossover >= 5 x velocity crossover; pitch settling < 1 s;
and three that make the continuous design hold for the sampled controller: PM, GM and Ms
are evaluated with the half-sample delay :math:`e^{-sT_s/2}` of the hold, every
crossover stays <= :math:`\omega_s/20 = \pi/(10 T_s)` (314 rad/s at 1 kHz), and the
sampled closed loop is stable (spectral radius < 1 at :math:`T_s`).
"""

from __future__ import annotations

import itertools
import math
import multiprocessing
import multiprocessing.forkserver
import time
from concurrent.futures import Future, ProcessPoolExecutor
from dataclasses import dataclass, field
from typing import Callable, Mapping, Sequence

import control as ct
import numpy as np

from ..config.targets import Targets
from ..core.cli import children_deaf_to_ctrl_c
from ..controllers.cascade import LoopGains
from ..controllers.pid import PIDGains
from ..params import DEFAULT, Motor, Params
from .analysis import LoopAnalysis, analyse_loop
from .checks import TargetCheck, check_targets
from .loops import (
    PITCH_SIGN,
    VELOCITY_SIGN,
    balance_plant,
    closed_loop_matrices,
    pitch_loop,
    velocity_loop,
    yaw_rate_loop,
)
from .margins import Margins, frequency_grid, loop_margins, loop_response
from .pid import pid_coefficients
from .response import ModalResponse, step_metrics
from .sampled import SampledSetup, sampled_closed_loop, sampled_setup, spectral_radius
from .search import CountedObjective, grid_then_simplex, log_start, natural_scale, nelder_mead, prune_kd
from .transfer import (Coefficients, closed_loop_poles, loop_coefficients, plant_coefficients, poles,
                       siso_coefficients, transfer_function)

__all__ = [
    "Targets",
    "TargetCheck",
    "check_targets",
    "LoopDesign",
    "ModelCheck",
    "ModelSetCheck",
    "check_models",
    "Design",
    "design_gains",
    "analyse_gains",
    "pool_violations",
]

W_PENALTY: float = 100.0
#: Settling band used during the search (the check uses control.step_info's 2 %): the
#: settling time is discontinuous where a ripple touches the band, so the search keeps
#: ripples 10 % inside it.
SEARCH_SETTLING_BAND: float = 0.018


# ------------------------------------------------------------------------ fast evaluation
@dataclass
class _Part:
    """Cost terms, violations and metrics of one loop for one candidate."""

    unstable: float = 0.0
    log_costs: dict[str, float] = field(default_factory=dict)
    violations: dict[str, float] = field(default_factory=dict)
    metrics: dict[str, float] = field(default_factory=dict)
    margins: Margins | None = None


def _unstable_cost(cl: np.ndarray) -> float:
    """0 for a stable closed loop, else >= 1e3 (grows with the largest real part)."""
    scale = max(1.0, float(np.max(np.abs(cl)))) if cl.size else 1.0
    if cl.size == 0:
        return 0.0
    if not np.all(np.isfinite(cl)):
        return 2e3
    worst = float(np.max(cl.real))
    if worst < -1e-9 * scale:
        return 0.0
    return 1e3 + 10.0 * int(np.sum(cl.real >= -1e-9 * scale)) + worst / (1.0 + abs(worst))


def _itae(t: np.ndarray, e: np.ndarray) -> float:
    return max(float(np.trapezoid(t * np.abs(e), t)), 1e-300)


def _gains(log_gains: Sequence[float] | np.ndarray, loop: str, targets: Targets) -> PIDGains:
    k = np.exp(np.clip(np.asarray(log_gains, float), -40.0, 40.0))
    return PIDGains(float(k[0]), float(k[1]), float(k[2]), targets.derivative_filter_for(loop),
                    targets.setpoint_weight_for(loop))


class _Evaluator:
    """Cost terms of candidate gains for one parameter set and one set of (tightened) targets.

    Everything that does not depend on the gains (plants, their transfer functions, the
    hold, time grids) is computed once here.
    """

    def __init__(self, params: Params | None, targets: Targets, motor: Motor | None = None) -> None:
        self.params = params
        self.motor = motor
        self.targets = targets
        #: what a worker process builds its copy from, and the name it keeps it under (_Spread)
        self.spec = (params, targets, motor)
        self.key = next(_EVALUATOR_KEYS)
        self._pitch_memo: tuple[tuple[PIDGains, float], _Part] | None = None
        self._closed_pitch_memo: tuple[PIDGains, list] | None = None
        self.delay = targets.loop_delay_s
        self.nyquist = math.pi / targets.sample_time_s
        ts = targets.sample_time_s
        # pitch: alpha/u, and the balance plant the pitch and velocity PIDs run on
        self.pitch = pitch_loop(params, motor)
        self.pitch_plant_tf = transfer_function(self.pitch.signed_plant)
        self.pitch_plant = siso_coefficients(self.pitch_plant_tf)
        self.balance = balance_plant(params, motor)
        names = list(self.balance.output_labels)
        self.c_alpha = self.balance.C[names.index("alpha")][None, :]
        self.c_v = self.balance.C[names.index("v")]
        self.force_column = np.asarray(self.pitch.disturbance_b, float)  # F_d over (alpha, v, alpha_dot)
        self.pitch_sampled = sampled_setup(self.pitch, ts)
        # the cascade sampled: velocity PID on v, then pitch PID on alpha, same hold
        self.cascade_measurements = [self.balance.C[names.index("v")], self.balance.C[names.index("alpha")]]
        # right-half-plane zero of v/u (the wheels move back before the robot leans forward)
        v_over_u = ct.ss(self.balance.A, self.balance.B, self.balance.C[1:2], self.balance.D[1:2])
        zeros = ct.zeros(v_over_u)
        rhp = zeros[np.isfinite(zeros) & (zeros.real > 1e-9)]
        self.z_rhp = float(np.min(np.abs(rhp))) if rhp.size else math.nan
        # yaw
        self.yaw = yaw_rate_loop(params, motor)
        self.yaw_plant_tf = transfer_function(self.yaw.signed_plant)
        self.yaw_plant = siso_coefficients(self.yaw_plant_tf)
        self.yaw_sampled = sampled_setup(self.yaw, ts)
        # horizons and time grids
        cap = targets.crossover_limit_for("yaw_rate")
        self.t_pitch = np.linspace(0.0, 3.0 * targets.pitch_settling_s, 500)
        wv = self.z_rhp if math.isfinite(self.z_rhp) else targets.crossover_limit / targets.crossover_ratio ** 2
        self.t_vel = np.linspace(0.0, 100.0 / wv, 500)
        yaw_poles = poles(self.yaw_plant_tf)
        mags = np.abs(yaw_poles[yaw_poles != 0])
        wy = min(cap, float(mags.min())) if mags.size else cap
        self.t_yaw = np.linspace(0.0, 25.0 / wy, 400)

    def gains(self, log_gains: Sequence[float] | np.ndarray, loop: str) -> PIDGains:
        """PID gains of ``loop`` from log-gains ``(ln K_P, ln K_I, ln K_D)`` with its held
        filter and set-point weight."""
        return _gains(log_gains, loop, self.targets)

    # -- shared frequency-domain checks
    def _freq(self, part: _Part, L: Coefficients, cap: float) -> Margins:
        tg = self.targets
        w = frequency_grid(L, 40, delay=self.delay, nyquist=self.nyquist)
        m = loop_margins(L, w, refine=False, delay=self.delay)
        v = part.violations
        if not m.valid:
            v["phase margin"] = 1.0
        elif m.gain_crossovers:
            v["phase margin"] = max(0.0, (tg.pm_deg - m.pm) / tg.pm_deg)
        v["gain margin up"] = max(0.0, (tg.gm_db - m.gm_up_db) / tg.gm_db) if math.isfinite(m.gm_up) else 0.0
        down_db = m.gm_down_db
        if down_db is not None and m.gm_down is not None and m.gm_down > 0:
            v["gain margin down"] = max(0.0, (tg.gm_db + down_db) / tg.gm_db)
        v["peak sensitivity"] = max(0.0, (m.ms - tg.ms) / (tg.ms - 1.0))
        wc = m.crossover
        v["crossover limit"] = max(0.0, math.log(wc / cap)) if math.isfinite(wc) else 0.0
        # |L| must stay below 1 above the limit: a gain that only touches 1 there (a
        # derivative's bump) falls between the points of this coarse grid, so ask for 0.95
        above = w[w > cap]
        if above.size:
            peak = float(np.max(np.abs(loop_response(L, 1j * above))))
            v["crossover limit"] = max(v["crossover limit"], math.log(peak / 0.95) if peak > 0.95 else 0.0)
        part.metrics.update(pm=m.pm, gm_up_db=m.gm_up_db, ms=m.ms, crossover=wc,
                            lowest_crossover=m.lowest_crossover,
                            gm_down_db=math.nan if down_db is None else down_db)
        part.margins = m
        return m

    def _sampled(self, part: _Part, setup: SampledSetup, measurements: Sequence[np.ndarray],
                 chain: Sequence[tuple[PIDGains, float]], hidden: int) -> None:
        Phi, _ = sampled_closed_loop(setup.plant_a, setup.plant_b, measurements, chain,
                                     self.targets.sample_time_s, zoh=setup.zoh,
                                     delay_samples=self.targets.delay_samples)
        rho = spectral_radius(Phi, hidden)  # equilibrium families (s = 0) map to z = 1 exactly
        part.violations["sampled stability"] = max(0.0, (rho - (1.0 - 1e-7)) * 1e3)
        part.metrics["sampled_radius"] = rho

    @staticmethod
    def _time_costs(part: _Part, A: np.ndarray, B: np.ndarray, C: np.ndarray, D: np.ndarray, t: np.ndarray,
                    disturbance_b: np.ndarray, impulse: bool = False
                    ) -> tuple[ModalResponse, np.ndarray, float] | None:
        """The set-point and disturbance ITAE costs of one closed loop, into ``part``.

        The disturbance enters through ``disturbance_b`` (plant states; zeros on the PID's)
        as a unit step, or as a unit impulse when ``impulse``. Returns the modal response,
        the set-point step and its final value, or None (and ``part.unstable`` set) when
        the step has no finite non-zero final value.
        """
        md = ModalResponse(A)
        y, yf = md.step(B[:, 0], C[0], float(D[0, 0]), t)
        if not (math.isfinite(yf) and yf != 0.0):
            part.unstable = 1e3
            return None
        part.log_costs["setpoint"] = math.log(_itae(t, 1.0 - y / yf) / t[-1] ** 2)
        bd = np.concatenate([disturbance_b, np.zeros(A.shape[0] - disturbance_b.size)])
        yd = md.impulse(bd, C[0], t) if impulse else md.step(bd, C[0], 0.0, t)[0]
        part.log_costs["disturbance"] = math.log(_itae(t, yd))
        return md, y, yf

    # -- the three loops
    def pitch_part(self, ga: PIDGains, cap: float) -> _Part:
        part = _Part()
        L = loop_coefficients(pid_coefficients(ga), self.pitch_plant)
        part.unstable = _unstable_cost(closed_loop_poles(L))
        if part.unstable:
            return part
        self._freq(part, L, cap)
        A, B, C, D = self._pitch_closed_loop(ga)[:4]
        t = self.t_pitch
        response = self._time_costs(part, A, B, C, D, t, self.force_column, impulse=True)
        if response is None:
            return part
        md, y, yf = response
        # a 1.8 % band in the search: settling time jumps where a ripple touches the band edge
        sm = step_metrics(t, y, yf, threshold=SEARCH_SETTLING_BAND)
        ts = sm.settling_time if math.isfinite(sm.settling_time) else 2.0 * t[-1]
        part.violations["pitch settling"] = max(0.0, (ts - self.targets.pitch_settling_s)
                                                / self.targets.pitch_settling_s)
        part.metrics["settling"] = sm.settling_time
        self._sampled(part, self.pitch_sampled, self.pitch_sampled.measurements, [(ga, PITCH_SIGN)],
                      md.hidden_origin())
        return part

    def _pitch_closed_loop(self, ga: PIDGains) -> list:
        """The balance plant under the pitch PID ``ga``: ``[A, B, C, D]`` of
        :func:`~twddr_gen.linear.loops.closed_loop_matrices`, then (once :meth:`_velocity_plant`
        asked) the velocity row over its states and the velocity plant's coefficients; remembered
        for the last ``ga`` (the velocity stages hold the pitch gains while they search)."""
        memo = self._closed_pitch_memo
        if memo is None or memo[0] != ga:
            memo = self._closed_pitch_memo = (ga, list(closed_loop_matrices(self.balance.A, self.balance.B,
                                                                            self.c_alpha, ga, PITCH_SIGN)))
        return memo[1]

    def _velocity_plant(self, ga: PIDGains) -> tuple[np.ndarray, np.ndarray, np.ndarray, Coefficients]:
        """``A, B`` of the pitch loop closed by ``ga``, the velocity row ``cv`` over its states and
        the coefficients of the velocity plant ``v/alpha_ref``."""
        closed = self._pitch_closed_loop(ga)
        if len(closed) == 4:
            A, B = closed[0], closed[1]
            cv = np.zeros((1, A.shape[0]))
            cv[0, : self.c_v.size] = self.c_v
            closed += [cv, plant_coefficients(A, B * VELOCITY_SIGN, cv, np.zeros((1, 1)), "the velocity plant")]
        return closed[0], closed[1], closed[4], closed[5]

    def pitch_part_memo(self, ga: PIDGains, cap: float) -> _Part:
        """:meth:`pitch_part`, remembered for the last candidate (a cascade cost asks for the
        pitch part, then for the velocity part behind the same pitch gains)."""
        key = (ga, cap)
        if self._pitch_memo is None or self._pitch_memo[0] != key:
            self._pitch_memo = (key, self.pitch_part(ga, cap))
        return self._pitch_memo[1]

    def velocity_behind_pitch(self, ga: PIDGains, gv: PIDGains) -> _Part:
        """The velocity part behind pitch gains ``ga``, checked against this model's own pitch
        crossover (unstable when the pitch loop is)."""
        pp = self.pitch_part_memo(ga, self.targets.crossover_limit)
        if pp.unstable:
            bad = _Part()
            bad.unstable = pp.unstable + 1e3
            return bad
        return self.velocity_part(ga, gv, pp.metrics.get("lowest_crossover", math.nan))

    def velocity_part(self, ga: PIDGains, gv: PIDGains, pitch_lowest_crossover: float) -> _Part:
        part = _Part()
        # v/alpha_ref with the pitch loop closed (states: balance plant, pitch PID)
        Aa, Ba, cv, plant = self._velocity_plant(ga)
        L = loop_coefficients(pid_coefficients(gv), plant)
        part.unstable = _unstable_cost(closed_loop_poles(L))
        if part.unstable:
            return part
        m = self._freq(part, L, self.targets.crossover_limit)
        wc = m.crossover
        lim = pitch_lowest_crossover / self.targets.crossover_ratio
        part.violations["crossover ratio"] = max(0.0, math.log(wc / lim)) if math.isfinite(wc) else 0.0
        A, B, C, D = closed_loop_matrices(Aa, Ba, cv, gv, VELOCITY_SIGN)
        t = self.t_vel
        response = self._time_costs(part, A, B, C, D, t, self.force_column)
        if response is None:
            return part
        md, y, yf = response
        part.metrics["settling"] = step_metrics(t, y, yf).settling_time
        self._sampled(part, self.pitch_sampled, self.cascade_measurements,
                      [(gv, VELOCITY_SIGN), (ga, PITCH_SIGN)], md.hidden_origin())
        return part

    def yaw_part(self, gy: PIDGains) -> _Part:
        part = _Part()
        L = loop_coefficients(pid_coefficients(gy), self.yaw_plant)
        part.unstable = _unstable_cost(closed_loop_poles(L))
        if part.unstable:
            return part
        self._freq(part, L, self.targets.crossover_limit_for("yaw_rate"))
        p = self.yaw.plant
        A, B, C, D = closed_loop_matrices(p.A, p.B, p.C, gy, self.yaw.sign)
        t = self.t_yaw
        response = self._time_costs(part, A, B, C, D, t, np.asarray(self.yaw.disturbance_b, float))
        if response is None:
            return part
        md, y, yf = response
        part.metrics["settling"] = step_metrics(t, y, yf).settling_time
        self._sampled(part, self.yaw_sampled, self.yaw_sampled.measurements, [(gy, self.yaw.sign)],
                      md.hidden_origin())
        return part


def _combine(parts: Sequence[_Part]) -> _Part:
    """The parts of several models as one: unstable costs add up; log costs are the mean
    over the models; each target's violation is the largest over the models (minimax);
    metrics and margins are the first (nominal) model's."""
    out = _Part()
    out.unstable = sum(p.unstable for p in parts)
    if out.unstable:
        return out
    keys = sorted(set().union(*(p.log_costs for p in parts)))
    out.log_costs = {k: float(np.mean([p.log_costs[k] for p in parts if k in p.log_costs])) for k in keys}
    for p in parts:
        for k, v in p.violations.items():
            out.violations[k] = max(out.violations.get(k, 0.0), v)
    out.metrics = dict(parts[0].metrics)
    out.margins = parts[0].margins
    return out


#: Names of the evaluators, unique in a process (a worker keeps its copies under them).
_EVALUATOR_KEYS = itertools.count()


def _parts_of(evaluators: Sequence[_Evaluator], kind: str, args: tuple[object, ...]) -> list[_Part]:
    """One loop's part of each model for one candidate: ``kind`` "pitch" (``args`` = gains, cap),
    "velocity" (pitch gains, velocity gains) or "yaw" (gains)."""
    if kind == "pitch":
        return [e.pitch_part_memo(*args) for e in evaluators]  # type: ignore[arg-type]
    if kind == "velocity":
        return [e.velocity_behind_pitch(*args) for e in evaluators]  # type: ignore[arg-type]
    return [e.yaw_part(*args) for e in evaluators]  # type: ignore[arg-type]


def _process_pool(workers: int) -> ProcessPoolExecutor:
    """Worker processes for the design's evaluations: ``forkserver`` ones (no fork of a process
    that already runs BLAS threads), ``spawn`` where there is no forkserver (Windows)."""
    method = "forkserver" if "forkserver" in multiprocessing.get_all_start_methods() else "spawn"
    if method == "forkserver":  # its processes inherit its ignored SIGINT: no worker's traceback on Ctrl-C
        with children_deaf_to_ctrl_c():
            multiprocessing.forkserver.ensure_running()
    return ProcessPoolExecutor(max_workers=workers, mp_context=multiprocessing.get_context(method))


#: A worker process's copies of the evaluators it was sent, by key.
_WORKER_EVALUATORS: dict[int, _Evaluator] = {}


def _worker_parts(specs: Sequence[tuple[int, tuple[Params | None, Targets, Motor | None]]], kind: str,
                  args: tuple[object, ...]) -> list[_Part]:
    """:func:`_parts_of` in a worker process, on its copies of the evaluators (built on first use)."""
    evaluators = []
    for key, spec in specs:
        if key not in _WORKER_EVALUATORS:
            _WORKER_EVALUATORS[key] = _Evaluator(*spec)
        evaluators.append(_WORKER_EVALUATORS[key])
    return _parts_of(evaluators, kind, args)


class _Spread:
    """A robust design's model evaluations shared between this process and worker processes.

    The models of a candidate are dealt round-robin into ``workers`` groups: this process
    evaluates one group while the worker processes evaluate the others (each on its own copy
    of the evaluators, built once from their ``spec``). The parts come back in model order,
    and a worker computes exactly what this process would: the design is the same, bit for
    bit, with any number of workers.
    """

    def __init__(self, workers: int) -> None:
        self.groups = workers
        self._pool = _process_pool(workers - 1)

    def parts(self, evaluators: Sequence[_Evaluator], kind: str, args: tuple[object, ...]) -> list[_Part]:
        n = len(evaluators)
        groups = [list(range(g, n, self.groups)) for g in range(self.groups)]
        local, remote = groups[-1], [g for g in groups[:-1] if g]
        futures: list[Future[list[_Part]]] = [
            self._pool.submit(_worker_parts, [(evaluators[i].key, evaluators[i].spec) for i in g], kind, args)
            for g in remote]
        out: list[_Part | None] = [None] * n
        for i, part in zip(local, _parts_of([evaluators[i] for i in local], kind, args)):
            out[i] = part
        for g, fut in zip(remote, futures):
            for i, part in zip(g, fut.result()):
                out[i] = part
        return [p for p in out if p is not None]

    def close(self) -> None:
        self._pool.shutdown(cancel_futures=True)


class _Robust:
    """Several models' evaluators as one, with :class:`_Evaluator`'s interface.

    The first is the nominal model (natural gain scales, reported metrics). The velocity
    loop's crossover-ratio target is checked per model against that model's own pitch
    crossover. ``spread``: the models evaluated in parallel (:class:`_Spread`), else here.
    """

    def __init__(self, evaluators: Sequence[_Evaluator], spread: _Spread | None = None) -> None:
        self.models = list(evaluators)
        nominal = self.models[0]
        self.targets = nominal.targets
        self.pitch_plant_tf = nominal.pitch_plant_tf
        self.yaw_plant_tf = nominal.yaw_plant_tf
        zs = [e.z_rhp for e in self.models if math.isfinite(e.z_rhp)]
        self.z_rhp = min(zs) if zs else math.nan
        self._spread = spread

    def gains(self, log_gains: Sequence[float] | np.ndarray, loop: str) -> PIDGains:
        return _gains(log_gains, loop, self.targets)

    def _parts(self, kind: str, args: tuple[object, ...]) -> list[_Part]:
        if self._spread is None or len(self.models) < 2:
            return _parts_of(self.models, kind, args)
        return self._spread.parts(self.models, kind, args)

    def pitch_part(self, ga: PIDGains, cap: float) -> _Part:
        return _combine(self._parts("pitch", (ga, cap)))

    def velocity_part(self, ga: PIDGains, gv: PIDGains, pitch_lowest_crossover: float) -> _Part:
        """(``pitch_lowest_crossover`` unused: each model is checked against its own.)"""
        return _combine(self._parts("velocity", (ga, gv)))

    def yaw_part(self, gy: PIDGains) -> _Part:
        return _combine(self._parts("yaw", (gy,)))


def _total(parts: Sequence[_Part], cost_parts: Sequence[_Part]) -> float:
    """Penalized cost: unstable parts dominate; else log costs plus W times violations."""
    bad = sum(p.unstable for p in parts)
    if bad:
        return bad
    cost = sum(sum(p.log_costs.values()) for p in cost_parts)
    return cost + W_PENALTY * sum(sum(p.violations.values()) for p in parts)


def _feasible_cost(parts: Sequence[_Part], cost_parts: Sequence[_Part]) -> tuple[float, bool]:
    c = _total(parts, cost_parts)
    ok = not any(p.unstable for p in parts) and all(v == 0.0 for p in parts for v in p.violations.values())
    return c, ok


# ---------------------------------------------------------------------------- results
@dataclass(frozen=True)
class LoopDesign:
    """Designed gains of one loop, with the full analysis and the target checks.

    ``met`` is True when every target of the loop holds on the final analysis;
    ``evaluations`` counts the distinct cost evaluations of its search stages and
    ``seconds`` is their wall time.
    """

    loop: str
    gains: PIDGains
    analysis: LoopAnalysis
    checks: tuple[TargetCheck, ...]
    evaluations: int
    seconds: float
    search_metrics: dict[str, float] = field(default_factory=dict)

    @property
    def met(self) -> bool:
        return all(c.ok for c in self.checks)


@dataclass(frozen=True)
class ModelCheck:
    """Every target checked on one model of a set (``label`` names it in reports)."""

    label: str
    params: Params
    checks: tuple[TargetCheck, ...]

    @property
    def met(self) -> bool:
        return all(c.ok for c in self.checks)


@dataclass(frozen=True)
class ModelSetCheck:
    """Every target of one gain set checked on every model of a set (:func:`check_models`)."""

    models: tuple[ModelCheck, ...]

    @property
    def met(self) -> bool:
        return all(m.met for m in self.models)

    def worst(self) -> list[tuple[TargetCheck, str, int]]:
        """Per target (loop order, then target order): its check on the model where it
        is worst (largest violation; the least slack in its text is not compared), that
        model's label, and on how many models the target fails."""
        out: dict[tuple[str, str], tuple[TargetCheck, str, int]] = {}
        for m in self.models:
            for c in m.checks:
                key = (c.loop, c.name)
                if key not in out:
                    out[key] = (c, m.label, 0)
                best, label, fails = out[key]
                fails += int(not c.ok)
                if (not c.ok and best.ok) or c.violation > best.violation:
                    best, label = c, m.label
                out[key] = (best, label, fails)
        return list(out.values())


def check_models(gains: LoopGains, models: Sequence[tuple[str, Params]], targets: Targets | None = None,
                 motor: Motor | None = None, workers: int = 1) -> ModelSetCheck:
    """Check every target of ``gains`` on each labelled model (full analysis, as the
    nominal checks: :func:`analyse_gains`); ``motor``: each model driven by this motor.
    ``workers`` > 1: the models checked in that many worker processes (the same checks)."""
    jobs = [(gains, label, params, targets, motor) for label, params in models]
    if workers > 1 and len(jobs) > 1:
        with _process_pool(min(workers, len(jobs))) as pool:
            return ModelSetCheck(tuple(pool.map(_check_model, jobs)))
    return ModelSetCheck(tuple(_check_model(job) for job in jobs))


def _check_model(job: tuple[LoopGains, str, Params, Targets | None, Motor | None]) -> ModelCheck:
    """One model of :func:`check_models`."""
    gains, label, params, targets, motor = job
    _, checks = analyse_gains(gains, params, targets, label, motor)
    return ModelCheck(label, params, checks)


@dataclass(frozen=True)
class Design:
    """Designed gains of the three loops with their analyses and target checks.

    ``robust`` (a robust design, ``models`` given to :func:`design_gains`): every target
    checked on every design model, the nominal one first.
    """

    gains: LoopGains
    pitch: LoopDesign
    velocity: LoopDesign
    yaw_rate: LoopDesign
    stage_gains: Mapping[str, LoopGains | PIDGains] = field(default_factory=dict)
    robust: ModelSetCheck | None = None

    @property
    def loops(self) -> tuple[LoopDesign, LoopDesign, LoopDesign]:
        return (self.pitch, self.velocity, self.yaw_rate)

    @property
    def analyses(self) -> tuple[LoopAnalysis, LoopAnalysis, LoopAnalysis]:
        return tuple(d.analysis for d in self.loops)  # type: ignore[return-value]

    @property
    def met(self) -> bool:
        return all(d.met for d in self.loops) and (self.robust is None or self.robust.met)

    def failures(self) -> list[TargetCheck]:
        """Failed checks: the nominal model's, then (robust design) each other target's
        worst case, its text prefixed with the model it fails on."""
        out = [c for d in self.loops for c in d.checks if not c.ok]
        if self.robust is not None:
            seen = {(c.loop, c.name) for c in out}
            for c, label, _ in self.robust.worst():
                if not c.ok and (c.loop, c.name) not in seen:
                    out.append(TargetCheck(c.loop, c.name, False, f"{c.text} at {label}", c.violation))
        return out


def design_gains(params: Params | None = None, targets: Targets | None = None,
                 start: LoopGains | None = None,
                 progress: Callable[[str, str], None] | None = None,
                 models: Sequence[tuple[str, Params]] = (), pool: Sequence[tuple[str, Params]] = (),
                 rounds: int = 3, per_round: int = 2, motor: Motor | None = None, workers: int = 1) -> Design:
    """Design pitch, velocity and yaw-rate gains (method in the module docstring).

    Parameters
    ----------
    params : Params, optional
        Robot parameters (Table 1 by default): the nominal model.
    targets : Targets, optional
    start : LoopGains, optional
        Extra starting points (e.g. Table 1's gains).
    progress : callable, optional
        ``progress(loop, message)`` after each stage.
    models : sequence of (label, Params)
        A robust design: every target must hold on the nominal model and on each of these
        (minimax: a candidate's violation of a target is its largest over the models),
        and the cost is the mean over all of them. ``Design.robust`` holds the checks.
    pool, rounds, per_round : robots, and how they join the design set
        Constraint generation: after the design, each robot of ``pool`` is evaluated;
        the ``per_round`` that violate the targets most join the design models and the
        design is refined from the current gains (stages 3-5 by Nelder-Mead); at most
        ``rounds`` times, and done when no pool robot violates a target.
    motor : Motor, optional
        A motor-driven robot (a robot file's ``[motor]`` table): every loop is designed on
        the plant the cascade sees through the inverted motor law,
        :func:`twddr_gen.model.driven_linear_matrices` (:func:`twddr_gen.linear.loops.plant_matrices`),
        and every model of a robust design (``models``, ``pool``) carries the same motor.
        None: the torque model (the paper's).
    workers : int
        Processes a robust design evaluates its models in (this one and ``workers - 1``
        worker processes, :class:`_Spread`); the design is the same with any number. 1:
        everything here (and always, without ``models``).

    Returns
    -------
    Design
        Check ``design.met`` / ``design.failures()``: when no gains meet every target,
        the gains are the best found (least total violation) and the failing checks say
        which target failed and by how much.

    Raises
    ------
    twddr_gen.linear.loops.LoopPlantError
        A loop plant is uncontrollable.
    """
    spread = _Spread(workers) if models and workers > 1 else None
    try:
        return _design(params, targets, start, progress, models, pool, rounds, per_round, motor, spread)
    finally:
        if spread is not None:
            spread.close()


def _design(params: Params | None, targets: Targets | None, start: LoopGains | None,
            progress: Callable[[str, str], None] | None, models: Sequence[tuple[str, Params]],
            pool: Sequence[tuple[str, Params]], rounds: int, per_round: int, motor: Motor | None,
            spread: _Spread | None) -> Design:
    """:func:`design_gains`'s work, its robust models evaluated through ``spread`` (or here)."""
    targets = targets or Targets()
    tight = targets.tightened(0.01)
    nominal_ev = _Evaluator(params, tight, motor)
    ev: _Evaluator | _Robust = nominal_ev
    if models:
        ev = _Robust([nominal_ev] + [_Evaluator(p, tight, motor) for _, p in models], spread)
    say = progress or (lambda loop, msg: None)
    ts = targets.sample_time_s
    cap = tight.crossover_limit

    def pitch_only_cost(log_gains: np.ndarray, crossover_cap: float, e: _Evaluator | _Robust | None = None
                        ) -> float:
        part = (e or ev).pitch_part(ev.gains(log_gains, "pitch"), crossover_cap)
        return _total([part], [part])

    def velocity_only_cost(pitch: PIDGains, velocity: PIDGains, pitch_crossover: float,
                           e: _Evaluator | _Robust | None = None) -> tuple[float, bool]:
        part = (e or ev).velocity_part(pitch, velocity, pitch_crossover)
        return _feasible_cost([part], [part])

    def cascade_cost(pitch: PIDGains, velocity: PIDGains) -> tuple[float, bool]:
        pitch_part = ev.pitch_part(pitch, cap)
        if pitch_part.unstable:
            return pitch_part.unstable + 1e3, False
        velocity_part = ev.velocity_part(pitch, velocity, pitch_part.metrics["lowest_crossover"])
        return _feasible_cost([pitch_part, velocity_part], [velocity_part])

    def yaw_cost(yaw: PIDGains, e: _Evaluator | _Robust | None = None) -> tuple[float, bool]:
        part = (e or ev).yaw_part(yaw)
        return _feasible_cost([part], [part])

    def refine(pitch: PIDGains, velocity: PIDGains, yaw: PIDGains
               ) -> tuple[PIDGains, PIDGains, PIDGains, dict[str, int]]:
        """Stages 3-5 again from the current gains, by Nelder-Mead alone (no grids)."""
        def logs(g: PIDGains) -> np.ndarray:
            return np.log(np.maximum([g.kp, g.ki, g.kd], 1e-17))
        s3 = CountedObjective(lambda x: cascade_cost(ev.gains(x[:3], "pitch"), ev.gains(x[3:], "velocity"))[0])
        x3, _ = nelder_mead(s3, np.concatenate([logs(pitch), logs(velocity)]), 1200)
        v3 = ev.gains(x3[3:], "velocity")
        p3 = prune_kd(lambda g: cascade_cost(g, v3), ev.gains(x3[:3], "pitch"))
        crossover = ev.pitch_part(p3, cap).metrics.get("lowest_crossover", math.nan)
        s4 = CountedObjective(lambda x: velocity_only_cost(p3, ev.gains(x, "velocity"), crossover)[0])
        x4, _ = nelder_mead(s4, x3[3:], 400)
        v4 = prune_kd(lambda g: velocity_only_cost(p3, g, crossover), ev.gains(x4, "velocity"))
        s5 = CountedObjective(lambda x: yaw_cost(ev.gains(x, "yaw_rate"))[0])
        x5, _ = nelder_mead(s5, logs(yaw), 400)
        y5 = prune_kd(yaw_cost, ev.gains(x5, "yaw_rate"))
        return p3, v4, y5, {"pitch": s3.evaluations, "velocity": s4.evaluations, "yaw_rate": s5.evaluations}

    def on_nominal(score: Callable[[np.ndarray], float]) -> Callable[[np.ndarray], float] | None:
        """How a grid is scored: in a robust design on the nominal model alone (the grid only
        picks starting points; Nelder-Mead then refines on every model)."""
        return score if models else None

    # 1. pitch alone, crossover held near r z
    t0 = time.perf_counter()
    pitch_cap = min(cap, targets.crossover_ratio * ev.z_rhp) if math.isfinite(ev.z_rhp) else cap
    stage1 = CountedObjective(lambda x: pitch_only_cost(x, pitch_cap))
    pitch1_log = grid_then_simplex(stage1, natural_scale(ev.pitch_plant_tf),
                                   log_start(start.pitch if start else None),
                                   grid_f=on_nominal(lambda x: pitch_only_cost(x, pitch_cap, nominal_ev)))
    pitch1 = ev.gains(pitch1_log, "pitch")
    say("pitch", f"stage 1 (pitch alone): kp={pitch1.kp:.4g} ki={pitch1.ki:.4g} kd={pitch1.kd:.4g}")

    # 2. velocity with the stage-1 pitch loop closed
    pitch1_crossover = ev.pitch_part(pitch1, cap).metrics.get("lowest_crossover", math.nan)
    nominal_crossover1 = nominal_ev.pitch_part(pitch1, cap).metrics.get("lowest_crossover", math.nan)
    stage2 = CountedObjective(lambda x: velocity_only_cost(pitch1, ev.gains(x, "velocity"), pitch1_crossover)[0])
    velocity2_log = grid_then_simplex(stage2, natural_scale(transfer_function(velocity_loop(pitch1, params, motor=motor)
                                                                              .signed_plant)),
                                      log_start(start.velocity if start else None),
                                      grid_f=on_nominal(lambda x: velocity_only_cost(
                                          pitch1, ev.gains(x, "velocity"), nominal_crossover1, nominal_ev)[0]))
    velocity2 = ev.gains(velocity2_log, "velocity")
    say("velocity", f"stage 2 (velocity, stage-1 pitch closed): kp={velocity2.kp:.4g} ki={velocity2.ki:.4g} "
        f"kd={velocity2.kd:.4g}")

    # 3. cascade refinement of the six gains (pitch log-gains, then velocity log-gains)
    stage3 = CountedObjective(lambda x: cascade_cost(ev.gains(x[:3], "pitch"), ev.gains(x[3:], "velocity"))[0])
    cascade_log = np.concatenate([pitch1_log, velocity2_log])
    cascade_value = stage3(cascade_log)
    for budget in (1200, 600):
        trial_log, trial_value = nelder_mead(stage3, cascade_log, budget)
        if trial_value >= cascade_value - 1e-4:
            break
        cascade_log, cascade_value = trial_log, trial_value
    velocity3 = ev.gains(cascade_log[3:], "velocity")
    pitch = prune_kd(lambda g: cascade_cost(g, velocity3), ev.gains(cascade_log[:3], "pitch"))
    say("pitch", f"stage 3 (cascade refined): kp={pitch.kp:.4g} ki={pitch.ki:.4g} kd={pitch.kd:.4g}")

    # 4. velocity again, alone, behind the final pitch loop (a wider search than stage 3's)
    pitch_crossover = ev.pitch_part(pitch, cap).metrics.get("lowest_crossover", math.nan)
    nominal_crossover = nominal_ev.pitch_part(pitch, cap).metrics.get("lowest_crossover", math.nan)
    stage4 = CountedObjective(lambda x: velocity_only_cost(pitch, ev.gains(x, "velocity"), pitch_crossover)[0])
    velocity4_log = grid_then_simplex(stage4, natural_scale(transfer_function(velocity_loop(pitch, params, motor=motor)
                                                                              .signed_plant)),
                                      [cascade_log[3:]],
                                      grid_f=on_nominal(lambda x: velocity_only_cost(
                                          pitch, ev.gains(x, "velocity"), nominal_crossover, nominal_ev)[0]))
    best_log = velocity4_log if stage4(velocity4_log) <= stage4(cascade_log[3:]) else cascade_log[3:]
    velocity = prune_kd(lambda g: velocity_only_cost(pitch, g, pitch_crossover), ev.gains(best_log, "velocity"))
    t_cascade = time.perf_counter() - t0
    say("velocity", f"stage 4 (velocity behind the final pitch loop): kp={velocity.kp:.4g} ki={velocity.ki:.4g} "
        f"kd={velocity.kd:.4g}")

    # 5. yaw rate alone
    t1 = time.perf_counter()
    stage5 = CountedObjective(lambda x: yaw_cost(ev.gains(x, "yaw_rate"))[0])
    yaw_log = grid_then_simplex(stage5, natural_scale(ev.yaw_plant_tf), log_start(start.yaw_rate if start else None),
                                grid_f=on_nominal(lambda x: yaw_cost(ev.gains(x, "yaw_rate"), nominal_ev)[0]))
    yaw = prune_kd(yaw_cost, ev.gains(yaw_log, "yaw_rate"))
    say("yaw_rate", f"designed: kp={yaw.kp:.4g} ki={yaw.ki:.4g} kd={yaw.kd:.4g}")
    t_yaw = time.perf_counter() - t1
    evaluations = {"pitch": stage1.evaluations + stage3.evaluations,
                   "velocity": stage2.evaluations + stage4.evaluations, "yaw_rate": stage5.evaluations}

    # 6. robust design: constraint generation over the pool (module docstring)
    design_models = list(models)
    pool_evaluators = [(label, robot, _Evaluator(robot, tight, motor)) for label, robot in pool]
    model_evaluators = [_Evaluator(robot, tight, motor) for _, robot in design_models]
    for round_ in range(1, rounds + 1 if pool else 1):
        gains = LoopGains(pitch, velocity, yaw)
        scored = sorted(((_violation(e, gains, cap), label, robot) for label, robot, e in pool_evaluators
                         if label not in {lb for lb, _ in design_models}), key=lambda x: -x[0])
        bad = [x for x in scored if x[0] > 0.0]
        say("robust", f"round {round_}: {len(bad)} of {len(scored)} pool robots outside the design set "
            "violate a target" + (f"; adding the worst {min(per_round, len(bad))} to the design set" if bad else ""))
        if not bad:
            break
        for _, label, robot in bad[:per_round]:
            design_models.append((label, robot))
            model_evaluators.append(_Evaluator(robot, tight, motor))
        ev = _Robust([nominal_ev] + model_evaluators, spread)
        t2 = time.perf_counter()
        pitch, velocity, yaw, counts = refine(pitch, velocity, yaw)
        for k, n in counts.items():
            evaluations[k] += n
        t_cascade += time.perf_counter() - t2
        say("robust", f"round {round_} refined: pitch ({pitch.kp:.4g}, {pitch.ki:.4g}, {pitch.kd:.4g}), "
            f"velocity ({velocity.kp:.4g}, {velocity.ki:.4g}, {velocity.kd:.4g}), "
            f"yaw rate ({yaw.kp:.4g}, {yaw.ki:.4g}, {yaw.kd:.4g})")

    nd = targets.delay_samples
    a_p = analyse_loop(pitch_loop(params, motor), pitch, "designed", sample_time_s=ts, delay_samples=nd)
    a_v = analyse_loop(velocity_loop(pitch, params, motor=motor), velocity, "designed", sample_time_s=ts,
                       delay_samples=nd)
    a_y = analyse_loop(yaw_rate_loop(params, motor), yaw, "designed", sample_time_s=ts, delay_samples=nd)
    dp = LoopDesign("pitch", pitch, a_p, tuple(check_targets(a_p, targets)), evaluations["pitch"], t_cascade,
                    nominal_ev.pitch_part(pitch, cap).metrics)
    dv = LoopDesign("velocity", velocity, a_v, tuple(check_targets(a_v, targets, a_p)), evaluations["velocity"],
                    t_cascade, nominal_ev.velocity_part(pitch, velocity,
                                                        dp.search_metrics.get("lowest_crossover", math.nan)).metrics)
    dy = LoopDesign("yaw_rate", yaw, a_y, tuple(check_targets(a_y, targets)), evaluations["yaw_rate"], t_yaw,
                    nominal_ev.yaw_part(yaw).metrics)
    stages = {"stage 1 pitch": pitch1, "stage 2 velocity": velocity2, "stage 3 velocity": velocity3}
    gains = LoopGains(pitch, velocity, yaw)
    robust = None
    if design_models:
        robust = check_models(gains, [("nominal", params or DEFAULT)] + design_models, targets, motor,
                              spread.groups if spread is not None else 1)
        say("robust", f"checked on {len(design_models) + 1} design models: "
            + ("every target holds on each" if robust.met else
               f"{sum(not m.met for m in robust.models)} model(s) fail a target"))
    return Design(gains, dp, dv, dy, stages, robust)


def _violation(ev: _Evaluator, gains: LoopGains, cap: float) -> float:
    """Total normalized target violation of ``gains`` on one model (fast evaluation; an
    unstable loop counts its unstable cost)."""
    pp = ev.pitch_part(gains.pitch, cap)
    if pp.unstable:
        return pp.unstable
    parts = [pp, ev.velocity_part(gains.pitch, gains.velocity, pp.metrics.get("lowest_crossover", math.nan)),
             ev.yaw_part(gains.yaw_rate)]
    return sum(p.unstable for p in parts) + sum(v for p in parts for v in p.violations.values())


def pool_violations(gains: LoopGains, pool: Sequence[tuple[str, Params]], targets: Targets | None = None,
                    motor: Motor | None = None) -> list[tuple[str, float]]:
    """Each pool robot's total normalized target violation under ``gains``, as the robust
    design's constraint generation scores it (stage 6: the fast evaluation on the targets
    tightened by 1 %, the crossover held below the sampled limit); 0 where every target holds.

    A design's gains are a fixed point of the constraint generation when every value is 0:
    a round from them adds no robot and ends the design.
    """
    tight = (targets or Targets()).tightened(0.01)
    return [(label, _violation(_Evaluator(robot, tight, motor), gains, tight.crossover_limit))
            for label, robot in pool]


def analyse_gains(gains: LoopGains, params: Params | None = None, targets: Targets | None = None,
                  label: str = "Table 1", motor: Motor | None = None
                  ) -> tuple[tuple[LoopAnalysis, ...], tuple[TargetCheck, ...]]:
    """Analyse a full gain set (velocity with the pitch loop closed by ``gains.pitch``).

    ``motor``: on the motor-driven robot through the driver
    (:func:`twddr_gen.linear.loops.plant_matrices`); None, the torque model.

    Returns
    -------
    analyses : (pitch, velocity, yaw_rate) LoopAnalysis
    checks : every target check, in loop order
    """
    targets = targets or Targets()
    ts = targets.sample_time_s
    nd = targets.delay_samples
    ap = analyse_loop(pitch_loop(params, motor), gains.pitch, label, sample_time_s=ts, delay_samples=nd)
    av = analyse_loop(velocity_loop(gains.pitch, params, motor=motor), gains.velocity, label, sample_time_s=ts,
                      delay_samples=nd)
    ay = analyse_loop(yaw_rate_loop(params, motor), gains.yaw_rate, label, sample_time_s=ts, delay_samples=nd)
    checks = check_targets(ap, targets) + check_targets(av, targets, ap) + check_targets(ay, targets)
    return (ap, av, ay), tuple(checks)

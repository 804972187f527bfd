r"""Design of the three PID loops against stated targets, for any parameter set.

Method
------
Gains :math:`(K_P, K_I, K_D)` are searched in log space (they stay positive and every
decade weighs the same); the derivative filter :math:`T_f` is held
(``Targets.derivative_filter_s``, 5 ms by default). Costs are integral-error (ITAE)
costs of closed-loop responses, :math:`\int_0^{T_h} t\,|e(t)|\,dt`, computed exactly by
modal decomposition of the closed loop with the PID as :class:`twddr_gen.pid.PID` runs
it (derivative on the measurement). The targets are constraints, handled as an exact
penalty: :math:`J = \sum \ln(\text{ITAE}) + W \sum_j \max(0, v_j)`, :math:`W = 100`,
:math:`v_j` each target's normalized violation; an unstable closed loop costs
:math:`10^3` plus its largest real part (normalized). Targets are tightened by 1 %
during the search so that the final check, made with the full analysis
(:func:`twddr_gen.tune.analysis.analyse_loop`: refined margins, ``control.step_info``,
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

Why stages 1 and 3 (measured on Table 1's parameters): the pitch loop alone is best with
a crossover at the sampling limit and :math:`K_P \approx 6600` N m/rad; but ``pid.PID``
applies :math:`K_P` to the set point, so :math:`v/\alpha_{ref}` then has a
high-frequency gain :math:`\approx 17.4 K_P / \omega` on top of its right-half-plane
zero, and the best velocity loop behind it crosses over at 0.035 rad/s (settling in
about 4 minutes). Holding the pitch crossover near :math:`r z` and refining both loops
together gives a velocity crossover near 2 rad/s with every target met.

Targets (:class:`Targets`, defaults of issue 4): phase margin >= 45 deg; gain margins
>= 6 dB both ways where they exist (upward, and downward for the open-loop unstable
pitch plant); Ms <= 2; pitch crossover >= 5 x velocity crossover; pitch settling < 1 s;
and three that make the continuous design hold for the sampled controller: PM, GM and Ms
are evaluated with the half-sample delay :math:`e^{-sT_s/2}` of the hold, every
crossover stays <= :math:`\omega_s/20 = \pi/(10 T_s)` (314 rad/s at 1 kHz), and the
sampled closed loop is stable (spectral radius < 1 at :math:`T_s`).
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field, replace
from typing import Callable, Sequence

import numpy as np
import scipy.optimize

from ..config.targets import Targets
from ..controllers.cascade import LoopGains
from .loops import (
    PITCH_SIGN,
    VELOCITY_SIGN,
    balance_plant,
    closed_loop_matrices,
    pitch_loop,
    velocity_loop,
    yaw_rate_loop,
)
from ..params import Params
from ..controllers.pid import PIDGains
from .analysis import (
    LoopAnalysis,
    Margins,
    Zpk,
    _cancel_common,
    _closed_loop_zpk,
    analyse_loop,
    frequency_grid,
    loop_margins,
    pid_zpk,
    sampled_closed_loop,
    sampled_setup,
    step_metrics,
    zpk_from_ss,
)

__all__ = [
    "TargetCheck",
    "check_targets",
    "LoopDesign",
    "Design",
    "design_gains",
    "analyse_gains",
]

W_PENALTY: float = 100.0
#: Settling band used during the search (the check uses control.step_info's 2 %): the
#: settling time is discontinuous where a ripple touches the band, so the search keeps
#: ripples 10 % inside it.
SEARCH_SETTLING_BAND: float = 0.018


@dataclass(frozen=True)
class TargetCheck:
    """One target on one loop: ``text`` reads like "PM 52.1 deg >= 45"."""

    loop: str
    name: str
    ok: bool
    text: str
    violation: float = 0.0


def _fmt(x: float, digits: int = 3) -> str:
    if x is None:
        return "-"
    if isinstance(x, float) and not math.isfinite(x):
        return "inf" if x > 0 else ("-inf" if x < 0 else "nan")
    return f"{x:.{digits}g}"


def check_targets(a: LoopAnalysis, targets: Targets, pitch: LoopAnalysis | None = None) -> list[TargetCheck]:
    """Every target that applies to the analysed loop ``a``, checked on the real targets.

    ``pitch`` (the pitch analysis of the same gain set) is needed for the velocity
    loop's crossover-ratio target.
    """
    name = a.loop.name
    out: list[TargetCheck] = []
    m = a.margins_sampled if targets.sample_delay else a.margins
    sfx = " (with T_s/2 delay)" if targets.sample_delay else ""
    need_internal = name == "velocity"
    stable = a.stable and (a.internally_stable or not need_internal)
    what = "closed-loop poles, Nyquist N = -P" + (", every internal mode" if need_internal else "")
    out.append(TargetCheck(name, "stable", stable, f"{'stable' if stable else 'unstable'} ({what})",
                           0.0 if stable else 1.0))
    if not a.stable:
        return out
    if not m.valid:
        out.append(TargetCheck(name, "phase margin", False,
                               f"|L| >= 1 at the Nyquist frequency pi/T_s: no margins{sfx}", 1.0))
        m = a.margins
    else:
        pm_ok = m.pm >= targets.pm_deg
        out.append(TargetCheck(name, "phase margin", pm_ok,
                               f"PM{sfx} {_fmt(m.pm)} deg (target >= {_fmt(targets.pm_deg)})",
                               max(0.0, (targets.pm_deg - m.pm) / targets.pm_deg)))
    if math.isfinite(m.gm_up):
        ok = m.gm_up_db >= targets.gm_db
        out.append(TargetCheck(name, "gain margin up", ok, f"GM up{sfx} {_fmt(m.gm_up_db)} dB (target >= {_fmt(targets.gm_db)})",
                               max(0.0, (targets.gm_db - m.gm_up_db) / targets.gm_db)))
    if m.gm_down is not None:
        down = m.gm_down_db
        ok = down <= -targets.gm_db
        out.append(TargetCheck(name, "gain margin down", ok,
                               f"GM down{sfx} {_fmt(down)} dB (target <= {_fmt(-targets.gm_db)})",
                               max(0.0, (targets.gm_db + down) / targets.gm_db)))
    ok = m.ms <= targets.ms
    out.append(TargetCheck(name, "peak sensitivity", ok, f"Ms{sfx} {_fmt(m.ms)} (target <= {_fmt(targets.ms)})",
                           max(0.0, (m.ms - targets.ms) / targets.ms)))
    wc = a.margins.crossover
    lim = targets.crossover_limit
    ok = (not math.isfinite(wc)) or wc <= lim
    out.append(TargetCheck(name, "crossover limit", ok,
                           f"crossover {_fmt(wc)} rad/s (target <= {_fmt(lim)})", max(0.0, math.log(wc / lim))
                           if math.isfinite(wc) else 0.0))
    ok = a.sampled_radius < 1.0
    out.append(TargetCheck(name, "sampled stability", ok,
                           f"sampled at {a.sample_time_s * 1e3:g} ms: max |z| {a.sampled_radius:.6f} (target < 1)",
                           max(0.0, a.sampled_radius - 1.0)))
    if name == "pitch":
        ts = a.step.settling_time if a.step else math.nan
        ok = math.isfinite(ts) and ts < targets.pitch_settling_s
        out.append(TargetCheck(name, "pitch settling", ok,
                               f"settling {_fmt(ts)} s (target < {_fmt(targets.pitch_settling_s)})",
                               max(0.0, (ts - targets.pitch_settling_s) / targets.pitch_settling_s)
                               if math.isfinite(ts) else 1.0))
    if name == "velocity" and pitch is not None and pitch.stable:
        wp = pitch.margins.lowest_crossover
        ratio = wp / wc if (math.isfinite(wc) and wc > 0) else math.inf
        ok = ratio >= targets.crossover_ratio
        out.append(TargetCheck(name, "crossover ratio", ok,
                               f"pitch/velocity crossover ratio {_fmt(ratio)} (target >= {_fmt(targets.crossover_ratio)})",
                               max(0.0, math.log(targets.crossover_ratio / ratio)) if ratio > 0 else 1.0))
    return out



# ------------------------------------------------------------------------ fast evaluation
class _Modal:
    """Eigen-decomposition of a closed loop, reused for several responses."""

    def __init__(self, A: np.ndarray) -> None:
        self.lam, self.V = np.linalg.eig(A)
        self.ok = bool(np.linalg.cond(self.V) < 1e8)
        self.scale = max(1.0, float(np.max(np.abs(self.lam)))) if self.lam.size else 1.0
        self.small = np.abs(self.lam) < 1e-9 * self.scale

    def hidden_origin(self) -> int:
        return int(np.sum(self.small))

    def _coef(self, b: np.ndarray, c: np.ndarray) -> np.ndarray:
        return (c @ self.V) * np.linalg.solve(self.V, b.astype(complex))

    def step(self, b: np.ndarray, c: np.ndarray, d: float, t: np.ndarray) -> tuple[np.ndarray, float]:
        coef = self._coef(b, c)
        lam = np.where(self.small, 1.0, self.lam)
        with np.errstate(over="ignore", invalid="ignore"):
            phi = np.where(self.small[:, None], t[None, :], np.expm1(np.outer(self.lam, t)) / lam[:, None])
        y = d + np.real(coef @ phi)
        big = np.abs(coef) > 1e-9 * max(float(np.max(np.abs(coef))), 1e-300)
        if np.any(big & (self.lam.real >= -1e-9 * self.scale)):
            return y, math.inf
        return y, float(d + np.real(np.sum(np.where(self.small, 0.0, -coef / lam))))

    def impulse(self, b: np.ndarray, c: np.ndarray, t: np.ndarray) -> np.ndarray:
        with np.errstate(over="ignore"):
            return np.real(self._coef(b, c) @ np.exp(np.outer(self.lam, t)))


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


class _Context:
    """Everything fixed for one parameter set and one set of (tightened) targets."""

    def __init__(self, params: Params | None, targets: Targets) -> None:
        self.params = params
        self.targets = targets
        self.tf = targets.derivative_filter_s
        self.delay = targets.sample_time_s / 2.0 if targets.sample_delay else 0.0
        ts = targets.sample_time_s
        # pitch
        self.pitch = pitch_loop(params)
        self.Ga = zpk_from_ss(self.pitch.signed_plant)
        bp = balance_plant(params)
        self.bp = bp
        self.bd = np.asarray(self.pitch.disturbance_b, float)
        self.pitch_sampled = sampled_setup(self.pitch, ts)
        # v/alpha of the plant (the common poles cancel): v/alpha_ref = Q * alpha/alpha_ref
        import control as ct
        Pa = zpk_from_ss(ct.ss(bp.A, bp.B, bp.C[0:1], bp.D[0:1]))
        Pv = zpk_from_ss(ct.ss(bp.A, bp.B, bp.C[1:2], bp.D[1:2]))
        z, p = _cancel_common(np.concatenate([Pv.zeros, Pa.poles]), np.concatenate([Pv.poles, Pa.zeros]))
        self.Q = Zpk.make(z, p, Pv.gain / Pa.gain)
        rhp = Pv.zeros[Pv.zeros.real > 1e-9]
        self.z_rhp = float(np.min(np.abs(rhp))) if rhp.size else math.nan
        names = list(bp.output_labels)
        self.c_alpha = bp.C[names.index("alpha")][None, :]
        self.c_v = bp.C[names.index("v")]
        self.cascade_zoh = self.pitch_sampled[4]
        # yaw
        self.yaw = yaw_rate_loop(params)
        self.Gy = zpk_from_ss(self.yaw.signed_plant)
        self.yaw_sampled = sampled_setup(self.yaw, ts)
        # horizons and time grids
        cap = targets.crossover_limit
        self.t_pitch = np.linspace(0.0, 3.0 * targets.pitch_settling_s, 500)
        wv = self.z_rhp if math.isfinite(self.z_rhp) else cap / targets.crossover_ratio ** 2
        self.t_vel = np.linspace(0.0, 100.0 / wv, 500)
        mags = np.abs(self.Gy.poles[self.Gy.poles != 0])
        wy = min(cap, float(mags.min())) if mags.size else cap
        self.t_yaw = np.linspace(0.0, 25.0 / wy, 400)

    def gains(self, x: Sequence[float]) -> PIDGains:
        k = np.exp(np.clip(np.asarray(x, float), -40.0, 40.0))
        return PIDGains(float(k[0]), float(k[1]), float(k[2]), self.tf)

    # -- shared frequency-domain checks
    def _freq(self, part: _Part, L: Zpk, cap: float) -> Margins:
        tg = self.targets
        Ld = L.with_delay(self.delay)
        m = loop_margins(Ld, frequency_grid(Ld, 40), refine=False)
        v = part.violations
        if not m.valid:
            v["phase margin"] = 1.0
        elif m.gain_crossovers:
            v["phase margin"] = max(0.0, (tg.pm_deg - m.pm) / tg.pm_deg)
        v["gain margin up"] = max(0.0, (tg.gm_db - m.gm_up_db) / tg.gm_db) if math.isfinite(m.gm_up) else 0.0
        if m.gm_down is not None and m.gm_down > 0:
            v["gain margin down"] = max(0.0, (tg.gm_db + m.gm_down_db) / tg.gm_db)
        v["peak sensitivity"] = max(0.0, (m.ms - tg.ms) / (tg.ms - 1.0))
        wc = m.crossover
        v["crossover limit"] = max(0.0, math.log(wc / cap)) if math.isfinite(wc) else 0.0
        part.metrics.update(pm=m.pm, gm_up_db=m.gm_up_db, ms=m.ms, crossover=wc,
                            lowest_crossover=m.lowest_crossover,
                            gm_down_db=m.gm_down_db if m.gm_down is not None else math.nan)
        part.margins = m
        return m

    def _sampled(self, part: _Part, setup, chain, hidden: int) -> None:
        a, b, meas, _, zoh = setup
        Phi, _ = sampled_closed_loop(a, b, meas, chain, self.targets.sample_time_s, zoh=zoh)
        z = np.linalg.eigvals(Phi)
        if hidden:  # equilibrium families (s = 0) map to z = 1 exactly
            z = np.delete(z, np.argsort(np.abs(z - 1.0))[:hidden])
        rho = float(np.max(np.abs(z)))
        part.violations["sampled stability"] = max(0.0, (rho - (1.0 - 1e-7)) * 1e3)
        part.metrics["sampled_radius"] = rho

    # -- the three loops
    def pitch_part(self, ga: PIDGains, cap: float) -> _Part:
        part = _Part()
        La = pid_zpk(ga) * self.Ga
        part.unstable = _unstable_cost(La.closed_loop_poles())
        if part.unstable:
            return part
        self._freq(part, La, cap)
        A, B, C, D = closed_loop_matrices(self.bp.A, self.bp.B, self.c_alpha, ga, PITCH_SIGN)
        md = _Modal(A)
        t = self.t_pitch
        y, yf = md.step(B[:, 0], C[0], float(D[0, 0]), t)
        if not (math.isfinite(yf) and yf != 0.0):
            part.unstable = 1e3
            return part
        part.log_costs["setpoint"] = math.log(_itae(t, 1.0 - y / yf) / t[-1] ** 2)
        bd = np.concatenate([self.bd, np.zeros(A.shape[0] - self.bd.size)])
        part.log_costs["disturbance"] = math.log(_itae(t, md.impulse(bd, C[0], t)))
        # a 1.8 % band in the search: settling time jumps where a ripple touches the band edge
        sm = step_metrics(t, y, yf, threshold=SEARCH_SETTLING_BAND)
        ts = sm.settling_time if math.isfinite(sm.settling_time) else 2.0 * t[-1]
        part.violations["pitch settling"] = max(0.0, (ts - self.targets.pitch_settling_s)
                                                / self.targets.pitch_settling_s)
        part.metrics["settling"] = sm.settling_time
        self._sampled(part, self.pitch_sampled, [(ga, PITCH_SIGN)], md.hidden_origin())
        return part

    def velocity_part(self, ga: PIDGains, gv: PIDGains, pitch_lowest_crossover: float) -> _Part:
        part = _Part()
        La = pid_zpk(ga) * self.Ga
        Ca = pid_zpk(PIDGains(ga.kp, ga.ki, 0.0, ga.derivative_filter_s))
        Tr = _closed_loop_zpk(Ca * self.Ga, La)  # alpha/alpha_ref
        Gv = self.Q * Tr
        Gv = Zpk(Gv.zeros, Gv.poles, Gv.gain * VELOCITY_SIGN)
        Lv = pid_zpk(gv) * Gv
        part.unstable = _unstable_cost(Lv.closed_loop_poles())
        if part.unstable:
            return part
        m = self._freq(part, Lv, self.targets.crossover_limit)
        wc = m.crossover
        lim = pitch_lowest_crossover / self.targets.crossover_ratio
        part.violations["crossover ratio"] = max(0.0, math.log(wc / lim)) if math.isfinite(wc) else 0.0
        Aa, Ba, _, _ = closed_loop_matrices(self.bp.A, self.bp.B, self.c_alpha, ga, PITCH_SIGN)
        cv = np.zeros((1, Aa.shape[0]))
        cv[0, : self.c_v.size] = self.c_v
        A, B, C, D = closed_loop_matrices(Aa, Ba, cv, gv, VELOCITY_SIGN)
        md = _Modal(A)
        t = self.t_vel
        y, yf = md.step(B[:, 0], C[0], float(D[0, 0]), t)
        if not (math.isfinite(yf) and yf != 0.0):
            part.unstable = 1e3
            return part
        part.log_costs["setpoint"] = math.log(_itae(t, 1.0 - y / yf) / t[-1] ** 2)
        bd = np.concatenate([self.bd, np.zeros(A.shape[0] - self.bd.size)])
        yd, _ = md.step(bd, C[0], 0.0, t)
        part.log_costs["disturbance"] = math.log(_itae(t, yd))
        part.metrics["settling"] = step_metrics(t, y, yf).settling_time
        self._sampled(part, self.pitch_sampled_cascade(), [(gv, VELOCITY_SIGN), (ga, PITCH_SIGN)],
                      md.hidden_origin())
        return part

    def pitch_sampled_cascade(self):
        a, b, _, _, zoh = self.pitch_sampled
        names = list(self.bp.output_labels)
        meas = [self.bp.C[names.index("v")], self.bp.C[names.index("alpha")]]
        return a, b, meas, None, zoh

    def yaw_part(self, gy: PIDGains) -> _Part:
        part = _Part()
        L = pid_zpk(gy) * self.Gy
        part.unstable = _unstable_cost(L.closed_loop_poles())
        if part.unstable:
            return part
        self._freq(part, L, self.targets.crossover_limit)
        p = self.yaw.plant
        A, B, C, D = closed_loop_matrices(p.A, p.B, p.C, gy, self.yaw.sign)
        md = _Modal(A)
        t = self.t_yaw
        y, yf = md.step(B[:, 0], C[0], float(D[0, 0]), t)
        if not (math.isfinite(yf) and yf != 0.0):
            part.unstable = 1e3
            return part
        part.log_costs["setpoint"] = math.log(_itae(t, 1.0 - y / yf) / t[-1] ** 2)
        bd = np.concatenate([np.asarray(self.yaw.disturbance_b, float), np.zeros(A.shape[0] - 1)])
        yd, _ = md.step(bd, C[0], 0.0, t)
        part.log_costs["disturbance"] = math.log(_itae(t, yd))
        part.metrics["settling"] = step_metrics(t, y, yf).settling_time
        self._sampled(part, self.yaw_sampled, [(gy, self.yaw.sign)], md.hidden_origin())
        return part


def _total(parts: Sequence[_Part], cost_parts: Sequence[_Part]) -> float:
    """Penalized cost: unstable parts dominate; else log costs plus W times violations."""
    bad = sum(p.unstable for p in parts)
    if bad:
        return bad
    cost = sum(sum(p.log_costs.values()) for p in cost_parts)
    return cost + W_PENALTY * sum(sum(p.violations.values()) for p in parts)


class _Counted:
    """A cached, counted objective over log-gains."""

    def __init__(self, fn: Callable[[np.ndarray], float]) -> None:
        self.fn = fn
        self.cache: dict[tuple[float, ...], float] = {}

    def __call__(self, x: np.ndarray) -> float:
        key = tuple(np.round(np.asarray(x, float), 12))
        if key not in self.cache:
            self.cache[key] = float(self.fn(np.asarray(x, float)))
        return self.cache[key]

    @property
    def evaluations(self) -> int:
        return len(self.cache)


def _natural_scale(G: Zpk) -> np.ndarray:
    mags = np.abs(np.concatenate([G.zeros, G.poles]))
    mags = mags[mags > 0]
    wn = float(np.exp(np.mean(np.log(mags)))) if mags.size else 1.0
    kp = 1.0 / abs(complex(G(1j * wn)))
    return np.log([kp, kp * wn, kp / wn])


def _nelder_mead(f: _Counted, x0: np.ndarray, maxfev: int, step: float = math.log(3.0)) -> tuple[np.ndarray, float]:
    n = x0.size
    simplex = x0 + step * np.vstack([np.zeros(n), np.eye(n)])
    res = scipy.optimize.minimize(f, x0, method="Nelder-Mead",
                                  options={"maxfev": maxfev, "xatol": 1e-3, "fatol": 1e-5,
                                           "initial_simplex": simplex, "adaptive": n > 3})
    return np.asarray(res.x), float(res.fun)


def _search3(f: _Counted, center: np.ndarray, extra: Sequence[np.ndarray] = ()) -> np.ndarray:
    """Grid of 7^3 log-gains (one decade apart, +-3 decades) around ``center``, then Nelder-Mead
    from the three best grid points and from ``extra``, and once more from the best."""
    offsets = math.log(10.0) * np.arange(-3.0, 4.0)
    grid = np.array(np.meshgrid(offsets, offsets, offsets, indexing="ij")).reshape(3, -1).T + center
    costs = np.array([f(x) for x in grid])
    starts = [grid[i] for i in np.argsort(costs)[:3]] + [np.asarray(x, float) for x in extra]
    best_x, best_c = starts[0], f(starts[0])
    for x in starts:
        xr, cr = _nelder_mead(f, x, 250)
        if cr < best_c:
            best_x, best_c = xr, cr
    xr, cr = _nelder_mead(f, best_x, 250)
    return xr if cr < best_c else best_x


def _log_start(g: PIDGains | None) -> list[np.ndarray]:
    if g is None or min(g.kp, g.ki, g.kd) <= 0:
        return []
    return [np.log([g.kp, g.ki, g.kd])]


def _feasible_cost(parts: Sequence[_Part], cost_parts: Sequence[_Part]) -> tuple[float, bool]:
    c = _total(parts, cost_parts)
    ok = not any(p.unstable for p in parts) and all(v == 0.0 for p in parts for v in p.violations.values())
    return c, ok


def _prune_kd(cost: Callable[[PIDGains], tuple[float, bool]], g: PIDGains, slack: float = 0.01) -> PIDGains:
    """``kd = 0`` exactly when the derivative term is negligible.

    The log-gain search cannot reach 0; a gain it drives to 1e-10 means "no derivative".
    Zero is taken when the penalized cost rises by less than ``slack`` and every target
    still holds (or the candidate was infeasible anyway and does not get worse).
    """
    if g.kd == 0.0:
        return g
    c0, ok0 = cost(g)
    trial = replace(g, kd=0.0)
    c1, ok1 = cost(trial)
    if c1 <= c0 + slack and (ok1 or not ok0):
        return trial
    return g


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
class Design:
    """Designed gains of the three loops with their analyses and target checks."""

    gains: LoopGains
    pitch: LoopDesign
    velocity: LoopDesign
    yaw_rate: LoopDesign
    stage_gains: dict[str, LoopGains | PIDGains] = field(default_factory=dict)

    @property
    def loops(self) -> tuple[LoopDesign, LoopDesign, LoopDesign]:
        return (self.pitch, self.velocity, self.yaw_rate)

    @property
    def analyses(self) -> tuple[LoopAnalysis, LoopAnalysis, LoopAnalysis]:
        return tuple(d.analysis for d in self.loops)  # type: ignore[return-value]

    @property
    def met(self) -> bool:
        return all(d.met for d in self.loops)

    def failures(self) -> list[TargetCheck]:
        return [c for d in self.loops for c in d.checks if not c.ok]


def design_gains(params: Params | None = None, targets: Targets | None = None,
                 start: LoopGains | None = None,
                 progress: Callable[[str, str], None] | None = None) -> Design:
    """Design pitch, velocity and yaw-rate gains (method in the module docstring).

    Parameters
    ----------
    params : Params, optional
        Robot parameters (Table 1 by default).
    targets : Targets, optional
    start : LoopGains, optional
        Extra starting points (e.g. Table 1's gains).
    progress : callable, optional
        ``progress(loop, message)`` after each stage.

    Returns
    -------
    Design
        Check ``design.met`` / ``design.failures()``: when no gains meet every target,
        the gains are the best found (least total violation) and the failing checks say
        which target failed and by how much.

    Raises
    ------
    twddr_gen.loops.LoopPlantError
        A loop plant is uncontrollable.
    """
    targets = targets or Targets()
    tight = targets.tightened(0.01)
    ctx = _Context(params, tight)
    say = progress or (lambda loop, msg: None)
    ts = targets.sample_time_s

    # 1. pitch alone, crossover held near r z
    t0 = time.perf_counter()
    cap1 = tight.crossover_limit
    if math.isfinite(ctx.z_rhp):
        cap1 = min(cap1, targets.crossover_ratio * ctx.z_rhp)
    f1 = _Counted(lambda x: _total([p := ctx.pitch_part(ctx.gains(x), cap1)], [p]))
    xa = _search3(f1, _natural_scale(ctx.Ga), _log_start(start.pitch if start else None))
    ga1 = ctx.gains(xa)
    say("pitch", f"stage 1 (pitch alone): kp={ga1.kp:.4g} ki={ga1.ki:.4g} kd={ga1.kd:.4g}")

    # 2. velocity with the stage-1 pitch loop closed
    pa1 = ctx.pitch_part(ga1, tight.crossover_limit)
    wa1 = pa1.metrics.get("lowest_crossover", math.nan)
    Gv1 = velocity_loop(ga1, params)
    f2 = _Counted(lambda x: _total([p := ctx.velocity_part(ga1, ctx.gains(x), wa1)], [p]))
    xv = _search3(f2, _natural_scale(zpk_from_ss(Gv1.signed_plant)),
                  _log_start(start.velocity if start else None))
    gv2 = ctx.gains(xv)
    say("velocity", f"stage 2 (velocity, stage-1 pitch closed): kp={gv2.kp:.4g} ki={gv2.ki:.4g} kd={gv2.kd:.4g}")

    # 3. cascade refinement of the six gains
    def f3_fn(x: np.ndarray) -> float:
        pa = ctx.pitch_part(ctx.gains(x[:3]), tight.crossover_limit)
        if pa.unstable:
            return pa.unstable + 1e3
        pv = ctx.velocity_part(ctx.gains(x[:3]), ctx.gains(x[3:]), pa.metrics["lowest_crossover"])
        return _total([pa, pv], [pv])

    f3 = _Counted(f3_fn)
    x6 = np.concatenate([xa, xv])
    best6, c6 = x6, f3(x6)
    for budget in (1200, 600):
        xr, cr = _nelder_mead(f3, best6, budget)
        if cr >= c6 - 1e-4:
            break
        best6, c6 = xr, cr
    gv3 = ctx.gains(best6[3:])

    def cascade_cost(ga_: PIDGains) -> tuple[float, bool]:
        pa = ctx.pitch_part(ga_, tight.crossover_limit)
        if pa.unstable:
            return pa.unstable + 1e3, False
        pv = ctx.velocity_part(ga_, gv3, pa.metrics["lowest_crossover"])
        return _feasible_cost([pa, pv], [pv])

    ga = _prune_kd(cascade_cost, ctx.gains(best6[:3]))
    say("pitch", f"stage 3 (cascade refined): kp={ga.kp:.4g} ki={ga.ki:.4g} kd={ga.kd:.4g}")

    # 4. velocity again, alone, behind the final pitch loop (a wider search than stage 3's)
    wa = ctx.pitch_part(ga, tight.crossover_limit).metrics.get("lowest_crossover", math.nan)

    def velocity_cost(gv_: PIDGains) -> tuple[float, bool]:
        pv = ctx.velocity_part(ga, gv_, wa)
        return _feasible_cost([pv], [pv])

    f4 = _Counted(lambda x: velocity_cost(ctx.gains(x))[0])
    xv4 = _search3(f4, _natural_scale(zpk_from_ss(velocity_loop(ga, params).signed_plant)), [best6[3:]])
    gv = ctx.gains(xv4 if f4(xv4) <= f4(best6[3:]) else best6[3:])
    gv = _prune_kd(velocity_cost, gv)
    t_cascade = time.perf_counter() - t0
    a_p = analyse_loop(pitch_loop(params), ga, "designed", sample_time_s=ts)
    a_v = analyse_loop(velocity_loop(ga, params), gv, "designed", sample_time_s=ts)
    dp = LoopDesign("pitch", ga, a_p, tuple(check_targets(a_p, targets)), f1.evaluations + f3.evaluations,
                    t_cascade, ctx.pitch_part(ga, tight.crossover_limit).metrics)
    dv = LoopDesign("velocity", gv, a_v, tuple(check_targets(a_v, targets, a_p)), f2.evaluations + f4.evaluations,
                    t_cascade, ctx.velocity_part(ga, gv, dp.search_metrics.get("lowest_crossover", math.nan)).metrics)
    say("velocity", f"stage 4 (velocity behind the final pitch loop): kp={gv.kp:.4g} ki={gv.ki:.4g} kd={gv.kd:.4g}")

    # 5. yaw rate alone
    t1 = time.perf_counter()
    f5 = _Counted(lambda x: _total([p := ctx.yaw_part(ctx.gains(x))], [p]))
    xy = _search3(f5, _natural_scale(ctx.Gy), _log_start(start.yaw_rate if start else None))
    gy = _prune_kd(lambda g: _feasible_cost([p := ctx.yaw_part(g)], [p]), ctx.gains(xy))
    a_y = analyse_loop(yaw_rate_loop(params), gy, "designed", sample_time_s=ts)
    dy = LoopDesign("yaw_rate", gy, a_y, tuple(check_targets(a_y, targets)), f5.evaluations,
                    time.perf_counter() - t1, ctx.yaw_part(gy).metrics)
    say("yaw_rate", f"designed: kp={gy.kp:.4g} ki={gy.ki:.4g} kd={gy.kd:.4g}")
    stages = {"stage 1 pitch": ga1, "stage 2 velocity": gv2, "stage 3 velocity": gv3}
    return Design(LoopGains(ga, gv, gy), dp, dv, dy, stages)


def analyse_gains(gains: LoopGains, params: Params | None = None, targets: Targets | None = None,
                  label: str = "Table 1") -> tuple[tuple[LoopAnalysis, ...], tuple[TargetCheck, ...]]:
    """Analyse a full gain set (velocity with the pitch loop closed by ``gains.pitch``).

    Returns
    -------
    analyses : (pitch, velocity, yaw_rate) LoopAnalysis
    checks : every target check, in loop order
    """
    targets = targets or Targets()
    ts = targets.sample_time_s
    ap = analyse_loop(pitch_loop(params), gains.pitch, label, sample_time_s=ts)
    av = analyse_loop(velocity_loop(gains.pitch, params), gains.velocity, label, sample_time_s=ts)
    ay = analyse_loop(yaw_rate_loop(params), gains.yaw_rate, label, sample_time_s=ts)
    checks = check_targets(ap, targets) + check_targets(av, targets, ap) + check_targets(ay, targets)
    return (ap, av, ay), tuple(checks)

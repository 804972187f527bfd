r"""Analysis of one PID loop: stability, margins, sensitivity, step response, sampled check.

For a loop with signed plant :math:`G = \sigma P` (:class:`twddr_gen.loops.Loop`) and the
PID of paper eq. (68) with a derivative filter,

.. math::

    C(s) = K_P + \frac{K_I}{s} + \frac{K_D s}{T_f s + 1}, \qquad L(s) = C(s)\,G(s),

this module reports

* **stability** from the closed-loop poles (roots of :math:`1 + L`, i.e. the eigenvalues
  of the state-space interconnection) *and* the Nyquist criterion: the encirclement
  count :math:`N` of :math:`-1` by :math:`L(j\omega)` (``control.nyquist_response``,
  positive clockwise) must equal :math:`-P`, :math:`P` the open-loop right-half-plane
  poles. Margins alone never decide stability (an unstable plant has a gain-reduction
  margin).
* **gain margins both ways**: each crossing of the negative real axis, at a factor
  :math:`k_i = -1/\operatorname{Re} L(j\omega_i)`, is a gain at which a closed-loop pole
  sits on the imaginary axis. With the loop stable at :math:`k = 1` the stable range is
  :math:`(k_\downarrow, k_\uparrow)`, :math:`k_\uparrow = \min\{k_i > 1\}` (the usual
  upward margin) and :math:`k_\downarrow = \max\{k_i < 1\}` (the gain-reduction margin of
  an open-loop unstable plant: lowering the gain below it destabilizes). Both are given
  in dB (:math:`k_\downarrow` is negative in dB); a crossing at :math:`\omega = 0` counts
  (pitch loop: :math:`L(0)` is finite and negative).
* **phase margin** at every gain crossover :math:`|L(j\omega_c)| = 1`, as
  ``control.stability_margins`` defines it (:math:`\angle L \bmod 360° - 180°`); the
  worst one is reported.
* **peak sensitivity** :math:`M_s = \max_\omega |1/(1 + L(j\omega))|`.
* **step response** of the set point to the measurement, with the PID as
  :class:`twddr_gen.pid.PID` implements it (derivative on the measurement, so the set
  point path is :math:`K_P + K_I/s`): rise (10-90 %), 2 % settling, overshoot, as
  ``control.step_info`` defines them.
* **sampled-data check**: the closed loop with the plant held by a zero-order hold and
  the PID discretized exactly as ``pid.PID`` runs it (backward-Euler filter,
  forward-Euler integrator) at :math:`T_s`; spectral radius < 1 means stable when sampled.

Pole/zero cancellation at the origin (PITFALLS.md). The pitch plant has a zero at
:math:`s = 0` that cancels the PID integrator; a product of transfer functions keeps a
residue (a zero at 1e-13 next to a pole at 0) that breaks margins and Nyquist counts.
Here every transfer function is held as zeros, poles and gain (:class:`Zpk`); roots with
:math:`|r| < 10^{-9} \max(1, \max|\text{roots}|)` are snapped to exactly 0 and cancelled
in pairs. The cancelled mode stays in the state-space interconnection and is reported
as a *hidden mode* (for the pitch loop: the speed drift at :math:`s = 0`, unobservable
from :math:`\alpha`, which the velocity loop closes).
"""

from __future__ import annotations

import math
import warnings
from dataclasses import dataclass, field
from typing import Any, Sequence

import control as ct
import numpy as np
import scipy.linalg
import scipy.optimize

from ..controllers.cascade import PITCH_SIGN
from ..controllers.pid import DEFAULT_SAMPLE_TIME_S, PIDGains
from .loops import Loop, LoopPlantError, closed_loop_matrices
from .pid import pid_transfer_function

__all__ = [
    "ORIGIN_RTOL",
    "DISTURBANCE_PULSES",
    "Zpk",
    "zpk_from_ss",
    "pid_zpk",
    "Margins",
    "loop_margins",
    "frequency_grid",
    "StepMetrics",
    "step_metrics",
    "modal_step",
    "modal_impulse",
    "sampled_closed_loop",
    "sampled_setup",
    "sampled_spectral_radius",
    "LoopAnalysis",
    "analyse_loop",
]

#: Roots closer to the origin than this times max(1, largest root magnitude) are exactly 0.
ORIGIN_RTOL: float = 1e-9

#: Disturbance pulses of the paper's experiments, (amplitude, width [s]): 7.1 applies
#: ``F_d`` pulses of up to 50 N lasting 5 % of a 1 s period; 7.2 applies ``tau_d`` pulses
#: of up to 20 N m (the same width is assumed; the paper gives none).
DISTURBANCE_PULSES: dict[str, tuple[float, float]] = {"F_d": (50.0, 0.05), "tau_d": (20.0, 0.05)}


# ------------------------------------------------------------------------ rational SISO
@dataclass(frozen=True)
class Zpk:
    """A real SISO rational function ``gain * prod(s - zeros) / prod(s - poles)``.

    Roots at the origin are exactly 0.0 and never appear as both a zero and a pole.
    An optional pure ``delay`` [s] multiplies the frequency response by ``exp(-s delay)``
    (used for the half-sample delay of a sampled controller); it does not enter
    :meth:`closed_loop_poles`, :meth:`tf` or :meth:`dc`.
    """

    zeros: np.ndarray
    poles: np.ndarray
    gain: float
    delay: float = 0.0

    @staticmethod
    def make(zeros: Any, poles: Any, gain: float) -> "Zpk":
        """Build, snapping near-origin roots to 0 and cancelling origin pairs."""
        z = np.atleast_1d(np.asarray(zeros, dtype=complex)).ravel()
        p = np.atleast_1d(np.asarray(poles, dtype=complex)).ravel()
        allr = np.concatenate([z, p])
        scale = max(1.0, float(np.max(np.abs(allr)))) if allr.size else 1.0
        tol = ORIGIN_RTOL * scale
        z = np.where(np.abs(z) < tol, 0.0, z)
        p = np.where(np.abs(p) < tol, 0.0, p)
        nz0, np0 = int(np.sum(z == 0)), int(np.sum(p == 0))
        k = min(nz0, np0)
        if k:
            z = np.concatenate([z[z != 0], np.zeros(nz0 - k, complex)])
            p = np.concatenate([p[p != 0], np.zeros(np0 - k, complex)])
        return Zpk(_conj_clean(z), _conj_clean(p), float(gain))

    def __call__(self, s: Any) -> np.ndarray:
        s = np.asarray(s, dtype=complex)
        num = self.gain * np.prod(s[..., None] - self.zeros, axis=-1)
        den = np.prod(s[..., None] - self.poles, axis=-1)
        with np.errstate(divide="ignore", invalid="ignore"):
            out = num / den
        return out * np.exp(-s * self.delay) if self.delay else out

    def __mul__(self, other: "Zpk") -> "Zpk":
        out = Zpk.make(np.concatenate([self.zeros, other.zeros]), np.concatenate([self.poles, other.poles]),
                       self.gain * other.gain)
        return Zpk(out.zeros, out.poles, out.gain, self.delay + other.delay)

    def with_delay(self, delay: float) -> "Zpk":
        """The same rational part with a pure delay [s]."""
        return Zpk(self.zeros, self.poles, self.gain, float(delay))

    @property
    def origin_poles(self) -> int:
        """Number of poles at s = 0 (integrators) after cancellation."""
        return int(np.sum(self.poles == 0))

    @property
    def origin_zeros(self) -> int:
        return int(np.sum(self.zeros == 0))

    @property
    def relative_degree(self) -> int:
        return self.poles.size - self.zeros.size

    def num(self) -> np.ndarray:
        """Numerator coefficients (real, highest power first)."""
        return self.gain * np.real(np.poly(self.zeros)) if self.zeros.size else np.array([self.gain])

    def den(self) -> np.ndarray:
        return np.real(np.poly(self.poles)) if self.poles.size else np.array([1.0])

    def dc(self) -> float:
        """Limit at s -> 0: finite real, +-inf with integrators, 0 with zeros at 0."""
        if self.origin_poles > self.origin_zeros:
            return math.copysign(math.inf, self._nonzero_gain())
        if self.origin_zeros > self.origin_poles:
            return 0.0
        return self._nonzero_gain()

    def _nonzero_gain(self) -> float:
        z = self.zeros[self.zeros != 0]
        p = self.poles[self.poles != 0]
        return float(np.real(self.gain * np.prod(-z) / np.prod(-p)))

    def closed_loop_poles(self) -> np.ndarray:
        """Roots of ``den + num`` (the poles of ``L/(1+L)``, unity negative feedback)."""
        den, num = self.den(), self.num()
        return np.roots(np.polyadd(den, num))

    def tf(self, inputs: str = "u", outputs: str = "y", name: str | None = None) -> ct.TransferFunction:
        """As a ``control.TransferFunction`` (exact zeros at the origin, no residue)."""
        return ct.tf(self.num(), self.den(), inputs=inputs, outputs=outputs, name=name)


def _conj_clean(r: np.ndarray) -> np.ndarray:
    """Make real roots exactly real (|imag| tiny) so polynomials stay real."""
    r = np.asarray(r, dtype=complex)
    small = np.abs(r.imag) <= 1e-12 * np.maximum(1.0, np.abs(r))
    return np.where(small, r.real + 0j, r)


def _ss_freq(A: np.ndarray, B: np.ndarray, C: np.ndarray, D: np.ndarray, s: complex) -> complex:
    n = A.shape[0]
    if n == 0:
        return complex(D[0, 0])
    x = np.linalg.solve(s * np.eye(n) - A, B[:, 0])
    return complex(C[0] @ x + D[0, 0])


def zpk_from_ss(sys: ct.StateSpace) -> Zpk:
    """Zeros, poles and gain of a SISO state-space system, origin pairs cancelled.

    Poles are ``eig(A)``, zeros the invariant zeros (``control.zeros``); the gain is
    fitted to the frequency response and the result checked against it at several
    frequencies (relative error < 1e-6, else ``RuntimeError``).
    """
    A, B, C, D = (np.atleast_2d(np.asarray(m, dtype=float)) for m in (sys.A, sys.B, sys.C, sys.D))
    poles = np.linalg.eigvals(A) if A.size else np.zeros(0)
    zeros = np.asarray(ct.zeros(sys), dtype=complex) if A.size else np.zeros(0)
    zeros = zeros[np.isfinite(zeros)]
    shape = Zpk.make(zeros, poles, 1.0)
    mags = np.abs(np.concatenate([shape.zeros, shape.poles]))
    mags = mags[mags > 0]
    w0 = float(np.exp(np.mean(np.log(mags)))) if mags.size else 1.0
    probes = w0 * np.array([1.37, 0.291, 3.71, 0.0529, 17.3])
    g0 = _ss_freq(A, B, C, D, 1j * probes[0])
    if g0 == 0:
        return Zpk(np.zeros(0), np.zeros(0), 0.0)
    k = g0 / complex(shape(1j * probes[0]))
    gain = float(k.real)
    out = Zpk(shape.zeros, shape.poles, gain)
    for w in probes[1:]:
        ref = _ss_freq(A, B, C, D, 1j * w)
        got = complex(out(1j * w))
        if abs(got - ref) > 1e-6 * max(abs(ref), 1e-300):
            raise RuntimeError(f"zero/pole/gain fit of {sys.name} disagrees with its state space at {w:.3g} rad/s")
    return out


def _quadratic_roots(a: float, b: float, c: float) -> np.ndarray:
    """Roots of a s^2 + b s + c (a != 0), numerically stable form."""
    disc = b * b - 4.0 * a * c
    if disc >= 0.0:
        q = -0.5 * (b + math.copysign(math.sqrt(disc), b if b != 0 else 1.0))
        r1 = q / a
        r2 = c / q if q != 0 else -b / a - r1
        return np.array([r1, r2], dtype=complex)
    re, im = -b / (2.0 * a), math.sqrt(-disc) / (2.0 * abs(a))
    return np.array([re + 1j * im, re - 1j * im])


def pid_zpk(gains: PIDGains) -> Zpk:
    """The PID :math:`C(s)` of :func:`twddr_gen.pid.pid_transfer_function` as a :class:`Zpk`.

    .. math::

        C(s) = \frac{(K_P T_f + K_D) s^2 + (K_P + K_I T_f) s + K_I}{T_f s^2 + s}
    """
    kp, ki, kd, tf_ = gains.kp, gains.ki, gains.kd, gains.derivative_filter_s
    if kd != 0.0 and not tf_ > 0.0:
        raise LoopPlantError(
            f"derivative_filter_s = {tf_!r} s with kd = {kd!r} makes the PID improper; "
            "give derivative_filter_s > 0 (e.g. 0.005)"
        )
    if kd != 0.0:
        a, b = kp * tf_ + kd, kp + ki * tf_
        poles = [0.0, -1.0 / tf_] if ki != 0.0 else [-1.0 / tf_]
        zeros = _quadratic_roots(a, b, ki) if ki != 0.0 else np.array([-b / a])
        return Zpk(_conj_clean(zeros), np.array(poles, complex), a / tf_)
    if ki != 0.0:
        if kp == 0.0:
            return Zpk(np.zeros(0, complex), np.zeros(1, complex), ki)
        return Zpk(np.array([-ki / kp], complex), np.zeros(1, complex), kp)
    return Zpk(np.zeros(0, complex), np.zeros(0, complex), kp)


# ------------------------------------------------------------------------------ margins
@dataclass(frozen=True)
class Margins:
    """Frequency-domain margins of a loop transfer function :math:`L` (module docstring).

    Frequencies in rad/s, phase in degrees, gains as factors (``*_db`` in dB).
    ``gm_up`` is ``inf`` when no crossing above 1 exists; ``gm_down`` is ``None`` when
    no crossing below 1 exists (a stable plant). ``valid`` is False for a delayed loop
    whose gain is still >= 1 at the top of its grid (the Nyquist frequency): the
    half-sample-delay model says nothing there, and the margins must not be trusted.
    """

    gain_crossovers: tuple[float, ...]
    phase_margins: tuple[float, ...]
    phase_crossovers: tuple[float, ...]
    gain_factors: tuple[float, ...]
    pm: float
    w_pm: float
    gm_up: float
    w_gm_up: float
    gm_down: float | None
    w_gm_down: float
    ms: float
    w_ms: float
    valid: bool = True

    @property
    def gm_up_db(self) -> float:
        return 20.0 * math.log10(self.gm_up) if self.gm_up > 0 else -math.inf

    @property
    def gm_down_db(self) -> float | None:
        if self.gm_down is None:
            return None
        return 20.0 * math.log10(self.gm_down) if self.gm_down > 0 else -math.inf

    @property
    def crossover(self) -> float:
        """Highest gain crossover [rad/s] (nan if none): the loop's bandwidth."""
        return max(self.gain_crossovers) if self.gain_crossovers else math.nan

    @property
    def lowest_crossover(self) -> float:
        return min(self.gain_crossovers) if self.gain_crossovers else math.nan


def frequency_grid(L: Zpk, points_per_decade: int = 60) -> np.ndarray:
    """Log grid [rad/s] covering every root of ``L`` and every crossover.

    From 1/100 of the smallest nonzero root magnitude to 100 times the largest, extended
    by decades until ``|L| < 0.01`` at the top (so that a crossover above the last root,
    from a large high-frequency gain, is inside the grid). With a delay ``tau`` (the
    half-sample delay ``T_s/2``) the grid stops at ``pi/(2 tau)``, the Nyquist frequency.
    """
    mags = np.abs(np.concatenate([L.zeros, L.poles]))
    mags = mags[mags > 0]
    lo = float(mags.min()) / 100.0 if mags.size else 1e-2
    hi = float(mags.max()) * 100.0 if mags.size else 1e2
    lo, hi = max(lo, 1e-5), min(max(hi, 10 * lo), 1e9)
    while hi < 1e9 and L.relative_degree > 0 and abs(complex(L(1j * hi))) > 1e-2:
        hi *= 10.0
    if L.delay > 0:  # a half-sample delay models a sampled loop only below the Nyquist frequency
        hi = min(hi, math.pi / (2.0 * L.delay))
        lo = min(lo, hi / 100.0)
    n = max(50, int(points_per_decade * math.log10(hi / lo)))
    return np.logspace(math.log10(lo), math.log10(hi), n)


def _pm_deg(value: complex) -> float:
    return float(np.remainder(np.angle(value, deg=True), 360.0) - 180.0)


def loop_margins(L: Zpk, w: np.ndarray | None = None, refine: bool = True) -> Margins:
    """Gain crossovers and phase margins, negative-real-axis crossings, Ms of ``L``.

    Parameters
    ----------
    L : Zpk
        The loop transfer function :math:`L = C G` (optionally with a delay).
    w : ndarray, optional
        Frequency grid [rad/s]; :func:`frequency_grid` by default.
    refine : bool
        Refine every crossing with ``scipy.optimize.brentq`` and the Ms peak with a
        bounded scalar minimization (default); otherwise interpolate linearly in
        ``log w`` on the grid (the fast path used inside the optimizer; at 40 points per
        decade it agrees to about 0.1 deg and 0.1 %).

    Notes
    -----
    The selection of ``gm_up``/``gm_down`` assumes the closed loop is stable at gain 1;
    check that first (:func:`analyse_loop` does).
    """
    if w is None:
        w = frequency_grid(L)
    lw = np.log(w)
    Lw = L(1j * w)
    mag = np.abs(Lw)
    with np.errstate(divide="ignore"):
        lm = np.log(mag)

    def logmag(x: float) -> float:
        return float(np.log(np.abs(L(1j * math.exp(x)))))

    def sinphase(x: float) -> float:
        v = complex(L(1j * math.exp(x)))
        return v.imag / abs(v)

    # gain crossovers |L| = 1
    idx = np.nonzero((np.signbit(lm[:-1]) != np.signbit(lm[1:])) & np.isfinite(lm[:-1]) & np.isfinite(lm[1:]))[0]
    if refine:
        xc = np.array([scipy.optimize.brentq(logmag, lw[i], lw[i + 1], xtol=1e-12) for i in idx])
    else:
        xc = lw[idx] + (lw[idx + 1] - lw[idx]) * lm[idx] / (lm[idx] - lm[idx + 1])
    wc = np.exp(xc) if xc.size else np.zeros(0)
    pms = np.remainder(np.angle(L(1j * wc), deg=True), 360.0) - 180.0 if wc.size else np.zeros(0)

    # crossings of the negative real axis
    sp = np.imag(Lw) / np.where(mag > 0, mag, 1.0)
    idx = np.nonzero((np.signbit(sp[:-1]) != np.signbit(sp[1:])) &
                     ((np.real(Lw[:-1]) < 0) | (np.real(Lw[1:]) < 0)))[0]
    if refine:
        xp = np.array([scipy.optimize.brentq(sinphase, lw[i], lw[i + 1], xtol=1e-12) for i in idx])
    else:
        xp = lw[idx] + (lw[idx + 1] - lw[idx]) * sp[idx] / (sp[idx] - sp[idx + 1])
    w180 = np.exp(xp) if xp.size else np.zeros(0)
    v180 = L(1j * w180) if w180.size else np.zeros(0, complex)
    neg = np.real(v180) < 0
    w180 = list(w180[neg])
    kk = list(-1.0 / np.real(v180[neg]))
    dc = L.dc()
    if math.isfinite(dc) and dc < 0:
        w180.insert(0, 0.0)
        kk.insert(0, -1.0 / dc)
    if L.relative_degree == 0 and L.gain < 0 and not L.delay:  # L(inf) on the negative real axis
        w180.append(math.inf)
        kk.append(-1.0 / L.gain)

    up = [(k, x) for k, x in zip(kk, w180) if k > 1.0]
    down = [(k, x) for k, x in zip(kk, w180) if k < 1.0]
    gm_up, w_up = min(up) if up else (math.inf, math.nan)
    gm_dn, w_dn = max(down) if down else (None, math.nan)
    if pms.size:
        i_pm = int(np.argmin(pms))
        pm, w_pm = float(pms[i_pm]), float(wc[i_pm])
    else:
        pm, w_pm = math.inf, math.nan

    # peak sensitivity
    dist = np.abs(1.0 + Lw)
    i = int(np.argmin(dist))
    d_min, w_ms = float(dist[i]), float(w[i])
    if 0 < i < len(w) - 1:
        if refine:
            res = scipy.optimize.minimize_scalar(lambda x: float(np.abs(1.0 + L(1j * math.exp(x)))),
                                                 bounds=(lw[i - 1], lw[i + 1]), method="bounded",
                                                 options={"xatol": 1e-10})
            if res.fun < d_min:
                d_min, w_ms = float(res.fun), math.exp(res.x)
        else:  # parabola through the three grid points around the minimum
            y0, y1, y2 = dist[i - 1], dist[i], dist[i + 1]
            den = y0 - 2.0 * y1 + y2
            if den > 0:
                d_min = min(d_min, float(y1 - 0.125 * (y2 - y0) ** 2 / den))
    if math.isfinite(dc) and abs(1.0 + dc) < d_min:
        d_min, w_ms = abs(1.0 + dc), 0.0
    if L.relative_degree > 0 and d_min > 1.0:  # S -> 1 as w -> inf: sup |S| >= 1
        d_min, w_ms = 1.0, math.inf
    ms = 1.0 / d_min if d_min > 0 else math.inf
    valid = not (L.delay and L.relative_degree > 0 and mag[-1] >= 1.0)
    return Margins(tuple(float(x) for x in wc), tuple(float(x) for x in pms), tuple(float(x) for x in w180),
                   tuple(float(x) for x in kk), float(pm), float(w_pm), float(gm_up), float(w_up),
                   None if gm_dn is None else float(gm_dn), float(w_dn), float(ms), float(w_ms), valid)


# -------------------------------------------------------------------------- step response
@dataclass(frozen=True)
class StepMetrics:
    """Unit-step metrics with the definitions of ``control.step_info``.

    ``rise_time`` 10-90 % of the final value [s]; ``settling_time`` first time after
    which the response stays within 2 % of the final value [s] (nan if it has not
    settled within the horizon); ``overshoot`` and ``undershoot`` in percent.
    """

    rise_time: float
    settling_time: float
    overshoot: float
    undershoot: float
    final_value: float
    peak: float

    @staticmethod
    def from_step_info(info: dict[str, float]) -> "StepMetrics":
        return StepMetrics(info["RiseTime"], info["SettlingTime"], info["Overshoot"], info["Undershoot"],
                           info["SteadyStateValue"], info["Peak"])


def step_metrics(t: np.ndarray, y: np.ndarray, yfinal: float, threshold: float = 0.02,
                 rise_limits: tuple[float, float] = (0.1, 0.9)) -> StepMetrics:
    """Step metrics of a sampled response, exactly as ``control.step_info`` computes them."""
    y = np.asarray(y, dtype=float)
    if not (math.isfinite(yfinal) and yfinal != 0.0):
        return StepMetrics(math.nan, math.nan, math.nan, math.nan, yfinal, float(np.max(np.abs(y))))
    sgn = math.copysign(1.0, yfinal)
    lo = np.nonzero(sgn * (y - rise_limits[0] * yfinal) >= 0)[0]
    hi = np.nonzero(sgn * (y - rise_limits[1] * yfinal) >= 0)[0]
    rise = float(t[hi[0]] - t[lo[0]]) if lo.size and hi.size else math.nan
    outside = np.nonzero(np.abs(y / yfinal - 1.0) >= threshold)[0]
    settled = 0 if outside.size == 0 else outside[-1] + 1
    settling = float(t[settled]) if settled < len(t) else math.nan
    dy = np.abs((sgn * y).max()) - abs(yfinal)
    overshoot = abs(100.0 * dy / yfinal) if dy > 0 else 0.0
    y_us = y[(sgn * y).argmin()]
    undershoot = -100.0 * y_us / yfinal if sgn * y_us < 0 else 0.0
    return StepMetrics(rise, settling, float(overshoot), float(undershoot), float(yfinal),
                       float(np.max(np.abs(y))))


def modal_impulse(A: np.ndarray, B: np.ndarray, C: np.ndarray, t: np.ndarray) -> np.ndarray:
    r"""Unit-impulse response :math:`y(t) = C e^{At} B` by modal decomposition, shape (p, len(t)).

    Falls back to ``scipy.linalg.expm`` stepping when the eigenvectors are ill-conditioned.
    """
    A = np.atleast_2d(A)
    t = np.asarray(t, dtype=float)
    lam, V = np.linalg.eig(A)
    if np.linalg.cond(V) < 1e8:
        coef = (C @ V) * np.linalg.solve(V, B[:, 0].astype(complex))
        with np.errstate(over="ignore"):
            return np.real(coef @ np.exp(np.outer(lam, t)))
    Phi = scipy.linalg.expm(A * float(t[1] - t[0]))
    x = B[:, :1].astype(float)
    out = np.empty((C.shape[0], len(t)))
    for k in range(len(t)):
        out[:, k] = (C @ x)[:, 0]
        x = Phi @ x
    return out


def modal_step(A: np.ndarray, B: np.ndarray, C: np.ndarray, D: np.ndarray, t: np.ndarray
               ) -> tuple[np.ndarray, np.ndarray]:
    r"""Unit-step response from rest by modal decomposition (fast path for optimizers).

    .. math::

        y(t) = D + \sum_i (C v_i)(w_i^T B)\,\frac{e^{\lambda_i t} - 1}{\lambda_i},

    with :math:`(e^{\lambda t}-1)/\lambda \to t` at :math:`\lambda = 0` (a hidden mode at
    the origin contributes nothing). Falls back to ``scipy.linalg.expm`` stepping when
    the eigenvectors are ill-conditioned (a defective ``A``).

    Returns
    -------
    y : ndarray, shape (p, len(t))
    yfinal : ndarray, shape (p,)
        Limit for t -> inf (inf if a non-hidden mode is unstable or at the origin).
    """
    A = np.atleast_2d(A)
    n = A.shape[0]
    t = np.asarray(t, dtype=float)
    if n == 0:
        return np.repeat(D[:, :1], len(t), axis=1), D[:, 0].copy()
    lam, V = np.linalg.eig(A)
    scale = max(1.0, float(np.max(np.abs(lam))))
    if np.linalg.cond(V) < 1e8:
        wb = np.linalg.solve(V, B[:, 0].astype(complex))
        coef = (C @ V) * wb  # (p, n)
        small = np.abs(lam) < 1e-12 * scale
        lt = np.outer(lam, t)
        with np.errstate(over="ignore", invalid="ignore"):
            phi = np.where(small[:, None], t[None, :],
                           np.expm1(lt) / np.where(small, 1.0, lam)[:, None])
        y = D[:, :1] + np.real(coef @ phi)
        mode_size = np.abs(coef)
        keep = mode_size > 1e-9 * max(float(mode_size.max()), 1e-300)
        if np.any(keep & (np.real(lam)[None, :] >= -1e-12 * scale)):
            yfinal = np.full(C.shape[0], math.inf)
        else:
            yfinal = D[:, 0] + np.real(np.sum(np.where(small[None, :], 0.0, -coef / np.where(small, 1.0, lam)),
                                              axis=1))
        return y, yfinal
    # defective A: exact discretization on the (uniform) grid
    dt = float(t[1] - t[0])
    M = scipy.linalg.expm(np.block([[A, B[:, :1]], [np.zeros((1, n + 1))]]) * dt)
    Phi, Gam = M[:n, :n], M[:n, n:]
    x = np.zeros((n, 1))
    ys = np.empty((C.shape[0], len(t)))
    for k in range(len(t)):
        ys[:, k] = (C @ x + D[:, :1])[:, 0]
        x = Phi @ x + Gam
    try:
        yfinal = D[:, 0] - (C @ np.linalg.solve(A, B[:, :1]))[:, 0]
    except np.linalg.LinAlgError:
        yfinal = np.full(C.shape[0], math.inf)
    return ys, yfinal


# ------------------------------------------------------------------------- sampled data
def _zoh(A: np.ndarray, B: np.ndarray, ts: float) -> tuple[np.ndarray, np.ndarray]:
    n, m = A.shape[0], B.shape[1]
    M = scipy.linalg.expm(np.block([[A, B], [np.zeros((m, n + m))]]) * ts)
    return M[:n, :n], M[:n, n:]


def sampled_closed_loop(plant_a: np.ndarray, plant_b: np.ndarray, measurements: Sequence[np.ndarray],
                        chain: Sequence[tuple[PIDGains, float]], sample_time_s: float,
                        zoh: tuple[np.ndarray, np.ndarray] | None = None
                        ) -> tuple[np.ndarray, np.ndarray]:
    r"""Sampled-data closed loop of a PID cascade as ``twddr_gen.pid.PID`` runs it.

    The plant ``x' = A x + B u`` is held over each sample (zero-order hold). Each PID
    ``j`` of ``chain`` (outer to inner, gains and loop sign) reads its measurement
    :math:`y_j = c_j x_k` and its set point (the outer PID's output, or the external set
    point for the first) in the same sample and computes, like ``PID.update``,

    .. math::

        e = r - y_j,\quad D_k = \tfrac{T_f}{T_f + T_s} D_{k-1} - \tfrac{K_D}{T_f + T_s}(y_{j,k} - y_{j,k-1}),
        \quad c = K_P e + I_k + D_k,\quad I_{k+1} = I_k + K_I T_s e,

    and outputs :math:`\sigma_j c`. The innermost output drives the plant.

    Parameters
    ----------
    zoh : (Phi_p, Gamma_p), optional
        Precomputed zero-order-hold plant matrices at ``sample_time_s``.

    Returns
    -------
    Phi, Gamma : ndarray
        ``z[k+1] = Phi z[k] + Gamma r[k]`` with ``z = (x, then I, D, y_prev per PID)``.
    """
    A = np.atleast_2d(plant_a)
    n = A.shape[0]
    if zoh is None:
        zoh = _zoh(A, np.asarray(plant_b, float).reshape(n, 1), sample_time_s)
    Phi_p, Gam_p = zoh
    nb = len(chain)
    N = n + 3 * nb
    ts = sample_time_s
    eye = np.eye(N + 1)
    rows = np.zeros((N, N + 1))
    cmd = eye[N]  # external set point
    for j, ((g, sign), c_row) in enumerate(zip(chain, measurements)):
        base = n + 3 * j
        y = np.zeros(N + 1)
        y[:n] = np.asarray(c_row, float).ravel()
        e = cmd - y
        keep = g.derivative_filter_s / (g.derivative_filter_s + ts)
        dg = g.kd / (g.derivative_filter_s + ts)
        d = keep * eye[base + 1] - dg * (y - eye[base + 2])
        c = g.kp * e + eye[base] + d
        rows[base] = eye[base] + g.ki * ts * e
        rows[base + 1] = d
        rows[base + 2] = y
        cmd = sign * c
    rows[:n, :n] = Phi_p
    rows[:n] += np.asarray(Gam_p).reshape(n, 1) @ cmd[None, :]
    return rows[:, :N], rows[:, N]


def sampled_setup(loop: Loop, sample_time_s: float):
    """What :func:`sampled_closed_loop` needs for ``loop``, with the hold precomputed.

    Returns
    -------
    plant_a, plant_b, measurements, chain, zoh
        ``chain(gains)`` gives the PID chain (outer to inner) for the loop's gains.
    """

    if loop.inner_plant is not None and loop.inner_gains is not None:
        bp = loop.inner_plant
        names = list(bp.output_labels)
        meas = [bp.C[names.index(loop.measurement)], bp.C[names.index("alpha")]]
        inner = loop.inner_gains

        def chain(g: PIDGains) -> list[tuple[PIDGains, float]]:
            return [(g, loop.sign), (inner, PITCH_SIGN)]
        a, b = bp.A, bp.B
    else:
        meas = [loop.plant.C[0]]

        def chain(g: PIDGains) -> list[tuple[PIDGains, float]]:
            return [(g, loop.sign)]
        a, b = loop.plant.A, loop.plant.B
    a = np.atleast_2d(np.asarray(a, float))
    b = np.asarray(b, float).reshape(a.shape[0], 1)
    return a, b, meas, chain, _zoh(a, b, sample_time_s)


def sampled_spectral_radius(loop: Loop, gains: PIDGains, sample_time_s: float = DEFAULT_SAMPLE_TIME_S,
                            hidden_at_origin: int = 0, setup: Any = None) -> float:
    """Largest ``|z|`` of the sampled closed loop (< 1: stable when sampled at ``T_s``).

    For the velocity loop the whole cascade is sampled (balance plant, pitch PID and
    velocity PID at the same rate, outer first, as ``twddr_gen.cascade`` runs them).
    ``hidden_at_origin`` eigenvalues nearest ``z = 1`` are left out: the continuous
    loop's hidden modes at ``s = 0`` (equilibrium families such as the speed drift of
    the pitch loop alone), which map to ``z = 1`` exactly. ``setup`` is
    :func:`sampled_setup` of the loop, to reuse the hold.
    """
    a, b, meas, chain, zoh = setup if setup is not None else sampled_setup(loop, sample_time_s)
    Phi, _ = sampled_closed_loop(a, b, meas, chain(gains), sample_time_s, zoh=zoh)
    z = np.linalg.eigvals(Phi)
    if hidden_at_origin:
        order = np.argsort(np.abs(z - 1.0))
        z = np.delete(z, order[:hidden_at_origin])
    return float(np.max(np.abs(z))) if z.size else 0.0


# ------------------------------------------------------------------------------ analysis
@dataclass(frozen=True)
class LoopAnalysis:
    """Everything reported about one loop under one gain set (see the module docstring).

    Attributes
    ----------
    loop : Loop
    gains : PIDGains
    label : str
        Name of the gain set (``"Table 1"``, ``"designed"``).
    L : Zpk
        Loop transfer function, origin pairs cancelled.
    loop_tf, closed_loop_tf : control.TransferFunction
        ``L`` and the set-point-to-measurement closed loop (minimal, 2-DOF PID).
    poles : ndarray
        Closed-loop poles seen from the set point (hidden modes excluded) [1/s].
    hidden_modes : ndarray
        Eigenvalues of the full interconnection not among ``poles`` [1/s].
    open_loop_rhp : int
        Right-half-plane poles of ``L`` (P of the Nyquist criterion).
    nyquist_count : int or None
        Encirclements of -1 by ``control.nyquist_response(L)`` (N; must be -P).
    stable : bool
        Closed-loop poles in the open left half-plane, Nyquist count consistent and no
        hidden mode in the open right half-plane.
    internally_stable : bool
        Every eigenvalue of the interconnection, hidden ones included, strictly stable.
    margins : Margins
        Of the continuous loop (what ``control.stability_margins`` reports).
    margins_sampled : Margins
        Of the loop with the half-sample delay ``exp(-s T_s/2)`` of the zero-order hold,
        the usual first-order model of sampling; the design targets use these.
    step : StepMetrics or None
        From ``control.step_info`` (None when unstable).
    step_time, step_output : ndarray
        The step response for plots (empty when unstable).
    sampled_radius : float
        Spectral radius of the sampled-data closed loop at ``sample_time_s``.
    disturbance_peak : float
        Peak ``|measurement|`` of the linear closed loop after the paper's disturbance
        pulse (:data:`DISTURBANCE_PULSES`; for the velocity loop with both loops closed,
        for the pitch loop with the velocity loop open as in paper 7.1); nan if unstable.
    notes : tuple of str
    """

    loop: Loop
    gains: PIDGains
    label: str
    L: Zpk
    loop_tf: ct.TransferFunction
    closed_loop_tf: ct.TransferFunction
    poles: np.ndarray
    hidden_modes: np.ndarray
    open_loop_rhp: int
    nyquist_count: int | None
    stable: bool
    internally_stable: bool
    margins: Margins
    margins_sampled: Margins
    step: StepMetrics | None
    step_time: np.ndarray
    step_output: np.ndarray
    sampled_radius: float
    sample_time_s: float
    disturbance_peak: float = math.nan
    notes: tuple[str, ...] = field(default=())


def _match(full: np.ndarray, subset: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Split ``full`` into the entries nearest to ``subset`` (greedy) and the rest."""
    remaining = list(np.asarray(full, complex))
    matched = []
    for p in np.asarray(subset, complex):
        if not remaining:
            break
        j = int(np.argmin([abs(p - q) for q in remaining]))
        matched.append(remaining.pop(j))
    return np.array(matched, complex), np.array(remaining, complex)


def _stability_tol(values: np.ndarray) -> float:
    return 1e-9 * max(1.0, float(np.max(np.abs(values)))) if values.size else 1e-9


def _setpoint_zpk(gains: PIDGains, derivative_on: str) -> Zpk:
    """The set-point path of the PID, C_r = K_P + K_I/s (or C for derivative on error)."""
    if derivative_on == "error":
        return pid_zpk(gains)
    return pid_zpk(PIDGains(gains.kp, gains.ki, 0.0, gains.derivative_filter_s))


def analyse_loop(loop: Loop, gains: PIDGains, label: str = "", sample_time_s: float = DEFAULT_SAMPLE_TIME_S,
                 derivative_on: str = "measurement", plant_zpk: Zpk | None = None,
                 step_horizon_s: float | None = None) -> LoopAnalysis:
    """Analyse one loop under one set of gains (stability, margins, Ms, step, sampled check).

    Parameters
    ----------
    loop : Loop
        From :mod:`twddr_gen.loops`.
    gains : PIDGains
        Positive gains; the loop's sign is applied by ``loop``.
    label : str
        Name of the gain set, for reports.
    sample_time_s : float
        Controller sample time for the sampled-data check [s].
    derivative_on : {"measurement", "error"}
        PID form for the set-point path (``pid.PID`` differentiates the measurement).
    plant_zpk : Zpk, optional
        Precomputed :func:`zpk_from_ss` of ``loop.signed_plant``.
    step_horizon_s : float, optional
        Length of the plotted step response [s]; default: 1.5 times the settling time.

    Returns
    -------
    LoopAnalysis
    """
    notes: list[str] = []
    G = plant_zpk if plant_zpk is not None else zpk_from_ss(loop.signed_plant)
    C = pid_zpk(gains)
    L = C * G
    # cross-check against pid.pid_transfer_function times the state-space plant
    Cref = pid_transfer_function(gains)
    sp = loop.signed_plant
    for w in (0.37, 3.7, 37.0):
        ref = complex(Cref(1j * w)) * _ss_freq(sp.A, sp.B, sp.C, sp.D, 1j * w)
        if abs(complex(L(1j * w)) - ref) > 1e-6 * abs(ref):
            raise RuntimeError(f"{loop.name}: loop transfer function disagrees with pid_transfer_function * plant")

    # closed-loop poles: full interconnection vs input-output (origin pairs cancelled)
    A, B, Cm, D = closed_loop_matrices(loop.plant.A, loop.plant.B, loop.plant.C, gains, loop.sign, derivative_on)
    full = np.linalg.eigvals(A) if A.size else np.zeros(0, complex)
    io_roots = L.closed_loop_poles()
    poles, hidden = _match(full, io_roots)
    tol = _stability_tol(full)
    io_stable = bool(np.all(poles.real < -tol))
    hidden_ok = bool(np.all(hidden.real <= tol))
    internally_stable = bool(np.all(full.real < -tol))
    for h in hidden:
        kind = "at the origin" if abs(h) <= tol else f"at {h.real:.4g}{h.imag:+.4g}j"
        what = " (the speed drift, unobservable from alpha; the velocity loop closes it)" \
            if loop.name == "pitch" and abs(h) <= tol else ""
        notes.append(f"hidden mode {kind}{what}")

    open_rhp = int(np.sum(L.poles.real > _stability_tol(L.poles)))
    grid = frequency_grid(L)
    loop_tf = L.tf("e", loop.measurement, name=f"L_{loop.name}")
    n_count: int | None
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        try:
            n_count = int(ct.nyquist_response(loop_tf, omega_limits=(min(grid[0] / 10.0, 1e-6), grid[-1] * 1e3),
                                              omega_num=5000).count)
        except Exception as exc:  # pragma: no cover - reported, not fatal
            n_count = None
            notes.append(f"Nyquist count failed: {exc}")
    for wmsg in caught:
        notes.append(f"nyquist_response: {wmsg.message}")
    nyquist_ok = n_count is not None and n_count == -open_rhp
    if n_count is not None and not nyquist_ok and io_stable:
        notes.append(f"Nyquist count N = {n_count} but -P = {-open_rhp}: poles and Nyquist disagree")
    stable = io_stable and hidden_ok and nyquist_ok

    margins = loop_margins(L, grid)
    Ld = L.with_delay(sample_time_s / 2.0)
    margins_sampled = loop_margins(Ld, frequency_grid(Ld))

    # closed loop set point -> measurement, minimal
    Cr = _setpoint_zpk(gains, derivative_on)
    T = _closed_loop_zpk(Cr * G, L)
    closed_tf = T.tf(loop.setpoint, loop.measurement, name=f"T_{loop.name}")

    step: StepMetrics | None = None
    t_out = np.zeros(0)
    y_out = np.zeros(0)
    if stable:
        sys_for_info: Any = closed_tf
        if hidden.size == 0:
            sys_for_info = ct.ss(A, B, Cm[0:1], D[0:1])
        # time vector: long enough for the slowest pole to decay by e^-8, fine enough
        # for the fastest one that matters (python-control's own choice can be too short)
        slow = float(np.min(np.abs(poles.real))) if poles.size else 1.0
        t_end = min(8.0 / slow, 1e5)
        t_info = np.linspace(0.0, t_end, 20001)
        try:
            info = ct.step_info(sys_for_info, timepts=t_info)
            step = StepMetrics.from_step_info(info)
        except IndexError:  # no 10-90 % crossing on the grid; use the modal response
            y_all, yf = modal_step(A, B, Cm[0:1], D[0:1], t_info)
            step = step_metrics(t_info, y_all[0], float(closed_tf.dcgain()))
            notes.append("control.step_info failed (IndexError); step metrics from the modal response")
        horizon = step_horizon_s or (1.5 * step.settling_time if math.isfinite(step.settling_time) else t_end)
        t_out = np.linspace(0.0, horizon, 1500)
        y_all, _ = modal_step(A, B, Cm, D, t_out)
        y_out = y_all[0]
    else:
        notes.append("closed loop unstable: no step metrics, margins do not apply")

    dpeak = math.nan
    if stable and loop.disturbance_b is not None and loop.disturbance in DISTURBANCE_PULSES:
        amp, width = DISTURBANCE_PULSES[loop.disturbance]
        bd = np.zeros((A.shape[0], 1))
        bd[: loop.disturbance_b.size, 0] = loop.disturbance_b
        slow = float(np.min(np.abs(poles.real))) if poles.size else 1.0
        tp = np.linspace(0.0, max(min(8.0 / slow, 1e4), 20 * width), 20001)
        yd, _ = modal_step(A, bd, Cm[0:1], np.zeros((1, 1)), tp)
        yd_late, _ = modal_step(A, bd, Cm[0:1], np.zeros((1, 1)), np.maximum(tp - width, 0.0))
        pulse = amp * (yd[0] - np.where(tp > width, yd_late[0], 0.0))
        dpeak = float(np.max(np.abs(pulse)))
    radius = sampled_spectral_radius(loop, gains, sample_time_s,
                                     hidden_at_origin=int(np.sum(np.abs(hidden) <= tol)))
    if stable and radius >= 1.0:
        notes.append(f"unstable when sampled at {sample_time_s * 1e3:g} ms (|z| = {radius:.4f})")
    return LoopAnalysis(loop, gains, label, L, loop_tf, closed_tf, poles, hidden, open_rhp, n_count, stable,
                        internally_stable, margins, margins_sampled, step, t_out, y_out, radius, sample_time_s,
                        dpeak, tuple(notes))


def _closed_loop_zpk(Lr: Zpk, L: Zpk) -> Zpk:
    """``Lr / (1 + L)`` as a Zpk: zeros of Lr and poles of L, over the roots of den_L + num_L."""
    cl_poles = L.closed_loop_poles()
    # Lr/(1+L) = (Nr/Dr) * DL/(DL+NL): zeros = zeros(Lr) + poles(L), poles = poles(Lr) + roots(DL+NL)
    zeros = np.concatenate([Lr.zeros, L.poles])
    poles = np.concatenate([Lr.poles, cl_poles])
    z, p = _cancel_common(zeros, poles)
    lead = L.den()[0] + (L.num()[0] if L.relative_degree == 0 else 0.0)
    return Zpk.make(z, p, Lr.gain / lead)


def _cancel_common(zeros: np.ndarray, poles: np.ndarray, rtol: float = 1e-7) -> tuple[np.ndarray, np.ndarray]:
    """Cancel zero/pole pairs that coincide to ``rtol`` (relative to max(1, |root|))."""
    z = list(np.asarray(zeros, complex))
    p = list(np.asarray(poles, complex))
    out_z = []
    for zz in z:
        if p:
            d = [abs(zz - pp) for pp in p]
            j = int(np.argmin(d))
            if d[j] <= rtol * max(1.0, abs(zz)):
                p.pop(j)
                continue
        out_z.append(zz)
    return np.array(out_z, complex), np.array(p, complex)

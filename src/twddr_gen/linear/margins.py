r"""Margins of a loop transfer function: crossovers, gain margins both ways, peak sensitivity.

For :math:`L(s)` (optionally times a pure delay :math:`e^{-s\tau}`, the half-sample delay
of the hold):

* **gain margins both ways**: each crossing of the negative real axis, at a factor
  :math:`k_i = -1/\operatorname{Re} L(j\omega_i)`, is a gain at which a closed-loop pole
  sits on the imaginary axis. With the loop stable at :math:`k = 1` the stable range is
  :math:`(k_\downarrow, k_\uparrow)`, :math:`k_\uparrow = \min\{k_i > 1\}` (the usual
  upward margin) and :math:`k_\downarrow = \max\{k_i < 1\}` (the gain-reduction margin of
  an open-loop unstable plant: lowering the gain below it destabilizes). A crossing at
  :math:`\omega = 0` counts (pitch loop: :math:`L(0)` is finite and negative).
* **phase margin** at every gain crossover :math:`|L(j\omega_c)| = 1`, as
  ``control.stability_margins`` defines it (:math:`\angle L \bmod 360° - 180°`); the
  worst one is reported.
* **peak sensitivity** :math:`M_s = \max_\omega |1/(1 + L(j\omega))|`.

Why not ``control.stability_margins`` alone: it takes no pure delay, and the sampled
targets evaluate :math:`e^{-sT_s/2}` exactly up to the Nyquist frequency (a Pade
approximation would also count crossings above it, where the delay model of sampling
means nothing); and it returns every crossing but not which of them bound the stable
gain range. On a rational :math:`L` the two agree to 1e-9, which
``tests/test_tune_analysis.py`` checks, and the design targets are checked in the tests
against ``control.stability_margins`` on a Pade-delayed loop. The frequency response
itself is python-control's (``L(1j w)``), or, for a loop given as its coefficients
``(num, den)`` (:data:`twddr_gen.linear.transfer.Coefficients`, what the design search
passes: no object per candidate), the same arithmetic on the arrays
(:func:`twddr_gen.linear.transfer.frequency_response`); ``tests/test_loops.py`` checks that
both give the same margins, and that they equal ``control.stability_margins`` on every
design model.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import control as ct
import numpy as np
import scipy.optimize

from .transfer import Coefficients, coefficients, dc_limit, frequency_response, poles, relative_degree, zeros

__all__ = ["Margins", "frequency_grid", "loop_margins", "loop_response"]


def loop_response(L: ct.TransferFunction | Coefficients, s: np.ndarray | complex, delay: float = 0.0
                  ) -> np.ndarray:
    """:math:`L(s)\\,e^{-s\\tau}` (python-control's evaluation of ``L``, or the same on its coefficients)."""
    s = np.asarray(s, dtype=complex)
    out = frequency_response(L, s)
    return out * np.exp(-s * delay) if delay else out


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


def frequency_grid(L: ct.TransferFunction | Coefficients, points_per_decade: int = 60, delay: float = 0.0,
                   nyquist: float | None = None) -> np.ndarray:
    """Log grid [rad/s] covering every root of ``L`` and every crossover.

    From 1/100 of the smallest nonzero root magnitude to 100 times the largest, extended
    by decades until ``|L| < 0.01`` at the top (so that a crossover above the last root,
    from a large high-frequency gain, is inside the grid). With a delay ``tau`` (the
    half-sample delay ``T_s/2``) the grid stops at ``pi/(2 tau)``, the Nyquist frequency, or at
    ``nyquist`` [rad/s] where given (a delay that also holds a computation delay).
    """
    mags = np.abs(np.concatenate([zeros(L), poles(L)]))
    mags = mags[mags > 0]
    lo = float(mags.min()) / 100.0 if mags.size else 1e-2
    hi = float(mags.max()) * 100.0 if mags.size else 1e2
    lo, hi = max(lo, 1e-5), min(max(hi, 10 * lo), 1e9)
    rel = relative_degree(L)
    while hi < 1e9 and rel > 0 and abs(complex(frequency_response(L, 1j * hi))) > 1e-2:
        hi *= 10.0
    if delay > 0:  # a half-sample delay models a sampled loop only below the Nyquist frequency
        hi = min(hi, math.pi / (2.0 * delay) if nyquist is None else nyquist)
        lo = min(lo, hi / 100.0)
    n = max(50, int(points_per_decade * math.log10(hi / lo)))
    return np.logspace(math.log10(lo), math.log10(hi), n)


def loop_margins(L: ct.TransferFunction | Coefficients, w: np.ndarray | None = None, refine: bool = True,
                 delay: float = 0.0) -> Margins:
    """Gain crossovers and phase margins, negative-real-axis crossings, Ms of ``L``.

    Parameters
    ----------
    L : control.TransferFunction or (num, den)
        The loop transfer function :math:`L = C G`, origin pairs cancelled
        (:func:`twddr_gen.linear.transfer.cancel_origin`), or its coefficients
        (:func:`twddr_gen.linear.transfer.loop_coefficients`).
    w : ndarray, optional
        Frequency grid [rad/s]; :func:`frequency_grid` by default.
    refine : bool
        Refine every crossing with ``scipy.optimize.brentq`` and the Ms peak with a
        bounded scalar minimization (default); otherwise interpolate linearly in
        ``log w`` on the grid (the fast path used inside the optimizer; at 40 points per
        decade it agrees to about 0.1 deg and 0.1 %).
    delay : float
        Pure delay :math:`\tau` [s] multiplying the response (the half-sample delay).

    Notes
    -----
    The selection of ``gm_up``/``gm_down`` assumes the closed loop is stable at gain 1;
    check that first (:func:`analyse_loop` does).
    """
    if w is None:
        w = frequency_grid(L, delay=delay)
    lw = np.log(w)
    Lw = loop_response(L, 1j * w, delay)
    mag = np.abs(Lw)
    with np.errstate(divide="ignore"):
        lm = np.log(mag)

    def logmag(x: float) -> float:
        return float(np.log(np.abs(loop_response(L, 1j * math.exp(x), delay))))

    def sinphase(x: float) -> float:
        v = complex(loop_response(L, 1j * math.exp(x), delay))
        return v.imag / abs(v)

    # gain crossovers |L| = 1
    idx = np.nonzero((np.signbit(lm[:-1]) != np.signbit(lm[1:])) & np.isfinite(lm[:-1]) & np.isfinite(lm[1:]))[0]
    if refine:
        xc = np.array([scipy.optimize.brentq(logmag, lw[i], lw[i + 1], xtol=1e-12) for i in idx])
    else:
        xc = lw[idx] + (lw[idx + 1] - lw[idx]) * lm[idx] / (lm[idx] - lm[idx + 1])
    wc = np.exp(xc) if xc.size else np.zeros(0)
    pms = np.remainder(np.angle(loop_response(L, 1j * wc, delay), deg=True), 360.0) - 180.0 \
        if wc.size else np.zeros(0)

    # crossings of the negative real axis
    sp = np.imag(Lw) / np.where(mag > 0, mag, 1.0)
    idx = np.nonzero((np.signbit(sp[:-1]) != np.signbit(sp[1:])) &
                     ((np.real(Lw[:-1]) < 0) | (np.real(Lw[1:]) < 0)))[0]
    if refine:
        xp = np.array([scipy.optimize.brentq(sinphase, lw[i], lw[i + 1], xtol=1e-12) for i in idx])
    else:
        xp = lw[idx] + (lw[idx + 1] - lw[idx]) * sp[idx] / (sp[idx] - sp[idx + 1])
    w180 = np.exp(xp) if xp.size else np.zeros(0)
    v180 = loop_response(L, 1j * w180, delay) if w180.size else np.zeros(0, complex)
    neg = np.real(v180) < 0
    w180 = list(w180[neg])
    kk = list(-1.0 / np.real(v180[neg]))
    dc = dc_limit(L)
    rel = relative_degree(L)
    num, den = coefficients(L)
    if math.isfinite(dc) and dc < 0:
        w180.insert(0, 0.0)
        kk.insert(0, -1.0 / dc)
    high = float(num[0] / den[0]) if rel == 0 else 0.0
    if rel == 0 and high < 0 and not delay:  # L(inf) on the negative real axis
        w180.append(math.inf)
        kk.append(-1.0 / high)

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
            res = scipy.optimize.minimize_scalar(lambda x: float(np.abs(1.0 + loop_response(L, 1j * math.exp(x),
                                                                                          delay))),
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
    if rel > 0 and d_min > 1.0:  # S -> 1 as w -> inf: sup |S| >= 1
        d_min, w_ms = 1.0, math.inf
    ms = 1.0 / d_min if d_min > 0 else math.inf
    valid = not (delay and rel > 0 and mag[-1] >= 1.0)
    return Margins(tuple(float(x) for x in wc), tuple(float(x) for x in pms), tuple(float(x) for x in w180),
                   tuple(float(x) for x in kk), float(pm), float(w_pm), float(gm_up), float(w_up),
                   None if gm_dn is None else float(gm_dn), float(w_dn), float(ms), float(w_ms), valid)

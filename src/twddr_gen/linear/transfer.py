r"""SISO transfer functions with exact roots at the origin, as python-control objects.

Why this module exists (PITFALLS.md, "origin pole/zero residue"): the pitch plant has a
zero at :math:`s = 0` that cancels the PID integrator, and the velocity plant an
integrator (the speed drift). ``control.tf(ss)`` leaves the zero as a coefficient of
about 1e-5 where 0 belongs (a zero near 1e-12), and ``TransferFunction.minreal``
cannot cancel it: its tolerance near the origin is the absolute
``1000 * machine epsilon`` (2.2e-13). The product :math:`C G` then keeps a pole at 0
next to a zero at 1e-12, and ``control.stability_margins`` reports a phase crossing at
a few micro-rad/s and a spurious gain margin. ``tests/test_tune_analysis.py`` shows both.

So a plant's transfer function is built here from its poles (``eig(A)``), invariant
zeros (``control.zeros``) and gain with every root closer to the origin than
:data:`ORIGIN_RTOL` :math:`\max(1, \max|\text{root}|)` snapped to exactly 0
(``control.zpk``). Products with the PID of :mod:`twddr_gen.linear.pid` (whose integrator is an exact
trailing zero) then keep exact factors :math:`s^k`, which :func:`cancel_origin`
divides out. Everything else is python-control: ``*``, ``feedback``, ``minreal``,
``poles``, ``zeros``, evaluation.

Loops as arrays. The design search evaluates thousands of candidate loops; building a
python-control object for each costs more than the numbers it holds. The functions below
that take a SISO system also take its coefficients ``(num, den)`` (:data:`Coefficients`,
highest power first): :func:`plant_coefficients` is :func:`transfer_function` without the
object, :func:`loop_coefficients` the product :math:`C G` with origin pairs cancelled as
``control.TransferFunction.__mul__`` and :func:`cancel_origin` compute it, and
:func:`frequency_response` the evaluation ``L(s)`` as python-control's ``horner`` computes
it (``polyval(num, s) / polyval(den, s)``). The same operations in the same order give the
same numbers, bit for bit; ``tests/test_loops.py`` checks them against the objects.
"""

from __future__ import annotations

import math

import control as ct
import numpy as np
import scipy.linalg

__all__ = [
    "ORIGIN_RTOL",
    "Coefficients",
    "coefficients",
    "invariant_zeros",
    "plant_coefficients",
    "loop_coefficients",
    "frequency_response",
    "transfer_function",
    "cancel_origin",
    "origin_order",
    "relative_degree",
    "dc_limit",
    "roots",
    "poles",
    "zeros",
    "closed_loop_poles",
    "closed_loop",
    "siso_coefficients",
]

#: Roots closer to the origin than this times max(1, largest root magnitude) are exactly 0.
ORIGIN_RTOL: float = 1e-9


#: A SISO transfer function as arrays: numerator and denominator, highest power first.
Coefficients = tuple[np.ndarray, np.ndarray]


def siso_coefficients(sys: ct.TransferFunction) -> tuple[np.ndarray, np.ndarray]:
    """Numerator and denominator coefficients (highest power first) of a SISO system."""
    return np.asarray(sys.num[0][0], float), np.asarray(sys.den[0][0], float)


def coefficients(sys: ct.TransferFunction | Coefficients) -> Coefficients:
    """``(num, den)`` of a SISO transfer function, or the pair itself when given one."""
    if isinstance(sys, tuple):
        return sys
    return siso_coefficients(sys)


def frequency_response(sys: ct.TransferFunction | Coefficients, s: np.ndarray | complex) -> np.ndarray:
    """``sys(s)``: python-control's evaluation of a SISO transfer function, or the same
    arithmetic (``polyval(num, s) / polyval(den, s)``, ``TransferFunction.horner``) on its
    coefficients. The shape of ``s``."""
    if not isinstance(sys, tuple):
        return np.asarray(sys(s), dtype=complex)
    num, den = sys
    x = np.atleast_1d(np.asarray(s)).astype(complex, copy=False)
    with np.errstate(all="ignore"):
        out = _polyval(num, x) / _polyval(den, x)
    return out.reshape(np.shape(s))


def _polyval(p: np.ndarray, x: np.ndarray) -> np.ndarray:
    """``numpy.polyval(p, x)`` (Horner's steps ``y = y x + c`` from ``y = 0``), in place."""
    y = np.zeros_like(x)
    for c in p:
        y *= x
        y += c
    return y


def _trim_leading(c: np.ndarray) -> np.ndarray:
    """Leading zero coefficients dropped (all zeros: ``[0.0]``), as python-control stores them."""
    nz = np.flatnonzero(c)
    return c[nz[0]:] if nz.size else np.zeros(1)


def loop_coefficients(controller: Coefficients, plant: Coefficients) -> Coefficients:
    """:math:`C G` with the common exact factor :math:`s^k` divided out: the coefficients of
    ``cancel_origin(C * G)`` for python-control objects ``C`` and ``G``, computed as
    ``TransferFunction.__mul__`` computes them (``polymul`` of the numerators and of the
    denominators, the numerator added to zero, leading zeros dropped)."""
    # np.polymul is np.convolve of the operands with their leading zeros dropped; adding 0.0 is
    # TransferFunction's sum with its zero start (it turns -0.0 into 0.0)
    num = _trim_leading(np.convolve(_trim_leading(controller[0]), _trim_leading(plant[0])) + 0.0)
    den = _trim_leading(np.convolve(_trim_leading(controller[1]), _trim_leading(plant[1])))
    k = min(_trailing_zeros(num), _trailing_zeros(den))
    if k:
        num, den = num[:-k], den[:-k]
    return num, den


def _snap(roots: np.ndarray, tol: float) -> np.ndarray:
    r = np.where(np.abs(roots) < tol, 0.0, roots)
    small = np.abs(r.imag) <= 1e-12 * np.maximum(1.0, np.abs(r))  # real roots exactly real
    return np.where(small, r.real + 0j, r)


def invariant_zeros(A: np.ndarray, B: np.ndarray, C: np.ndarray, D: np.ndarray) -> np.ndarray:
    """Finite invariant zeros of a square system: ``control.zeros`` of ``control.ss(A, B, C, D)``
    without the object (its SciPy path: the QZ eigenvalues of ``[A B; C D]`` against
    ``[I 0; 0 0]``, infinite ones left out)."""
    A, B, C, D = (np.atleast_2d(np.asarray(m, dtype=float)) for m in (A, B, C, D))
    if not A.size:
        return np.array([])
    pencil = np.concatenate((np.concatenate((A, B), axis=1), np.concatenate((C, D), axis=1)), axis=0)
    M = np.pad(np.eye(A.shape[0]), ((0, C.shape[0]), (0, B.shape[1])), "constant")
    return np.array([x for x in scipy.linalg.eigvals(pencil, M, overwrite_a=True) if not np.isinf(x)],
                    dtype=complex)


def plant_coefficients(A: np.ndarray, B: np.ndarray, C: np.ndarray, D: np.ndarray, name: str = "the plant"
                       ) -> Coefficients:
    """:func:`transfer_function`'s coefficients of the SISO system ``(A, B, C, D)``, no object built."""
    A, B, C, D = (np.atleast_2d(np.asarray(m, dtype=float)) for m in (A, B, C, D))
    poles = np.linalg.eigvals(A) if A.size else np.zeros(0, complex)
    zeros = invariant_zeros(A, B, C, D) if A.size else np.zeros(0, complex)
    zeros = zeros[np.isfinite(zeros)]
    allr = np.concatenate([zeros, poles])
    tol = ORIGIN_RTOL * (max(1.0, float(np.max(np.abs(allr)))) if allr.size else 1.0)
    zeros, poles = _snap(zeros, tol), _snap(poles, tol)
    common = min(int(np.sum(zeros == 0)), int(np.sum(poles == 0)))
    if common:
        zeros = np.concatenate([zeros[zeros != 0], np.zeros(int(np.sum(zeros == 0)) - common, complex)])
        poles = np.concatenate([poles[poles != 0], np.zeros(int(np.sum(poles == 0)) - common, complex)])
    num, den = (np.atleast_1d(np.real(np.poly(r))) for r in (zeros, poles))  # as control.zpk builds them
    mags = np.abs(allr)
    mags = mags[mags > tol]
    w0 = float(np.exp(np.mean(np.log(mags)))) if mags.size else 1.0
    probes = w0 * np.array([1.37, 0.291, 3.71, 0.0529, 17.3])

    def response(w: float) -> complex:
        if A.shape[0] == 0:
            return complex(D[0, 0])
        x = np.linalg.solve(1j * w * np.eye(A.shape[0]) - A, B[:, 0])
        return complex(C[0] @ x + D[0, 0])

    def rational(w: float) -> complex:
        return complex(np.polyval(num, 1j * w) / np.polyval(den, 1j * w))

    g0 = response(probes[0])
    if g0 == 0:
        return np.zeros(1), np.ones(1)
    gain = float((g0 / rational(probes[0])).real)
    num = gain * num
    for w in probes[1:]:
        ref = response(w)
        if abs(rational(w) - ref) > 1e-6 * max(abs(ref), 1e-300):
            raise RuntimeError(f"transfer function of {name} disagrees with its state space at {w:.3g} rad/s")
    return _trim_leading(np.asarray(num, float)), _trim_leading(np.asarray(den, float))


def transfer_function(sys: ct.StateSpace, name: str | None = None) -> ct.TransferFunction:
    """Transfer function of a SISO state-space system with exact roots at the origin.

    Poles are ``eig(A)``, zeros the invariant zeros (``control.zeros``), both snapped to 0
    within :data:`ORIGIN_RTOL` and origin pairs cancelled; the gain is fitted to the
    frequency response and the result checked against it at five frequencies (relative
    error < 1e-6, else ``RuntimeError``). :func:`plant_coefficients` computes the coefficients.

    Parameters
    ----------
    sys : control.StateSpace
        SISO.
    name : str, optional
        Name of the result (default ``sys.name``).

    Returns
    -------
    control.TransferFunction
        With ``sys``'s input and output labels.
    """
    labels = dict(inputs=list(sys.input_labels), outputs=list(sys.output_labels), name=name or sys.name)
    num, den = plant_coefficients(sys.A, sys.B, sys.C, sys.D, sys.name)
    return ct.tf(num, den, **labels)


def _trailing_zeros(c: np.ndarray) -> int:
    nz = np.nonzero(c)[0]
    return len(c) - 1 - int(nz[-1]) if nz.size else 0


def cancel_origin(sys: ct.TransferFunction, name: str | None = None, inputs: str | None = None,
                  outputs: str | None = None) -> ct.TransferFunction:
    """Divide out the common exact factor :math:`s^k` of numerator and denominator.

    Exact: only coefficients that are exactly 0 count (the factors of
    :func:`transfer_function` and :mod:`twddr_gen.linear.pid` are exact).
    """
    num, den = siso_coefficients(sys)
    k = min(_trailing_zeros(num), _trailing_zeros(den))
    if k:
        num, den = num[:-k], den[:-k]
    return ct.tf(num, den, inputs=inputs or list(sys.input_labels), outputs=outputs or list(sys.output_labels),
                 name=name or sys.name)


def origin_order(sys: ct.TransferFunction | Coefficients) -> int:
    """Poles minus zeros at exactly :math:`s = 0` (integrators > 0, differentiators < 0)."""
    num, den = coefficients(sys)
    return _trailing_zeros(den) - _trailing_zeros(num)


def _degree(c: np.ndarray) -> int:
    nz = np.flatnonzero(c)
    return len(c) - 1 - int(nz[0]) if nz.size else 0


def relative_degree(sys: ct.TransferFunction | Coefficients) -> int:
    """Number of poles minus number of zeros."""
    num, den = coefficients(sys)
    return _degree(den) - _degree(num)


def dc_limit(sys: ct.TransferFunction | Coefficients) -> float:
    """Limit at :math:`s \\to 0`: finite, :math:`\\pm\\infty` with integrators, 0 with zeros at 0."""
    num, den = coefficients(sys)
    kn, kd = _trailing_zeros(num), _trailing_zeros(den)
    lead = float(num[len(num) - 1 - kn] / den[len(den) - 1 - kd])
    if kd > kn:
        return math.copysign(math.inf, lead)
    if kn > kd:
        return 0.0
    return lead


def roots(p: np.ndarray) -> np.ndarray:
    """``numpy.roots(p)`` of a real coefficient array, the same steps with less checking (the
    companion matrix's eigenvalues, then the roots at the origin of the trailing zeros)."""
    p = np.asarray(p, float)
    nz = np.flatnonzero(p)
    if not nz.size:
        return np.array([])
    trailing = len(p) - int(nz[-1]) - 1
    p = p[int(nz[0]):int(nz[-1]) + 1]
    n = len(p)
    if n > 1:
        A = np.diag(np.ones(n - 2), -1)
        A[0, :] = -p[1:] / p[0]
        r = np.linalg.eigvals(A)
    else:
        r = np.array([])
    return np.concatenate((r, np.zeros(trailing, r.dtype)))


def poles(sys: ct.TransferFunction | Coefficients) -> np.ndarray:
    """Poles of a SISO transfer function (``sys.poles()`` without its common-denominator pass)."""
    return roots(coefficients(sys)[1])


def zeros(sys: ct.TransferFunction | Coefficients) -> np.ndarray:
    """Zeros of a SISO transfer function (as ``sys.zeros()``)."""
    return roots(coefficients(sys)[0])


def closed_loop_poles(L: ct.TransferFunction | Coefficients) -> np.ndarray:
    """Poles of ``control.feedback(L, 1)``: the roots of :math:`D_L + N_L` [1/s]."""
    num, den = coefficients(L)
    n = max(len(num), len(den))
    return roots(np.pad(den, (n - len(den), 0)) + np.pad(num, (n - len(num), 0)))


def closed_loop(Lr: ct.TransferFunction, L: ct.TransferFunction, inputs: str = "r", outputs: str = "y",
                name: str | None = None) -> ct.TransferFunction:
    r"""Two-degree-of-freedom closed loop :math:`L_r / (1 + L)`, minimal.

    :math:`L_r = C_r G` (set-point path), :math:`L = C G`. Built as
    ``Lr * control.feedback(1, L)`` and reduced with ``minreal`` (its default tolerance:
    the common poles of :math:`G` and the integrator cancel; origin roots are exact here).
    """
    T = (Lr * ct.feedback(ct.tf([1.0], [1.0]), L)).minreal()
    num, den = siso_coefficients(T)
    return ct.tf(num, den, inputs=inputs, outputs=outputs, name=name)

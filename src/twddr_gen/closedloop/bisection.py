r"""Bisection for the largest magnitude that passes a test monotone in the magnitude.

The search of the limits map (:mod:`twddr_gen.closedloop.limits`), on its own so that it can be
checked on a predicate whose threshold is known (``tests/test_limits_map.py``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Callable

__all__ = ["DEFAULT_REL_TOL", "DEFAULT_ABS_TOL", "Bisection", "bisect_threshold"]

DEFAULT_REL_TOL: float = 0.01  #: relative tolerance: stop when failed <= survived (1 + rel_tol)
DEFAULT_ABS_TOL: float = 0.05  #: absolute tolerance: stop when failed - survived <= abs_tol


@dataclass(frozen=True)
class Bisection:
    """What :func:`bisect_threshold` found.

    Attributes
    ----------
    value : float
        Largest magnitude seen to survive (``hi`` if it survived, 0 if ``lo`` did not).
    status : str
        ``"found"`` (bracketed to the tolerance), ``"at_least"`` (``hi`` survived: the
        threshold is ``>= hi``) or ``"none"`` (not even ``lo`` survived).
    first_failed : float or None
        Smallest magnitude seen to fail.
    evaluations : int
        Calls of the predicate.
    """

    value: float
    status: str
    first_failed: float | None
    evaluations: int


def bisect_threshold(survives: Callable[[float], bool], lo: float, hi: float, *,
                     rel_tol: float = DEFAULT_REL_TOL, abs_tol: float = DEFAULT_ABS_TOL) -> Bisection:
    r"""Largest ``a`` in ``[lo, hi]`` with ``survives(a)``, for a predicate monotone in ``a``.

    Tries ``lo`` (0 < lo < hi) and ``hi`` first (see :class:`Bisection` for the two
    edge cases), then halves the bracket at the geometric mean :math:`\sqrt{a_s a_f}` of
    the largest survived :math:`a_s` and the smallest failed :math:`a_f` until
    :math:`a_f \le a_s (1 + \text{rel\_tol})` or :math:`a_f - a_s \le \text{abs\_tol}`.

    Parameters
    ----------
    survives : callable
        ``survives(a) -> bool``; assumed True below some threshold and False above it.
    lo, hi : float
        The range searched, ``0 < lo < hi``, finite.
    rel_tol, abs_tol : float
        Stop when the bracket is below ``rel_tol`` relative or ``abs_tol`` absolute
        (both >= 0, not both 0).

    Returns
    -------
    Bisection
        Its ``value`` is :math:`a_s`, within the tolerance *below* the threshold.

    Raises
    ------
    ValueError
        A bad range or tolerances.
    """
    if not (math.isfinite(lo) and math.isfinite(hi) and 0.0 < lo < hi):
        raise ValueError(f"need 0 < lo < hi, finite; got lo = {lo!r}, hi = {hi!r}")
    if not (rel_tol >= 0.0 and abs_tol >= 0.0 and (rel_tol > 0.0 or abs_tol > 0.0)):
        raise ValueError(f"rel_tol = {rel_tol!r}, abs_tol = {abs_tol!r}: give tolerances >= 0, not both 0")
    n = 1
    if not survives(lo):
        return Bisection(0.0, "none", lo, n)
    n += 1
    if survives(hi):
        return Bisection(hi, "at_least", None, n)
    a_s, a_f = lo, hi
    while a_f > a_s * (1.0 + rel_tol) and a_f - a_s > abs_tol:
        mid = math.sqrt(a_s * a_f)
        n += 1
        if survives(mid):
            a_s = mid
        else:
            a_f = mid
    return Bisection(a_s, "found", a_f, n)

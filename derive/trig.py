"""A fast, exact canonical form for polynomials in sines and cosines.

SymPy's ``trigsimp``/``simplify`` are general and slow (tens of seconds on this model).
The expressions of a rigid-body derivation are polynomials in ``sin`` and ``cos`` of the
coordinates, for which reduction modulo ``sin^2 + cos^2 - 1`` (every ``cos^n`` with
``n >= 2`` rewritten as ``cos^(n-2) (1 - sin^2)``, then expanded) gives a unique
representation: two such expressions are equal exactly when their reductions are.
"""

import sympy as sp


def reduce_trig(expr, angles):
    """Reduce ``expr`` modulo ``sin(a)^2 + cos(a)^2 = 1`` for each ``a`` in ``angles``.

    Parameters
    ----------
    expr : sympy expression or Matrix
    angles : iterable of sympy expressions (the arguments of sin/cos)

    Returns
    -------
    The expanded expression in which every ``cos(a)`` appears at most to the first power.
    """
    if isinstance(expr, sp.MatrixBase):
        return expr.applyfunc(lambda e: reduce_trig(e, angles))
    cosines = {sp.cos(a_) for a_ in angles}
    e = sp.expand(expr)
    while True:
        def is_high_cos(z):
            return z.is_Pow and z.base in cosines and z.exp.is_Integer and z.exp >= 2

        if not e.has(*cosines) or not e.find(is_high_cos):
            return e
        e = sp.expand(e.replace(is_high_cos, lambda z: z.base ** (z.exp - 2) * (1 - sp.sin(z.base.args[0]) ** 2)))

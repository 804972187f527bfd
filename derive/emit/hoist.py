"""Parameter-only subexpressions lifted out of the functions a simulator calls at every step.

A closed-loop run evaluates the right-hand side four times per RK4 step with the same
parameters, and the ground reactions once per sample; a large share of each evaluation is
arithmetic on the parameters alone (``1/r**2``, ``J*2/r**2 + 2*M + m``, ``I_y + m*L**2``,
...), divisions among it. :class:`Hoister` rewrites a list of expressions as

* constants ``k0, k1, ...``: expressions in the parameters only, computed once per run
  (``twddr_constants``), and
* the outputs in the state, input and acceleration symbols and those constants,

collecting the terms of every sum by their non-constant factor first (``I_x*sin(a)**2 -
I_z*sin(a)**2 + m*L**2*sin(a)**2`` becomes ``k*sin(a)**2``) so that whole coefficients
become constants. The rewrite is exact algebra (no expansion or cancellation beyond
collecting equal factors); the results differ from the plain functions only by rounding,
which tests/test_generated_c.py bounds.
"""

import sympy as sp


def _is_const(e, params):
    return e.free_symbols <= params


def _collect(add, params):
    """The terms of a sum grouped by their non-constant factor (order of first appearance)."""
    groups = {}
    order = []
    for term in add.args:
        coeff, rest = term.as_independent(*(term.free_symbols - params), as_Add=False)
        if rest not in groups:
            groups[rest] = []
            order.append(rest)
        groups[rest].append(coeff)
    return [(sp.Add(*groups[rest]), rest) for rest in order]


class Hoister:
    """Lifts the parameter-only subexpressions of many expressions into one set of constants."""

    def __init__(self, params):
        self.params = frozenset(params)
        self.constants = {}  # expression in the parameters -> its symbol
        self._names = sp.numbered_symbols("k")
        self._memo = {}

    def constant(self, e):
        """The symbol of a parameter-only expression (a number stays itself; a lone parameter
        gets one too: the functions read nothing but the table)."""
        if e.is_Number:
            return e
        if e not in self.constants:
            self.constants[e] = next(self._names)
        return self.constants[e]

    def lift(self, e):
        e = sp.sympify(e)
        if e in self._memo:
            return self._memo[e]
        out = self._lift(e)
        self._memo[e] = out
        return out

    def _lift(self, e):
        if _is_const(e, self.params):
            return self.constant(e)
        if e.is_Atom:
            return e
        if e.is_Add:
            return sp.Add(*(self.constant(coeff) * self.lift(rest) for coeff, rest in _collect(e, self.params)))
        if e.is_Mul:
            consts = [a for a in e.args if _is_const(a, self.params)]
            others = [self.lift(a) for a in e.args if not _is_const(a, self.params)]
            return sp.Mul(self.constant(sp.Mul(*consts)), *others)
        return e.func(*(self.lift(a) for a in e.args))

    def table(self):
        """``[(symbol, expression)]`` of the constants, in the order they were named."""
        return sorted(((s, e) for e, s in self.constants.items()), key=lambda se: int(se[0].name[1:]))


def early_reciprocals(block, early):
    """``block`` (locals, outputs after CSE) with every ``1/b`` whose ``b`` depends on ``early``
    symbols only (the angles' sines and cosines, the constants) taken out as its own local
    ``inv0, inv1, ...``, so that C computes ``x*inv`` instead of ``x/b``: the division then
    waits for ``b`` alone, which is ready early, and runs beside the numerator instead of after
    it (the right-hand side's critical path is the pitch acceleration's; a multiplication costs
    a fraction of a division's latency). Exact up to one rounding of the quotient.
    """
    known = set(early)
    names = sp.numbered_symbols("inv")
    made = {}
    out_locals = []

    def take(e):
        pows = [p for p in sp.preorder_traversal(e) if p.is_Pow and p.exp == -1 and not p.base.is_Number
                and p.base.free_symbols <= known]
        rep = {}
        for p in pows:
            if p not in made:
                made[p] = next(names)
                out_locals.append((made[p], p))
            rep[p] = made[p]
        return e.xreplace(rep) if rep else e

    for lhs, rhs in block.locals:
        rhs = take(sp.sympify(rhs))
        out_locals.append((lhs, rhs))
        if rhs.free_symbols <= known:
            known.add(lhs)
    outputs = [take(sp.sympify(e)) for e in block.outputs]
    return type(block)(out_locals, outputs)

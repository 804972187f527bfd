"""Printer of ``generated/statespace_default.json``: A, B, C, D at Table 1's parameters.

Numbers are evaluated at 30 digits (SymPy/mpmath, not the platform's BLAS) and written
with 15 significant digits, so the file is byte-identical on every machine.
"""

import json

import mpmath
import sympy as sp

from twddr_gen.params import DEFAULT, PARAM_NAMES

from ..symbols import INPUT_NAMES, STATE_NAMES, params
from .common import banner_lines

_DIGITS = 30


def _num(x):
    """A real number to 15 significant digits, negative zero written as zero."""
    v = float(f"{float(x):.15g}")
    return 0.0 if abs(v) < 1e-20 else v  # rounding residue of exact zeros at 30 digits


def render(A_sym, B_sym):
    subs = {s_: sp.Float(repr(getattr(DEFAULT, n)), _DIGITS) for s_, n in zip(params, PARAM_NAMES)}
    A = A_sym.xreplace(subs).evalf(_DIGITS)
    B = B_sym.xreplace(subs).evalf(_DIGITS)
    with mpmath.workdps(_DIGITS):
        eig = mpmath.eig(mpmath.matrix([[mpmath.mpf(str(A[i, j])) for j in range(7)] for i in range(7)]),
                         left=False, right=False)
        eig = sorted(((_num(mpmath.re(e)), _num(mpmath.im(e))) for e in eig))
    n = len(STATE_NAMES)
    doc = {
        "banner": banner_lines("State space of the robot linearized about upright rest, eq. (55)-(57) corrected."),
        "parameters": {k: float(v) for k, v in DEFAULT.as_dict().items()},
        "parameters_note": "paper Table 1; r = 0.05 m = sqrt(2 J / M), a uniform disc (the paper gives no r)",
        "states": list(STATE_NAMES),
        "inputs": list(INPUT_NAMES),
        "outputs": list(STATE_NAMES),
        "A": [[_num(A[i, j]) for j in range(n)] for i in range(n)],
        "B": [[_num(B[i, j]) for j in range(len(INPUT_NAMES))] for i in range(n)],
        "C": [[1.0 if i == j else 0.0 for j in range(n)] for i in range(n)],
        "D": [[0.0] * len(INPUT_NAMES) for _ in range(n)],
        "open_loop_eigenvalues": [{"re": re_, "im": im_} for re_, im_ in eig],
    }
    return _dump(doc)


def _dump(doc):
    """JSON with one line per matrix row (diff-friendly), keys in insertion order."""
    lines = ["{"]
    items = list(doc.items())
    for k, (key, val) in enumerate(items):
        sep = "," if k < len(items) - 1 else ""
        if isinstance(val, list) and val and isinstance(val[0], (list, dict)):
            rows = [f"    {json.dumps(row)}" for row in val]
            lines.append(f"  {json.dumps(key)}: [\n" + ",\n".join(rows) + f"\n  ]{sep}")
        else:
            lines.append(f"  {json.dumps(key)}: {json.dumps(val)}{sep}")
    lines.append("}")
    return "\n".join(lines) + "\n"

"""Printer of ``generated/twddr_model.h`` and ``generated/twddr_model.c`` (C99).

No allocation, no globals; every array argument is documented index by index in the
header. Besides the model functions, the C file carries a fixed-step RK4 integrator
(``twddr_rk4_step``) so that a simulator can take a whole control period in one call, and
the per-step functions with their parameter-only constants computed once per run
(:class:`derive.emit.spec.Prepared`: ``twddr_constants``, ``twddr_rhs_k``,
``twddr_reactions_k``, ``twddr_rk4_step_k`` and their ``motor_`` twins), which the RK4 steps
use.
"""

import sympy as sp
from sympy.codegen.rewriting import create_expand_pow_optimization, optimize
from sympy.printing.c import C99CodePrinter

from twddr_gen.params import MOTOR_NAMES, PARAM_NAMES

from ..symbols import INPUT_NAMES, MOTOR_INPUT_NAMES, STATE, STATE_NAMES
from .common import banner_lines, cse_block, inputs_sha256, used_symbols
from .hoist import Hoister, early_reciprocals
from .spec import TRIG_REFRESH

_EXPAND_POW = create_expand_pow_optimization(3)


class _Printer(C99CodePrinter):
    """C99 printer; integer powers up to 3 become products (see ``_EXPAND_POW``)."""


class _TreePrinter(_Printer):
    """The printer of the prepared functions: a sum of n terms as a balanced tree of additions,
    depth log2(n) instead of n - 1 (C adds left to right; without -ffast-math the compiler may
    not reassociate), so that a term that arrives late (the stage's pitch rate) waits for few
    additions. Rounding differs from the plain functions' by the order only."""

    def _print_Add(self, expr, order=None):
        terms = self._as_ordered_terms(expr, order=order)
        return self._tree(terms)

    def _term(self, term):
        text = self._print(term)
        return f"({text})" if term.is_Add else text

    def _tree(self, terms):
        if len(terms) == 1:
            return self._term(terms[0])
        mid = (len(terms) + 1) // 2
        left, right = terms[:mid], terms[mid:]
        if len(right) == 1 and right[0].could_extract_minus_sign():
            return f"({self._tree(left)} - {self._term(-right[0])})"
        return f"({self._tree(left)} + {self._tree(right)})"


def _c(expr, printer):
    return printer.doprint(optimize(sp.sympify(expr), [_EXPAND_POW]))


def _signature(fn):
    args = [f"const double {g.name}[{len(g.symbols)}]" for g in fn.args]
    n_out = max(1, len(fn.outputs))
    if fn.shape == ():
        return f"double twddr_{fn.name}({', '.join(args)})"
    return f"void twddr_{fn.name}({', '.join(args)}, double out[{n_out}])"


def _header_doc(fn):
    lines = [f"/* {fn.summary}"]
    for g in fn.args:
        lines.append(f" * {g.name}[{len(g.symbols)}]:")
        lines += [f" *   [{i}] {doc}" for i, doc in enumerate(g.docs)]
    if fn.shape == ():
        lines.append(f" * returns: {fn.out_docs[0]}")
    elif len(fn.shape) == 1:
        lines.append(f" * out[{fn.shape[0]}]:")
        lines += [f" *   [{i}] {doc}" for i, doc in enumerate(fn.out_docs)]
    else:
        rows, cols = fn.shape
        lines.append(f" * out[{rows * cols}]: row-major {rows}x{cols}, out[i*{cols} + j]; {fn.out_docs[0]}")
    lines.append(" */")
    return "\n".join(lines)


def _body(fn, printer, block=None, signature=None, consts=None):
    """A function's definition; ``block``/``signature`` for a prepared one, whose constants
    arrive in ``const double k[]`` (``consts``: the names it uses, read from it)."""
    block = block or cse_block(fn.outputs)
    out = [signature or _signature(fn), "{"]
    for sym in consts or ():
        out.append(f"    const double {sym} = k[{int(sym.name[1:])}];")
    for g in fn.args:
        used = used_symbols(block, g.symbols)
        if not used:
            out.append(f"    (void){g.name};")
        for i, sym in enumerate(g.symbols):
            if sym in used:
                out.append(f"    const double {sym} = {g.name}[{i}];")
    for lhs, rhs in block.locals:
        out.append(f"    const double {lhs} = {_c(rhs, printer)};")
    if fn.shape == ():
        out.append(f"    return {_c(block.outputs[0], printer)};")
    else:
        for i, e in enumerate(block.outputs):
            out.append(f"    out[{i}] = {_c(e, printer)};")
    out.append("}")
    return "\n".join(out)


def _banner():
    lines = banner_lines("C99 equations of motion of the two-wheeled differential-drive robot.")
    return "/*\n" + "\n".join(f" * {ln}" for ln in lines) + "\n */"


RK4_DECL = """/* Advance the state by n_steps fixed RK4 steps of size h [s], inputs held constant
 * (zero-order hold). state and state_next may be the same array.
 * state[7], inputs[4], p[12]: as for twddr_rhs; state_next[7]: the state after n_steps*h. */
void twddr_rk4_step(const double state[TWDDR_NX], const double inputs[TWDDR_NU],
                    const double p[TWDDR_NP], double h, int n_steps,
                    double state_next[TWDDR_NX]);"""

TRIG_DECL = """/* sin(alpha), cos(alpha), sin(theta), cos(theta) of a state (libm's): the trig[4] the
 * prepared functions take and twddr_rk4_step_k carries. */
void twddr_trig(const double state[TWDDR_NX], double trig[4]);"""

TRIG_DEF = """static inline void twddr_trig_(const double state[TWDDR_NX], double trig[4])
{
    trig[0] = sin(state[3]);
    trig[1] = cos(state[3]);
    trig[2] = sin(state[2]);
    trig[3] = cos(state[2]);
}

void twddr_trig(const double state[TWDDR_NX], double trig[4])
{
    twddr_trig_(state, trig);
}"""


def _rk4_wrapper(prefix, motor):
    """``twddr_<prefix>rk4_step``: the plain RK4 step, on the prepared functions (constants and the
    sines computed for the one call)."""
    name = f"twddr_{prefix}rk4_step"
    pad = " " * (len(name) + 6)
    margs = "const double motor[TWDDR_NM], " if motor else ""
    nk = f"TWDDR_{prefix.upper()}NK"
    consts = f"twddr_{prefix}constants(p, {'motor, ' if motor else ''}k);"
    return f"""void {name}(const double state[TWDDR_NX], const double inputs[TWDDR_NU],
{pad}const double p[TWDDR_NP], {margs}double h, int n_steps,
{pad}double state_next[TWDDR_NX])
{{
    double k[{nk}], trig[4];
    {consts}
    twddr_trig_(state, trig);
    twddr_{prefix}rk4_step_k(state, inputs, k, h, n_steps, state_next, trig, 0);
}}"""


RK4_DEF = _rk4_wrapper("", False)
MOTOR_RK4_DEF = _rk4_wrapper("motor_", True)

MOTOR_RK4_DECL = """/* The same RK4 for the motor-driven model: inputs[4] are V_L, V_R [V], F_d, tau_d;
 * motor[6] as for twddr_motor_rhs. state and state_next may be the same array. */
void twddr_motor_rk4_step(const double state[TWDDR_NX], const double inputs[TWDDR_NU],
                          const double p[TWDDR_NP], const double motor[TWDDR_NM], double h,
                          int n_steps, double state_next[TWDDR_NX]);"""


TURN_DECL = """/* sin and cos of (angle + delta) from s = sin(angle), c = cos(angle), for a small delta to
 * rounding (|delta| <= 2^-8: Taylor series and the angle-addition formulas; above: libm's sin and
 * cos of delta); the RK4 steps' stage angles. s_out, c_out: sin and cos of angle + delta. */
void twddr_turn(double s, double c, double delta, double *s_out, double *c_out);"""

TURN_DEF = """/* sin and cos of (angle + delta) from s = sin(angle), c = cos(angle): the angle-addition formulas,
 * with sin and cos of a small delta (|delta| <= 2^-8) from their Taylor series, whose truncation
 * (below delta^6/5040 relative for sin, delta^6/720 for cos: 7e-19 and 5e-18) is under the rounding
 * of the sum, and from libm above that. The RK4 steps turn the stage-1 sines and cosines to each
 * later stage's angle with it, and to the new state's: no libm call per step (the caller refreshes
 * them every TWDDR_TRIG_REFRESH steps) instead of four sincos per angle. */
static inline void twddr_turn_(double s, double c, double delta, double *s_out, double *c_out)
{
    double sd, cd;
    if (fabs(delta) <= 0.00390625) {
        const double d2 = delta * delta;
        sd = delta - delta * d2 * ((1.0 / 6.0) - d2 * (1.0 / 120.0));
        cd = 1.0 - d2 * (0.5 - d2 * (1.0 / 24.0));
    } else {
        sd = sin(delta);
        cd = cos(delta);
    }
    *s_out = s * cd + c * sd;
    *c_out = c * cd - s * sd;
}

void twddr_turn(double s, double c, double delta, double *s_out, double *c_out)
{
    twddr_turn_(s, c, delta, s_out, c_out);
}

/* trig[4] (sin alpha, cos alpha, sin theta, cos theta) of the stage angles alpha + f*rate[3],
 * theta + f*rate[2] from those of stage 1 (trig1). */
static inline void twddr_stage_trig_(const double trig1[4], const double rate[TWDDR_NX], double f, double trig[4])
{
    twddr_turn_(trig1[0], trig1[1], f * rate[3], &trig[0], &trig[1]);
    twddr_turn_(trig1[2], trig1[3], f * rate[2], &trig[2], &trig[3]);
}"""


def _rk4_k(prefix, read):
    """``(declaration, definition)`` of ``twddr_<prefix>rk4_step_k``: the RK4 of both models on
    the constants of ``twddr_<prefix>constants``, the state's sines and cosines carried in and
    out, the first stage's derivative out. ``read``: the state indices ``rhs_k`` reads (the
    speeds: the angles arrive as sines, the position not at all); only those get stage values."""
    nk = f"TWDDR_{prefix.upper()}NK"
    name = f"twddr_{prefix}rk4_step_k"
    pad = " " * (len(name) + 6)
    # inputs, k, trig and rate0 alias nothing else of the call (state and state_next may be one
    # array): restrict lets the compiler keep the held inputs and the constants in registers over
    # the stages, where a store to rate0 or trig could otherwise have changed them
    sig = (f"void {name}(const double state[TWDDR_NX], const double inputs[TWDDR_RESTRICT TWDDR_NU],\n"
           f"{pad}const double k[TWDDR_RESTRICT {nk}], double h, int n_steps, double state_next[TWDDR_NX],\n"
           f"{pad}double trig[TWDDR_RESTRICT 4], double rate0[TWDDR_RESTRICT TWDDR_NX])")
    decl = (f"/* twddr_{prefix}rk4_step on the constants k of twddr_{prefix}constants (compute them once per run).\n"
            f" * trig[4]: in, sin(alpha), cos(alpha), sin(theta), cos(theta) of state; out, those of\n"
            f" * state_next, for the next step. No libm call: the stages' sines are turned from the\n"
            f" * incoming ones (twddr_turn) and the outgoing ones by the step's own increments of alpha and\n"
            f" * theta, each turn within an ulp or two of libm's sin and cos (tests/test_generated_c.py).\n"
            f" * A caller that carries trig from step to step refreshes it from twddr_trig every\n"
            f" * TWDDR_TRIG_REFRESH steps, so that the turns' rounding cannot pile up (twddr_loop does, at\n"
            f" * the samples k divisible by it). inputs, k, trig and rate0 must not overlap each other\n"
            f" * or the states (C99 restrict).\n"
            f" * rate0[7]: if not NULL (and n_steps >= 1), the state derivative at (state, inputs), the first\n"
            f" * stage (pass its accelerations rate0 + 4 and the incoming trig to twddr_{prefix}reactions_k for\n"
            f" * the ground forces at this sample). state and state_next may be the same array. */\n"
            f"{sig};")
    rhs = f"twddr_{prefix}rhs_k_"

    def stage(rate, step):
        return "\n".join(f"        zt[{i}] = z[{i}] + {step} * {rate}[{i}];" for i in read)

    body = f"""{sig}
{{
    double z[TWDDR_NX], zt[TWDDR_NX] = {{0.0}}, k1[TWDDR_NX], k2[TWDDR_NX], k3[TWDDR_NX], k4[TWDDR_NX];
    double t1[4], t[4];
    int i, step;
    for (i = 0; i < TWDDR_NX; ++i) z[i] = state[i];
    for (i = 0; i < 4; ++i) t1[i] = trig[i];
    for (step = 0; step < n_steps; ++step) {{
        {rhs}(z, t1, inputs, k, k1);
        if (step == 0 && rate0)
            for (i = 0; i < TWDDR_NX; ++i) rate0[i] = k1[i];
{stage("k1", "0.5 * h")}
        twddr_stage_trig_(t1, k1, 0.5 * h, t);
        {rhs}(zt, t, inputs, k, k2);
{stage("k2", "0.5 * h")}
        twddr_stage_trig_(t1, k2, 0.5 * h, t);
        {rhs}(zt, t, inputs, k, k3);
{stage("k3", "h")}
        twddr_stage_trig_(t1, k3, h, t);
        {rhs}(zt, t, inputs, k, k4);
        for (i = 0; i < TWDDR_NX; ++i) zt[i] = z[i] + h / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i]);
        /* the new angles' sines: the old ones turned by the increments (exact differences where
         * the angle keeps its binade, as it does over a step) */
        twddr_turn_(t1[0], t1[1], zt[3] - z[3], &t1[0], &t1[1]);
        twddr_turn_(t1[2], t1[3], zt[2] - z[2], &t1[2], &t1[3]);
        for (i = 0; i < TWDDR_NX; ++i) z[i] = zt[i];
    }}
    for (i = 0; i < TWDDR_NX; ++i) state_next[i] = z[i];
    for (i = 0; i < 4; ++i) trig[i] = t1[i];
}}"""
    return decl, body




def _nk(prep):
    return f"TWDDR_{prep.prefix.upper()}NK"


def _prepared_text(prep, printer):
    """Declarations and definitions of one :class:`Prepared` group: the constants function first."""
    const_syms = frozenset(s_ for g in prep.const_args for s_ in g.symbols)
    hoister = Hoister(const_syms)
    lifted = [tuple(hoister.lift(e) for e in fn.outputs) for fn in prep.functions]
    table = hoister.table()
    nk = _nk(prep)
    ks = [k for k, _ in table]
    cname = f"twddr_{prep.prefix}constants"
    cargs = ", ".join(f"const double {g.name}[{len(g.symbols)}]" for g in prep.const_args)
    csig = f"void {cname}({cargs}, double k[{nk}])"
    cdoc = ([f"/* The {len(table)} parameter-only constants of the twddr_{prep.prefix}*_k functions, once per run"]
            + [f" * {g.name}[{len(g.symbols)}]: as for twddr_{prep.prefix}rhs" for g in prep.const_args]
            + [f" * k[{nk}]: filled (pass it to the _k functions; it depends on nothing else) */"])
    cfn_block = cse_block(tuple(e for _, e in table))
    cbody = [csig, "{"]
    for g in prep.const_args:
        used = used_symbols(cfn_block, g.symbols)
        if not used:
            cbody.append(f"    (void){g.name};")
        cbody += [f"    const double {sym} = {g.name}[{i}];" for i, sym in enumerate(g.symbols) if sym in used]
    cbody += [f"    const double {lhs} = {_c(rhs, printer)};" for lhs, rhs in cfn_block.locals]
    cbody += [f"    k[{i}] = {_c(e, printer)};" for i, e in enumerate(cfn_block.outputs)]
    cbody.append("}")
    decls = [f"#define {nk} {len(table)}  /* constants of twddr_{prep.prefix}constants */", "",
             "\n".join(cdoc), csig + ";", ""]
    defs = ["\n".join(cbody), ""]
    early = set(ks) | {s_ for fn in prep.functions for g in fn.args if g.name == "trig" for s_ in g.symbols}
    for fn, outs in zip(prep.functions, lifted):
        block = early_reciprocals(cse_block(outs), early)
        free = set().union(*(sp.sympify(e).free_symbols for _, e in block.locals),
                           *(sp.sympify(e).free_symbols for e in block.outputs))
        used_k = [k for k in ks if k in free]
        args = [f"const double {g.name}[{len(g.symbols)}]" for g in fn.args] + [f"const double k[{nk}]"]
        sig = f"void twddr_{fn.name}({', '.join(args)}, double out[{len(fn.outputs)}])"
        doc = [f"/* {fn.summary}"]
        for g in fn.args:
            doc.append(f" * {g.name}[{len(g.symbols)}]:")
            doc += [f" *   [{i}] {d}" for i, d in enumerate(g.docs)]
        doc.append(f" * k[{nk}]: from {cname}")
        doc.append(f" * out[{len(fn.outputs)}]:")
        doc += [f" *   [{i}] {d}" for i, d in enumerate(fn.out_docs)]
        doc.append(" */")
        decls += ["\n".join(doc), sig + ";", ""]
        # the body as a static inline function, which the RK4 steps inline (a call would pass the
        # stage's speeds and the results through memory on the critical path), and the public one
        inner = sig.replace(f"void twddr_{fn.name}(", f"static inline void twddr_{fn.name}_(", 1)
        call_args = ", ".join([g.name for g in fn.args] + ["k", "out"])
        defs += [_body(fn, _TreePrinter(), block, inner, used_k), "",
                 f"{sig}\n{{\n    twddr_{fn.name}_({call_args});\n}}", ""]
    return decls, defs


def render(functions, prepared=()):
    """``(header_text, source_text)``."""
    printer = _Printer()
    guard = "TWDDR_MODEL_H"
    h = [_banner(), f"#ifndef {guard}", f"#define {guard}", "",
         "/* Layouts (all arrays of double):",
         " *   state:  " + ", ".join(f"[{i}] {n}" for i, n in enumerate(STATE_NAMES)),
         " *   inputs: " + ", ".join(f"[{i}] {n}" for i, n in enumerate(INPUT_NAMES)),
         " *   p:      " + ", ".join(f"[{i}] {n}" for i, n in enumerate(PARAM_NAMES)),
         " * The motor-driven model (twddr_motor_*) takes voltages and the motor vector:",
         " *   inputs: " + ", ".join(f"[{i}] {n}" for i, n in enumerate(MOTOR_INPUT_NAMES)),
         " *   motor:  " + ", ".join(f"[{i}] {n}" for i, n in enumerate(MOTOR_NAMES)),
         " * No function allocates or keeps state; all are reentrant. */", "",
         "#define TWDDR_NX 7  /* states */",
         "#define TWDDR_NU 4  /* inputs */",
         "#define TWDDR_NP 12 /* parameters */",
         "#define TWDDR_NF 3  /* constraint forces */",
         f"#define TWDDR_NM {len(MOTOR_NAMES)}  /* motor constants */",
         f"#define TWDDR_TRIG_REFRESH {TRIG_REFRESH} /* steps between refreshes of carried sines (twddr_rk4_step_k) */", "",
         "/* C99 restrict for the prepared RK4 step's arrays, nothing in C++ (no such keyword) */",
         "#ifdef __cplusplus", "#define TWDDR_RESTRICT", "#else", "#define TWDDR_RESTRICT restrict", "#endif", "",
         "#ifdef __cplusplus", 'extern "C" {', "#endif", "",
         "/* sha256 of the generator's inputs; equals the banner's, to detect a stale build. */",
         "const char *twddr_model_id(void);", ""]
    for fn in functions:
        h += [_header_doc(fn), _signature(fn) + ";", ""]
    prep_defs = []
    rk4_decls, rk4_defs = [], []
    for prep in prepared:
        rhs_k = next(fn for fn in prep.functions if fn.name == f"{prep.prefix}rhs_k")
        free = set().union(*(sp.sympify(e).free_symbols for e in rhs_k.outputs))
        decl, body = _rk4_k(prep.prefix, [i for i, sym in enumerate(STATE) if sym in free])
        rk4_decls += [decl, ""]
        rk4_defs += [body, ""]
        decls, defs = _prepared_text(prep, printer)
        h += decls
        prep_defs += defs
    h += [TRIG_DECL, "", TURN_DECL, "", RK4_DECL, "", MOTOR_RK4_DECL, ""] + rk4_decls + ["#ifdef __cplusplus", "}", "#endif", "", f"#endif /* {guard} */", ""]
    c = [_banner(), '#include <math.h>', '', '#include "twddr_model.h"', "",
         "const char *twddr_model_id(void)", "{", f'    return "{inputs_sha256()}";', "}", ""]
    for fn in functions:
        c += [_body(fn, printer), ""]
    c += prep_defs
    c += [TRIG_DEF, "", TURN_DEF, ""] + rk4_defs + [RK4_DEF, "", MOTOR_RK4_DEF, ""]
    return "\n".join(h), "\n".join(c)

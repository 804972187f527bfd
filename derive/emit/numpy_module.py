"""Printer of ``generated/twddr_model.py``: NumPy (batched) and ``math`` (one state) code."""

from sympy.printing.numpy import NumPyPrinter
from sympy.printing.pycode import PythonCodePrinter

from twddr_gen.params import MOTOR_NAMES, PARAM_NAMES

from ..symbols import INPUT_NAMES, MOTOR_INPUT_NAMES, STATE_NAMES
from .common import banner_lines, cse_block, used_symbols
from .spec import TRIG_REFRESH

#: Functions that also get a pure-Python ``math`` twin for one state (``<name>_scalar``).
SCALAR_TWINS = ("rhs", "accelerations", "constraint_forces", "wheel_loads", "energy",
                "motor_rhs", "motor_accelerations", "motor_constraint_forces", "motor_wheel_loads",
                "motor_outputs", "motor_energy", "wheel_rates", "imu_readings")


def _docstring(fn, batched):
    lines = [fn.summary, ""]
    lines += ["Parameters", "----------"]
    for g in fn.args:
        n = len(g.symbols)
        lines.append(f"{g.name} : array_like, shape {'(..., ' + str(n) + ')' if batched else '(' + str(n) + ',)'}")
        lines += [f"    [{i}] {doc}" for i, doc in enumerate(g.docs)]
    lines += ["", "Returns", "-------"]
    shape = ", ".join(str(s_) for s_ in fn.shape)
    if batched:
        lines.append(f"ndarray, shape (...{', ' + shape if shape else ''})")
    else:
        lines.append("float" if not fn.shape else f"list of {len(fn.outputs)} floats (row-major)")
    lines += [f"    {doc}" for doc in fn.out_docs]
    return "\n".join("    " + ln if ln else "" for ln in lines)


def _function(fn, batched):
    printer = NumPyPrinter({"fully_qualified_modules": True}) if batched else PythonCodePrinter(
        {"fully_qualified_modules": True})
    block = cse_block(fn.outputs)
    name = fn.name if batched else f"{fn.name}_scalar"
    args = ", ".join(g.name for g in fn.args)
    out = [f"def {name}({args}):", '    """' + _docstring(fn, batched).lstrip() + '\n    """']
    for g in fn.args:
        if batched:
            out.append(f"    {g.name} = numpy.asarray({g.name}, dtype=float)")
        for i, sym in enumerate(g.symbols):
            if sym in used_symbols(block, g.symbols):
                index = f"[..., {i}]" if batched else f"[{i}]"
                out.append(f"    {sym} = {g.name}{index}")
    for lhs, rhs in block.locals:
        out.append(f"    {lhs} = {printer.doprint(rhs)}")
    exprs = [printer.doprint(e) for e in block.outputs]
    if batched:
        out.append(f"    return _stack(({', '.join(exprs)},), {fn.shape!r})")
    elif fn.shape == ():
        out.append(f"    return float({exprs[0]})")
    else:
        out.append("    return [" + ", ".join(f"float({e})" for e in exprs) + "]")
    return "\n".join(out)


HELPERS = '''
def _stack(components, shape):
    """Broadcast the components against each other and stack them on trailing axes."""
    arrays = numpy.broadcast_arrays(*[numpy.asarray(c, dtype=float) for c in components])
    stacked = numpy.stack(arrays, axis=-1)
    if shape == ():
        return stacked[..., 0]
    return stacked.reshape(stacked.shape[:-1] + shape)
'''


def render(functions):
    """The text of ``generated/twddr_model.py``."""
    head = ["# " + ln for ln in banner_lines("twddr_model.py: the robot's equations of motion, NumPy and math.")]
    doc = [
        '"""Equations of motion of the two-wheeled differential-drive robot (generated).',
        "",
        "Every function taking arrays works on one state (shape (7,)) or a batch (shape (..., 7));",
        "the ``*_scalar`` twins take one state as a sequence and use only ``math`` (faster for",
        "one state). Layouts:",
        "",
        "state:  " + ", ".join(f"[{i}] {n}" for i, n in enumerate(STATE_NAMES)),
        "inputs: " + ", ".join(f"[{i}] {n}" for i, n in enumerate(INPUT_NAMES)),
        "p:      " + ", ".join(f"[{i}] {n}" for i, n in enumerate(PARAM_NAMES)),
        "",
        "The motor-driven model (``motor_*`` functions) takes voltages and the motor vector:",
        "",
        "inputs: " + ", ".join(f"[{i}] {n}" for i, n in enumerate(MOTOR_INPUT_NAMES)),
        "motor:  " + ", ".join(f"[{i}] {n}" for i, n in enumerate(MOTOR_NAMES)),
        '"""',
    ]
    body = [
        "import math",
        "",
        "import numpy",
        "",
        f"STATE_NAMES = {tuple(STATE_NAMES)!r}",
        f"INPUT_NAMES = {tuple(INPUT_NAMES)!r}",
        f"PARAM_NAMES = {tuple(PARAM_NAMES)!r}",
        f"MOTOR_INPUT_NAMES = {tuple(MOTOR_INPUT_NAMES)!r}",
        f"MOTOR_NAMES = {tuple(MOTOR_NAMES)!r}",
        "MOTOR_OUTPUT_NAMES = ('i_L', 'i_R', 'tau_L', 'tau_R')",
        "CONSTRAINT_FORCE_NAMES = ('traction_L', 'traction_R', 'lateral')",
        "WHEEL_LOAD_NAMES = ('normal_L', 'normal_R')",
        "#: steps between refreshes of the sines the C RK4 step twddr_rk4_step_k carries (TWDDR_TRIG_REFRESH)",
        f"TRIG_REFRESH = {TRIG_REFRESH}",
        HELPERS,
    ]
    parts = []
    for fn in functions:
        parts.append(_function(fn, batched=True))
        if fn.name in SCALAR_TWINS:
            parts.append(_function(fn, batched=False))
    text = "\n".join(head + doc) + "\n\n" + "\n".join(body) + "\n\n" + "\n\n\n".join(parts) + "\n"
    return text.replace("\n\n\n\n", "\n\n\n")

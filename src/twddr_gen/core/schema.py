r"""One declaration per setting: the vocabulary every configuration object is written in.

A setting is a field of a frozen dataclass declared with :func:`setting` (name, type, unit,
bounds, default, doc in one line); a group of settings that a file holds as a TOML table
is a field declared with :func:`section`. From those declarations alone this module
produces

* validation (:func:`check`, called by each class's ``__post_init__``), with a one-line
  message that names the setting, its value and the fix (:class:`SettingError`);
* reading a parsed TOML mapping into the object (:func:`read`), with the same messages
  prefixed by the file and the ``table.key``;
* writing the object back as TOML that reads back equal (:func:`toml_lines`);
* the documentation table (:func:`markdown_table`).

Adding a setting is one line in its class. Checks that tie several settings together (a
rigid body's inertias, the planner's continuity ``k_b = rho k_a``) stay in the class's
``__post_init__``, after :func:`check`, and raise :class:`SettingError` too.

This module uses the standard library only, so that every layer may import it (the
controllers included: it is how their settings are declared, not a file format).

Example
-------
>>> from dataclasses import dataclass
>>> @dataclass(frozen=True)
... class Motor:
...     V_max: float = setting(12.0, "V", "supply voltage", gt=0)
...     def __post_init__(self) -> None:
...         check(self)
>>> Motor(V_max=-1)
Traceback (most recent call last):
...
twddr_gen.core.schema.SettingError: V_max = -1 V must be positive
"""

from __future__ import annotations

import math
import re
from dataclasses import MISSING, Field, dataclass, field, fields
from typing import Any, Iterator, Mapping

from .errors import TwddrError

__all__ = [
    "Spec",
    "SettingError",
    "setting",
    "section",
    "settings_of",
    "sections_of",
    "check",
    "read",
    "toml_value",
    "toml_lines",
    "markdown_table",
    "NAME_CHARS",
    "is_safe_name",
    "safe_name",
]

#: The characters of a name that reaches generated C, file names or paths (a profile's): letters,
#: digits and ``. _ + -``, starting with a letter or digit, at most 64 of them.
NAME_CHARS = "letters, digits, '.', '_', '+' and '-' (starting with a letter or digit, at most 64)"
_NAME = re.compile(r"[A-Za-z0-9][A-Za-z0-9._+-]{0,63}")


def is_safe_name(name: object) -> bool:
    """Whether ``name`` is of :data:`NAME_CHARS` (so it can be a file name and sit in a C comment)."""
    return isinstance(name, str) and _NAME.fullmatch(name) is not None


def safe_name(text: str) -> str:
    """``text`` made a name of :data:`NAME_CHARS`: every other character becomes ``_``."""
    out = re.sub(r"[^A-Za-z0-9._+-]", "_", text)[:64]
    return out if out and out[0].isalnum() else ("p" + out)[:64]

_KINDS = ("float", "int", "bool", "str", "matrix")


class SettingError(TwddrError, ValueError):
    """An invalid setting: ``key`` is its dotted name, the message is one line.

    ``str(error)`` reads ``"<key> = <value> <unit> must ...; <fix>"``.
    """

    def __init__(self, key: str, text: str) -> None:
        self.key = key
        self.text = text
        super().__init__(f"{key} {text}")

    def within(self, prefix: str) -> "SettingError":
        """The same error with the key prefixed by a table name (``planner.`` + key)."""
        return SettingError(f"{prefix}.{self.key}" if prefix else self.key, self.text)


@dataclass(frozen=True)
class Spec:
    """What :func:`setting` declares about one field (see there)."""

    unit: str
    doc: str
    kind: str
    optional: bool = False
    gt: float | None = None
    ge: float | None = None
    lt: float | None = None
    le: float | None = None
    choices: tuple[str, ...] = ()
    or_bool: bool = False
    in_files: bool = True
    may_omit: bool = False

    def bounds_text(self) -> str:
        """The bounds in words, e.g. ``positive``, ``in (0, 1.5708]``, ``an integer >= 0``."""
        lo = ("(", self.gt) if self.gt is not None else ("[", self.ge) if self.ge is not None else None
        hi = (")", self.lt) if self.lt is not None else ("]", self.le) if self.le is not None else None
        if self.choices:
            return "one of " + ", ".join(self.choices)
        if self.kind == "int":
            if lo and hi:
                return f"an integer in {lo[0]}{lo[1]:.0f}, {hi[1]:.0f}{hi[0]}"
            return "an integer" + (f" >= {lo[1]:g}" if lo and lo[0] == "[" else
                                   f" > {lo[1]:g}" if lo else "")
        if lo and hi:
            return f"in {lo[0]}{lo[1]:g}, {hi[1]:g}{hi[0]}"
        if lo:
            if lo[1] == 0:
                return "positive" if lo[0] == "(" else ">= 0"
            return f"{'>' if lo[0] == '(' else '>='} {lo[1]:g}"
        if hi:
            return f"{'<' if hi[0] == ')' else '<='} {hi[1]:g}"
        return ""

    def type_text(self) -> str:
        """The TOML type in words, for the documentation table."""
        base = {"float": "number", "int": "integer", "bool": "true/false", "str": "string",
                "matrix": "array of arrays of numbers"}[self.kind]
        if self.or_bool:
            base += " or true/false"
        return base + (" (optional)" if self.optional else "")


def setting(default: Any, unit: str = "", doc: str = "", *, kind: str | None = None,
            gt: float | None = None, ge: float | None = None, lt: float | None = None,
            le: float | None = None, choices: tuple[str, ...] = (), optional: bool = False,
            or_bool: bool = False, in_files: bool = True, may_omit: bool = False) -> Any:
    """Declare one setting: a dataclass field with its unit, bounds and doc.

    Parameters
    ----------
    default
        The default value (``None`` for an optional limit that is off by default;
        ``dataclasses.MISSING`` for a setting without default, which must be given).
    unit : str
        SI unit, written in messages, files and the documentation (``""``: none).
    doc : str
        One line: what the setting is.
    kind : {"float", "int", "bool", "str", "matrix"}, optional
        Inferred from ``default`` when not given (``None`` defaults mean ``"float"``).
        ``"matrix"`` (never inferred): a TOML array of equally long arrays of finite numbers,
        held as a tuple of tuples of floats (``()``: none given); its shape is the class's
        check.
    gt, ge, lt, le : float, optional
        Bounds: greater than, greater or equal, less than, less or equal.
    choices : tuple of str
        Allowed values of a string setting.
    optional : bool
        ``None`` is allowed and means "off"; a file leaves the key out to switch it off.
    or_bool : bool
        A number setting that also takes ``true``/``false`` (the class maps them).
    in_files : bool
        False for a setting that code sets but files never hold.
    may_omit : bool
        A table read as complete (a gain table) may still leave this key out, and its
        default applies: for a setting added to a format that files already use.
    """
    if kind is None:
        kind = ("bool" if isinstance(default, bool) else "int" if isinstance(default, int)
                else "str" if isinstance(default, str) else "float")  # MISSING, None: float
    if kind not in _KINDS:
        raise TypeError(f"kind = {kind!r}; use one of {', '.join(_KINDS)}")
    spec = Spec(unit, doc, kind, optional or default is None, gt, ge, lt, le, tuple(choices), or_bool,
                in_files, may_omit)
    return field(default=default, metadata={"setting": spec})


def section(cls: type, doc: str = "", *, default: Any = None, complete: bool = False,
            required: bool = False) -> Any:
    """Declare a nested group of settings (a TOML table in files).

    Parameters
    ----------
    cls : dataclass type
        The group's class (itself declared with :func:`setting` / :func:`section`).
    doc : str
        One line for the documentation.
    default : instance of cls, optional
        Default value; ``cls()`` when not given.
    complete : bool
        A file that has this table must give every key of it (no defaults), as gain
        tables must.
    required : bool
        No default: the caller must give it (and a file must hold the table).
    """
    meta = {"section": cls, "doc": doc, "complete": complete or required, "required": required}
    if required:
        return field(metadata=meta)
    if default is None:
        return field(default_factory=cls, metadata=meta)
    return field(default=default, metadata=meta)


def settings_of(cls: Any) -> Iterator[tuple[Field[Any], Spec]]:
    """The fields of ``cls`` (class or instance) declared with :func:`setting`, in order."""
    for f in fields(cls):
        spec = f.metadata.get("setting")
        if spec is not None:
            yield f, spec


def sections_of(cls: Any) -> Iterator[tuple[Field[Any], type]]:
    """The fields of ``cls`` declared with :func:`section`, in order."""
    for f in fields(cls):
        sub = f.metadata.get("section")
        if sub is not None:
            yield f, sub


def _shown(value: Any) -> str:
    """A value as the user wrote it, as near as the parsed TOML tells: ``%g`` where that is the
    number, all its digits where ``%g`` would round it."""
    if isinstance(value, float):
        short = f"{value:g}"
        return short if not math.isfinite(value) or float(short) == value else repr(value)
    if isinstance(value, int) and not isinstance(value, bool) and len(str(value)) > 20:
        text = str(value)
        return f"{text[:6]}...({len(text)} digits)"
    return repr(value)


#: A float's range: numbers beyond it have no float (an integer of 309 digits).
FLOAT_MAX = 1.7976931348623157e308


def _fail(name: str, value: Any, spec: Spec, text: str) -> SettingError:
    number = (isinstance(value, (int, float)) and not isinstance(value, bool) and abs(value) <= FLOAT_MAX
              and math.isfinite(value))
    unit = f" {spec.unit}" if spec.unit and spec.kind == "float" and number else ""
    shown = repr(value) if isinstance(value, float) and spec.kind != "float" else _shown(value)  # 0.0 for an int
    return SettingError(name, f"= {shown}{unit} {text}")


def coerce(name: str, value: Any, spec: Spec) -> Any:
    """The validated value of one setting (ints become floats for a float setting).

    Raises
    ------
    SettingError
        Wrong type, not finite, out of bounds, not one of the choices.
    """
    if value is None:
        if spec.optional:
            return None
        raise _fail(name, value, spec, "must be set")
    if spec.kind == "bool" or (spec.or_bool and isinstance(value, bool)):
        if not isinstance(value, bool):
            raise _fail(name, value, spec, "must be true or false")
        return value
    if spec.kind == "matrix":
        return _matrix(name, value, spec)
    if spec.kind == "str":
        if not isinstance(value, str):
            raise _fail(name, value, spec, f"must be a string: {spec.bounds_text()}")
        if spec.choices and value not in spec.choices:
            raise _fail(name, value, spec, f"is unknown; give {spec.bounds_text()}")
        return value
    if spec.kind == "int":
        if isinstance(value, bool) or not isinstance(value, int):
            hint = " (written without a decimal point)" if isinstance(value, float) else ""
            raise _fail(name, value, spec, f"must be {spec.bounds_text()}{hint}")
        if not _within(value, spec):
            raise _fail(name, value, spec, f"must be {spec.bounds_text()}")
        return int(value)
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        try:  # numpy scalars and the like
            if isinstance(value, bool) or isinstance(value, str):
                raise TypeError
            value = float(value)
        except (TypeError, ValueError):
            hint = f"give a number in {spec.unit}" if spec.unit else "give a number"
            off = "; leave the key out to switch it off" if spec.optional else ""
            raise _fail(name, value, spec, f"is not a number; {hint}{off}") from None
    if isinstance(value, int) and abs(value) > FLOAT_MAX:
        raise _fail(name, value, spec, f"is outside a float's range (+-{FLOAT_MAX:.3g}); give a number "
                    + (f"in {spec.unit}" if spec.unit else "of sensible size"))
    v = float(value)
    if not math.isfinite(v):
        raise _fail(name, value, spec, "is not finite; give a finite number")
    if not _within(v, spec):
        raise _fail(name, value, spec, f"must be {spec.bounds_text()}")
    return v


def _matrix(name: str, value: Any, spec: Spec) -> tuple[tuple[float, ...], ...]:
    """A ``"matrix"`` setting's value: rows of finite numbers, all of one length."""
    rows = value.tolist() if hasattr(value, "tolist") else value
    if not isinstance(rows, (list, tuple)) or not all(isinstance(r, (list, tuple)) for r in rows):
        raise SettingError(name, f"= {_shown(value)} must be an array of arrays of numbers, e.g. [[1.0, 2.0], "
                           "[3.0, 4.0]]")
    out = []
    for i, row in enumerate(rows):
        if len(row) != len(rows[0]):
            raise SettingError(name, f"row {i} has {len(row)} numbers and row 0 {len(rows[0])}; give rows of "
                               "one length")
        for j, x in enumerate(row):
            if (isinstance(x, bool) or not isinstance(x, (int, float)) or (isinstance(x, int) and abs(x) > FLOAT_MAX)
                    or not math.isfinite(float(x))):
                raise SettingError(name, f"[{i}][{j}] = {x!r} is not a finite number; give finite numbers")
        out.append(tuple(float(x) for x in row))
    return tuple(out)


def _within(v: float | int, spec: Spec) -> bool:
    """``v`` within the bounds (an int compared exactly: a huge one never becomes a float)."""
    return ((spec.gt is None or v > spec.gt) and (spec.ge is None or v >= spec.ge)
            and (spec.lt is None or v < spec.lt) and (spec.le is None or v <= spec.le))


def check(obj: Any) -> None:
    """Validate every :func:`setting` of a frozen dataclass instance, in place.

    Call it first in ``__post_init__``. Values are normalised (an ``int`` given for a
    float setting becomes a ``float``) so that equal settings compare equal.

    Raises
    ------
    SettingError
        For the first invalid setting, naming it.
    """
    for f, spec in settings_of(obj):
        value = getattr(obj, f.name)
        new = coerce(f.name, value, spec)
        if new is not value:
            object.__setattr__(obj, f.name, new)
    for f, sub in sections_of(obj):
        value = getattr(obj, f.name)
        if not isinstance(value, sub):
            raise SettingError(f.name, f"= {value!r} is not a {sub.__name__}")


def read(cls: type, data: Mapping[str, Any], *, table: str = "", complete: bool = False,
         scalars_table: str | None = None, what: str = "", other_tables: tuple[str, ...] = ()) -> Any:
    """Build ``cls`` from a parsed TOML mapping, checking keys, types and bounds.

    Parameters
    ----------
    cls : dataclass type
        Declared with :func:`setting` and :func:`section`.
    data : mapping
        ``tomllib`` output for this table.
    table : str
        Dotted name of this table in the file (``""`` at the top), for messages.
    complete : bool
        Every key must be given (no defaults), recursively.
    scalars_table : str, optional
        Read this class's own settings from the sub-table of this name instead of from
        ``data`` itself (a profile keeps the simulation's scalars under ``[simulation]``).
    what : str
        What a key of this table is called in messages (default: the table's name).
    other_tables : tuple of str
        Tables of the file that the caller reads itself (listed in messages as valid).

    Returns
    -------
    instance of cls

    Raises
    ------
    SettingError
        Keyed by the dotted ``table.key``: unknown table or key, missing table or key
        (``complete``), wrong type, out of bounds, or a check of the class.
    """
    prefix = f"{table}." if table else ""
    sections = {f.name: (f, sub) for f, sub in sections_of(cls)}
    own = {f.name: (f, spec) for f, spec in settings_of(cls) if spec.in_files}
    scalar_data: Mapping[str, Any] = data
    allowed_tables = set(sections) | ({scalars_table} if scalars_table else set())
    if scalars_table:
        body = data.get(scalars_table, {})
        if not isinstance(body, dict):
            raise SettingError(prefix + scalars_table, f"= {_shown(body)} must be a table [{prefix}{scalars_table}]")
        scalar_data = body
    for key, value in data.items():
        if key in allowed_tables:
            continue
        if key in own and not scalars_table:
            continue
        tables = [f"[{prefix}{t}]" for t in (*other_tables, *sections, *([scalars_table] if scalars_table else []))]
        if isinstance(value, dict):
            if not tables:
                raise SettingError(f"[{prefix}{key}]", f"is an unknown table; [{table}] holds keys only: "
                                   f"{', '.join(own)}")
            raise SettingError(f"[{prefix}{key}]", f"is an unknown table; valid tables are {', '.join(tables)}")
        if scalars_table or not own:
            raise SettingError(f"{prefix}{key}", f"= {_shown(value)} is not in a table; put it under the "
                               f"table it belongs to: {', '.join(tables)}")
        kind = what or (table.rpartition(".")[2] if table else "top-level")
        raise SettingError(f"{prefix}{key}", f"is not a {kind} key; valid keys are {', '.join(own)}")
    if scalars_table:
        spre = f"{prefix}{scalars_table}."
        for key in scalar_data:
            if key not in own:
                raise SettingError(f"{spre}{key}", f"is not a {scalars_table} key; valid keys are {', '.join(own)}")
    else:
        spre = prefix
    kwargs: dict[str, Any] = {}
    for name, (f, spec) in own.items():
        if name in scalar_data:
            kwargs[name] = coerce(spre + name, scalar_data[name], spec)
        elif complete and not spec.may_omit:
            unit = f" [{spec.unit}]" if spec.unit else ""
            where = spre.rstrip(".")
            raise SettingError(spre + name, f"is missing; add `{name} = ...`{unit} to [{where}]")
    for name, (f, sub) in sections.items():
        sub_complete = complete or bool(f.metadata.get("complete"))
        if name in data:
            body = data[name]
            if not isinstance(body, dict):
                raise SettingError(prefix + name, f"= {_shown(body)} must be a table [{prefix}{name}]")
            kwargs[name] = read(sub, body, table=prefix + name, complete=sub_complete)
        elif complete or f.metadata.get("required"):
            keys = ", ".join(g.name for g, _ in settings_of(sub))
            raise SettingError(prefix + name, f"is missing: add the table [{prefix}{name}] with keys {keys}")
    try:
        return cls(**kwargs)
    except SettingError as exc:
        raise exc.within(spre.rstrip(".") if exc.key in own else table) from None


def toml_value(value: Any) -> str:
    """A Python value as TOML: floats with ``repr`` so that they read back bit for bit."""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, int):
        return str(value)
    if isinstance(value, float):
        return repr(value)
    if isinstance(value, (tuple, list)):
        return "[" + ", ".join(toml_value(x) for x in value) + "]"
    if isinstance(value, str):
        if "\n" in value:
            return '"""\n' + value.replace("\\", "\\\\").replace('"""', '\\"""') + '"""'
        return '"' + value.replace("\\", "\\\\").replace('"', '\\"') + '"'
    raise TypeError(f"cannot write {value!r} to TOML")


def toml_lines(obj: Any, table: str = "", comment: str = "") -> list[str]:
    """TOML lines for ``obj``'s settings (a ``[table]`` header first when ``table`` is given).

    Each line carries its unit as a comment; an optional setting that is off is written
    as a comment (TOML has no null). Sections are not written (the caller lays them out).
    """
    lines = [f"[{table}]" + (f"  # {comment}" if comment else "")] if table else []
    for f, spec in settings_of(obj):
        if not spec.in_files:
            continue
        value = getattr(obj, f.name)
        unit = f"  # [{spec.unit}]" if spec.unit else ""
        if value is None:
            lines.append(f"# {f.name}: off{unit.replace('  #', ' ')}")
        else:
            lines.append(f"{f.name} = {toml_value(value)}{unit}")
    return lines


def markdown_table(cls: type, table: str = "", *, scalars_table: str | None = None) -> list[str]:
    """Documentation rows (markdown) for every file setting of ``cls``, sections included.

    Columns: ``table.key``, type, unit, default, allowed values, meaning.
    """
    rows = ["| setting | type | unit | default | allowed | meaning |", "|---|---|---|---|---|---|"]
    rows += _rows(cls, table, scalars_table)
    return rows


def _rows(cls: type, table: str, scalars_table: str | None = None) -> list[str]:
    prefix = f"{table}." if table else ""
    sprefix = f"{prefix}{scalars_table}." if scalars_table else prefix
    out = []
    for f, spec in settings_of(cls):
        if not spec.in_files:
            continue
        default = f.default
        shown = ("required" if default is MISSING else "off" if default is None
                 else f"{default:.6g}" if isinstance(default, float) else toml_value(default))
        out.append(f"| `{sprefix}{f.name}` | {spec.type_text()} | {spec.unit or '-'} | {shown} | "
                   f"{spec.bounds_text() or '-'} | {spec.doc} |")
    for f, sub in sections_of(cls):
        out += _rows(sub, prefix + f.name)
    return out

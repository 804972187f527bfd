"""Gain files: the three PID loops of paper Fig. 9 in TOML, and Table 1's gains.

A gain file has exactly three tables, one per loop, each with exactly four keys::

    # twddr-gen gains: pitch, velocity, yaw_rate PIDs (paper eq. 68, Fig. 9)
    [pitch]               # alpha [rad] -> u = tau_L + tau_R [N m]
    kp = 250.0            # [N m / rad]
    ki = 2000.0           # [N m / (rad s)]
    kd = 31.7             # [N m s / rad]
    derivative_filter_s = 0.005   # T_f of Kd s / (T_f s + 1) [s]

    [velocity]            # v [m/s] -> alpha_ref [rad]
    ...
    [yaw_rate]            # theta_dot [rad/s] -> phi = tau_R - tau_L [N m]
    ...

Gains are the positive numbers of Table 1; the sign that makes each loop's feedback
negative is fixed in :mod:`twddr_gen.loops` (``PITCH_SIGN`` etc.), never in the file.
``derivative_filter_s`` is the time constant :math:`T_f` of the first-order filter on the
derivative term, :math:`K_D s / (T_f s + 1)` (see :mod:`twddr_gen.pid`); 0 is allowed
here (an unfiltered derivative), though the tuner needs :math:`T_f > 0` to analyse it.

Table 1 of the paper gives no derivative filter. :data:`TABLE1` (shipped as
``twddr_gen/data/gains_table1.toml``) uses :data:`twddr_gen.pid.DEFAULT_DERIVATIVE_FILTER_S`
= 5 ms for all three loops: a corner at 200 rad/s, five samples at the 1 kHz default
sample time, and a finite high-frequency gain :math:`K_D/T_f`.

:func:`load_gains` is what ``python -m twddr_gen.simulate --gains F`` reads and what
``python -m twddr_gen.tune`` writes (:func:`write_gains`).
"""

from __future__ import annotations

import math
import tomllib
from importlib import resources
from pathlib import Path
from typing import Any, Mapping

from ..controllers.cascade import LOOP_NAMES, LoopGains
from ..controllers.pid import PIDGains

__all__ = [
    "LOOP_NAMES",
    "GAIN_KEYS",
    "LOOP_DOCS",
    "GainsError",
    "LoopGains",
    "TABLE1",
    "TABLE1_RESOURCE",
    "gains_from_mapping",
    "load_gains",
    "format_gains",
    "write_gains",
]

#: The four keys of each table, in file order.
GAIN_KEYS: tuple[str, ...] = ("kp", "ki", "kd", "derivative_filter_s")

#: What each loop measures and commands, and the units of kp, ki, kd (file comments).
LOOP_DOCS: dict[str, tuple[str, tuple[str, str, str]]] = {
    "pitch": ("alpha [rad] -> u = tau_L + tau_R [N m]", ("N m/rad", "N m/(rad s)", "N m s/rad")),
    "velocity": ("v [m/s] -> alpha_ref [rad]", ("rad s/m", "rad/m", "rad s^2/m")),
    "yaw_rate": ("theta_dot [rad/s] -> phi = tau_R - tau_L [N m]", ("N m s/rad", "N m/rad", "N m s^2/rad")),
}

#: Package resource holding Table 1's gains (``twddr_gen/data/gains_table1.toml``).
TABLE1_RESOURCE: tuple[str, str] = ("twddr_gen", "data/gains_table1.toml")


class GainsError(ValueError):
    """A gain file is invalid; the one-line message names ``table.key``, the value and the fix."""




def _fmt(value: Any) -> str:
    if isinstance(value, str):
        return repr(value)
    if isinstance(value, float):
        return f"{value:g}"
    return repr(value)


def gains_from_mapping(data: Mapping[str, Any], source: str = "gains") -> LoopGains:
    """Validate a parsed gain file (``{table: {key: value}}``).

    Parameters
    ----------
    data : mapping
        As :func:`tomllib.loads` returns it.
    source : str
        Where it came from (a file name), for messages.

    Returns
    -------
    LoopGains

    Raises
    ------
    GainsError
        One line: unknown or missing table, unknown or missing key, a value that is not a
        number, not finite, or negative.
    """
    for table, body in data.items():
        if table not in LOOP_NAMES:
            if isinstance(body, dict):
                raise GainsError(
                    f"{source}: unknown table [{table}]; valid tables are "
                    f"{', '.join('[' + n + ']' for n in LOOP_NAMES)}"
                )
            raise GainsError(
                f"{source}: top-level key {table} = {_fmt(body)} is not a loop table; put gains "
                f"under [pitch], [velocity] and [yaw_rate]"
            )
        if not isinstance(body, dict):
            raise GainsError(
                f"{source}: {table} = {_fmt(body)} must be a table [{table}] with keys {', '.join(GAIN_KEYS)}"
            )
    loops: dict[str, PIDGains] = {}
    for table in LOOP_NAMES:
        if table not in data:
            raise GainsError(
                f"{source}: table [{table}] is missing; add it with keys {', '.join(GAIN_KEYS)}"
            )
        body = data[table]
        for key in body:
            if key not in GAIN_KEYS:
                raise GainsError(
                    f"{source}: {table}.{key} is not a gain key; valid keys are {', '.join(GAIN_KEYS)}"
                )
        values: dict[str, float] = {}
        for key in GAIN_KEYS:
            if key not in body:
                unit = "s" if key == "derivative_filter_s" else "a number"
                raise GainsError(
                    f"{source}: {table}.{key} is missing; add `{key} = ...` ({unit}) to [{table}]"
                )
            raw = body[key]
            if isinstance(raw, bool) or not isinstance(raw, (int, float)):
                raise GainsError(f"{source}: {table}.{key} = {_fmt(raw)} is not a number; give a number >= 0")
            value = float(raw)
            if not math.isfinite(value):
                raise GainsError(f"{source}: {table}.{key} = {_fmt(raw)} is not finite; give a finite number >= 0")
            if value < 0.0:
                what = ("a time constant" if key == "derivative_filter_s"
                        else "gains are positive, the loop sign is fixed in twddr_gen.loops")
                raise GainsError(f"{source}: {table}.{key} = {_fmt(raw)} is negative ({what}); give {key} >= 0")
            values[key] = value
        loops[table] = PIDGains(**values)
    return LoopGains(**loops)


def load_gains(path: str | Path) -> LoopGains:
    """Load a gain file (format in the module docstring).

    Parameters
    ----------
    path : str or Path

    Returns
    -------
    LoopGains

    Raises
    ------
    GainsError
        The file is missing or unreadable, not TOML, or invalid (one-line message).
    """
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8")
    except OSError as exc:
        raise GainsError(f"{path}: cannot read gain file ({exc.strerror}); check the path") from None
    except UnicodeDecodeError:
        raise GainsError(f"{path}: not a UTF-8 text file; give a TOML gain file") from None
    return _parse(text, str(path))


def _parse(text: str, source: str) -> LoopGains:
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise GainsError(f"{source}: not valid TOML ({exc}); fix the syntax") from None
    return gains_from_mapping(data, source)


def format_gains(gains: Any, comment: str | None = None) -> str:
    """The text of a gain file for ``gains`` (any object with pitch/velocity/yaw_rate).

    Floats are written with ``repr`` so that :func:`load_gains` reads back the same
    numbers bit for bit.

    Parameters
    ----------
    gains : LoopGains or similar
    comment : str, optional
        Written as ``#`` lines at the top (may span several lines).
    """
    lines = ["# twddr-gen gains: pitch, velocity and yaw-rate PIDs (paper eq. 68, Fig. 9)"]
    if comment:
        lines += [("# " + c).rstrip() for c in str(comment).splitlines()]
    lines.append("# Gains are positive; each loop's sign is fixed in twddr_gen.loops.")
    lines.append("# derivative_filter_s is T_f of the derivative term Kd s / (T_f s + 1) [s].")
    for name in LOOP_NAMES:
        g = getattr(gains, name)
        if not isinstance(g, PIDGains):
            raise TypeError(f"gains.{name} = {g!r} is not a PIDGains")
        doc, (kp_unit, ki_unit, kd_unit) = LOOP_DOCS[name]
        lines += [
            "",
            f"[{name}]  # {doc}",
            f"kp = {float(g.kp)!r}  # [{kp_unit}]",
            f"ki = {float(g.ki)!r}  # [{ki_unit}]",
            f"kd = {float(g.kd)!r}  # [{kd_unit}]",
            f"derivative_filter_s = {float(g.derivative_filter_s)!r}  # [s]",
        ]
    return "\n".join(lines) + "\n"


def write_gains(path: str | Path, gains: Any, comment: str | None = None) -> Path:
    """Write a gain file that :func:`load_gains` reads back exactly.

    Parameters
    ----------
    path : str or Path
    gains : LoopGains or similar
    comment : str, optional
        Header comment (e.g. how the gains were obtained).

    Returns
    -------
    Path
        ``path``.
    """
    path = Path(path)
    text = format_gains(gains, comment)
    _parse(text, str(path))  # never write a file that would not load
    path.write_text(text, encoding="utf-8")
    return path


def _load_table1() -> LoopGains:
    package, name = TABLE1_RESOURCE
    resource = resources.files(package).joinpath(*name.split("/"))
    return _parse(resource.read_text(encoding="utf-8"), f"{package}/{name}")


#: Table 1's gains, read from the packaged ``data/gains_table1.toml`` (derivative filter
#: 5 ms on every loop: the paper gives none, see the module docstring).
TABLE1: LoopGains = _load_table1()

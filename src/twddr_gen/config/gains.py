"""Gain files: the three PID loops of paper Fig. 9 in TOML, and Table 1's gains.

A gain file has exactly three tables, one per loop, each with the four keys of
:class:`twddr_gen.controllers.pid.PIDGains` (the declaration, read through
:mod:`twddr_gen.core.schema`), and optionally ``setpoint_weight`` (the weight :math:`b` of the
set point in the proportional term; 1, eq. 68, when left out)::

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
negative is fixed in :mod:`twddr_gen.controllers.cascade` (``PITCH_SIGN`` etc.), never in the file.
``derivative_filter_s`` is the time constant :math:`T_f` of the first-order filter on the
derivative term, :math:`K_D s / (T_f s + 1)` (see :mod:`twddr_gen.controllers.pid`); 0 is allowed
here (an unfiltered derivative), though the tuner needs :math:`T_f > 0` to analyse it.

Table 1 of the paper gives no derivative filter. :data:`TABLE1` (shipped as
``twddr_gen/data/gains_table1.toml``) uses :data:`twddr_gen.controllers.pid.DEFAULT_DERIVATIVE_FILTER_S`
= 5 ms for all three loops: a corner at 200 rad/s, five samples at the 1 kHz default
sample time, and a finite high-frequency gain :math:`K_D/T_f`.

:func:`load_gains` is what ``python -m twddr_gen.simulate --gains F`` reads and what
``python -m twddr_gen.tune`` writes (:func:`write_gains`).

The LQR has a table of its own, ``[lqr]`` (:class:`twddr_gen.controllers.lqr.LQRGains`:
``inputs``, ``sample_time_s``, the set-point weights, ``K`` row by row, and ``[lqr.limits]``, the
Bryson limits it was designed from), which ``python -m twddr_gen.tune --method lqr`` writes
(:func:`write_lqr_gains`) and :func:`load_gain_file` reads beside or instead of the PID tables.
"""

from __future__ import annotations

import tomllib
from importlib import resources
from pathlib import Path
from typing import Any, Mapping

from ..core.errors import TwddrError
from ..controllers.cascade import LOOP_NAMES, LoopGains
from ..controllers.lqr import LQR_INPUTS, LQR_STATES, LQRGains
from ..controllers.pid import PIDGains
from ..core.schema import SettingError, read, toml_lines, toml_value

__all__ = [
    "LOOP_UNITS",
    "GainsError",
    "TABLE1",
    "TABLE1_RESOURCE",
    "gains_from_mapping",
    "gains_toml_lines",
    "lqr_toml_lines",
    "load_gains",
    "load_gain_file",
    "lqr_from_mapping",
    "format_lqr_gains",
    "write_lqr_gains",
    "format_gains",
    "write_gains",
]

#: Units of kp, ki and kd in each loop (the measurement and command differ per loop);
#: written as comments in gain files.
LOOP_UNITS: dict[str, tuple[str, str, str]] = {
    "pitch": ("N m/rad", "N m/(rad s)", "N m s/rad"),
    "velocity": ("rad s/m", "rad/m", "rad s^2/m"),
    "yaw_rate": ("N m s/rad", "N m/rad", "N m s^2/rad"),
}

#: The table of a gain file (and of a profile) that holds the LQR (:class:`~twddr_gen.controllers.lqr.LQRGains`).
LQR_TABLE = "lqr"

#: Package resource holding Table 1's gains (``twddr_gen/data/gains_table1.toml``).
TABLE1_RESOURCE: tuple[str, str] = ("twddr_gen", "data/gains_table1.toml")


class GainsError(TwddrError, ValueError):
    """A gain file is invalid; the one-line message names ``table.key``, the value and the fix."""


def gains_from_mapping(data: Mapping[str, Any], source: str = "gains") -> LoopGains:
    """Validate a parsed gain file (``{table: {key: value}}``) into :class:`LoopGains`.

    Raises
    ------
    GainsError
        One line: ``source: table.key ...`` for an unknown or missing table or key, a
        value that is not a number, not finite, or negative.
    """
    data = {k: v for k, v in data.items() if k != LQR_TABLE}  # an [lqr] table is read by lqr_from_mapping
    if not data:
        raise GainsError(f"{source}: holds an [lqr] table only, no PID gains; give a file with [pitch], "
                         "[velocity] and [yaw_rate] (or run the LQR: --controller lqr)")
    try:
        gains: LoopGains = read(LoopGains, data, complete=True, what="gain")
    except SettingError as exc:
        raise GainsError(f"{source}: {exc}") from None
    return gains


def lqr_from_mapping(data: Mapping[str, Any], source: str = "gains") -> LQRGains | None:
    """The ``[lqr]`` table of a parsed gain file as :class:`LQRGains`, or None when it has none.

    Raises
    ------
    GainsError
        One line naming ``lqr.key``: an unknown key, a value out of range, a ``K`` of the wrong shape.
    """
    body = data.get(LQR_TABLE)
    if body is None:
        return None
    if not isinstance(body, dict):
        raise GainsError(f"{source}: lqr = {body!r} must be a table [lqr]")
    try:
        lqr: LQRGains = read(LQRGains, body, table=LQR_TABLE)
    except SettingError as exc:
        raise GainsError(f"{source}: {exc}") from None
    return lqr


def load_gain_file(path: str | Path) -> tuple[LoopGains | None, LQRGains | None]:
    """A gain file's PID gains (None when it has no PID tables) and its ``[lqr]`` (None when absent).

    What ``python -m twddr_gen.simulate --gains F`` reads: a file of ``python -m twddr_gen.tune``
    (the three PID tables) or of ``python -m twddr_gen.tune --method lqr`` (``[lqr]``), or both.

    Raises
    ------
    GainsError
        Unreadable, not TOML, an invalid table, or neither kind of gains (one line).
    """
    path = Path(path)
    data = _read_toml(path)
    lqr = lqr_from_mapping(data, str(path))
    pid = gains_from_mapping(data, str(path)) if set(data) - {LQR_TABLE} or lqr is None else None
    return pid, lqr


def _read_text(path: Path) -> str:
    """The gain file's text, or a one-line GainsError."""
    try:
        return path.read_text(encoding="utf-8")
    except OSError as exc:
        raise GainsError(f"{path}: cannot read gain file ({exc.strerror}); check the path") from None
    except UnicodeDecodeError:
        raise GainsError(f"{path}: not UTF-8 text; give a TOML gain file") from None


def _read_toml(path: Path) -> dict[str, Any]:
    text = _read_text(path)
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise GainsError(f"{path}: not valid TOML ({exc}); fix the syntax") from None


def load_gains(path: str | Path) -> LoopGains:
    """Load a gain file (format in the module docstring).

    Raises
    ------
    GainsError
        The file is missing or unreadable, not TOML, or invalid (one-line message).
    """
    path = Path(path)
    return _parse(_read_text(path), str(path))


def _parse(text: str, source: str) -> LoopGains:
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise GainsError(f"{source}: not valid TOML ({exc}); fix the syntax") from None
    return gains_from_mapping(data, source)


def gains_toml_lines(gains: LoopGains, prefix: str = "") -> list[str]:
    """The three loop tables as TOML lines (``[prefix.pitch]`` ... when ``prefix`` is given).

    The one writer of gains, used by gain files and profiles. Floats are written with
    ``repr`` so that they read back bit for bit.
    """
    lines: list[str] = []
    for name in LOOP_NAMES:
        g = getattr(gains, name)
        if not isinstance(g, PIDGains):
            raise TypeError(f"gains.{name} = {g!r} is not a PIDGains")
        doc = LoopGains.__dataclass_fields__[name].metadata["doc"]
        units = LOOP_UNITS[name] + ("s",)
        lines += ["", f"[{prefix}{name}]  # {doc}"]
        lines += [f"{key} = {toml_value(float(getattr(g, key)))}  # [{unit}]"
                  for key, unit in zip(("kp", "ki", "kd", "derivative_filter_s"), units)]
        if g.setpoint_weight != 1.0:  # eq. (68) when left out; files from before it stay as they were
            lines.append(f"setpoint_weight = {toml_value(float(g.setpoint_weight))}  # [b of K_P (b r - y)]")
    return lines


def lqr_toml_lines(lqr: LQRGains, prefix: str = "") -> list[str]:
    """The ``[lqr]`` table (and ``[lqr.limits]``) as TOML lines, ``K`` one row per line with its labels."""
    lines = ["", f"[{prefix}{LQR_TABLE}]  # u = N_u W r - K x: rows {', '.join(LQR_INPUTS[lqr.inputs])}; "
             f"columns {', '.join(LQR_STATES)}"]
    lines += [line for line in toml_lines(lqr) if not line.startswith("K =")]
    if lqr.K:
        lines.append("K = [")
        lines += [f"    {toml_value(row)},  # {name}" for row, name in zip(lqr.K, LQR_INPUTS[lqr.inputs])]
        lines.append("]")
    lines += [""] + toml_lines(lqr.limits, f"{prefix}{LQR_TABLE}.limits", "Bryson limits of the design")
    return lines


def format_lqr_gains(lqr: LQRGains, comment: str | None = None) -> str:
    """The text of a gain file holding ``[lqr]``, with ``comment`` as ``#`` lines at the top."""
    lines = ["# twddr-gen gains: an LQR with integral action (twddr_gen.controllers.lqr)"]
    if comment:
        lines += [("# " + c).rstrip() for c in str(comment).splitlines()]
    return "\n".join(lines + lqr_toml_lines(lqr)) + "\n"


def write_lqr_gains(path: str | Path, lqr: LQRGains, comment: str | None = None) -> Path:
    """Write an ``[lqr]`` gain file that :func:`load_gain_file` reads back equal; returns ``path``."""
    path = Path(path)
    text = format_lqr_gains(lqr, comment)
    back = lqr_from_mapping(tomllib.loads(text), str(path))
    if back != lqr:
        raise GainsError(f"{path}: the LQR gains do not round-trip; this is a bug in twddr_gen.config.gains")
    path.write_text(text, encoding="utf-8")
    return path


def format_gains(gains: LoopGains, comment: str | None = None) -> str:
    """The text of a gain file for ``gains``, with ``comment`` as ``#`` lines at the top."""
    lines = ["# twddr-gen gains: pitch, velocity and yaw-rate PIDs (paper eq. 68, Fig. 9)"]
    if comment:
        lines += [("# " + c).rstrip() for c in str(comment).splitlines()]
    lines.append("# Gains are positive; each loop's sign is fixed in twddr_gen.controllers.cascade.")
    lines.append("# derivative_filter_s is T_f of the derivative term Kd s / (T_f s + 1) [s].")
    return "\n".join(lines + gains_toml_lines(gains)) + "\n"


def write_gains(path: str | Path, gains: LoopGains, comment: str | None = None) -> Path:
    """Write a gain file that :func:`load_gains` reads back exactly; returns ``path``."""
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

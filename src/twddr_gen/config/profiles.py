r"""Profiles: one TOML file with everything a closed-loop run depends on besides the robot.

A profile maps one-to-one onto :class:`twddr_gen.simulate.settings.SimSettings` (plus a
name, a description and optional design targets for the tuner). Two ship with the
package (``twddr_gen/data/profiles/``):

``paper`` (the default)
    Table 1 exactly: the paper's gains, its planner (rho_x = 0.5 m, v_far = 12 m/s,
    rho_theta = pi/50, k_a = 50/3), no limit of any kind; the disturbances of 7.1/7.2.
``recommended``
    A motor torque limit, gains designed for it by ``python -m twddr_gen.tune --profile
    recommended``, and planner limits from the robot's physics; its ``description``
    says why each number is what it is.

File layout (every table optional except where noted; a missing table or key takes the
``paper`` value, i.e. the :class:`SimSettings` default; an unknown table or key is an
error)::

    [profile]        name (str), description (str)
    [gains.pitch]    kp, ki, kd, derivative_filter_s    (twddr_gen.gains format)
    [gains.velocity] ...
    [gains.yaw_rate] ...
    [planner]        rho_x, v_near, v_far, speed_field, rho_theta, k_a_theta, k_b_theta,
                     a_brake_max, heading_slowdown, a_lat_max, lateral_speed_floor
    [actuator]       torque_limit_Nm, anti_windup, alpha_ref_max_rad,
                     velocity_anti_windup, v_ref_rate_max_m_s2
    [disturbances]   period_s, width_fraction, first_pulse_s, force_max_N, torque_max_Nm
    [moving_target]  radius_m, angular_speed_rad_s
    [run_lengths]    force_s, torque_s, stationary_s, moving_s, moving_disturbed_s
    [simulation]     sample_time_s, max_step_s, mu, seed
    [tune]           pm_deg, gm_db, ms, crossover_ratio, pitch_settling_s,
                     max_crossover_rad_s, derivative_filter_s  (twddr_gen.tune.Targets)

Optional limits (``a_brake_max``, ``heading_slowdown``, ``a_lat_max``,
``torque_limit_Nm``, ``alpha_ref_max_rad``, ``v_ref_rate_max_m_s2``) are off when the
key is absent (TOML has no null). If ``[gains]`` is present it must hold all three loops.

Errors: :class:`ProfileError`, one line naming the file, the ``table.key`` and the fix;
the CLIs print it and exit with code 2. :func:`write_profile` writes floats with
``repr`` so that :func:`load_profile` reads back an equal :class:`Profile`.
"""

from __future__ import annotations

import math
import tomllib
from dataclasses import dataclass, field, fields
from importlib import resources
from pathlib import Path
from typing import Any, Mapping

from ..controllers.cascade import LOOP_NAMES
from ..controllers.planner import PlannerSettings
from .gains import LOOP_DOCS, GainsError, gains_from_mapping
from .targets import Targets
from .settings import (ActuatorLimits, DisturbanceSettings, MovingTargetSettings, RunLengths,
                                SettingsError, SimSettings)

__all__ = [
    "BUILTIN_PROFILES",
    "DEFAULT_PROFILE",
    "TUNE_KEYS",
    "Profile",
    "ProfileError",
    "profile_from_mapping",
    "load_profile",
    "format_profile",
    "write_profile",
]

#: Profiles shipped in ``twddr_gen/data/profiles/``.
BUILTIN_PROFILES: tuple[str, ...] = ("paper", "recommended")
#: The profile used when none is given.
DEFAULT_PROFILE = "paper"

#: Keys of the optional ``[tune]`` table (fields of :class:`twddr_gen.tune.Targets`).
TUNE_KEYS: tuple[str, ...] = ("pm_deg", "gm_db", "ms", "crossover_ratio", "pitch_settling_s",
                              "max_crossover_rad_s", "derivative_filter_s")

# table -> (dataclass, {key: (kind, unit)}); kind: "num", "opt" (number, absent = off),
# "str", "bool", "numbool" (number or true/false), "int".
_TABLES: dict[str, tuple[type, dict[str, tuple[str, str]]]] = {
    "planner": (PlannerSettings, {
        "rho_x": ("num", "m"), "v_near": ("num", "m/s"), "v_far": ("num", "m/s"),
        "speed_field": ("str", "truncated_cone or soft_landing"), "rho_theta": ("num", "rad"),
        "k_a_theta": ("num", "1/s"), "k_b_theta": ("num", "rad/s"), "a_brake_max": ("opt", "m/s^2"),
        "heading_slowdown": ("numbool", "rad, or true for pi/2"), "a_lat_max": ("opt", "m/s^2"),
        "lateral_speed_floor": ("num", "m/s")}),
    "actuator": (ActuatorLimits, {
        "torque_limit_Nm": ("opt", "N m per wheel"),
        "anti_windup": ("str", "back-calculation, clamping or none"),
        "alpha_ref_max_rad": ("opt", "rad"), "velocity_anti_windup": ("bool", "true or false"),
        "v_ref_rate_max_m_s2": ("opt", "m/s^2")}),
    "disturbances": (DisturbanceSettings, {
        "period_s": ("num", "s"), "width_fraction": ("num", "fraction of the period"),
        "first_pulse_s": ("num", "s"), "force_max_N": ("num", "N"), "torque_max_Nm": ("num", "N m")}),
    "moving_target": (MovingTargetSettings, {"radius_m": ("num", "m"), "angular_speed_rad_s": ("num", "rad/s")}),
    "run_lengths": (RunLengths, {k: ("num", "s") for k in
                                 ("force_s", "torque_s", "stationary_s", "moving_s", "moving_disturbed_s")}),
}
_SIM_KEYS: dict[str, tuple[str, str]] = {"sample_time_s": ("num", "s"), "max_step_s": ("num", "s"),
                                        "mu": ("num", "friction coefficient"), "seed": ("int", "integer >= 0")}
_TABLE_ORDER = ("profile", "gains", "planner", "actuator", "disturbances", "moving_target", "run_lengths",
                "simulation", "tune")


class ProfileError(ValueError):
    """A profile is invalid; the one-line message names the file, ``table.key`` and the fix."""


@dataclass(frozen=True)
class Profile:
    """A named :class:`SimSettings`, with optional tuner targets.

    Attributes
    ----------
    name : str
        ``"paper"``, ``"recommended"`` or the user's name.
    settings : SimSettings
        Everything :func:`twddr_gen.simulate.run_experiments` needs besides the robot.
    description : str
        Why the numbers are what they are (plain text, may span lines).
    tune : dict
        Design targets for ``python -m twddr_gen.tune --profile`` (keys :data:`TUNE_KEYS`).
    source : str
        Where it was read from (not compared, not written).
    """

    name: str
    settings: SimSettings = field(default_factory=SimSettings)
    description: str = ""
    tune: dict[str, float] = field(default_factory=dict)
    source: str = field(default="", compare=False)

    def replace_settings(self, **changes: Any) -> "Profile":
        """A copy whose settings have some fields changed (``gains=...``, ``seed=...``)."""
        return Profile(self.name, self.settings.replace(**changes), self.description, dict(self.tune),
                       self.source)


def _fail(src: str, where: str, text: str) -> ProfileError:
    return ProfileError(f"{src}: {where} {text}")


def _value(src: str, table: str, key: str, raw: Any, kind: str, unit: str) -> Any:
    where = f"{table}.{key} = {raw!r}"
    is_num = isinstance(raw, (int, float)) and not isinstance(raw, bool)
    if kind in ("num", "opt"):
        if not is_num:
            return _raise(src, where, f"is not a number; give a number in {unit}"
                          + (" (leave the key out to switch the limit off)" if kind == "opt" else ""))
        if not math.isfinite(float(raw)):
            return _raise(src, where, f"is not finite; give a finite number in {unit}")
        return float(raw)
    if kind == "int":
        if isinstance(raw, bool) or not isinstance(raw, int) or raw < 0:
            return _raise(src, where, f"must be an {unit}")
        return int(raw)
    if kind == "str":
        if not isinstance(raw, str):
            return _raise(src, where, f"must be a string: {unit}")
        return raw
    if kind == "bool":
        if not isinstance(raw, bool):
            return _raise(src, where, f"must be {unit}")
        return raw
    if kind == "numbool":
        if isinstance(raw, bool):
            return raw
        if not is_num:
            return _raise(src, where, f"must be a number ({unit}) or false")
        return float(raw)
    raise AssertionError(kind)


def _raise(src: str, where: str, text: str) -> Any:
    raise _fail(src, where, text)


def _check_keys(src: str, table: str, body: Any, keys: Mapping[str, Any] | tuple[str, ...]) -> None:
    if not isinstance(body, dict):
        raise ProfileError(f"{src}: {table} = {body!r} must be a table [{table}]")
    for key in body:
        if key not in keys:
            raise ProfileError(f"{src}: {table}.{key} is not a {table} key; valid keys are {', '.join(keys)}")


def profile_from_mapping(data: Mapping[str, Any], source: str = "profile", name: str | None = None) -> Profile:
    """Validate a parsed profile (``tomllib.loads`` output) into a :class:`Profile`.

    Parameters
    ----------
    data : mapping
    source : str
        File name for messages.
    name : str, optional
        Name to use when ``[profile] name`` is absent (default: ``source``'s stem).

    Raises
    ------
    ProfileError
        One line naming ``table.key`` and the fix.
    """
    src = source
    for table, body in data.items():
        if table not in _TABLE_ORDER:
            if isinstance(body, dict):
                raise ProfileError(f"{src}: unknown table [{table}]; valid tables are "
                                   f"{', '.join('[' + t + ']' for t in _TABLE_ORDER)}")
            raise ProfileError(f"{src}: top-level key {table} = {body!r} is not in a table; put it under "
                               "the table it belongs to (e.g. [planner], [actuator], [simulation])")
    meta = data.get("profile", {})
    _check_keys(src, "profile", meta, ("name", "description"))
    pname = meta.get("name", name if name is not None else Path(source).stem)
    desc = meta.get("description", "")
    if not isinstance(pname, str) or not pname.strip():
        raise ProfileError(f"{src}: profile.name = {pname!r} must be a non-empty string")
    if not isinstance(desc, str):
        raise ProfileError(f"{src}: profile.description = {desc!r} must be a string")

    kwargs: dict[str, Any] = {}
    if "gains" in data:
        g = data["gains"]
        if not isinstance(g, dict):
            raise ProfileError(f"{src}: gains = {g!r} must be tables [gains.pitch], [gains.velocity], "
                               "[gains.yaw_rate]")
        try:
            kwargs["gains"] = gains_from_mapping(g, src)
        except GainsError as exc:
            msg = str(exc)
            for loop in LOOP_NAMES:
                msg = msg.replace(f"[{loop}]", f"[gains.{loop}]").replace(f": {loop}.", f": gains.{loop}.")
            msg = msg.replace("unknown table [", "unknown table [gains.")
            raise ProfileError(msg) from None
    for table, (cls, keys) in _TABLES.items():
        if table not in data:
            continue
        body = data[table]
        _check_keys(src, table, body, keys)
        values = {k: _value(src, table, k, v, *keys[k]) for k, v in body.items()}
        try:
            kwargs[table] = cls(**values)
        except (SettingsError, ValueError) as exc:
            raise ProfileError(f"{src}: [{table}] {exc}") from None
    sim = data.get("simulation", {})
    _check_keys(src, "simulation", sim, _SIM_KEYS)
    kwargs.update({k: _value(src, "simulation", k, v, *_SIM_KEYS[k]) for k, v in sim.items()})
    try:
        settings = SimSettings(**kwargs)
    except (SettingsError, ValueError) as exc:
        raise ProfileError(f"{src}: [simulation] {exc}") from None
    tune = data.get("tune", {})
    _check_keys(src, "tune", tune, TUNE_KEYS)
    tvals = {k: _value(src, "tune", k, v, "num", "(see twddr_gen.tune.Targets)") for k, v in tune.items()}
    if tvals:
        try:
            Targets(**tvals, sample_time_s=settings.sample_time_s)
        except ValueError as exc:
            raise ProfileError(f"{src}: [tune] {exc}") from None
    return Profile(pname, settings, desc, tvals, source)


def _resolve(name_or_path: str | Path) -> tuple[str, str, str | None]:
    """(text, source, builtin name or None)."""
    s = str(name_or_path)
    if s in BUILTIN_PROFILES:
        res = resources.files("twddr_gen").joinpath("data", "profiles", f"{s}.toml")
        return res.read_text(encoding="utf-8"), f"profile {s}", s
    path = Path(s)
    try:
        return path.read_text(encoding="utf-8"), str(path), None
    except FileNotFoundError:
        raise ProfileError(f"{path}: no such profile file; give {' or '.join(BUILTIN_PROFILES)} or a TOML "
                           "file path") from None
    except OSError as exc:
        raise ProfileError(f"{path}: cannot read profile ({exc.strerror}); check the path") from None
    except UnicodeDecodeError:
        raise ProfileError(f"{path}: not a UTF-8 text file; give a TOML profile") from None


def load_profile(name_or_path: str | Path = DEFAULT_PROFILE) -> Profile:
    """Load a built-in profile by name (:data:`BUILTIN_PROFILES`) or a profile file.

    Raises
    ------
    ProfileError
        Missing or unreadable file, invalid TOML, or an invalid value (one line).
    """
    text, source, builtin = _resolve(name_or_path)
    return _parse(text, source, builtin)


def _parse(text: str, source: str, name: str | None = None) -> Profile:
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ProfileError(f"{source}: not valid TOML ({exc}); fix the syntax") from None
    return profile_from_mapping(data, source, name)


# ------------------------------------------------------------------------- writing
def _toml(v: Any) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        return repr(v)
    if isinstance(v, str):
        if "\n" in v:
            return '"""\n' + v.replace("\\", "\\\\").replace('"""', '\\"""') + '"""'
        return '"' + v.replace("\\", "\\\\").replace('"', '\\"') + '"'
    raise TypeError(f"cannot write {v!r} to a profile")


def format_profile(profile: Profile, comment: str | None = None) -> str:
    """The TOML text of ``profile`` (every key written, optional limits only when on)."""
    s = profile.settings
    lines = [f"# twddr-gen profile {profile.name!r}: everything a closed-loop run depends on besides the robot",
             "# (twddr_gen.profiles). Optional limits are off where their key is absent."]
    if comment:
        lines += [("# " + c).rstrip() for c in comment.splitlines()]
    lines += ["", "[profile]", f"name = {_toml(profile.name)}"]
    if profile.description:
        lines.append(f"description = {_toml(profile.description)}")
    for loop in LOOP_NAMES:
        g = getattr(s.gains, loop)
        doc, (ukp, uki, ukd) = LOOP_DOCS[loop]
        lines += ["", f"[gains.{loop}]  # {doc}",
                  f"kp = {float(g.kp)!r}  # [{ukp}]", f"ki = {float(g.ki)!r}  # [{uki}]",
                  f"kd = {float(g.kd)!r}  # [{ukd}]",
                  f"derivative_filter_s = {float(g.derivative_filter_s)!r}  # [s]"]
    for table, (_cls, keys) in _TABLES.items():
        obj = getattr(s, table)
        lines += ["", f"[{table}]"]
        for key, (kind, unit) in keys.items():
            v = getattr(obj, key)
            if v is None:
                lines.append(f"# {key}: off  [{unit}]")
                continue
            if kind in ("num", "opt") or (kind == "numbool" and not isinstance(v, bool)):
                v = float(v)
            lines.append(f"{key} = {_toml(v)}  # [{unit}]")
    lines += ["", "[simulation]"]
    for key, (_kind, unit) in _SIM_KEYS.items():
        v = getattr(s, key)
        lines.append(f"{key} = {_toml(int(v) if key == 'seed' else float(v))}  # [{unit}]")
    if profile.tune:
        lines += ["", "[tune]  # design targets of python -m twddr_gen.tune --profile"]
        for key in TUNE_KEYS:
            if key in profile.tune:
                lines.append(f"{key} = {float(profile.tune[key])!r}")
    return "\n".join(lines) + "\n"


def write_profile(path: str | Path, profile: Profile, comment: str | None = None) -> Path:
    """Write ``profile`` so that :func:`load_profile` reads back an equal one; returns ``path``."""
    path = Path(path)
    text = format_profile(profile, comment)
    back = _parse(text, str(path), profile.name)
    if back != profile:  # never write a file that would not load back the same
        raise ProfileError(f"{path}: profile does not round-trip; this is a bug in twddr_gen.profiles")
    path.write_text(text, encoding="utf-8")
    return path


assert {f.name for f in fields(SimSettings)} == set(_TABLES) | set(_SIM_KEYS) | {"gains"}

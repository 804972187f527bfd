r"""Profiles: one TOML file with everything a closed-loop run depends on besides the robot.

A profile is a :class:`twddr_gen.config.settings.SimSettings` with a name, a description
and optional design targets for the tuner. Two ship with the package
(``twddr_gen/data/profiles/``):

``paper`` (the default)
    Table 1 exactly: the paper's gains, its planner (rho_x = 0.5 m, v_far = 12 m/s,
    rho_theta = pi/50, k_a = 50/3), no limit of any kind; the disturbances of 7.1/7.2.
``recommended``
    A motor torque limit, gains designed for it by ``python -m twddr_gen.tune --profile
    recommended``, and planner limits from the robot's physics; its ``description``
    says why each number is what it is.

File layout: ``[profile]`` (``name``, ``description``), the sections of
:class:`~twddr_gen.config.settings.SimSettings` as tables of their names (``[gains.pitch]``,
``[planner]``, ``[actuator]``, ...), its scalar settings under ``[simulation]``, and the
tuner's targets under ``[tune]``, the robot's uncertainty for a robustness study under
``[uncertainty]`` (:mod:`twddr_gen.config.uncertainty`), the LQR under ``[lqr]`` and its Bryson
limits under ``[lqr.limits]`` (:class:`twddr_gen.controllers.lqr.LQRGains`; written only where
given), and which controller runs under ``[simulation] controller`` (``"pid"``, the default, or
``"lqr"``). Every key, its type, unit, default and bounds are in
docs/CONFIGURATION.md, generated from the declarations (``python -m twddr_gen.config``).
A missing table or key takes the ``paper`` value; an unknown one is an error. Optional
limits are off when their key is absent (TOML has no null). If ``[gains]`` is present it
must hold all three loops, each with its four keys.

Errors: :class:`ProfileError`, one line naming the file, the ``table.key`` and the fix;
the CLIs print it and exit with code 2. :func:`write_profile` writes floats with
``repr`` so that :func:`load_profile` reads back an equal :class:`Profile`.
"""

from __future__ import annotations

import tomllib
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path
from typing import Any, Mapping

from ..core.errors import TwddrError
from ..core.schema import (NAME_CHARS, SettingError, check, is_safe_name, read, safe_name, setting, settings_of,
                           toml_lines, toml_value)
from ..controllers.lqr import LQRGains
from ..params import DEFAULT, Motor, Params, load_robot
from .gains import gains_toml_lines, lqr_toml_lines
from .sensors import EstimatorSettings, SensorSettings
from .settings import SCALARS_TABLE, SimSettings
from .targets import Targets
from .uncertainty import Uncertainty, UncertaintyError, uncertainty_from_mapping

__all__ = [
    "BUILTIN_PROFILES",
    "DEFAULT_PROFILE",
    "TUNE_KEYS",
    "Profile",
    "ProfileMeta",
    "ProfileError",
    "Robot",
    "robot_for",
    "ROBOTS",
    "profile_robot",
    "profile_from_mapping",
    "load_profile",
    "format_profile",
    "write_profile",
]

#: Profiles shipped in ``twddr_gen/data/profiles/``.
BUILTIN_PROFILES: tuple[str, ...] = ("paper", "recommended", "realistic")
#: Robot files shipped in ``twddr_gen/data/robots/``, which ``[profile] robot`` may name by stem.
ROBOTS: tuple[str, ...] = ("motor_example",)
#: The profile used when none is given.
DEFAULT_PROFILE = "paper"

#: Keys of the optional ``[tune]`` table: the file settings of :class:`Targets`.
TUNE_KEYS: tuple[str, ...] = tuple(f.name for f, spec in settings_of(Targets) if spec.in_files)

#: Tables of a profile besides those of :class:`SimSettings`.
META_TABLE, TUNE_TABLE, UNCERTAINTY_TABLE = "profile", "tune", "uncertainty"


class ProfileError(TwddrError, ValueError):
    """A profile is invalid; the one-line message names the file, ``table.key`` and the fix."""


@dataclass(frozen=True)
class ProfileMeta:
    """The ``[profile]`` table: what the profile is and which robot it is for."""

    name: str = setting("", "", "the profile's name (default: the file name's stem)", kind="str")
    description: str = setting("", "", "why each number is what it is (plain text)", kind="str")
    robot: str | None = setting(
        None, "", "the robot the profile is made for: a robot file shipped in twddr_gen/data/robots/ by its "
        f"name ({', '.join(ROBOTS)}) or a TOML path (relative to the profile's folder); the commands use it "
        "when no --params is given (--params overrides it); off: Table 1's robot", kind="str")

    def __post_init__(self) -> None:
        check(self)


@dataclass(frozen=True)
class Profile:
    """A named :class:`SimSettings`, with optional tuner targets.

    Attributes
    ----------
    name : str
        ``"paper"``, ``"recommended"`` or the user's name.
    settings : SimSettings
        Everything a closed-loop run needs besides the robot.
    description : str
        Why the numbers are what they are (plain text, may span lines).
    tune : dict
        Design targets for ``python -m twddr_gen.tune --profile`` (keys :data:`TUNE_KEYS`),
        only those the file gives (the rest take :class:`Targets`' defaults).
    source : str
        Where it was read from (not compared, not written).
    uncertainty : Uncertainty or None
        The robot's distributions for a robustness study (``[uncertainty]``,
        :mod:`twddr_gen.config.uncertainty`); None: the study's defaults.
    robot : str or None
        ``[profile] robot``: a shipped robot's name (:data:`ROBOTS`) or a robot file path;
        :func:`profile_robot` resolves it. None: Table 1's (torque-driven) robot.
    """

    name: str
    settings: SimSettings = field(default_factory=SimSettings)
    description: str = ""
    tune: dict[str, float | int | bool] = field(default_factory=dict)
    source: str = field(default="", compare=False)
    uncertainty: Uncertainty | None = None
    robot: str | None = None

    def targets(self, **overrides: Any) -> Targets:
        """The tuner's targets of this profile: its ``[tune]`` table at its own sample time and
        computation delay, with ``overrides`` (any :class:`Targets` field) on top.

        Raises
        ------
        ValueError
            An override out of range (one line).
        """
        values: dict[str, Any] = {**self.tune, "sample_time_s": self.settings.sample_time_s,
                                  "delay_samples": self.settings.delay_samples}
        values.update(overrides)
        return Targets(**values)

    def replace_settings(self, **changes: Any) -> "Profile":
        """A copy whose settings have some fields changed (``gains=...``, ``seed=...``)."""
        return Profile(self.name, self.settings.replace(**changes), self.description, dict(self.tune),
                       self.source, self.uncertainty, self.robot)


def _robot_path(robot: str, source: str) -> Path | None:
    """The file ``robot`` names (a shipped robot, or a path beside the profile), or None."""
    if robot in ROBOTS:
        return Path(str(resources.files("twddr_gen").joinpath("data", "robots", f"{robot}.toml")))
    path = Path(robot)
    if not path.is_absolute() and source and Path(source).parent != Path(""):
        here = Path(source).parent / path
        if here.is_file():
            return here
    return path if path.is_file() else None


def profile_robot(profile: Profile) -> str | None:
    """The robot file of ``profile`` (``[profile] robot``), for ``load_robot``; None when it names none.

    Raises
    ------
    ProfileError
        The file it names is not there (one line; :func:`load_profile` checks it already).
    """
    if profile.robot is None:
        return None
    path = _robot_path(profile.robot, profile.source)
    if path is None:
        raise ProfileError(f"{profile.source or profile.name}: profile.robot = {profile.robot!r} is no shipped robot "
                           f"({', '.join(ROBOTS)}) and no file; give one of those or a robot TOML path")
    return str(path)


@dataclass(frozen=True)
class Robot:
    """The robot a command runs for a profile (:func:`robot_for`)."""

    params: Params  #: its parameters (Table 1 when neither the command nor the profile names a file)
    motor: Motor | None  #: its [motor] table, None for a torque-driven robot
    path: str | None  #: the file it came from, None for Table 1
    defaulted: list[str]  #: the parameters the file left out (Table 1's values)


def robot_for(profile: Profile, override: str | None = None) -> Robot:
    """The robot of a run: the file ``override`` (a command's ``--params``) if given, else the
    profile's ``[profile] robot``, else Table 1.

    Raises
    ------
    ProfileError
        The profile names a robot file that is not there.
    twddr_gen.params.ParamsError
        The robot file does not read (one line naming the file and the key).
    """
    path = override or profile_robot(profile)
    if not path:
        return Robot(DEFAULT, None, None, [])
    params, motor, defaulted = load_robot(path)
    return Robot(params, motor, str(path), defaulted)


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
    meta = data.get(META_TABLE, {})
    tune = data.get(TUNE_TABLE, {})
    rest = {k: v for k, v in data.items() if k not in (META_TABLE, TUNE_TABLE, UNCERTAINTY_TABLE)}
    uncertainty = None
    if UNCERTAINTY_TABLE in data:
        body = data[UNCERTAINTY_TABLE]
        if not isinstance(body, dict):
            raise ProfileError(f"{source}: uncertainty = {body!r} must be a table [uncertainty]")
        try:
            uncertainty = uncertainty_from_mapping(body, source)
        except UncertaintyError as exc:
            raise ProfileError(str(exc)) from None
    try:
        meta_keys = tuple(f.name for f, _ in settings_of(ProfileMeta))
        for table, body, keys in ((META_TABLE, meta, meta_keys), (TUNE_TABLE, tune, TUNE_KEYS)):
            if not isinstance(body, dict):
                raise SettingError(table, f"= {body!r} must be a table [{table}]")
            for key in body:
                if key not in keys:
                    raise SettingError(f"{table}.{key}", f"is not a {table} key; valid keys are {', '.join(keys)}")
        settings: SimSettings = read(SimSettings, rest, scalars_table=SCALARS_TABLE,
                                     other_tables=(META_TABLE, TUNE_TABLE, UNCERTAINTY_TABLE))
        settings.check_designable()
        targets = read(Targets, tune, table=TUNE_TABLE)
        given = {k: getattr(targets, k) for k in TUNE_KEYS if k in tune}
        robot = read(ProfileMeta, {"robot": meta["robot"]} if "robot" in meta else {}, table=META_TABLE).robot
    except SettingError as exc:
        raise ProfileError(f"{source}: {exc}") from None
    # the name reaches generated C (twddr_config.h), file names and the default out/<name>
    pname = meta.get("name", name if name is not None else safe_name(Path(source).stem))
    desc = meta.get("description", "")
    if not isinstance(pname, str) or not pname.strip():
        raise ProfileError(f"{source}: profile.name = {pname!r} must be a non-empty string")
    if not is_safe_name(pname):
        raise ProfileError(f"{source}: profile.name = {pname!r} may hold {NAME_CHARS} only; rename it, "
                           "e.g. my-robot")
    if not isinstance(desc, str):
        raise ProfileError(f"{source}: profile.description = {desc!r} must be a string")
    if robot is not None and _robot_path(robot, source) is None:
        raise ProfileError(f"{source}: profile.robot = {robot!r} is no shipped robot ({', '.join(ROBOTS)}) and no "
                           "file; give one of those or a robot TOML path")
    return Profile(pname, settings, desc, given, source, uncertainty, robot)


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
        raise ProfileError(f"{path}: not UTF-8 text; give a TOML profile") from None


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


def format_profile(profile: Profile, comment: str | None = None) -> str:
    """The TOML text of ``profile`` (every key written, optional limits only when on)."""
    s = profile.settings
    lines = [f"# twddr-gen profile {profile.name!r}: everything a closed-loop run depends on besides the robot",
             "# (twddr_gen.config.profiles). Optional limits are off where their key is absent."]
    if comment:
        lines += [("# " + c).rstrip() for c in comment.splitlines()]
    lines += ["", f"[{META_TABLE}]", f"name = {toml_value(profile.name)}"]
    if profile.robot is not None:
        lines.append(f"robot = {toml_value(profile.robot)}")
    if profile.description:
        lines.append(f"description = {toml_value(profile.description)}")
    lines += gains_toml_lines(s.gains, prefix="gains.")
    for table in ("planner", "actuator", "disturbances", "moving_target", "run_lengths"):
        lines += [""] + toml_lines(getattr(s, table), table)
    if s.estimator != EstimatorSettings() or s.sensors != SensorSettings():  # written only where used
        lines += [""] + toml_lines(s.estimator, "estimator")
        lines += [""] + toml_lines(s.sensors.imu, "sensors.imu")
        lines += [""] + toml_lines(s.sensors.encoder, "sensors.encoder")
    if s.lqr != LQRGains():  # written only where designed or its limits stated
        lines += lqr_toml_lines(s.lqr)
    lines += [""] + toml_lines(s, SCALARS_TABLE)
    if profile.tune:
        lines += ["", f"[{TUNE_TABLE}]  # design targets of python -m twddr_gen.tune --profile"]
        lines += [f"{key} = {toml_value(profile.tune[key])}" for key in TUNE_KEYS if key in profile.tune]
    if profile.uncertainty is not None:
        lines += ["", "# distributions of the robot for python -m twddr_gen.robust"] + profile.uncertainty.toml_lines()
    return "\n".join(lines) + "\n"


def write_profile(path: str | Path, profile: Profile, comment: str | None = None) -> Path:
    """Write ``profile`` so that :func:`load_profile` reads back an equal one; returns ``path``."""
    path = Path(path)
    text = format_profile(profile, comment)
    back = _parse(text, str(path), profile.name)
    if back != profile:  # never write a file that would not load back the same
        raise ProfileError(f"{path}: profile does not round-trip; this is a bug in twddr_gen.config.profiles")
    path.write_text(text, encoding="utf-8")
    return path


assert set(SimSettings.__dataclass_fields__) - {"sample_time_s", "max_step_s", "mu", "seed", "delay_samples",
                                               "controller"} == \
    {"gains", "planner", "actuator", "disturbances", "moving_target", "run_lengths", "sensors", "estimator", "lqr"}

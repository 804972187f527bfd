"""Physical parameters of the robot: paper Table 1, and loading a user's TOML file.

This module is the one place the default parameters live. ``derive/`` reads the names
and their order from here (they fix the layout of the parameter vector ``p`` in the
generated NumPy and C code) and the runtime reads the values.

The parameter vector layout, shared with the generated code::

    p[0]  m    body mass                              [kg]
    p[1]  M    mass of one wheel                      [kg]
    p[2]  g    gravitational acceleration             [m/s^2]
    p[3]  L    axle to body centre of mass            [m]
    p[4]  I_x  body inertia about x_B (roll)          [kg m^2]
    p[5]  I_y  body inertia about y_B (pitch)         [kg m^2]
    p[6]  I_z  body inertia about z_B (yaw)           [kg m^2]
    p[7]  K    wheel inertia about a diameter         [kg m^2]
    p[8]  J    wheel inertia about the axle           [kg m^2]
    p[9]  c    viscous friction per wheel             [N m s/rad]
    p[10] d    wheel track                            [m]
    p[11] r    wheel radius                           [m]

References
----------
J. Moritz, M. Musa, U. Wejinya, "Design and Modeling of a Two-wheeled Differential
Drive Robot", Table 1.
"""

from __future__ import annotations

import tomllib
from dataclasses import MISSING, asdict, dataclass
from functools import lru_cache
from importlib import resources
from pathlib import Path
from typing import Any, Mapping, Sequence

import numpy as np

from .core.errors import TwddrError
from .core.cli import Parser, command, fail
from .core.schema import SettingError, check, read, setting, settings_of

__all__ = [
    "PARAM_NAMES",
    "PARAM_DOCS",
    "Params",
    "DEFAULT",
    "ParamsError",
    "load_params",
    "params_from_mapping",
    "MOTOR_NAMES",
    "MOTOR_DOCS",
    "Motor",
    "motor_from_mapping",
    "load_robot",
    "example_motor",
    "EXAMPLE_ROBOT",
]


#: The command that checks a robot file (:func:`main`).
PROG = "python -m twddr_gen.params"


class ParamsError(TwddrError, ValueError):
    """A user's parameter set is invalid; the message is one line naming the key and fix."""


@dataclass(frozen=True)
class Params:
    """Robot parameters in SI units; defaults are the paper's Table 1.

    The paper never gives the wheel radius. ``r = 0.05`` m is ``sqrt(2 J / M)``, the
    radius of a uniform disc with Table 1's wheel mass ``M`` and axial inertia ``J``
    (sqrt(2 * 2.651e-4 / 0.2121) = 0.04999 m).

    ``c`` is a viscous friction coefficient per wheel in N m s/rad (Table 1 prints N s/rad).
    The body's principal inertias must obey the triangle inequality (a rigid body).
    """

    m: float = setting(2.575, "kg", "body mass", gt=0)
    M: float = setting(0.2121, "kg", "mass of one wheel", gt=0)
    g: float = setting(9.81, "m/s^2", "gravitational acceleration", ge=0)
    L: float = setting(0.3895, "m", "axle to body centre of mass", gt=0)
    I_x: float = setting(0.1278, "kg m^2", "body inertia about x_B, roll, at its centre of mass", gt=0)
    I_y: float = setting(0.1248, "kg m^2", "body inertia about y_B, pitch, at its centre of mass", gt=0)
    I_z: float = setting(4.641e-3, "kg m^2", "body inertia about z_B, yaw, at its centre of mass", gt=0)
    K: float = setting(5.229e-3, "kg m^2", "wheel inertia about a diameter", gt=0)
    J: float = setting(2.651e-4, "kg m^2", "wheel inertia about the axle", gt=0)
    c: float = setting(1.0, "N m s/rad", "viscous friction per wheel, motor and bearing", ge=0)
    d: float = setting(0.15, "m", "wheel track, distance between the wheels", gt=0)
    r: float = setting(0.05, "m", "wheel radius", gt=0)

    def __post_init__(self) -> None:
        check(self)
        # A rigid body's principal inertias obey I_a + I_b >= I_c for every permutation.
        ix, iy, iz = self.I_x, self.I_y, self.I_z
        for a, b, c_, name in ((ix, iy, iz, "I_z"), (iy, iz, ix, "I_x"), (iz, ix, iy, "I_y")):
            if a + b < c_ * (1.0 - 1e-12):
                raise SettingError(name, f"= {c_:g} kg m^2 exceeds the sum of the other two body inertias "
                                   "(triangle inequality I_x + I_y >= I_z and permutations); fix I_x, I_y or I_z")

    def as_array(self) -> np.ndarray:
        """Parameter vector ``p`` in the order of :data:`PARAM_NAMES` (float64, shape (12,))."""
        return np.array([getattr(self, n) for n in PARAM_NAMES], dtype=float)

    def as_dict(self) -> dict[str, float]:
        """Parameters as a plain ``{name: value}`` dict, in :data:`PARAM_NAMES` order."""
        return {n: float(v) for n, v in asdict(self).items()}

    def replace(self, **changes: float) -> "Params":
        """A copy with some values changed, validated like a user's file."""
        merged = {**self.as_dict(), **changes}
        return params_from_mapping(merged)[0]


#: Names, in the order of the parameter vector ``p`` of the generated code.
PARAM_NAMES: tuple[str, ...] = tuple(f.name for f, _ in settings_of(Params))

#: One line per parameter: meaning and SI unit (from the declarations above).
PARAM_DOCS: dict[str, str] = {f.name: f"{spec.doc} [{spec.unit}]" for f, spec in settings_of(Params)}

assert PARAM_NAMES == ("m", "M", "g", "L", "I_x", "I_y", "I_z", "K", "J", "c", "d", "r")

#: Table 1 of the paper, with r = 0.05 m (see :class:`Params`).
DEFAULT = Params()


@dataclass(frozen=True)
class Motor:
    """A geared DC motor per wheel, driven by a voltage (docs/conventions.md, "Motors"); SI units.

    The motor vector of the generated code (``motor`` argument)::

        motor[0]  K_t    torque constant                          [N m/A]
        motor[1]  K_b    back-EMF constant                        [V s/rad]
        motor[2]  R_a    armature resistance                      [ohm]
        motor[3]  n_g    gear ratio, rotor turns per wheel turn   [-]
        motor[4]  J_m    rotor inertia about its own axis         [kg m^2]
        motor[5]  V_max  supply voltage                           [V]

    Constants are the rotor's (before the gearbox); ``n_g`` turns of the rotor relative to
    the body make one turn of the wheel relative to the body. Armature inductance is
    neglected. Every key is required: a robot file's ``[motor]`` table gives all six
    (a motor half from one datasheet and half from another is no motor).
    :func:`example_motor` is the motor the package ships.
    """

    K_t: float = setting(MISSING, "N m/A", "motor torque constant, at the rotor", gt=0)
    K_b: float = setting(MISSING, "V s/rad", "motor back-EMF constant, at the rotor", gt=0)
    R_a: float = setting(MISSING, "ohm", "armature resistance (terminal resistance)", gt=0)
    n_g: float = setting(MISSING, "-", "gear ratio: rotor turns per wheel turn, both relative to the body", ge=1)
    J_m: float = setting(MISSING, "kg m^2", "rotor inertia about its own axis (not part of I_y)", ge=0)
    V_max: float = setting(MISSING, "V", "supply voltage: the largest voltage magnitude the driver applies", gt=0)

    def __post_init__(self) -> None:
        check(self)
        # What the wheel sees of the motor: beyond these the linear model's matrices span more
        # than a float's precision and the designs (LQR, Kalman, loops) are singular.
        stall = self.n_g * self.K_t * self.V_max / self.R_a
        damping = self.n_g ** 2 * self.K_t * self.K_b / self.R_a
        rotor = self.n_g ** 2 * self.J_m
        for what, value, unit, keys in (("stall torque n_g K_t V_max / R_a", stall, "N m", "n_g, K_t, V_max, R_a"),
                                        ("back-EMF damping n_g^2 K_t K_b / R_a", damping, "N m s/rad",
                                         "n_g, K_t, K_b, R_a"),
                                        ("reflected rotor inertia n_g^2 J_m", rotor, "kg m^2", "n_g, J_m")):
            if not value <= MOTOR_AT_WHEEL_MAX:
                raise SettingError(keys.split(", ")[1], f"gives a {what} of {value:.3g} {unit} per wheel, above "
                                   f"{MOTOR_AT_WHEEL_MAX:g}: the linear model would be singular; check {keys} "
                                   "and their units (N m/A, V s/rad, ohm)")

    def as_array(self) -> np.ndarray:
        """Motor vector in the order of :data:`MOTOR_NAMES` (float64, shape (6,))."""
        return np.array([getattr(self, n) for n in MOTOR_NAMES], dtype=float)

    def as_dict(self) -> dict[str, float]:
        return {n: float(v) for n, v in asdict(self).items()}


#: The largest stall torque [N m], back-EMF damping [N m s/rad] and reflected rotor inertia [kg m^2]
#: a motor may put at its wheel (the example motor's: 6.4, 0.086, 8.7e-4).
MOTOR_AT_WHEEL_MAX = 1e6

#: Names, in the order of the motor vector of the generated code.
MOTOR_NAMES: tuple[str, ...] = tuple(f.name for f, _ in settings_of(Motor))

#: One line per motor constant: meaning and SI unit.
MOTOR_DOCS: dict[str, str] = {f.name: f"{spec.doc} [{spec.unit}]" for f, spec in settings_of(Motor)}

assert MOTOR_NAMES == ("K_t", "K_b", "R_a", "n_g", "J_m", "V_max")

#: The example motor-driven robot shipped in the package (Table 1's body, a datasheet motor).
EXAMPLE_ROBOT = "data/robots/motor_example.toml"


def motor_from_mapping(data: Any, source: str = "motor") -> Motor:
    """Validate a motor given as a mapping of the six names (or an object with those attributes).

    Raises
    ------
    ParamsError
        One line naming the key: missing, unknown, not a finite number, out of bounds.
    """
    if isinstance(data, Motor):
        return data
    if not isinstance(data, Mapping):
        data = {n: getattr(data, n) for n in MOTOR_NAMES if hasattr(data, n)}
    try:
        return read(Motor, dict(data), table="motor", complete=True, what="motor")
    except SettingError as exc:
        raise ParamsError(f"{source}: {exc}") from None


def params_from_mapping(data: Mapping[str, Any], source: str = "parameters") -> tuple[Params, list[str]]:
    """Validate a ``{name: value}`` mapping and fill missing keys from :data:`DEFAULT`.

    Parameters
    ----------
    data : mapping
        Keys are parameter names of :data:`PARAM_NAMES`; values are numbers in SI units.
    source : str
        Where the mapping came from (a file name), used in error messages.

    Returns
    -------
    params : Params
    defaulted : list of str
        Names that were missing and took their default value.

    Raises
    ------
    ParamsError
        One-line message naming the key, its value and the fix: unknown key, non-numeric
        or non-finite value, non-positive mass, length or inertia, negative friction or
        gravity, or body inertias that violate the triangle inequality.
    """
    try:
        p: Params = read(Params, data, what="parameter")
    except SettingError as exc:
        raise ParamsError(f"{source}: {exc}") from None
    return p, [k for k in PARAM_NAMES if k not in data]


def load_params(path: str | Path | Mapping[str, Any]) -> tuple[Params, list[str]]:
    """Load a TOML parameter file: top-level keys named as in :data:`PARAM_NAMES`; or take a
    mapping of the same keys (``{"m": 3.0}``), checked the same way.

    A ``[params]`` table is accepted too, so that a profile-style file works. A ``[motor]``
    table (a motor-driven robot) is validated here and returned by :func:`load_robot`.

    Returns
    -------
    params : Params
    defaulted : list of str
        Keys that were missing and took Table 1's value (callers should list them).

    Raises
    ------
    ParamsError
        The file is missing or unreadable, is not TOML, or holds an invalid value.
    """
    if isinstance(path, Mapping):
        params, _motor, defaulted = _robot_from_data(dict(path), "the given parameters")
        return params, defaulted
    path = Path(path)
    data = _read_toml(path)
    params, _motor, defaulted = _robot_from_data(data, str(path))
    return params, defaulted


def _read_toml(path: Path) -> dict[str, Any]:
    try:
        text = path.read_text(encoding="utf-8")
    except OSError as exc:
        raise ParamsError(f"{path}: cannot read parameter file ({exc.strerror}); check the path") from None
    except UnicodeDecodeError:
        raise ParamsError(f"{path}: not UTF-8 text; give a TOML robot file") from None
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ParamsError(f"{path}: not valid TOML ({exc}); fix the syntax") from None


def _robot_from_data(data: dict[str, Any], source: str) -> tuple[Params, Motor | None, list[str]]:
    """Parameters, the optional ``[motor]`` table and the defaulted keys of a parsed robot file."""
    if set(data) - {"motor"} == {"params"} and isinstance(data["params"], dict):
        data = {**data["params"], **({"motor": data["motor"]} if "motor" in data else {})}
    body = {k: v for k, v in data.items() if k != "motor"}
    for key, value in body.items():
        if isinstance(value, dict):
            raise ParamsError(f"{source}: unexpected table [{key}]; parameters are top-level keys "
                              "and the only table is [motor]")
    motor = None
    if "motor" in data:
        if not isinstance(data["motor"], dict):
            raise ParamsError(f"{source}: motor = {data['motor']!r} must be a table [motor]")
        motor = motor_from_mapping(data["motor"], source)
    params, defaulted = params_from_mapping(body, source=source)
    return params, motor, defaulted


def load_robot(path: str | Path) -> tuple[Params, Motor | None, list[str]]:
    """Load a robot file: the parameters of :func:`load_params` and its ``[motor]`` table.

    Returns
    -------
    params : Params
    motor : Motor or None
        None when the file has no ``[motor]`` table (the robot is torque-driven).
    defaulted : list of str
        Parameter keys that took Table 1's value.

    Raises
    ------
    ParamsError
        As :func:`load_params`; a ``[motor]`` table must give all six keys.
    """
    path = Path(path)
    return _robot_from_data(_read_toml(path), str(path))


@lru_cache(maxsize=None)
def example_motor() -> Motor:
    """The example motor shipped in the package (the ``[motor]`` table of :data:`EXAMPLE_ROBOT`).

    The file cites the datasheet every number comes from.
    """
    text = resources.files("twddr_gen").joinpath(EXAMPLE_ROBOT).read_text(encoding="utf-8")
    motor = _robot_from_data(tomllib.loads(text), EXAMPLE_ROBOT)[1]
    assert motor is not None, f"{EXAMPLE_ROBOT} has no [motor] table"
    return motor


@command(PROG)
def main(argv: Sequence[str] | None = None) -> int:
    """``python -m twddr_gen.params [FILE]``: check a parameter file and print the result.

    Prints every parameter with its value and unit, marking those that took Table 1's
    default, then the ``[motor]`` table when the file has one. Exit code 0 when valid, 2 with a one-line message on stderr when not.
    """

    prog = PROG
    ap = Parser(prog=prog, description="Check a robot parameter file (TOML) against Table 1's keys.")
    ap.add_argument("file", nargs="?", help="TOML file of parameters (omit to print Table 1)")
    try:
        args = ap.parse_args(argv)
        p, motor, defaulted = load_robot(args.file) if args.file else (DEFAULT, None, list(PARAM_NAMES))
    except TwddrError as exc:
        return fail(prog, str(exc))
    for name in PARAM_NAMES:
        mark = "  (Table 1 default)" if name in defaulted and args.file else ""
        print(f"{name:4s} = {getattr(p, name):<10g} {PARAM_DOCS[name]}{mark}")
    if args.file and defaulted:
        print(f"missing keys took Table 1's values: {', '.join(defaulted)}")
    if motor is not None:
        print("[motor]")
        for name in MOTOR_NAMES:
            print(f"{name:5s} = {getattr(motor, name):<10g} {MOTOR_DOCS[name]}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

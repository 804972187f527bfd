r"""Parameter uncertainty for robustness studies: a distribution per robot parameter.

A study (``python -m twddr_gen.robust``) draws each run's robot from these distributions.
The file format, as a profile's ``[uncertainty]`` table or as the whole of a file given
with ``--uncertainty`` (top-level keys, or an ``[uncertainty]`` table)::

    [uncertainty]
    m = { relative = 0.2 }                          # uniform in nominal x (1 -+ 0.2)
    c = { low = 0.3, high = 1.5 }                   # uniform in [0.3, 1.5] N m s/rad
    L = { relative = 0.1, distribution = "normal" } # normal about nominal, sigma = range/4,
                                                    # truncated to the range
    S_z = { relative = 0.2 }                        # the body's principal second moments

Names are those of :data:`twddr_gen.params.PARAM_NAMES`, plus the body's principal second
moments of mass about its centre of mass,

.. math::

    S_x = \int x^2\,dm = \tfrac12 (I_y + I_z - I_x), \quad
    S_y = \tfrac12 (I_x + I_z - I_y), \quad
    S_z = \tfrac12 (I_x + I_y - I_z),

so that :math:`I_x = S_y + S_z`, :math:`I_y = S_x + S_z`, :math:`I_z = S_x + S_y`. Drawing
the :math:`S_k \ge 0` instead of the inertias makes every sample a rigid body that exists:
Table 1's body is nearly flat (:math:`I_y + I_z - I_x` is 1.3 % of :math:`I_x`), and
independent +-20 % draws of :math:`I_x, I_y, I_z` violate the triangle inequality most of
the time. A file gives the body inertias either way, not both.

:data:`DEFAULT_UNCERTAINTY` (what a study uses when neither the profile nor
``--uncertainty`` gives one): masses and lengths +-20 % (``m``, ``M``, ``L``, ``d``, ``r``),
``c`` uniform in 0.3-1.5 N m s/rad (the least known value of Table 1), ``S_x``, ``S_y``,
``S_z`` +-20 %; ``g`` and the wheel inertias ``K``, ``J`` stay nominal.
"""

from __future__ import annotations

import math
import tomllib
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Mapping

import numpy as np

from ..core.errors import TwddrError
from ..params import PARAM_NAMES, Params, ParamsError, params_from_mapping
from ..core.schema import SettingError, check, read, setting, toml_value

__all__ = [
    "MOMENT_NAMES",
    "Distribution",
    "Uncertainty",
    "UncertaintyError",
    "DEFAULT_UNCERTAINTY",
    "NO_UNCERTAINTY",
    "uncertainty_from_mapping",
    "load_uncertainty",
    "choose_uncertainty",
    "body_moments",
]

#: The body's principal second moments of mass [kg m^2] (module docstring).
MOMENT_NAMES: tuple[str, ...] = ("S_x", "S_y", "S_z")
_INERTIAS = ("I_x", "I_y", "I_z")
#: Draws of one run's robot before a sample that is not a valid robot is an error.
MAX_REDRAWS = 100
#: Draws of a truncated normal before its range is an error (each falls in it with probability 0.95).
MAX_TRUNCATED_TRIES = 1000


class UncertaintyError(TwddrError, ValueError):
    """An uncertainty entry is invalid; one line naming the entry and the fix."""


@dataclass(frozen=True)
class Distribution:
    """The distribution of one parameter: a range, relative or absolute, uniform or normal."""

    relative: float | None = setting(None, "", "half-width of the range as a fraction of the nominal value",
                                     gt=0, lt=1)
    low: float | None = setting(None, "", "lower end of an absolute range (the parameter's unit)")
    high: float | None = setting(None, "", "upper end of an absolute range (the parameter's unit)")
    distribution: str = setting("uniform", doc="uniform over the range, or normal (sigma = range/4) "
                                "truncated to it", choices=("uniform", "normal"))

    def __post_init__(self) -> None:
        check(self)
        if self.relative is None and (self.low is None or self.high is None):
            raise SettingError("relative", "is missing: give `relative = 0.2` or both `low` and `high`")
        if self.relative is not None and (self.low is not None or self.high is not None):
            raise SettingError("relative", "and low/high both given: give one range")
        if self.low is not None and self.high is not None and not self.low < self.high:
            raise SettingError("low", f"= {self.low:g} must be below high = {self.high:g}")
        if self.low is not None and self.high is not None and not math.isfinite(self.high - self.low):
            raise SettingError("low", f"= {self.low!r} and high = {self.high!r}: the range's width is beyond a "
                               "float's; give a range of the parameter's size")

    def bounds(self, nominal: float) -> tuple[float, float]:
        """The range ``(low, high)`` about ``nominal``."""
        if self.relative is not None:
            return nominal * (1.0 - self.relative), nominal * (1.0 + self.relative)
        assert self.low is not None and self.high is not None
        return self.low, self.high

    def draw(self, nominal: float, rng: np.random.Generator) -> float:
        """One value: uniform in the range, or a normal about its centre truncated to it."""
        lo, hi = self.bounds(nominal)
        if self.distribution == "uniform":
            return float(rng.uniform(lo, hi))
        centre = nominal if self.relative is not None else 0.5 * (lo + hi)
        sigma = 0.25 * (hi - lo)
        if not (math.isfinite(sigma) and math.isfinite(centre)):
            raise UncertaintyError(f"the range [{lo!r}, {hi!r}] about {nominal!r} is beyond a float's; narrow it")
        for _ in range(MAX_TRUNCATED_TRIES):  # rejection: accepts about 95 % of draws
            x = float(rng.normal(centre, sigma))
            if lo <= x <= hi:
                return x
        raise UncertaintyError(f"no draw of the normal about {centre!r} fell in [{lo!r}, {hi!r}] in "
                               f"{MAX_TRUNCATED_TRIES} tries; give a wider range or distribution = \"uniform\"")

    def toml(self) -> str:
        """The inline table, e.g. ``{ relative = 0.2 }``."""
        parts = [f"relative = {toml_value(self.relative)}"] if self.relative is not None else \
            [f"low = {toml_value(self.low)}", f"high = {toml_value(self.high)}"]
        if self.distribution != "uniform":
            parts.append(f"distribution = {toml_value(self.distribution)}")
        return "{ " + ", ".join(parts) + " }"


def body_moments(p: Params) -> dict[str, float]:
    """The principal second moments ``S_x, S_y, S_z`` [kg m^2] of the body of ``p``."""
    return {"S_x": 0.5 * (p.I_y + p.I_z - p.I_x), "S_y": 0.5 * (p.I_x + p.I_z - p.I_y),
            "S_z": 0.5 * (p.I_x + p.I_y - p.I_z)}


@dataclass(frozen=True)
class Uncertainty:
    """Distributions by parameter name (:data:`PARAM_NAMES` and :data:`MOMENT_NAMES`)."""

    entries: tuple[tuple[str, Distribution], ...] = ()

    def __post_init__(self) -> None:
        names = [n for n, _ in self.entries]
        for n in names:
            if n not in PARAM_NAMES + MOMENT_NAMES:
                raise UncertaintyError(f"{n} is not a robot parameter; give one of "
                                       f"{', '.join(PARAM_NAMES + MOMENT_NAMES)}")
        if set(names) & set(MOMENT_NAMES) and set(names) & set(_INERTIAS):
            raise UncertaintyError("give the body inertias either as I_x, I_y, I_z or as S_x, S_y, S_z, "
                                   "not both")
        if len(set(names)) != len(names):
            raise UncertaintyError("a parameter is given twice; give each once")

    @property
    def names(self) -> tuple[str, ...]:
        """The sampled names, in file order."""
        return tuple(n for n, _ in self.entries)

    def sample(self, nominal: Params, rng: np.random.Generator) -> tuple[Params, dict[str, float]]:
        """One robot: ``(params, sampled values by name)``.

        A draw that is not a valid robot (a parameter out of its bounds, body inertias
        that break the triangle inequality) is drawn again, up to :data:`MAX_REDRAWS`
        times.

        Raises
        ------
        UncertaintyError
            No valid robot in :data:`MAX_REDRAWS` draws (the ranges are not physical).
        """
        if not self.entries:
            return nominal, {}
        base = nominal.as_dict()
        moments = body_moments(nominal)
        last = ""
        for _ in range(MAX_REDRAWS):
            values = {n: d.draw(moments[n] if n in MOMENT_NAMES else base[n], rng) for n, d in self.entries}
            merged = dict(base)
            merged.update({n: v for n, v in values.items() if n in PARAM_NAMES})
            if set(values) & set(MOMENT_NAMES):
                s = {**moments, **{n: v for n, v in values.items() if n in MOMENT_NAMES}}
                merged.update(I_x=s["S_y"] + s["S_z"], I_y=s["S_x"] + s["S_z"], I_z=s["S_x"] + s["S_y"])
            try:
                p = params_from_mapping(merged, "sample")[0]
            except ParamsError as exc:
                last = str(exc)
                continue
            shown = dict(values)
            if set(values) & set(MOMENT_NAMES):
                shown.update(I_x=p.I_x, I_y=p.I_y, I_z=p.I_z)
            return p, shown
        raise UncertaintyError(f"no valid robot in {MAX_REDRAWS} draws (last: {last}); narrow the ranges")

    def toml_lines(self) -> list[str]:
        """The ``[uncertainty]`` table, reading back equal."""
        return ["[uncertainty]"] + [f"{n} = {d.toml()}" for n, d in self.entries]


#: No uncertainty: the nominal robot in every run (``--uncertainty none``).
NO_UNCERTAINTY = Uncertainty()

#: The defaults of a study (module docstring).
DEFAULT_UNCERTAINTY = Uncertainty(tuple(
    [(n, Distribution(relative=0.2)) for n in ("m", "M", "L", "d", "r")]
    + [("c", Distribution(low=0.3, high=1.5))]
    + [(n, Distribution(relative=0.2)) for n in MOMENT_NAMES]
))


def uncertainty_from_mapping(data: Mapping[str, Any], source: str = "uncertainty", *,
                             table: str = "uncertainty") -> Uncertainty:
    """Validate ``{name: {relative|low,high, distribution}}`` into an :class:`Uncertainty`.

    Raises
    ------
    UncertaintyError
        One line ``source: uncertainty.name...``: an unknown name, an entry that is not a
        table, a bad range or distribution.
    """
    entries = []
    prefix = f"{table}." if table else ""
    for name, body in data.items():
        if not isinstance(body, dict):
            raise UncertaintyError(f"{source}: {prefix}{name} = {body!r} must be a table such as "
                                   "{ relative = 0.2 } or { low = 0.3, high = 1.5 }")
        try:
            entries.append((name, read(Distribution, body, table=f"{prefix}{name}", what="distribution")))
        except SettingError as exc:
            raise UncertaintyError(f"{source}: {exc}") from None
    try:
        return Uncertainty(tuple(entries))
    except UncertaintyError as exc:
        raise UncertaintyError(f"{source}: {table or 'uncertainty'}: {exc}") from None


def load_uncertainty(path: str | Path) -> Uncertainty:
    """Read an uncertainty file (top-level entries or an ``[uncertainty]`` table).

    Raises
    ------
    UncertaintyError
        Missing or unreadable file, invalid TOML or an invalid entry (one line).
    """
    path = Path(path)
    try:
        data = tomllib.loads(path.read_text(encoding="utf-8"))
    except OSError as exc:
        raise UncertaintyError(f"{path}: cannot read the uncertainty file ({exc.strerror}); check the path") \
            from None
    except UnicodeDecodeError:
        raise UncertaintyError(f"{path}: not UTF-8 text; give a TOML uncertainty file") from None
    except tomllib.TOMLDecodeError as exc:
        raise UncertaintyError(f"{path}: not valid TOML ({exc}); fix the syntax") from None
    profile_tables = sorted(set(data) & PROFILE_TABLES)
    if profile_tables:
        raise UncertaintyError(f"{path} is a profile (it has [{profile_tables[0]}]), not an uncertainty file; give "
                               "it as --profile (its [uncertainty] is used) or give an uncertainty file")
    if "uncertainty" in data:
        if not isinstance(data["uncertainty"], dict):
            raise UncertaintyError(f"{path}: uncertainty = {data['uncertainty']!r} must be a table [uncertainty]")
        others = [k for k in data if k != "uncertainty"]
        if others:
            raise UncertaintyError(f"{path}: has both the table [uncertainty] and the top-level key {others[0]}; "
                                   "give every entry in one place (all under [uncertainty], or all top-level)")
        return uncertainty_from_mapping(data["uncertainty"], str(path))
    return uncertainty_from_mapping(data, str(path))


#: Tables of a profile file (twddr_gen.config.profiles) that an uncertainty file never has.
PROFILE_TABLES = frozenset({"profile", "simulation", "gains", "planner", "actuator", "disturbances", "moving_target",
                            "run_lengths", "sensors", "estimator", "lqr", "tune"})

assert math.isclose(sum(body_moments(Params()).values()), 0.5 * (Params().I_x + Params().I_y + Params().I_z))


def choose_uncertainty(given: str | Path | None, profile_uncertainty: Uncertainty | None,
                       profile_name: str) -> tuple[Uncertainty, str]:
    """The uncertainty a command uses, and one line saying where it came from.

    ``given`` (a command's ``--uncertainty``): ``"none"`` for the nominal robot alone, or
    a file; else the profile's ``[uncertainty]`` table; else :data:`DEFAULT_UNCERTAINTY`.

    Raises
    ------
    UncertaintyError
        The file is missing, unreadable or invalid (one line).
    """
    if given == "none":
        return NO_UNCERTAINTY, "none (disturbance seeds alone)"
    if given:
        return load_uncertainty(given), str(given)
    if profile_uncertainty is not None:
        return profile_uncertainty, f"the profile's [uncertainty] ({profile_name})"
    return DEFAULT_UNCERTAINTY, ("the defaults (masses and lengths +-20 %, c 0.3-1.5 N m s/rad, "
                                 "body second moments +-20 %)")

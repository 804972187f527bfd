"""One declaration per setting (twddr_gen.core.schema): reading, validation, writing and docs from it."""

from __future__ import annotations

import math
import tomllib
from dataclasses import dataclass
from pathlib import Path

import pytest

from twddr_gen.config.docs import configuration_markdown
from twddr_gen.config.profiles import format_profile, load_profile, profile_from_mapping
from twddr_gen.core.schema import SettingError, check, markdown_table, read, section, setting, toml_lines

ROOT = Path(__file__).resolve().parents[1]


@dataclass(frozen=True)
class _Motor:
    V_max: float = setting(12.0, "V", "supply voltage", gt=0)
    n_g: float = setting(30.0, "", "gear ratio", ge=1)
    driver: str = setting("pwm", doc="driver kind", choices=("pwm", "linear"))
    current_limit_A: float | None = setting(None, "A", "driver current limit", gt=0)

    def __post_init__(self) -> None:
        check(self)


@dataclass(frozen=True)
class _Robot:
    motor: _Motor = section(_Motor, "the motor")
    name_seed: int = setting(0, "", "a seed", ge=0)

    def __post_init__(self) -> None:
        check(self)


def test_one_declaration_gives_reading_validation_writing_and_docs():
    r = read(_Robot, {"motor": {"V_max": 24, "current_limit_A": 3.5}, "name_seed": 2})
    assert r.motor == _Motor(24.0, 30.0, "pwm", 3.5) and isinstance(r.motor.V_max, float)
    lines = toml_lines(r.motor, "motor")
    assert lines[0] == "[motor]" and "V_max = 24.0  # [V]" in lines and "current_limit_A = 3.5  # [A]" in lines
    assert read(_Motor, tomllib.loads("\n".join(lines[1:]))) == r.motor  # written text reads back equal
    assert any(ln.startswith("# current_limit_A: off") for ln in toml_lines(_Motor()))
    doc = "\n".join(markdown_table(_Robot))
    assert "| `motor.V_max` | number | V | 12 | positive | supply voltage |" in doc
    assert "| `motor.n_g` | number | - | 30 | >= 1 | gear ratio |" in doc
    assert "| `name_seed` | integer | - | 0 | an integer >= 0 | a seed |" in doc


@pytest.mark.parametrize("data, message", [
    ({"motor": {"V_max": -1}}, "motor.V_max = -1 V must be positive"),
    ({"motor": {"V_max": "12"}}, "motor.V_max = '12' is not a number; give a number in V"),
    ({"motor": {"V_max": math.nan}}, "motor.V_max = nan is not finite; give a finite number"),
    ({"motor": {"n_g": 0.5}}, "motor.n_g = 0.5 must be >= 1"),
    ({"motor": {"driver": "pwn"}}, "motor.driver = 'pwn' is unknown; give one of pwm, linear"),
    ({"motor": {"torque": 1}}, "motor.torque is not a motor key; valid keys are V_max, n_g, driver, current_limit_A"),
    ({"motr": {}}, "[motr] is an unknown table; valid tables are [motor]"),
    ({"name_seed": -1}, "name_seed = -1 must be an integer >= 0"),
    ({"name_seed": True}, "name_seed = True must be an integer >= 0"),
    ({"motor": 3}, "motor = 3 must be a table [motor]"),
])
def test_messages_name_the_key_the_value_and_the_fix(data, message):
    with pytest.raises(SettingError) as err:
        read(_Robot, data)
    assert str(err.value) == message


def test_complete_tables_need_every_key():
    with pytest.raises(SettingError, match=r"motor.n_g is missing; add `n_g = ...` to \[motor\]"):
        read(_Robot, {"motor": {"V_max": 1.0, "driver": "pwm", "current_limit_A": 1.0}, "name_seed": 0},
             complete=True)


def test_code_gets_the_same_validation_as_files():
    with pytest.raises(SettingError, match="V_max = 0 V must be positive"):
        _Motor(V_max=0.0)


def test_configuration_doc_is_generated_from_the_declarations():
    committed = (ROOT / "docs" / "CONFIGURATION.md").read_text(encoding="utf-8")
    assert committed == configuration_markdown(), \
        "docs/CONFIGURATION.md is stale: run make docs"
    for key in ("`m`", "`pitch.kp`", "`planner.rho_x`", "`actuator.torque_limit_Nm`", "`simulation.seed`",
                "`tune.pm_deg`", "`run_lengths.force_s`"):
        assert key in committed


@pytest.mark.parametrize("name", ["paper", "recommended"])
def test_shipped_profiles_round_trip_through_the_schema(name):
    p = load_profile(name)
    assert profile_from_mapping(tomllib.loads(format_profile(p)), "again", p.name) == p

"""Parameters: Table 1 in one place, and a user's TOML file validated with one-line messages."""

import subprocess
import sys

import numpy as np
import pytest

from twddr_gen.params import DEFAULT, PARAM_NAMES, Params, ParamsError, load_params


def write(tmp_path, text):
    f = tmp_path / "robot.toml"
    f.write_text(text)
    return f


def test_table1_defaults_and_wheel_radius():
    assert DEFAULT.m == 2.575 and DEFAULT.I_z == 4.641e-3 and DEFAULT.c == 1.0 and DEFAULT.d == 0.15
    # r is not in the paper: sqrt(2 J / M), a uniform disc of the table's mass and inertia
    assert DEFAULT.r == pytest.approx(np.sqrt(2 * DEFAULT.J / DEFAULT.M), rel=1e-3)
    assert list(DEFAULT.as_array()) == [getattr(DEFAULT, n) for n in PARAM_NAMES]


def test_partial_file_lists_defaulted_keys(tmp_path):
    p, defaulted = load_params(write(tmp_path, "m = 3.0\nL = 0.5\n"))
    assert (p.m, p.L) == (3.0, 0.5)
    assert "m" not in defaulted and "r" in defaulted and len(defaulted) == len(PARAM_NAMES) - 2


def test_params_table_accepted(tmp_path):
    p, _ = load_params(write(tmp_path, "[params]\nd = 0.2\n"))
    assert p.d == 0.2


@pytest.mark.parametrize("text, pattern", [
    ("mass = 3.0\n", r"mass is not a parameter key"),
    ("m = nan\n", r"m = nan is not finite"),
    ("L = inf\n", r"L = inf is not finite"),
    ("M = 0.0\n", r"M = 0 kg must be positive"),
    ("r = -0.05\n", r"r = -0.05 m must be positive"),
    ("J = 0\n", r"J = 0 kg m\^2 must be positive"),
    ("c = -1.0\n", r"c = -1 N m s/rad must be >= 0"),
    ("m = 'heavy'\n", r"m = 'heavy' is not a number"),
    ("I_x = 0.01\nI_y = 0.01\nI_z = 0.05\n", r"I_z = 0.05 kg m\^2 exceeds the sum .*triangle inequality"),
    ("m = [1\n", r"not valid TOML"),
])
def test_bad_files_give_one_line_messages(tmp_path, text, pattern):
    with pytest.raises(ParamsError, match=pattern) as info:
        load_params(write(tmp_path, text))
    assert "\n" not in str(info.value) and "robot.toml" in str(info.value)


def test_missing_file(tmp_path):
    with pytest.raises(ParamsError, match="cannot read parameter file"):
        load_params(tmp_path / "nope.toml")


def test_params_are_frozen():
    with pytest.raises(Exception):
        DEFAULT.m = 1.0  # type: ignore[misc]
    assert isinstance(DEFAULT.replace(m=3.0), Params) and DEFAULT.m == 2.575
    with pytest.raises(ParamsError):
        DEFAULT.replace(m=-1.0)


def test_cli_bad_input_exits_2_without_traceback(tmp_path):
    f = write(tmp_path, "m = -2\n")
    res = subprocess.run([sys.executable, "-m", "twddr_gen.params", str(f)], capture_output=True, text=True)
    assert res.returncode == 2
    assert res.stderr.count("\n") == 1 and "Traceback" not in res.stderr and "m = -2" in res.stderr


def test_cli_lists_defaults(tmp_path):
    f = write(tmp_path, "m = 3\n")
    res = subprocess.run([sys.executable, "-m", "twddr_gen.params", str(f)], capture_output=True, text=True)
    assert res.returncode == 0 and "missing keys took Table 1's values" in res.stdout

"""Property: a mutated shipped profile or robot file either runs with finite outputs or is one line and exit 2.

Hypothesis mutates the files the package ships (``src/twddr_gen/data/profiles/*.toml`` and
``data/robots/*.toml``) as a user's edit might: one value replaced by another TOML value of any
kind and size (a 400-digit integer, nan, inf, a string, a table, 0, a negative, a tiny or a huge
float), a line deleted, an unknown key added, a byte that is not UTF-8 put in, the file cut
short. Each mutant goes through the commands in-process (``python -m twddr_gen.params`` for a
robot, ``simulate`` with a short run and ``firmware`` with short vectors for a profile): exit 0
with finite numbers in what they wrote, or exit 2 with exactly one line on stderr, no traceback
and nothing written. The fast tier tries a few examples; the slow tier many more.
"""

from __future__ import annotations

import json
import re
import tempfile
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import twddr_gen.firmware as firmware
import twddr_gen.simulate.__main__ as simulate_cli
from twddr_gen import params as params_mod

DATA = Path(__file__).resolve().parents[1] / "src" / "twddr_gen" / "data"
PROFILES = sorted((DATA / "profiles").glob("*.toml"))
ROBOTS = sorted((DATA / "robots").glob("*.toml"))
_ASSIGNMENT = re.compile(r"^(\s*[A-Za-z_][A-Za-z0-9_]*\s*=\s*)([^#\n]*?)(\s*(#.*)?)$")

#: TOML values a user's edit might leave (any kind, any size).
VALUES = ["1" + "0" * 400, "-1" + "0" * 400, "0", "0.0", "-1", "-1.0", "1", "nan", "inf", "-inf", "1e308", "-1e308",
          "1e-300", "1e-9", "1e9", "1e300", "100", "1000000", '"x"', '""', "true", "false", "[]", "[1, 2]", "{}",
          "{ a = 1 }", "2.5", "0.5", "3", "17"]
FAST = settings(max_examples=6, deadline=None, derandomize=True,
                suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large,
                                       HealthCheck.function_scoped_fixture])
SLOW = settings(max_examples=150, deadline=None,
                suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large,
                                       HealthCheck.function_scoped_fixture])


@st.composite
def mutants(draw, files: list[Path]) -> bytes:
    """One shipped file with one edit (module docstring)."""
    text = draw(st.sampled_from(files)).read_text(encoding="utf-8")
    lines = text.splitlines(keepends=True)
    kind = draw(st.sampled_from(["value", "value", "value", "delete", "add", "bytes", "cut"]))
    if kind in ("value", "delete"):
        spots = [i for i, line in enumerate(lines) if _ASSIGNMENT.match(line.rstrip("\n"))]
        i = draw(st.sampled_from(spots))
        if kind == "delete":
            del lines[i]
        else:
            m = _ASSIGNMENT.match(lines[i].rstrip("\n"))
            assert m is not None
            lines[i] = m.group(1) + draw(st.sampled_from(VALUES)) + "\n"
        return "".join(lines).encode("utf-8")
    if kind == "add":
        i = draw(st.integers(0, len(lines)))
        lines.insert(i, f"{draw(st.sampled_from(['extra', 'm', 'seed', 'rate_hz']))} = {draw(st.sampled_from(VALUES))}\n")
        return "".join(lines).encode("utf-8")
    data = text.encode("utf-8")
    at = draw(st.integers(0, len(data)))
    if kind == "bytes":
        return data[:at] + draw(st.sampled_from([b"\xff", b"\xfe\xff", b"\x80", b"\xc3"])) + data[at:]
    return data[:at]


def _one_line_or_ok(code: int, err: str, out: Path | None) -> None:
    assert "Traceback" not in err, err
    if code == 0:
        return
    lines = err.strip().splitlines()
    assert code == 2 and len(lines) == 1, (code, err)
    assert out is None or not out.exists()


def _finite_json(path: Path) -> None:
    def bad(token: str) -> float:
        raise AssertionError(f"{path}: {token}")

    json.loads(path.read_text(encoding="utf-8"), parse_constant=bad)


def _check_robot(data: bytes, capsys) -> None:
    with tempfile.TemporaryDirectory() as tmp:
        robot = Path(tmp) / "robot.toml"
        robot.write_bytes(data)
        code = params_mod.main([str(robot)])
        captured = capsys.readouterr()
        _one_line_or_ok(code, captured.err, None)
        if code == 0:
            assert not re.search(r"\b(nan|inf)\b", captured.out), captured.out


def _check_profile(data: bytes, capsys) -> None:
    with tempfile.TemporaryDirectory() as tmp:
        profile = Path(tmp) / "mutant.toml"
        profile.write_bytes(data)
        out = Path(tmp) / "sim"
        code = simulate_cli.main(["7.1", "--profile", str(profile), "--duration", "0.3", "--quiet", "--out", str(out)])
        _one_line_or_ok(code, capsys.readouterr().err, out)
        if code == 0:
            _finite_json(out / "metrics.json")
        fw = Path(tmp) / "fw"
        code = firmware.main(["--profile", str(profile), "--duration", "0.05", "--out", str(fw)])
        _one_line_or_ok(code, capsys.readouterr().err, fw)
        if code == 0:
            for vec in fw.glob("vectors*.txt"):
                assert np.isfinite(np.loadtxt(vec, ndmin=2)).all(), vec


@FAST
@given(data=mutants(ROBOTS))
def test_a_mutated_robot_file_is_checked_or_one_line(data, capsys):
    _check_robot(data, capsys)


@FAST
@given(data=mutants(PROFILES))
def test_a_mutated_profile_runs_finite_or_is_one_line(data, capsys):
    _check_profile(data, capsys)


@pytest.mark.slow
@SLOW
@given(data=mutants(ROBOTS))
def test_many_mutated_robot_files(data, capsys):
    _check_robot(data, capsys)


@pytest.mark.slow
@SLOW
@given(data=mutants(PROFILES))
def test_many_mutated_profiles(data, capsys):
    _check_profile(data, capsys)

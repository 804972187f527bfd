"""The README's C example compiles under the strict flags, runs, and prints the model's numbers."""

import re
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest

import twddr_gen.model as model

ROOT = Path(__file__).resolve().parents[1]
CC = shutil.which("gcc") or shutil.which("cc")


def _run_generated_c_example(tmp_path, index):
    """The numbers printed by the README's ``index``-th C example of "Using the generated C",
    compiled with the strict flags (no warning) against generated/twddr_model.c."""
    text = (ROOT / "README.md").read_text()
    section = text.split("## Using the generated C in your own program", 1)[1]
    code = re.findall(r"```c\n(.*?)```", section, re.S)[index]
    (tmp_path / "example.c").write_text(code)
    exe = tmp_path / "example"
    res = subprocess.run([CC, "-std=c99", "-Wall", "-Wextra", "-pedantic", "-Werror", "-O2",
                          f"-I{ROOT / 'generated'}", str(tmp_path / "example.c"),
                          str(ROOT / "generated" / "twddr_model.c"), "-lm", "-o", str(exe)],
                         capture_output=True, text=True)
    assert res.returncode == 0 and not res.stderr, res.stderr
    out = subprocess.run([str(exe)], capture_output=True, text=True, check=True).stdout
    return code, [float(v) for v in re.findall(r"-?\d+\.\d+", out)]


@pytest.mark.skipif(CC is None, reason="no C compiler")
def test_readme_c_example(tmp_path):
    _, nums = _run_generated_c_example(tmp_path, 0)
    x = np.array([0, 0, 0, 0.05, 0, 0, 0.0])
    u = np.array([0.2, 0.2, 0, 0])
    assert nums[0] == pytest.approx(model.rhs(x, u)[6], abs=1e-4)
    assert nums[1] == pytest.approx(model.wheel_loads(x, u)[0], abs=1e-3)
    assert nums[2] == pytest.approx(model.rk4_step(x, u, h=1e-3, n_steps=10, use_c=False)[3], abs=1e-5)


def test_readme_python_example(tmp_path, monkeypatch, capsys):
    """The README's Python example runs as printed, on a parameter file with two keys."""
    text = (ROOT / "README.md").read_text()
    section = text.split("## Using the model from Python", 1)[1]
    code = re.search(r"```python\n(.*?)```", section, re.S).group(1)
    (tmp_path / "my_robot.toml").write_text("m = 3.0\nL = 0.35\n")
    monkeypatch.chdir(tmp_path)
    exec(compile(code, "README.md", "exec"), {})
    out = capsys.readouterr().out
    assert "alpha_dot" in out and "nan" not in out


@pytest.mark.skipif(CC is None, reason="no C compiler")
def test_readme_prepared_c_example(tmp_path):
    """The README's second C example (the prepared per-step functions) compiles under the strict
    flags and prints the plain model's numbers: N_L at 9 ms (1e-3 N, the printed digits) and
    alpha at 10 ms (1e-5 rad)."""
    code, nums = _run_generated_c_example(tmp_path, 1)
    assert "twddr_rk4_step_k" in code
    x = np.array([0, 0, 0, 0.05, 0, 0, 0.0])
    u = np.array([0.2, 0.2, 0, 0])
    x9 = model.rk4_step(x, u, h=1e-3, n_steps=9, use_c=False)
    assert nums[0] == pytest.approx(model.wheel_loads(x9, u)[0], abs=1e-3)
    assert nums[1] == pytest.approx(model.rk4_step(x, u, h=1e-3, n_steps=10, use_c=False)[3], abs=1e-5)

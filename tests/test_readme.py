"""The front page's and the manual's examples run as printed.

README.md's Python example (the top-level API) and C example; docs/python-and-c.md's Python
example and its two C examples (the plain functions, the prepared per-step ones): each C
example compiles under the strict flags and prints the model's numbers; each relative link of
the README and the manual names a file that exists.
"""

import re
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest

import twddr_gen.model as model

ROOT = Path(__file__).resolve().parents[1]
CC = shutil.which("gcc") or shutil.which("cc")


MANUAL = ROOT / "docs" / "python-and-c.md"


def _run_generated_c_example(tmp_path, index, page=MANUAL, heading="## Using the generated C in your own program"):
    """The numbers printed by the ``index``-th C example under ``heading`` of ``page``, compiled
    with the strict flags (no warning) against generated/twddr_model.c."""
    text = page.read_text()
    section = text.split(heading, 1)[1]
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
@pytest.mark.parametrize("page, heading", [(MANUAL, "## Using the generated C in your own program"),
                                           (ROOT / "README.md", "## From C")], ids=["manual", "readme"])
def test_readme_c_example(tmp_path, page, heading):
    _, nums = _run_generated_c_example(tmp_path, 0, page, heading)
    x = np.array([0, 0, 0, 0.05, 0, 0, 0.0])
    u = np.array([0.2, 0.2, 0, 0])
    assert nums[0] == pytest.approx(model.rhs(x, u)[6], abs=1e-4)
    assert nums[1] == pytest.approx(model.wheel_loads(x, u)[0], abs=1e-3)
    assert nums[2] == pytest.approx(model.rk4_step(x, u, h=1e-3, n_steps=10, use_c=False)[3], abs=1e-5)


def test_readme_python_example(tmp_path, monkeypatch, capsys):
    """The manual's Python example (the model's functions) runs as printed, on a parameter file
    with two keys."""
    section = MANUAL.read_text().split("## Using the model from Python", 1)[1]
    code = re.search(r"```python\n(.*?)```", section, re.S).group(1)
    (tmp_path / "my_robot.toml").write_text("m = 3.0\nL = 0.35\n")
    monkeypatch.chdir(tmp_path)
    exec(compile(code, str(MANUAL), "exec"), {})
    out = capsys.readouterr().out
    assert "alpha_dot" in out and "nan" not in out


def test_front_page_python_example(tmp_path, monkeypatch, capsys):
    """README.md's example of the top-level API runs as printed, as a script (its study under
    ``__main__``), on a parameter file with two keys; it prints the state labels, 7.3a's end,
    the robot's verdict and the study's rate with its interval."""
    section = (ROOT / "README.md").read_text().split("## From Python", 1)[1]
    code = re.search(r"```python\n(.*?)```", section, re.S).group(1)
    assert len(code.strip().splitlines()) <= 20
    (tmp_path / "my_robot.toml").write_text("m = 3.0\nL = 0.35\n")
    monkeypatch.chdir(tmp_path)
    exec(compile(code, "README.md", "exec"), {"__name__": "__main__"})
    out = capsys.readouterr().out.splitlines()
    assert "alpha_dot" in out[0] and "upright" in out[1]
    assert out[2] in ("True", "False")
    rate, _, interval = out[3].partition(" ")
    assert 0.0 <= float(rate) <= 1.0 and interval.startswith("[")


def test_every_relative_link_of_the_readme_and_the_manual_exists():
    """A link to a file of the repository (README.md, docs/*.md) names one that exists."""
    missing = []
    for page in [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))]:
        for target in re.findall(r"\]\(([^)\s]+)\)", page.read_text()):
            path = target.split("#", 1)[0]
            if path and not re.match(r"[a-z]+:", path) and not (page.parent / path).exists():
                missing.append(f"{page.relative_to(ROOT)}: {target}")
    assert not missing, missing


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

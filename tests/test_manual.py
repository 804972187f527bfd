"""The manual's Python examples run as printed.

Which blocks run (the convention of docs/*.md, index.md and getting-started.md included):

- a block fenced ```` ```python ```` runs in the fast tier: it must take at most a few seconds;
- a block fenced ```` ```python slow ```` runs in the slow tier only (marked ``slow``: ``make
  test-all``, ``pytest --runslow``), for an example that takes longer (a gain design);
- any other fence is not run here: ```` ```pycon ```` for an interactive transcript that is
  shown, not run, ```` ```text ````, ```` ```sh ````, ```` ```c ```` (the C examples compile in
  tests/test_readme.py), or a bare ```` ``` ````.

Each block runs on its own, in a fresh namespace, as a script (``__name__ == "__main__"``, so a
study's worker processes start as they do from a user's script), in a temporary working
directory that holds what the examples load: ``my_robot.toml`` (two keys, as in
tests/test_readme.py) and ``src`` (a link to the repository's, for an example that names a
shipped file by its path from the repository's root, as a reader of the manual in a clone
runs it). A test's id is the page and the block's index among the page's Python blocks
(``motors.md-0``). A block passes when it raises nothing and prints no ``nan``.
"""

import re
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
DOCS = ROOT / "docs"

#: A fenced block at the start of a line: its info string and its text.
FENCE = re.compile(r"^```([^\n`]*)\n(.*?)^```[ \t]*$", re.S | re.M)
#: The info strings of the blocks this file runs (fast tier, slow tier).
RUN, RUN_SLOW = "python", "python slow"


def _blocks():
    """(page, index among its Python blocks, code, slow) for every block that runs."""
    out = []
    for page in sorted(DOCS.glob("*.md")):
        index = 0
        for info, code in FENCE.findall(page.read_text(encoding="utf-8")):
            info = info.strip()
            if info in (RUN, RUN_SLOW):
                out.append((page, index, code, info == RUN_SLOW))
                index += 1
    return out


BLOCKS = _blocks()


def test_the_manual_has_python_examples():
    """The extraction finds the examples (getting-started.md's first session among them)."""
    pages = {page.name for page, *_ in BLOCKS}
    assert {"getting-started.md", "python-and-c.md", "motors.md"} <= pages


def test_every_python_fence_follows_the_convention():
    """A fence that names Python is ``python`` (runs), ``python slow`` (runs in the slow tier) or
    ``pycon`` (shown, not run): a misspelt one would silently not run."""
    odd = []
    for page in sorted(DOCS.glob("*.md")):
        for info, _ in FENCE.findall(page.read_text(encoding="utf-8")):
            info = info.strip()
            if info.startswith(("python", "py")) and info not in (RUN, RUN_SLOW, "pycon"):
                odd.append(f"{page.name}: ```{info}")
    assert not odd, odd


@pytest.mark.parametrize(
    "page, code",
    [pytest.param(page, code, id=f"{page.name}-{index}", marks=[pytest.mark.slow] if slow else [])
     for page, index, code, slow in BLOCKS])
def test_manual_python_example(page, code, tmp_path, monkeypatch, capsys):
    (tmp_path / "my_robot.toml").write_text("m = 3.0\nL = 0.35\n")
    (tmp_path / "src").symlink_to(ROOT / "src", target_is_directory=True)
    monkeypatch.chdir(tmp_path)
    exec(compile(code, str(page.relative_to(ROOT)), "exec"), {"__name__": "__main__"})
    out = capsys.readouterr().out
    assert not re.search(r"\bnan\b", out), out

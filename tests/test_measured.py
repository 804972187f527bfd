"""The README's measured table is what fresh runs give (python -m twddr_gen.measured)."""

from __future__ import annotations

from pathlib import Path

import pytest

from twddr_gen.config.profiles import BUILTIN_PROFILES
from twddr_gen.measured import BEGIN, END, closed_loop_rows, closed_loop_table, main, replace_block

README = Path(__file__).resolve().parents[1] / "README.md"


def test_readme_table_comes_from_the_runs():
    """Rerun both profiles' Section 7 (seed 0, about 3 s with the C fast path) and compare
    the table cell by cell with the README's: a figure the code no longer gives fails here."""
    text = README.read_text(encoding="utf-8")
    block = text.split(BEGIN, 1)[1].split(END, 1)[0].strip().splitlines()
    fresh = closed_loop_table({name: closed_loop_rows(name) for name in BUILTIN_PROFILES})
    assert block == fresh, "README.md's measured table is stale: run python -m twddr_gen.measured"


def test_replace_block_needs_the_markers(tmp_path, capsys):
    assert replace_block(f"a\n{BEGIN}\nold\n{END}\nb\n", ["new"]) == f"a\n{BEGIN}\nnew\n{END}\nb\n"
    f = tmp_path / "R.md"
    f.write_text("no markers\n")
    assert main(["--readme", str(f)]) == 2
    err = capsys.readouterr().err
    assert len(err.strip().splitlines()) == 1 and "marker" in err
    assert f.read_text() == "no markers\n"


@pytest.mark.parametrize("stale", [True, False])
def test_check_mode_writes_nothing(tmp_path, stale, capsys):
    f = tmp_path / "R.md"
    text = README.read_text(encoding="utf-8")
    if stale:
        text = text.replace("| 7.1 | recommended | upright |", "| 7.1 | recommended | FELL |")
    f.write_text(text)
    assert main(["--readme", str(f), "--check"]) == (1 if stale else 0)
    assert f.read_text() == text

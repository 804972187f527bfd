"""The manual's measured tables (docs/simulation.md) are what fresh runs give (python -m tools.measured)."""

from __future__ import annotations

from pathlib import Path

import pytest

from tools.measured import main, markers, measured_blocks, replace_block

README = Path(__file__).resolve().parents[1] / "docs" / "simulation.md"  # the page with the tables


def test_readme_tables_come_from_the_runs():
    """Rerun both profiles' Section 7 (seed 0) and the recommended profile's limits map
    (about 6 s with the C fast path) and compare each table line by line with the
    README's: a figure the code no longer gives fails here."""
    text = README.read_text(encoding="utf-8")
    for name, fresh in measured_blocks().items():
        begin, end = markers(name)
        block = text.split(begin, 1)[1].split(end, 1)[0].strip().splitlines()
        assert block == fresh, f"docs/simulation.md's {name} table is stale: run python -m tools.measured"


def test_replace_block_needs_the_markers(tmp_path, capsys):
    begin, end = markers("x")
    assert replace_block(f"a\n{begin}\nold\n{end}\nb\n", "x", ["new"]) == f"a\n{begin}\nnew\n{end}\nb\n"
    f = tmp_path / "R.md"
    f.write_text("no markers\n")
    assert main(["--readme", str(f)]) == 2
    err = capsys.readouterr().err
    assert len(err.strip().splitlines()) == 1 and "marker" in err
    assert f.read_text() == "no markers\n"


@pytest.mark.parametrize("stale", [True, False])
def test_check_mode_writes_nothing(tmp_path, stale, monkeypatch):
    import tools.measured as measured

    blocks = {"closed-loop": ["| a |"], "limits-map": ["| b |"]}
    monkeypatch.setattr(measured, "measured_blocks", lambda: blocks)  # the runs are tested above
    text = "intro\n"
    for name, lines in blocks.items():
        begin, end = markers(name)
        text += f"{begin}\n{'| old |' if stale else lines[0]}\n{end}\n"
    f = tmp_path / "R.md"
    f.write_text(text)
    assert main(["--readme", str(f), "--check"]) == (1 if stale else 0)
    assert f.read_text() == text
    assert main(["--readme", str(f)]) == 0
    assert "| old |" not in f.read_text() and "| a |" in f.read_text()

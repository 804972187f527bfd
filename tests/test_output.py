"""Atomic output folders, src/twddr_gen/core/output.py, and the commands that use it.

A failure half-way leaves the old folder exactly as it was and no temporary folder; a
success replaces it (keeping the old folder's other entries only when asked); bad
destinations are refused before anything is written.
"""

from __future__ import annotations

import os
from pathlib import Path

import pytest

from twddr_gen.core.output import OutputError, check_output_folder, output_folder


def _tree(root: Path) -> dict[str, str]:
    return {str(p.relative_to(root)): (p.read_text() if p.is_file() else "/")
            for p in sorted(root.rglob("*"))}


def _old(tmp_path: Path) -> Path:
    out = tmp_path / "out"
    (out / "sub").mkdir(parents=True)
    (out / "a.txt").write_text("old a")
    (out / "sub" / "b.txt").write_text("old b")
    (out / "mine.txt").write_text("a user's file")
    return out


def test_failure_half_way_leaves_the_old_folder_and_no_temporary(tmp_path: Path) -> None:
    out = _old(tmp_path)
    before = _tree(out)
    with pytest.raises(RuntimeError, match="disk on fire"):
        with output_folder(out, keep_others=True) as tmp:
            assert tmp.parent == out.parent and tmp != out
            (tmp / "a.txt").write_text("new a")  # half of the output
            raise RuntimeError("disk on fire")
    assert _tree(out) == before
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out"]


def test_interrupt_leaves_the_old_folder(tmp_path: Path) -> None:
    out = _old(tmp_path)
    before = _tree(out)
    with pytest.raises(KeyboardInterrupt):
        with output_folder(out) as tmp:
            (tmp / "a.txt").write_text("new a")
            raise KeyboardInterrupt
    assert _tree(out) == before and sorted(p.name for p in tmp_path.iterdir()) == ["out"]


def test_success_replaces_the_folder(tmp_path: Path) -> None:
    out = _old(tmp_path)
    with output_folder(out) as tmp:
        (tmp / "a.txt").write_text("new a")
        (tmp / "c.txt").write_text("new c")
        assert (out / "a.txt").read_text() == "old a"  # nothing visible before the end
    assert _tree(out) == {"a.txt": "new a", "c.txt": "new c"}
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out"]


def test_success_keeping_the_other_entries(tmp_path: Path) -> None:
    out = _old(tmp_path)
    with output_folder(out, keep_others=True) as tmp:
        (tmp / "a.txt").write_text("new a")
    assert _tree(out) == {"a.txt": "new a", "mine.txt": "a user's file", "sub": "/", "sub/b.txt": "old b"}
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out"]


def test_a_new_folder_and_its_parents_are_created(tmp_path: Path) -> None:
    out = tmp_path / "x" / "y" / "out"
    with output_folder(out) as tmp:
        (tmp / "f").write_text("1")
    assert (out / "f").read_text() == "1"
    assert oct(out.stat().st_mode & 0o777) == oct(0o777 & ~_umask())  # not mkdtemp's 0700


def _umask() -> int:
    u = os.umask(0)
    os.umask(u)
    return u


def test_nested_folders(tmp_path: Path) -> None:
    """report's pattern: the profile folders are themselves written atomically inside."""
    out = tmp_path / "out"
    with output_folder(out) as tmp:
        with output_folder(tmp / "paper") as inner:
            (inner / "m.json").write_text("{}")
        (tmp / "metrics.md").write_text("#")
    assert _tree(out) == {"metrics.md": "#", "paper": "/", "paper/m.json": "{}"}


def test_bad_destinations_are_refused_before_writing(tmp_path: Path, monkeypatch) -> None:
    f = tmp_path / "file"
    f.write_text("x")
    for bad, needle in ((f, "is not a directory"), (f / "out", "is not a directory"),
                        (tmp_path, "current directory"), (tmp_path.parent, "current directory")):
        monkeypatch.chdir(tmp_path)
        with pytest.raises(OutputError, match=needle):
            check_output_folder(bad)
        with pytest.raises(OutputError, match=needle):
            with output_folder(bad):
                pytest.fail("the block must not run")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["file"]
    assert isinstance(OutputError("x"), OSError) and isinstance(OutputError("x"), ValueError)

"""Write an output folder all at once: a temporary sibling folder renamed into place.

Every command that writes a folder (``python -m twddr_gen.simulate``, ``.tune``,
``.report``, ``.simulate.limits_map``) goes through :func:`output_folder`::

    with output_folder("out/paper") as tmp:
        (tmp / "metrics.json").write_text(...)
        ...                                   # everything the command writes
    # here out/paper holds the new files, all of them

The caller writes into ``tmp``, a fresh folder beside the destination (same parent, so
on the same file system and the final step is a rename). When the ``with`` block ends
without an error, an existing destination is renamed aside, ``tmp`` is renamed to the
destination and the old folder is deleted. When the block raises (or the process is
interrupted), ``tmp`` is deleted and the destination is exactly as it was: a failure
half-way never leaves a partial result, and no temporary folder is left behind.

Foundation layer (tests/test_layers.py): the standard library only.
"""

from __future__ import annotations

import contextlib
import os
import shutil
import tempfile
from pathlib import Path
from typing import Iterator

from .errors import TwddrError

__all__ = ["OutputError", "check_output_folder", "output_folder"]

#: Prefixes of the temporary folders (hidden, beside the destination).
TMP_TAG = ".tmp-"
OLD_TAG = ".old-"


class OutputError(TwddrError, OSError, ValueError):
    """The destination cannot be written as a folder; the message is one line with the fix.

    An :class:`OSError` (a file-system problem) and a :class:`ValueError` (bad input), as
    :class:`io.UnsupportedOperation` is.
    """


def check_output_folder(dest: str | Path) -> Path:
    """Raise :class:`OutputError` if ``dest`` cannot become an output folder; return it as a Path.

    It cannot when it exists and is not a folder, when its parent exists and is not a
    folder, or when it is (or holds) the current directory, which replacing it would
    delete. The commands call this before their runs, so bad ``--out`` costs nothing.
    """
    dest = Path(dest)
    if dest.exists() and not dest.is_dir():
        raise OutputError(f"{dest} exists and is not a directory; give a directory")
    for up in dest.parents:
        if up.exists():
            if not up.is_dir():
                raise OutputError(f"{dest}: {up} is not a directory")
            break
    here = Path.cwd().resolve()
    target = dest.resolve()
    if target == here or target in here.parents:
        raise OutputError(f"{dest} is the current directory or holds it; give a folder of its own, e.g. out/")
    _check_writable(dest)
    return dest


def _check_writable(dest: Path) -> None:
    """Raise :class:`OutputError` unless a folder can be made where :func:`output_folder` makes its own.

    The temporary folder goes beside ``dest`` (in its parent, created if missing): a probe
    folder is made and removed in the nearest existing one of the parent and its ancestors.
    A read-only file system or folder, a folder of another user, ``/proc`` fail here, before
    any work (a full disk can only fail on the write itself).
    """
    base = dest.parent
    while not base.exists() and base != base.parent:
        base = base.parent
    try:
        probe = tempfile.mkdtemp(prefix=".twddr-probe-", dir=base)
    except OSError as exc:
        raise OutputError(f"{dest}: cannot write in {base} ({exc.strerror or type(exc).__name__}); give a folder "
                          "you may write") from None
    try:
        os.rmdir(probe)
    except OSError:  # pragma: no cover - made a moment ago
        pass


def _carry_over(old: Path, new: Path) -> None:
    """Put into ``new`` every entry of ``old`` that ``new`` lacks (hard links; copies if need be).

    ``old`` is only read. Files are hard-linked (the same file system, so no data is
    copied), folders are recreated; a file system without hard links gets copies.
    """

    def link_or_copy(src: str, dst: str) -> None:
        try:
            os.link(src, dst)
        except OSError:
            shutil.copy2(src, dst)

    for entry in sorted(old.iterdir()):
        target = new / entry.name
        if target.exists() or target.is_symlink():
            continue
        if entry.is_dir() and not entry.is_symlink():
            shutil.copytree(entry, target, symlinks=True, copy_function=link_or_copy)
        elif entry.is_symlink():
            os.symlink(os.readlink(entry), target)
        else:
            link_or_copy(str(entry), str(target))


@contextlib.contextmanager
def output_folder(dest: str | Path, *, keep_others: bool = False) -> Iterator[Path]:
    """Context manager: a temporary folder that becomes ``dest`` when the block succeeds.

    Parameters
    ----------
    dest : path
        The output folder. Its parent is created if missing. An existing ``dest`` is
        replaced only after the block has finished without an error.
    keep_others : bool
        ``False``: ``dest`` becomes exactly what the block wrote. ``True``: entries of the
        existing ``dest`` that the block did not write are kept (carried into the new
        folder before the swap, so a failure still leaves the old folder untouched); a
        command whose folder is shared (``out/`` holds ``report``'s and ``tune``'s
        results) uses this.

    Yields
    ------
    Path
        The temporary folder to write into (``.<name>.tmp-XXXXXX`` beside ``dest``).

    Raises
    ------
    OutputError
        ``dest`` cannot be an output folder (:func:`check_output_folder`); raised before
        anything is written.

    Notes
    -----
    The swap is two renames, ``dest -> .<name>.old-XXXXXX`` and ``tmp -> dest``; if the
    second fails the first is undone. Between them (a few microseconds) ``dest`` does not
    exist; a reader never sees a half-written folder.
    """
    dest = check_output_folder(dest)
    parent = dest.parent
    parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix=f".{dest.name}{TMP_TAG}", dir=parent))
    try:
        umask = os.umask(0)
        os.umask(umask)
        os.chmod(tmp, 0o777 & ~umask)  # mkdtemp makes it 0700; a folder made by mkdir would not be
        yield tmp
        if dest.exists():
            if keep_others:
                _carry_over(dest, tmp)
            old = Path(tempfile.mkdtemp(prefix=f".{dest.name}{OLD_TAG}", dir=parent))
            os.replace(dest, old)  # replaces the empty placeholder
            try:
                os.replace(tmp, dest)
            except BaseException:
                os.replace(old, dest)
                raise
            shutil.rmtree(old, ignore_errors=True)
        else:
            os.replace(tmp, dest)
    finally:
        if tmp.exists():
            shutil.rmtree(tmp, ignore_errors=True)

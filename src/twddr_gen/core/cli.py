"""What every command line of the package shares: bad input is one line and exit code 2.

``argparse`` prints a usage block and exits by itself on a usage error; :class:`Parser`
raises :class:`UsageError` instead, so that each CLI reports it like any other bad input
through :func:`fail`, in one line and before anything is written.

:func:`command` is the one guard every command's ``main`` wears: whatever a user's input
or environment makes go wrong ends in one line on stderr and exit 2 (the toolkit's own
errors, an ``OSError`` writing the output, a ``ValueError`` or ``OverflowError`` from the
user's numbers), and Ctrl-C in one line and exit 130. The output folders are written all
at once (:mod:`twddr_gen.core.output`), so either way nothing is left half-written.
"""

from __future__ import annotations

import argparse
import contextlib
import functools
import signal
import sys
import threading
import warnings
from typing import Callable, Iterator, NoReturn, Protocol, Sequence

from .errors import TwddrError

__all__ = ["EXIT_BAD_INPUT", "EXIT_INTERRUPTED", "Parser", "UsageError", "command", "fail", "one_line",
           "children_deaf_to_ctrl_c"]

EXIT_BAD_INPUT = 2
#: Ctrl-C: 128 + SIGINT, as a shell reports it.
EXIT_INTERRUPTED = 130



class Main(Protocol):
    """A command's entry point: ``main(argv=None) -> exit code`` (``None``: ``sys.argv[1:]``)."""

    def __call__(self, argv: Sequence[str] | None = None) -> int: ...


class UsageError(TwddrError):
    """A command-line usage error (unknown option, missing value)."""


class Parser(argparse.ArgumentParser):
    """An ``ArgumentParser`` whose errors raise :class:`UsageError`."""

    def error(self, message: str) -> NoReturn:
        raise UsageError(message)


def one_line(text: object) -> str:
    """``text`` on one line: line breaks and runs of blanks become one space."""
    return " ".join(str(text).split())


def fail(prog: str, message: str) -> int:
    """Print ``prog: error: message`` on stderr (one line); return the bad-input exit code (2)."""
    print(f"{prog}: error: {one_line(message)}", file=sys.stderr)
    return EXIT_BAD_INPUT


def _os_message(exc: OSError) -> str:
    where = exc.filename if exc.filename is not None else "the output"
    why = exc.strerror or type(exc).__name__
    return (f"{where}: cannot write ({why}); give --out a folder you may write, on a disk with space, "
            "and check the paths given")


@contextlib.contextmanager
def children_deaf_to_ctrl_c() -> Iterator[None]:
    """Within the block (in the main thread), SIGINT is ignored.

    A process started inside keeps ignoring it: an ignored signal stays ignored through
    ``exec``, and Python installs its KeyboardInterrupt handler only over the default one (a
    blocked mask would not do: the spawn of a process clears it). Worker processes started so
    print no traceback of their own on Ctrl-C; the command reports it once and closes them. A
    Ctrl-C during the block itself is not seen: keep the block to the processes' start.
    """
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    previous = signal.signal(signal.SIGINT, signal.SIG_IGN)
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, previous)


def command(prog: str) -> Callable[[Callable[..., int]], Main]:
    """Decorator: the guard of a command's ``main(argv) -> exit code`` (module docstring).

    ``prog`` is the command as a user types it (``python -m twddr_gen.simulate``); each
    line starts with it. Under ``--quiet`` NumPy's run-time warnings (overflow in a
    robot's huge numbers) are not printed either.
    """

    def wrap(main: Callable[..., int]) -> Main:
        @functools.wraps(main)
        def guarded(argv: Sequence[str] | None = None) -> int:
            args = list(sys.argv[1:] if argv is None else argv)
            with warnings.catch_warnings():
                if "--quiet" in args:
                    warnings.simplefilter("ignore", RuntimeWarning)
                try:
                    return main(argv)
                except KeyboardInterrupt:
                    print(f"{prog}: interrupted; nothing written", file=sys.stderr)
                    return EXIT_INTERRUPTED
                except TwddrError as exc:  # the toolkit's every user-facing error (core.errors)
                    return fail(prog, str(exc))
                except OSError as exc:  # writing the output (reading an input is a TwddrError)
                    return fail(prog, _os_message(exc))
                except MemoryError:
                    return fail(prog, "out of memory; give shorter runs, a longer sample time or fewer runs")
                except (OverflowError, FloatingPointError, ValueError) as exc:  # the user's numbers
                    return fail(prog, f"{exc or type(exc).__name__}; check the numbers of the files and options "
                                "given (a value too large or out of range)")

        return guarded

    return wrap

"""What every command line of the package shares: bad input is one line and exit code 2.

``argparse`` prints a usage block and exits by itself on a usage error; :class:`Parser`
raises :class:`UsageError` instead, so that each CLI reports it like any other bad input
through :func:`fail`, in one line and before anything is written.
"""

from __future__ import annotations

import argparse
import sys
from typing import NoReturn

from .errors import TwddrError

EXIT_BAD_INPUT = 2


class UsageError(TwddrError):
    """A command-line usage error (unknown option, missing value)."""


class Parser(argparse.ArgumentParser):
    """An ``ArgumentParser`` whose errors raise :class:`UsageError`."""

    def error(self, message: str) -> NoReturn:
        raise UsageError(message)


def fail(prog: str, message: str) -> int:
    """Print ``prog: error: message`` on stderr; return the bad-input exit code (2)."""
    print(f"{prog}: error: {message}", file=sys.stderr)
    return EXIT_BAD_INPUT

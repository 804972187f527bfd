"""The toolkit's one error family.

Every error that a user's input or environment can cause derives from :class:`TwddrError`:
a bad robot, profile, gain or uncertainty file, a setting out of range, a command-line
mistake, an output folder that cannot be written, a scheduler that does not answer, a loop
plant that cannot be controlled, a missing optional package, a tampered ``generated/``. Its
message is one line that names the thing and the fix; a command catches :class:`TwddrError`
once, prints the line and exits 2. Each class keeps the built-in base it had
(``ValueError``, ``OSError``, ``RuntimeError``), so code that caught those still does.

Layer ``foundation`` (tests/test_layers.py): imports nothing of the project.
"""

from __future__ import annotations

__all__ = ["TwddrError"]


class TwddrError(Exception):
    """Base of the toolkit's user-facing errors: ``str(err)`` is one line, the problem and the fix."""

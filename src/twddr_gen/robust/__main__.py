"""``python -m twddr_gen.robust``: see :mod:`twddr_gen.robust.cli`."""

from __future__ import annotations

from .cli import main

if __name__ == "__main__":  # LocalCluster spawns its workers: the guard is required
    raise SystemExit(main())

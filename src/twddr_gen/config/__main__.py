"""``python -m twddr_gen.config``: print the documentation of every file setting (markdown)."""

from __future__ import annotations

import sys

from .docs import main

if __name__ == "__main__":
    sys.exit(main())

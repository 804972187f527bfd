"""``python -m twddr_gen.config``: print the documentation of every file setting (markdown)."""

from __future__ import annotations

from .docs import configuration_markdown

if __name__ == "__main__":
    print(configuration_markdown(), end="")

"""Sphinx configuration of the manual: the pages are docs/*.md (MyST Markdown), the API
reference (api.md) is autodoc over the installed package. `make docs` builds it with
``-W --keep-going``: every warning fails the build, broken cross-references included."""

from __future__ import annotations

# The package as installed (make venv: editable, so this checkout's src/).
import twddr_gen

project = "twddr-gen"
author = "twddr-gen contributors"
copyright = "twddr-gen contributors"
release = twddr_gen.__version__
version = ".".join(release.split(".")[:2])

extensions = [
    "myst_parser",
    "sphinx.ext.autodoc",
    "sphinx.ext.napoleon",
    "sphinx.ext.viewcode",
]

source_suffix = {".md": "markdown"}
root_doc = "index"
# Only the pages: not the build, not conf.py, not make docs' temporary file or hidden files.
exclude_patterns = ["_build", "**/.*", "figures"]

# Warnings are errors (-W) and none is suppressed: a broken link between pages, to an anchor
# or to an object fails the build.
suppress_warnings: list[str] = []

# MyST: `[text](page.md#anchor)` resolves to the headings of levels 1-3 (GitHub's slugs), as
# the Markdown renders on the forge.
myst_heading_anchors = 3

# autodoc and napoleon (the docstrings are NumPy style: "Parameters", "Example" sections).
autodoc_member_order = "bysource"
autodoc_typehints = "signature"
napoleon_google_docstring = False
napoleon_numpy_docstring = True
napoleon_use_rtype = False

html_theme = "alabaster"
html_title = f"twddr-gen {release}"
html_static_path: list[str] = []

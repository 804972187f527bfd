"""Layer ``core`` (the foundation): what every other layer may use, importing nothing of theirs.

- :mod:`.errors`  :class:`~.errors.TwddrError`, the base of every user-facing error
- :mod:`.schema`  the declaration vocabulary of settings tables (``setting``, ``section``, ``check``)
- :mod:`.cli`     the commands' argument parser and one-line failure (exit 2)
- :mod:`.output`  output folders written atomically
"""

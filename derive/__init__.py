"""SymPy derivation of the two-wheeled differential-drive robot (paper Sections 2-4).

Never imported by the runtime. ``python -m derive`` (``make derive``) runs the stages in
order and writes ``generated/``; see ``derive/__main__.py``.
"""

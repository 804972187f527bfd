"""twddr-gen: the two-wheeled differential-drive robot of Moritz, Musa and Wejinya.

Derived equations of motion (``derive/`` -> ``generated/``), loaded by
:mod:`twddr_gen.model`; parameters in :mod:`twddr_gen.params`. Importing the package
imports nothing heavy; import the submodules you need.
"""

__version__ = "0.1.0"

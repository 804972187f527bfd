"""Developer tools, outside the installed package: benchmarks, the writer of the manual's
measured tables, the host-steal meter. Run from the repository root (``python -m tools.NAME``);
the Makefile's bench, bench-robust and figures targets do.
"""

"""The suite's two tiers, and what a failure log needs to say about the machine.

Tiers
-----
``slow`` marks a test that takes long for a reason (a whole robust gain design, every
Section 7 run at full length, a derivation under several hash seeds). Each has a fast
sibling in the default tier where one is possible (a fixed-point check of the shipped
gains, the same runs over a prefix, one hash seed).

- ``pytest`` / ``make test``: the fast tier, slow tests left out (deselected, counted in
  the summary);
- ``pytest --runslow`` / ``make test-all``: everything (what CI runs);
- ``pytest -m slow``: the slow tier alone (``-m`` given explicitly selects by itself).

The header names the CPU features NumPy dispatches to: the machines of this kind are not
all one CPU (with and without AVX-512), and a test that depends on which kernels ran must
say so in its log.
"""

from __future__ import annotations

import os

import pytest


def pytest_addoption(parser: pytest.Parser) -> None:
    parser.addoption("--runslow", action="store_true", default=False,
                     help="run the slow tier too (tests marked slow): what `make test-all` and CI run")


def pytest_configure(config: pytest.Config) -> None:
    config.addinivalue_line(
        "markers", "slow: a long test (a whole design, full-length runs); left out unless --runslow or -m slow")


def pytest_report_header(config: pytest.Config) -> list[str]:
    try:
        from numpy._core._multiarray_umath import __cpu_dispatch__, __cpu_features__
        avx512 = sorted(k for k, v in __cpu_features__.items() if v and k.startswith("AVX512"))
        dispatch = " ".join(__cpu_dispatch__)
    except ImportError:  # another NumPy layout: the header is informative only
        avx512, dispatch = [], "unknown"
    tier = "fast and slow (--runslow)" if config.getoption("--runslow") else "fast (slow tests left out; --runslow runs them)"
    return [f"tiers: {tier}",
            f"cpu: AVX-512 {'present: ' + ' '.join(avx512) if avx512 else 'absent'}; NumPy dispatches {dispatch}; "
            f"NPY_DISABLE_CPU_FEATURES={os.environ.get('NPY_DISABLE_CPU_FEATURES', '')!r} "
            f"OPENBLAS_CORETYPE={os.environ.get('OPENBLAS_CORETYPE', '')!r}"]


def pytest_sessionstart(session: pytest.Session) -> None:
    """The header's lines also under ``-q`` (which hides the header), and the order's seed, so that
    a failure in a shuffled run can be replayed: ``pytest --randomly-seed=N``."""
    config = session.config
    reporter = config.pluginmanager.get_plugin("terminalreporter")
    if reporter is None or hasattr(config, "workerinput") or config.get_verbosity() >= 0:
        return  # an xdist worker, or the header is shown anyway
    for line in pytest_report_header(config):
        reporter.write_line(line)
    seed = getattr(config.option, "randomly_seed", None)
    if seed is not None and config.pluginmanager.has_plugin("randomly"):
        reporter.write_line(f"order shuffled by pytest-randomly, seed {seed} (replay: --randomly-seed={seed})")


def pytest_collection_modifyitems(config: pytest.Config, items: list[pytest.Item]) -> None:
    if config.getoption("--runslow") or config.getoption("-m"):
        return  # everything, or the user's own marker expression
    slow = [item for item in items if item.get_closest_marker("slow") is not None]
    if slow:
        keep = [item for item in items if item.get_closest_marker("slow") is None]
        config.hook.pytest_deselected(items=slow)
        items[:] = keep

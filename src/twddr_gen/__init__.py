"""twddr-gen: the two-wheeled differential-drive robot of Moritz, Musa and Wejinya.

Derived equations of motion (``derive/`` -> ``generated/``), loaded by
:mod:`twddr_gen.model`; parameters in :mod:`twddr_gen.params`. The names a user needs most
are here, loaded on first use (PEP 562), so ``import twddr_gen`` imports nothing heavy:

- parameters and profiles: :func:`load_params`, :func:`load_profile`;
- the model as python-control systems: :func:`nonlinear_system`, :func:`linear_system`,
  :func:`motor_system`; the IMU it carries: :func:`imu_readings`;
- the toolkit's jobs (:mod:`twddr_gen.api`): :func:`run` (one Section 7 scenario),
  :func:`study` (a robustness study), :func:`design` (a gain design);
- :class:`TwddrError`, the base of every error a user's input can cause (one line, the fix).

Example
-------
>>> import twddr_gen
>>> sys = twddr_gen.linear_system()
>>> list(sys.state_labels)
['x', 'y', 'theta', 'alpha', 'v', 'theta_dot', 'alpha_dot']
"""

from __future__ import annotations

import importlib
from typing import Any

__version__ = "0.1.0"

#: Each lazily exported name and the module that defines it.
_EXPORTS: dict[str, str] = {
    "load_params": "twddr_gen.params",
    "load_profile": "twddr_gen.config.profiles",
    "nonlinear_system": "twddr_gen.model",
    "linear_system": "twddr_gen.model",
    "motor_system": "twddr_gen.model",
    "imu_readings": "twddr_gen.model",
    "RunResult": "twddr_gen.api",
    "run": "twddr_gen.api",
    "study": "twddr_gen.api",
    "design": "twddr_gen.api",
    "TwddrError": "twddr_gen.core.errors",
}

__all__ = ["__version__", *_EXPORTS]


def __getattr__(name: str) -> Any:
    """Load an exported name from its module on first use (PEP 562)."""
    module = _EXPORTS.get(name)
    if module is None:
        raise AttributeError(f"module 'twddr_gen' has no attribute {name!r}")
    value = getattr(importlib.import_module(module), name)
    globals()[name] = value  # later lookups skip this function
    return value


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(_EXPORTS))

r"""A gain set that stabilizes every loop of the cascade on this model: for tests and timing.

Table 1's velocity and yaw-rate gains do not stabilize the derived model (see
:mod:`twddr_gen.simulate.diagnostics` and metrics.md), so the tests of the closed loop
and the speed benchmark need another set. This one keeps Table 1's pitch PID (which is
stable, sampled at 1 ms too) and replaces the two outer loops by small PIs picked from
the linear loops with python-control (``tests/test_sim_engine.py`` checks the
continuous closed-loop poles):

* velocity: (K_P, K_I, K_D) = (0.05, 0.01, 0). The plant ``v/alpha_ref`` (pitch loop
  closed) has a right-half-plane zero at +4.17 rad/s, so the loop must stay well below
  it; slowest closed-loop pole -0.26 1/s.
* yaw rate: (1, 50, 0) on ``theta_dot/phi = 80.3/(s + 240.9)``: poles -308 and -13 1/s,
  no derivative (Table 1's K_D = 1 puts a pole near -1.7e4 1/s, which a 1 kHz loop
  cannot realise).

It is *not* the project's recommended design: that comes from the tuner
(``python -m twddr_gen.tune``, ``--gains out/tune/gains.toml``).
"""

from __future__ import annotations

from twddr_gen.config.gains import TABLE1
from twddr_gen.controllers.cascade import LoopGains
from twddr_gen.controllers.pid import PIDGains

__all__ = ["EXAMPLE_GAINS"]

#: Table 1 pitch, small PI velocity and yaw-rate loops (module docstring).
EXAMPLE_GAINS = LoopGains(
    pitch=TABLE1.pitch,
    velocity=PIDGains(0.05, 0.01, 0.0),
    yaw_rate=PIDGains(1.0, 50.0, 0.0),
)

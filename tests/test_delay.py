"""The computation delay (issue 12 item 3): a command computed from the samples at t_k acts at
t_k + n T_s, exactly, on both plants' loops and through the motor driver."""

from __future__ import annotations

import numpy as np
import pytest

from twddr_gen.config.profiles import load_profile
from twddr_gen.controllers.cascade import Cascade
from twddr_gen.controllers.delay import CommandDelay
from twddr_gen.core.schema import SettingError
from twddr_gen.closedloop.disturbances import ImpulseTrain
from twddr_gen.closedloop.engine import RunSpec, simulate, state_vector
from twddr_gen.closedloop.scenarios import build_scenario, run_scenario

S = load_profile("recommended").settings


def test_pipeline_returns_the_command_n_calls_late():
    d = CommandDelay(3)
    out = [d((float(k), -float(k))) for k in range(6)]
    assert out == [(0.0, 0.0)] * 3 + [(0.0, -0.0), (1.0, -1.0), (2.0, -2.0)]
    assert CommandDelay(0)((5.0, 6.0)) == (5.0, 6.0)
    with pytest.raises(ValueError, match="samples"):
        CommandDelay(-1)


@pytest.mark.parametrize("n", [1, 3])
def test_the_applied_torque_is_the_command_computed_n_samples_before(n):
    """A 2 s run from a lean with pushes: a fresh cascade stepped on the run's own recorded
    states computes command k; the run applied it at sample k + n (exactly), zeros before."""
    x0 = state_vector(alpha=0.05)
    push = ImpulseTrain(period_s=0.5, width_s=0.02, first_pulse_s=0.1, amplitudes=(20.0, -15.0, 10.0, -5.0))

    def cascade():
        return Cascade(S.gains, S.actuator, S.sample_time_s)

    tr = simulate(RunSpec(cascade(), 2.0, x0=x0, force=push, delay_samples=n))
    assert not tr.fell
    c = cascade()
    c.reset(alpha=tr["alpha"][0], v=tr["v"][0], theta_dot=tr["theta_dot"][0])
    computed = np.array([c.update(0.0, 0.0, tr["alpha"][k], tr["v"][k], tr["theta_dot"][k])
                         for k in range(len(tr.inputs))])
    applied = tr.inputs[:, :2]
    assert np.array_equal(applied[:n], np.zeros((n, 2)))
    assert np.array_equal(applied[n:], computed[:-n])


def test_a_profile_sets_the_delay_and_it_changes_the_run():
    """[simulation] delay_samples reaches the loop through run_scenario: 7.1 with a 2-sample
    delay differs from the undelayed run (and stays upright); bad values give one line."""
    sc = build_scenario("7.1", S)
    a = run_scenario(sc, S)
    b = run_scenario(sc, S.replace(delay_samples=2))
    assert not b.fell and not np.array_equal(a.inputs[:, :2], b.inputs[:, :2])
    with pytest.raises(SettingError) as err:
        S.replace(delay_samples=-1)
    assert "delay_samples" in str(err.value) and "\n" not in str(err.value)

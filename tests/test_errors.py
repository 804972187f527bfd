"""One error family (twddr_gen.core.errors): every user-facing error is a TwddrError and keeps its
built-in base, so one ``except`` catches them all and older ``except ValueError`` still does."""

from __future__ import annotations

import pytest

import twddr_gen
from twddr_gen.core import errors
from twddr_gen.core.cli import UsageError
from twddr_gen.core.output import OutputError
from twddr_gen.config.gains import GainsError
from twddr_gen.config.profiles import ProfileError, load_profile
from twddr_gen.config.uncertainty import UncertaintyError
from twddr_gen.linear.pid import LoopPlantError
from twddr_gen.model import ModelIntegrityError
from twddr_gen.params import ParamsError, load_params
from twddr_gen.robust.execute import SchedulerError
from twddr_gen.core.schema import SettingError
from twddr_gen.closedloop.contact import MujocoMissingError

FAMILY = [(UsageError, Exception), (OutputError, OSError), (OutputError, ValueError), (GainsError, ValueError),
          (ProfileError, ValueError), (UncertaintyError, ValueError), (LoopPlantError, ValueError),
          (ModelIntegrityError, RuntimeError), (ParamsError, ValueError), (SchedulerError, OSError),
          (SettingError, ValueError), (MujocoMissingError, RuntimeError)]


@pytest.mark.parametrize("cls, builtin", FAMILY, ids=[f"{c.__name__}-{b.__name__}" for c, b in FAMILY])
def test_every_user_facing_error_is_a_twddr_error_and_keeps_its_base(cls, builtin):
    assert issubclass(cls, errors.TwddrError) and issubclass(cls, builtin)
    assert twddr_gen.TwddrError is errors.TwddrError


def test_one_except_catches_a_bad_file_of_each_kind(tmp_path):
    """A bad robot file and a missing profile are both caught by ``except TwddrError``, one line each."""
    bad = tmp_path / "robot.toml"
    bad.write_text("m = -1\n")
    for call in (lambda: load_params(bad), lambda: load_profile(tmp_path / "missing.toml")):
        with pytest.raises(twddr_gen.TwddrError) as err:
            call()
        assert "\n" not in str(err.value)

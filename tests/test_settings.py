"""The settings dataclasses: frozen, each field's default and bounds in one place, one validate()."""
from __future__ import annotations

import dataclasses
import math

import pytest

from solvers import field_rules as fr
from solvers.errors import InputError, SessionError
from solvers.settings import AlignmentSettings, IKSettings, SimSettings

SETTINGS = (AlignmentSettings, IKSettings, SimSettings)


@pytest.mark.parametrize("cls", SETTINGS, ids=lambda c: c.__name__)
def test_settings_are_frozen_and_change_only_by_checked_copies(cls):
    s = cls()
    name = dataclasses.fields(cls)[0].name
    with pytest.raises(dataclasses.FrozenInstanceError):
        setattr(s, name, getattr(s, name))
    with pytest.raises(SessionError, match=f"{cls.SECTION}.no_such_field: unknown field"):
        s.with_changes(no_such_field=1)
    assert s == cls()


def test_a_settings_object_cannot_hold_a_value_its_rule_refuses():
    with pytest.raises(InputError, match=r"sim_settings.delay_ms: must be a finite number in \[0, 50\], got 100000000.0"):
        SimSettings(delay_ms=1e8)
    with pytest.raises(InputError, match=r"sim_settings.noise: must be a finite number in \[0, 100\], got -3"):
        SimSettings().with_changes(noise=-3)
    with pytest.raises(InputError, match="ik_settings.group_weights.arms"):
        IKSettings(group_weights={"arms": math.inf})
    with pytest.raises(InputError, match="alignment_settings.chair_height_m"):
        AlignmentSettings(chair_height_m=2.0)


def test_validate_normalises_and_copies_what_it_is_given():
    weights = {"head": 3}
    s = IKSettings(group_weights=weights)
    assert s.group_weights == {"head": 3.0} and isinstance(s.group_weights["head"], float)
    weights["head"] = 9.0
    assert s.group_weights["head"] == 3.0  # the settings hold their own copy
    assert SimSettings(hold_s=2).hold_s == 2.0 and isinstance(SimSettings(hold_s=2).hold_s, float)


@pytest.mark.parametrize("cls", SETTINGS, ids=lambda c: c.__name__)
def test_every_field_has_one_rule_which_says_what_it_allows(cls):
    for f in dataclasses.fields(cls):
        rule = cls.RULES[f.name]
        assert rule is f.metadata["rule"]
        assert rule.allowed()
        default = cls.default(f.name)
        assert cls.check(f.name, default) == default  # the default passes its own rule
        if isinstance(rule, fr.Number):
            lo, hi = cls.bounds(f.name)
            slo, shi = cls.slider(f.name)
            assert lo <= slo < shi <= hi


def test_bounds_are_read_from_the_field():
    assert SimSettings.bounds("delay_ms") == (0.0, 50.0)
    assert SimSettings.bounds("hold_s") == (0.0, 60.0)
    assert AlignmentSettings.bounds("chair_height_m") == (0.15, 1.2)
    assert IKSettings.bounds("group_weights") == (0.0, fr.MAX_WEIGHT)
    assert IKSettings.slider("group_weights") == (0.0, 10.0)
    assert SimSettings.rule("controller").choices == ("pd", "id")
    assert SimSettings.default("kp_scale") == {} and SimSettings.default("hold_s") == 1.0
    with pytest.raises(TypeError, match="not a number"):
        SimSettings.bounds("controller")

"""The exception hierarchy: unknown names suggest the closest known ones ("did you mean")."""

from __future__ import annotations

import pytest

import robots
from cbopt.errors import CBOptError, UnknownNameError


def test_an_unknown_group_suggests_the_close_one(panda):
    with pytest.raises(UnknownNameError) as info:
        panda.joints_of("arms")
    err = info.value
    assert str(err).startswith("unknown group or joint of panda 'arms'; did you mean 'arm'? ")
    assert "expected one of: all, arm, gripper, " in str(err)
    assert err.kind == "group or joint of panda" and err.name == "arms"
    assert err.known == (*panda.groups, *panda.joint_names)
    assert err.suggestions == ("arm",)
    assert isinstance(err, CBOptError) and isinstance(err, LookupError)
    assert str(err) == err.args[0]  # plain, not quoted as a KeyError would be


def test_several_suggestions_best_first_and_none_when_nothing_is_close():
    known = ["wrist", "elbo", "left_elbow", "elbows", "elbow", "knee"]
    err = UnknownNameError("joint", "elbw", known)
    assert err.suggestions == ("elbow", "elbows", "elbo")  # at most three, by similarity
    assert "; did you mean 'elbow', 'elbows' or 'elbo'? expected one of: wrist, elbo," in str(err)
    far = UnknownNameError("joint", "tail", ["wrist", "elbow"])
    assert far.suggestions == ()
    assert str(far) == "unknown joint 'tail'; expected one of: wrist, elbow"


def test_suggestions_ignore_case_and_look_past_the_shown_names():
    known = [f"link_{i:02d}" for i in range(40)] + ["Gripper"]
    err = UnknownNameError("frame", "gripper", known)
    assert err.suggestions == ("Gripper",)
    assert "did you mean 'Gripper'?" in str(err)
    assert str(err).endswith("link_29 …")  # the list is cut at 30, the hint is not
    assert UnknownNameError("robot", 42, ["panda"]).suggestions == ()  # type: ignore[arg-type]


def test_existing_raise_sites_suggest_too():
    with pytest.raises(UnknownNameError, match=r"'pandas'; did you mean 'panda'\?"):
        robots.load("pandas")

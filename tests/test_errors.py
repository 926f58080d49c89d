"""The exception hierarchy: unknown names suggest the closest known ones ("did you mean"), and
every error survives pickling."""

from __future__ import annotations

import pickle

import pytest

import robots
from cbopt import errors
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


def _error_classes() -> list[type[BaseException]]:
    """Every exception and warning class of cbopt.errors, and every CBOptError subclass
    defined anywhere in the library (the modules that define some imported first)."""
    import cbopt.cb.program  # noqa: F401  (ProgramFailure and its kinds)

    found = [
        c
        for c in vars(errors).values()
        if isinstance(c, type) and issubclass(c, Warning | Exception)
    ]
    stack = [CBOptError]
    while stack:
        cls = stack.pop()
        found.append(cls)
        stack.extend(cls.__subclasses__())
    return sorted(set(found), key=lambda c: c.__qualname__)


def _example(cls: type[BaseException]) -> BaseException:
    if issubclass(cls, UnknownNameError):
        return cls("joint", "elbw", ["elbow", "wrist"])
    if issubclass(cls, errors.WriteError):
        return cls("/proc/x/a.html", "No such file or directory (ENOENT)", "the scene", 2)
    if issubclass(cls, errors.LimitError):
        return cls("elbow beyond its limits", (("elbow", 3.0, -2.0, 2.0),))
    return cls("what was wrong, what was expected")


@pytest.mark.parametrize("cls", _error_classes(), ids=lambda c: c.__name__)
def test_every_error_survives_pickling(cls):
    # a sweep's cells raise on Dask workers: their errors must cross process boundaries
    err = _example(cls)
    err.add_note("raised in a sweep cell")
    back = pickle.loads(pickle.dumps(err))
    assert type(back) is cls
    assert str(back) == str(err) and back.args == err.args
    assert vars(back) == vars(err)

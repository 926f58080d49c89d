"""Subgoal: a validated record of a position to pass at a time, with its violation."""

from __future__ import annotations

import numpy as np
import pytest

from cbopt.dmp import DMP
from cbopt.dmp.subgoals import Subgoal, tube
from cbopt.errors import CBOptError, InputError, NonFiniteError, ShapeError


def test_fields_are_validated_arrays():
    sg = Subgoal(0.5, [0.1, -0.2], 0.01, name="grasp")
    assert sg.time == 0.5 and sg.name == "grasp" and sg.n_dof == 2
    np.testing.assert_array_equal(sg.q, [0.1, -0.2])
    np.testing.assert_array_equal(sg.tol, [0.01, 0.01])  # broadcast to q
    per_dof = Subgoal(1, np.array([0.0, 1.0, 2.0]), [0.1, 0.0, 0.2])
    np.testing.assert_array_equal(per_dof.tol, [0.1, 0.0, 0.2])
    assert per_dof.name == "" and isinstance(per_dof.time, float)
    assert "name='grasp'" in repr(sg)


def test_violation_is_the_distance_outside_the_box():
    sg = Subgoal(0.0, [0.0, 1.0], [0.1, 0.2])
    assert sg.violation([0.05, 1.2]) == 0.0
    assert sg.violation([0.3, 1.0]) == pytest.approx(0.2)
    assert sg.violation([0.0, 0.5]) == pytest.approx(0.3)
    with pytest.raises(ShapeError, match=r"\(2,\)"):
        sg.violation([0.0])


@pytest.mark.parametrize(
    ("args", "error", "words"),
    [
        ((-0.1, [0.0], 0.1), InputError, "time must be finite and ≥ 0"),
        ((np.nan, [0.0], 0.1), InputError, "time"),
        (("soon", [0.0], 0.1), InputError, "time must be a number"),
        ((0.5, [], 0.1), ShapeError, "at least one"),
        ((0.5, [[0.0, 1.0]], 0.1), ShapeError, "shape (n,)"),
        ((0.5, [0.0, np.inf], 0.1), NonFiniteError, "finite"),
        ((0.5, [0.0, 1.0], -0.01), InputError, "tol must be ≥ 0"),
        ((0.5, [0.0, 1.0], [0.1, 0.1, 0.1]), ShapeError, "tol must be a number or have shape"),
    ],
)
def test_bad_input(args, error, words):
    with pytest.raises(error) as info:
        Subgoal(*args)
    assert isinstance(info.value, CBOptError)
    assert words in str(info.value)


def test_name_must_be_a_string():
    with pytest.raises(InputError, match="name must be a string"):
        Subgoal(0.5, [0.0], 0.1, name=3)


def test_a_tube_follows_the_dmps_own_movement(fitted):
    sgs = tube(fitted, 0.1, 0.05)
    own = fitted.rollout()
    assert [sg.name for sg in sgs] == [f"tube {k}" for k in range(1, 10)]
    for sg in sgs:
        k = int(np.argmin(np.abs(own.t - sg.time)))
        assert sg.violation(own.x[k]) <= 1e-3 and np.all(sg.tol == 0.05)
    assert tube(fitted, 0.1, float("inf")) == ()
    for bad in (float("nan"), -0.1):
        with pytest.raises(InputError, match="tube tol"):
            tube(fitted, 0.1, bad)
    with pytest.raises(InputError, match="tube spacing"):
        tube(fitted, 0.0, 0.1)
    with pytest.raises(InputError, match="learned a movement"):
        tube(DMP(2), 0.1, 0.1)

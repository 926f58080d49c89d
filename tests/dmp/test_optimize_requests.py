"""optimize_energy: infeasible requests come back as a clear infeasible result, each
conflict named; bad arguments raise CBOptError subclasses with messages."""

from __future__ import annotations

import numpy as np
import pytest

from cbopt.dmp import DMP
from cbopt.dmp.optimize import EnergySettings, EnergyStatus, optimize_energy
from cbopt.dmp.subgoals import Subgoal
from cbopt.errors import CBOptError, InputError, ShapeError, UnknownNameError
from tests.dmp.energy_cases import DT, two_link, ubot_arm

QUIET = EnergySettings(progress=False)


def _optimise(case, subgoals=None, **kwargs):
    kwargs = {"settings": QUIET, "joints": case.joints, "dt": DT, **kwargs}
    return optimize_energy(case.dmp, case.robot,
                           case.subgoals if subgoals is None else subgoals, **kwargs)  # fmt: skip


def _assert_infeasible_unsolved(result, case, *words):
    assert result.status is EnergyStatus.INFEASIBLE and not result.success
    assert result.iterations == 0
    for word in words:
        assert word in result.message
    np.testing.assert_array_equal(result.dmp.weights, case.dmp.weights)
    assert result.energy_after == result.energy_before


def test_subgoal_outside_the_joint_limits():
    case = two_link()
    far = Subgoal(0.5, [0.0, 2.9], 0.1, name="out of reach")
    result = _optimise(case, [*case.subgoals, far])
    _assert_infeasible_unsolved(result, case, "subgoal 'out of reach'", "elbow = 2.9 rad",
                                "[-2.6, 2.6]")  # fmt: skip
    assert result.violations["out of reach"] == pytest.approx(
        2.9 - 0.1 - result.trajectory.x[50, 1]
    )


def test_torque_limits_below_the_gravity_load_at_the_goal():
    case = two_link()
    result = _optimise(case, torque_limits={"shoulder": 5.0})
    _assert_infeasible_unsolved(result, case, "at rest at the goal, shoulder needs", "5 N·m")
    assert "elbow" not in result.message
    assert result.violations["torque limits"] > 0


def test_a_held_joint_that_cannot_hold_its_posture():
    case = ubot_arm()
    result = _optimise(case, torque_limits={"left_shoulder_pitch": 0.1})
    _assert_infeasible_unsolved(result, case, "held joint 'left_shoulder_pitch' needs")


def test_subgoals_at_the_start_and_the_end_must_match_them():
    case = two_link()
    wrong = [Subgoal(0.0, case.dmp.x0 + 0.1, 0.01, name="start"),
             Subgoal(case.dmp.tau, case.dmp.goal - 0.1, 0.01, name="end")]  # fmt: skip
    result = _optimise(case, wrong)
    _assert_infeasible_unsolved(result, case, "'start' at t = 0 misses the fixed start",
                                "'end' at the end misses the goal")  # fmt: skip


def test_every_obvious_conflict_is_reported_at_once():
    case = two_link()
    far = Subgoal(0.5, [3.5, 0.0], 0.1, name="far")
    result = _optimise(case, [far], torque_limits=[5.0, 1.0], goal=[0.4, 2.8])
    _assert_infeasible_unsolved(result, case, "'far'", "goal position: elbow = 2.8",
                                "shoulder needs", "elbow needs")  # fmt: skip


def test_conflicting_subgoals_are_found_by_the_elastic_lp():
    case = two_link()
    clash = [
        Subgoal(0.5, [0.0, 1.0], 0.01, name="here"),
        Subgoal(0.5, [0.2, 1.0], 0.01, name="there"),
    ]
    settings = EnergySettings(progress=False, max_iterations=10)
    result = _optimise(case, clash, settings=settings)
    assert result.status is EnergyStatus.INFEASIBLE
    assert "the linear constraints cannot all hold" in result.message
    assert "'here'" not in result.message  # named plainly, by the group names
    assert "here" in result.message or "there" in result.message
    assert max(result.violations["here"], result.violations["there"]) > 0.1


def test_torque_limits_the_motion_cannot_meet():
    """A shoulder limit above its static load at the goal but below what the swing past
    the subgoals needs: the restoration finds the least excess, and the result says it."""
    case = two_link()
    settings = EnergySettings(progress=False, max_iterations=30)
    result = _optimise(case, torque_limits={"shoulder": 13.0}, settings=settings)
    assert result.status is EnergyStatus.INFEASIBLE
    assert "the torque limits cannot be met: the best weights still exceed shoulder by" in (
        result.message
    )
    excess = float(result.message.split("shoulder by ")[1].split(" N·m")[0])
    assert np.abs(result.torques[:, 0]).max() == pytest.approx(13.0 + excess, rel=1e-3)
    assert result.violations["torque limits"] == pytest.approx(excess, rel=1e-3)
    # the least-excess weights keep every other constraint
    assert max(v for k, v in result.violations.items() if k != "torque limits") <= 1e-6


def test_torque_limits_that_bind_but_can_be_met():
    case = two_link()
    result = _optimise(case, torque_limits={"shoulder": 20.0, "elbow": np.inf})
    assert result.status is EnergyStatus.OPTIMAL
    assert np.abs(result.torques[:, 0]).max() == pytest.approx(20.0, abs=1e-6)  # active
    assert max(result.violations.values()) <= 1e-6


# --------------------------------------------------------------------------- bad input
@pytest.mark.parametrize(
    ("change", "error", "words"),
    [
        ({"subgoals": [Subgoal(0.5, [0.1, 0.2, 0.3], 0.1)]}, ShapeError, "q must have shape (2,)"),
        ({"subgoals": [Subgoal(1.5, [0.1, 0.2], 0.1, name="late")]}, InputError,
         "'late' at t = 1.5 s lies outside the movement [0, 1] s"),
        ({"subgoals": [Subgoal(0.5, [0.1, 0.2], 0.1, name="goal position")]}, InputError,
         "used twice or by a constraint group"),
        ({"subgoals": [Subgoal(0.2, [0.1, 0.2], 0.1, name="a"), Subgoal(0.4, [0.1, 0.2], 0.1,
                                                                        name="a")]},
         InputError, "'a' is used twice"),
        ({"subgoals": [(0.5, [0.1, 0.2], 0.1)]}, InputError, "subgoals[0] must be a Subgoal"),
        ({"joints": ["shoulder", "wrist"]}, UnknownNameError, "'wrist'"),
        ({"joints": ["shoulder"]}, ShapeError, "the DMP has 2 DOF but joints names 1"),
        ({"posture": [0.0]}, ShapeError, "posture must have shape (2,)"),
        ({"torque_limits": {"shoulder": -1.0}}, InputError, "torque limit of shoulder must be"),
        ({"torque_limits": {"shoulder": "big"}}, InputError, "got 'big'"),
        ({"torque_limits": {"knee": 1.0}}, UnknownNameError, "'knee'"),
        ({"torque_limits": [1.0, 2.0, 3.0]}, ShapeError, "torque_limits must have shape (2,)"),
        ({"torque_limits": [1.0, 0.0]}, InputError, "torque_limits must be > 0"),
        ({"dt": 1.0}, InputError, "the grid needs at least 3"),
        ({"dt": -0.01}, InputError, "dt must be finite and > 0"),
        ({"goal": [0.1]}, ShapeError, "goal must have shape (2,)"),
        ({"tau": 0.0}, InputError, "tau"),
        ({"settings": {"objective": "torque"}}, InputError, "settings must be EnergySettings"),
    ],
)  # fmt: skip
def test_bad_requests(change, error, words):
    case = two_link()
    kwargs = {"settings": QUIET, "dt": DT, "subgoals": case.subgoals, **change}
    with pytest.raises(error) as info:
        optimize_energy(case.dmp, case.robot, **kwargs)
    assert isinstance(info.value, CBOptError)
    assert words in str(info.value)


def test_bad_dmp_and_model():
    case = two_link()
    with pytest.raises(InputError, match="has not learned a demonstration"):
        optimize_energy(DMP(2), case.robot)
    with pytest.raises(InputError, match="dmp must be a DMP"):
        optimize_energy(case.dmp.to_dict(), case.robot)
    with pytest.raises(InputError, match="model must be a RobotModel"):
        optimize_energy(case.dmp, case.robot.model)
    with pytest.raises(ShapeError, match="the DMP has 4 DOF but joints names 13"):
        optimize_energy(ubot_arm().dmp, ubot_arm().robot)  # every joint by default


@pytest.mark.parametrize(
    ("kwargs", "error", "words"),
    [
        ({"objective": "jerk"}, UnknownNameError, "'jerk'"),
        ({"dynamics": "mujoco"}, UnknownNameError, "pinocchio, symbolic"),
        ({"solver": "snopt"}, UnknownNameError, "EnergySettings.solver"),
        ({"qp_solver": "gurobi"}, UnknownNameError, "daqp, qpoases"),
        ({"trust_weight": -1.0}, InputError, "trust_weight must be finite and ≥ 0"),
        ({"power_smoothing": 0.0}, InputError, "power_smoothing"),
        ({"tolerance": float("nan")}, InputError, "tolerance"),
        ({"relative_tolerance": 0.0}, InputError, "relative_tolerance"),
        ({"relative_tolerance": -1e-5}, InputError, "relative_tolerance"),
        ({"max_iterations": 0}, InputError, "max_iterations must be an integer ≥ 1"),
        ({"max_iterations": 2.5}, InputError, "max_iterations"),
        ({"samples_per_basis": 0}, InputError, "samples_per_basis must be an integer ≥ 1"),
        ({"coarse_start": "yes"}, InputError, "coarse_start must be True or False"),
        ({"progress": 3}, InputError, "progress must be True or False"),
        ({"verbose": None}, InputError, "verbose must be True or False"),
    ],
)
def test_bad_settings(kwargs, error, words):
    with pytest.raises(error) as info:
        EnergySettings(**kwargs)
    assert words in str(info.value)

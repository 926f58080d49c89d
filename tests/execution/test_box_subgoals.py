"""Subgoals of the uBot box task: detected in the CB demonstration, enforced in the
simulator (a DMP aimed too high misses the grasp unless its phase is held there)."""

from __future__ import annotations

import numpy as np
import pytest

from cbopt.dmp import DMP, SubgoalEnforcer
from cbopt.dmp.detection import BoxHeld, HandsPress
from cbopt.execution import (
    achieved_subgoals,
    demonstration_subgoals,
    retime,
    run_enforced,
)
from cbopt.sim import Simulator
from cbopt.tasks import box as task
from cbopt.trajectory import Trajectory

#: The reach-and-grasp DMP's goal with the shoulder rolls this much off, mirrored (rad): the
#: hands end beside the box's faces. (A shoulder-pitch error of ±0.5 rad still grips: the
#: hands then press on the box from above or below the faces' centres.)
ROLL_ERROR = 0.3


def run_subgoals(run) -> set[str]:
    return achieved_subgoals(run, task.HANDS, task.DETECTION)


def execute_enforced(robot, world, dmp, subgoals, goal=None):
    enforcer = SubgoalEnforcer(dmp, subgoals, goal=goal)
    return run_enforced(enforcer, Simulator(robot, world), joints="arms")


@pytest.fixture(scope="module")
def box(box_demonstration):
    robot, world, demo = box_demonstration
    clock = retime(demo, robot, "arms").clock
    found = demonstration_subgoals(demo, robot, "arms", hands=task.HANDS, time_map=clock,
                                   settings=task.DETECTION)  # fmt: skip
    return robot, world, demo, found


@pytest.fixture(scope="module")
def grasp_dmp(box):
    """A DMP of the demonstration's first part: reach, touch and grip, up to the squeeze's
    convergence; and its subgoals (those before its end)."""
    robot, _, demo, subgoals = box
    shown = retime(demo, robot, "arms").trajectory
    end = next(sg.time for sg in subgoals if sg.name == "squeeze converged")
    k = int(np.searchsorted(shown.t, end))
    dmp = DMP(shown.n_dof, n_basis=40).fit(Trajectory.from_positions(shown.t[:k], shown.q[:k]))
    return dmp, tuple(sg for sg in subgoals if sg.time < dmp.tau - 0.05)


def test_detection_finds_the_grasp_and_the_lift(box):
    robot, world, demo, subgoals = box
    names = [sg.name for sg in subgoals]
    assert {"pre-grasp", "grasp", "lifted", "placed", "released"} <= set(names)
    assert names.index("pre-grasp") < names.index("grasp") < names.index("lifted")
    assert names.index("lifted") < names.index("placed") < names.index("released")
    times = [sg.time for sg in subgoals]
    shown = retime(demo, robot, "arms").trajectory
    assert times == sorted(times) and times[0] > 0 and times[-1] < shown.t[-1]
    grasp, lifted = (next(sg for sg in subgoals if sg.name == n) for n in ("grasp", "lifted"))
    assert isinstance(grasp.predicate, HandsPress) and isinstance(lifted.predicate, BoxHeld)
    assert lifted.predicate.low == pytest.approx(world.box.pose.translation[2] + task.LIFTED / 2)
    # the subgoal's q is the motor command the DMP learned, at the subgoal's time
    at = [np.interp(grasp.time, shown.t, shown.q[:, j]) for j in range(shown.n_dof)]
    np.testing.assert_allclose(grasp.q, at, atol=5e-3)
    # the demonstration itself achieves what was detected in it
    assert {"grasp", "lifted", "placed", "released"} <= run_subgoals(demo.trajectory)


def test_a_goal_error_misses_the_grasp_unless_the_grasp_is_enforced(box, grasp_dmp):
    robot, world, _, _ = box
    dmp, subgoals = grasp_dmp
    assert [sg.name for sg in subgoals] == ["pre-grasp", "grasp"]
    arms = robot.groups["arms"]
    goal = dmp.goal.copy()
    goal[arms.index("left_shoulder_roll")] += ROLL_ERROR
    goal[arms.index("right_shoulder_roll")] -= ROLL_ERROR

    own = execute_enforced(robot, world, dmp, ())
    assert "grasp" in run_subgoals(own.trajectory)  # the learned goal grips the box

    missed = execute_enforced(robot, world, dmp, (), goal=goal)
    assert "grasp" not in run_subgoals(missed.trajectory)
    assert missed.report.outcomes == ()

    enforced = execute_enforced(robot, world, dmp, subgoals, goal=goal)
    assert "grasp" in run_subgoals(enforced.trajectory)
    report = enforced.report
    assert report.reached == ("pre-grasp", "grasp") and report.timed_out == ()
    assert report.outcome("pre-grasp").wait > 0.1  # held until the hands were in place
    kinds = [e.kind for e in enforced.trajectory.events if e.kind.startswith("subgoal")]
    assert kinds == ["subgoal_hold", "subgoal_reached"] * 2

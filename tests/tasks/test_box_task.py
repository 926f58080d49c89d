"""The uBot box task's pieces: target geometry from the box pose sensor, the carry memory
that tells a placement from a drop, and the action set."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

import robots
from cbopt.errors import UnknownNameError
from cbopt.sim.scripted import solve_positions
from cbopt.tasks.box import ACTIONS, BoxGeometry, BoxTask, CarryMemory
from cbopt.tasks.box.task import GRASP_HEIGHT, HAND_RADIUS, LIFTED
from cbopt.world import World


def test_targets_follow_the_box_pose_sensor():
    world = World.ubot_box_task()
    nominal = BoxGeometry.of(world)
    moved = pin.SE3(np.eye(3), world.box.pose.translation + [0.02, -0.01, 0.10])
    box = BoxGeometry.of(world, moved)
    assert np.allclose(box.centre[:2], nominal.centre[:2] + [0.02, -0.01])
    assert box.centre[2] == pytest.approx(nominal.centre[2])  # resting height, not current
    assert box.rise == pytest.approx(0.10)
    left, right = box.hands(0.0)
    half = world.box.size[1] / 2
    assert left[1] - box.centre[1] == pytest.approx(half + HAND_RADIUS)
    assert right[1] - box.centre[1] == pytest.approx(-(half + HAND_RADIUS))
    assert left[2] == pytest.approx(box.centre[2] + GRASP_HEIGHT)


def test_carry_memory_tells_a_placement_from_a_drop():
    up, down = np.r_[np.linspace(0, 0.15, 50)], np.r_[np.linspace(0.15, 0, 50)]
    placed = CarryMemory()
    placed.update(np.r_[up, down], np.ones(100, bool))
    assert placed.lifted and placed.placed
    dropped = CarryMemory()
    held = np.r_[np.ones(60, bool), np.zeros(40, bool)]  # let go while still up
    dropped.update(np.r_[up, down], held)
    assert dropped.lifted and not dropped.placed
    dropped.update(np.zeros(10), np.ones(10, bool))  # grasped again on the table
    assert not dropped.placed  # it must be lifted again first
    low = CarryMemory()
    low.update(np.full(10, LIFTED - 1e-3), np.ones(10, bool))
    assert not low.lifted


def test_actions_are_bound_when_they_start():
    robot = robots.load("ubot")
    task = BoxTask(robot, World.ubot_box_task())
    for name in ACTIONS:
        step = task.action(name)
        assert step.name == name and step.timeout > 0
    with pytest.raises(UnknownNameError, match="unknown box-task action 'juggle'"):
        task.action("juggle")
    box = BoxGeometry.of(task.world)
    left, right = box.hands(0.0)
    at_faces = solve_positions(robot, {"left_hand": left, "right_hand": right}, robot.q0,
                               joints="arms")  # fmt: skip
    assert task.at_box(box, at_faces) and not task.at_box(box, robot.q0)
    lift = task.bound("lift", box, at_faces)
    assert lift.composite.levels[0][0].kind == "squeeze"  # the grip has priority
    assert {c.name for c in lift.until} == {"lifted_left", "lifted_right"}
    # away from the box the squeeze has no input: it is left out, and squeeze holds still
    assert all(c.kind != "squeeze" for c in task.bound("lift", box, robot.q0).composite.controllers)
    assert task.bound("squeeze", box, robot.q0).composite.controllers[0].kind == "posture"
    # there is nothing to put down while the box rests on the table
    assert task.bound("place", box, at_faces).composite.controllers[0].kind == "posture"

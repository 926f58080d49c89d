"""The uBot box task's pieces: target geometry from the box pose sensor, the carry memory
that tells a placement from a drop, and the action set."""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pinocchio as pin
import pytest

import robots
from cbopt.errors import UnknownNameError
from cbopt.sim.scripted import solve_positions
from cbopt.tasks.box import ACTIONS, BoxGeometry, BoxTask, CarryMemory, TaskOutcome, box_tilt
from cbopt.tasks.box.task import GRASP_HEIGHT, HAND_RADIUS, LIFTED, RESTING, TILT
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


def test_box_tilt_is_the_angle_of_the_box_z_axis_from_the_worlds():
    turns = [pin.exp3(np.array(w)) for w in ([0.0, 0.0, 1.0], [0.3, 0.0, 0.0], [0.1, -0.2, 2.0])]
    poses = np.array([pin.SE3ToXYZQUAT(pin.SE3(R, np.zeros(3))) for R in turns])
    run = SimpleNamespace(box_pose=poses)
    expected = [np.arccos(np.clip(R[2, 2], -1.0, 1.0)) for R in turns]
    assert np.allclose(box_tilt(run), expected, atol=1e-12)
    assert box_tilt(run)[0] == 0.0  # a turn about the vertical is no tilt


def test_the_tilt_counts_while_the_box_is_carried():
    memory = CarryMemory()
    rise = np.array([0.0, 0.0, 0.05, 0.0, 0.0])
    held = np.array([False, True, True, True, False])
    tilt = np.array([0.9, 0.1, 0.2, 0.05, 0.8])  # knocked on the table, not held: not counted
    memory.update(rise, held, tilt)
    assert memory.max_tilt == pytest.approx(0.2)
    memory.update(np.array([2 * RESTING]), np.array([False]), np.array([0.3]))  # off the table
    assert memory.max_tilt == pytest.approx(0.3)


def test_a_tilt_beyond_the_threshold_fails_the_task():
    done = {"max_lift": 0.12, "lifted_while_held": True, "placed_while_held": True,
            "final_offset": 0.01, "released": True}  # fmt: skip
    level = TaskOutcome(**done, max_tilt_deg=np.rad2deg(TILT) - 0.1)
    assert level.kept_level and level.completed and level.success
    tilted = TaskOutcome(**done, max_tilt_deg=np.rad2deg(TILT) + 0.1)
    assert not tilted.kept_level and not tilted.completed and not tilted.success


def test_lifting_and_placing_hold_the_hands_orientation_below_their_height():
    """Lift and place: the squeeze on top, the hands' y–z targets, then each hand's turn
    about the world x and y axes held where it is, the posture last; x is left free."""
    robot = robots.load("ubot")
    task = BoxTask(robot, World.ubot_box_task())
    box = BoxGeometry.of(task.world)
    left, right = box.hands(0.0)
    rise = np.array([0.0, 0.0, 0.12])
    up = pin.SE3(np.eye(3), task.world.box.pose.translation + rise)
    for name, at, dz in (("lift", box, 0 * rise), ("place", BoxGeometry.of(task.world, up), rise)):
        q = solve_positions(robot, {"left_hand": left + dz, "right_hand": right + dz}, robot.q0,
                            joints="arms")  # fmt: skip
        step = task.bound(name, at, q)
        kinds = [[c.kind for c in level] for level in step.composite.levels]
        assert kinds == [["squeeze"], ["position"] * 2, ["orientation"] * 2, ["posture"]], name
        positions, levels = step.composite.levels[1:3]
        assert all(c.error(q).shape == (2,) for c in positions)  # y and z: x is free
        for c in levels:
            assert c.axes == "xy" and c.expressed_in == "world"
            assert np.allclose(c.error(q), 0.0)  # held where the step starts
        assert set(step.until) == set(positions)

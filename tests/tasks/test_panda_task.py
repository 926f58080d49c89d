"""The Panda pick-and-place task's pieces: the carry memory, the actions' inputs (an action
without its input holds still), the predicate state at the start, bad input."""

from __future__ import annotations

import numpy as np
import pytest

import robots
from cbopt import cb
from cbopt.errors import InputError, UnknownNameError
from cbopt.sim import Simulator
from cbopt.tasks import panda
from cbopt.world import World


def test_carry_memory_tells_a_placement_from_a_drop_and_a_second_lift():
    up, down = np.linspace(0.0, 0.1, 50), np.linspace(0.1, 0.0, 50)
    rise, held = np.r_[up, down], np.ones(100, bool)
    assert panda.carry((False, False, False), rise, held)[:2] == (True, True)
    dropped = np.r_[np.ones(60, bool), np.zeros(40, bool)]  # let go while still up
    assert panda.carry((False, False, False), rise, dropped)[:2] == (True, False)
    again = panda.carry(panda.carry((False, False, False), rise, held), up, held[:50])
    assert again[:2] == (True, False)  # lifted again: no longer placed
    low = np.r_[np.linspace(0.0, 0.04, 50), np.linspace(0.04, 0.0, 50)]
    assert panda.carry((False, False, False), low, held)[:2] == (False, False)


@pytest.fixture(scope="module")
def robot():
    return robots.load("panda")


@pytest.fixture(scope="module")
def start(robot):
    world = panda.pick_place_world()
    task = panda.PickPlace(robot)
    sim = Simulator(robot, world)
    task.start(world)
    return task, sim


def test_the_start_state_and_the_undefined_actions(start):
    task, sim = start
    state = dict(zip(panda.PREDICATES, task.state(sim), strict=True))
    assert state["in_place"] == "1"  # the box where it started
    assert state["open"] == "0"  # q0's fingers are closed
    assert all(state[p] == "0" for p in ("above", "at_grasp", "squeezing", "lifted", "placed"))
    sensors = sim.sensors()
    for name in ("squeeze", "place"):  # no input: the hand is far from the box, it rests
        step = task.bound(name, sensors)
        (posture,) = step.composite.controllers
        assert isinstance(posture, cb.Posture) and np.allclose(posture.target, sensors.q)
    reach = task.bound("reach", sensors)
    kinds = [type(c).__name__ for c in reach.composite.controllers]
    assert kinds[0] == "JointLimits" and "FramePosition" in kinds and "Squeeze" not in kinds
    target = next(c for c in reach.until if isinstance(c, cb.FramePosition)).target
    box = sensors.box_pose.translation
    assert np.allclose(target, box + [0.0, 0.0, panda.ABOVE])  # bound to the box pose sensor
    assert task.bound("lift", sensors).composite.controllers[1].kind != "squeeze"


def test_bad_input(start, robot):
    task, sim = start
    with pytest.raises(UnknownNameError, match="did you mean 'reach'"):
        task.bound("rech", sim.sensors())
    with pytest.raises(InputError, match="start"):
        panda.PickPlace(robot).bound("reach", sim.sensors())
    with pytest.raises(InputError, match="box"):
        panda.task_outcome(sim.run(lambda t, s: np.zeros(robot.nv), 0.002), World())

"""The uBot box task's Control Basis demonstration, run once for the execution tests that
learn from it (the DMP fit, the subgoals): the simulator is deterministic, so every test
module would record the same run. Tests must not mutate it."""

from __future__ import annotations

import pytest

from cbopt.execution import run_program
from cbopt.sim import Simulator
from cbopt.tasks import box
from cbopt.world import World


@pytest.fixture(scope="session")
def box_demonstration(ubot):
    """``(robot, world, demo)``: the task's program (reach, squeeze, lift, place, release)
    run in the simulator on the task's world."""
    world = World.ubot_box_task()
    return ubot, world, run_program(box.BoxTask(ubot, world).program(), Simulator(ubot, world))

"""Learning the box-task program by Q-learning over Control Basis predicate states.

The state (:func:`predicate_state`) is what the report's learner sees: for each task
primitive of :mod:`cbopt.tasks.box.task` the value of its convergence predicate in the
current situation (``1`` at its potential's minimum, else ``0``), and a memory of whether
the box is where it started (within 2 cm), whether it has been lifted during the episode
and whether it was then put back down while held (read from the box pose and hand force
sensors). An action is a composite controller; it runs until its predicates converge or
it times out (:class:`cbopt.execution.environment.SimulatorEnvironment` with
:class:`BoxEpisodes` as its task). The transition model is recorded once by
:func:`cbopt.cb.learning.explore` and replayed by
:class:`cbopt.cb.learning.TableEnvironment`.

Rewards: each action costs its duration in seconds plus 1; success — the box lifted ≥
0.1 m while held, *put down while still held* (back at its start height: dropping it does
not count), never tilted more than 10° while carried (:data:`~cbopt.tasks.box.task.TILT`,
remembered with the carry), within 2 cm of where it started, both hands free — ends the
episode with +20.
"Held" means both hands press on the box *while the squeeze controller runs*: a grasp is
that controller's job, so a box carried up by some other motion while the hands happen to
pinch it does not count, and a box dropped and grasped again must be lifted again;
knocking the box off its place (more than :data:`DISPLACED` from its start while not held)
ends it with −20.
"""

from __future__ import annotations

from dataclasses import replace
from typing import cast

import numpy as np
from numpy.typing import NDArray

from cbopt import cb
from cbopt.cb.learning import Action, Transition
from cbopt.cb.program import Demonstration, ProgramStep
from cbopt.errors import InputError
from cbopt.model import RobotModel
from cbopt.sim import Sensors, Simulator
from cbopt.tasks.box.outcome import CarryMemory, box_tilt, hands_pressing
from cbopt.tasks.box.task import (
    ACTIONS,
    CLEARANCE,
    FORCE_TOL,
    LIFT,
    OPEN_CLEARANCE,
    PLACED,
    POSITION_TOL,
    SQUEEZE_FORCE,
    TILT,
    BoxGeometry,
    BoxTask,
)
from cbopt.world import World

SUCCESS_REWARD = 20.0
FAILURE_REWARD = -20.0
ACTION_COST = 1.0
DISPLACED = 0.05  # m
PREDICATES = ("reach", "squeeze", "lift", "place", "release", "in_place", "lifted", "placed")


def predicate_state(task: BoxTask, sim: Simulator, lifted: bool, placed: bool) -> tuple[str, ...]:
    """The Control Basis state (module docstring), one symbol per :data:`PREDICATES`."""
    q = sim.q
    robot = task.robot
    left, right = (robot.frame_position(q, f) for f in ("left_hand", "right_hand"))
    box = BoxGeometry.of(task.world, sim.box_pose)

    def at(targets: tuple[np.ndarray, np.ndarray], axes: list[int]) -> bool:
        return bool(
            np.abs(left - targets[0])[axes].max() <= POSITION_TOL
            and np.abs(right - targets[1])[axes].max() <= POSITION_TOL
        )

    forces = sim.sensors().contact_forces
    d = (right - left) / np.linalg.norm(right - left)
    squeeze = 0.5 * float((forces["right_hand"] - forces["left_hand"]) @ d)
    xyz, xz = [0, 1, 2], [0, 2]
    pose = sim.box_pose
    assert pose is not None
    assert task.world.box is not None  # BoxGeometry.of above has checked it
    values = (
        at(box.hands(CLEARANCE), xyz),
        abs(squeeze - SQUEEZE_FORCE) <= FORCE_TOL * SQUEEZE_FORCE,
        at(box.hands(0.0, LIFT), xz),
        at(box.hands(0.0), xz),
        at(box.hands(OPEN_CLEARANCE), xyz),
        bool(np.linalg.norm(pose.translation - task.world.box.pose.translation) <= PLACED),
        lifted,
        placed,
    )
    return tuple("1" if v else "0" for v in values)


class BoxEpisodes:
    """The box task as a :class:`~cbopt.execution.environment.PredicateTask`: its actions
    (:data:`~cbopt.tasks.box.task.ACTIONS`), its predicate state, its rewards (module
    docstring) and the carry memory of an episode, for ``robot`` (the uBot)."""

    actions = ACTIONS

    def __init__(self, robot: RobotModel) -> None:
        self.robot = robot
        self.task: BoxTask | None = None
        self.carry = CarryMemory()

    def _task(self) -> BoxTask:
        if self.task is None:
            raise RuntimeError("start(world) begins an episode first")
        return self.task

    def start(self, world: World) -> None:
        self.task = BoxTask(self.robot, world)
        self.carry = CarryMemory()

    def step_of(self, action: Action, sensors: Sensors) -> ProgramStep:
        task = self._task()
        return task.bound(action, BoxGeometry.of(task.world, sensors.box_pose), sensors.q)

    def state(self, sim: Simulator) -> tuple[str, ...]:
        return predicate_state(self._task(), sim, self.carry.lifted, self.carry.placed)

    def memory(self) -> CarryMemory:
        return replace(self.carry)

    def recall(self, memory: CarryMemory) -> None:
        self.carry = replace(memory)

    def judge(
        self, action: Action, step: ProgramStep, demo: Demonstration, sim: Simulator
    ) -> Transition:
        task = self._task()
        squeezing = any(isinstance(c, cb.Squeeze) for c in step.composite.controllers)
        traj = demo.trajectory
        if task.world.box is None or traj.box_pose is None:
            raise InputError("the box task needs a world with a box and a run with it")
        start = task.world.box.pose.translation
        box = traj.box_pose[:, :3]
        pressing = hands_pressing(traj)
        both = cast(NDArray[np.bool_], pressing.all(axis=0))  # (n_steps,)
        held = both & squeezing  # the grasp is the squeeze controller's job
        self.carry.update(box[:, 2] - start[2], held, box_tilt(traj))
        state = self.state(sim)
        offset = float(np.linalg.norm(box[-1] - start))
        free = not pressing[:, -1].any()
        reward = -(ACTION_COST + traj.duration)
        info = {"duration": traj.duration, "converged": demo.completed, "offset": offset}
        if self.carry.placed and self.carry.max_tilt <= TILT and offset <= PLACED and free:
            return Transition(state, reward + SUCCESS_REWARD, True, {**info, "success": True})
        if offset > DISPLACED and not held[-1]:
            return Transition(state, reward + FAILURE_REWARD, True, {**info, "success": False})
        return Transition(state, reward, False, info)

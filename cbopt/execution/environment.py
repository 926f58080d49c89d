"""A Q-learning environment over the simulator: each action a one-step Control Basis
program run until its predicates converge, the state what the task's predicates say.

:class:`SimulatorEnvironment` is an :class:`~cbopt.cb.learning.Environment` (and a
restorable one, for :func:`~cbopt.cb.learning.explore`) built from a
:class:`PredicateTask`, which says what the task is: its worlds, its actions (each bound
to the sensors when it starts, as the Control Basis binds σ at run time), its predicate
state, and what a transition is worth. Each :meth:`SimulatorEnvironment.step` runs the
action's program step from the held joint reference (so a grip survives from one action
to the next) and hands the recorded run to the task to judge.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Any, NamedTuple, Protocol

import numpy as np

from cbopt.cb.learning import Action, State, Transition
from cbopt.cb.program import ControlProgram, Demonstration, DriverSettings, ProgramStep
from cbopt.checks import FloatArray, positive
from cbopt.errors import InputError
from cbopt.execution.program import run_program
from cbopt.model import RobotModel
from cbopt.sim import Sensors, SimSnapshot, Simulator
from cbopt.world import World


class PredicateTask(Protocol):
    """What :class:`SimulatorEnvironment` needs to know of a task.

    ``actions`` are the action names; :meth:`start` begins an episode in ``world`` (it
    resets the episode's memory, e.g. whether the box has been lifted);
    :meth:`step_of` is the program step of an action in the situation the sensors show;
    :meth:`state` the predicate state now; :meth:`judge` what a run of ``action``
    (its :class:`~cbopt.cb.program.Demonstration`) was worth — it updates the memory and
    returns the transition; :meth:`memory` / :meth:`recall` save and restore the memory."""

    actions: Sequence[Action]

    def start(self, world: World) -> None: ...

    def step_of(self, action: Action, sensors: Sensors) -> ProgramStep: ...

    def state(self, sim: Simulator) -> State: ...

    def judge(self, action: Action, step: ProgramStep, demo: Demonstration,
              sim: Simulator) -> Transition: ...  # fmt: skip

    def memory(self) -> Any: ...

    def recall(self, memory: Any) -> None: ...


class Situation(NamedTuple):
    """Where an episode stands: the simulator snapshot, the held joint reference and the
    task's memory."""

    snapshot: SimSnapshot
    q_ref: FloatArray
    memory: Any


class SimulatorEnvironment:
    """The task live in the simulator, one action at a time (module docstring).

    Parameters
    ----------
    robot
        The robot.
    task
        The :class:`PredicateTask`.
    world_of
        ``rng → World``: the world of an episode (perturb the scene there).
    dt
        Simulator step (s).
    driver
        How each action's program drives the robot.
    """

    def __init__(
        self,
        robot: RobotModel,
        task: PredicateTask,
        world_of: Callable[[np.random.Generator], World],
        *,
        dt: float = 1e-3,
        driver: DriverSettings | None = None,
    ) -> None:
        if not callable(world_of):
            raise InputError(f"world_of must be a callable rng -> World, got {world_of!r}")
        self.robot, self.task, self.world_of = robot, task, world_of
        self.dt = positive(dt, "dt")
        self.driver = DriverSettings() if driver is None else driver
        self.sim: Simulator | None = None
        self.q_ref = robot.q0

    def _sim(self) -> Simulator:
        if self.sim is None:
            raise InputError("the environment has no episode: call reset(rng) first")
        return self.sim

    def reset(self, rng: np.random.Generator) -> State:
        world = self.world_of(rng)
        if not isinstance(world, World):
            raise InputError(f"world_of must return a World, got {type(world).__name__}")
        self.sim = Simulator(self.robot, world, dt=self.dt)
        self.q_ref = self.sim.q
        self.task.start(world)
        return self.task.state(self.sim)

    def actions(self, state: State) -> Sequence[Action]:
        return tuple(self.task.actions)

    def situation(self) -> Situation:
        return Situation(self._sim().snapshot(), self.q_ref.copy(), self.task.memory())

    def resume(self, situation: object) -> None:
        if not isinstance(situation, Situation):
            raise InputError("resume() takes a situation() of this environment")
        self._sim().restore(situation.snapshot)
        self.q_ref = situation.q_ref.copy()
        self.task.recall(situation.memory)

    def step(self, action: Action) -> Transition:
        sim = self._sim()
        step = self.task.step_of(action, sim.sensors())
        program = ControlProgram(self.robot, [step], settings=self.driver)
        demo = run_program(program, sim, q_ref=self.q_ref, raise_on_failure=False)
        self.q_ref = demo.final_reference
        return self.task.judge(action, step, demo, sim)

"""Learning the uBot box-task program by Q-learning over Control Basis predicate states.

The state (:func:`predicate_state`) is what the report's learner sees: for each task
primitive of :mod:`problems._box_task` the value of its convergence predicate in the
current situation (``1`` at its potential's minimum, else ``0``), and a memory of whether
the box is where it started (within 2 cm), whether it has been lifted during the episode
and whether it was then put back down while held (read from the box pose and hand force
sensors). An action is
a composite controller; it runs until its predicates converge or it times out
(:class:`SimulatorEnvironment`).

How the model of transitions is obtained: simulating every action of every episode would
take minutes, so :func:`explore` builds the transition model once, by breadth-first search
over the states reachable from the start: from the first simulator snapshot in which each
state was met it runs every action once in the simulator — a one-step control program that
continues the held joint reference, so a grip survives from one action to the next — and
records the next state, the duration and the outcome. Q-learning then runs on that table
(:class:`TableEnvironment`) in milliseconds; the learned program is executed in the
simulator, and :class:`SimulatorEnvironment` re-runs the policy live from perturbed starts.
The table is saved as JSON (``problems/data/ubot_box_transitions.json``) and checked
against fresh simulations by the tests.

Rewards: each action costs its duration in seconds plus 1; success — the box lifted ≥
0.1 m while held, *put down while still held* (back at its start height: dropping it does
not count), within 2 cm of where it started, both hands free — ends the episode with +20.
"Held" means both hands press on the box *while the squeeze controller runs*: a grasp is
that controller's job, so a box carried up by some other motion while the hands happen to
pinch it does not count, and a box dropped and grasped again must be lifted again;
knocking the box off its place (more than :data:`DISPLACED` from its start while not held)
ends it with −20.
"""

from __future__ import annotations

import json
from collections import deque
from collections.abc import Callable, Sequence
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np
from tqdm.auto import tqdm

from cbopt import cb
from cbopt.cb.learning import State, Transition
from cbopt.cb.program import ControlProgram
from cbopt.errors import InputError
from cbopt.model import RobotModel
from cbopt.sim import Simulator
from cbopt.world import World
from problems._box_task import (
    ACTIONS,
    CLEARANCE,
    DRIVER,
    FORCE_TOL,
    FREE_FORCE,
    LIFT,
    OPEN_CLEARANCE,
    PLACED,
    POSITION_TOL,
    SQUEEZE_FORCE,
    BoxGeometry,
    BoxTask,
    CarryMemory,
)

SUCCESS_REWARD = 20.0
FAILURE_REWARD = -20.0
ACTION_COST = 1.0
DISPLACED = 0.05  # m
PREDICATES = ("reach", "squeeze", "lift", "place", "release", "in_place", "lifted", "placed")
TABLE_PATH = Path(__file__).resolve().parent / "data" / "ubot_box_transitions.json"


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
    values = (
        at(box.hands(CLEARANCE), xyz),
        abs(squeeze - SQUEEZE_FORCE) <= FORCE_TOL * SQUEEZE_FORCE,
        at(box.hands(0.0, LIFT), xz),
        at(box.hands(0.0), xz),
        at(box.hands(OPEN_CLEARANCE), xyz),
        bool(np.linalg.norm(sim.box_pose.translation - task.world.box.pose.translation) <= PLACED),
        lifted,
        placed,
    )
    return tuple("1" if v else "0" for v in values)


@dataclass(frozen=True)
class Situation:
    """Where an episode stands: the simulator snapshot, the held joint reference, the
    lifted memory and the time used so far."""

    snapshot: object
    q_ref: np.ndarray
    memory: CarryMemory


class SimulatorEnvironment:
    """The box task live in the simulator, one action at a time (an
    :class:`~cbopt.cb.learning.Environment`).

    ``world_of(rng)`` makes the world of an episode (perturb the box there); the default
    is the nominal :meth:`World.ubot_box_task`.
    """

    def __init__(
        self,
        robot: RobotModel,
        world_of: Callable[[np.random.Generator], World] | None = None,
        *,
        dt: float = 1e-3,
    ) -> None:
        self.robot = robot
        self.world_of = world_of or (lambda rng: World.ubot_box_task())
        self.dt = dt
        self.task: BoxTask | None = None
        self.sim: Simulator | None = None

    def reset(self, rng: np.random.Generator) -> State:
        world = self.world_of(rng)
        self.task = BoxTask(self.robot, world)
        self.sim = Simulator(self.robot, world, dt=self.dt)
        self.q_ref = self.sim.q
        self.memory = CarryMemory()
        return self.state()

    def state(self) -> State:
        return predicate_state(self.task, self.sim, self.memory.lifted, self.memory.placed)

    def actions(self, state: State) -> Sequence[str]:
        return ACTIONS

    def situation(self) -> Situation:
        return Situation(self.sim.snapshot(), self.q_ref.copy(), replace(self.memory))

    def resume(self, situation: Situation) -> None:
        self.sim.restore(situation.snapshot)
        self.q_ref = situation.q_ref.copy()
        self.memory = replace(situation.memory)

    def step(self, action: str) -> Transition:
        box = BoxGeometry.of(self.task.world, self.sim.box_pose)
        step = self.task.bound(action, box, self.sim.q)
        squeezing = any(isinstance(c, cb.Squeeze) for c in step.composite.controllers)
        program = ControlProgram(self.robot, [step], settings=DRIVER)
        demo = program.run(self.sim, q_ref=self.q_ref, raise_on_timeout=False)
        self.q_ref = demo.final_reference
        traj = demo.trajectory
        start = self.task.world.box.pose.translation
        box = traj.box_pose[:, :3]
        pressing = np.stack(
            [np.linalg.norm(traj.contact_forces[h], axis=1) > FREE_FORCE
             for h in ("left_hand", "right_hand")]
        )  # fmt: skip
        held = pressing.all(axis=0) & squeezing  # the grasp is the squeeze controller's job
        rise = box[:, 2] - start[2]
        self.memory.update(rise, held)
        state = self.state()
        offset = float(np.linalg.norm(box[-1] - start))
        free = not pressing[:, -1].any()
        reward = -(ACTION_COST + traj.duration)
        info = {"duration": traj.duration, "converged": demo.completed, "offset": offset}
        if self.memory.placed and offset <= PLACED and free:
            return Transition(state, reward + SUCCESS_REWARD, True, {**info, "success": True})
        if offset > DISPLACED and not held[-1]:
            return Transition(state, reward + FAILURE_REWARD, True, {**info, "success": False})
        return Transition(state, reward, False, info)


# ---------------------------------------------------------------------- the cached model
@dataclass(frozen=True)
class Outcome:
    """One simulated transition of the model."""

    next_state: tuple[str, ...]
    reward: float
    done: bool
    success: bool
    duration: float


class TransitionTable:
    """``(state, action) → Outcome``, with the start state (module docstring)."""

    def __init__(self, start: tuple[str, ...], outcomes: dict | None = None) -> None:
        self.start = tuple(start)
        self.outcomes: dict[tuple[tuple[str, ...], str], Outcome] = dict(outcomes or {})

    def __len__(self) -> int:
        return len(self.outcomes)

    def states(self) -> set[tuple[str, ...]]:
        """Every state the table knows (visited or reached)."""
        return (
            {self.start}
            | {s for s, _ in self.outcomes}
            | {o.next_state for o in self.outcomes.values()}
        )

    def to_json(self) -> str:
        rows = [
            {"state": "".join(s), "action": a, "next": "".join(o.next_state),
             "reward": round(o.reward, 6), "done": o.done, "success": o.success,
             "duration": round(o.duration, 6)}
            for (s, a), o in sorted(self.outcomes.items())
        ]  # fmt: skip
        data = {"predicates": PREDICATES, "actions": ACTIONS, "start": "".join(self.start),
                "transitions": rows}  # fmt: skip
        return json.dumps(data, indent=1) + "\n"

    @classmethod
    def from_json(cls, text: str) -> TransitionTable:
        data = json.loads(text)
        if tuple(data["predicates"]) != PREDICATES or tuple(data["actions"]) != ACTIONS:
            raise InputError("the transition table was made for other predicates or actions")
        outcomes = {
            (tuple(r["state"]), r["action"]): Outcome(
                tuple(r["next"]), r["reward"], r["done"], r["success"], r["duration"]
            )
            for r in data["transitions"]
        }
        return cls(tuple(data["start"]), outcomes)


def explore(
    env: SimulatorEnvironment, *, max_depth: int = 8, seed: int = 0, progress: bool = True
) -> TransitionTable:
    """Simulate every action once from the first situation of every reachable state
    (breadth first, at most ``max_depth`` actions from the start)."""
    rng = np.random.default_rng(seed)
    start = env.reset(rng)
    table = TransitionTable(start)
    frontier = deque([(start, env.situation(), 0)])
    seen = {start}
    bar = tqdm(desc="exploring", unit="transition", disable=not progress, leave=False)
    while frontier:
        state, situation, depth = frontier.popleft()
        for action in env.actions(state):
            env.resume(situation)
            step = env.step(action)
            table.outcomes[(state, action)] = Outcome(
                step.state, step.reward, step.done, bool(step.info.get("success")),
                float(step.info["duration"]),
            )  # fmt: skip
            bar.update()
            if not step.done and step.state not in seen and depth + 1 < max_depth:
                seen.add(step.state)
                frontier.append((step.state, env.situation(), depth + 1))
    bar.close()
    return table


class TableEnvironment:
    """Q-learning's environment over a :class:`TransitionTable`; a pair the table does not
    know (a state met only at the depth limit) ends the episode without reward."""

    def __init__(self, table: TransitionTable) -> None:
        self.table = table

    def reset(self, rng: np.random.Generator) -> State:
        self.state = self.table.start
        return self.state

    def actions(self, state: State) -> Sequence[str]:
        return ACTIONS

    def step(self, action: str) -> Transition:
        outcome = self.table.outcomes.get((self.state, action))
        if outcome is None:
            return Transition(self.state, 0.0, True, {"success": False, "unknown": True})
        self.state = outcome.next_state
        return Transition(outcome.next_state, outcome.reward, outcome.done,
                          {"success": outcome.success, "duration": outcome.duration})  # fmt: skip


def load_table(path: Path = TABLE_PATH) -> TransitionTable:
    """The committed transition table (see :func:`explore` to rebuild it)."""
    return TransitionTable.from_json(path.read_text())

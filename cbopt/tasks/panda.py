"""The Franka Panda's pick-and-place with its parallel gripper: pick a small box up from a
table with the two fingers, lift it, put it back down and let go.

The world (:func:`pick_place_world`): a table with its top at 0.15 m, a 5 cm cube of 0.2 kg
at (0.50, 0) m, μ = 0.8. The robot is example-robot-data's Panda (groups ``arm``, 7
joints, and ``gripper``, the two fingers); the controlled frame is :data:`TCP`, between the
finger pads, the hand pointing down (a :class:`~cbopt.cb.FramePosition` and a
:class:`~cbopt.cb.FrameOrientation` on one level, driving the arm). Every step has the
arm's :class:`~cbopt.cb.JointLimits` on top and the home posture (fingers open) at the
lowest level. The actions (:data:`ACTIONS`, :class:`PickPlace`), every target bound to the
box pose sensor and the hand when the action starts, each ending when the controllers that
define it converge (``until``):

- ``reach``: the hand :data:`ABOVE` the box's centre, fingers open;
- ``descend``: straight down (x–y held) to the box centre, fingers open;
- ``squeeze``: the fingers' :class:`~cbopt.cb.Squeeze` towards :data:`SQUEEZE_FORCE` on
  top, the hand held where it is;
- ``lift``: the hand up until the box is :data:`LIFT` above its resting height, the squeeze
  on top; ``place``: down by the box's measured rise, the squeeze on top;
- ``release``: fingers open fast, the hand held;
- ``home`` (the distractor): every joint back to the home posture.

Without its input a primitive is undefined and the action holds the robot still: ``reach``
and ``descend`` move a free hand (not while both fingers press on something), ``squeeze``
needs the hand at the box (within 2 :data:`TOL`), ``place`` a box raised by more than
``LIFTED/2``; the squeeze rides along in ``lift`` and ``place`` only while both fingers press.

The 15 g fingers need a stiff tracker to squeeze (:data:`DRIVER`: ``joint_kp`` 10⁴/s² for
the gripper, ``M kp`` = 150 N/m; the arm keeps 900/s²): the squeeze closes the finger
reference past the box faces — and past the fingers' joint limit — so that the tracker's
offset becomes the grip force.

Learning (:class:`PickPlace` is a :class:`~cbopt.execution.environment.PredicateTask`): the
state is :data:`PREDICATES` — the hand above the box, at its grasp point (within
:data:`TOL`), the squeeze force within 20 % of its target, the box raised ≥ :data:`LIFTED`,
within :data:`PLACED` of its start, the fingers open and free; and the episode's memory:
lifted while squeezed, then put down to rest while held (:func:`carry`). Each action costs
``1 + duration`` (s); success — put down while held, within :data:`PLACED` of its start,
fingers open and free, the hand back above the box — ends the episode with +20; the box
knocked more than :data:`DISPLACED` away while not gripped ends it with −20.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from functools import partial

import numpy as np
from numpy.typing import ArrayLike, NDArray

from cbopt import cb
from cbopt.cb.learning import Action, QLearningSettings, Transition
from cbopt.cb.program import (
    ControlProgram,
    DeferredStep,
    Demonstration,
    DriverSettings,
    ProgramStep,
)
from cbopt.errors import InputError, UnknownNameError
from cbopt.model import RobotModel
from cbopt.sim import Sensors, SimTrajectory, Simulator
from cbopt.world import Box, Table, World

TCP = "panda_hand_tcp"
FINGERS = ("panda_leftfinger", "panda_rightfinger")
#: Geometry (m) and grip (N): each finger's opening, the approach height above the box
#: centre, the lift, the squeeze force.
OPEN, ABOVE, LIFT, SQUEEZE_FORCE = 0.039, 0.08, 0.10, 10.0
#: Thresholds (m, N): lifted, placed back, at rest, knocked away, a free finger; the
#: predicates' position tolerance.
LIFTED, PLACED, RESTING, DISPLACED, FREE_FORCE, TOL = 0.05, 0.02, 0.01, 0.05, 0.5, 0.01
FREE = cb.ConvergenceSettings(window=20, tolerance=1e-5, floor=1e-4)  # free motion, carrying
CONTACT = cb.ConvergenceSettings(window=20, tolerance=1e-3, floor=1e-4)  # squeeze, hold
DRIVER = DriverSettings(control_period=5, kp=900.0, joint_kp={"gripper": 1e4}, settle=0.2)
TIMEOUT = 6.0
ACTIONS = ("reach", "descend", "squeeze", "lift", "place", "release", "home")
PREDICATES = ("above", "at_grasp", "squeezing", "raised", "in_place", "open", "lifted", "placed")
SUCCESS_REWARD, FAILURE_REWARD, ACTION_COST = 20.0, -20.0, 1.0
#: Q-learning on the task's recorded model: deterministic transitions, so α = 1.
LEARNING = QLearningSettings(episodes=400, alpha=1.0, gamma=0.95, epsilon=0.5,
                             epsilon_decay=0.99, max_actions=12, seed=0)  # fmt: skip


def pick_place_world(box_xy: Sequence[float] = (0.50, 0.0)) -> World:
    """The task's world, the box resting on the table at ``box_xy`` (m)."""
    table = Table(height=0.15, size=(0.4, 0.6), position=(0.55, 0.0), friction=0.8)
    box = Box.on(table, box_xy, size=(0.05, 0.05, 0.05), mass=0.2, friction=0.8)
    return World(table=table, box=box)


def home_posture(robot: RobotModel) -> np.ndarray:
    """The Panda's ``q0`` with the fingers open (``OPEN``)."""
    q = robot.q0
    q[robot.q_indices("gripper")] = OPEN
    return q


def _box_position(sensors: Sensors) -> np.ndarray:
    """The box pose sensor's position (m); a clear error in a world without a box."""
    if sensors.box_pose is None:
        raise InputError("the Panda pick-and-place reads the box pose: the world has no box")
    return sensors.box_pose.translation


def pressing(forces: Mapping[str, np.ndarray]) -> NDArray[np.bool_]:
    """Per finger, whether it presses on something (force above ``FREE_FORCE``): ``(2,)``
    for one sensor reading, ``(2, n)`` for a recorded run's ``(n, 3)`` forces."""
    return np.stack([np.linalg.norm(forces[f], axis=-1) > FREE_FORCE for f in FINGERS])


def squeeze_forces(robot: RobotModel, trajectory: SimTrajectory) -> np.ndarray:
    """The measured squeeze ``s = ½ (f_R − f_L)·d`` (N, :class:`~cbopt.cb.Squeeze`) at every
    sample of a run ``(n,)``, ``d`` the unit vector from the left finger to the right."""
    left, right = (np.array([robot.frame_position(q, f) for q in trajectory.q]) for f in FINGERS)
    d = (right - left) / np.linalg.norm(right - left, axis=1, keepdims=True)
    f_left, f_right = (trajectory.contact_forces[f] for f in FINGERS)
    return 0.5 * np.einsum("ij,ij->i", f_right - f_left, d)


def carry(
    memory: tuple[bool, bool, bool], rise: np.ndarray, held: ArrayLike
) -> tuple[bool, bool, bool]:
    """``(lifted, placed, carried)`` after a run of box heights above its start ``rise`` (m)
    and held flags, per sample: lifted ``LIFTED`` while held, then back to rest (within
    ``RESTING``) while held all along. A drop ends the carry; lifted again, the box is no
    longer placed."""
    lifted, placed, carried = memory
    for r, h in zip(rise, np.asarray(held, dtype=bool), strict=True):
        carried = carried and bool(h)
        if h and r >= LIFTED:
            carried, lifted, placed = True, True, False
        elif carried and abs(r) <= RESTING:
            placed = True
    return lifted, placed, carried


@dataclass(frozen=True)
class Outcome:
    """What a run did, judged on the physics: the box's highest rise (m), lifted and put
    down while both fingers pressed (:func:`carry`), its distance from its start at the end
    (m) and whether both fingers had let go."""

    max_lift: float
    lifted_while_held: bool
    placed_while_held: bool
    placement_error: float
    released: bool

    @property
    def completed(self) -> bool:
        """Lifted, put down while held and let go, wherever it was put down."""
        return self.lifted_while_held and self.placed_while_held and self.released

    @property
    def success(self) -> bool:
        """:attr:`completed`, the box within ``PLACED`` of where it started."""
        return self.completed and self.placement_error <= PLACED

    def metrics(self) -> dict:
        """The outcome as report metrics (units in the key names)."""
        return {"max_lift_m": self.max_lift, "lifted_while_held": self.lifted_while_held,
                "placed_while_held": self.placed_while_held, "released": self.released,
                "placement_error_m": self.placement_error, "completed": self.completed,
                "success": self.success}  # fmt: skip


def task_outcome(trajectory: SimTrajectory, world: World) -> Outcome:
    """Judge a recorded run in ``world`` (:class:`Outcome`)."""
    if world.box is None or trajectory.box_pose is None:
        raise InputError("the pick-and-place outcome needs a world and a run with a box")
    start = world.box.pose.translation
    box = trajectory.box_pose[:, :3]
    press = pressing(trajectory.contact_forces)
    lifted, placed, _ = carry((False, False, False), box[:, 2] - start[2], press.all(axis=0))
    offset = float(np.linalg.norm(box[-1] - start))
    return Outcome(float(box[:, 2].max() - start[2]), lifted, placed, offset,
                   not bool(press[:, -1].any()))  # fmt: skip


class PickPlace:
    """The task's primitives and actions for ``robot`` (module docstring), and the task as a
    :class:`~cbopt.execution.environment.PredicateTask` (its predicate state, rewards and
    episode memory). ``world`` is the episode's (:meth:`start` sets it)."""

    actions = ACTIONS

    def __init__(self, robot: RobotModel, world: World | None = None) -> None:
        self.robot, self.world, self.home = robot, world, home_posture(robot)
        self.down = robot.frame_placement(self.home, TCP).rotation
        self.carried: tuple[bool, bool, bool] = (False, False, False)

    # ------------------------------------------------------------------ primitives
    def _hand(self, name: str, target: np.ndarray, convergence=FREE) -> tuple:
        return (cb.FramePosition(self.robot, TCP, target, "arm", gain=3.0, name=name,
                                 convergence=convergence),
                cb.FrameOrientation(self.robot, TCP, self.down, "arm", gain=3.0,
                                    name=f"{name}_down", convergence=CONTACT))  # fmt: skip

    def _open(self, gain: float = 5.0) -> cb.Posture:
        return cb.Posture(self.robot, [OPEN, OPEN], "gripper", gain=gain, name="open",
                          convergence=FREE)  # fmt: skip

    def squeeze(self) -> cb.Squeeze:
        """The fingers' squeeze towards ``SQUEEZE_FORCE`` (N)."""
        return cb.Squeeze(self.robot, SQUEEZE_FORCE, FINGERS, "gripper", compliance=1e-2,
                          gain=10.0, convergence=CONTACT, name="squeeze")  # fmt: skip

    def _step(self, name: str, *levels, until: tuple) -> ProgramStep:
        limits = cb.JointLimits(self.robot, "arm", margin=0.05, gain=5.0)
        posture = cb.Posture(self.robot, self.home, gain=0.5, convergence=CONTACT)
        return ProgramStep(name, cb.stack(limits, *levels, posture), TIMEOUT, until=until)

    def _start(self) -> np.ndarray:
        """Where the box started (m), from the episode's world."""
        if self.world is None or self.world.box is None:
            raise InputError("PickPlace needs the episode's world with a box: start(world)")
        return self.world.box.pose.translation

    def bound(self, name: Action, sensors: Sensors) -> ProgramStep:
        """The program step of action ``name``, its targets bound to the box pose sensor
        and the hand in ``sensors``."""
        if name not in ACTIONS:
            raise UnknownNameError("pick-and-place action", name, ACTIONS)
        q, box = sensors.q, _box_position(sensors)
        tcp = self.robot.frame_position(q, TCP)
        rise = box[2] - self._start()[2]
        grip = (self.squeeze(),) if pressing(sensors.contact_forces).all() else ()
        if name in ("reach", "descend") and not grip:
            target = box + [0.0, 0.0, ABOVE] if name == "reach" else np.r_[tcp[:2], box[2]]
            hand, fingers = self._hand(name, target), self._open()
            return self._step(name, hand, fingers, until=(hand[0], fingers))
        if name == "squeeze" and np.abs(tcp - box).max() <= 2 * TOL:
            squeeze = self.squeeze()
            return self._step(name, squeeze, self._hand("hold", tcp, CONTACT), until=(squeeze,))
        if name == "lift" or (name == "place" and rise > LIFTED / 2):
            hand = self._hand(name, tcp + [0.0, 0.0, (LIFT if name == "lift" else 0.0) - rise])
            return self._step(name, *grip, hand, until=(hand[0],))
        if name == "release":
            fingers = self._open(gain=20.0)
            return self._step(name, fingers, self._hand("hold", tcp, CONTACT), until=(fingers,))
        if name == "home":
            home = cb.Posture(self.robot, self.home, gain=3.0, convergence=FREE, name="home")
            return ProgramStep(name, cb.stack(home), TIMEOUT)
        hold = cb.Posture(self.robot, q, gain=1.0, convergence=CONTACT, name=f"{name}_undefined")
        return ProgramStep(name, cb.stack(hold), TIMEOUT)  # no input: the robot holds still

    def _bound_to(self, name: Action, sensors: Sensors) -> ProgramStep:
        return self.bound(name, sensors)

    def program(self, actions: Sequence[Action]) -> ControlProgram:
        """A control program running ``actions`` in order, each bound when it starts (a
        repeated action is named ``reach``, …, ``reach2``)."""
        actions = tuple(actions)
        names = [a + (str(actions[:i].count(a) + 1) if a in actions[:i] else "")
                 for i, a in enumerate(actions)]  # fmt: skip
        steps = [DeferredStep(n, partial(self._bound_to, a), TIMEOUT)
                 for n, a in zip(names, actions, strict=True)]  # fmt: skip
        return ControlProgram(self.robot, steps, settings=DRIVER)

    # ------------------------------------------------------------------ PredicateTask
    def start(self, world: World) -> None:
        self.world, self.carried = world, (False, False, False)

    def step_of(self, action: Action, sensors: Sensors) -> ProgramStep:
        return self.bound(action, sensors)

    def memory(self) -> tuple[bool, bool, bool]:
        return self.carried

    def recall(self, memory: tuple[bool, bool, bool]) -> None:
        self.carried = memory

    def state(self, sim: Simulator) -> tuple[str, ...]:
        """The predicate state, one symbol per :data:`PREDICATES` (module docstring)."""
        sensors = sim.sensors()
        box, start = _box_position(sensors), self._start()
        tcp = self.robot.frame_position(sensors.q, TCP)
        force = self.squeeze().squeeze_force(sensors)
        fingers = sensors.q[self.robot.q_indices("gripper")]
        values = (np.abs(tcp - box - [0.0, 0.0, ABOVE]).max() <= TOL,
                  np.abs(tcp - box).max() <= TOL,
                  abs(force - SQUEEZE_FORCE) <= 0.2 * SQUEEZE_FORCE,
                  box[2] - start[2] >= LIFTED, np.linalg.norm(box - start) <= PLACED,
                  fingers.min() >= OPEN - 2e-3 and not pressing(sensors.contact_forces).any(),
                  *self.carried[:2])  # fmt: skip
        return tuple("1" if v else "0" for v in values)

    def judge(
        self, action: Action, step: ProgramStep, demo: Demonstration, sim: Simulator
    ) -> Transition:
        """The transition of one action's run (module docstring: memory and rewards)."""
        traj, start = demo.trajectory, self._start()
        if traj.box_pose is None:
            raise InputError("the run recorded no box pose")
        squeezing = any(isinstance(c, cb.Squeeze) for c in step.composite.controllers)
        press = pressing(traj.contact_forces)
        self.carried = carry(self.carried, traj.box_pose[:, 2] - start[2],
                             press.all(axis=0) & squeezing)  # fmt: skip
        state = dict(zip(PREDICATES, self.state(sim), strict=True))
        reward = -(ACTION_COST + traj.duration)
        info = {"duration": traj.duration, "converged": demo.completed}
        if all(state[p] == "1" for p in ("placed", "in_place", "open", "above")):
            return Transition(tuple(state.values()), reward + SUCCESS_REWARD, True,
                              {**info, "success": True})  # fmt: skip
        knocked = np.linalg.norm(traj.box_pose[-1, :3] - start) > DISPLACED
        if knocked and not press[:, -1].all():
            return Transition(tuple(state.values()), reward + FAILURE_REWARD, True,
                              {**info, "success": False})  # fmt: skip
        return Transition(tuple(state.values()), reward, False, info)

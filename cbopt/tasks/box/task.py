"""The two-hand box task's Control Basis primitives and actions (report §4).

The task (report §4): pick the box up with both ball hands, lift it, put it back down and
let go. The Control Basis primitives, all driving the arms (τ = ``arms``); every target is
bound to the sensors when the action starts (:meth:`BoxTask.action`):

- ``reach``: both hands to the pre-grasp points, ``CLEARANCE`` outside the box's ±y faces
  at the grasp height (``FramePosition`` per hand, one level), home posture below;
- ``squeeze``: the two-hand squeeze towards ``SQUEEZE_FORCE`` N at the top, the hands'
  x–z positions held where they are below it, posture below that;
- ``lift``: the squeeze on top, the hands' y–z positions (z raised to ``LIFT`` above the
  grasp height of the box at rest, where the lift predicate looks for them; y where they
  are) below it, the hands' orientation about the world x and y axes held below that
  (the box is kept level, see *Level* below), posture;
- ``place``: the squeeze on top, the hands lowered until the box rests (y–z), their
  orientation held, posture;
- ``release``: both hands out to ``OPEN_CLEARANCE`` beside the faces, posture below;
- distractors: ``raise_hands`` (hands high above the box, no grasp), ``look`` (the head
  turns down to the box: other τ resources, no arm moves), ``home`` (arm posture only).

A primitive without its input is undefined (predicate −) and left out: the squeeze has no
input unless both hands are at the box's faces (:meth:`BoxTask.at_box`), ``place`` none
unless the box is up; an action whose defining primitive is undefined holds the arms still.

In the issue's words these are reach ◁ posture, squeeze ◁ reach, lift ◁ squeeze, place ◁
squeeze, release ◁ posture: each name is the controller that defines the action; the
composites above list, top first, what actually has priority (a squeeze must keep its
force while the lift moves the hands, so the squeeze is the higher level).

*Level.* The soft-finger grip (:mod:`cbopt.sim.torsion`) sticks: the box turns with the
hands about the grasp line (world y). Each 4-DOF arm (shoulder pitch, roll, upper-arm
yaw, elbow) has one DOF beside its hand's position, but that one turns the hand about
the shoulder–hand line, nearly horizontal and forwards here: with the hand's position held,
``[J_lin; J_ang,y]`` has a smallest singular value of 0.008–0.02 along the carry, so a
strict level below an x–z carry cannot hold the turn about y (measured: the HQP drives the
roll and yaw into their limits and drops the box). The hand's turn about y is set, to
first order, by where the hand is in the arm's pitch plane: raising it straight up (x
held, as before) turned the hands — and the box — by 40°. So the lift and place control
the hands' z (and y) only, and hold the hands' orientation about world y (the tilt) and x
(a turn about x rolls the ball hands along the faces and walks the box up or down in the
grip) at the level below, where they are when the step starts: the 2 × 4 arm DOF are all
spoken for (squeeze, y–z, two turns per hand) and x follows — the hands swing forwards as
they rise (≈ 10 cm at the top) and come back as they come down. Straight up from the box's
centre that swing would need the elbow beyond straight; gripped ``GRASP_HEIGHT`` above
the centre the elbow keeps ≈ 0.12 rad at ``LIFT``. ``CARRY_GAIN`` is low so the first
instants of the lift and place do not jerk the box, gripped above its centre of mass,
round in the grip (at 1.5/s the grip slips by ≈ 3–4°).

The task succeeds (:func:`~cbopt.tasks.box.outcome.task_outcome`) when the box was lifted
≥ 0.1 m while held, put back down while still held (a drop does not count), never tilted
more than ``TILT`` from level while carried, is within 2 cm of where it started, and both
hands have let go. The learner's state is in :mod:`cbopt.tasks.box.learning`.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np
import pinocchio as pin

from cbopt import cb
from cbopt.cb.program import ControlProgram, DeferredStep, DriverSettings, ProgramStep
from cbopt.errors import InputError, UnknownNameError
from cbopt.fields import documented
from cbopt.model import RobotModel
from cbopt.world import World

#: Task geometry and force (m, N). ``LIFT``: the hands' rise (the box rises ≈ 0.12 m).
SQUEEZE_FORCE = 25.0
LIFT = 0.13
#: The hands grip the box 5 cm above its centre of mass (module docstring, *Level*): the
#: arms reach the lift with the hands' orientation held, and a box hanging below the grasp
#: line is also turned back towards level by its weight. The soft-finger grip
#: (:mod:`cbopt.sim.torsion`, γ = 8 mm: up to 0.2 N·m per hand at the squeeze force)
#: holds the box's weight torque (0.74 N·m × sin(tilt)) at the tilts measured.
GRASP_HEIGHT = 0.05
CLEARANCE = 0.03
OPEN_CLEARANCE = 0.06
RAISED = 0.25  # the distractor's hand height above the grasp
LOOK_TILT = 0.5  # rad, the head's tilt when it looks at the box
#: Success thresholds (m, and rad for the tilt: the angle between the box's z axis and the
#: world's while it is carried).
LIFTED = 0.10
PLACED = 0.02
TILT = np.deg2rad(10.0)
RESTING = 0.01  # the box is down on the table within this of its start height
#: Predicate tolerances of the static state (m and N).
POSITION_TOL = 0.01
FORCE_TOL = 0.2  # relative to SQUEEZE_FORCE
FREE_FORCE = 0.5  # N: a hand under this force has let go

TASK_ACTIONS = ("reach", "squeeze", "lift", "place", "release")
DISTRACTORS = ("raise_hands", "look", "home")
ACTIONS = TASK_ACTIONS + DISTRACTORS

#: Convergence predicates: hands moving freely must end close to their targets (the grasp
#: starts from there); in contact the forces fluctuate, so the test is looser.
CONVERGENCE = cb.ConvergenceSettings(window=20, tolerance=1e-3, floor=1e-4)
FREE_CONVERGENCE = cb.ConvergenceSettings(window=20, tolerance=1e-5, floor=1e-4)
DRIVER = DriverSettings(control_period=5, kp=900.0, settle=0.2)
TIMEOUT = 6.0
HAND_RADIUS = 0.04
GRASP_RANGE = 0.02  # m: how far from the box's faces the squeeze still has its input
HAND_GAIN = 3.0  # 1/s, hands moving freely
HOLD_GAIN = 3.0  # 1/s, hands held where they grasp while the squeeze closes them
CARRY_GAIN = 1.0  # 1/s, hands carrying the box (module docstring, *Level*)
LEVEL_GAIN = 10.0  # 1/s, the hands' orientation held while they carry the box


@documented
@dataclass(frozen=True)
class BoxGeometry:
    """Where the task's hand targets are (world frame, m): the box's centre in x–y as the
    box pose sensor reads it, and its centre height when it rests on the table (``centre``,
    ``(3,)``), and ``half_width``, half its width."""

    centre: np.ndarray
    half_width: float
    rise: float = 0.0
    """How far the box is above its resting height now (m)."""

    @classmethod
    def of(cls, world: World, pose: pin.SE3 | None = None) -> BoxGeometry:
        """From the box pose sensor (``pose``; the world's initial pose by default)."""
        box = world.box
        if box is None or world.table is None:
            raise InputError("the box task needs a world with a table and a box")
        position = (box.pose if pose is None else pose).translation
        resting = world.table.top_z() + box.size[2] / 2
        return cls(np.array([position[0], position[1], resting]), box.size[1] / 2,
                   float(position[2] - resting))  # fmt: skip

    def hands(self, clearance: float, dz: float = 0.0) -> tuple[np.ndarray, np.ndarray]:
        """Left and right hand centres ``clearance`` outside the ±y faces, ``dz`` above
        the grasp height of the box resting on the table."""
        y = self.half_width + HAND_RADIUS + clearance
        up = np.array([0.0, 0.0, GRASP_HEIGHT + dz])
        return self.centre + [0.0, y, 0.0] + up, self.centre + [0.0, -y, 0.0] + up


class BoxTask:
    """The task's primitives and actions for one robot and world (module docstring).

    Every action is a :class:`~cbopt.cb.program.DeferredStep`: its hand targets are bound
    to the box pose sensor when the action starts (the Control Basis binds σ at run time),
    so a box that has moved is still grasped where it is.
    """

    def __init__(self, robot: RobotModel, world: World) -> None:
        self.robot, self.world = robot, world

    # ------------------------------------------------------------------ primitives
    def _hands(self, box: BoxGeometry, name: str, clearance: float, dz: float = 0.0,
               axes: str = "xyz") -> tuple[cb.FramePosition, cb.FramePosition]:  # fmt: skip
        left, right = box.hands(clearance, dz)
        convergence = FREE_CONVERGENCE if axes == "xyz" else CONVERGENCE
        options: dict[str, Any] = {"axes": axes, "gain": HAND_GAIN, "convergence": convergence}
        return (
            cb.FramePosition(self.robot, "left_hand", left, "left_arm", name=f"{name}_left",
                             **options),
            cb.FramePosition(self.robot, "right_hand", right, "right_arm", name=f"{name}_right",
                             **options),
        )  # fmt: skip

    def _posture(self) -> cb.Posture:
        return cb.Posture(self.robot, tau="arms", gain=0.5, convergence=CONVERGENCE)

    def _squeeze(self) -> cb.Squeeze:
        return cb.Squeeze(self.robot, SQUEEZE_FORCE, tau="arms", gain=20.0,
                          convergence=CONVERGENCE)  # fmt: skip

    def _step(self, name: str, *levels, goal: slice = slice(-1, None)) -> ProgramStep:
        """``levels`` top first, the posture below them; the step ends when the levels
        that define the action (``goal``: the squeeze and the hands it holds for
        ``squeeze`` — so the box has settled in the grip before it is lifted —, the hand
        targets for the others) have converged; the squeeze kept while carrying and the
        posture only hold the grip or shape the arm."""
        composite = cb.stack(*levels, self._posture())
        until = tuple(
            c for level in levels[goal] for c in (level if isinstance(level, tuple) else (level,))
        )
        return ProgramStep(name, composite, TIMEOUT, until=until)

    def _hold(self, name: str, q: np.ndarray) -> tuple[cb.FramePosition, ...]:
        """The hands' x–z positions held where they are at ``q`` (the squeeze closes them
        along y)."""
        targets = [self.robot.frame_position(q, f"{side}_hand") for side in ("left", "right")]
        return self._positions(name, "xz", targets, HOLD_GAIN)

    def _positions(
        self, name: str, axes: str, targets: list[np.ndarray], gain: float
    ) -> tuple[cb.FramePosition, ...]:
        options: dict[str, Any] = {"axes": axes, "gain": gain, "convergence": CONVERGENCE}
        return tuple(
            cb.FramePosition(self.robot, f"{side}_hand", target, f"{side}_arm",
                             name=f"{name}_{side}", **options)
            for side, target in zip(("left", "right"), targets, strict=True)
        )  # fmt: skip

    def _level(self, name: str, q: np.ndarray) -> tuple[cb.FrameOrientation, ...]:
        """The hands' orientation about the world y axis (the grasp line: the box's tilt)
        and x axis (rolling along the faces) held as it is at ``q`` (module docstring,
        *Level*)."""
        return tuple(
            cb.FrameOrientation(self.robot, f"{side}_hand",
                                self.robot.frame_placement(q, f"{side}_hand").rotation,
                                f"{side}_arm", axes="xy", expressed_in="world",
                                gain=LEVEL_GAIN, name=f"{name}_{side}_level",
                                convergence=CONVERGENCE)
            for side in ("left", "right")
        )  # fmt: skip

    def _carry(
        self, name: str, q: np.ndarray, dz: float = 0.0, z: float | None = None
    ) -> tuple[tuple[cb.FramePosition, ...], tuple[cb.FrameOrientation, ...]]:
        """Carrying, two levels: the hands' y–z targets — where they are at ``q``, ``dz``
        higher, or at the height ``z`` when it is given — and below them the hands'
        orientation held (:meth:`_level`); x follows (module docstring, *Level*)."""
        targets = [self.robot.frame_position(q, f"{side}_hand") for side in ("left", "right")]
        for target in targets:
            target[2] = target[2] + dz if z is None else z
        return self._positions(name, "yz", targets, CARRY_GAIN), self._level(name, q)

    def bound(self, name: str, box: BoxGeometry, q: np.ndarray) -> ProgramStep:
        """The program step of one action of :data:`ACTIONS` for the box at ``box`` and
        the robot at ``q`` (both read from the sensors when the action starts). Lifting
        and placing move the hands from where they are by what the box pose sensor says is
        left: the hands up to ``LIFT`` above the resting box's grasp height (the lift
        predicate's target, wherever the box sits in the grip), down until the box rests."""
        hands = self._hands
        grip = (self._squeeze(),) if self.at_box(box, q) else ()
        lifting = slice(len(grip), len(grip) + 1)  # the y–z level: the step's goal
        lifted = box.hands(0.0, LIFT)[0][2]
        builders: dict[str, Callable[[], ProgramStep]] = {
            "reach": lambda: self._step("reach", hands(box, "pregrasp", CLEARANCE)),
            "squeeze": lambda: (
                self._step("squeeze", self._squeeze(), self._hold("grasp", q), goal=slice(None))
                if grip
                else self._undefined("squeeze", q)
            ),
            "lift": lambda: self._step(
                "lift", *grip, *self._carry("lifted", q, z=lifted), goal=lifting
            ),
            "place": lambda: (
                self._step("place", *grip, *self._carry("placed", q, -box.rise), goal=lifting)
                if box.rise > LIFTED / 2
                else self._undefined("place", q)
            ),
            "release": lambda: self._step("release", hands(box, "open", OPEN_CLEARANCE)),
            "raise_hands": lambda: self._step("raise_hands", hands(box, "high", CLEARANCE, RAISED)),
            "look": lambda: ProgramStep("look", cb.Composite.of(self._look(q)), TIMEOUT),
            "home": lambda: ProgramStep("home", cb.Composite.of(self._posture()), TIMEOUT),
        }
        if name not in builders:
            raise UnknownNameError("box-task action", name, ACTIONS)
        return builders[name]()

    def at_box(self, box: BoxGeometry, q: np.ndarray) -> bool:
        """Whether both hands are at the box's faces where it is now — between touching
        them and the pre-grasp clearance, at the grasp height (within ``GRASP_RANGE``): only
        then does
        the squeeze have its input (the hands' contact with the box); elsewhere it is
        undefined (predicate −) and left out of the composites."""
        near = [box.hands(c) for c in (0.0, CLEARANCE)]
        for i, frame in enumerate(("left_hand", "right_hand")):
            p = self.robot.frame_position(q, frame)
            lo, hi = sorted((near[0][i][1], near[1][i][1]))
            if not (lo - GRASP_RANGE <= p[1] <= hi + GRASP_RANGE):
                return False
            at_grasp = near[0][i] + [0.0, 0.0, box.rise]
            if np.abs(p[[0, 2]] - at_grasp[[0, 2]]).max() > GRASP_RANGE:
                return False
        return True

    def _undefined(self, name: str, q: np.ndarray) -> ProgramStep:
        """An action whose defining controller has no input here: the arms hold still."""
        hold = cb.Posture(self.robot, q, tau="arms", gain=1.0, convergence=CONVERGENCE)
        return ProgramStep(name, cb.Composite.of(hold), TIMEOUT)

    def action(self, name: str) -> DeferredStep:
        """One action of :data:`ACTIONS`, bound to the box pose sensor when it starts."""
        if name not in ACTIONS:
            raise UnknownNameError("box-task action", name, ACTIONS)
        return DeferredStep(
            name,
            lambda sensors: self.bound(
                name, BoxGeometry.of(self.world, sensors.box_pose), sensors.q
            ),
            TIMEOUT,
        )

    def _look(self, q: np.ndarray) -> cb.Posture:
        """Turn the head down towards the box (τ = head: it moves no arm)."""
        target = q.copy()
        target[self.robot.q_indices("head_tilt")] = LOOK_TILT
        return cb.Posture(self.robot, target, tau="head", gain=3.0, name="look",
                          convergence=FREE_CONVERGENCE)  # fmt: skip

    def program(self, actions: tuple[str, ...] = TASK_ACTIONS) -> ControlProgram:
        """A control program running ``actions`` in order."""
        return ControlProgram(self.robot, [self.action(a) for a in actions], settings=DRIVER)

"""Judging a run of the box task: lifted while held, put down while held, kept level while
carried, where it ended, let go (thresholds in :mod:`cbopt.tasks.box.task`)."""

from __future__ import annotations

from dataclasses import dataclass
from typing import cast

import numpy as np
from numpy.typing import NDArray

from cbopt.errors import InputError
from cbopt.fields import documented
from cbopt.sim import SimTrajectory
from cbopt.tasks.box.task import FREE_FORCE, LIFTED, PLACED, RESTING, TILT
from cbopt.world import World

HANDS = ("left_hand", "right_hand")


@documented
@dataclass(frozen=True)
class TaskOutcome:
    """What a run achieved (heights and distances in m, the tilt in degrees): the box's
    ``max_lift`` above its start, whether it was ``lifted_while_held`` and
    ``placed_while_held``, its ``final_offset`` from its start, whether it was
    ``released``."""

    max_lift: float
    lifted_while_held: bool
    placed_while_held: bool
    final_offset: float
    released: bool
    max_tilt_deg: float
    """The box's largest tilt while carried (:func:`box_tilt`; 0 if it never was)."""

    @property
    def kept_level(self) -> bool:
        """Whether the box stayed within ``TILT`` (10°) of level while it was carried."""
        return bool(self.max_tilt_deg <= np.rad2deg(TILT))

    @property
    def completed(self) -> bool:
        """Picked up, lifted ≥ 0.1 m, kept within 10° of level, put down while held and let
        go — wherever it was put down (a movement generalised to a new goal may put it
        elsewhere)."""
        return (
            self.lifted_while_held and self.placed_while_held and self.kept_level and self.released
        )

    @property
    def success(self) -> bool:
        """:attr:`completed`, and the box is back within 2 cm of where it started."""
        return self.completed and self.final_offset <= PLACED


@dataclass
class CarryMemory:
    """Whether the box has been lifted, and then carried down to rest while held all along
    (a drop ends a carry: the box must be lifted again), and its largest tilt while carried
    (rad): ``lifted``, ``placed``, ``carried``, ``max_tilt``. Fed run by run."""

    lifted: bool = False
    placed: bool = False
    carried: bool = False
    max_tilt: float = 0.0

    def update(self, rise: np.ndarray, held: np.ndarray, tilt: np.ndarray | None = None) -> None:
        """One run's box height above its start (m), held flags and, optionally, the box's
        tilt (rad, :func:`box_tilt`), per sample; the tilt counts while the box is
        :func:`carried`."""
        if tilt is not None:
            during = carried(rise, held)
            if during.any():
                self.max_tilt = max(self.max_tilt, float(tilt[during].max()))
        for k in range(rise.size):
            if not held[k]:
                self.carried = False
            elif rise[k] >= LIFTED:
                self.carried = self.lifted = True
            elif self.carried and abs(rise[k]) <= RESTING:
                self.placed = True


def box_tilt(trajectory: SimTrajectory) -> np.ndarray:
    """The box's tilt at each sample (rad): the angle between its z axis and the world's,
    ``θ = arccos(R₃₃) = 2 arcsin √(q_x² + q_y²)`` for the unit quaternion ``(q_x, q_y, q_z,
    q_w)`` of ``box_pose`` (the arcsine form is exact near level, where ``arccos`` loses
    precision); shape ``(n_steps,)``."""
    if trajectory.box_pose is None:
        raise InputError("the box's tilt needs a run recorded in a world with a box")
    quaternion = trajectory.box_pose[:, 3:7]
    quaternion = quaternion / np.linalg.norm(quaternion, axis=1, keepdims=True)
    return 2.0 * np.arcsin(np.minimum(1.0, np.hypot(quaternion[:, 0], quaternion[:, 1])))


def carried(rise: np.ndarray, held: np.ndarray) -> np.ndarray:
    """The samples at which the box is carried: held (both hands press on it) or off the
    table (more than ``RESTING`` above its start height)."""
    return np.asarray(held, dtype=bool) | (np.asarray(rise) > RESTING)


def task_outcome(trajectory: SimTrajectory, world: World) -> TaskOutcome:
    """Judge a recorded run (module docstring): the box's height above its start, whether
    both hands held it from the lift until it was back down (:class:`CarryMemory`), its
    largest tilt while carried (held, or off the table), where it ended, and the final
    hand forces."""
    if world.box is None or trajectory.box_pose is None:
        raise InputError("the box task's outcome needs a world with a box and a run with it")
    start = world.box.pose.translation
    box = trajectory.box_pose[:, :3]
    rise = box[:, 2] - start[2]
    pressing = hands_pressing(trajectory)
    memory = CarryMemory()
    memory.update(rise, cast(NDArray[np.bool_], pressing.all(axis=0)), box_tilt(trajectory))
    return TaskOutcome(
        max_lift=float(rise.max()),
        lifted_while_held=memory.lifted,
        placed_while_held=memory.placed,
        final_offset=float(np.linalg.norm(box[-1] - start)),
        released=not bool(pressing[:, -1].any()),
        max_tilt_deg=float(np.rad2deg(memory.max_tilt)),
    )


def hands_pressing(trajectory: SimTrajectory) -> np.ndarray:
    """Per hand, whether it presses on something at each sample (force above
    ``FREE_FORCE``), shape ``(2, n_steps)``."""
    return np.stack(
        [np.linalg.norm(trajectory.contact_forces[h], axis=1) > FREE_FORCE for h in HANDS]
    )


def completion_time(trajectory: SimTrajectory, world: World) -> float:
    """When the task was done: the first sample after which the box is back down (within
    ``PLACED`` of its start), held no more, and stays so (s from the start of the run);
    NaN if the box was never lifted ``LIFTED`` high."""
    if world.box is None or trajectory.box_pose is None:
        raise InputError("the box task's completion needs a world with a box and a run with it")
    start = world.box.pose.translation
    free = ~hands_pressing(trajectory).any(axis=0)
    down = np.linalg.norm(trajectory.box_pose[:, :3] - start, axis=1) <= PLACED
    done = free & down
    lifted = np.flatnonzero(trajectory.box_pose[:, 2] - start[2] >= LIFTED)
    if not lifted.size:
        return float("nan")
    after = np.flatnonzero(~done[lifted[-1] :])
    k = lifted[-1] + (after[-1] + 1 if after.size else 0)
    return float(trajectory.t[min(k, trajectory.n_steps - 1)] - trajectory.t[0])

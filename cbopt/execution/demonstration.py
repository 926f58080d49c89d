"""The Control Basis → DMP join: what a DMP learns from a program's demonstration, and the
subgoals a reproduction must keep.

- :func:`retime` cuts the CB's pauses (each convergence waited for) out of the motor
  command of some joints and plays its slow convergence tails faster
  (:func:`~cbopt.dmp.trim.trim_quiescent`, :func:`~cbopt.dmp.trim.compress_slow`): the
  movement a DMP learns, with the map from the demonstration's clock to the DMP's.
- :func:`demonstration_subgoals` finds the subgoals in it
  (:func:`~cbopt.dmp.detection.detect_subgoals`): each controller's convergence and, with
  ``hands``, the contact changes pre-grasp, grasp, lifted, placed, released, on the DMP's
  clock.
- :func:`achieved_subgoals` judges a simulated run by the same detector.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np
from numpy.typing import ArrayLike

from cbopt.cb.program import Demonstration
from cbopt.checks import FloatArray, positive
from cbopt.dmp.detection import ContactRecord, DetectionSettings, detect_subgoals
from cbopt.dmp.dmp import DMP
from cbopt.dmp.subgoals import Subgoal
from cbopt.dmp.trim import compress_slow, trim_quiescent
from cbopt.errors import InputError
from cbopt.model import RobotModel
from cbopt.sim import SimTrajectory
from cbopt.trajectory import Trajectory


@dataclass(frozen=True)
class RetimeSettings:
    """How :func:`retime` re-times a demonstration (rad/s, s).

    A stretch where every joint moves slower than ``speed_tol`` for at least
    ``min_duration`` is cut down to ``keep`` seconds (:func:`~cbopt.dmp.trim.trim_quiescent`);
    then wherever the motion is slower than ``speed_floor`` it is played up to
    ``max_speedup`` times faster (:func:`~cbopt.dmp.trim.compress_slow`; ``speed_floor = 0``:
    not at all). The defaults suit a CB program that waits for its convergence predicates
    (measured on the uBot box task: 8.9 s of demonstration become a 5.5 s movement)."""

    speed_tol: float = 0.02
    min_duration: float = 0.05
    keep: float = 0.05
    speed_floor: float = 0.3
    max_speedup: float = 2.0

    def __post_init__(self) -> None:
        positive(self.speed_tol, "RetimeSettings.speed_tol")
        positive(self.min_duration, "RetimeSettings.min_duration")
        positive(self.keep, "RetimeSettings.keep", allow_zero=True)
        positive(self.speed_floor, "RetimeSettings.speed_floor", allow_zero=True)
        if not self.max_speedup >= 1.0:
            raise InputError(f"RetimeSettings.max_speedup must be ≥ 1, got {self.max_speedup}")


class Retimed(NamedTuple):
    """A demonstration re-timed for a DMP: the ``trajectory`` to learn (positions of the
    joints, time from 0, velocities and accelerations by finite differences), the
    ``clock`` mapping demonstration times (s) to the trajectory's, and the seconds
    ``saved``."""

    trajectory: Trajectory
    clock: Callable[[ArrayLike], FloatArray]
    saved: float


def _columns(robot: RobotModel, joints: str | Sequence[str]) -> np.ndarray:
    columns = robot.q_indices(joints)
    if len(robot.joints_of(joints)) != columns.size:
        raise InputError(
            f"a DMP learns joint angles of one-DOF joints; {joints!r} has joints with "
            "several coordinates"
        )
    return columns


def retime(
    demo: Demonstration,
    robot: RobotModel,
    joints: str | Sequence[str],
    settings: RetimeSettings | None = None,
) -> Retimed:
    """The motor command of ``joints`` in ``demo`` (:attr:`Demonstration.reference`, which
    carries a squeeze as an offset from the measured posture), with the CB's pauses cut and
    its slow tails played faster (:class:`RetimeSettings`): what a DMP learns."""
    s = RetimeSettings() if settings is None else settings
    if not isinstance(demo, Demonstration):
        raise InputError(f"demo must be a Demonstration, got {type(demo).__name__}")
    t, x = demo.trajectory.t, demo.reference[:, _columns(robot, joints)]
    cut = trim_quiescent(t, x, speed_tol=s.speed_tol, min_duration=s.min_duration, keep=s.keep)
    if s.speed_floor > 0:
        fast = compress_slow(cut.t - cut.t[0], cut.x, speed_floor=s.speed_floor,
                             max_speedup=s.max_speedup)  # fmt: skip
        t_new, x_new = fast.t, fast.x

        def clock(times: ArrayLike) -> FloatArray:
            return fast.map_time(cut.map_time(times) - cut.t[0])

    else:
        t_new, x_new = cut.t - cut.t[0], cut.x

        def clock(times: ArrayLike) -> FloatArray:
            return cut.map_time(times) - cut.t[0]

    trajectory = Trajectory.from_positions(t_new, x_new)
    return Retimed(trajectory, clock, float(demo.trajectory.duration - t_new[-1]))


def demonstration_subgoals(
    demo: Demonstration,
    robot: RobotModel,
    joints: str | Sequence[str],
    *,
    hands: Sequence[str] = (),
    time_map: Callable[[FloatArray], ArrayLike] | None = None,
    settings: DetectionSettings | None = None,
    dmp: DMP | None = None,
) -> tuple[Subgoal, ...]:
    """The subgoals a reproduction of ``demo`` must keep
    (:func:`~cbopt.dmp.detection.detect_subgoals`): each controller's convergence and,
    with ``hands`` (links whose contact forces were recorded), the contact changes
    pre-grasp, grasp, lifted, placed, released. Their times are on the DMP's clock through
    ``time_map`` (e.g. :attr:`Retimed.clock`; default the demonstration's, from its start);
    their positions are the motor command of ``joints`` (one-DOF joints: the DOF a DMP
    learns from the demonstration), or with ``dmp`` that DMP's own default rollout at the
    same moments (the reproduction that completes the task, which differs from the
    demonstration by its fitting error)."""
    if not isinstance(demo, Demonstration):
        raise InputError(f"demo must be a Demonstration, got {type(demo).__name__}")
    columns = _columns(robot, joints)
    contacts = ContactRecord.of(demo.trajectory, hands) if hands else None
    t = demo.trajectory.t
    x = demo.reference[:, columns]
    if dmp is not None:
        if dmp.n_dof != columns.size:
            raise InputError(f"dmp has {dmp.n_dof} DOF, {joints!r} {columns.size}")
        own = dmp.rollout()
        on_clock = t - t[0] if time_map is None else np.asarray(time_map(t), dtype=float)
        x = np.column_stack([np.interp(on_clock, own.t, own.x[:, j]) for j in range(dmp.n_dof)])
    return detect_subgoals(t, x, demo.controller_events(), contacts=contacts,
                           time_map=time_map, settings=settings)  # fmt: skip


def achieved_subgoals(
    run: SimTrajectory, hands: Sequence[str], settings: DetectionSettings | None = None
) -> set[str]:
    """Which contact subgoals (grasp, lifted, placed, released) a simulated run achieved,
    judged by the detector that finds them in a demonstration."""
    found = detect_subgoals(run.t, np.zeros((run.n_steps, 1)),
                            contacts=ContactRecord.of(run, hands), settings=settings)  # fmt: skip
    return {sg.name for sg in found}

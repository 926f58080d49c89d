"""A Cartesian DMP on a robot: its online run is the pose reference of one frame, followed
through the hierarchical QP.

The run (:class:`~cbopt.dmp.CartesianDMPRun`) is stepped to each control tick's time by
:class:`PoseReference`, whose two callables feed a :class:`~cbopt.cb.FramePositionTracking`
and a :class:`~cbopt.cb.FrameOrientationTracking` (one level, both with the reference's
velocity fed forward). :func:`pose_tracking_step` stacks them as
``posture ◁ (position, orientation) ◁ joint limits``; :func:`run_pose` runs that step in
the simulator with the reference driver (:data:`~cbopt.cb.program.REFERENCE_DRIVER`: the
QP shapes a joint reference that the computed-torque tracker follows) and measures the
frame against the DMP at every control tick (:class:`PoseRun`).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike

from cbopt.cb.composite import stack
from cbopt.cb.controllers import (
    FrameOrientationTracking,
    FramePositionTracking,
    JointLimits,
    Posture,
)
from cbopt.cb.program import (
    REFERENCE_DRIVER,
    ControlProgram,
    Demonstration,
    DriverSettings,
    ProgramStep,
)
from cbopt.checks import FloatArray, positive
from cbopt.dmp import quaternion as quat
from cbopt.dmp.cartesian_online import CartesianDMPRun
from cbopt.dmp.pose import PoseStep, pose_of
from cbopt.errors import InputError
from cbopt.execution.program import run_program
from cbopt.model import RobotModel
from cbopt.sim import Simulator


class PoseReference:
    """A Cartesian DMP run as a time-indexed pose reference, started at time ``t0``.

    :meth:`position` ``t ↦ (p, ṗ, p̈)`` and :meth:`orientation` ``t ↦ (R, ω, ω̇)`` read the
    same sample: the first call at a later time steps the run by the time passed (the
    control period), a call at the same time reads it again. At ``t0`` the run's start
    (accelerations zero). :attr:`log` keeps ``(t, position, orientation)`` of every
    sample read."""

    def __init__(self, run: CartesianDMPRun, t0: float = 0.0) -> None:
        if not isinstance(run, CartesianDMPRun):
            raise InputError(f"run must be a CartesianDMPRun (CartesianDMP.start()), got "
                             f"{type(run).__name__}")  # fmt: skip
        self.run = run
        self._t = float(t0)
        state = run.state
        zero = np.zeros(6)
        self._sample = PoseStep(*pose_of(run.goal_orientation, state.x, state.v, zero))
        self.log: list[tuple[float, FloatArray, FloatArray]] = [
            (self._t, self._sample.position, self._sample.orientation)
        ]

    @property
    def finished(self) -> bool:
        """Whether the movement has reached its ``τ``."""
        return self.run.movement_time >= self.run.tau - 1e-9

    def _at(self, t: float) -> PoseStep:
        if t > self._t + 1e-12:
            self._sample = self.run.step(t - self._t)
            self._t = t
            self.log.append((t, self._sample.position, self._sample.orientation))
        return self._sample

    def position(self, t: float) -> tuple[FloatArray, FloatArray, FloatArray]:
        """``(p, ṗ, p̈)`` at ``t`` (world frame)."""
        sample = self._at(t)
        return sample.position, sample.velocity, sample.acceleration

    def orientation(self, t: float) -> tuple[FloatArray, FloatArray, FloatArray]:
        """``(R, ω, ω̇)`` at ``t`` (world frame)."""
        sample = self._at(t)
        R = quat.to_matrix(sample.orientation)
        return R, sample.angular_velocity, sample.angular_acceleration


def pose_tracking_step(
    robot: RobotModel,
    frame: str,
    reference: PoseReference,
    *,
    joints: str | Sequence[str] = "all",
    posture: ArrayLike | None = None,
    gain: float = 20.0,
    posture_gain: float = 1.0,
    limit_margin: float = 0.02,
    slack: float = 2.0,
    settle_speed: float = 1e-3,
    name: str = "pose tracking",
) -> ProgramStep:
    """The program step ``posture ◁ (position, orientation) ◁ joint limits`` on ``joints``
    that makes ``frame`` follow ``reference`` (gain ``gain``, 1/s, both trackers), the
    redundancy held near ``posture`` (default the robot's home posture). It converges once
    the reference has stopped; it times out ``slack`` s after the movement's ``τ``."""
    position = FramePositionTracking(robot, frame, reference.position, joints, gain=gain,
                                     settle_speed=settle_speed)  # fmt: skip
    orientation = FrameOrientationTracking(robot, frame, reference.orientation, joints,
                                           gain=gain, settle_speed=settle_speed)  # fmt: skip
    limits = JointLimits(robot, joints, margin=limit_margin)
    rest = Posture(robot, robot.q0 if posture is None else posture, joints, gain=posture_gain)
    timeout = reference.run.tau + positive(slack, "slack")
    return ProgramStep(name, stack(limits, (position, orientation), rest), timeout,
                       until=(position, orientation))  # fmt: skip


@dataclass(frozen=True, eq=False)
class PoseRun:
    """A Cartesian DMP followed by a frame in the simulator: the program run
    (``demonstration``), and at every control tick ``t`` (s, ``(m,)``) the DMP's pose
    (``positions`` ``(m, 3)``, ``orientations`` ``(m, 4)``) and the frame's measured one
    (``frame_positions``, ``frame_orientations``); ``position_error`` (m) and
    ``orientation_error`` (rad) ``(m,)`` between them."""

    demonstration: Demonstration
    t: FloatArray
    positions: FloatArray
    orientations: FloatArray
    frame_positions: FloatArray
    frame_orientations: FloatArray

    @property
    def position_error(self) -> FloatArray:
        """Distance of the frame's origin from the DMP's position (m)."""
        return np.linalg.norm(self.frame_positions - self.positions, axis=1)

    @property
    def orientation_error(self) -> FloatArray:
        """Angle of the frame's rotation from the DMP's orientation (rad)."""
        return quat.angle(self.frame_orientations, self.orientations)


def run_pose(
    sim: Simulator,
    run: CartesianDMPRun,
    frame: str,
    *,
    joints: str | Sequence[str] = "all",
    driver: DriverSettings = REFERENCE_DRIVER,
    gain: float = 20.0,
    posture_gain: float = 1.0,
    limit_margin: float = 0.02,
    slack: float = 2.0,
) -> PoseRun:
    """Follow ``run`` with ``frame`` on ``sim`` from now (:func:`pose_tracking_step` with
    these gains, margin and slack; the posture is where the robot starts), with
    ``driver``; returns the :class:`PoseRun`."""
    robot = sim.robot
    reference = PoseReference(run, sim.t)
    step = pose_tracking_step(robot, frame, reference, joints=joints, posture=sim.q, gain=gain,
                              posture_gain=posture_gain, limit_margin=limit_margin,
                              slack=slack)  # fmt: skip
    demo = run_program(ControlProgram(robot, [step], settings=driver), sim,
                       raise_on_failure=False)  # fmt: skip
    times = np.array([t for t, _, _ in reference.log])
    traj = demo.trajectory
    index = np.minimum(np.searchsorted(traj.t, times - 1e-9), traj.n_steps - 1)
    placements = [robot.frame_placement(traj.q[k], frame) for k in index]
    return PoseRun(
        demo,
        times,
        np.array([p for _, p, _ in reference.log]),
        np.array([q for _, _, q in reference.log]),
        np.array([m.translation for m in placements]),
        quat.from_matrix(np.array([m.rotation for m in placements])),
    )

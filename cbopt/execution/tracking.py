"""Following a joint reference in the simulator: the one place references meet the robot.

A *reference source* is anything that, called every simulator tick with the time and the
sensors, returns the joint reference ``(q_r, v_r, a_r)`` to follow over a set of joints
(:class:`ReferenceSource`): a recorded trajectory or a function of time
(:class:`TimedReference`), a DMP's online run (:class:`DMPReference`), a Control Basis
program (:class:`cbopt.cb.program.ProgramReference`), a monitored and recoverable DMP run
(:class:`~cbopt.execution.supervised.SupervisedReference`) or one whose phase is held at
its subgoals (:class:`~cbopt.execution.enforcement.EnforcedReference`). Each tick:

    (q_r, v_r, a_r) = source(t, sensors)                the source's own logic
    τ = JointTracker(q_r, v_r, a_r)(t, sensors)         computed torque (cbopt.sim.tracker)
    Simulator.step(τ)                                   the actuators limit τ, once

:class:`ReferenceTracking` is that controller ``(t, sensors) → τ``; :func:`follow` runs it
until the source has finished (plus ``settle`` seconds holding its last reference) or has
failed, and returns a :class:`TrackedRun`. Torques are limited in exactly one place, the
simulator's actuators, so every saturation is in the run's ``saturated`` mask and its
``"saturation"`` / ``"saturation_end"`` events, whichever source drove.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Protocol, runtime_checkable

import numpy as np
from numpy.typing import ArrayLike

from cbopt.cb.controllers import SampledReference
from cbopt.checks import FloatArray, positive
from cbopt.dmp.online import DMPRun
from cbopt.errors import InputError
from cbopt.model import RobotModel
from cbopt.sim import JointTracker, Sensors, SimTrajectory, Simulator
from cbopt.trajectory import Event, Trajectory

#: A joint reference ``(q_r, v_r, a_r)``: positions over the followed joints' ``q``
#: coordinates (or a full configuration ``(nq,)`` when every joint is followed), velocities
#: and accelerations over their DOF.
JointReference = tuple[ArrayLike, ArrayLike, ArrayLike]


@runtime_checkable
class ReferenceSource(Protocol):
    """What :class:`ReferenceTracking` follows (module docstring).

    Called once per simulator tick, in time order, with the tick's time (s) and sensors;
    returns the reference for that tick. ``finished`` turns true once the movement is
    over (the run then settles and ends); ``failure`` is a reason when it cannot go on
    (the run ends at once); ``pop_events`` hands over the events since the last call."""

    def __call__(self, t: float, sensors: Sensors) -> JointReference: ...

    @property
    def finished(self) -> bool: ...

    @property
    def failure(self) -> str | None: ...

    def pop_events(self) -> list[Event]: ...


class ReferenceTracking:
    """The controller ``(t, sensors) → τ`` that follows a :class:`ReferenceSource` with a
    computed-torque :class:`~cbopt.sim.JointTracker` (module docstring).

    Parameters
    ----------
    robot
        The robot.
    source
        The reference source.
    joints
        The joints the source's reference is over (a group, a joint or a list; ``None``:
        every joint, the reference then a full configuration); the others are held at
        ``hold`` (default the robot's home posture; :func:`follow` holds them where the
        run starts).
    kp, kd
        Tracker gains (1/s², 1/s; scalars or one per followed DOF; ``kd`` defaults to
        critical damping ``2√kp``).
    settle
        Seconds the run goes on, holding the last reference, after the source finished.
    """

    def __init__(
        self,
        robot: RobotModel,
        source: ReferenceSource,
        *,
        joints: str | Sequence[str] | None = None,
        kp: float | ArrayLike = 900.0,
        kd: float | ArrayLike | None = None,
        hold: ArrayLike | None = None,
        settle: float = 0.0,
    ) -> None:
        if not isinstance(source, ReferenceSource):
            raise InputError(
                "source must be a reference source: callable (t, sensors) -> (q, v, a) with "
                f"finished, failure and pop_events(); got {type(source).__name__}"
            )
        self.robot = robot
        self.source = source
        self.tracker = JointTracker(robot, kp=kp, kd=kd, joints=joints, hold=hold)
        self.settle = positive(settle, "settle", allow_zero=True)
        self.reference_log: list[FloatArray] = []
        self.ended_at: float | None = None
        self._now = 0.0

    @property
    def finished(self) -> bool:
        """Whether the run is over: the source failed, or finished ``settle`` s ago."""
        return self.source.failure is not None or (
            self.ended_at is not None and self._now >= self.ended_at + self.settle
        )

    def pop_events(self) -> list[Event]:
        """The source's events since the last call (the simulator logs them)."""
        return self.source.pop_events()

    def __call__(self, t: float, sensors: Sensors) -> FloatArray:
        self._now = t
        q, v, a = self.source(t, sensors)
        if self.ended_at is None and self.source.finished:
            self.ended_at = t
        tracker = self.tracker
        tracker.set_reference(q, v, a)
        self.reference_log.append(tracker.reference(t)[0])
        return tracker(t, sensors)


@dataclass(frozen=True, eq=False)
class TrackedRun:
    """A followed reference: the simulator's ``trajectory``, the full joint reference
    ``(n_steps, nq)`` the tracker followed at each sample, whether the source
    ``finished`` and its ``failure`` (``None`` unless it failed)."""

    trajectory: SimTrajectory
    reference: FloatArray
    finished: bool
    failure: str | None


def follow(
    sim: Simulator,
    source: ReferenceSource,
    *,
    joints: str | Sequence[str] | None = None,
    kp: float | ArrayLike = 900.0,
    kd: float | ArrayLike | None = None,
    settle: float = 0.0,
    max_duration: float,
    progress: bool = False,
) -> TrackedRun:
    """Follow ``source`` on ``sim`` from its current state (:class:`ReferenceTracking`;
    the joints outside ``joints`` held where they start) until the source failed, or
    finished and ``settle`` s have passed, or ``max_duration`` s (the longest it may take)
    ran out."""
    controller = ReferenceTracking(sim.robot, source, joints=joints, kp=kp, kd=kd, hold=sim.q,
                                   settle=settle)  # fmt: skip
    trajectory = sim.run(controller, max_duration, until=lambda: controller.finished,
                         progress=progress)  # fmt: skip
    n = trajectory.n_steps
    return TrackedRun(trajectory, np.array(controller.reference_log[:n]), source.finished,
                      source.failure)  # fmt: skip


class TimedReference:
    """A reference source playing a function of time: a :class:`~cbopt.trajectory.Trajectory`
    (its ``q``, ``v``, ``a``, linear between samples, at rest at its ends; time from its
    first sample) or a callable ``t ↦ (q, v, a)``, started at simulator time ``t0``.
    Finished ``duration`` s after ``t0`` (default: a trajectory's duration; a callable
    without one never finishes: give ``max_duration`` to :func:`follow`)."""

    def __init__(
        self,
        reference: Trajectory | Callable[[float], JointReference],
        *,
        t0: float = 0.0,
        duration: float | None = None,
    ) -> None:
        if isinstance(reference, Trajectory):
            self._function: Callable[[float], JointReference] = SampledReference(
                reference.t - reference.t[0], reference.q, reference.v, reference.a
            )
            duration = reference.duration if duration is None else duration
        elif callable(reference):
            self._function = reference
        else:
            raise InputError(
                f"reference must be a Trajectory or a callable of time, got {reference!r}"
            )
        self.t0 = float(t0)
        self.duration = None if duration is None else positive(duration, "duration",
                                                               allow_zero=True)  # fmt: skip
        self._now = self.t0
        self.failure: str | None = None

    @property
    def finished(self) -> bool:
        return self.duration is not None and self._now - self.t0 >= self.duration - 1e-12

    def pop_events(self) -> list[Event]:
        return []

    def __call__(self, t: float, sensors: Sensors) -> JointReference:
        self._now = t
        return self._function(t - self.t0)


class DMPReference:
    """A reference source stepping a DMP's online run (:meth:`cbopt.dmp.DMP.start`) by
    ``dt`` per tick: the first tick gives the run's start (at rest in acceleration), each
    later one the state one ``dt`` further along, so tick ``k`` is the movement at
    ``k · dt``. Finished once the movement has reached its ``τ``.

    ``measured`` (``sensors ↦`` the DMP's DOF as measured, e.g. ``lambda s: s.q[idx]``)
    hands the measurement to the run's couplings before every step
    (:meth:`cbopt.dmp.DMPRun.observe`: phase stopping on the tracking error)."""

    def __init__(
        self,
        run: DMPRun,
        dt: float,
        *,
        measured: Callable[[Sensors], ArrayLike] | None = None,
    ) -> None:
        if not isinstance(run, DMPRun):
            raise InputError(f"run must be a DMPRun (DMP.start()), got {type(run).__name__}")
        if measured is not None and not callable(measured):
            raise InputError(f"measured must be a callable of the sensors, got {measured!r}")
        self.run = run
        self.dt = positive(dt, "dt")
        self.measured = measured
        self._started = False
        self.failure: str | None = None

    @property
    def finished(self) -> bool:
        return self.run.movement_time >= self.run.tau - 1e-9

    def pop_events(self) -> list[Event]:
        return []

    def __call__(self, t: float, sensors: Sensors) -> JointReference:
        if not self._started:
            self._started = True
            state = self.run.state
            return state.x, state.v, np.zeros(self.run.n_dof)
        if self.measured is not None:
            self.run.observe(np.asarray(self.measured(sensors), dtype=np.float64))
        return self.run.step(self.dt)

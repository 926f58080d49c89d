"""A DMP executed with its subgoals enforced: the phase held at each subgoal until its
predicate holds (:class:`~cbopt.dmp.enforce.SubgoalEnforcer`), in the simulator.

:class:`EnforcedReference` is the enforcer as a reference source of
:mod:`cbopt.execution.tracking`: the first tick gives the DMP's start, every later tick
steps the enforcer by the simulator's ``dt`` with the measured positions of the DMP's
joints and the sensors (what the subgoals' predicates read: contact forces, the box
pose …). :func:`run_enforced` follows it from the simulator's current state and returns
the run with the enforcement report.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import NamedTuple

import numpy as np

from cbopt.checks import positive
from cbopt.dmp.enforce import EnforcementReport, SubgoalEnforcer
from cbopt.dmp.limits import MotionLimits
from cbopt.dmp.online import StepResult
from cbopt.errors import InputError, ShapeError
from cbopt.execution.tracking import follow
from cbopt.model import RobotModel
from cbopt.sim import Sensors, SimTrajectory, Simulator
from cbopt.trajectory import Event


class EnforcedReference:
    """The reference source of an enforced run (module docstring): ``enforcer`` (a
    :class:`~cbopt.dmp.SubgoalEnforcer`) steps the DMP for ``joints`` of ``robot`` (the
    DMP's DOF, in order), ticking every ``dt`` seconds."""

    def __init__(
        self,
        enforcer: SubgoalEnforcer,
        robot: RobotModel,
        joints: str | Sequence[str],
        dt: float,
    ) -> None:
        if not isinstance(enforcer, SubgoalEnforcer):
            raise InputError(f"enforcer must be a SubgoalEnforcer, got {type(enforcer).__name__}")
        self.enforcer = enforcer
        self.dt = positive(dt, "dt")
        self._iq = robot.q_indices(joints)
        if self._iq.size != enforcer.reference.x.size:
            raise ShapeError(
                f"joints {joints!r} have {self._iq.size} coordinates, the DMP "
                f"{enforcer.reference.x.size} DOF"
            )
        self._started = False
        self.failure: str | None = None

    @property
    def finished(self) -> bool:
        """Whether the movement has ended with every subgoal dealt with."""
        return self.enforcer.finished

    def pop_events(self) -> list[Event]:
        return self.enforcer.pop_events()

    def __call__(self, t: float, sensors: Sensors) -> StepResult:
        if self._started:
            self.enforcer.step(self.dt, np.asarray(sensors.q)[self._iq], sensors)
        self._started = True
        return self.enforcer.reference


class EnforcedRun(NamedTuple):
    """A DMP executed with its subgoals enforced: the simulated ``trajectory`` and the
    enforcer's ``report``."""

    trajectory: SimTrajectory
    report: EnforcementReport


def run_enforced(
    enforcer: SubgoalEnforcer,
    sim: Simulator,
    *,
    joints: str | Sequence[str],
    kp: float = 900.0,
    settle: float = 0.3,
    max_duration: float | None = None,
    progress: bool = False,
) -> EnforcedRun:
    """Execute ``enforcer``'s DMP on ``sim`` from its current state, following ``joints``
    with the computed-torque tracker of stiffness ``kp`` and holding the others where they
    start, until the movement has ended and ``settle`` s have passed. ``max_duration``
    defaults to ``τ`` plus the longest wait at every subgoal plus 2 s. Every subgoal's
    positions must lie within the joints' limits (a
    :class:`~cbopt.errors.LimitError` names the subgoal, the joint and its limits)."""
    source = EnforcedReference(enforcer, sim.robot, joints, sim.dt)
    limits = MotionLimits.of(sim.robot, joints)
    for k, subgoal in enumerate(enforcer.subgoals):
        limits.check_positions(subgoal.q, f"subgoal {subgoal.name or k + 1!r}")
    if max_duration is None:
        waits = enforcer.settings.max_wait * len(enforcer.subgoals)
        max_duration = enforcer.tau + waits + 2.0
    run = follow(sim, source, joints=joints, kp=kp, settle=settle, max_duration=max_duration,
                 progress=progress)  # fmt: skip
    return EnforcedRun(run.trajectory, enforcer.report())

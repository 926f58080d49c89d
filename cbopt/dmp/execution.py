"""A monitored DMP executed in the simulator: DMP (online) → :class:`Supervisor` (error
monitor + recovery) → :class:`~cbopt.sim.JointTracker` → :class:`~cbopt.sim.Simulator`.

Every simulator step is one control tick: the supervisor reads the measured angles of the
DMP's joints (and, for a deflection, the configuration and the contact forces), returns the
reference ``(x, ẋ, ẍ)``, and the computed-torque tracker follows it (the other joints are
held at their posture). The run ends ``settle`` seconds after the supervisor finished
(the DMP reached ``τ``, or the run is blocked) or at ``max_duration``. This module joins
``dmp`` and ``sim`` (the design's direction: ``dmp`` may use ``sim``, never ``cb``).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from cbopt.checks import FloatArray, positive
from cbopt.dmp.supervisor import MODES, NominalOffset, Supervisor
from cbopt.errors import InputError
from cbopt.sim import JointTracker, Sensors, SimTrajectory, Simulator
from cbopt.trajectory import Event


@dataclass(frozen=True, eq=False)
class SupervisedRun:
    """A monitored execution: the simulator's ``trajectory``; per sample (tick), each
    ``(n, n_dof)``, the ``measured`` state of the DMP's joints, the DMP state it was
    ``compared`` with, the ``desired`` state the monitor tested against (that plus the
    nominal offset) and the ``reference`` the tracker followed; the DMP's phase ``s``
    ``(n,)`` and the supervisor's ``mode`` (index into :data:`~cbopt.dmp.supervisor.MODES`,
    ``(n,)``); the ``outcome`` (``"completed"``, ``"blocked"`` or ``"running"`` when
    ``max_duration`` ran out) and the counts."""

    trajectory: SimTrajectory
    measured: FloatArray
    compared: FloatArray
    desired: FloatArray
    reference: FloatArray
    s: FloatArray
    mode: np.ndarray
    outcome: str
    reversals: int
    deflections: int
    detections: int

    @property
    def events(self) -> tuple[Event, ...]:
        """Every event of the run (the supervisor's and the simulator's), in time order."""
        return self.trajectory.events

    def events_of(self, *kinds: str) -> list[Event]:
        """The events of the given kinds."""
        return [e for e in self.events if e.kind in kinds]

    def samples_in(self, mode: str) -> np.ndarray:
        """Indices of the samples the supervisor spent in ``mode``."""
        if mode not in MODES:
            raise InputError(f"unknown mode {mode!r}; expected one of {MODES}")
        return np.flatnonzero(self.mode == MODES.index(mode))


def nominal_offset(run: SupervisedRun, dt: float) -> NominalOffset:
    """The :class:`NominalOffset` of an unobstructed run ticking every ``dt`` seconds: at
    movement tick ``i`` the measured state minus the DMP state it was compared with. The
    run must have played
    forwards only, so tick ``i`` is movement time ``i dt``; the offset is exact there."""
    if run.samples_in("reversing").size or run.samples_in("deflecting").size:
        raise InputError("the nominal offset must come from a run without recoveries")
    n = run.s.size
    return NominalOffset(np.arange(n) * positive(dt, "dt"), run.measured - run.compared)


class SupervisedController:
    """The controller ``(t, sensors) → τ`` of a supervised run (module docstring)."""

    def __init__(self, supervisor: Supervisor, tracker: JointTracker, settle: float) -> None:
        self.supervisor, self.tracker = supervisor, tracker
        robot = tracker.robot
        self._iq = robot.q_indices(tracker.joints)
        if self._iq.size != supervisor.dmp.n_dof:
            raise InputError(
                f"the tracker drives {self._iq.size} coordinates ({tracker.joints}), the DMP "
                f"has {supervisor.dmp.n_dof} DOF"
            )
        self._wants_contacts = supervisor.needs_contacts
        self._settle = positive(settle, "settle", allow_zero=True)
        self.ended_at: float | None = None
        self._now = 0.0
        self.log: list[tuple[FloatArray, FloatArray, FloatArray, FloatArray, float, int]] = []
        self._modes = {m: i for i, m in enumerate(MODES)}

    @property
    def finished(self) -> bool:
        return self.ended_at is not None and self._now >= self.ended_at + self._settle

    def pop_events(self) -> list[Event]:
        return self.supervisor.pop_events()

    def __call__(self, t: float, sensors: Sensors) -> FloatArray:
        sup = self.supervisor
        self._now = t
        x = sensors.q[self._iq]
        compared = sup.compared
        desired = sup.desired(compared)
        if self._wants_contacts:
            ref = sup.tick(x, sensors.q, sensors.contact_forces)
        else:
            ref = sup.tick(x)
        if self.ended_at is None and sup.finished:
            self.ended_at = t
        self.log.append((x, compared, desired, ref.x, sup.dmp.s, self._modes[sup.mode]))
        self.tracker.set_reference(ref.x, ref.v, ref.a)
        return self.tracker(t, sensors)


def run_supervised(
    supervisor: Supervisor,
    sim: Simulator,
    *,
    joints: str | Sequence[str],
    kp: float = 900.0,
    settle: float = 0.5,
    max_duration: float | None = None,
    progress: bool = False,
) -> SupervisedRun:
    """Execute ``supervisor``'s DMP on ``sim`` (its tick must equal ``sim.dt``), tracking
    ``joints`` (the DMP's DOF, in order) with a :class:`~cbopt.sim.JointTracker` of
    stiffness ``kp`` and holding every other joint where it starts. ``max_duration``
    defaults to three times ``τ`` plus ``settle``."""
    if abs(supervisor.dt - sim.dt) > 1e-12:
        raise InputError(
            f"the supervisor ticks every {supervisor.dt} s, the simulator every {sim.dt} s"
        )
    tracker = JointTracker(sim.robot, kp=kp, joints=joints, hold=sim.q)
    controller = SupervisedController(supervisor, tracker, settle)
    limit = 3.0 * supervisor.tau + settle if max_duration is None else max_duration
    trajectory = sim.run(controller, limit, until=lambda: controller.finished, progress=progress)
    n = trajectory.n_steps
    measured, compared, desired, reference, s, mode = zip(*controller.log[:n], strict=True)
    return SupervisedRun(
        trajectory=trajectory,
        measured=np.array(measured),
        compared=np.array(compared),
        reference=np.array(reference),
        desired=np.array(desired),
        s=np.array(s),
        mode=np.array(mode),
        outcome=supervisor.outcome,
        reversals=supervisor.reversals,
        deflections=supervisor.deflections,
        detections=supervisor.detections,
    )

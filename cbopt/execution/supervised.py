"""A monitored DMP executed in the simulator: DMP (online) →
:class:`~cbopt.dmp.supervisor.Supervisor` (error monitor + recovery) → the reference
follower of :mod:`cbopt.execution.tracking` → :class:`~cbopt.sim.Simulator`.

Every simulator step is one control tick: :class:`SupervisedReference` hands the supervisor
the measured angles of the DMP's joints (and, for a deflection, the configuration and the
contact forces) and returns its reference ``(x, ẋ, ẍ)``, which the computed-torque tracker
follows (the other joints are held at their posture). At tick ``k`` the reference is the
state the supervisor compares the measured one with — the DMP at movement tick ``k`` in the
nominal mode, as every DMP source of :mod:`cbopt.execution` gives it — and the tick then
advances the supervisor. :func:`run_supervised` ends the run ``settle`` seconds after the
supervisor finished (the DMP reached ``τ``, or the run is blocked) or at ``max_duration``.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike

from cbopt.checks import FloatArray, positive
from cbopt.dmp.online import StepResult
from cbopt.dmp.supervisor import MODES, NominalOffset, Supervisor
from cbopt.errors import InputError
from cbopt.execution.tracking import follow
from cbopt.model import RobotModel
from cbopt.sim import Sensors, SimTrajectory, Simulator
from cbopt.trajectory import Event


@dataclass(frozen=True, eq=False)
class SupervisedRun:
    """A monitored execution: the simulator's ``trajectory``; per sample (tick), each
    ``(n, n_dof)``, the ``measured`` state of the DMP's joints, the DMP state it was
    ``compared`` with, the ``desired`` state the monitor tested against (that plus the
    nominal offset) and the ``reference`` the tracker followed; the DMP's phase ``s``
    ``(n,)`` and the supervisor's ``mode`` (index into :data:`~cbopt.dmp.supervisor.MODES`,
    ``(n,)``); the ``outcome`` (``"completed"``, ``"blocked"`` or ``"running"`` when
    ``max_duration`` ran out) and the counts: ``reversals`` (retries), ``deflections``,
    ``detections``, ``retreats`` (the back-off after the run was blocked, 0 or 1)."""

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
    retreats: int = 0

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


def nominal_forces(run: SupervisedRun, links: Sequence[str], dt: float) -> NominalOffset:
    """The contact-force magnitude (N) each of ``links`` felt at every movement tick of an
    unobstructed run ticking every ``dt`` seconds (one column per link): the ``nominal``
    of a :class:`~cbopt.dmp.ForceBound`. The run must have played forwards only."""
    if run.samples_in("reversing").size or run.samples_in("deflecting").size:
        raise InputError("the nominal forces must come from a run without recoveries")
    forces = run.trajectory.contact_forces
    missing = [link for link in links if link not in forces]
    if missing:
        raise InputError(f"the run records no contact force on {missing}; it has {list(forces)}")
    values = np.column_stack([np.linalg.norm(forces[link], axis=1) for link in links])
    return NominalOffset(np.arange(values.shape[0]) * positive(dt, "dt"), values)


class SupervisedReference:
    """The reference source of a supervised run (module docstring): per tick the
    ``supervisor``'s reference for ``joints`` of ``robot`` (the DMP's DOF, in order), and
    a log of what
    it compared (:attr:`log`: measured, compared, desired, reference, phase, mode)."""

    def __init__(
        self, supervisor: Supervisor, robot: RobotModel, joints: str | Sequence[str]
    ) -> None:
        if not isinstance(supervisor, Supervisor):
            raise InputError(f"supervisor must be a Supervisor, got {type(supervisor).__name__}")
        self.supervisor = supervisor
        self._iq = robot.q_indices(joints)
        if self._iq.size != supervisor.dmp.n_dof:
            raise InputError(
                f"{joints!r} have {self._iq.size} coordinates, the DMP has "
                f"{supervisor.dmp.n_dof} DOF"
            )
        self._wants_contacts = supervisor.needs_contacts
        self.log: list[tuple[FloatArray, FloatArray, FloatArray, FloatArray, float, int]] = []
        self._modes = {m: i for i, m in enumerate(MODES)}
        self.failure: str | None = None

    @property
    def finished(self) -> bool:
        """Whether the supervisor has finished (the DMP done, or blocked and backed off)."""
        return self.supervisor.finished

    def pop_events(self) -> list[Event]:
        return self.supervisor.pop_events()

    def __call__(self, t: float, sensors: Sensors) -> StepResult:
        sup = self.supervisor
        x = sensors.q[self._iq]
        ref = sup.reference
        desired = sup.desired(ref.x)
        phase, mode = sup.run.s, self._modes[sup.mode]
        if self._wants_contacts:
            sup.tick(x, sensors.q, sensors.contact_forces)
        else:
            sup.tick(x)
        self.log.append((x, ref.x, desired, ref.x, phase, mode))
        return ref


def run_supervised(
    supervisor: Supervisor,
    sim: Simulator,
    *,
    joints: str | Sequence[str],
    kp: float | ArrayLike = 900.0,
    settle: float = 0.5,
    max_duration: float | None = None,
    progress: bool = False,
) -> SupervisedRun:
    """Execute ``supervisor``'s DMP on ``sim`` (its tick must equal ``sim.dt``), following
    ``joints`` (the DMP's DOF, in order) with the computed-torque tracker of stiffness
    ``kp`` (1/s², a scalar or one per DOF of ``joints``, e.g. stiffer light fingers;
    :func:`~cbopt.execution.tracking.follow`) and holding every other joint where it
    starts. ``max_duration`` defaults to three times ``τ`` plus ``settle``."""
    if abs(supervisor.dt - sim.dt) > 1e-12:
        raise InputError(
            f"the supervisor ticks every {supervisor.dt} s, the simulator every {sim.dt} s"
        )
    source = SupervisedReference(supervisor, sim.robot, joints)
    limit = 3.0 * supervisor.tau + settle if max_duration is None else max_duration
    run = follow(sim, source, joints=joints, kp=kp, settle=settle, max_duration=limit,
                 progress=progress)  # fmt: skip
    trajectory = run.trajectory
    n = trajectory.n_steps
    measured, compared, desired, reference, s, mode = zip(*source.log[:n], strict=True)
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
        retreats=supervisor.retreats,
    )

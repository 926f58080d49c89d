"""Control programs: composite controllers run in sequence, each until it has converged.

A :class:`ControlProgram` is the Control Basis' unit of behaviour: a list of
:class:`ProgramStep` s, each a composite controller (``φ2 ◁ φ1 …``) and a timeout. Its
:class:`ProgramReference` turns it into a joint reference, tick after tick:

- every control period the current step's composite is solved by the
  :class:`~cbopt.cb.HierarchicalQP` at the *measured* state, giving a joint velocity
  command ``v_c``;
- the command is integrated into a joint reference, ``q_r ← q_r ⊕ v_c Δt``, with
  ``v_r = v_c``, which a computed-torque tracker follows
  (:func:`cbopt.execution.run_program` runs it in the simulator). Where a hand is
  blocked — by the box it squeezes — the reference runs ahead of the measured posture and
  the tracking error turns into contact force: the squeeze controller's admittance closes
  the loop on the measured force;
- the step ends when every controller of its composite reports the predicate value 1
  (:mod:`cbopt.cb.convergence`), and the next step starts from there; a step that has not
  converged after its timeout fails the program.

A run records a :class:`Demonstration`: the simulated trajectory, the controller events
(``start``, ``converged``, ``timeout`` — the candidate subgoals of a movement), the motor
command and which step produced each sample. :func:`tracking_step` is the one-step program
that follows a recorded joint trajectory under the joint-limit level (how a DMP's rollout
is executed with the Control Basis' protection, :data:`REFERENCE_DRIVER`).
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field, replace
from typing import NamedTuple

import numpy as np
from numpy.typing import ArrayLike

from cbopt.cb.composite import Composite, stack
from cbopt.cb.controllers import Controller, JointLimits, SampledReference, TrajectoryTracking
from cbopt.cb.convergence import ConvergenceSettings, Status
from cbopt.cb.hierarchical_qp import ControllerReport, HierarchicalQP, HQPSettings
from cbopt.checks import FloatArray, as_array, positive
from cbopt.errors import InputError, SimulationError, UnknownNameError
from cbopt.model import RobotModel
from cbopt.sim import Sensors, SimTrajectory
from cbopt.trajectory import Event, Trajectory

#: ``Demonstration.step_index`` of the samples recorded after the program ended.
AFTER_PROGRAM = -1


class ProgramFailure(SimulationError):
    """A program did not complete: a step timed out, or converged away from its goal."""


class ProgramTimeoutError(ProgramFailure):
    """A program step did not converge within its timeout."""


class ProgramStalledError(ProgramFailure):
    """A program step converged (its controllers stopped asking for motion) with a goal
    controller away from its goal: at the closest point the limits and the levels above
    let it come to, not at the goal (residuals in the message)."""


#: How a program run ended (:attr:`Demonstration.outcome`).
OUTCOMES = ("completed", "stalled", "timeout")


@dataclass(frozen=True)
class ProgramStep:
    """One step of a program: ``composite`` runs until every controller of ``until`` (by
    default all of the composite's) reports 1, for at most ``timeout`` seconds.

    Naming the step's goal controllers in ``until`` leaves out those that only shape the
    motion in the null space of the others (a posture at the lowest priority may keep
    drifting while a squeeze holds its force) — as the Control Basis judges a composite by
    the predicate of the controller that defines it.
    """

    name: str
    composite: Composite
    timeout: float = 5.0
    until: tuple[Controller, ...] = ()

    def __post_init__(self) -> None:
        if not self.name:
            raise InputError("a program step needs a name")
        composite = Composite.of(self.composite)
        object.__setattr__(self, "composite", composite)
        positive(self.timeout, f"timeout of step {self.name!r}")
        until = tuple(self.until) or composite.controllers
        members = {id(c) for c in composite.controllers}
        for c in until:
            if id(c) not in members:
                raise InputError(f"step {self.name!r} waits for {c.name}, which it does not run")
        object.__setattr__(self, "until", until)


@dataclass(frozen=True)
class DeferredStep:
    """A step bound to the sensors when it starts: ``make(sensors)`` returns the
    :class:`ProgramStep` to run (the Control Basis binds a controller's σ resources at run
    time — e.g. hand targets read from the box pose sensor at the start of a grasp).
    ``timeout`` bounds the made step's own."""

    name: str
    make: Callable[[Sensors], ProgramStep]
    timeout: float = 5.0

    def __post_init__(self) -> None:
        positive(self.timeout, f"timeout of step {self.name!r}")

    def bind(self, sensors: Sensors, robot: RobotModel) -> ProgramStep:
        step = self.make(sensors)
        if not isinstance(step, ProgramStep) or step.composite.robot is not robot:
            raise InputError(
                f"deferred step {self.name!r} must make a ProgramStep for {robot.name!r}"
            )
        return replace(step, name=self.name) if step.name != self.name else step


@dataclass(frozen=True)
class DriverSettings:
    """How a program drives the simulated robot (see the module docstring)."""

    control_period: int = 5
    """Simulator steps per HQP solve (the command is held in between)."""
    kp: float = 900.0
    """Joint-tracker stiffness (1/s²); damping is critical, ``2√kp``."""
    joint_kp: Mapping[str, float] = field(default_factory=dict)
    """Stiffness of some joints instead (group or joint name → 1/s²), e.g. light fingers
    that must squeeze: the tracker's force per unit of reference offset is ``M kp``, so a
    15 g finger at 900/s² gives 13.5 N/m."""
    settle: float = 0.3
    """Seconds recorded after the last step converged (the robot holds its reference)."""
    feedback: str = "measured"
    """What the controllers read: ``"measured"`` — the sensed ``q, v`` (the Control Basis'
    closed loop; a blocked joint makes the reference run ahead, which is how a squeeze
    builds force) — or ``"reference"`` — the reference ``q_r`` and command itself, with
    the sensed contact forces (a kinematic loop that shapes a safe reference, e.g. for
    replaying a DMP under the joint-limit level: the tracker alone turns the offset to the
    measured posture into force)."""

    def __post_init__(self) -> None:
        if self.feedback not in ("measured", "reference"):
            raise InputError(f"feedback must be 'measured' or 'reference', got {self.feedback!r}")
        if int(self.control_period) != self.control_period or self.control_period < 1:
            raise InputError(f"control_period must be an integer ≥ 1, got {self.control_period}")
        positive(self.kp, "kp")
        positive(self.settle, "settle", allow_zero=True)
        for name, value in self.joint_kp.items():
            positive(value, f"joint_kp[{name!r}]")

    def gains(self, robot: RobotModel) -> FloatArray:
        """The tracker stiffness per velocity DOF ``(nv,)``: ``kp``, with the joints named
        in ``joint_kp`` (in the order given) set to theirs."""
        kp = np.full(robot.nv, float(self.kp))
        for name, value in self.joint_kp.items():
            kp[robot.v_indices(name)] = value
        return kp


@dataclass(frozen=True, eq=False)
class Demonstration:
    """A recorded run of a program.

    ``step_index[k]`` is the index into ``steps`` of the step that produced sample ``k``
    (:data:`AFTER_PROGRAM` once the program ended); ``reference[k]`` is the joint
    reference ``q_r`` ``(nq,)`` the tracker followed at sample ``k`` — the motor command,
    which differs from the measured ``trajectory.q`` where a hand presses on something.
    ``outcome`` is ``"completed"`` (every step converged with its goal controllers reached),
    ``"stalled"`` (a step converged with a goal controller away from its goal) or
    ``"timeout"`` (a step did not converge in time), and ``failure`` says why in words;
    ``reports`` holds, per step that ended, its controllers'
    :class:`~cbopt.cb.hierarchical_qp.ControllerReport` at its end (residuals, reached,
    blocked).
    """

    trajectory: SimTrajectory
    steps: tuple[str, ...]
    step_index: np.ndarray
    reference: FloatArray
    outcome: str
    failure: str | None = None
    reports: Mapping[str, tuple[ControllerReport, ...]] = field(default_factory=dict)

    def __post_init__(self) -> None:
        if self.outcome not in OUTCOMES:
            raise InputError(f"outcome must be one of {OUTCOMES}, got {self.outcome!r}")
        if (self.outcome == "completed") != (self.failure is None):
            raise InputError("a completed demonstration has no failure, a failed one has one")
        n = self.trajectory.n_steps
        index = np.asarray(self.step_index, dtype=int)
        if index.shape != (n,):
            raise InputError(
                f"step_index must have one entry per sample ({n}), got shape {index.shape}"
            )
        object.__setattr__(self, "step_index", index)
        reference = as_array(self.reference, "reference", (n, self.trajectory.q.shape[1]))
        object.__setattr__(self, "reference", reference)

    @property
    def completed(self) -> bool:
        """Whether every step converged with its goal controllers reached."""
        return self.outcome == "completed"

    @property
    def final_reference(self) -> FloatArray:
        """The joint reference the tracker held at the end ``(nq,)``: start the next
        program from it to keep a grip (the squeeze lives in the reference's offset)."""
        return self.reference[-1].copy()

    @property
    def events(self) -> tuple[Event, ...]:
        """Every event of the run (the program's and the simulator's), in time order."""
        return self.trajectory.events

    def controller_events(self) -> list[Event]:
        """The program's own events: ``start``, ``converged``, ``stalled``, ``timeout``,
        ``completed``."""
        kinds = {"start", "converged", "stalled", "timeout", "completed"}
        return [e for e in self.events if e.kind in kinds and e.data.get("program")]

    def report(self, step: str, controller: str) -> ControllerReport:
        """The report of the controller named ``controller`` at the end of ``step``."""
        if step not in self.reports:
            raise UnknownNameError("step that ended", step, list(self.reports))
        for report in self.reports[step]:
            if report.name == controller:
                return report
        raise UnknownNameError(f"controller of step {step!r}", controller,
                               [r.name for r in self.reports[step]])  # fmt: skip

    def samples_of(self, step: str) -> np.ndarray:
        """Indices of the samples produced by ``step``."""
        if step not in self.steps:
            raise InputError(f"no step {step!r}; the program's steps are {list(self.steps)}")
        return np.flatnonzero(self.step_index == self.steps.index(step))

    def step_spans(self) -> dict[str, tuple[float, float]]:
        """``step → (start, end)`` times (s) of the steps that ran."""
        t = self.trajectory.t
        spans = {}
        for i, name in enumerate(self.steps):
            k = np.flatnonzero(self.step_index == i)
            if k.size:
                spans[name] = (float(t[k[0]]), float(t[k[-1]]))
        return spans


class _Reference(NamedTuple):
    """The reference state, read by the controllers in ``feedback="reference"`` mode."""

    t: float
    q: FloatArray
    v: FloatArray
    contact_forces: Mapping[str, FloatArray]


class ProgramReference:
    """The joint reference of a running program, one simulator tick at a time (module
    docstring): a reference source of :mod:`cbopt.execution`, called with the time and the
    sensors, returning ``(q_r (nq,), v_r (nv,), a_r (nv,))`` over every joint.

    :attr:`finished` turns true when the last step has converged with its goal
    controllers reached, or a step has converged away from its goal (:attr:`stall` says
    which, with the residuals) — the run then settles for ``settings.settle`` s holding
    the last reference; :attr:`failure` says why a step timed out (the run ends at once).
    Its events (``pop_events``: ``start``, ``converged``, ``stalled``, ``timeout``,
    ``completed``; convergence and stall events carry the goal controllers' residuals) go
    to the simulator's log; :attr:`reference_log` holds the motor command ``q_r`` at the
    start of each tick, :attr:`step_log` the step index and :attr:`reports` each ended
    step's controller reports.
    """

    def __init__(self, program: ControlProgram, dt: float, q_ref: ArrayLike) -> None:
        self.program = program
        self.dt = positive(dt, "dt")
        robot = program.robot
        self.hqp = HierarchicalQP(robot, program.hqp_settings)  # fresh predicates
        self.current: ProgramStep | None = None
        self.q_ref = robot.check_q(q_ref, "q_ref").copy()
        self.reference_log: list[FloatArray] = []
        self.v_cmd = np.zeros(robot.nv)
        self._zero = np.zeros(robot.nv)
        self.step = 0
        self.step_start = 0.0
        self.tick = 0
        self.failure: str | None = None
        self.stall: str | None = None
        self.ended_at: float | None = None
        self.step_log: list[int] = []
        self.reports: dict[str, tuple[ControllerReport, ...]] = {}
        self._events: list[Event] = []
        self._started = False

    @property
    def finished(self) -> bool:
        """Whether the program has ended converged (completed, or stalled)."""
        return self.ended_at is not None

    @property
    def outcome(self) -> str:
        """``"completed"``, ``"stalled"``, ``"timeout"``, or ``"running"``."""
        if self.failure is not None:
            return "timeout"
        if self.ended_at is None:
            return "running"
        return "stalled" if self.stall is not None else "completed"

    @property
    def completed(self) -> bool:
        """Whether every step converged with its goal controllers reached."""
        return self.outcome == "completed"

    def _emit(self, t: float, kind: str, source: str, **data: object) -> None:
        self._events.append(Event(float(t), kind, source, {"program": True, **data}))

    def pop_events(self) -> list[Event]:
        """The program's events since the last call."""
        events, self._events = self._events, []
        return events

    def _start(self, t: float, sensors: Sensors) -> None:
        planned = self.program.steps[self.step]
        self.current = (
            planned.bind(sensors, self.program.robot)
            if isinstance(planned, DeferredStep)
            else planned
        )
        self.step_start = t
        self.hqp.restart()  # each step's predicates start over, whoever ran before
        self._emit(t, "start", planned.name, step=self.step)

    def _control(self, t: float, sensors: Sensors) -> None:
        steps = self.program.steps
        if not self._started:
            self._started = True
            self._start(t, sensors)
        step = self.current
        assert step is not None
        settings = self.program.settings
        control_dt = self.dt * settings.control_period
        read: Sensors | _Reference = sensors  # what the controllers read
        if settings.feedback == "reference":
            read = _Reference(t, self.q_ref, self.v_cmd, sensors.contact_forces)
        hqp = self.hqp
        self.v_cmd = hqp.solve(read, step.composite, control_dt)
        if all(hqp.status(c) is Status.CONVERGED for c in step.until):
            self.reports[step.name] = tuple(hqp.report(c) for c in step.composite.controllers)
            goals = [hqp.report(c) for c in step.until]
            residuals = {r.name: r.residual for r in goals}
            away = [r for r in goals if not r.reached]
            if away:
                self.stall = f"step {step.name!r} converged away from its goal: " + "; ".join(
                    f"{r.name} residual {r.residual:.4g} > tolerance {r.tolerance:.4g}"
                    for r in away
                )
                self.ended_at = t
                self.v_cmd = np.zeros_like(self.v_cmd)
                self._emit(t, "stalled", step.name, step=self.step, residuals=residuals,
                           away=[r.name for r in away])  # fmt: skip
                return
            self._emit(t, "converged", step.name, step=self.step, duration=t - self.step_start,
                       residuals=residuals)  # fmt: skip
            self.step += 1
            if self.step == len(steps):
                self.ended_at = t
                self.v_cmd = np.zeros_like(self.v_cmd)
                self._emit(t, "completed", "program", duration=t)
                return
            self._start(t, sensors)
        elif t - self.step_start > step.timeout:
            controllers = step.composite.controllers
            self.reports[step.name] = tuple(hqp.report(c) for c in controllers)
            states = {c.name: str(hqp.status(c)) for c in controllers}
            blocked = [c.name for c in controllers if hqp.blocked(c)]
            self.failure = (
                f"step {step.name!r} did not converge within {step.timeout} s (predicates "
                f"{states}" + (f"; blocked: {', '.join(blocked)}" if blocked else "") + ")"
            )
            self._emit(t, "timeout", step.name, step=self.step, predicates=states,
                       blocked=blocked)  # fmt: skip
            self.v_cmd = np.zeros_like(self.v_cmd)

    def __call__(self, t: float, sensors: Sensors) -> tuple[FloatArray, FloatArray, FloatArray]:
        running = self.ended_at is None and self.failure is None
        if running and self.tick % self.program.settings.control_period == 0:
            self._control(t, sensors)
            running = self.ended_at is None and self.failure is None
        self.tick += 1
        self.step_log.append(self.step if self.ended_at is None else AFTER_PROGRAM)
        self.reference_log.append(self.q_ref)
        if running:
            self.q_ref = self.program.robot.integrate(self.q_ref, self.v_cmd * self.dt)
            return self.q_ref, self.v_cmd, self._zero
        return self.q_ref, self._zero, self._zero  # hold the last reference


class ControlProgram:
    """A sequence of composite controllers (module docstring); run it in the simulator
    with :func:`cbopt.execution.run_program`.

    >>> program = ControlProgram(ubot, [("reach", posture.subject_to(reach)),
    ...                                 ("squeeze", hold.subject_to(squeeze))])
    >>> demo = run_program(program, sim)
    """

    def __init__(
        self,
        robot: RobotModel,
        steps: Sequence[ProgramStep | DeferredStep | tuple],
        *,
        settings: DriverSettings | None = None,
        hqp_settings: HQPSettings | None = None,
    ) -> None:
        self.robot = robot
        parsed = [
            s if isinstance(s, ProgramStep | DeferredStep) else ProgramStep(*s) for s in steps
        ]
        if not parsed:
            raise InputError("a control program needs at least one step")
        names = [s.name for s in parsed]
        if len(set(names)) != len(names):
            raise InputError(f"step names must be unique, got {names}")
        for s in parsed:
            if isinstance(s, ProgramStep) and s.composite.robot is not robot:
                raise InputError(
                    f"step {s.name!r} drives {s.composite.robot.name!r}, not {robot.name!r}"
                )
        self.steps: tuple[ProgramStep | DeferredStep, ...] = tuple(parsed)
        self.settings = settings or DriverSettings()
        self.hqp_settings = hqp_settings

    @property
    def names(self) -> tuple[str, ...]:
        """The step names, in order."""
        return tuple(s.name for s in self.steps)

    def max_duration(self) -> float:
        """The longest a run can take: every timeout plus the settling time (s)."""
        return sum(s.timeout for s in self.steps) + self.settings.settle + 1.0


#: How a recorded reference is executed by :func:`tracking_step`: the tracking composite
#: reads the reference state (a kinematic loop that shapes a safe joint reference; the
#: tracker turns its offset from the measured posture into force), solved every 2 ms. The
#: joint reference then trails a fast movement by about the control period times its
#: speed: on the uBot's box-task DMP up to 4.4e-4 rad at 2 ms (1.2e-3 at 5 ms, 2.3e-4 at
#: 1 ms, for 3.0, 2.5 and 4.0 s of wall time per execution, measured).
REFERENCE_DRIVER = DriverSettings(control_period=2, kp=900.0, settle=0.3, feedback="reference")


def tracking_step(
    robot: RobotModel,
    joints: str | Sequence[str],
    reference: Trajectory,
    *,
    t0: float = 0.0,
    gain: float = 20.0,
    limit_margin: float = 0.02,
    limit_gain: float = 5.0,
    settle_speed: float = 1e-3,
    convergence: ConvergenceSettings | None = None,
    slack: float = 2.0,
    name: str = "tracking",
) -> ProgramStep:
    """A program step that follows ``reference`` — the angles of ``joints`` (one column
    per joint coordinate, time from 0), started at simulator time ``t0`` — with the
    :class:`~cbopt.cb.TrajectoryTracking` controller (gain ``gain``, 1/s) under the
    :class:`~cbopt.cb.JointLimits` level (``margin`` and gain): ``tracking ◁ joint limits``,
    so the executed reference keeps out of the joints' limit margins even where the
    reference does not. The step converges once the reference has stopped (slower than
    ``settle_speed``) and the tracking potential has settled (``convergence``); it times
    out ``slack`` s after the reference's end. Run it with :data:`REFERENCE_DRIVER`."""
    if not isinstance(reference, Trajectory):
        raise InputError(f"reference must be a Trajectory, got {type(reference).__name__}")
    t0 = float(t0)
    sampled = SampledReference(reference.t - reference.t[0] + t0, reference.q, reference.v,
                               reference.a)  # fmt: skip
    tracking = TrajectoryTracking(robot, joints, sampled, gain=gain, settle_speed=settle_speed,
                                  convergence=convergence, name=name)  # fmt: skip
    limits = JointLimits(robot, joints, margin=limit_margin, gain=limit_gain)
    return ProgramStep(name, stack(limits, tracking), reference.duration + positive(slack, "slack"),
                       until=(tracking,))  # fmt: skip

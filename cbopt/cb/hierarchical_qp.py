"""HierarchicalQP: a composite controller → one joint command per control tick.

Velocity level, :meth:`HierarchicalQP.solve`::

    lexicographically minimise  ‖A_1 v − b_1‖², …, ‖A_K v − b_K‖², then ‖v‖²
    subject to                 the joint position/velocity bounds (:mod:`cbopt.cb.limits`)

where level k stacks the rows ``J v = −k e − ∂e/∂t`` of the controllers at priority k
(:mod:`cbopt.cb.controllers.base`). Acceleration level, :meth:`solve_acceleration`: the
rows ``J a = −k²e − 2ζk ė − J̇v − ∂²e/∂t²``, bounds that keep the next velocity able to
stop before the position limits, and (optionally) the torque limits
``|M(q) a + h(q, v)| ≤ τ̄`` as an inequality level above every controller — least
violation if gravity alone exceeds them. :meth:`solve_torque` returns
``τ = M a + h`` for torque control (RNEA via :meth:`RobotModel.inverse_dynamics`).

The joint bounds are hard constraints above every level; each level is solved in the
null space of the levels above (:mod:`cbopt.cb.hqp`), so a lower priority can never
disturb a higher one. The final ``min ‖v‖²`` (or ``‖a‖²``) leaves joints that no
controller needs at rest: a controller moves only its own τ joints. Continuous joints and
floating bases need no special care — every controller works in the tangent space
(``q ⊕ v dt`` is :meth:`RobotModel.integrate`).

After each solve the controllers' convergence predicates are updated with the command;
controllers of the previous composite that are not in this one are stopped (``X``).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from numpy.typing import ArrayLike

from cbopt.cb.composite import Composite
from cbopt.cb.controllers.base import Controller, TaskRows
from cbopt.cb.convergence import Status
from cbopt.cb.hqp import DEFAULT_BACKEND, Equality, HQPSolution, Inequality, backends
from cbopt.cb.hqp.cascade import LexicographicSettings, run_cascade
from cbopt.cb.limits import JointBounds
from cbopt.cb.state import ControlState
from cbopt.checks import FloatArray, positive
from cbopt.errors import InputError
from cbopt.model import RobotModel


@dataclass(frozen=True)
class HQPSettings:
    """Settings of :class:`HierarchicalQP` (the solver's own are in ``solver``)."""

    backend: str = DEFAULT_BACKEND
    """Level-QP back-end (see :mod:`cbopt.cb.hqp`)."""
    position_gain: float = 0.5
    """Fraction of the distance to a position limit one step may cover (0, 1]."""
    acceleration_limit: float = 20.0
    """``|a|`` bound and braking acceleration (rad/s², m/s²) of the acceleration level,
    for every joint unless ``HierarchicalQP(acceleration_limit=…)`` gives one per joint."""
    torque_limits: bool = True
    """Acceleration level: keep ``|M a + h| ≤`` the model's effort limits (where finite)."""
    solver: LexicographicSettings = field(
        default_factory=lambda: LexicographicSettings(damping=0.1, damping_threshold=0.05)
    )
    """Tolerances and singularity damping of the cascade. By default a level whose
    conditioning ``σ_min/σ_max`` drops below 0.05 is damped with up to
    ``λ = 0.1 σ_max``: measured on the two-link arm, exact least squares near the
    stretched-out singularity chatters between the ±velocity limits, while this damping
    settles smoothly on the closest reachable point; well-conditioned levels (the uBot's
    and Panda's reaching tasks in normal postures, posture levels) stay exact. Strictness
    is unaffected (see :class:`~cbopt.cb.hqp.LexicographicSettings`)."""


@dataclass(frozen=True, eq=False)
class HQPStep:
    """What the last solve did: the command, the lexicographic solution (one level per
    priority that had rows, after the torque-limit level in acceleration mode), the
    composite and its controllers' convergence predicates after the update."""

    command: FloatArray
    solution: HQPSolution
    composite: Composite
    statuses: tuple[Status, ...]

    @property
    def levels(self) -> tuple[tuple[str, ...], ...]:
        """The controllers' names, per priority level."""
        return tuple(tuple(c.name for c in level) for level in self.composite.levels)


class HierarchicalQP:
    """Solve composites of controllers of one robot, tick after tick (see the module
    docstring). Keeps the back-end's warm-start workspaces between ticks.

    Parameters
    ----------
    robot
        The robot.
    settings
        :class:`HQPSettings`.
    velocity_limit, acceleration_limit
        Per-joint overrides, ``(nv,)`` (see :class:`~cbopt.cb.limits.JointBounds`).
    backend_settings
        Settings dataclass of the chosen back-end.
    """

    def __init__(
        self,
        robot: RobotModel,
        settings: HQPSettings | None = None,
        *,
        velocity_limit: ArrayLike | None = None,
        acceleration_limit: ArrayLike | None = None,
        backend_settings: object = None,
    ) -> None:
        if not isinstance(robot, RobotModel):
            raise InputError(f"robot must be a RobotModel, got {type(robot).__name__}")
        self.robot = robot
        self.settings = settings or HQPSettings()
        s = self.settings
        self.bounds = JointBounds(
            robot,
            velocity_limit=velocity_limit,
            acceleration_limit=s.acceleration_limit
            if acceleration_limit is None
            else acceleration_limit,
            position_gain=s.position_gain,
        )
        self.backend = backends.make(s.backend, backend_settings)
        if not self.backend.handles_constraints:
            raise InputError(
                f"the {s.backend!r} back-end cannot honour joint bounds; use "
                f"{[b for b in backends.available() if b != s.backend]}"
            )
        effort = robot.effort_limit
        self._torque_rows = np.flatnonzero((effort > 0) & (effort < 1e10))
        self._effort = effort[self._torque_rows]
        self._running: tuple[Controller, ...] = ()
        self.last: HQPStep | None = None

    # ------------------------------------------------------------------ public
    def solve(self, sensors: object, composite: Composite | Controller, dt: float) -> FloatArray:
        """Joint velocity ``v`` ``(nv,)`` for a sensor snapshot (or a bare ``q``), held for
        ``dt`` seconds: integrate with ``robot.integrate(q, v * dt)``."""
        return self._run(sensors, composite, dt, acceleration=False)

    def solve_acceleration(
        self, sensors: object, composite: Composite | Controller, dt: float
    ) -> FloatArray:
        """Joint acceleration ``a`` ``(nv,)`` for the next ``dt`` seconds."""
        return self._run(sensors, composite, dt, acceleration=True)

    def solve_torque(
        self, sensors: object, composite: Composite | Controller, dt: float
    ) -> FloatArray:
        """Joint torques ``τ = M(q) a + h(q, v)`` ``(nv,)`` realising
        :meth:`solve_acceleration` (no external forces assumed)."""
        state = ControlState.of(self.robot, sensors)
        a = self._run(state, composite, dt, acceleration=True)
        return self.robot.inverse_dynamics(state.q, state.v, a)

    # ------------------------------------------------------------------ one tick
    def _run(
        self, sensors: object, composite: Composite | Controller, dt: float, *, acceleration: bool
    ) -> FloatArray:
        dt = positive(dt, "dt")
        composite = Composite.of(composite)
        if composite.robot is not self.robot:
            raise InputError(
                f"the composite drives {composite.robot.name!r}, this HQP {self.robot.name!r}"
            )
        state = ControlState.of(self.robot, sensors)
        levels, used = self._levels(state, composite, acceleration)
        if acceleration:
            lower, upper = self.bounds.acceleration(state.q, state.v, dt)
            if self.settings.torque_limits and self._torque_rows.size:
                levels.insert(0, self._torque_level(state))
        else:
            lower, upper = self.bounds.velocity(state.q, dt)
        solution = run_cascade(levels, lower, upper, self.backend, self.settings.solver)
        command = solution.x
        velocity = state.v + dt * command if acceleration else command
        for controller, rows in used:
            controller.observe(state, rows, velocity, dt)
        self._stop_dropped(composite)
        self.last = HQPStep(command, solution, composite, composite.statuses)
        return command

    def _levels(
        self, state: ControlState, composite: Composite, acceleration: bool
    ) -> tuple[list[Equality | Inequality], list[tuple[Controller, TaskRows | None]]]:
        """One equality level per priority, stacking its controllers' rows; controllers
        without a reference add no rows (predicate ``−``)."""
        levels: list[Equality | Inequality] = []
        used: list[tuple[Controller, TaskRows | None]] = []
        for level in composite.levels:
            rows = []
            for controller in level:
                if controller.has_reference():
                    r = controller.rows(state, acceleration=acceleration)
                    rows.append(r)
                    used.append((controller, r))
                else:
                    used.append((controller, None))
            if len(rows) == 1:
                identity = len(level) == 1 and level[0].jacobian_is_identity()
                levels.append(Equality.trusted(rows[0].A, rows[0].b, identity=identity))
            elif rows:
                A = np.vstack([r.A for r in rows])
                levels.append(Equality.trusted(A, np.concatenate([r.b for r in rows])))
        return levels, used

    def _torque_level(self, state: ControlState) -> Inequality:
        """``−τ̄ − h ≤ M a ≤ τ̄ − h`` on the joints with finite effort limits."""
        i = self._torque_rows
        M = self.robot.mass_matrix(state.q)[i]
        h = self.robot.nonlinear_effects(state.q, state.v)[i]
        return Inequality(M, upper=self._effort - h, lower=-self._effort - h, name="torque limits")

    def _stop_dropped(self, composite: Composite) -> None:
        now = composite.controllers
        if now is self._running:
            return
        kept = {id(c) for c in now}
        for controller in self._running:
            if id(controller) not in kept:
                controller.stop()
        self._running = now

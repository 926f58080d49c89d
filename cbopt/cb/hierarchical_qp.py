"""HierarchicalQP: a composite controller → one joint command per control tick.

Velocity level, :meth:`HierarchicalQP.solve`::

    lexicographically minimise  ‖A_1 v − b_1‖², …, ‖A_K v − b_K‖², then ‖v‖²
    subject to                 the limits (:mod:`cbopt.cb.limits`)

where level k stacks the rows ``J v = −k e − ∂e/∂t`` of the controllers at priority k
(:mod:`cbopt.cb.controllers.base`), each scaled by the square root of its weight within the
level (:class:`~cbopt.cb.composite.Weighted`), so the level minimises
``Σ_i w_i ‖J_i v − b_i‖²``. Acceleration level, :meth:`solve_acceleration`: the
rows ``J a = −k²e − 2ζk ė − J̇v − ∂²e/∂t²``. :meth:`solve_torque` returns ``τ = M a + h``
for torque control (RNEA via :meth:`RobotModel.inverse_dynamics`).

The limits are objects of the QP (:attr:`HierarchicalQP.limits`, by default
:func:`~cbopt.cb.limits.default_limits`: acceleration, velocity and position bounds, and
at the acceleration level the effort limits ``|M(q) a + h(q, v)| ≤ τ̄``); a user adds or
removes them (:meth:`~HierarchicalQP.add_limit`, :meth:`~HierarchicalQP.remove_limit`).
Box limits are hard bounds of every level; inequality rows are the first levels (least
violation where they cannot hold). Each level is solved in the null space of the levels
above (:mod:`cbopt.cb.hqp`), so a lower priority can never disturb a higher one. Per tick
the cascade runs on the joints the composite drives only (:mod:`cbopt.cb.hqp.columns`; a
posture on them is then the identity), and a stack of certified well-conditioned
equality levels whose answer lies in the box is solved in closed form
(:mod:`cbopt.cb.hqp.projected`; a posture over a floating base through its 6 × 6 base
block, :meth:`~cbopt.cb.Controller.jacobian_block`): the same solution, fewer
factorisations. After a tick whose closed form was refused, the next ones go straight to
the cascade for a while (1, 2, 4 … 16 ticks), which gives the same solution. The final
``min ‖v‖²`` (or ``‖a‖²``) leaves joints that no controller needs at rest: a controller
moves only its own τ joints. Continuous joints and floating bases need no special care —
every controller works in the tangent space (``q ⊕ v dt`` is
:meth:`RobotModel.integrate`).

The QP keeps the convergence predicate of every controller it runs (the run's state, not
the controller's, :mod:`cbopt.cb.convergence`): after each solve they are updated with the
command; the predicates of controllers that left the composite are dropped (``X``), a
controller whose target changed starts over, and :meth:`~HierarchicalQP.restart` starts
them all over (a program does at every step).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import NamedTuple

import numpy as np
from numpy.typing import ArrayLike

from cbopt.cb.composite import Composite
from cbopt.cb.controllers.base import Controller, TaskRows, selector
from cbopt.cb.convergence import ConvergencePredicate, Status
from cbopt.cb.hqp import DEFAULT_BACKEND, Equality, HQPSolution, Inequality, backends
from cbopt.cb.hqp.cascade import LexicographicSettings, run_cascade
from cbopt.cb.hqp.columns import touched
from cbopt.cb.hqp.daqp_hierarchy import DaqpHierarchySettings, solve_daqp_hierarchy
from cbopt.cb.limits import Box, Limit, Rows, default_limits, merge_boxes
from cbopt.cb.state import ControlState
from cbopt.checks import FloatArray, flags, instance_of, name_of, number, positive
from cbopt.errors import InputError, UnknownNameError
from cbopt.fields import documented
from cbopt.model import RobotModel

HIERARCHIES = ("cascade", "daqp")
"""The solvers of a whole hierarchy (:attr:`HQPSettings.hierarchy`)."""


@documented
@dataclass(frozen=True)
class HQPSettings:
    """Settings of :class:`HierarchicalQP` (the solver's own are in ``solver``)."""

    backend: str = DEFAULT_BACKEND
    """Level-QP back-end (see :mod:`cbopt.cb.hqp`)."""
    hierarchy: str = "cascade"
    """How the whole hierarchy is solved: ``"cascade"``, the null-space cascade of
    :mod:`cbopt.cb.hqp.cascade` (level QPs by ``backend``), or ``"daqp"``, one call of
    DAQP's hierarchical mode (:mod:`cbopt.cb.hqp.daqp_hierarchy`: the same solution where
    every level is attained or has rows of one norm, the row-normalised one elsewhere;
    no damping). A tick the DAQP hierarchy fails is solved by the cascade."""
    hierarchy_settings: DaqpHierarchySettings = field(default_factory=DaqpHierarchySettings)
    """Settings of the DAQP hierarchy (``hierarchy="daqp"``)."""
    fallback: tuple[str, ...] | None = None
    """Back-ends tried in order on a level QP the primary one fails; ``None`` = every
    other available one (:data:`~cbopt.cb.hqp.backends.FALLBACK_ORDER`), ``()`` = none.
    ``hqp.last.solution.backend_used`` and ``.fallback`` say who solved each level."""
    position_gain: float = 0.5
    """Fraction of the distance to a position limit one step may cover (0, 1] (of the
    default :class:`~cbopt.cb.limits.PositionLimit`)."""
    acceleration_limit: float = 20.0
    """``|a|`` bound and braking acceleration (rad/s², m/s²) of the acceleration level,
    for every joint unless ``HierarchicalQP(acceleration_limit=…)`` gives one per joint."""
    torque_limits: bool = True
    """Acceleration level: keep ``|M a + h| ≤`` the model's effort limits (where finite;
    the default :class:`~cbopt.cb.limits.EffortLimit`)."""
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

    def __post_init__(self) -> None:
        name_of(self.backend, "HQPSettings.backend")
        name_of(self.hierarchy, "HQPSettings.hierarchy")
        daqp_settings = self.hierarchy_settings
        instance_of(daqp_settings, DaqpHierarchySettings, "HQPSettings.hierarchy_settings")
        instance_of(self.solver, LexicographicSettings, "HQPSettings.solver")
        number(self.position_gain, "HQPSettings.position_gain")
        number(self.acceleration_limit, "HQPSettings.acceleration_limit")
        flags(self, ("torque_limits",), "HQPSettings.")


class ControllerReport(NamedTuple):
    """One controller in a run of the QP, after the last solve: its ``name``, its
    convergence predicate ``status``; its ``potential`` ``φ = ½‖e‖²`` and ``residual``
    (``‖e‖`` in the task's units: m, rad, N …; both ``None`` while it has no reference);
    its goal ``tolerance``;
    whether it is ``reached`` (residual within the tolerance) and ``blocked`` (flat but
    still commanding). Converged and reached differ: a controller converges at the
    closest point the limits and the levels above allow, which may be away from its
    goal."""

    name: str
    status: Status
    potential: float | None
    residual: float | None
    tolerance: float
    reached: bool
    blocked: bool

    @property
    def converged(self) -> bool:
        """Whether the predicate is 1."""
        return self.status is Status.CONVERGED

    @property
    def stalled(self) -> bool:
        """Converged away from its goal (residual beyond the tolerance)."""
        return self.converged and not self.reached


class _Run:
    """A controller's predicate in one run of the QP, with what the last tick measured: the
    potential, and the error, whose residual is computed when first asked for."""

    __slots__ = ("_residual", "controller", "error", "potential", "predicate", "revision")

    def __init__(self, controller: Controller, predicate: ConvergencePredicate) -> None:
        self.controller, self.revision, self.predicate = controller, controller.revision, predicate
        self.potential: float | None = None
        self.error: FloatArray | None = None
        self._residual: float | None = None

    def measured(self, potential: float | None, error: FloatArray | None) -> None:
        """What this tick measured (``None``: no reference)."""
        self.potential, self.error, self._residual = potential, error, None

    @property
    def residual(self) -> float | None:
        """``controller.residual_of(error)`` (``None`` without an error)."""
        if self._residual is None and self.error is not None:
            self._residual = self.controller.residual_of(self.error)
        return self._residual


@documented
class TickProblem(NamedTuple):
    """The lexicographic problem of one tick (:meth:`HierarchicalQP.problem`): the limits'
    inequality rows then one level per priority that has rows, and the box on the
    command — the arguments of :func:`~cbopt.cb.hqp.solve_lexicographic`."""

    levels: list[Equality | Inequality]
    """The limits' inequality rows, then one level per priority that has rows."""
    lower: FloatArray
    """The command's lower bound (the box)."""
    upper: FloatArray
    """The command's upper bound (the box)."""


@dataclass(frozen=True, eq=False)
class HQPStep:
    """What the last solve did: the ``command``, the lexicographic ``solution`` (the
    limits' rows first, then one level per priority that had rows), the ``composite`` and
    its controllers' convergence predicates after the update (``statuses``, in the
    composite's order); ``hierarchy_fallback``: the DAQP hierarchy
    (``HQPSettings(hierarchy="daqp")``) failed this tick and the cascade solved it."""

    command: FloatArray
    solution: HQPSolution
    composite: Composite
    statuses: tuple[Status, ...]
    hierarchy_fallback: bool = False

    @property
    def levels(self) -> tuple[tuple[str, ...], ...]:
        """The controllers' names, per priority level."""
        return tuple(tuple(c.name for c in level) for level in self.composite.levels)


_Columns = tuple[tuple[int, ...], slice | np.ndarray | None, np.ndarray]
"""``(joints, columns, undriven)`` of a set of controllers (:meth:`HierarchicalQP._columns_of`)."""
_COLUMNS_KEPT = 8  # sets of controllers whose columns an HQP keeps


class HierarchicalQP:
    """Solve composites of controllers of one robot, tick after tick (see the module
    docstring). Keeps the back-end's warm-start workspaces and the running controllers'
    convergence predicates between ticks.

    Parameters
    ----------
    robot
        The robot.
    settings
        :class:`HQPSettings`.
    limits
        The limits, in order of precedence (:mod:`cbopt.cb.limits`); default
        :func:`~cbopt.cb.limits.default_limits` from ``settings`` and the overrides below.
    velocity_limit, acceleration_limit
        Per-joint overrides of the default limits, ``(nv,)``.
    backend_settings
        Settings dataclass of the primary back-end.
    """

    def __init__(
        self,
        robot: RobotModel,
        settings: HQPSettings | None = None,
        *,
        limits: Sequence[Limit] | None = None,
        velocity_limit: ArrayLike | None = None,
        acceleration_limit: ArrayLike | None = None,
        backend_settings: object = None,
    ) -> None:
        if not isinstance(robot, RobotModel):
            raise InputError(f"robot must be a RobotModel, got {type(robot).__name__}")
        self.robot = robot
        self.settings = settings or HQPSettings()
        s = self.settings
        if limits is None:
            limits = default_limits(
                robot,
                position_gain=s.position_gain,
                velocity_limit=velocity_limit,
                acceleration_limit=s.acceleration_limit
                if acceleration_limit is None
                else acceleration_limit,
                effort=s.torque_limits,
            )
        elif velocity_limit is not None or acceleration_limit is not None:
            raise InputError("give either limits or the overrides of the default limits")
        self._limits: list[Limit] = []
        for limit in limits:
            self.add_limit(limit)
        if s.hierarchy not in HIERARCHIES:
            raise InputError(
                f"hierarchy must be one of {', '.join(map(repr, HIERARCHIES))}, got {s.hierarchy!r}"
            )
        self.backends = backends.chain(s.backend, s.fallback, backend_settings)
        self.backend = self.backends[0]
        """The primary back-end (:attr:`backends` adds its fall-backs)."""
        if not self.backend.handles_constraints:
            raise InputError(
                f"the {s.backend!r} back-end cannot honour joint bounds; use "
                f"{[b for b in backends.available() if b != s.backend]}"
            )
        self._running: tuple[Controller, ...] = ()
        self._predicates: dict[Controller, _Run] = {}
        self.last: HQPStep | None = None
        self.hierarchy_fallbacks = 0
        """Ticks the DAQP hierarchy failed and the cascade solved (``hierarchy="daqp"``;
        :attr:`HQPStep.hierarchy_fallback` says it of the last tick)."""
        self._fell_back = False
        self._closed_form_wait = self._closed_form_backoff = 0
        self._columns_key: tuple[Controller, ...] | None = None
        self._joints: tuple[int, ...] = ()
        self._columns: slice | np.ndarray | None = None
        self._undriven = np.zeros(0, dtype=int)
        self._columns_cache: dict[tuple[Controller, ...], _Columns] = {}

    # ------------------------------------------------------------------ limits
    @property
    def limits(self) -> tuple[Limit, ...]:
        """The limits, in order of precedence."""
        return tuple(self._limits)

    def add_limit(self, limit: Limit) -> None:
        """Add a limit (last in precedence): from the next solve on, every level keeps it."""
        if not isinstance(limit, Limit):
            raise InputError(f"a limit must be a cbopt.cb.limits.Limit, got {type(limit).__name__}")
        if limit in self._limits:
            raise InputError(f"{limit!r} is already a limit of this QP")
        self._limits.append(limit)

    def remove_limit(self, limit: Limit | str) -> Limit:
        """Remove a limit (the object, or by its name); returns it."""
        for item in self._limits:
            if item is limit or item.name == limit:
                self._limits.remove(item)
                return item
        raise UnknownNameError("limit", str(limit), [item.name for item in self._limits])

    def command_bounds(
        self, sensors: object, dt: float, *, acceleration: bool = False
    ) -> tuple[FloatArray, FloatArray]:
        """The merged box of the limits on the command at this state, ``(lower, upper)``
        ``(nv,)`` (the velocity ``v`` held for ``dt``, or the acceleration)."""
        state = ControlState.of(self.robot, sensors)
        box, _ = self._limit_constraints(state, positive(dt, "dt"), acceleration)
        return box.lower, box.upper

    def _limit_constraints(
        self, state: ControlState, dt: float, acceleration: bool
    ) -> tuple[Box, list[Inequality]]:
        boxes, rows = [], []
        for limit in self._limits:
            c = limit.acceleration(state, dt) if acceleration else limit.velocity(state, dt)
            if isinstance(c, Box):
                boxes.append(c)
            elif isinstance(c, Rows):
                rows.append(Inequality(c.C, upper=c.upper, lower=c.lower, name=limit.name))
            elif c is not None:
                raise InputError(f"{limit!r} returned {type(c).__name__}, not Box, Rows or None")
        return merge_boxes(boxes, self.robot.nv), rows

    # ------------------------------------------------------------------ predicates
    def _entry(self, controller: Controller) -> _Run | None:
        run = self._predicates.get(controller)
        return run if run is not None and run.revision == controller.revision else None

    def status(self, controller: Controller) -> Status:
        """The convergence predicate of ``controller`` in this QP's run: X (not running,
        or its target changed since), −, 0 or 1 (:mod:`cbopt.cb.convergence`)."""
        run = self._entry(controller)
        return Status.NOT_RUNNING if run is None else run.predicate.status

    def blocked(self, controller: Controller) -> bool:
        """Whether ``controller`` is *blocked*: running, its potential flat for the
        predicate's window, yet its command still asking for change (a hand pressed on an
        obstacle; :mod:`cbopt.cb.convergence`). A blocked controller never converges."""
        run = self._entry(controller)
        return run is not None and run.predicate.blocked

    def report(self, controller: Controller) -> ControllerReport:
        """What ``controller`` achieved in this run so far (:class:`ControllerReport`)."""
        run = self._entry(controller)
        if run is None:
            return ControllerReport(controller.name, Status.NOT_RUNNING, None, None,
                                    controller.tolerance, False, False)  # fmt: skip
        residual = run.residual
        reached = residual is not None and residual <= controller.tolerance
        return ControllerReport(controller.name, run.predicate.status, run.potential,
                                residual, controller.tolerance, reached,
                                run.predicate.blocked)  # fmt: skip

    @property
    def statuses(self) -> tuple[Status, ...]:
        """The predicates of the running composite's controllers, highest priority first."""
        return tuple(self.status(c) for c in self._running)

    @property
    def reports(self) -> tuple[ControllerReport, ...]:
        """The reports of the running composite's controllers, highest priority first."""
        return tuple(self.report(c) for c in self._running)

    def restart(self) -> None:
        """Start every convergence predicate over (all ``X`` until the next solve)."""
        self._predicates.clear()

    def _observe(
        self, state: ControlState, used: list[tuple[Controller, TaskRows | None]],
        velocity: FloatArray, dt: float,
    ) -> tuple[Status, ...]:  # fmt: skip
        """Update the predicates of the controllers ``used`` this tick (the composite's,
        in its order); returns their statuses."""
        predicates = self._predicates
        statuses = []
        for controller, rows in used:
            run = predicates.get(controller)
            if run is None or run.predicate.settings is not controller.convergence:
                run = predicates[controller] = _Run(
                    controller, ConvergencePredicate(controller.convergence)
                )
            elif run.revision != controller.revision:  # a new target: start over
                run.revision = controller.revision
                run.predicate.stop()
            if rows is None:
                run.predicate.undefined()
                run.measured(None, None)
            else:
                potential, decrease, settled = controller.convergence_sample(
                    state, rows, velocity, dt
                )
                run.predicate.update(potential, decrease, settled=settled)
                run.measured(potential, rows.error)
            statuses.append(run.predicate.status)
        return tuple(statuses)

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

    def problem(
        self,
        sensors: object,
        composite: Composite | Controller,
        dt: float,
        *,
        acceleration: bool = False,
    ) -> TickProblem:
        """The lexicographic problem that :meth:`solve` (or, with ``acceleration``,
        :meth:`solve_acceleration`) would solve at this state, without solving it or
        touching any predicate: ``solve_lexicographic(*problem, settings=
        hqp.settings.solver)`` gives the same command, with any back-end."""
        state = ControlState.of(self.robot, sensors)
        return self._problem(state, Composite.of(composite), dt, acceleration)[0]

    # ------------------------------------------------------------------ one tick
    def _problem(
        self, state: ControlState, composite: Composite, dt: float, acceleration: bool
    ) -> tuple[TickProblem, list[tuple[Controller, TaskRows | None]], list[bool], slice | None]:
        dt = positive(dt, "dt")
        if composite.robot is not self.robot:
            raise InputError(
                f"the composite drives {composite.robot.name!r}, this HQP {self.robot.name!r}"
            )
        levels, used, identity, block = self._levels(state, composite, acceleration)
        box, rows = self._limit_constraints(state, dt, acceleration)
        return TickProblem([*rows, *levels], box.lower, box.upper), used, identity, block

    def _run(
        self, sensors: object, composite: Composite | Controller, dt: float, *, acceleration: bool
    ) -> FloatArray:
        composite = Composite.of(composite)
        state = ControlState.of(self.robot, sensors)
        problem, used, identity, block = self._problem(state, composite, dt, acceleration)
        solution = self._solve_problem(problem, identity, block)
        command = solution.x
        velocity = state.v + dt * command if acceleration else command
        self._drop_left(composite)
        statuses = self._observe(state, used, velocity, dt)
        self.last = HQPStep(command, solution, composite, statuses, self._fell_back)
        self._fell_back = False
        return command

    def _solve_problem(
        self, problem: TickProblem, identity: list[bool], block: slice | None
    ) -> HQPSolution:
        """The cascade solves on the joints the composite drives when no limit's rows touch
        the others (:mod:`cbopt.cb.hqp.columns`: the same solution); ``identity[k]``: the
        composite's level k is the identity on those joints; ``block``: its last level is
        the identity outside that diagonal block (a floating-base posture)."""
        levels, lower, upper = problem
        columns, limit_rows = self._columns, len(levels) - len(identity)
        # the limits' rows (collision avoidance …) may move other joints: then all of them
        if columns is not None and limit_rows and touched(levels[:limit_rows], self._undriven).size:
            columns = None
        s = self.settings
        if s.hierarchy == "daqp":
            solution = solve_daqp_hierarchy(levels, lower, upper, s.hierarchy_settings,
                                            minimum_norm=s.solver.minimum_norm)  # fmt: skip
            if solution.ok:
                return solution
            self.hierarchy_fallbacks += 1
            self._fell_back = True
        flags = [False] * limit_rows + identity
        wait = self._closed_form_wait
        if wait:
            self._closed_form_wait = wait - 1
        solution = run_cascade(levels, lower, upper, self.backends, s.solver,
                               columns=columns, identity=flags, block=block,
                               try_closed_form=not wait)  # fmt: skip
        self._back_off(solution.closed_form)
        return solution

    def _back_off(self, closed_form: bool | None) -> None:
        """After a tick whose closed form was refused, skip it for the next 1, 2, 4 … 16
        ticks (doubling while it keeps being refused, from 0 again once it is taken): the
        cascade gives the same solution, and a stack that the closed form refuses (a
        damped level, an answer on the box) usually stays so for a while."""
        if closed_form is True:
            self._closed_form_backoff = 0
        elif closed_form is False:
            self._closed_form_backoff = min(2 * self._closed_form_backoff or 1, 16)
            self._closed_form_wait = self._closed_form_backoff

    def _levels(
        self, state: ControlState, composite: Composite, acceleration: bool
    ) -> tuple[
        list[Equality | Inequality], list[tuple[Controller, TaskRows | None]], list[bool],
        slice | None,
    ]:  # fmt: skip
        """One equality level per priority, stacking its controllers' rows; controllers
        without a reference add no rows (predicate ``−``). Also, per level, whether it is
        the identity on the joints the composite drives, and the block of the last level
        when it is the identity outside a diagonal block
        (:meth:`~cbopt.cb.Controller.jacobian_block`)."""
        levels: list[Equality | Inequality] = []
        used: list[tuple[Controller, TaskRows | None]] = []
        on_columns: list[bool] = []  # per level: the identity on the touched columns
        joints = self._columns_of(composite)
        block = None
        for level, weights in zip(composite.levels, composite.weights, strict=True):
            rows, scales = [], []
            for controller, weight in zip(level, weights, strict=True):
                if controller.has_reference():
                    r = controller.rows(state, acceleration=acceleration)
                    rows.append(r)
                    scales.append(math.sqrt(weight))
                    used.append((controller, r))
                else:
                    used.append((controller, None))
            if len(rows) == 1:
                only = level[0] if len(level) == 1 else None
                identity = only is not None and only.jacobian_is_identity()
                levels.append(Equality.trusted(rows[0].A, rows[0].b, identity=identity))
                block = None if only is None else only.jacobian_block()
                on_columns.append(identity or (only is not None and only.tau.v_indices == joints
                                               and only.jacobian_is_selection()))  # fmt: skip
            elif rows:  # Σ_i w_i ‖J_i v − b_i‖²: each controller's rows scaled by √w_i
                pairs = list(zip(scales, rows, strict=True))
                A = np.vstack([s * r.A if s != 1.0 else r.A for s, r in pairs])
                b = np.concatenate([s * r.b if s != 1.0 else r.b for s, r in pairs])
                levels.append(Equality.trusted(A, b))
                on_columns.append(False)
                block = None
        return levels, used, on_columns, block

    def _columns_of(self, composite: Composite) -> tuple[int, ...]:
        """The joints the composite's controllers drive (the union of their τ, sorted);
        sets :attr:`_columns` to them (``None`` when that is every joint). Kept per set
        of controllers (a few): an IK solve alternates between its stack and the stack's
        first levels."""
        controllers = composite.controllers
        if controllers is not self._columns_key:
            known = self._columns_cache.get(controllers)
            if known is None:
                joints = tuple(sorted({i for c in controllers for i in c.tau.v_indices}))
                nv = self.robot.nv
                driven = np.zeros(nv, dtype=bool)
                driven[list(joints)] = True
                columns = None if len(joints) == nv else selector(joints)
                known = (joints, columns, np.flatnonzero(~driven))
                if len(self._columns_cache) >= _COLUMNS_KEPT:
                    self._columns_cache.clear()
                self._columns_cache[controllers] = known
            self._columns_key = controllers
            self._joints, self._columns, self._undriven = known
        return self._joints

    def _drop_left(self, composite: Composite) -> None:
        """Forget the predicates of the controllers that left the running composite."""
        now = composite.controllers
        if now is self._running:
            return
        kept = set(now)
        for controller in self._running:
            if controller not in kept:
                self._predicates.pop(controller, None)
        self._running = now

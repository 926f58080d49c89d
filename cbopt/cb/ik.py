"""Inverse kinematics in one call: one velocity step, or a whole solve to convergence.

:func:`solve_ik` is one control step of the strict hierarchical QP
(:class:`~cbopt.cb.HierarchicalQP`, with its limits): the joint velocity ``v`` to hold for
``dt``. :func:`inverse_kinematics` iterates ``q ← q ⊕ v dt`` (Gauss–Newton on every
level at once when ``k dt = 1``: the default ``dt = 1 s`` with the controllers' default
gain ``k = 1/s``) until

- every *goal* is reached (its residual within its tolerance) — ``"reached"``. The goals
  are the controllers of every level but the last when there are several levels (the
  last, a posture typically, regularises and is rarely reachable), else all of them;
  ``goals=`` names them instead;
- the step ``‖v‖ dt`` falls below ``step_tolerance`` with some goal not reached, no
  fraction of it improves the goals, or the last 10 steps together lowered no level's
  summed squared goal residual by more than a relative 1e-6 (an unreachable target: the
  goals sit still while the last level, a posture, keeps moving): the closest point that
  the limits and the levels above allow — ``"stalled"``;
- ``max_iterations`` run out — ``"max_iterations"``;
- a level QP failed (no back-end solved it) — ``"failed"``.

Each step is backtracked: a step that would raise the summed squared residual of the
goals of the highest level it changes is halved (up to 12 times), so full Gauss–Newton
steps cannot chatter about an unreachable target (the stretched-out singularity) and the
solve settles instead.

The tasks are anything :func:`~cbopt.cb.stack` takes: a controller, a
:class:`~cbopt.cb.Composite`, or a list of items, highest priority first (a tuple in the
list is one level, its controllers optionally :class:`~cbopt.cb.Weighted`).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from enum import StrEnum

import numpy as np
from numpy.typing import ArrayLike

from cbopt.cb.composite import Composite, Item, stack
from cbopt.cb.controllers.base import Controller
from cbopt.cb.hierarchical_qp import HierarchicalQP, HQPSettings
from cbopt.cb.hqp.cascade import LexicographicSettings
from cbopt.cb.state import ControlState
from cbopt.checks import FloatArray, positive
from cbopt.errors import InputError
from cbopt.fields import documented
from cbopt.model import RobotModel


class IKStatus(StrEnum):
    """How :func:`inverse_kinematics` ended (module docstring)."""

    REACHED = "reached"
    """Every goal is within its tolerance."""
    STALLED = "stalled"
    """The steps vanished with some goal not reached."""
    MAX_ITERATIONS = "max_iterations"
    """The iteration budget ran out first."""
    FAILED = "failed"
    """A level QP of the last step was solved by no back-end."""

    def __str__(self) -> str:
        return self.value


@documented
@dataclass(frozen=True, eq=False)
class IKResult:
    """What :func:`inverse_kinematics` found."""

    q: FloatArray
    """The final configuration ``(nq,)``."""
    status: IKStatus
    """How it ended."""
    iterations: int
    """Steps taken."""
    names: tuple[str, ...]
    """The controllers, highest priority first."""
    residuals: tuple[float | None, ...]
    """Each controller's residual at ``q`` (its units; ``None``: no reference)."""
    reached: tuple[bool, ...]
    """Each controller's residual within its tolerance at ``q``."""
    goals: tuple[bool, ...]
    """Which controllers are goals (module docstring)."""

    @property
    def success(self) -> bool:
        """Whether every goal is reached."""
        return self.status is IKStatus.REACHED


def _composite(tasks: Item | Sequence[Item]) -> Composite:
    if isinstance(tasks, list):
        return stack(*tasks)
    return Composite.of(tasks)  # type: ignore[arg-type]  # of() names what it cannot take


_IK_SETTINGS = HQPSettings(
    solver=LexicographicSettings(damping=0.1, damping_threshold=0.01, constrained_damping=0.2)
)


def _qp(
    robot: RobotModel,
    composite: Composite,
    qp: HierarchicalQP | None,
    settings: HQPSettings | None = None,
) -> HierarchicalQP:
    if composite.robot is not robot:
        raise InputError(f"the tasks drive {composite.robot.name!r}, not {robot.name!r}")
    if qp is None:
        return HierarchicalQP(robot, settings)
    if not isinstance(qp, HierarchicalQP) or qp.robot is not robot:
        raise InputError(f"qp must be a HierarchicalQP of {robot.name!r}")
    return qp


def solve_ik(
    robot: RobotModel,
    q: ArrayLike,
    tasks: Item | Sequence[Item],
    dt: float,
    *,
    qp: HierarchicalQP | None = None,
) -> FloatArray:
    """One step: the joint velocity ``v`` ``(nv,)`` of the strict hierarchical QP of
    ``tasks`` (module docstring) at ``q``, to hold for ``dt`` seconds
    (``q⁺ = robot.integrate(q, v * dt)``). ``qp``: a :class:`~cbopt.cb.HierarchicalQP` of
    ``robot`` to reuse (its limits, back-ends and warm starts; a new one with the default
    limits when ``None``)."""
    composite = _composite(tasks)
    return _qp(robot, composite, qp).solve(q, composite, dt)


def _residuals(
    composite: Composite, state: ControlState
) -> tuple[tuple[float | None, ...], tuple[bool, ...]]:
    residuals = tuple(c.residual(state) if c.has_reference() else None
                      for c in composite.controllers)  # fmt: skip
    reached = tuple(r is not None and r <= c.tolerance
                    for c, r in zip(composite.controllers, residuals, strict=True))  # fmt: skip
    return residuals, reached


def inverse_kinematics(
    robot: RobotModel,
    q0: ArrayLike,
    tasks: Item | Sequence[Item],
    *,
    dt: float = 1.0,
    max_iterations: int = 200,
    step_tolerance: float = 1e-10,
    goals: Sequence[Controller] | None = None,
    qp: HierarchicalQP | None = None,
) -> IKResult:
    """Integrate :func:`solve_ik` from ``q0`` until every goal of ``tasks`` is reached or
    the steps stall (module docstring); ``dt`` (s) is the step's duration,
    ``max_iterations`` the budget, ``step_tolerance`` the ``‖v‖ dt`` (rad, m) below which
    the solve has stalled, ``goals`` the controllers that must be reached (default: the
    module docstring's), ``qp`` a QP to reuse (as for :func:`solve_ik`; a new one has the
    default limits, damps only levels conditioned worse than 0.01, so that the
    Gauss–Newton steps keep converging fast close to the goal, and damps the levels whose
    step meets a constraint with ``constrained_damping = 0.2``, against chatter at the
    limits and barriers: :class:`~cbopt.cb.hqp.LexicographicSettings`)."""
    composite = _composite(tasks)
    hqp = _qp(robot, composite, qp, _IK_SETTINGS)
    is_goal = _goals(composite, goals)
    dt = positive(dt, "dt")
    step_tolerance = positive(step_tolerance, "step_tolerance")
    if isinstance(max_iterations, bool) or not isinstance(max_iterations, int | np.integer):
        raise InputError(f"max_iterations must be an int, got {max_iterations!r}")
    if max_iterations < 0:
        raise InputError(f"max_iterations must be ≥ 0, got {max_iterations}")
    q = robot.check_q(q0, "q0").copy()
    status, iterations = IKStatus.MAX_ITERATIONS, 0
    state = ControlState(robot, q)
    residuals, reached = _residuals(composite, state)

    def done() -> bool:
        return all(r for r, g in zip(reached, is_goal, strict=True) if g)

    level_of = [k for k, level in enumerate(composite.levels) for _ in level]
    costs = _costs(residuals, is_goal, level_of)
    history = [costs]
    while not done() and iterations < max_iterations:
        v = hqp.solve(state, composite, dt)
        iterations += 1
        if hqp.last is not None and not hqp.last.solution.ok:
            status = IKStatus.FAILED
            break
        step = v * dt
        for _ in range(_HALVINGS):  # backtracking: never worsen the goals lexicographically
            trial = ControlState(robot, robot.integrate(q, step))
            trial_residuals, trial_reached = _residuals(composite, trial)
            trial_costs = _costs(trial_residuals, is_goal, level_of)
            if _not_worse(trial_costs, costs):
                break
            step = 0.5 * step
        else:
            status = IKStatus.STALLED  # no step along v helps: a stationary point
            break
        q, state, costs = trial.q, trial, trial_costs
        residuals, reached = trial_residuals, trial_reached
        history.append(costs)
        if not done() and (float(np.linalg.norm(step)) <= step_tolerance or _no_progress(history)):
            status = IKStatus.STALLED
            break
    if done():
        status = IKStatus.REACHED
    names = tuple(c.name for c in composite.controllers)
    return IKResult(q, status, iterations, names, residuals, reached, is_goal)


_HALVINGS = 12  # a step shrunk by 2¹² without improving anything: stalled
_COST_TOLERANCE = 1e-12  # relative change of a level's goal cost that counts as a change
_STALL_WINDOW = 10  # steps over which the goals must progress …
_STALL_PROGRESS = 1e-6  # … by this fraction of some level's goal cost, or the solve stalled


def _no_progress(history: list[list[float]]) -> bool:
    """Whether the last :data:`_STALL_WINDOW` steps lowered no level's goal cost by more
    than :data:`_STALL_PROGRESS` of it (measured on an unreachable UR5 target 3 m away:
    the residual is constant to 8 digits after 40 steps, whose posture level still moves;
    a slow but real approach gains percents per window)."""
    if len(history) <= _STALL_WINDOW:
        return False
    before, now = history[-1 - _STALL_WINDOW], history[-1]
    return all(b - a <= _STALL_PROGRESS * b for a, b in zip(now, before, strict=True))


def _costs(
    residuals: tuple[float | None, ...], is_goal: tuple[bool, ...], level_of: list[int]
) -> list[float]:
    """Per level, the sum of its goals' squared residuals."""
    costs = [0.0] * (level_of[-1] + 1)
    for r, goal, k in zip(residuals, is_goal, level_of, strict=True):
        if goal and r is not None:
            costs[k] += r * r
    return costs


def _not_worse(new: list[float], old: list[float]) -> bool:
    """Lexicographic order of the levels' goal costs: the first level that changes (beyond
    round-off) must have decreased."""
    for a, b in zip(new, old, strict=True):
        margin = _COST_TOLERANCE * max(1.0, b)
        if a < b - margin:
            return True
        if a > b + margin:
            return False
    return True


def _goals(composite: Composite, goals: Sequence[Controller] | None) -> tuple[bool, ...]:
    controllers = composite.controllers
    if goals is None:
        levels = composite.levels
        last = set(levels[-1]) if len(levels) > 1 else set()
        return tuple(c not in last for c in controllers)
    chosen = set(goals)
    unknown = [c for c in chosen if c not in set(controllers)]
    if unknown or not chosen:
        names = ", ".join(getattr(c, "name", repr(c)) for c in unknown)
        raise InputError(
            "goals must be a non-empty subset of the tasks' controllers"
            + (f"; not among them: {names}" if unknown else "")
        )
    return tuple(c in chosen for c in controllers)

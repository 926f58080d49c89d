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
- the step ``‖v‖ dt`` falls below ``step_tolerance`` with some goal not reached (a step
  that restores a level above the last goals alone, below, does not count), no
  fraction of it improves the goals, or the last 10 steps together lowered no level's
  summed squared goal residual by more than a relative 1e-6, a level whose goals stay
  within a tenth of their tolerances counting for none (an unreachable target: the goals
  sit still while the last level, a posture, keeps moving): the closest point that
  the limits and the levels above allow — ``"stalled"``;
- ``max_iterations`` run out — ``"max_iterations"``;
- a level QP of a goal's level, or of the limits' rows above them, failed (no back-end
  solved it) — ``"failed"``. A level below every goal that fails (a posture: DAQP,
  ProxQP and OSQP all failed Baxter's on a thin wedge that an elbow at its lower bound
  and a finger at its upper bound left in its null space) leaves that step as the levels
  above set it — feasible, and optimal for every goal — and the solve goes on.

Each step is backtracked: a step that would raise the summed squared residual of the
goals of the highest level it changes is halved (up to 12 times), so full Gauss–Newton
steps cannot chatter about an unreachable target (the stretched-out singularity) and the
solve settles instead. The QP's singularity damping fades with the goals' residual
``‖e‖`` (the square root of their summed squared residuals): its coefficient is scaled
by ``min(1, ‖e‖/0.1)`` — a damping that vanishes with the error, as Sugihara's (2011)
Levenberg–Marquardt IK, so that the last steps are Gauss–Newton's even where the
Jacobian is ill-conditioned: there a fixed damping of 0.1 crept at 2 % a step (measured
on 60 random reachable targets of the Panda, UR5, Z1 and Kinova, tolerance 1e-6: 48
reached and 9 out of iterations with it, 56 and 1 with the fade). A step that no
halving makes better is computed again before the solve says it stalled: first for the
goals' levels alone — the posture's motion along the goals' null space can spoil them at
second order faster than the step corrects them (a Talos arm near a singular
configuration, ``σ_min/σ_max = 5e-4``, stalled 6e-5 from its target; the goals alone
reached it in 2 steps) —, then with the QP's own damping where it was faded; the steps
that follow are computed that way too. The goals' levels alone also compute the steps
once the whole set lags near the goals: a step taken within ``‖e‖ < 0.1`` that leaves
more than a hundredth of the goals' summed squared residual — a tenth of ``‖e‖``, where
Gauss–Newton squares it — (more than ``c + (1 − c)·ρ`` of it, ``c`` = 0.01, where the
linear model itself leaves ``ρ = max_i (1 − k_i dt)²`` at the goals' gains ``k_i``; none
for ``k dt ≥ 2``). There the posture's motion along the goals' null space
spoils them at second order, and they close only as fast as that motion dies away: a
Panda hand under a posture of gain 0.1 took 41–47 steps where the hand alone takes 7–9
(measured on 30 random reachable targets each of the Panda, UR5, Z1 and Kinova from the
home posture, tolerance 1e-6, median steps of the Panda's and Z1's solves: 11.5 → 9
and 11 → 8 with a posture of gain 1, 32 → 8 and 22 → 7.5 with 0.1, 23.5 → 10 and 17.5 →
8 with 3; no target reached before is missed now, two more are reached; a threshold of
a quarter instead of a hundredth gave 9.5, 9, 10 and 9, 8, 8.5). Should the
goals alone lag too and keep no less of their cost than the set's step that started
them did, or fail to improve on a point — an ill-conditioned goal, whose damped steps
crawl where the posture's motion carries the arm away from the singularity —, the whole
set computes the steps again, and the goals alone are tried again after 1, 2, 4 … 16
steps. Damped steps that lag but still outpace the set are kept: a Panda hand whose
approach from home crosses a near-singular stretch (``σ_min/σ_max`` ≈ 3e-4 … 1e-3), where
the set's steps kept half the hand's cost and the hand's alone a 64th, took 140 steps
with the goals given up at their first lag, 55 now (12 stock arms × 15 random targets,
from home and from random starts: the same targets reached, the Panda's mean steps from
home 22.5 → 11). A level above the last goals (the feet under the hands) that keeps more
than half its cost five steps in a row — knocked off by the goals below it at each of
their steps, it closes only as fast as they spoil it — is restored by steps for the
levels up to it alone, in whatever way the steps are computed then, until it is held;
the whole set computes them again from there. Talos's feet and centre of mass under two
hands sent out of reach crept at 0.9–1.0 of their cost a step and ended the 200 steps
2.6e-5 and 5.3e-5 off (tolerances 1e-6); they are now held when the solve stalls (the
reachable probes above: the same targets, the same steps). Above every level in
that order stand the limits' violations (:meth:`~cbopt.cb.limits.Limit.violation`): a
step may not increase them, and one that lowers them is taken whatever it does to the
goals — the collision dampers are only the distances' linearisation, which a step of one
second overshoots (measured: the Panda's hand 1.4 cm inside a sphere it should have kept
2 cm from, the UR5's wrist 5 cm), and a start outside the limits is brought back first.
"Reached" needs the limits held (to 1e-9) as well as the goals. A linear step keeps the
levels it holds (a foot where it stands) only to first order, and a strict comparison
would refuse every step of the levels below for that drift (a humanoid shifting its
centre of mass over its feet crept 200 steps and stopped 1.4 cm short). So a level whose
goals stay within a tenth of their tolerances, before and after the step, counts as
unchanged; and a step refused because a level whose goals were reached got worse is
judged together with the next one to four steps from it (the watchdog of Chamberlain et
al. 1982: those steps correct the drift), and taken with them as soon as together they
are no worse — or restore that level (its goal cost cut to a quarter per step:
Gauss–Newton, or a joint closing on its limit at half the distance a step) while leaving
every other level no worse. Should those steps not do it, one to four steps for the levels
up to that one alone are tried from the trial: Gauss–Newton on them, they bring it back
within a tenth of its tolerances, quadratically, keeping what the step gained below, and
are taken once together no worse — given up once it is back and the rest still worse
(Talos's feet knocked 8 cm off by a first left-hand step of 2 rad, which the steps of the
whole set kept off: the solve crept by halved steps and stalled at its start, 2.7 from
the target; now reached in 21 steps); each step counts as an iteration.

The tasks are anything :func:`~cbopt.cb.stack` takes: a controller, a
:class:`~cbopt.cb.Composite`, or a list of items, highest priority first (a tuple in the
list is one level, its controllers optionally :class:`~cbopt.cb.Weighted`). A goal
without a reference (a target never set) could never be reached and is refused
(:class:`~cbopt.errors.InputError`); another controller without one adds no rows.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, replace
from enum import StrEnum
from typing import NamedTuple

import numpy as np
from numpy.typing import ArrayLike

from cbopt.cb.composite import Composite, Item, stack
from cbopt.cb.controllers.base import Controller
from cbopt.cb.hierarchical_qp import HierarchicalQP, HQPSettings, HQPStep
from cbopt.cb.hqp import LevelStatus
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
    limit_violation: float
    """How far ``q`` is outside the QP's limits (:meth:`~cbopt.cb.limits.Limit.violation`:
    joint positions beyond their bounds, rad or m, and collision pairs closer than their
    safety distance, m, summed); at most 1e-9 (round-off) when every limit holds, as
    "reached" requires."""

    @property
    def success(self) -> bool:
        """Whether every goal is reached."""
        return self.status is IKStatus.REACHED


class _Point(NamedTuple):
    """A configuration of :func:`inverse_kinematics`: its state, the controllers'
    residuals and reached flags, the costs of the line search (the limits' violation,
    then each level's goal cost), whether every goal is reached within the limits."""

    state: ControlState
    residuals: tuple[float | None, ...]
    reached: tuple[bool, ...]
    costs: list[float]
    done: bool


def _composite(tasks: Item | Sequence[Item]) -> Composite:
    if isinstance(tasks, list):
        return stack(*tasks)
    return Composite.of(tasks)  # type: ignore[arg-type]  # of() names what it cannot take


_IK_SETTINGS = HQPSettings(solver=LexicographicSettings(damping=0.1, damping_threshold=0.01))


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
    composite: Composite, state: ControlState, wanted: tuple[bool, ...] | None = None
) -> tuple[tuple[float | None, ...], tuple[bool, ...]]:
    """Each controller's residual at ``state`` (``None`` without a reference, or where
    ``wanted`` says it is not needed) and whether it is within its tolerance."""
    controllers = composite.controllers
    wanted = (True,) * len(controllers) if wanted is None else wanted
    residuals = tuple(c.residual(state) if w and c.has_reference() else None
                      for c, w in zip(controllers, wanted, strict=True))  # fmt: skip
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
    default limits and damps only levels conditioned worse than 0.01, so that the
    Gauss–Newton steps keep converging fast close to the goal; the backtracking, not a
    damping, keeps the steps from chattering at the limits and barriers — the closed
    loop's ``constrained_damping`` made a Talos CoM shift whose knee closes on its limit
    take 14–31 steps instead of 2–8: :class:`~cbopt.cb.hqp.LexicographicSettings`)."""
    composite = _composite(tasks)
    hqp = _qp(robot, composite, qp, _IK_SETTINGS)
    is_goal = _goals(composite, goals)
    _check_goals(composite, is_goal)
    dt = positive(dt, "dt")
    step_tolerance = positive(step_tolerance, "step_tolerance")
    if isinstance(max_iterations, bool) or not isinstance(max_iterations, int | np.integer):
        raise InputError(f"max_iterations must be an int, got {max_iterations!r}")
    if max_iterations < 0:
        raise InputError(f"max_iterations must be ≥ 0, got {max_iterations}")
    q = robot.check_q(q0, "q0").copy()
    status, iterations = IKStatus.MAX_ITERATIONS, 0
    level_of = [k for k, level in enumerate(composite.levels) for _ in level]
    last_goal = max(k for k, goal in zip(level_of, is_goal, strict=True) if goal)
    # the order of the line search: the limits' violation first, then each level's goals
    goal_floors = _costs(tuple(_HELD * c.tolerance for c in composite.controllers), is_goal,
                         level_of)  # fmt: skip
    floors = [_LIMIT_TOLERANCE, *goal_floors]

    def at(q: FloatArray) -> _Point:
        state = ControlState(robot, q)
        residuals, reached = _residuals(composite, state, is_goal)  # the goals only
        violation = sum(limit.violation(state) for limit in hqp.limits)
        done = violation <= _LIMIT_TOLERANCE and all(
            r for r, g in zip(reached, is_goal, strict=True) if g
        )
        costs = [violation, *_costs(residuals, is_goal, level_of)]
        return _Point(state, residuals, reached, costs, done)

    # the stacks of the first k levels: a watchdog restores a drifted level with them alone
    prefixes = [composite.upto(k) for k in range(1, len(composite.levels) + 1)]
    # the levels below every goal (a posture) left out of a retried or lagging step
    goal_levels = prefixes[last_goal] if last_goal + 1 < len(composite.levels) else None
    retry = _AS_SET
    # what the linear model leaves of the goals' squared residual after a step, per level
    expected = _expected(composite, is_goal, level_of, dt)
    lagging = _Lagging(_LAG + (1.0 - _LAG) * max(expected), last_goal + 1,
                       goal_levels is not None)  # fmt: skip
    bars = [_SUSTAINED_LAG + (1.0 - _SUSTAINED_LAG) * rho for rho in expected]

    def solve(point: _Point, levels: Composite | None = None) -> FloatArray | None:
        nonlocal iterations
        settings = hqp.settings
        hqp.settings = settings if retry == _OWN_DAMPING else _faded(settings, _error(point))
        if levels is None and lagging.level is not None:  # the levels up to the lagging one
            levels = prefixes[lagging.level - 1]
        elif levels is None and retry == _GOALS_ONLY:
            levels = goal_levels
        tasks = composite if levels is None else levels
        try:
            v = hqp.solve(point.state, tasks, dt)
        finally:
            hqp.settings = settings
        iterations += 1
        last = hqp.last
        return None if last is not None and _failed_goal(last, last_goal) else v * dt

    def watchdog(trial: _Point, worse: int) -> _Point | None:
        """The watchdog of Chamberlain et al. (1982; module docstring) after a ``trial``
        that made the reached level ``worse`` (its index in the costs) worse — a linear
        step drifts it to second order: the next one to four steps from the trial, of the
        whole set, then of the levels up to that one alone; the point where together they
        are taken, or ``None`` (backtrack)."""
        kept = [level(here) for level in held]
        for levels in (None, prefixes[worse - 1]):
            ahead = trial
            for _ in range(_LOOKAHEAD):
                onward = solve(ahead, levels) if iterations < max_iterations else None
                if onward is None:  # out of budget, or a failed QP: backtrack instead
                    break
                before, ahead = ahead, at(robot.integrate(ahead.state.q, onward))
                if _not_worse(ahead.costs, here.costs, floors):
                    return ahead
                if levels is None and _restoring(ahead.costs, before.costs, here.costs, kept,
                                                 floors):  # fmt: skip
                    return ahead
                if levels is not None and ahead.costs[worse] <= floors[worse]:
                    break  # restored, and still worse below: more of these steps cannot help
        return None

    here = at(q)
    history = [here.costs]
    held = [_level_reached([]), *(
        _level_reached([i for i, k in enumerate(level_of) if k == level and is_goal[i]])
        for level in range(len(composite.levels)))]  # fmt: skip
    while not here.done and iterations < max_iterations:
        step = solve(here)
        if step is None:
            status = IKStatus.FAILED
            break
        trial = at(robot.integrate(here.state.q, step))
        worse = _worse_level(trial.costs, here.costs, floors)
        taken = worse is None
        if worse is not None and held[worse](here):
            restored = watchdog(trial, worse)
            if restored is not None:
                trial, taken = restored, True
                step = robot.difference(here.state.q, restored.state.q)
        halvings = 0  # backtracking: never worsen the goals lexicographically
        while not taken and halvings < _HALVINGS:
            halvings += 1
            if halvings < _HALVINGS:
                step = 0.5 * step
                trial = at(robot.integrate(here.state.q, step))
                taken = _not_worse(trial.costs, here.costs, floors)
        if halvings == _HALVINGS and lagging.level is not None:  # they fail here: the set
            lagging.give_up()
            retry = _AS_SET
            continue
        if halvings == _HALVINGS:  # no step along v helps: retried, else a stationary point
            faded = _fade(hqp.settings, _error(here)) < 1.0
            retry = _next_retry(retry, goal_levels is not None, faded)
            if retry != _AS_SET:
                continue
            status = IKStatus.STALLED
            break
        lagged = lagging.level  # this step was the levels up to that one alone
        held_now = lagged is not None and trial.costs[lagged] <= floors[lagged]
        lag = _lag(trial.costs, here.costs, floors, bars, last_goal + 1)
        lagging.after(_goal_ratio(trial, here), lag, retry == _AS_SET, held_now)
        if held_now and lagged != last_goal + 1:  # restored: the whole set from here
            retry = _AS_SET
        here = trial
        history.append(here.costs)
        if not here.done and (
            (lagged in (None, last_goal + 1) and float(np.linalg.norm(step)) <= step_tolerance)
            or _no_progress(history, floors)
        ):
            status = IKStatus.STALLED
            break
    q = here.state.q
    residuals, reached = _residuals(composite, here.state)  # every controller's
    if here.done:
        status = IKStatus.REACHED
    names = tuple(c.name for c in composite.controllers)
    return IKResult(q, status, iterations, names, residuals, reached, is_goal, here.costs[0])


_HALVINGS = 12  # a step shrunk by 2¹² without improving anything: stalled
_DAMPING_SCALE = 0.1  # m, rad: below this residual of the goals the damping fades with it
_LIMIT_TOLERANCE = 1e-9  # rad, m: a limit violated by no more than this (round-off) holds
_COST_TOLERANCE = 1e-12  # relative change of a level's goal cost that counts as a change
_ERROR_ROUNDOFF = 1e-14  # m, rad: an error's round-off; a cost b moves by ~√b times it
_LOOKAHEAD = 4  # steps the watchdog takes from a refused trial before backtracking
_CONTRACTION = 0.25  # cost ratio per watchdog step of a level being restored
_LAG = 0.01  # a step near the goals leaving more of their cost than this lags (a tenth of ‖e‖)
_SUSTAINED_LAG = 0.5  # … for a level above the last goals, in :data:`_SUSTAINED` steps in a row
_SUSTAINED = 5
_HELD = 0.1  # a level whose goals are within this fraction of their tolerances is held
_STALL_WINDOW = 10  # steps over which the goals must progress …
_STALL_PROGRESS = 1e-6  # … by this fraction of some level's goal cost, or the solve stalled


_AS_SET, _GOALS_ONLY, _OWN_DAMPING = 0, 1, 2  # how a step is computed (module docstring)


def _next_retry(retry: int, below_goals: bool, faded: bool) -> int:
    """After a step that no halving made better: the next way to compute it that applies
    — the goals' levels alone (when levels below them exist), then the QP's own damping
    (when it was faded) — or :data:`_AS_SET` when none is left (stalled)."""
    if retry < _GOALS_ONLY and below_goals:
        return _GOALS_ONLY
    if retry < _OWN_DAMPING and faded:
        return _OWN_DAMPING
    return _AS_SET


class _Lagging:
    """The steps computed for the levels up to a lagging one alone (module docstring):
    that level's index in the costs (``level``; ``None`` while the whole set computes
    the steps) — the last level of goals once the goals' summed cost lags
    (:func:`_goal_ratio` above ``bar``), a level above it (feet under a hand) once it
    lagged :data:`_SUSTAINED` steps in a row (:func:`_lag`) —, and after those steps
    lagged more than the set's step that started them, or failed to improve on a point,
    the steps to wait before they are tried again (1, 2, 4 … 16, doubling each time).
    ``last``: the last level of goals; ``below``: levels below it exist."""

    def __init__(self, bar: float, last: int, below: bool) -> None:
        self.level: int | None = None
        self._bar, self._last, self._below = bar, last, below
        self._wait = self._backoff = 0
        self._set_ratio = 1.0  # what the set's lagging step left of the lagging cost
        self._run = (0, 0)  # (level above the last goals, steps in a row it lagged)

    def give_up(self) -> None:
        """Back to the whole set, and wait before trying the levels alone again."""
        self.level = None
        self._backoff = min(2 * self._backoff or 1, 16)
        self._wait = self._backoff

    def after(
        self,
        ratio: float | None,
        lag: tuple[int, float, bool] | None,
        as_set: bool,
        held: bool,
    ) -> None:
        """After a step (computed for the whole set when ``as_set``) that left ``ratio``
        of the goals' summed cost (:func:`_goal_ratio`) and ``lag`` of a level above the
        last goals (:func:`_lag`); ``held``: the level the step was computed up to is
        held after it. The goals alone are given up when they lag *and* keep no less
        than the set's step that started them (a damped, ill-conditioned goal crawling
        where the levels below carry the arm away from its singularity), not when,
        damped, they still outpace the set; the levels up to a higher one once it is held
        (or no longer the highest one off), or when they lag as much as the set did."""
        lags = ratio is not None and ratio > self._bar
        k, k_ratio, k_lags = lag if lag is not None else (0, 1.0, False)
        if self.level is not None and self.level != self._last:  # a level above the goals
            if held or k != self.level:
                self.level = None
            elif k_lags and k_ratio >= self._set_ratio:
                self.give_up()
            return
        run = self._run[1] + 1 if k_lags and self._run[0] == k else int(k_lags)
        self._run = (k, run)
        if run >= _SUSTAINED:  # in any mode: the goals alone, or a retry, spoil it too
            self.level, self._set_ratio, self._run = k, k_ratio, (0, 0)
        elif self.level is not None:  # the goals alone
            if ratio is not None and lags and ratio >= self._set_ratio:
                self.give_up()
        elif self._wait:
            self._wait -= 1
        elif as_set and ratio is not None and lags and self._below:
            self.level, self._set_ratio = self._last, ratio


def _expected(
    composite: Composite, is_goal: tuple[bool, ...], level_of: list[int], dt: float
) -> list[float]:
    """Per level of the costs (0: the limits), what the linear model leaves of its goals'
    squared residual after a step: ``ρ = max_i min((1 − k_i dt)², 1)`` over its goals'
    gains ``k_i`` (0 for Gauss–Newton's ``k dt = 1``)."""
    expected = [0.0] * (level_of[-1] + 2)
    for c, goal, k in zip(composite.controllers, is_goal, level_of, strict=True):
        if goal:
            expected[k + 1] = max(expected[k + 1], min((1.0 - c.gain * dt) ** 2, 1.0))
    return expected


def _goal_ratio(new: _Point, old: _Point) -> float | None:
    """What a step taken near the goals (``‖e‖ <`` :data:`_DAMPING_SCALE` before it) left
    of their summed squared residual, ``None`` farther out. A step lags
    (:class:`_Lagging`) when this exceeds ``c + (1 − c)·ρ``, ``c`` = :data:`_LAG`, with ``ρ``
    the largest fraction the linear model leaves at the goals' gains (:func:`_expected`;
    a step of ``k dt ≥ 2`` never lags). Where a Gauss–Newton step on the goals alone
    would square their residual, the levels below them (a posture) moving the
    configuration along the goals' null space spoil the goals at second order, and the
    goals then close only as fast as that motion dies away (module docstring)."""
    before = sum(old.costs[1:])
    if not 0.0 < before < _DAMPING_SCALE**2:
        return None
    return sum(new.costs[1:]) / before


def _lag(
    new: list[float], old: list[float], floors: list[float], bars: list[float], last: int
) -> tuple[int, float, bool] | None:
    """``(k, ratio, lags)`` of a step from the costs ``old`` to ``new``: ``k`` the highest
    level of goals not held (within its floor) before it, when it is above the last level
    of goals ``last`` and near its goals (``‖e_k‖ <`` :data:`_DAMPING_SCALE`); ``ratio``
    what the step left of its cost; ``lags`` whether that is more than ``bars[k]``
    (``c + (1 − c)·ρ_k``, ``c`` = :data:`_SUSTAINED_LAG`). ``None`` otherwise. The feet of
    a humanoid knocked off by a hand's step close only as fast as the hand's motion
    spoils them: 0.9–1.0 of their cost a step, for 200 steps (module docstring)."""
    for k in range(1, last):
        if old[k] <= floors[k]:
            continue
        if old[k] >= _DAMPING_SCALE**2:
            return None
        ratio = new[k] / old[k]
        return k, ratio, ratio > bars[k]
    return None


def _error(point: _Point) -> float:
    """``‖e‖``: the square root of the goals' summed squared residuals at ``point``."""
    return math.sqrt(sum(point.costs[1:]))


def _fade(settings: HQPSettings, error: float) -> float:
    """The factor ``min(1, ‖e‖/``:data:`_DAMPING_SCALE```)`` on the singularity damping of
    ``settings`` at the goals' residual ``‖e‖`` (module docstring); 1 without damping."""
    return min(1.0, error / _DAMPING_SCALE) if settings.solver.damping else 1.0


def _faded(settings: HQPSettings, error: float) -> HQPSettings:
    """``settings`` with the singularity damping scaled by :func:`_fade`."""
    fade = _fade(settings, error)
    if fade == 1.0:
        return settings
    solver = settings.solver
    return replace(settings, solver=replace(solver, damping=solver.damping * fade))


def _failed_goal(step: HQPStep, last_goal: int) -> bool:
    """Whether a level QP failed at or above the composite's level ``last_goal`` (the
    limits' rows come first; a priority level without rows this tick has no QP)."""
    status = step.solution.level_status
    with_rows = [k for k, level in enumerate(step.composite.levels)
                 if any(c.has_reference() for c in level)]  # fmt: skip
    goal_rows = len(status) - len(with_rows) + sum(k <= last_goal for k in with_rows)
    return LevelStatus.FAILED in status[:goal_rows]


def _no_progress(history: list[list[float]], floors: list[float]) -> bool:
    """Whether the last :data:`_STALL_WINDOW` steps lowered no level's goal cost by more
    than :data:`_STALL_PROGRESS` of it (measured on an unreachable UR5 target 3 m away:
    the residual is constant to 8 digits after 40 steps, whose posture level still moves;
    a slow but real approach gains percents per window). A level within its ``floors``
    at both ends (its goals held to a tenth of their tolerances) makes no progress that
    counts: Talos's feet and centre of mass went on shrinking from 1e-13 to 1e-14 while
    both hands, out of reach, sat 0.14 off, and the solve ran its 200 steps."""
    if len(history) <= _STALL_WINDOW:
        return False
    before, now = history[-1 - _STALL_WINDOW], history[-1]
    return all(b - a <= _STALL_PROGRESS * b or (a <= floor and b <= floor)
               for a, b, floor in zip(now, before, floors, strict=True))  # fmt: skip


def _costs(
    residuals: tuple[float | None, ...], is_goal: tuple[bool, ...], level_of: list[int]
) -> list[float]:
    """Per level, the sum of its goals' squared residuals."""
    costs = [0.0] * (level_of[-1] + 1)
    for r, goal, k in zip(residuals, is_goal, level_of, strict=True):
        if goal and r is not None:
            costs[k] += r * r
    return costs


def _worse_level(new: list[float], old: list[float], floors: list[float]) -> int | None:
    """Lexicographic order of the levels' goal costs: the first level that changes (beyond
    round-off, and not within its ``floors`` both times: its goals held to
    :data:`_HELD` of their tolerances) must have decreased. ``None`` if it did (or nothing
    changed), else that level. Round-off is a relative 1e-12 of a goal cost ``b = Σ‖e‖²`` or,
    for small costs, the ``2 ‖e‖ δe`` that an error's own round-off ``δe`` moves it by:
    an absolute 1e-12 hid the last stretch of a goal of tolerance 1e-6 (a cost of 1e-12),
    where a step of twice the Gauss–Newton step (``k dt = 2``) flips the error at an
    unchanged cost — taken as "no change" over and over until the solve stalled (65 of 120
    random reachable targets of the Panda, UR5, Z1 and Kinova reached; 107 with this
    margin, as with ``k dt = 1``)."""
    for k, (a, b, floor) in enumerate(zip(new, old, floors, strict=True)):
        if a <= floor and b <= floor:
            continue
        # the limits' violation (k = 0: m, rad, through coal's distances) keeps 1e-12
        margin = (max(_COST_TOLERANCE * b, _ERROR_ROUNDOFF * math.sqrt(b)) if k
                  else _COST_TOLERANCE * max(1.0, b))  # fmt: skip
        if a < b - margin:
            return None
        if a > b + margin:
            return k
    return None


def _not_worse(new: list[float], old: list[float], floors: list[float]) -> bool:
    """Whether ``new`` is not lexicographically worse than ``old`` (:func:`_worse_level`)."""
    return _worse_level(new, old, floors) is None


def _restoring(
    new: list[float], last: list[float], old: list[float], kept: list[bool], floors: list[float]
) -> bool:
    """Whether the watchdog's point ``new`` (after ``last``, from ``old``) restores the
    levels that were reached at ``old`` (``kept``): each within its floor or its cost cut
    to :data:`_CONTRACTION` of ``last``'s (a residual halved per step, as Gauss–Newton or a
    joint closing on its limit at ``position_gain = 0.5`` restores it), while the other
    levels are not worse than at ``old`` (:func:`_not_worse` with the kept levels left
    out). The next steps go on restoring them: each decreases the highest level first."""
    if not any(kept):
        return False
    for k, keep in enumerate(kept):
        if keep and new[k] > max(floors[k], _CONTRACTION * last[k]):
            return False
    others = [0.0 if keep else c for c, keep in zip(new, kept, strict=True)]
    before = [0.0 if keep else c for c, keep in zip(old, kept, strict=True)]
    return _not_worse(others, before, floors)


def _level_reached(goals: list[int]) -> Callable[[_Point], bool]:
    """Whether the ``goals`` (controller indices) of a level are reached at a point (a
    level without goals never is)."""
    return lambda point: bool(goals) and all(point.reached[i] for i in goals)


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


def _check_goals(composite: Composite, is_goal: tuple[bool, ...]) -> None:
    """A goal without a reference could never be reached: refused by name."""
    unset = [c.name for c, goal in zip(composite.controllers, is_goal, strict=True)
             if goal and not c.has_reference()]  # fmt: skip
    if unset:
        raise InputError(
            f"goal {', '.join(unset)} has no reference: set its target first"
            if len(unset) == 1
            else f"goals {', '.join(unset)} have no reference: set their targets first"
        )

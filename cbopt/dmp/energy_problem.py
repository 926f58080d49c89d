r"""The energy optimisation of a DMP on a fixed grid, in numbers (no solver here).

Notation: :mod:`cbopt.dmp`; the driven joints and torque joints: :mod:`cbopt.dynamics`.
On the uniform grid ``t_k = k dt`` (``k = 0 … n−1``, the last sample at
``⌈τ/dt⌉ dt ≥ τ``) the rollout is affine in the weights ``W`` (shape
``(n_basis, n_dof)``, column ``j`` the weights of DOF ``j``; :meth:`DMP.affine_rollout`)::

    X = Sx W + ox,   Ẋ = Sv W + ov,   Ẍ = Sa W + oa          (each (n, n_dof))

and the torques ``T[k] = τ(X[k], Ẋ[k], Ẍ[k])`` (RNEA) are the only nonlinear part. The
objective (trapezoidal rule, ``c_k = dt`` inside and ``dt/2`` at both ends)::

    torque:  E(W) = Σ_k c_k ‖T[k]‖²                                   (N²·m²·s)
    power:   E(W) = Σ_k c_k Σ_j ρ(T[k, j] Ẋ[k, j]),  ρ(p) = √(p² + ε²) − ε   (J)

(the power sums over the driven joints, the only ones that move; ``ρ`` is a smooth
``|p|`` whose error is below ``ε`` per joint) is minimised as
``J(W) = E(W) / E(W₀) + λ ‖W − W₀‖² / (n_dof n_basis)`` with ``W₀`` the learned weights:
the energy relative to the unoptimised DMP's, and a trust term keeping the weights, hence
the movement, near the learned ones. The constraints, each a named group of
``lower ≤ value ≤ upper`` (:class:`Bounded`), are linear in ``W`` except the last:

- each subgoal: ``|x(t_s) − q_s| ≤ tol_s``, with ``x(t_s)`` linear between grid samples;
- ``goal position``, ``goal velocity``, ``goal acceleration``: at the last sample,
  ``x = g``, ``ẋ = 0`` and ``ẍ = 0`` (the DMP arrives at rest, its attractor at the goal);
- ``joint limits`` and ``velocity limits`` of the driven joints at every sample after the
  first (the first is the fixed start ``x0``, ``ẋ(0)``);
- ``torque limits`` of the torque joints at every sample;
- ``path deviation`` (the trust region, when ``max_deviation`` is finite): every driven
  coordinate within ``δ`` rad of the learned movement at every sample after the first,
  ``|X[k, j] − X₀[k, j]| ≤ δ`` — the optimised movement keeps the learned one's shape.

Constraints hold on the grid only: execute the optimised DMP with the same step ``dt``
(its rollout and online steps integrate exactly the same way; see
:class:`~cbopt.dmp.optimize.EnergyResult`).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, replace
from functools import cached_property
from itertools import chain, repeat
from typing import Any, NamedTuple, cast

import numpy as np
from numpy.typing import ArrayLike
from scipy import sparse
from scipy.optimize import linprog

from cbopt.checks import FloatArray, as_vector, positive
from cbopt.dmp.dmp import DMP, AffineRollout
from cbopt.dmp.subgoals import Subgoal
from cbopt.dynamics import DrivenJoints
from cbopt.dynamics.payload import Payload
from cbopt.errors import InputError, ShapeError

OBJECTIVES = ("torque", "power")

#: Names of the constraint groups other than the subgoals.
GOAL_GROUPS = ("goal position", "goal velocity", "goal acceleration")
LIMIT_GROUPS = ("joint limits", "velocity limits", "torque limits")
#: The trust region's group: the path stays near the learned one.
DEVIATION_GROUP = "path deviation"

#: Slack on the time of a subgoal at the very end of the movement (s).
_TIME_SLACK = 1e-9


class LinearRows(NamedTuple):
    """The linear constraint groups as ``lower ≤ A vec(W) + b ≤ upper``; ``names[i]`` is
    the group of row ``i``."""

    A: FloatArray
    b: FloatArray
    lower: FloatArray
    upper: FloatArray
    names: tuple[str, ...]


class Signals(NamedTuple):
    """The sampled movement, rows are samples: ``x``, ``xd``, ``xdd`` (``(n, n_dof)``) and
    the torque joints' torques ``tau`` (``(n, n_tau)``); numpy arrays or CasADi
    expressions of the same shapes."""

    x: Any
    xd: Any
    xdd: Any
    tau: Any


class Ops(NamedTuple):
    """The few operations the formulas need, for numpy arrays or CasADi expressions:
    ``const`` (wrap a numpy constant), ``flat`` (column-major vector), ``total`` (sum of all
    entries), ``sqrt`` and ``torques(x, xd, xdd)`` (the RNEA of the torque joints)."""

    const: Callable[[FloatArray], Any]
    flat: Callable[[Any], Any]
    total: Callable[[Any], Any]
    sqrt: Callable[[Any], Any]
    torques: Callable[[Any, Any, Any], Any]


@dataclass(frozen=True, eq=False)
class Bounded:
    """A named constraint group ``lower ≤ value(signals) ≤ upper`` (flattened
    column-major; bounds may be ``±inf``). ``unit`` names the unit of its violation;
    ``linear`` says whether ``value`` is affine in the weights (it does not use ``tau``);
    ``columns`` are the signal's columns a limit group constrains at every sample."""

    name: str
    value: Callable[[Signals], Any]
    lower: FloatArray
    upper: FloatArray
    unit: str
    linear: bool = True
    columns: tuple[int, ...] = ()

    def excess(self, signals: Signals) -> FloatArray:
        """By how much each row breaks its bounds for numeric ``signals`` (0 where it
        holds), flattened like the bounds."""
        value = np.ravel(self.value(signals), order="F")
        return np.maximum(self.lower - value, 0.0) + np.maximum(value - self.upper, 0.0)

    def violation(self, signals: Signals) -> float:
        """The largest :meth:`excess` (≥ 0)."""
        return float(self.excess(signals).max(initial=0.0))


@dataclass(frozen=True, eq=False)
class EnergyProblem:
    """One energy optimisation (module docstring), built by :func:`build_problem`.

    ``amap`` is the affine rollout on the grid, ``weights`` the learned ``W₀`` (shape
    ``(n_basis, n_dof)``), ``quadrature`` the ``c_k``, ``constraints`` the groups in
    order (subgoals, goal, limits), ``held_load`` the largest static torque excess of the
    held joints outside the torque joints (constant during the movement, N·m),
    ``problems`` what makes the request infeasible before any solve (empty if nothing
    obvious), ``energy_scale`` the normaliser ``E(W₀)`` (1 if that is 0).
    """

    dmp: DMP
    joints: DrivenJoints
    amap: AffineRollout
    goal: FloatArray
    tau: float
    dt: float
    objective: str
    smoothing: float
    trust_weight: float
    weights: FloatArray
    quadrature: FloatArray
    constraints: tuple[Bounded, ...]
    held_load: float
    problems: tuple[str, ...]
    energy_scale: float

    @property
    def x0(self) -> FloatArray:
        """The fixed start of the movement."""
        return self.amap.ox[0].copy()

    @property
    def v0(self) -> FloatArray:
        """The fixed initial velocity of the movement."""
        return self.amap.ov[0].copy()

    @property
    def n_weights(self) -> int:
        """Number of decision variables ``n_dof · n_basis``."""
        return int(self.weights.size)

    def kinematics(self, W: Any, ops: Ops) -> Signals:
        """``x, ẋ, ẍ`` of the movement with weights ``W`` (shape ``(n_basis, n_dof)``),
        without torques (``tau`` is ``None``)."""
        a, c = self.amap, ops.const
        return Signals(c(a.Sx) @ W + c(a.ox), c(a.Sv) @ W + c(a.ov), c(a.Sa) @ W + c(a.oa), None)

    def signals(self, W: Any, ops: Ops) -> Signals:
        """The movement with weights ``W``, torques included."""
        s = self.kinematics(W, ops)
        return s._replace(tau=ops.torques(s.x, s.xd, s.xdd))

    def residuals(self, signals: Signals) -> Any:
        """The residuals ``r`` the energy integrates a function ``φ`` of: the torques
        ``T`` (shape ``(n, n_tau)``) or the driven joints' powers ``T_j Ẋ_j`` (``(n, n_dof)``).
        """
        if self.objective == "torque":
            return signals.tau
        return signals.tau[:, self._driven_rows] * signals.xd

    def integrand(self, r: Any, ops: Ops) -> Any:
        """``φ(r)``: ``r²`` or ``ρ(r) = √(r² + ε²) − ε``."""
        if self.objective == "torque":
            return r * r
        return ops.sqrt(r * r + self.smoothing**2) - self.smoothing

    def curvature(self, r: Any, ops: Ops) -> Any:
        """``φ''(r)``: ``2`` or ``ε² / (r² + ε²)^{3/2}`` (positive: ``φ`` is convex)."""
        if self.objective == "torque":
            return 2.0
        root = ops.sqrt(r * r + self.smoothing**2)
        return self.smoothing**2 / (root * root * root)

    def quadrature_matrix(self, columns: int) -> FloatArray:
        """The quadrature weights ``c_k`` repeated over ``columns`` columns, ``(n, columns)``."""
        return np.repeat(self.quadrature[:, None], columns, axis=1)

    def energy(self, signals: Signals, ops: Ops) -> Any:
        """``E = Σ_k c_k Σ_j φ(r[k, j])`` of the movement (module docstring)."""
        r = self.residuals(signals)
        weights = ops.const(self.quadrature_matrix(self._width))
        return ops.total(weights * self.integrand(r, ops))

    def cost(self, W: Any, signals: Signals, ops: Ops) -> Any:
        """``J = E / E(W₀) + λ ‖W − W₀‖² / (n_dof n_basis)``."""
        step = W - ops.const(self.weights)
        trust = ops.total(step * step) * (self.trust_weight / self.n_weights)
        return self.energy(signals, ops) / self.energy_scale + trust

    @property
    def _width(self) -> int:
        return self.joints.n_tau if self.objective == "torque" else self.joints.n_dof

    @property
    def _driven_rows(self) -> list[int]:
        torque_joints = self.joints.torque_joints
        return [torque_joints.index(j) for j in self.joints.joints]

    @cached_property
    def linear_rows(self) -> LinearRows:
        """The groups that do not involve the torques as ``lower ≤ A vec(W) + b ≤ upper``
        (``vec`` column-major, so column ``i`` of ``A`` is weight ``i mod n_basis`` of DOF
        ``i // n_basis``). Exact: each group's value is linear in the signals (samples picked
        or interpolated), so with ``X = Sx W + ox`` … column ``i`` of ``A`` is its value at
        the signals of the unit weight ``i`` (``Sx``'s column ``i mod n_basis`` in DOF
        ``i // n_basis``, all of them in one batch along a trailing axis) and ``b`` its value
        at ``ox, ov, oa``. Computed once."""
        groups = [g for g in self.constraints if g.linear]
        a = self.amap
        n_basis, n_dof = self.weights.shape

        def unit(S: FloatArray) -> FloatArray:  # (n, n_dof, n_w): the unit weights' signal
            out = np.zeros((S.shape[0], n_dof, n_dof * n_basis))
            for j in range(n_dof):
                out[:, j, j * n_basis : (j + 1) * n_basis] = S
            return out

        def values(s: Signals, batch: int) -> FloatArray:
            parts = [np.reshape(g.value(s), (-1, batch), order="F") for g in groups]
            return np.concatenate(parts or [np.zeros((0, batch))])

        A = values(Signals(unit(a.Sx), unit(a.Sv), unit(a.Sa), None), self.n_weights)
        b = values(Signals(a.ox, a.ov, a.oa, None), 1)[:, 0]
        lower = np.concatenate([g.lower for g in groups] or [np.zeros(0)])
        upper = np.concatenate([g.upper for g in groups] or [np.zeros(0)])
        names = tuple(chain.from_iterable(repeat(g.name, g.lower.size) for g in groups))
        return LinearRows(A, b, lower, upper, names)

    def linear_conflicts(self, tolerance: float) -> list[str]:
        """Which linear groups cannot hold together, from the elastic LP (HiGHS)::

            min Σ_i s_i   s.t.  lower − s ≤ A w + b ≤ upper + s,  s ≥ 0

        Empty when the optimum is within ``tolerance``; otherwise every group with a
        positive slack and its largest one (the violation the best weights leave)."""
        rows = self.linear_rows
        m, n = rows.A.shape
        hi, lo = np.isfinite(rows.upper), np.isfinite(rows.lower)
        eye = sparse.eye(m, format="csr")
        A = sparse.csr_matrix(rows.A)
        A_ub = sparse.vstack([sparse.hstack([A[hi], -eye[hi]]), sparse.hstack([-A[lo], -eye[lo]])])
        b_ub = np.concatenate([(rows.upper - rows.b)[hi], (rows.b - rows.lower)[lo]])
        cost = np.concatenate([np.zeros(n), np.ones(m)])
        bounds = [(None, None)] * n + [(0.0, None)] * m
        lp = linprog(cost, A_ub=A_ub, b_ub=b_ub, bounds=bounds, method="highs")
        if lp.status != 0:
            return [f"the elastic LP of the linear constraints failed: {lp.message}"]
        slack = lp.x[n:]
        worst: dict[str, float] = {}
        for name, value in zip(rows.names, slack, strict=True):
            if value > tolerance:
                worst[name] = max(worst.get(name, 0.0), float(value))
        units = {g.name: g.unit for g in self.constraints}
        return [
            f"the closest weights still miss {name} by {v:.3g} {units[name]}"
            for name, v in worst.items()
        ]

    @property
    def nonlinear_constraints(self) -> tuple[Bounded, ...]:
        """The groups that involve the torques."""
        return tuple(g for g in self.constraints if not g.linear)

    def violations(self, signals: Signals) -> dict[str, float]:
        """Every group's violation (:meth:`Bounded.violation`) by name, the limit groups
        always listed (0 when nothing has such a limit); ``torque limits`` includes
        :attr:`held_load`."""
        out = {g.name: g.violation(signals) for g in self.constraints}
        for name in LIMIT_GROUPS:
            out.setdefault(name, 0.0)
        out["torque limits"] = max(out["torque limits"], self.held_load)
        return out


_NUMPY_OPS: dict[str, Callable[[Any], Any]] = dict(
    const=lambda a: a,
    flat=lambda e: np.ravel(e, order="F"),
    total=np.sum,
    sqrt=np.sqrt,
)


def numpy_ops(joints: DrivenJoints) -> Ops:
    """:class:`Ops` on numpy arrays, torques from Pinocchio."""
    return Ops(**_NUMPY_OPS, torques=joints.torques)


def build_problem(
    dmp: DMP,
    joints: DrivenJoints,
    subgoals: Sequence[Subgoal],
    *,
    x0: ArrayLike | None,
    goal: ArrayLike | None,
    tau: float | None,
    dt: float | None,
    torque_limits: Mapping[str, float] | ArrayLike | None,
    objective: str,
    smoothing: float,
    trust_weight: float,
    samples_per_basis: int,
    max_deviation: float = math.inf,
    payload: Payload | None = None,
) -> EnergyProblem:
    """Validate a request and build its :class:`EnergyProblem` (arguments as for
    :func:`~cbopt.dmp.optimize.optimize_energy`; ``smoothing`` is relative to the mean
    absolute power of the unoptimised DMP; ``dt=None`` is :func:`default_step`;
    ``max_deviation`` is the trust region's ``δ`` in rad, ``inf`` for none; a ``payload``
    makes ``joints`` carry it over its interval, :meth:`DrivenJoints.carrying`)."""
    if not isinstance(dmp, DMP):
        raise InputError(f"dmp must be a DMP, got {type(dmp).__name__}")
    if not dmp.is_fitted:
        raise InputError("the DMP has not learned a demonstration: fit it first")
    if joints.n_dof != dmp.n_dof:
        raise ShapeError(
            f"the DMP has {dmp.n_dof} DOF but joints names {joints.n_dof} "
            f"({', '.join(joints.joints)}); give one joint per DOF"
        )
    # a fitted DMP (checked above) has its demonstration's tau and goal
    tau = cast(float, dmp.tau) if tau is None else positive(tau, "tau")
    if dt is None:
        dt = default_step(dmp, tau, samples_per_basis)
    amap = dmp.affine_rollout(x0, goal, tau, dt)
    if amap.t.size < 3:
        raise InputError(f"dt = {dt} leaves {amap.t.size} samples; the grid needs at least 3")
    goal = cast(FloatArray, dmp.goal) if goal is None else as_vector(goal, "goal", dmp.n_dof)
    if payload is not None:
        joints = joints.carrying(payload, amap.t, max(tau, float(amap.t[-1])))
    step = float(amap.t[1] - amap.t[0])
    effort = _effort_limits(joints, torque_limits)
    subgoals = _check_subgoals(subgoals, dmp.n_dof, tau)
    n = amap.t.size
    quadrature = np.full(n, step)
    quadrature[[0, -1]] = step / 2
    constraints = (
        *(_subgoal_group(sg, amap.t) for sg in subgoals),
        *_goal_groups(goal),
        *_limit_groups(joints, effort[joints.torque_index], n),
        *_deviation_group(amap, dmp.weights.T, max_deviation),
    )
    held_load, held_problems = _held_loads(joints, effort)
    weights = dmp.weights.T.copy()
    problem = EnergyProblem(
        dmp=dmp,
        joints=joints,
        amap=amap,
        goal=goal,
        tau=tau,
        dt=step,
        objective=objective,
        smoothing=0.0,
        trust_weight=trust_weight,
        weights=weights,
        quadrature=quadrature,
        constraints=constraints,
        held_load=held_load,
        problems=(),
        energy_scale=1.0,
    )
    ops = numpy_ops(joints)
    before = problem.signals(weights, ops)
    eps = 0.0
    if objective == "power":
        mean_power = float(np.mean(np.abs(problem.residuals(before))))
        eps = smoothing * mean_power if mean_power > 0 else smoothing
    problem = replace(problem, smoothing=eps)
    e0 = float(problem.energy(before, ops))
    problems = (*_obvious_problems(problem, subgoals, effort), *held_problems)
    return replace(problem, energy_scale=e0 if e0 > 0 else 1.0, problems=problems)


def default_step(dmp: DMP, tau: float, samples_per_basis: int) -> float:
    """The default grid step: ``τ / (samples_per_basis · n_basis)`` — the forcing term
    varies no faster than its Gaussians, so a few samples per Gaussian resolve the
    movement — or the DMP's own rollout step (its demonstration's, scaled to ``τ``) when
    that is coarser."""
    assert dmp.dt is not None and dmp.tau is not None
    return max(dmp.dt * tau / dmp.tau, tau / (samples_per_basis * dmp.n_basis))


# ---------------------------------------------------------------------- validation
def _effort_limits(
    joints: DrivenJoints, torque_limits: Mapping[str, float] | ArrayLike | None
) -> FloatArray:
    """Effort limits of every velocity DOF of the model, shape ``(nv,)`` (``inf``: none)."""
    model = joints.model
    effort = model.effort_limit
    effort[~(np.isfinite(effort) & (effort > 0))] = np.inf
    if torque_limits is None:
        return effort
    if isinstance(torque_limits, Mapping):
        for name, limit in torque_limits.items():
            index = model.v_indices(name)
            try:
                value = float(limit)
            except (TypeError, ValueError):
                value = math.nan
            if not value > 0:  # NaN too
                raise InputError(
                    f"torque limit of {name} must be a number > 0 N·m (inf: none), got {limit!r}"
                )
            effort[index] = value
        return effort
    given = as_vector(torque_limits, "torque_limits", model.nv, finite=False)
    if not (given > 0).all():
        raise InputError(f"torque_limits must be > 0 (inf: no limit), got {given.tolist()}")
    return given.copy()


def _check_subgoals(subgoals: Sequence[Subgoal], n_dof: int, tau: float) -> list[Subgoal]:
    """The subgoals, checked against the DMP and the movement, every one named."""
    if isinstance(subgoals, Subgoal):
        subgoals = [subgoals]
    checked: list[Subgoal] = []
    reserved = {*GOAL_GROUPS, *LIMIT_GROUPS, DEVIATION_GROUP}
    for i, sg in enumerate(subgoals):
        if not isinstance(sg, Subgoal):
            raise InputError(f"subgoals[{i}] must be a Subgoal, got {type(sg).__name__}")
        name = sg.name or f"subgoal {i + 1}"
        if sg.n_dof != n_dof:
            raise ShapeError(f"subgoal {name!r}: q must have shape ({n_dof},), got ({sg.n_dof},)")
        if sg.time > tau + _TIME_SLACK:
            raise InputError(
                f"subgoal {name!r} at t = {sg.time:g} s lies outside the movement [0, {tau:g}] s"
            )
        if name in reserved or name in (c.name for c in checked):
            raise InputError(f"subgoal name {name!r} is used twice or by a constraint group")
        checked.append(Subgoal(sg.time, sg.q, sg.tol, name=name))
    return checked


# ---------------------------------------------------------------------- constraint groups
def _subgoal_group(subgoal: Subgoal, t: FloatArray) -> Bounded:
    """``|x(t_s) − q| ≤ tol`` with ``x`` linear between the two samples around ``t_s``."""
    dt = t[1] - t[0]
    k = min(math.floor(subgoal.time / dt + 1e-9), t.size - 2)
    theta = min(max(subgoal.time / dt - k, 0.0), 1.0)

    def value(s: Signals) -> Any:
        return s.x[k, :] * (1.0 - theta) + s.x[k + 1, :] * theta if theta else s.x[k, :]

    return Bounded(subgoal.name, value, subgoal.q - subgoal.tol, subgoal.q + subgoal.tol, "rad")


def _goal_groups(goal: FloatArray) -> tuple[Bounded, ...]:
    zero = np.zeros_like(goal)
    return (
        Bounded(GOAL_GROUPS[0], lambda s: s.x[-1, :], goal, goal, "rad"),
        Bounded(GOAL_GROUPS[1], lambda s: s.xd[-1, :], zero, zero, "rad/s"),
        Bounded(GOAL_GROUPS[2], lambda s: s.xdd[-1, :], zero, zero, "rad/s²"),
    )


def _limit_groups(joints: DrivenJoints, effort: FloatArray, n: int) -> tuple[Bounded, ...]:
    """Joint, velocity and torque limits at the samples where they depend on ``W`` (of
    ``n``); only the coordinates with a finite limit are constrained."""
    lower, upper, speed = joints.lower, joints.upper, joints.velocity_limit
    specs = (
        (LIMIT_GROUPS[0], "x", np.isfinite(lower) | np.isfinite(upper), lower, upper, "rad", 1),
        (LIMIT_GROUPS[1], "xd", np.isfinite(speed), -speed, speed, "rad/s", 1),
        (LIMIT_GROUPS[2], "tau", np.isfinite(effort), -effort, effort, "N·m", 0),
    )
    return tuple(
        _every_sample(name, signal, np.flatnonzero(mask), lo, hi, unit, n, first)
        for name, signal, mask, lo, hi, unit, first in specs
        if mask.any()
    )


def _every_sample(
    name: str,
    signal: str,
    cols: np.ndarray,
    lower: FloatArray,
    upper: FloatArray,
    unit: str,
    n: int,
    first: int,
) -> Bounded:
    """``lower[c] ≤ signal[k, c] ≤ upper[c]`` for the columns ``c`` in ``cols`` and the
    samples ``k ≥ first`` of ``n``; flattened column-major, so each column's bound repeats
    over its samples."""
    columns, rows = cols.tolist(), n - first

    def value(s: Signals) -> Any:
        return getattr(s, signal)[first:, columns]

    lo, hi = np.repeat(lower[cols], rows), np.repeat(upper[cols], rows)
    return Bounded(name, value, lo, hi, unit, linear=signal != "tau", columns=tuple(columns))


def _deviation_group(amap: AffineRollout, W0: FloatArray, delta: float) -> tuple[Bounded, ...]:
    """The trust region ``X₀[k, j] − δ ≤ X[k, j] ≤ X₀[k, j] + δ`` for ``k ≥ 1`` and every
    DOF, ``X₀ = Sx W₀ + ox`` the learned movement on the grid (none for ``δ = inf``)."""
    if not math.isfinite(delta):
        return ()
    learned = np.ravel((amap.Sx @ W0 + amap.ox)[1:], order="F")

    def value(s: Signals) -> Any:
        return s.x[1:, :]

    return (Bounded(DEVIATION_GROUP, value, learned - delta, learned + delta, "rad"),)


# ---------------------------------------------------------------------- obvious infeasibility
def _held_loads(joints: DrivenJoints, effort: FloatArray) -> tuple[float, list[str]]:
    """Static torques of the held one-DOF joints that are not torque joints (constant
    during the movement: nothing they carry moves) against their limits; multi-DOF joints
    (a free-flyer base) have no actuator."""
    model = joints.model
    load = np.abs(model.gravity(joints.posture))
    if joints.loaded is not None:  # the held joints' load while the payload is held too
        load = np.maximum(load, np.abs(joints.loaded.gravity(joints.posture)))
    excess, problems = 0.0, []
    for name in model.joint_names:
        index = model.v_indices(name)
        if name in joints.torque_joints or index.size != 1:
            continue
        need, limit = float(load[index[0]]), float(effort[index[0]])
        excess = max(excess, need - limit)
        if need > limit:
            problems.append(
                f"torque limits: held joint {name!r} needs {need:.4g} N·m to hold "
                f"the posture, its limit is {limit:.4g} N·m"
            )
    return excess, problems


def _outside(
    label: str,
    values: FloatArray,
    lower: FloatArray,
    upper: FloatArray,
    names: Sequence[str],
    unit: str,
    tol: FloatArray | float = 0.0,
) -> list[str]:
    """Messages for the entries of ``values`` whose box ``values ± tol`` misses
    ``[lower, upper]``."""
    tol = np.broadcast_to(tol, values.shape)
    return [
        f"{label}: {n} = {v:.4g} {unit} (± {t:.3g}) outside its limits [{lo:.4g}, {hi:.4g}]"
        for n, v, t, lo, hi in zip(names, values, tol, lower, upper, strict=True)
        if v - t > hi or v + t < lo
    ]


def _obvious_problems(
    problem: EnergyProblem, subgoals: Sequence[Subgoal], effort: FloatArray
) -> list[str]:
    """What makes the request infeasible whatever the weights, each by name."""
    joints, names = problem.joints, problem.joints.joints
    lower, upper, speed = joints.lower, joints.upper, joints.velocity_limit
    found = _outside("start x0", problem.x0, lower, upper, names, "rad")
    found += _outside("start velocity", problem.v0, -speed, speed, names, "rad/s")
    found += _outside("goal position", problem.goal, lower, upper, names, "rad")
    end = problem.amap.t[-1]
    for sg in subgoals:
        found += _outside(f"subgoal {sg.name!r}", sg.q, lower, upper, names, "rad", sg.tol)
        if sg.time == 0.0 and sg.violation(problem.x0) > 0:
            found.append(
                f"subgoal {sg.name!r} at t = 0 misses the fixed start x0 by "
                f"{sg.violation(problem.x0):.3g} rad"
            )
        if abs(sg.time - end) <= _TIME_SLACK and sg.violation(problem.goal) > 0:
            found.append(
                f"subgoal {sg.name!r} at the end misses the goal by "
                f"{sg.violation(problem.goal):.3g} rad"
            )
    # at rest at the goal (ẋ = ẍ = 0) the torque joints carry their static load
    at_goal = joints.configurations(problem.goal[None, :])[0]
    load = np.abs(joints.model_at(-1).gravity(at_goal))[joints.torque_index]
    limit = effort[joints.torque_index]
    found += [
        f"torque limits: at rest at the goal, {n} needs {need:.4g} N·m, its limit is {lim:.4g} N·m"
        for n, need, lim in zip(joints.torque_joints, load, limit, strict=True)
        if need > lim
    ]
    return found

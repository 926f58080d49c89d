"""The CasADi NLP of an :class:`~cbopt.dmp.energy_problem.EnergyProblem` and its solve.

The decision variables are the weights ``w = vec(W)`` (``n_dof · n_basis``); the formulas
are those of :mod:`cbopt.dmp.energy_problem`, evaluated on CasADi expressions, the linear
groups as one constant sparse matrix, the torques from
:class:`~cbopt.dynamics.InverseDynamicsCallback` or the symbolic RNEA: the general NLP, for
IPOPT, the symbolic dynamics and the power objective (the torque objective with Pinocchio's
dynamics and ``sqpmethod`` has its own, structured NLP: :mod:`cbopt.dmp.energy_gn`). The
Hessian of the Lagrangian is CasADi's — exact for the symbolic RNEA, without the torques'
second derivatives through the callback (Gauss–Newton for the torque objective) — which is
indefinite for the power objective: IPOPT handles that, ``sqpmethod`` convexifies it by
eigenvalue clipping. :func:`solve` runs from the learned weights;
:func:`restore_torque_limits` is the feasibility restoration used when a solve ends
outside the torque limits.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence
from typing import TYPE_CHECKING, Any, NamedTuple

import casadi as ca
import numpy as np
from tqdm.auto import tqdm

from cbopt import interrupts
from cbopt.checks import FloatArray
from cbopt.dmp.energy_problem import EnergyProblem, Ops, numpy_ops
from cbopt.dynamics import InverseDynamicsCallback, symbolic_inverse_dynamics

if TYPE_CHECKING:
    from cbopt.dmp.optimize import EnergySettings


#: Smallest eigenvalue ``sqpmethod`` keeps when it convexifies an exact Hessian (the
#: symbolic dynamics); with CasADi's default 1e-7 the QP solver fails on the two-link arm.
CONVEXIFY_MARGIN = 1e-4


#: DAQP's primal tolerance is this fraction of ``feasibility_tolerance``: it applies to
#: its scaled rows, and its default 1e-6 left 4e-5 rad/s velocity-limit violations on the
#: uBot arm.
DAQP_TIGHTER = 1e-3


#: Backtracking steps per line search, ``sqpmethod``'s and the Gauss–Newton SQP's
#: (:mod:`cbopt.dmp.energy_gn`; ``sqpmethod``'s default 3 was too few for the Gauss–Newton
#: steps on a 7-DOF Panda, which then alternated between two points forever).
LINE_SEARCH_STEPS = 20


class NlpOutcome(NamedTuple):
    """What the solver returned: the weights ``W`` (``(n_basis, n_dof)``), whether it
    reported success, its own status text and the iterations it took."""

    weights: FloatArray
    success: bool
    status: str
    iterations: int


def casadi_ops(torques: Any) -> Ops:
    """:class:`Ops` on CasADi expressions; ``torques`` maps ``(X, Ẋ, Ẍ)`` (columns are
    samples) to ``T``, so the rows-are-samples signals are transposed around it."""
    return Ops(
        const=ca.DM,
        flat=ca.vec,
        total=lambda e: ca.sum1(ca.sum2(e)),
        sqrt=ca.sqrt,
        torques=lambda x, xd, xdd: torques(x.T, xd.T, xdd.T).T,
    )


class _Progress(ca.Callback):
    """An ``iteration_callback`` that advances a tqdm bar and shows the cost."""

    def __init__(self, nlp: dict[str, ca.MX], bar: tqdm) -> None:
        ca.Callback.__init__(self)
        self._names = ca.nlpsol_out()
        x, g = nlp["x"].sparsity(), nlp["g"].sparsity()
        self._sparsity = {
            "x": x,
            "f": ca.Sparsity.dense(1, 1),
            "g": g,
            "lam_x": x,
            "lam_g": g,
            "lam_p": ca.Sparsity(0, 1),
        }
        self._bar = bar
        self.construct("progress", {})

    def get_n_in(self) -> int:
        return len(self._names)

    def get_n_out(self) -> int:
        return 1

    def get_name_in(self, i: int) -> str:
        return self._names[i]

    def get_sparsity_in(self, i: int) -> ca.Sparsity:
        return self._sparsity[self._names[i]]

    def eval(self, arg: Sequence[ca.DM]) -> list[ca.DM]:
        self._bar.update(1)
        self._bar.set_postfix(cost=f"{float(arg[self._names.index('f')]):.6g}", refresh=False)
        return [ca.DM(1 if interrupts.pending() else 0)]  # 1 stops the solver: Ctrl-C


def _solver_options(settings: EnergySettings) -> tuple[str, dict]:
    """The ``nlpsol`` plug-in and its options."""
    if settings.nlp_solver == "ipopt":
        return "ipopt", {
            "print_time": False,
            "ipopt": {
                "print_level": 5 if settings.verbose else 0,
                "max_iter": settings.max_iterations,
                "tol": settings.tolerance,
                "constr_viol_tol": settings.feasibility_tolerance,
                "sb": "yes",
            },
        }
    qp_options: dict[str, Any] = {"error_on_fail": False}
    if settings.qp_solver == "daqp":
        qp_options["daqp"] = {"primal_tol": settings.feasibility_tolerance * DAQP_TIGHTER}
    if settings.qp_solver == "qpoases":
        qp_options["printLevel"] = "tabular" if settings.verbose else "none"
    return "sqpmethod", {
        "qpsol": settings.qp_solver,
        "qpsol_options": qp_options,
        "max_iter": settings.max_iterations,
        "max_iter_ls": LINE_SEARCH_STEPS,
        "tol_du": settings.tolerance,
        "tol_pr": settings.feasibility_tolerance,
        "print_header": settings.verbose,
        "print_iteration": settings.verbose,
        "print_status": settings.verbose,
        "print_time": False,
        "error_on_fail": False,
    }


def _dynamics(problem: EnergyProblem, settings: EnergySettings) -> Any:
    """The torques as a CasADi function of the trajectory, per ``settings.dynamics``."""
    n_samples = problem.amap.t.size
    if settings.dynamics == "symbolic":
        return symbolic_inverse_dynamics(problem.joints, n_samples)
    return InverseDynamicsCallback(problem.joints, n_samples)


def merged_linear_rows(problem: EnergyProblem) -> tuple[Any, ...]:
    """The linear groups as ``(A, b, lower, upper)``, ``lower ≤ A w + b ≤ upper``, rows that
    are the same function of ``w`` merged into one with the intersection of their bounds
    (the trust region and the joint limits bound the same ``X[k, j]``: one QP row, not
    two). When merged bounds cross (the request is infeasible) the rows stay apart, so the
    solve ends outside them and the elastic LP names the groups that conflict;
    ``source[i]`` is the merged row of original row ``i``."""
    rows = problem.linear_rows
    stacked = np.concatenate([rows.A, rows.b[:, None]], axis=1)
    source = _row_classes(stacked)
    unique = stacked[np.unique(source, return_index=True)[1]]
    lower, upper = np.full(len(unique), -np.inf), np.full(len(unique), np.inf)
    np.maximum.at(lower, source, rows.lower)
    np.minimum.at(upper, source, rows.upper)
    if (lower > upper).any():
        return rows.A, rows.b, rows.lower, rows.upper, np.arange(rows.b.size)
    return unique[:, :-1], unique[:, -1], lower, upper, source


def _row_classes(rows: FloatArray) -> np.ndarray:
    """Each row's class, equal rows one class, classes numbered in the order of
    their first row: grouped by a projection of the rows (one sort), checked exactly,
    by hashing each row's bytes only if two different rows share a projection."""
    key = rows @ np.sqrt(np.arange(2.0, rows.shape[1] + 2.0))  # irrational weights
    _, first, inverse = np.unique(key, return_index=True, return_inverse=True)
    order = np.argsort(first)
    rank = np.empty_like(order)
    rank[order] = np.arange(order.size)
    source = rank[inverse.ravel()]
    if np.array_equal(rows, rows[first[inverse.ravel()]]):
        return source
    seen: dict[bytes, int] = {}
    return np.fromiter((seen.setdefault(r.tobytes(), len(seen)) for r in rows),
                       dtype=np.intp, count=len(rows))  # fmt: skip


def _linear_part(problem: EnergyProblem, w: ca.MX) -> tuple[ca.MX, FloatArray, FloatArray]:
    """:func:`merged_linear_rows` as the CasADi expression ``A w + b`` and its bounds."""
    A, b, lower, upper, _ = merged_linear_rows(problem)
    return ca.sparsify(ca.DM(A)) @ w + ca.DM(b), lower, upper


def _run(
    nlp: dict[str, ca.MX],
    plugin: str,
    options: dict,
    start: FloatArray,
    bounds: dict[str, FloatArray],
    settings: EnergySettings,
    label: str,
) -> tuple[FloatArray, dict[str, Any]]:
    """Solve ``nlp`` from ``start`` with a progress bar; the solution and the stats."""
    bar = tqdm(desc=label, unit="it", delay=0.5, disable=not settings.progress, leave=False)
    options = dict(options, iteration_callback=_Progress(nlp, bar))
    try:
        solver = ca.nlpsol("energy", plugin, nlp, options)
        solution = solver(x0=start, **bounds)
    finally:
        bar.close()
    try:
        stats = solver.stats()
    except RuntimeError:  # sqpmethod leaves no status when its QP solver fails
        stats = {"success": False, "return_status": "QP_Solver_Failed"}
    return np.asarray(solution["x"], dtype=np.float64).ravel(), stats


def _outcome(z: FloatArray, stats: dict[str, Any], problem: EnergyProblem) -> NlpOutcome:
    n_basis, n_dof = problem.weights.shape
    return NlpOutcome(
        weights=z[: n_basis * n_dof].reshape(n_dof, n_basis).T,
        success=bool(stats["success"]),
        status=str(stats["return_status"]),
        iterations=int(stats.get("iter_count", 0)),
    )


def solve(
    problem: EnergyProblem, settings: EnergySettings, start: FloatArray | None = None
) -> NlpOutcome:
    """Build the NLP of ``problem`` and solve it from ``start`` (default: the learned
    weights; shape ``(n_basis, n_dof)``).

    The linear groups enter as ``A w + b`` with the exact ``A`` of
    :meth:`~cbopt.dmp.energy_problem.EnergyProblem.linear_constraints`, the torque limits
    through the dynamics. CasADi differentiates the Lagrangian (exactly for the symbolic
    dynamics; for the callback, without the torques' second derivatives), and
    ``sqpmethod`` convexifies it.
    """
    torques = _dynamics(problem, settings)
    ops = casadi_ops(torques)
    n_basis, n_dof = problem.weights.shape
    w = ca.MX.sym("w", n_basis * n_dof)
    W = ca.reshape(w, n_basis, n_dof)
    signals = problem.signals(W, ops)
    linear, lower, upper = _linear_part(problem, w)
    nonlinear = problem.nonlinear_constraints
    g = ca.vertcat(linear, *(ops.flat(c.value(signals)) for c in nonlinear))
    lbg = np.concatenate([lower, *(c.lower for c in nonlinear)])
    ubg = np.concatenate([upper, *(c.upper for c in nonlinear)])
    nlp = {"x": w, "f": problem.cost(W, signals, ops), "g": g}
    plugin, options = _solver_options(settings)
    if plugin == "sqpmethod":
        options["convexify_strategy"] = "eigen-clip"
        options["convexify_margin"] = CONVEXIFY_MARGIN
    start = problem.weights if start is None else start
    z, stats = _run(
        nlp, plugin, options, start.T.ravel(), {"lbg": lbg, "ubg": ubg}, settings, "energy"
    )
    return _outcome(z, stats, problem)


#: Smallest weight of the restoration's regularisation (its ``λ``): it keeps its QPs
#: strictly convex when the energy's trust weight is 0.
RESTORATION_REGULARISATION = 1e-6


class Restoration(NamedTuple):
    """The restoration's solve (its weights exceed the torque limits least) and, per torque
    joint with a limit, the ``excess`` left (N·m)."""

    outcome: NlpOutcome
    excess: dict[str, float]


def restore_torque_limits(problem: EnergyProblem, settings: EnergySettings) -> Restoration:
    """Feasibility restoration for the torque limits: with one slack ``s_i ≥ 0`` per torque
    joint, solve (``sqpmethod``, DAQP, the learned weights as start)::

        min  Σ_i s_i / τ_max,i + λ ‖w − w₀‖² / (n_dof n_basis) + μ ‖s‖²
        s.t. the linear groups,   |T[k, i]| ≤ τ_max,i + s_i  at every sample

    (``λ`` the trust weight, at least :data:`RESTORATION_REGULARISATION`, and ``μ = λ/100``
    keep the QPs strictly convex). Its QPs are feasible whenever the
    linear groups are, so it tells whether any weights meet the torque limits (all
    ``s_i`` within tolerance) — and gives a start for the energy NLP from which they do.
    """
    (group,) = problem.nonlinear_constraints
    torques = _dynamics(problem, settings)
    ops = casadi_ops(torques)
    n_basis, n_dof = problem.weights.shape
    n_w, limit = n_basis * n_dof, group.upper.reshape(-1, problem.amap.t.size)[:, 0]
    z = ca.MX.sym("z", n_w + limit.size)
    w, slack = z[:n_w], z[n_w:]
    W = ca.reshape(w, n_basis, n_dof)
    value = group.value(problem.signals(W, ops))  # (n, m): the limited torques
    spread = ca.repmat(slack.T, value.shape[0], 1)
    linear, lower, upper = _linear_part(problem, w)
    g = ca.vertcat(linear, ops.flat(value + spread), ops.flat(value - spread))
    inf = np.full(group.lower.size, np.inf)
    lbg = np.concatenate([lower, group.lower, -inf])
    ubg = np.concatenate([upper, inf, group.upper])
    lam = max(problem.trust_weight, RESTORATION_REGULARISATION)
    mu = lam / 100
    step = W - ca.DM(problem.weights)
    f = ca.dot(ca.DM(1.0 / limit), slack) + mu * ca.sumsqr(slack) + lam / n_w * ca.sumsqr(step)
    sigma, lam_g, p = ca.MX.sym("lam_f"), ca.MX.sym("lam_g", g.shape[0]), ca.MX.sym("p", 0)
    diagonal = np.r_[np.full(n_w, 2 * lam / n_w), np.full(limit.size, 2 * mu)]
    hess = ca.Function(
        "hess_lag",
        [z, p, sigma, lam_g],
        [sigma * ca.DM(np.diag(diagonal))],
        ["x", "p", "lam:f", "lam:g"],
        ["hess:gamma:x:x"],
    )
    _, options = _solver_options(dataclasses.replace(settings, solver="sqp"))
    options["hess_lag"] = hess
    signals0 = problem.signals(problem.weights, numpy_ops(problem.joints))
    start_slack = np.maximum(np.abs(group.value(signals0)) - limit, 0.0).max(axis=0)
    bounds = {"lbg": lbg, "ubg": ubg, "lbx": np.r_[np.full(n_w, -np.inf), np.zeros(limit.size)]}
    zs, stats = _run(
        {"x": z, "f": f, "g": g},
        "sqpmethod",
        options,
        np.r_[problem.weights.T.ravel(), start_slack],
        bounds,
        settings,
        "torque limits",
    )
    names = [problem.joints.torque_joints[i] for i in group.columns]
    excess = dict(zip(names, zs[n_w:].tolist(), strict=True))
    return Restoration(_outcome(zs, stats, problem), excess)

r"""The torque energy with Pinocchio's dynamics: a Gauss–Newton SQP over screened rows.

The NLP of :mod:`cbopt.dmp.energy_problem` for ``objective="torque"``, in the weights
``w = vec(W)`` (``n_w = n_dof n_basis``)::

    minimise  J(w) = Σ_k c_k ‖T_k(w)‖² / E(w₀) + λ ‖w − w₀‖² / n_w
    s.t.      lower ≤ A w + b ≤ upper               (the linear groups, merged rows)
              −τ_max,i ≤ T_k,i(w) ≤ τ_max,i         (the torque limits)

solved by CasADi's ``sqpmethod`` with DAQP, using its structure:

- **Affine kinematics, sparse dynamics.** ``X = Sx W + ox`` … are constant matrix products
  and ``T = τ(X, Ẋ, Ẍ)`` one :class:`~cbopt.dynamics.InverseDynamicsCallback`, whose
  Jacobian is block diagonal (a sample's torques depend on that sample only): what crosses
  from Pinocchio to CasADi is ``3 n n_tau n_dof`` numbers, not the dense ``∂T/∂w``.
- **Gauss–Newton Hessian** ``H = 2 Jᵀ diag(c) J / E(w₀) + 2 λ/n_w I`` (:class:`_GaussNewton`,
  ``J = ∂vec(T)/∂w`` assembled in numpy from the RNEA derivatives the constraint Jacobian
  already computed): positive definite, so each iteration is one convex QP; the
  constraints' curvature is dropped (none for the linear rows; the same truncation for the
  torque rows).
- **Row screening** (an outer active-set loop, :func:`solve_gauss_newton`). DAQP's work per
  QP grows with its rows times ``n_w²``, yet most of the every-sample limit and trust-region
  rows stay far from their bounds. A round solves with the equalities and the rows within
  ``settings.screening`` of a bound (relative to the row's bound width) at the round's
  start, warm-started from the last solution; a solution that meets *every* row within
  ``feasibility_tolerance`` ends the loop, otherwise the rows it breaks (and those near
  their bounds) join the next round. Such a solution is a KKT point of the full problem —
  the rows left out are inactive there — so the optimum is the unscreened one's.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import TYPE_CHECKING, Any, NamedTuple

import casadi as ca
import numpy as np

from cbopt.checks import FloatArray
from cbopt.dmp.energy_nlp import (
    NlpOutcome,
    _outcome,
    _run,
    _solver_options,
    casadi_ops,
    merged_linear_rows,
)
from cbopt.dmp.energy_problem import LIMIT_GROUPS, EnergyProblem, numpy_ops
from cbopt.dynamics import InverseDynamicsCallback

if TYPE_CHECKING:
    from cbopt.dmp.optimize import EnergySettings

#: The groups whose rows are screened: the limits, at every sample and mostly far from
#: them (the subgoals, the goal and the trust region are in every round).
SCREENED = LIMIT_GROUPS

#: Screening rounds at most; the last one takes every row (each adds the rows the last broke).
MAX_ROUNDS = 8


class _Rows(NamedTuple):
    """Every row of the NLP but the objective: the linear ones ``lower ≤ A w + b ≤ upper``,
    then the torque limits, entries ``torque_rows`` of ``vec(T)`` within their bounds."""

    A: FloatArray
    b: FloatArray
    torque_rows: np.ndarray
    lower: FloatArray
    upper: FloatArray
    pinned: np.ndarray
    """Rows every round keeps: those of the subgoals, the goal and the trust region."""

    def values(self, w: FloatArray, problem: EnergyProblem) -> FloatArray:
        """Every row's value at the weights ``w = vec(W)``."""
        W = w.reshape(problem.weights.shape[::-1]).T
        tau = problem.signals(W, numpy_ops(problem.joints)).tau  # (n, n_tau): vec(T) row-major
        return np.concatenate([self.A @ w + self.b, tau.ravel()[self.torque_rows]])

    def near(self, values: FloatArray, fraction: float) -> np.ndarray:
        """The rows whose value lies within ``fraction`` of their bound width of a bound
        (or beyond it); equalities always."""
        width = self.upper - self.lower
        scale = np.where(np.isfinite(width), width, 1.0)
        gap = np.minimum(values - self.lower, self.upper - values)
        return self.pinned | (width == 0) | (gap <= fraction * scale)

    def broken(self, values: FloatArray, tolerance: float) -> np.ndarray:
        return (values < self.lower - tolerance) | (values > self.upper + tolerance)


def _rows(problem: EnergyProblem) -> _Rows:
    """:func:`merged_linear_rows` and the torque-limit group as entries of ``vec(T)``
    (``T`` of shape ``(n_tau, n)``, entry ``k n_tau + i``; the group flattens its columns
    one after the other)."""
    A, b, lower, upper, source = merged_linear_rows(problem)
    n, n_tau = problem.amap.t.size, problem.joints.n_tau
    pinned = np.zeros(b.size, dtype=bool)
    unscreened = ~np.isin(problem.linear_rows.names, SCREENED)
    np.logical_or.at(pinned, source.astype(np.intp), unscreened)
    index, lo, hi = [np.zeros(0, dtype=np.intp)], [lower], [upper]
    for group in problem.nonlinear_constraints:
        cols = np.asarray(group.columns, dtype=np.intp)
        index.append((np.arange(n)[None, :] * n_tau + cols[:, None]).ravel())
        lo.append(group.lower)
        hi.append(group.upper)
    torque = np.concatenate(index)
    pinned = np.concatenate([pinned, np.zeros(torque.size, dtype=bool)])
    return _Rows(A, b, torque, np.concatenate(lo), np.concatenate(hi), pinned)


class _GaussNewton(ca.Callback):
    """``(X, Ẋ, Ẍ) → 2 Jᵀ diag(c) J / E(w₀) + 2 λ/n_w I`` (module docstring), with
    ``J = ∂vec(T)/∂w`` assembled from the RNEA derivatives of ``torques`` (the Pinocchio
    sweep its Jacobian already made at these inputs) and the affine map::

        ∂T[i, k]/∂W[b, j] = ∂τ_i/∂x_j Sx[k, b] + ∂τ_i/∂ẋ_j Sv[k, b] + ∂τ_i/∂ẍ_j Sa[k, b]
    """

    def __init__(self, problem: EnergyProblem, torques: InverseDynamicsCallback) -> None:
        ca.Callback.__init__(self)
        self._torques = torques
        amap = problem.amap
        self._maps = (amap.Sx, amap.Sv, amap.Sa)
        self._root = np.sqrt(2.0 * problem.quadrature / problem.energy_scale)
        self._n = problem.n_weights
        self._trust = np.eye(self._n) * (2.0 * problem.trust_weight / self._n)
        self.construct("gauss_newton_hessian", {})

    def get_n_in(self) -> int:
        return 3

    def get_n_out(self) -> int:
        return 1

    def get_sparsity_in(self, i: int) -> ca.Sparsity:
        return self._torques.sparsity_in(i)

    def get_sparsity_out(self, i: int) -> ca.Sparsity:
        return ca.Sparsity.dense(self._n, self._n)

    def eval(self, arg: Sequence[ca.DM]) -> list[FloatArray]:
        blocks = self._torques.torque_derivatives(arg)
        jac = sum(np.einsum("kij,kb->kijb", d, S) for d, S in zip(blocks, self._maps, strict=True))
        jac = (jac * self._root[:, None, None, None]).reshape(-1, self._n)
        return [jac.T @ jac + self._trust]


def _round(
    problem: EnergyProblem,
    settings: EnergySettings,
    rows: _Rows,
    keep: np.ndarray,
    start: FloatArray,
    torques: InverseDynamicsCallback,
) -> tuple[FloatArray, dict[str, Any]]:
    """One ``sqpmethod`` solve with the rows ``keep`` from ``start`` (``vec(W)``)."""
    n_linear = rows.A.shape[0]
    linear, torque = keep[:n_linear], keep[n_linear:]
    ops = casadi_ops(torques)
    w = ca.MX.sym("w", problem.n_weights)
    W = ca.reshape(w, *problem.weights.shape)
    signals = problem.signals(W, ops)
    T = ca.vec(signals.tau.T)  # vec(T), T = τ of shape (n_tau, n)
    f = problem.cost(W, signals, ops)
    picked = rows.torque_rows[torque].tolist()
    g = ca.vertcat(ca.sparsify(ca.DM(rows.A[linear])) @ w + ca.DM(rows.b[linear]), T[picked])
    _, options = _solver_options(settings)
    hessian = _GaussNewton(problem, torques)
    sigma, lam_g, p = ca.MX.sym("lam_f"), ca.MX.sym("lam_g", g.shape[0]), ca.MX.sym("p", 0)
    options["hess_lag"] = ca.Function(
        "hess_lag", [w, p, sigma, lam_g], [sigma * hessian(*(e.T for e in signals[:3]))],
        ["x", "p", "lam:f", "lam:g"],
        ["hess:gamma:x:x"],
    )  # fmt: skip
    bounds = {"lbg": rows.lower[keep], "ubg": rows.upper[keep]}
    z, stats = _run({"x": w, "f": f, "g": g}, "sqpmethod", options, start, bounds, settings,
                    "energy")  # fmt: skip
    del hessian  # CasADi does not own Python callbacks: alive until the solve is done
    return z, stats


def solve_gauss_newton(
    problem: EnergyProblem, settings: EnergySettings, start: FloatArray | None = None
) -> NlpOutcome:
    """Solve the torque-energy NLP of ``problem`` from ``start`` (default: the learned
    weights; shape ``(n_basis, n_dof)``) by screened Gauss–Newton SQP (module docstring).
    The iterations are summed over the rounds; the status is the last round's."""
    torques = InverseDynamicsCallback(problem.joints, problem.amap.t.size)
    rows = _rows(problem)
    w = (problem.weights if start is None else start).T.ravel()
    keep = rows.near(rows.values(w, problem), settings.screening)
    iterations, stats = 0, dict[str, Any]()
    for round_ in range(MAX_ROUNDS):
        w, stats = _round(problem, settings, rows, keep, w, torques)
        iterations += int(stats.get("iter_count", 0))
        if not np.isfinite(w).all():
            break
        values = rows.values(w, problem)
        broken = rows.broken(values, settings.feasibility_tolerance) & ~keep
        if not broken.any():
            break
        keep = keep | broken | rows.near(values, settings.screening)
        if round_ == MAX_ROUNDS - 2:  # the last round takes every row
            keep[:] = True
    return _outcome(w, {**stats, "iter_count": iterations}, problem)

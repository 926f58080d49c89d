"""Shared helpers of the Control Basis tests: an independent lexicographic reference."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.optimize import minimize


def _row_basis(stacked: np.ndarray) -> np.ndarray:
    _, sigma, Vt = np.linalg.svd(stacked)
    return Vt[: int(np.count_nonzero(sigma > 1e-9 * max(1.0, sigma[0])))]


def slsqp_lexicographic(levels, lower, upper, *, hard_inequality=None, minimum_norm=True):
    """Independent reference: each level solved by SciPy's SLSQP in the *full* space, the
    levels above held as equality constraints ``Q x = Q x_prev`` (``Q`` an orthonormal row
    basis of the stacked higher-level matrices), bounds as SLSQP bounds, and optionally
    ``C x ≤ d`` (``hard_inequality=(C, d)``) as a constraint of every level. A different
    algorithm (SQP) on a different formulation from the null-space cascade under test."""
    n = len(lower)
    x = np.clip(np.zeros(n), lower, upper)
    stacked = np.zeros((0, n))
    extra = [(np.eye(n), np.zeros(n))] if minimum_norm else []
    bounds = [(lo if np.isfinite(lo) else None, hi if np.isfinite(hi) else None)
              for lo, hi in zip(lower, upper, strict=True)]  # fmt: skip
    fixed = []
    if hard_inequality is not None:
        C, d = hard_inequality
        fixed.append({"type": "ineq", "fun": lambda y: d - C @ y, "jac": lambda y: -C})
    for A, b in [*levels, *extra]:
        constraints = list(fixed)
        if stacked.shape[0]:
            Q = _row_basis(stacked)
            constraints.append({"type": "eq", "fun": lambda y, Q=Q, t=Q @ x: Q @ y - t,
                                "jac": lambda y, Q=Q: Q})  # fmt: skip
        x = minimize(
            lambda y, A=A, b=b: 0.5 * np.sum((A @ y - b) ** 2),
            x,
            jac=lambda y, A=A, b=b: A.T @ (A @ y - b),
            bounds=bounds,
            constraints=constraints,
            method="SLSQP",
            options={"ftol": 1e-15, "maxiter": 1000},
        ).x
        stacked = np.vstack([stacked, A])
    return x


@pytest.fixture(scope="session")
def lexicographic_reference():
    return slsqp_lexicographic


def random_stack(rng: np.random.Generator, n_levels: int = 3):
    """A random rank-deficient stack on 3–9 variables with a box that binds."""
    n = int(rng.integers(3, 10))
    levels = []
    for _ in range(n_levels):
        m = int(rng.integers(1, n))
        rank = int(rng.integers(1, m + 1))
        A = rng.normal(size=(m, rank)) @ rng.normal(size=(rank, n))
        levels.append((A, 2.0 * rng.normal(size=m)))
    return levels, -rng.uniform(0.1, 1.0, n), rng.uniform(0.1, 1.0, n)


@pytest.fixture(scope="session")
def stacks():
    rng = np.random.default_rng(20240601)
    return [random_stack(rng) for _ in range(200)]


def kkt_residuals(levels, lower, upper, x, *, active=1e-9, minimum_norm=True):
    """Certificate of lexicographic optimality, level by level: the relative residual of
    ``∇f_k(x) + Eᵀμ − λ_lo + λ_hi = 0`` with ``μ`` free (``E`` a row basis of the levels
    above), ``λ ≥ 0`` on the bounds active at ``x``, solved by bounded least squares
    (BVLS). Zero at every level (and for the final ``min ‖x‖²``) proves ``x`` is the
    unique lexicographic solution, whatever solver produced it."""
    from scipy.optimize import lsq_linear

    n = x.size
    stack = [*levels, *([(np.eye(n), np.zeros(n))] if minimum_norm else [])]
    out = []
    for k, (A, b) in enumerate(stack):
        g = A.T @ (A @ x - b)
        E = _row_basis(np.vstack([a for a, _ in stack[:k]])) if k else np.zeros((0, n))
        at_lo, at_hi = np.flatnonzero(x <= lower + active), np.flatnonzero(x >= upper - active)
        M = np.hstack([E.T, -np.eye(n)[:, at_lo], np.eye(n)[:, at_hi]])
        if M.shape[1] == 0:
            out.append(float(np.linalg.norm(g)) / max(1.0, float(np.linalg.norm(g))))
            continue
        lb = np.concatenate([np.full(E.shape[0], -np.inf), np.zeros(at_lo.size + at_hi.size)])
        fit = lsq_linear(M, -g, bounds=(lb, np.inf), method="bvls", tol=1e-14)
        out.append(float(np.linalg.norm(M @ fit.x + g)) / max(1.0, float(np.linalg.norm(g))))
    return out


@pytest.fixture(scope="session")
def lexicographic_certificate():
    return kkt_residuals

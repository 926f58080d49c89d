"""OSQP back-end: an ADMM operator-splitting solver (Stellato et al. 2020).

ADMM converges linearly to a tolerance, not to an exact vertex, so a level's own optimum
and the bounds it leaves active are only as accurate as ``eps_abs``/``eps_rel`` (and
``polishing``). The cascade keeps equality levels strict whatever the back-end (lower
levels move in an exact null-space basis), so OSQP's inaccuracy shows up as bound
violations and slightly sub-optimal levels, not as leaks through equalities.
``OSQP_SOLVED_INACCURATE`` is accepted (a near-optimal point beats leaving the level
unsolved). One solver object is kept per level with a dense sparsity pattern, updated
and warm-started.
"""

from __future__ import annotations

from collections.abc import Hashable
from dataclasses import dataclass

import numpy as np
import osqp
import scipy.sparse as sp

from cbopt.cb.hqp.backends import register
from cbopt.cb.hqp.backends.base import Backend, LevelQP, LevelResult

_ACCEPTED = (osqp.SolverStatus.OSQP_SOLVED, osqp.SolverStatus.OSQP_SOLVED_INACCURATE)


@dataclass(frozen=True)
class OsqpSettings:
    """OSQP settings (names as in OSQP ≥ 1.0)."""

    eps_abs: float = 1e-9
    """Absolute tolerance (OSQP's own default is 1e-3)."""
    eps_rel: float = 1e-9
    """Relative tolerance."""
    max_iter: int = 20_000
    """Maximum number of ADMM iterations."""
    polishing: bool = False
    """Solve the active set's KKT system after ADMM. Off by default: OSQP 1.1 prints a
    line on every polished solve whatever ``verbose`` says."""


def _dense_csc(M: np.ndarray, upper_triangle: bool = False) -> sp.csc_matrix:
    """``M`` as CSC with every entry stored (zeros too), so updates keep the pattern."""
    rows, cols = M.shape
    if upper_triangle:
        indices = np.concatenate([np.arange(j + 1) for j in range(cols)])
        data = np.concatenate([M[: j + 1, j] for j in range(cols)])
        indptr = np.concatenate([[0], np.cumsum(np.arange(1, cols + 1))])
    else:
        indices = np.tile(np.arange(rows), cols)
        data = M.ravel(order="F")
        indptr = np.arange(0, rows * cols + 1, rows)
    return sp.csc_matrix((data, indices, indptr), shape=(rows, cols))


@register
class OsqpBackend(Backend):
    """Level QPs through OSQP, one reusable solver object per level."""

    name = "osqp"

    def __init__(self, settings: OsqpSettings | None = None) -> None:
        self.settings = settings or OsqpSettings()
        self._workspaces: dict[Hashable, osqp.OSQP] = {}

    def reset(self) -> None:
        self._workspaces.clear()

    def solve(self, qp: LevelQP) -> LevelResult:
        G = np.eye(qp.n) if qp.G is None else qp.G
        P, A = _dense_csc(qp.H, upper_triangle=True), _dense_csc(G)
        key = (qp.key, qp.n, G.shape[0])
        solver = self._workspaces.get(key)
        if solver is None:
            solver = osqp.OSQP()
            s = self.settings
            solver.setup(
                P, qp.g, A, qp.lower, qp.upper, verbose=False, eps_abs=s.eps_abs,
                eps_rel=s.eps_rel, max_iter=s.max_iter, polishing=s.polishing,
                warm_starting=True,
            )  # fmt: skip
            self._workspaces[key] = solver
        else:
            solver.update(Px=P.data, Ax=A.data, q=qp.g, l=qp.lower, u=qp.upper)
        result = solver.solve(raise_error=False)
        iterations = int(result.info.iter)
        if result.info.status_val not in _ACCEPTED or result.x is None:
            del self._workspaces[key]
            return LevelResult(None, False, str(result.info.status), iterations)
        return LevelResult(np.array(result.x), True, "solved", iterations)

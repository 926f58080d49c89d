"""OSQP back-end: an ADMM operator-splitting solver (Stellato et al. 2020).

ADMM converges linearly to a tolerance, not to an exact vertex, so a level's own optimum
and the bounds it leaves active are only as accurate as ``eps_abs``/``eps_rel``. The
cascade keeps equality levels strict whatever the back-end (lower levels move in an
exact null-space basis), so OSQP's inaccuracy shows up as bound violations of about
``eps_abs`` and slightly sub-optimal levels, not as leaks through equalities.

One solver object is kept per level with a dense sparsity pattern, updated and
warm-started. OSQP equilibrates a problem once, at setup, and keeps that scaling through
every update; on unrelated problems (or a closed loop that jumps) the stale scaling
stalls ADMM, so a failed warm solve is retried from a fresh setup. Measured on 9 711
level QPs of random Panda and uBot stacks: with fresh setups 109 stopped at 4 000
iterations — degenerate levels whose optimum is a vertex of many active rows with a flat
objective, where ADMM's tail is slow — and a second setup with a fixed ``ρ = 100``
(``attempts``) leaves 40 (20 000 iterations would leave 29, at 50 ms a level). Those
levels fail and the next back-end takes them (``HQPSolution.fallback``). Only ``solved``
is accepted; ``solved inaccurate`` is a failure.

OSQP's own ``polishing`` is off: it succeeded on about 40 % of 1 500 of these levels,
it can accept a polished point far outside the tolerances (osqp/osqp#790), and OSQP 1.1
prints a line on stdout whatever ``verbose`` says each time it finds no active set
(osqp/osqp#785). The cascade polishes every answer of an inexact back-end itself, with a
KKT test (:mod:`cbopt.cb.hqp.polish`).
"""

from __future__ import annotations

from collections.abc import Callable, Hashable
from dataclasses import dataclass
from functools import cache, partial

import numpy as np
import osqp
import scipy.sparse as sp

from cbopt.cb.hqp.backends import register
from cbopt.cb.hqp.backends.base import Backend, LevelQP, LevelResult

_SOLVED = osqp.SolverStatus.OSQP_SOLVED
_ALGEBRA = osqp.default_algebra()
"""Chosen once: ``osqp.OSQP()`` without ``algebra=`` tries to import the CUDA and MKL
algebras on every construction, which took two thirds of a level QP's time here."""


@dataclass(frozen=True)
class OsqpSettings:
    """OSQP settings (names as in OSQP ≥ 1.0)."""

    eps_abs: float = 1e-9
    """Absolute tolerance (of the equilibrated QP; OSQP's own default is 1e-3)."""
    eps_rel: float = 1e-9
    """Relative tolerance."""
    attempts: tuple[tuple[float | None, int], ...] = ((None, 4_000), (100.0, 4_000))
    """``(ρ, max_iter)`` of each fresh setup, tried in turn (``ρ = None``: OSQP's adaptive
    step; a number: that step, fixed)."""
    polishing: bool = False
    """OSQP's own polishing after ADMM (see the module docstring for why it is off)."""


@cache
def _pattern(rows: int, cols: int, upper_triangle: bool) -> tuple[np.ndarray, np.ndarray]:
    """``(indices, indptr)`` of a CSC matrix storing every entry (of the upper triangle)."""
    if upper_triangle:
        indices = np.concatenate([np.arange(j + 1) for j in range(cols)])
        indptr = np.concatenate([[0], np.cumsum(np.arange(1, cols + 1))])
    else:
        indices = np.tile(np.arange(rows), cols)
        indptr = np.arange(0, rows * cols + 1, rows)
    return indices, indptr


def _dense_csc(M: np.ndarray, upper_triangle: bool = False) -> sp.csc_matrix:
    """``M`` as CSC with every entry stored (zeros too), so updates keep the pattern."""
    rows, cols = M.shape
    indices, indptr = _pattern(rows, cols, upper_triangle)
    data = M.T[np.tril_indices(cols)] if upper_triangle else M.ravel(order="F")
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

    def _setup(
        self, P: sp.csc_matrix, A: sp.csc_matrix, qp: LevelQP, rho: float | None, max_iter: int
    ) -> osqp.OSQP:
        s = self.settings
        step = {} if rho is None else {"rho": rho, "adaptive_rho": 0}
        solver = osqp.OSQP(algebra=_ALGEBRA)
        solver.setup(
            P, qp.g, A, qp.lower, qp.upper, verbose=False, eps_abs=s.eps_abs,
            eps_rel=s.eps_rel, max_iter=max_iter, polishing=s.polishing,
            warm_starting=True, **step,
        )  # fmt: skip
        return solver

    def solve(self, qp: LevelQP) -> LevelResult:
        G = np.eye(qp.n) if qp.G is None else qp.G
        P, A = _dense_csc(qp.H, upper_triangle=True), _dense_csc(G)
        key = (qp.key, qp.n, G.shape[0])
        warm = self._workspaces.pop(key, None)
        tries: list[Callable[[], osqp.OSQP]] = []
        if warm is not None:
            warm.update(Px=P.data, Ax=A.data, q=qp.g, l=qp.lower, u=qp.upper)
            tries.append(lambda: warm)
        tries += [partial(self._setup, P, A, qp, rho, n) for rho, n in self.settings.attempts]
        iterations, status = 0, "not run"
        for make in tries:
            solver = make()
            result = solver.solve(raise_error=False)
            iterations += int(result.info.iter)
            status = str(result.info.status)
            if result.info.status_val == _SOLVED and result.x is not None:
                self._workspaces[key] = solver
                return LevelResult(np.array(result.x), True, "solved", iterations)
        return LevelResult(None, False, status, iterations)

"""DAQP back-end: a dual active-set solver (Arnström, Bemporad & Axehill 2022).

An active-set method ends on an exact vertex of the active constraints, so a level's
optimum is accurate to round-off rather than to an iteration tolerance — what a strict
hierarchy needs at its active bounds. The level Hessian is only positive *semi*-definite
(least squares in a null space); DAQP handles that with proximal-point iterations
``min f(z) + ε/2 ‖z − z_k‖²`` stopped when a step is below ``eta_prox``.

On degenerate levels — more constraints active at the optimum than variables, as when
several joints sit on their bounds at ``z = 0`` — round-off can leave a vertex a hair
outside the tightest primal tolerance, and DAQP then reports the (feasible) problem
infeasible. Measured on 12 698 level QPs of random Panda and uBot stacks: 8 fail at
``primal_tol = 1e-10`` (among them uBot posture levels, ``H = I``: strictly convex, as in
the issue), none at 1e-8; another proximal weight rarely helps. So the attempts run
through ``primal_tol`` (tightest first) and, for each, the weights of ``eps_prox``.

The cascade equilibrates every level QP first (:mod:`cbopt.cb.hqp.scaling`: unit rows,
gradient and Hessian diagonal at most 1), so these tolerances are relative. (DAQP's own
hierarchical mode, ``break_points``, was measured too: it did not return the
lexicographic optimum on random bounded problems, so it is not used.)
"""

from __future__ import annotations

from dataclasses import dataclass

import daqp
import numpy as np

from cbopt.cb.hqp.backends import register
from cbopt.cb.hqp.backends.base import Backend, LevelQP, LevelResult

_INF = 1e30  # DAQP reads |bound| ≥ 1e30 as no bound
_EXITFLAGS = {
    1: "optimal",
    2: "soft optimal",
    -1: "infeasible",
    -2: "cycling",
    -3: "unbounded",
    -4: "iteration limit",
    -5: "nonconvex",
    -6: "initial point overdetermined",
}


@dataclass(frozen=True)
class DaqpSettings:
    """DAQP settings (names as in DAQP's documentation)."""

    eps_prox: tuple[float, ...] = (1e-3, 1e-2, 1e-4)
    """Proximal weights tried in turn until one solves the level (relative to the scaled
    Hessian; a positive weight is needed because the Hessian is semi-definite)."""
    eta_prox: float = 1e-12
    """Stopping tolerance of the proximal-point iterations (1e-14 is below round-off and
    never stops)."""
    primal_tol: tuple[float, ...] = (1e-10, 1e-9, 1e-8)
    """Primal feasibility tolerances (distances in ``z``: the rows are unit), tried in turn,
    tightest first."""
    dual_tol: float = 1e-12
    """Dual feasibility tolerance."""
    iter_limit: int = 2000
    """Maximum number of active-set iterations per attempt."""


@register
class DaqpBackend(Backend):
    """Level QPs through ``daqp.solve`` (dense; nothing kept between calls)."""

    name = "daqp"
    exact = True

    def __init__(self, settings: DaqpSettings | None = None) -> None:
        self.settings = settings or DaqpSettings()
        s = self.settings
        self._options = [
            dict(eps_prox=eps, eta_prox=s.eta_prox, primal_tol=tol,
                 dual_tol=s.dual_tol, iter_limit=s.iter_limit)
            for tol in s.primal_tol for eps in s.eps_prox
        ]  # fmt: skip

    def solve(self, qp: LevelQP) -> LevelResult:
        upper = np.minimum(np.maximum(qp.upper, -_INF), _INF)  # np.clip, without its wrapper
        lower = np.minimum(np.maximum(qp.lower, -_INF), _INF)
        A = np.zeros((0, qp.n)) if qp.G is None else np.ascontiguousarray(qp.G)
        sense = np.zeros(upper.size, dtype=np.intc)  # C int; dtype=c_int costs ~5 µs a call
        iterations, text = 0, "not run"
        for options in self._options:
            z, _, flag, info = daqp.solve(qp.H, qp.g, A, upper, lower, sense, **options)
            iterations += int(info.get("iterations", 0))
            text = _EXITFLAGS.get(int(flag), f"exit flag {flag}")
            if flag > 0:
                return LevelResult(np.asarray(z, dtype=np.float64), True, text, iterations)
        return LevelResult(None, False, text, iterations)

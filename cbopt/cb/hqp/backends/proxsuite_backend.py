"""ProxQP back-end (proxsuite, dense): a primal-dual proximal augmented-Lagrangian solver.

One ``proxsuite.proxqp.dense.QP`` object is kept per level (keyed by the level's position
and dimensions), updated in place and warm-started from its previous solution, which pays
off in closed loop where consecutive problems differ little. ProxQP accepts semi-definite
Hessians directly.

Measured on random rank-deficient levels with active bounds (``tests/cb/test_hqp.py``):
on degenerate problems — a feasible set that is a sliver around ``z = 0`` — ProxQP's
infeasibility detection fires on feasible problems, and it converges slowly to tight
tolerances. Failed attempts are retried with the looser tolerances of ``eps_abs``; a level
that still fails is reported as ``FAILED`` by the cascade (the higher levels stay exact).
"""

from __future__ import annotations

from collections.abc import Hashable
from dataclasses import dataclass
from typing import Any

import numpy as np
import proxsuite

from cbopt.cb.hqp.backends import register
from cbopt.cb.hqp.backends.base import Backend, LevelQP, LevelResult
from cbopt.checks import FloatArray

_proxqp = proxsuite.proxqp
_SOLVED = _proxqp.QPSolverOutput.PROXQP_SOLVED
_INF = 1e20  # proxsuite's bound for "no bound"


@dataclass(frozen=True)
class ProxsuiteSettings:
    """ProxQP settings (names as in proxsuite)."""

    eps_abs: tuple[float, ...] = (1e-11, 1e-9, 1e-7)
    """Absolute stopping tolerances, tried in turn until one attempt is solved."""
    eps_rel: float = 0.0
    """Relative stopping tolerance."""
    max_iter: int = 200
    """Maximum number of outer iterations per attempt (more rarely helps here and can
    take seconds on a degenerate level)."""
    max_iter_in: int = 100
    """Maximum number of inner iterations per outer iteration."""
    warm_start: bool = True
    """Start each solve from the previous solution of the same level."""


@register
class ProxsuiteBackend(Backend):
    """Level QPs through ProxQP dense, one reusable QP object per level."""

    name = "proxsuite"

    def __init__(self, settings: ProxsuiteSettings | None = None) -> None:
        self.settings = settings or ProxsuiteSettings()
        self._workspaces: dict[Hashable, Any] = {}  # proxsuite's dense QP objects

    def reset(self) -> None:
        self._workspaces.clear()

    def _new(self, qp: LevelQP, rows: int, box: bool) -> Any:
        solver = _proxqp.dense.QP(qp.n, 0, rows, box)
        s = self.settings
        solver.settings.eps_rel = s.eps_rel
        solver.settings.max_iter, solver.settings.max_iter_in = s.max_iter, s.max_iter_in
        solver.settings.verbose = False
        return solver

    def solve(self, qp: LevelQP) -> LevelResult:
        box = qp.G is None
        rows = 0 if qp.G is None else qp.G.shape[0]
        key = (qp.key, qp.n, rows, box)
        lower, upper = np.clip(qp.lower, -_INF, _INF), np.clip(qp.upper, -_INF, _INF)
        args: tuple[FloatArray | None, ...]
        if box:
            args = (qp.H, qp.g, None, None, None, None, None, lower, upper)
        else:
            args = (qp.H, qp.g, None, None, qp.G, lower, upper)
        iterations, status = 0, "not run"
        for eps in self.settings.eps_abs:
            solver = self._workspaces.get(key)
            if solver is None:
                solver = self._new(qp, rows, box)
                solver.settings.eps_abs = eps
                solver.init(*args)
            else:
                solver.settings.eps_abs = eps
                solver.update(*args)
                if self.settings.warm_start:
                    solver.settings.initial_guess = (
                        _proxqp.InitialGuess.WARM_START_WITH_PREVIOUS_RESULT
                    )
            solver.solve()
            info = solver.results.info
            iterations += int(info.iter)
            status = str(info.status)
            if info.status == _SOLVED:
                self._workspaces[key] = solver
                return LevelResult(np.array(solver.results.x), True, "solved", iterations)
            self._workspaces.pop(key, None)  # a failed workspace is no good warm start
        return LevelResult(None, False, status, iterations)

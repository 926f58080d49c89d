"""ProxQP back-end (proxsuite, dense): a primal-dual proximal augmented-Lagrangian solver.

One ``proxsuite.proxqp.dense.QP`` object is kept per level (keyed by the level's position
and dimensions), updated in place and warm-started from its previous solution, which pays
off in closed loop where consecutive problems differ little. ProxQP accepts semi-definite
Hessians directly.

Settings, each measured on the level QPs of random Panda and uBot stacks and random
rank-deficient problems (``tests/cb/test_hqp_backends.py``):

- infeasibility detection is off (``eps_primal_inf = eps_dual_inf = 1e-14``): every
  cascade QP has a known feasible point and is bounded below (least squares), so a
  detection can only be false — before the rows were equilibrated
  (:mod:`cbopt.cb.hqp.scaling`) it fired on 25–40 % of the uBot level QPs, after it on a
  few, and with the duality-gap check on it still does, rarely (the one ProxQP failure
  left on the test sets);
- the duality gap is checked (``check_duality_gap``): without it ProxQP stopped with
  small primal and dual residuals at a point worse than ``z = 0`` (multipliers of the
  wrong sign, gap ~1);
- an updated workspace recomputes its preconditioner (proxsuite keeps the first
  problem's equilibration by default, which made 2–8 % of a sequence of random Panda
  stacks fail);
- ``eps_abs`` and the gap tolerance are tried tightest first and loosened on failure,
  the first attempts with few iterations: on a degenerate level (7 active bounds at
  ``z = 0`` in 3 variables) ProxQP's tail to 1e-10 took up to 7 000 inner iterations
  (0.1 s), the looser attempt a few dozen — the same answer, polished
  (:mod:`cbopt.cb.hqp.polish`), 100 times sooner; only the last attempt may run long.
  A failed workspace is dropped, so the next attempt starts cold.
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

    attempts: tuple[tuple[float, float, int], ...] = (
        (1e-10, 1e-8, 30), (1e-8, 1e-6, 30), (1e-7, 1e-5, 300),
    )  # fmt: skip
    """``(eps_abs, eps_duality_gap_abs, max_iter)`` of each attempt (tolerances of the
    equilibrated QP; ``max_iter`` outer iterations), tried in turn until one is solved."""
    eps_rel: float = 0.0
    """Relative stopping tolerance."""
    eps_infeasible: float = 1e-14
    """``eps_primal_inf`` and ``eps_dual_inf``: so small that the (always false)
    infeasibility certificates never stop a solve."""
    max_iter_in: int = 30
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
        settings = solver.settings
        settings.eps_rel = s.eps_rel
        settings.eps_primal_inf = settings.eps_dual_inf = s.eps_infeasible
        settings.check_duality_gap, settings.eps_duality_gap_rel = True, 0.0
        settings.max_iter_in = s.max_iter_in
        settings.verbose = False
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
        for eps, gap, max_iter in self.settings.attempts:
            solver = self._workspaces.pop(key, None)  # a failed one is not stored again
            warm = solver is not None
            if solver is None:
                solver = self._new(qp, rows, box)
            settings = solver.settings
            settings.eps_abs, settings.eps_duality_gap_abs, settings.max_iter = eps, gap, max_iter
            if warm:
                solver.update(*args, update_preconditioner=True)
                if self.settings.warm_start:
                    settings.initial_guess = _proxqp.InitialGuess.WARM_START_WITH_PREVIOUS_RESULT
            else:
                solver.init(*args)
            solver.solve()
            info = solver.results.info
            iterations += int(info.iter)
            status = info.status.name.removeprefix("PROXQP_").lower().replace("_", " ")
            if info.status == _SOLVED:
                self._workspaces[key] = solver
                return LevelResult(np.array(solver.results.x), True, "solved", iterations)
        return LevelResult(None, False, status, iterations)

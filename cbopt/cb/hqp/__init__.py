"""Strict hierarchical (lexicographic) least squares on plain matrices.

>>> import numpy as np
>>> from cbopt.cb.hqp import solve_lexicographic
>>> A1, b1 = np.array([[1.0, 1.0, 0.0]]), np.array([1.0])   # priority 1: x0 + x1 = 1
>>> A2, b2 = np.eye(3), np.array([2.0, 0.0, 3.0])           # priority 2: x close to (2, 0, 3)
>>> sol = solve_lexicographic([(A1, b1), (A2, b2)], upper=np.full(3, 1.5))
>>> np.round(sol.x, 6).tolist(), str(sol.status)
([1.5, -0.5, 1.5], 'optimal')

Back-ends (``backend=``), one module each in :mod:`cbopt.cb.hqp.backends`. Every level
QP is equilibrated first (:mod:`.scaling`: unit constraint rows, gradient at most 1 —
a target 10¹⁵ beyond a bound gives the bound), the answers of the inexact back-ends are
polished onto their active constraints and certified by a KKT test (:mod:`.polish`), and
an answer that misses its constraints or is worse than a known feasible point is refused.
A level QP the back-end fails goes to the next one of ``fallback`` (by default the other
available back-ends, :data:`~cbopt.cb.hqp.backends.FALLBACK_ORDER`); who solved each
level is in ``solution.backend_used`` / ``solution.fallback`` and in ``str(solution)``,
and a level that no back-end solves is ``FAILED`` with its residuals, never a silent ``x``.

- ``"daqp"`` (default): dual active-set; answers on an exact vertex. Measured alone on
  the problem sets of ``tests/cb/test_hqp_backends.py`` (1000 random bounded Panda and
  uBot configurations each, at the velocity and the acceleration level, and 300 random
  rank-deficient bounded problems): no failure, level optima equal to a certified
  bounded least-squares reference to ≤ 3e-7, no leak beyond 1e-12; and the fastest on
  the same problems (``benchmarks/hqp_vs_pink.py``: 0.47 ms against 1.06 ms for ProxQP
  and 1.65 ms for OSQP per Panda tick with binding velocity limits, 0.36 / 0.69 / 1.0 ms
  per uBot torque-control tick).
- ``"proxsuite"``: ProxQP dense, one warm-started QP object per level. The design card
  names it the default; measured, it loses on both counts, so DAQP stays: alone it
  failed 1 of those 4300 problems (a feasible level it called primal infeasible; DAQP
  took it as the fall-back) and it is 2× slower per tick with active bounds.
- ``"osqp"``: ADMM; alone it failed 110 of the 4300 (degenerate levels where ADMM does
  not reach its 1e-9 tolerance in 2 × 4000 iterations; all solved by the fall-back), and
  it is the slowest.
- ``"numpy"``: the closed-form null-space projection reference; equality levels only.

Apart from the back-ends of the cascade's level QPs, :mod:`.daqp_hierarchy` solves a whole
hierarchy in one call of DAQP's own hierarchical mode (``HQPSettings(hierarchy="daqp")``
in :class:`~cbopt.cb.HierarchicalQP`); its module docstring states what that solves
(rows normalised within a level) and where it equals the cascade.

Bounds may be scalars (broadcast to every variable) or ``(n,)`` vectors.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

from numpy.typing import ArrayLike

from cbopt.cb.hqp import backends
from cbopt.cb.hqp.backends import Backend
from cbopt.cb.hqp.cascade import LexicographicSettings, run_cascade
from cbopt.cb.hqp.daqp_hierarchy import DaqpHierarchySettings, solve_daqp_hierarchy
from cbopt.cb.hqp.levels import (
    Equality,
    Inequality,
    Level,
    as_bounds,
    as_level,
    bounds_size,
    check_widths,
)
from cbopt.cb.hqp.solution import Attempt, HQPSolution, LevelStatus
from cbopt.errors import InputError

DEFAULT_BACKEND = "daqp"
_DEFAULT_SETTINGS = LexicographicSettings()

__all__ = [
    "DEFAULT_BACKEND",
    "Attempt",
    "DaqpHierarchySettings",
    "Equality",
    "HQPSolution",
    "Inequality",
    "LevelStatus",
    "LexicographicSettings",
    "backends",
    "solve_daqp_hierarchy",
    "solve_lexicographic",
]


def solve_lexicographic(
    levels: Sequence[Level | tuple[ArrayLike, ArrayLike]],
    lower: ArrayLike | None = None,
    upper: ArrayLike | None = None,
    *,
    inequalities: Inequality | Sequence[Inequality] | None = None,
    backend: str | Backend = DEFAULT_BACKEND,
    fallback: Sequence[str | Backend] | None = None,
    settings: LexicographicSettings | None = None,
    backend_settings: Any = None,
) -> HQPSolution:
    """Solve a strict priority stack of least-squares levels (see :mod:`.cascade`).

    Level k minimises ``‖A_k x − b_k‖²`` (an :class:`Equality` or a pair ``(A_k, b_k)``)
    or the squared violation of ``lower_k ≤ C_k x ≤ upper_k`` (an :class:`Inequality`)
    over the optimal set of every level above it, with ``lower ≤ x ≤ upper`` (``±inf``
    allowed) holding above all levels; a scalar bound is broadcast to every variable.
    ``inequalities`` are inequality levels placed above ``levels``. With
    ``settings.minimum_norm`` the freedom left at the end gives the minimum-norm ``x``, so
    the solution is unique.

    An infeasible inequality level gets its least violation (status ``RELAXED``); the
    solve never fails for infeasibility, because every level QP contains ``z = 0``. A
    level whose QP no back-end solves is ``FAILED`` (``str(solution)`` names every
    back-end tried and the residuals); it is never silently taken.

    Parameters
    ----------
    backend
        A registered name (``cbopt.cb.hqp.backends.available()``) or a back-end instance
        (reuse one across calls to keep its warm-start workspaces).
    fallback
        Back-ends tried in order on a level QP the primary one fails (names or
        instances); ``None`` = every other available one
        (:data:`~cbopt.cb.hqp.backends.FALLBACK_ORDER`), ``()`` = none. Who solved what
        is in ``solution.backend_used`` and ``solution.fallback``.
    backend_settings
        The back-end's settings dataclass, when ``backend`` is a name.
    """
    items = list(inequalities if isinstance(inequalities, Sequence) else [inequalities])
    given = [item for item in [*items, *levels] if item is not None]
    stack = [as_level(item, k) for k, item in enumerate(given)]
    n = stack[0].n if stack else bounds_size(lower, upper)
    check_widths(stack, n)
    lo, hi = as_bounds(lower, upper, n)
    solvers = backends.chain(backend, fallback, backend_settings)
    solver = solvers[0]
    has_constraints = bool((lo > -float("inf")).any() or (hi < float("inf")).any()) or any(
        isinstance(level, Inequality) for level in stack
    )
    if has_constraints and not solver.handles_constraints:
        raise InputError(
            f"the {solver.name!r} back-end solves equality levels without bounds only; "
            f"use one of {[b for b in backends.available() if b != solver.name]}"
        )
    return run_cascade(stack, lo, hi, solvers, settings or _DEFAULT_SETTINGS)

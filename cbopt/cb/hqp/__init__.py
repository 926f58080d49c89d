"""Strict hierarchical (lexicographic) least squares on plain matrices.

>>> import numpy as np
>>> from cbopt.cb.hqp import solve_lexicographic
>>> A1, b1 = np.array([[1.0, 1.0, 0.0]]), np.array([1.0])   # priority 1: x0 + x1 = 1
>>> A2, b2 = np.eye(3), np.array([2.0, 0.0, 3.0])           # priority 2: x close to (2, 0, 3)
>>> sol = solve_lexicographic([(A1, b1), (A2, b2)], upper=np.full(3, 1.5))
>>> np.round(sol.x, 6).tolist(), str(sol.status)
([1.5, -0.5, 1.5], 'optimal')

Back-ends (``backend=``), one module each in :mod:`cbopt.cb.hqp.backends`:

- ``"daqp"`` (default): dual active-set. Measured on random rank-deficient problems with
  active bounds and on Panda/uBot/Talos task stacks (``tests/cb/test_hqp.py``,
  ``benchmarks/hqp_vs_pink.py``): no failures, level optima equal to an exact bounded
  least-squares solve to ~1e-12, and the fastest level QP (~10-20 µs against ~80 µs for
  ProxQP and more for OSQP). An active-set method ends on an exact vertex, which is what
  a strict hierarchy needs at its active bounds.
- ``"proxsuite"``: ProxQP dense, one warm-started QP object per level; as robust, slower.
- ``"osqp"``: ADMM; accurate only to its tolerances (bounds met to ~``eps_abs``).
- ``"numpy"``: the closed-form null-space projection reference; equality levels only.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

from numpy.typing import ArrayLike

from cbopt.cb.hqp import backends
from cbopt.cb.hqp.backends import Backend
from cbopt.cb.hqp.cascade import LexicographicSettings, run_cascade
from cbopt.cb.hqp.levels import (
    Equality,
    Inequality,
    Level,
    as_bounds,
    as_level,
    check_widths,
)
from cbopt.cb.hqp.solution import HQPSolution, LevelStatus
from cbopt.errors import InputError

DEFAULT_BACKEND = "daqp"

__all__ = [
    "DEFAULT_BACKEND",
    "Equality",
    "HQPSolution",
    "Inequality",
    "LevelStatus",
    "LexicographicSettings",
    "backends",
    "solve_lexicographic",
]


def solve_lexicographic(
    levels: Sequence[Level | tuple[ArrayLike, ArrayLike]],
    lower: ArrayLike | None = None,
    upper: ArrayLike | None = None,
    *,
    inequalities: Inequality | Sequence[Inequality] | None = None,
    backend: str | Backend = DEFAULT_BACKEND,
    settings: LexicographicSettings | None = None,
    backend_settings: Any = None,
) -> HQPSolution:
    """Solve a strict priority stack of least-squares levels (see :mod:`.cascade`).

    Level k minimises ``‖A_k x − b_k‖²`` (an :class:`Equality` or a pair ``(A_k, b_k)``)
    or the squared violation of ``lower_k ≤ C_k x ≤ upper_k`` (an :class:`Inequality`)
    over the optimal set of every level above it, with ``lower ≤ x ≤ upper`` (``±inf``
    allowed) holding above all levels. ``inequalities`` are inequality levels placed above
    ``levels``. With ``settings.minimum_norm`` the freedom left at the end gives the
    minimum-norm ``x``, so the solution is unique.

    An infeasible inequality level gets its least violation (status ``RELAXED``); the
    solve never fails for infeasibility, because every level QP contains ``z = 0``.

    Parameters
    ----------
    backend
        A registered name (``cbopt.cb.hqp.backends.available()``) or a back-end instance
        (reuse one across calls to keep its warm-start workspaces).
    backend_settings
        The back-end's settings dataclass, when ``backend`` is a name.
    """
    items = list(inequalities if isinstance(inequalities, Sequence) else [inequalities])
    stack = [as_level(item, k) for k, item in enumerate([*items, *levels]) if item is not None]
    n: int | None
    if stack:
        n = stack[0].n
    else:
        n = next((len(b) for b in (lower, upper) if b is not None), None)  # type: ignore[arg-type]  # a vector bound; as_bounds checks
        if n is None:
            raise InputError("give at least one level or the bounds, to know the size of x")
    check_widths(stack, n)
    lo, hi = as_bounds(lower, upper, n)
    solver = backends.make(backend, backend_settings)
    has_constraints = bool((lo > -float("inf")).any() or (hi < float("inf")).any()) or any(
        isinstance(level, Inequality) for level in stack
    )
    if has_constraints and not solver.handles_constraints:
        raise InputError(
            f"the {solver.name!r} back-end solves equality levels without bounds only; "
            f"use one of {[b for b in backends.available() if b != solver.name]}"
        )
    return run_cascade(stack, lo, hi, solver, settings or LexicographicSettings())

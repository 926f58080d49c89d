"""The whole hierarchy in one call of DAQP's native hierarchical mode (Arnström & Axehill,
"Lexicographic linear least-squares by dual active-set", the ``break_points`` of
``daqp.solve``).

What it solves: with the box ``l ≤ x ≤ u`` hard and every level's rows soft, level by
level in priority order,

    S_k = argmin_{x ∈ S_{k−1}} Σ_{i ∈ level k} (v_i(x) / ‖a_i‖)²

where ``a_i`` is a row of ``A_k`` (or ``C_k``) and ``v_i`` its residual (``a_i x − b_i``,
or the violation of ``lower_i ≤ a_i x ≤ upper_i``): DAQP normalises every constraint row,
so *within a level* each row is weighed by ``1/‖a_i‖²``. That is the cascade's problem
(:mod:`.cascade`, ``Σ_i v_i²``) exactly when the level's rows have one norm (a posture:
identity rows) or the level is attained (zero residual: then every weighting has the same
optimal set); a level in conflict with the ones above or with the box ends at the
row-normalised optimum instead, a different point. With ``minimum_norm`` a last level
``x = 0`` (identity rows) picks the minimum-norm point of the final set, as the cascade's.
Rows of zero norm (a task on joints it does not own) are dropped. Neither the singularity
damping nor the constrained damping of :class:`~.cascade.LexicographicSettings` applies:
this is the exact, undamped hierarchy. DAQP softens with a fixed weight (its
``rho_soft``), so levels are met to about 1e-6 relative, not to round-off; the answer is
refused (``FAILED``) when it crosses the box by more than ``answer_tolerance``, and
projected onto the box otherwise (DAQP's active bounds hold to its primal tolerance).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import cast

import daqp
import numpy as np

from cbopt.cb.hqp.levels import Equality, Level
from cbopt.cb.hqp.solution import Attempt, HQPSolution, LevelStatus
from cbopt.checks import FloatArray, count, positive
from cbopt.fields import documented

_INF = 1e30  # DAQP reads |bound| ≥ 1e30 as no bound
_HARD, _SOFT = 0, 8  # DAQP's constraint senses
_ZERO_ROW = 1e-12  # a row this short (relative to the level's longest) is dropped
NAME = "daqp_hierarchy"


@documented
@dataclass(frozen=True)
class DaqpHierarchySettings:
    """Settings of :func:`solve_daqp_hierarchy` (names as in DAQP's documentation)."""

    primal_tol: float = 1e-9
    """DAQP's primal feasibility tolerance."""
    iter_limit: int = 4000
    """DAQP's iteration limit over all levels."""
    answer_tolerance: float = 1e-6
    """How far the answer may cross the box and still be taken."""
    feasibility_tolerance: float = 1e-6
    """An inequality level violated by more than this is ``RELAXED`` (its least
    violation)."""

    def __post_init__(self) -> None:
        for name in ("primal_tol", "answer_tolerance", "feasibility_tolerance"):
            positive(getattr(self, name), f"DaqpHierarchySettings.{name}")
        count(self.iter_limit, "DaqpHierarchySettings.iter_limit", minimum=0)


def _level_rows(level: Level) -> tuple[FloatArray, FloatArray, FloatArray]:
    if isinstance(level, Equality):
        A, lo, hi = level.A, level.b, level.b
    else:  # the bounds are arrays once the level is built (Inequality.__post_init__)
        A, lo, hi = level.C, cast(FloatArray, level.lower), cast(FloatArray, level.upper)
    norms = np.sqrt(np.einsum("ij,ij->i", A, A))
    keep = norms > _ZERO_ROW * max(1.0, float(norms.max(initial=0.0)))
    if not keep.all():
        A, lo, hi = A[keep], lo[keep], hi[keep]
    return A, lo, hi


def solve_daqp_hierarchy(
    levels: list[Level],
    lower: FloatArray,
    upper: FloatArray,
    settings: DaqpHierarchySettings | None = None,
    *,
    minimum_norm: bool = True,
) -> HQPSolution:
    """The lexicographic problem of validated ``levels`` under the box (module docstring:
    what is solved, and where it equals the cascade's), by one hierarchical DAQP call."""
    s = settings or DaqpHierarchySettings()
    n = lower.shape[0]
    blocks, los, his, ends = [], [], [], [n]
    for level in levels:
        A, lo, hi = _level_rows(level)
        if A.shape[0]:
            blocks.append(A)
            los.append(lo)
            his.append(hi)
            ends.append(ends[-1] + A.shape[0])
    if minimum_norm:
        blocks.append(np.eye(n))
        los.append(np.zeros(n))
        his.append(np.zeros(n))
        ends.append(ends[-1] + n)
    m = ends[-1] - n
    A_all = np.vstack(blocks) if blocks else np.zeros((0, n))
    bu = np.minimum(np.concatenate([upper, *his]), _INF)
    bl = np.maximum(np.concatenate([lower, *los]), -_INF)
    sense = np.full(n + m, _SOFT, dtype=np.intc)  # np.intc: C int, no ctypes dtype lookup
    sense[:n] = _HARD
    x, _, exitflag, _ = daqp.solve(None, None, A_all, bu, bl, sense, np.array(ends, dtype=np.intc),
                                   primal_tol=s.primal_tol, iter_limit=s.iter_limit)  # fmt: skip
    x = np.asarray(x, dtype=np.float64)
    crossing = float(np.max(np.maximum(lower - x, x - upper), initial=0.0)) if n else 0.0
    ok = exitflag in (1, 2) and bool(np.isfinite(x).all()) and crossing <= s.answer_tolerance
    info = f"exitflag {exitflag}" + ("" if ok else f", box crossed by {crossing:.1e}")
    # DAQP's active bounds hold to its primal tolerance (~1e-8 measured): onto the box
    x = np.minimum(np.maximum(x if ok else np.zeros(n), lower), upper)
    if not ok:  # then a point of the box, never DAQP's unchecked answer
        statuses = tuple(LevelStatus.FAILED for _ in levels)
    else:
        statuses = tuple(
            LevelStatus.RELAXED
            if not isinstance(level, Equality) and level.residual(x) > s.feasibility_tolerance
            else LevelStatus.OPTIMAL
            for level in levels
        )
    attempt = (Attempt(NAME, ok, info),)
    return HQPSolution(
        x=x,
        level_status=statuses,
        ranks=None,
        nullity=None,
        backend=NAME,
        qp_solves=1,
        levels=tuple(levels),
        lower=lower,
        upper=upper,
        attempts=tuple(attempt for _ in range(len(levels) + 1)),
        minimum_norm_status=LevelStatus.OPTIMAL if ok else LevelStatus.FAILED,
    )

"""The result of a lexicographic solve: a small typed record."""

from __future__ import annotations

from dataclasses import dataclass, field
from enum import StrEnum
from functools import cached_property
from typing import TYPE_CHECKING

import numpy as np

from cbopt.checks import FloatArray
from cbopt.fields import documented

if TYPE_CHECKING:
    from cbopt.cb.hqp.levels import Level


class LevelStatus(StrEnum):
    """How one level ended."""

    OPTIMAL = "optimal"
    """The level reached its optimum over the optimal set of the levels above."""
    RELAXED = "relaxed"
    """An inequality level could not hold: its least-violation slack was taken."""
    FAILED = "failed"
    """The back-end did not solve this level's QP; ``x`` was left as the levels above set
    it (still feasible and optimal for them), and the levels below went on from there."""

    def __str__(self) -> str:
        return self.value


@documented
@dataclass(frozen=True, eq=False)
class HQPSolution:
    """Solution of :func:`~cbopt.cb.hqp.solve_lexicographic`.

    Attributes
    ----------
    x
        The solution, shape ``(n,)``.
    level_status
        Per level, a :class:`LevelStatus`.
    ranks
        Per level, how many directions it fixed (the rank of ``A_k`` restricted to the null
        space of the levels above; 0 for inequality levels).
    nullity
        Dimension of the freedom left after the last level (spent on ``min ‖x‖²`` when
        ``minimum_norm`` is on).
    backend
        Name of the back-end that solved the level QPs.
    qp_solves
        How many levels needed the back-end's QP (the others had a feasible closed-form
        least-squares solution).

    ``residuals`` (per level, ``‖A_k x − b_k‖`` or the norm of an inequality level's
    violation, in the level's units) and ``bound_violation`` (against ``lower ≤ x ≤
    upper``, the bounds solved with) are computed on first use.
    """

    x: FloatArray
    level_status: tuple[LevelStatus, ...]
    ranks: tuple[int, ...]
    nullity: int
    backend: str
    qp_solves: int
    levels: tuple[Level, ...] = field(repr=False, default=())
    """The levels solved (for the residuals)."""
    lower: FloatArray | None = field(repr=False, default=None)
    upper: FloatArray | None = field(repr=False, default=None)

    @cached_property
    def residuals(self) -> tuple[float, ...]:
        """Per level, ``‖A_k x − b_k‖`` or the norm of its inequality violation."""
        return tuple(level.residual(self.x) for level in self.levels)

    @cached_property
    def bound_violation(self) -> float:
        """Largest violation of ``lower ≤ x ≤ upper`` (0 up to the solver tolerance)."""
        if self.lower is None or self.upper is None or not self.x.size:
            return 0.0
        return max(0.0, float(np.max(np.maximum(self.lower - self.x, self.x - self.upper))))

    @property
    def status(self) -> LevelStatus:
        """Overall status: ``FAILED`` if any level failed, else ``RELAXED`` if any level
        was relaxed, else ``OPTIMAL``."""
        for worst in (LevelStatus.FAILED, LevelStatus.RELAXED):
            if worst in self.level_status:
                return worst
        return LevelStatus.OPTIMAL

    @property
    def ok(self) -> bool:
        """No level failed (relaxed inequality levels are a valid least-violation answer)."""
        return LevelStatus.FAILED not in self.level_status

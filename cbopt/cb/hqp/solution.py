"""The result of a lexicographic solve: a small typed record."""

from __future__ import annotations

from dataclasses import dataclass
from enum import StrEnum

from cbopt.checks import FloatArray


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


@dataclass(frozen=True, eq=False)
class HQPSolution:
    """Solution of :func:`~cbopt.cb.hqp.solve_lexicographic`.

    Attributes
    ----------
    x
        The solution, shape ``(n,)``.
    residuals
        Per level, ``‖A_k x − b_k‖`` (equality) or the norm of the violation of
        ``lower ≤ C x ≤ upper`` (inequality), in the level's own units.
    level_status
        Per level, a :class:`LevelStatus`.
    ranks
        Per level, how many directions it fixed (the rank of ``A_k`` restricted to the null
        space of the levels above; 0 for inequality levels).
    nullity
        Dimension of the freedom left after the last level (spent on ``min ‖x‖²`` when
        ``minimum_norm`` is on).
    bound_violation
        Largest violation of ``lower ≤ x ≤ upper`` (0 up to the solver tolerance).
    backend
        Name of the back-end that solved the level QPs.
    qp_solves
        How many levels needed the back-end's QP (the others had a feasible closed-form
        least-squares solution).
    """

    x: FloatArray
    residuals: tuple[float, ...]
    level_status: tuple[LevelStatus, ...]
    ranks: tuple[int, ...]
    nullity: int
    bound_violation: float
    backend: str
    qp_solves: int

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

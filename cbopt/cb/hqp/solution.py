"""The result of a lexicographic solve: a small typed record."""

from __future__ import annotations

from dataclasses import dataclass, field
from enum import StrEnum
from functools import cached_property
from typing import TYPE_CHECKING, NamedTuple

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
    """No back-end solved this level's QP (each one tried is in
    :attr:`HQPSolution.attempts`); ``x`` was left as the levels above set it (still
    feasible and optimal for them), and the levels below went on from there."""

    def __str__(self) -> str:
        return self.value


@documented
class Attempt(NamedTuple):
    """One back-end's try at one level QP."""

    backend: str
    """The back-end's name."""
    ok: bool
    """Whether its answer was taken."""
    info: str
    """Why not, or how it ended: the back-end's status, or the cascade's check that
    refused the answer."""

    def __str__(self) -> str:
        return f"{self.backend}: {self.info}"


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
        space of the levels above; 0 for inequality levels); ``None`` from a solver that
        does not factor the levels (:mod:`~cbopt.cb.hqp.daqp_hierarchy`).
    nullity
        Dimension of the freedom left after the last level (spent on ``min ‖x‖²`` when
        ``minimum_norm`` is on); ``None`` as for ``ranks``.
    backend
        Name of the primary back-end (the first one tried on every level QP).
    qp_solves
        How many steps needed a QP (the others had a feasible closed-form least-squares
        solution).
    attempts
        Per step — each level, then the final ``min ‖x‖²`` — the back-ends tried on its
        QP, in order (:class:`Attempt`; empty when the closed form was taken). The
        primary back-end comes first; when it fails, the fall-backs follow until one
        answer is taken.
    minimum_norm_status
        How the final ``min ‖x‖²`` step ended (``FAILED`` leaves ``x`` optimal for every
        level, but not the minimum-norm one).
    closed_form
        ``True``: solved by the certified closed form (:mod:`~cbopt.cb.hqp.projected`);
        ``False``: that was tried and refused (a level not certified, an answer outside
        the box), the cascade solved it; ``None``: not tried.

    ``backend_used`` and ``fallback`` say per step who solved it; ``residuals`` (per
    level, ``‖A_k x − b_k‖`` or the norm of an inequality level's violation, in the
    level's units) and ``bound_violation`` are computed on first use. ``str()`` is a
    one-line account: the status, the back-end, every fall-back and every failure with
    the residuals.
    """

    x: FloatArray
    level_status: tuple[LevelStatus, ...]
    ranks: tuple[int, ...] | None
    nullity: int | None
    backend: str
    qp_solves: int
    levels: tuple[Level, ...] = field(repr=False, default=())
    """The levels solved (for the residuals)."""
    lower: FloatArray | None = field(repr=False, default=None)
    """The box's lower bound on ``x`` (``None``: unbounded below)."""
    upper: FloatArray | None = field(repr=False, default=None)
    """The box's upper bound on ``x`` (``None``: unbounded above)."""
    attempts: tuple[tuple[Attempt, ...], ...] = field(repr=False, default=())
    minimum_norm_status: LevelStatus = LevelStatus.OPTIMAL
    closed_form: bool | None = None

    @property
    def backend_used(self) -> tuple[str | None, ...]:
        """Per step (each level, then the final ``min ‖x‖²``), the back-end whose answer
        was taken; ``None`` where no QP was needed (closed form) or every back-end
        failed."""
        return tuple(
            tried[-1].backend if tried and tried[-1].ok else None for tried in self.attempts
        )

    @property
    def fallback(self) -> tuple[bool, ...]:
        """Per step, whether a fall-back back-end solved it (the primary one failed)."""
        return tuple(used is not None and used != self.backend for used in self.backend_used)

    def _step_name(self, k: int) -> str:
        if k == len(self.level_status):
            return "min ‖x‖²"
        name = self.levels[k].name if k < len(self.levels) else ""
        return f"level {k}" if name in ("", f"level {k}") else f"level {k} ({name})"

    def __str__(self) -> str:
        text = f"{self.status} ({self.backend}"
        for k, tried in enumerate(self.attempts):
            failures = [str(a) for a in tried if not a.ok]
            if not failures:
                continue
            used = tried[-1].backend if tried[-1].ok else None
            outcome = f"solved by {used}" if used else "unsolved"
            text += f"; {self._step_name(k)} {outcome} after {', '.join(failures)}"
        text += ")"
        if not self.ok:
            text += ", residuals " + ", ".join(f"{r:.3g}" for r in self.residuals)
        return text

    def __repr__(self) -> str:
        return (
            f"HQPSolution(status={str(self.status)!r}, x={self.x!r}, "
            f"level_status={tuple(str(s) for s in self.level_status)}, ranks={self.ranks}, "
            f"nullity={self.nullity}, backend={self.backend!r}, "
            f"backend_used={self.backend_used}, fallback={self.fallback}, "
            f"qp_solves={self.qp_solves})"
        )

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
        """Overall status: ``FAILED`` if any level or the final ``min ‖x‖²`` failed, else
        ``RELAXED`` if any level was relaxed, else ``OPTIMAL``."""
        if not self.ok:
            return LevelStatus.FAILED
        if LevelStatus.RELAXED in self.level_status:
            return LevelStatus.RELAXED
        return LevelStatus.OPTIMAL

    @property
    def ok(self) -> bool:
        """No step failed (relaxed inequality levels are a valid least-violation answer)."""
        return (
            LevelStatus.FAILED not in self.level_status
            and self.minimum_norm_status is not LevelStatus.FAILED
        )

"""What an HQP back-end is: a solver of one level's QP in the null-space coordinates.

The lexicographic cascade (:mod:`cbopt.cb.hqp.cascade`) reduces every level to

    minimise ½ zᵀ H z + gᵀ z   subject to   lower ≤ G z ≤ upper,

with ``H`` symmetric positive *semi*-definite (a least-squares Hessian restricted to the
null space of the levels above), and ``z = 0`` always feasible. A back-end solves that
problem and nothing else, so adding one is one module that subclasses :class:`Backend`
and decorates it with :func:`~cbopt.cb.hqp.backends.register`.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from collections.abc import Hashable
from dataclasses import dataclass
from typing import ClassVar

import numpy as np

from cbopt.checks import FloatArray


@dataclass(frozen=True, eq=False)
class LevelQP:
    """One level's QP: ``min ½ zᵀHz + gᵀz  s.t.  lower ≤ G z ≤ upper`` (``H`` the Hessian
    ``(n, n)``, ``g`` the linear term ``(n,)``).

    ``G is None`` means the identity (simple bounds on ``z``). ``lower``/``upper`` hold
    finite values or ``±inf``; ``z = 0`` satisfies them. ``key`` names the level (its
    position in the stack) so that a back-end may keep a workspace per level and warm-start
    it on the next call.
    """

    H: FloatArray
    g: FloatArray
    G: FloatArray | None
    lower: FloatArray
    upper: FloatArray
    key: Hashable = 0

    @property
    def n(self) -> int:
        """Number of variables."""
        return int(self.g.shape[0])

    def objective(self, z: FloatArray) -> float:
        """``½ zᵀHz + gᵀz`` (0 at the always feasible ``z = 0``)."""
        return float(0.5 * (z @ self.H @ z) + self.g @ z)

    def violation(self, z: FloatArray) -> float:
        """Largest violation of ``lower ≤ G z ≤ upper`` (0 when ``z`` is feasible)."""
        Gz = z if self.G is None else self.G @ z
        if not Gz.size:
            return 0.0
        return max(0.0, float(np.maximum(self.lower - Gz, Gz - self.upper).max()))


@dataclass(frozen=True, eq=False)
class LevelResult:
    """A back-end's answer: the minimiser ``z`` (``None`` on failure), whether it is
    ``ok``, a status text ``info`` and the solver's ``iterations``."""

    z: FloatArray | None
    ok: bool
    info: str = ""
    iterations: int = 0


class Backend(ABC):
    """A level-QP solver. Instances may keep per-level workspaces between calls."""

    name: ClassVar[str]
    """Registry name (``"daqp"``, ``"proxsuite"`` …)."""

    exact: ClassVar[bool] = False
    """Whether an answer lies on its active constraints to round-off (an active-set
    method). The cascade polishes the answers of the others
    (:mod:`cbopt.cb.hqp.polish`)."""

    handles_constraints: ClassVar[bool] = True
    """Whether :meth:`solve` accepts constraints. The numpy reference does not: it can only
    run the cascade's closed-form least-squares steps (no bounds, no inequality levels)."""

    @abstractmethod
    def solve(self, qp: LevelQP) -> LevelResult:
        """Solve one level's QP."""

    def reset(self) -> None:  # noqa: B027 - optional hook, empty by default
        """Forget any workspace kept for warm starts."""

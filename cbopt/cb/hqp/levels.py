"""The levels of a lexicographic (strict-priority) least-squares problem.

Notation: ``x ∈ ℝⁿ`` is the decision variable. An :class:`Equality` level asks for
``A x = b`` and, when that cannot hold, minimises ``‖A x − b‖²``; an :class:`Inequality`
level asks for ``lower ≤ C x ≤ upper`` and, when that cannot hold, minimises the squared
violation ``‖max(0, C x − upper, lower − C x)‖²`` (a slack that is as small as possible).
Each level is optimised only over the optimal set of all levels above it.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import cast

import numpy as np
from numpy.typing import ArrayLike

from cbopt.checks import FloatArray, as_array, number
from cbopt.errors import InputError, ShapeError
from cbopt.fields import documented


@documented
@dataclass(frozen=True, eq=False)
class Equality:
    """Level ``minimise ‖A x − b‖²``; ``A`` has shape ``(m, n)``, ``b`` shape ``(m,)``;
    ``name`` labels it in messages."""

    A: FloatArray
    b: FloatArray
    name: str = ""

    def __post_init__(self) -> None:
        label = self.name or "equality level"
        A = as_array(self.A, f"{label}: A", (None, None))
        b = as_array(self.b, f"{label}: b", (A.shape[0],))
        if self.identity and not (
            A.shape[0] == A.shape[1] and np.array_equal(A, np.eye(A.shape[0]))
        ):
            raise InputError(f"{label}: identity=True but A is not the identity matrix")
        object.__setattr__(self, "A", A)
        object.__setattr__(self, "b", b)

    identity: bool = False
    """``A`` is the identity matrix (a posture on every joint): the cascade then skips the
    factorisation (set only when it is true; checked when given to the constructor)."""

    @classmethod
    def trusted(
        cls, A: FloatArray, b: FloatArray, name: str = "", *, identity: bool = False
    ) -> Equality:
        """A level from float64 arrays the caller has already checked (no copy, no
        validation: the per-tick path of :class:`~cbopt.cb.HierarchicalQP`)."""
        level = object.__new__(cls)
        object.__setattr__(level, "A", A)
        object.__setattr__(level, "b", b)
        object.__setattr__(level, "name", name)
        object.__setattr__(level, "identity", identity)
        return level

    @property
    def n(self) -> int:
        """Number of variables (columns of ``A``)."""
        return int(self.A.shape[1])

    def residual(self, x: FloatArray) -> float:
        """``‖A x − b‖``."""
        return float(np.linalg.norm(self.A @ x - self.b))


@dataclass(frozen=True, eq=False)
class Inequality:
    """Level ``lower ≤ C x ≤ upper`` (either side may be ``None`` or ``±inf`` entries);
    ``name`` labels it in messages."""

    C: FloatArray
    upper: FloatArray | None = None
    lower: FloatArray | None = None
    name: str = ""

    def __post_init__(self) -> None:
        label = self.name or "inequality level"
        C = as_array(self.C, f"{label}: C", (None, None))
        p = C.shape[0]
        upper = np.full(p, np.inf) if self.upper is None else _bound(self.upper, label, "upper", p)
        lower = np.full(p, -np.inf) if self.lower is None else _bound(self.lower, label, "lower", p)
        if (lower > upper).any():
            i = int(np.argmax(lower > upper))
            raise InputError(f"{label}: lower[{i}] = {lower[i]} exceeds upper[{i}] = {upper[i]}")
        for field, value in (("C", C), ("upper", upper), ("lower", lower)):
            object.__setattr__(self, field, value)

    @property
    def n(self) -> int:
        """Number of variables (columns of ``C``)."""
        return int(self.C.shape[1])

    def violation(self, x: FloatArray) -> FloatArray:
        """Per-row violation ``max(0, C x − upper, lower − C x)``, shape ``(p,)``."""
        cx = self.C @ x
        # the bounds are arrays once the level is built (__post_init__)
        upper, lower = cast(FloatArray, self.upper), cast(FloatArray, self.lower)
        return np.maximum(np.maximum(cx - upper, lower - cx), 0.0)

    def residual(self, x: FloatArray) -> float:
        """``‖max(0, C x − upper, lower − C x)‖``."""
        return float(np.linalg.norm(self.violation(x)))


Level = Equality | Inequality


def _bound(value: ArrayLike, label: str, side: str, p: int) -> FloatArray:
    arr = as_array(value, f"{label}: {side}", (p,), finite=False)
    if np.isnan(arr).any():
        raise InputError(f"{label}: {side} must not hold NaN (use ±inf for no bound)")
    return arr


def as_level(item: object, index: int) -> Level:
    """``item`` as a level: an :class:`Equality`/:class:`Inequality`, or a pair ``(A, b)``
    read as an equality level."""
    if isinstance(item, Equality | Inequality):
        return item
    if isinstance(item, tuple | list) and len(item) == 2:
        return Equality(item[0], item[1], name=f"level {index}")
    raise InputError(
        f"level {index} must be an Equality, an Inequality or a pair (A, b), "
        f"got {type(item).__name__}"
    )


def _box_side(value: ArrayLike | None, name: str, n: int, missing: float) -> FloatArray:
    """One side of the box as an ``(n,)`` array: ``None`` → ``missing``, a scalar
    broadcast, else a vector of length ``n``."""
    if value is None:
        return np.full(n, missing)
    if np.ndim(value) == 0:
        return np.full(n, number(value, name))
    return as_array(value, name, (n,), finite=False)


def bounds_size(lower: ArrayLike | None, upper: ArrayLike | None) -> int:
    """``n`` read from the bounds when there is no level: the length of a vector bound."""
    for name, value in (("lower", lower), ("upper", upper)):
        if value is not None and np.ndim(value) != 0:
            return int(as_array(value, name, (None,), finite=False).shape[0])
    raise InputError(
        "give at least one level or a vector bound, to know the size of x "
        "(a scalar bound is broadcast to the size the levels give)"
    )


def as_bounds(
    lower: ArrayLike | None, upper: ArrayLike | None, n: int
) -> tuple[FloatArray, FloatArray]:
    """The box ``lower ≤ x ≤ upper`` as two ``(n,)`` arrays (``None`` → ``∓inf``; a
    scalar is broadcast to all ``n`` variables)."""
    lo = _box_side(lower, "lower", n, -np.inf)
    hi = _box_side(upper, "upper", n, np.inf)
    if np.isnan(lo).any() or np.isnan(hi).any():
        raise InputError("bounds must not hold NaN (use ±inf for no bound)")
    if (lo > hi).any():
        i = int(np.argmax(lo > hi))
        raise InputError(f"lower[{i}] = {lo[i]} exceeds upper[{i}] = {hi[i]}: empty box")
    return lo, hi


def check_widths(levels: list[Level], n: int) -> None:
    """Every level must act on the same ``n`` variables."""
    for k, level in enumerate(levels):
        if level.n != n:
            name = level.name or f"level {k}"
            raise ShapeError(f"{name} has {level.n} columns, expected n = {n}")

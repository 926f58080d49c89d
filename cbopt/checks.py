"""Argument checks shared by every module: shapes, finiteness, ranges.

Each check returns the value converted to what the caller works with (a float64 array, a
float) or raises the matching :mod:`cbopt.errors` subclass with a message naming the
argument, what was received and what was expected.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import TypeGuard

import numpy as np
from numpy.typing import ArrayLike, NDArray

from cbopt.errors import InputError, NonFiniteError, ShapeError

FloatArray = NDArray[np.float64]


def as_array(
    value: ArrayLike,
    name: str,
    shape: Sequence[int | None],
    *,
    finite: bool = True,
) -> FloatArray:
    """Return ``value`` as a float64 array of ``shape`` (``None`` matches any length).

    Raises :class:`ShapeError` on a shape mismatch and :class:`NonFiniteError` when
    ``finite`` and the array holds NaN or inf.
    """
    try:
        arr = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise InputError(f"{name} must be numeric array-like, got {type(value).__name__}") from exc
    if arr.ndim != len(shape) or any(
        want is not None and got != want for got, want in zip(arr.shape, shape, strict=True)
    ):
        dims = ["n" if s is None else str(s) for s in shape]
        want = "(" + ", ".join(dims) + ("," if len(dims) == 1 else "") + ")"
        raise ShapeError(f"{name} must have shape {want}, got {arr.shape}")
    if finite and not np.isfinite(arr).all():
        bad = tuple(int(i) for i in np.argwhere(~np.isfinite(arr))[0])
        raise NonFiniteError(f"{name} must be finite, got {arr[bad]} at index {bad}")
    return arr


_F64 = np.dtype(np.float64)
_ndarray = np.ndarray
_isfinite = math.isfinite


def is_ready(value: object, shape: tuple[int, ...]) -> TypeGuard[FloatArray]:
    """Whether ``value`` is already a float64 vector of exactly ``shape`` with finite entries:
    the fast path of the checks, ~0.4 µs for a short vector (a plain-float sum, in which NaN
    and ±inf propagate; an overflow of huge finite values only sends the caller to the full
    check, which then accepts them)."""
    return (
        value.__class__ is _ndarray
        and value.dtype is _F64
        and value.shape == shape
        and _isfinite(sum(value.tolist()))
    )


def as_vector(value: ArrayLike, name: str, size: int, *, finite: bool = True) -> FloatArray:
    """Return ``value`` as a finite float64 vector of length ``size`` (see :func:`as_array`)."""
    if finite and is_ready(value, (size,)):
        return value
    return as_array(value, name, (size,), finite=finite)


def positive(value: float, name: str, *, allow_zero: bool = False) -> float:
    """Return ``value`` as a float, checking it is finite and > 0 (or ≥ 0)."""
    try:
        x = float(value)
    except (TypeError, ValueError) as exc:
        raise InputError(f"{name} must be a number, got {value!r}") from exc
    if not math.isfinite(x) or x < 0 or (x == 0 and not allow_zero):
        bound = "≥ 0" if allow_zero else "> 0"
        raise InputError(f"{name} must be finite and {bound}, got {value!r}")
    return x


def strictly_increasing(t: ArrayLike, name: str = "t") -> FloatArray:
    """Return ``t`` as a finite float64 vector that is strictly increasing."""
    arr = as_array(t, name, (None,))
    if arr.size >= 2:
        steps = np.diff(arr)
        if (steps <= 0).any():
            i = int(np.argmax(steps <= 0))
            raise InputError(
                f"{name} must be strictly increasing; {name}[{i + 1}] = {arr[i + 1]} "
                f"follows {name}[{i}] = {arr[i]}"
            )
    return arr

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

from cbopt import sizes
from cbopt.errors import ArgumentTypeError, InputError, NonFiniteError, ShapeError

FloatArray = NDArray[np.float64]


def as_array(
    value: ArrayLike,
    name: str,
    shape: Sequence[int | None],
    *,
    finite: bool = True,
) -> FloatArray:
    """Return ``value`` as a float64 array of ``shape`` (``None`` matches any length).

    Raises :class:`ShapeError` on a shape mismatch, :class:`NonFiniteError` when ``finite``
    and the array holds NaN or inf, and :class:`ArgumentTypeError` for what is no real
    numeric array (strings, ``None``, complex values — never silently truncated).
    """
    if value is None or isinstance(value, str | bytes | dict):
        raise ArgumentTypeError(f"{name} must be a numeric array-like, got {type(value).__name__}")
    if np.iscomplexobj(value):
        raise ArgumentTypeError(f"{name} must be real, got complex values")
    try:
        arr = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise ArgumentTypeError(
            f"{name} must be a numeric array-like, got {type(value).__name__}"
        ) from exc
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


def rotation_defects(R: FloatArray) -> tuple[float, float, float]:
    """``(diagonal, off, det)`` of a 3 × 3 matrix ``R``: the largest ``|(RᵀR)_ii − 1|``, the
    largest ``|(RᵀR)_ij|`` (``i ≠ j``) and ``det R``, on Python floats (a NaN entry makes
    them NaN, an inf one inf or NaN, so that no bound holds) — a rotation check without
    NumPy's overhead (``numpy.allclose`` and ``numpy.linalg.det`` cost ~50 µs on a 3 × 3
    matrix, a target set every control tick)."""
    (a, b, c), (d, e, f), (g, h, i) = R.tolist()
    diagonal = max(abs(a * a + d * d + g * g - 1.0), abs(b * b + e * e + h * h - 1.0),
                   abs(c * c + f * f + i * i - 1.0))  # fmt: skip
    off = max(abs(a * b + d * e + g * h), abs(a * c + d * f + g * i), abs(b * c + e * f + h * i))
    determinant = a * (e * i - f * h) - b * (d * i - f * g) + c * (d * h - e * g)
    return diagonal, off, determinant


def as_vector(value: ArrayLike, name: str, size: int, *, finite: bool = True) -> FloatArray:
    """Return ``value`` as a finite float64 vector of length ``size`` (see :func:`as_array`)."""
    if finite and is_ready(value, (size,)):
        return value
    return as_array(value, name, (size,), finite=finite)


def number(value: object, name: str) -> float:
    """``value`` as a float: a real number (a bool, a string, ``None``, a complex number
    or an array is an :class:`ArgumentTypeError` naming ``name``)."""
    if value.__class__ is float:  # the common case, a plain float: nothing to check
        return value
    if value is None or isinstance(value, bool | str | bytes | complex | np.complexfloating):
        raise ArgumentTypeError(f"{name} must be a real number, got {value!r}")
    if isinstance(value, np.ndarray) and np.iscomplexobj(value):
        raise ArgumentTypeError(f"{name} must be a real number, got complex values")
    if isinstance(value, np.ndarray) and value.ndim:
        raise ArgumentTypeError(f"{name} must be a number, got an array of shape {value.shape}")
    try:
        return float(value)  # type: ignore[arg-type]  # anything float() takes
    except (TypeError, ValueError) as exc:
        raise ArgumentTypeError(f"{name} must be a real number, got {value!r}") from exc


def name_of(value: object, name: str) -> str:
    """``value`` if it is a string (a frame, joint, group or problem name), else an
    :class:`ArgumentTypeError` naming ``name``."""
    if not isinstance(value, str):
        raise ArgumentTypeError(f"{name} must be a name (str), got {type(value).__name__}")
    return value


def instance_of(value: object, kind: type | tuple[type, ...], name: str) -> None:
    """An :class:`ArgumentTypeError` naming ``name`` unless ``value`` is a ``kind``."""
    if not isinstance(value, kind):
        wanted = kind.__name__ if isinstance(kind, type) else " or ".join(k.__name__ for k in kind)
        raise ArgumentTypeError(f"{name} must be {wanted}, got {type(value).__name__}")


def seed_of(value: object, name: str = "seed") -> int | None:
    """A random seed: ``None`` or a non-negative integer (an :class:`ArgumentTypeError`
    for anything else, e.g. a string)."""
    if value is None:
        return None
    if isinstance(value, bool) or not isinstance(value, int | np.integer) or value < 0:
        raise ArgumentTypeError(f"{name} must be None or an integer ≥ 0, got {value!r}")
    return int(value)


def count(value: object, name: str, minimum: int = 1, limit: str | None = None) -> int:
    """``value`` as an int ≥ ``minimum`` (a number of DOF, Gaussians, samples …): a
    non-integer is an :class:`ArgumentTypeError`, a smaller one an :class:`InputError`, and
    one above ``cbopt.sizes.<limit>`` (when ``limit`` names one) a
    :class:`~cbopt.errors.SizeLimitError`, all naming ``name``."""
    if isinstance(value, bool) or not isinstance(value, int | np.integer):
        raise ArgumentTypeError(f"{name} must be an integer, got {value!r}")
    if value < minimum:
        raise InputError(f"{name} must be an integer ≥ {minimum}, got {value!r}")
    if limit is not None:
        sizes.check_count(int(value), limit, name)
    return int(value)


def flags(owner: object, names: tuple[str, ...], prefix: str = "") -> None:
    """An :class:`InputError` unless each attribute ``names`` of ``owner`` is a bool (a
    truthy string or number would be taken silently otherwise); ``prefix`` names the
    owner in the message (e.g. ``"EnergySettings."``)."""
    for name in names:
        value = getattr(owner, name)
        if not isinstance(value, bool):
            raise InputError(f"{prefix}{name} must be True or False, got {value!r}")


def positive(value: float, name: str, *, allow_zero: bool = False) -> float:
    """Return ``value`` as a float, checking it is finite and > 0 (or ≥ 0)."""
    x = number(value, name)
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

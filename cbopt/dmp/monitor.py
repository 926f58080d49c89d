r"""The error monitor of the study report (§4.1): is the movement blocked?

At every step ``t`` the measured state ``x_t`` is compared with the desired state ``x'_t``
and the error ``e_t = |x_t − x'_t|`` is kept for the last ``k + 1`` steps (``e_{t−k} …
e_t``: the report's "history of the k last errors" and the current one). An obstacle is
inferred when, in the report's words, the error rose by more than ``ε`` over those ``k``
steps *and* never fell in between::

    e_t − e_{t−k} > ε    and    e_{t−k} ≤ e_{t−k+1} ≤ … ≤ e_t                     (§4.1)

Two ways to measure the error (:attr:`ErrorMonitor.mode`):

- ``"norm"`` (the default): ``e_t = ‖x_t − x'_t‖₂``, one number per step. A blocked limb
  stops all its joints at once, so the norm rises with every one of them, and tracking
  noise on single joints rarely keeps the norm rising for ``k`` steps; it is also the
  cheaper test (one dot product per step).
- ``"per_dof"``: ``e_{t,j} = |x_{t,j} − x'_{t,j}|`` and the test per DOF ``j``; it fires
  when any DOF passes it (:attr:`ErrorMonitor.triggered` says which). It sees a single
  blocked joint whose error the norm would dilute.

"Non-decreasing over the window" is a run-length count: each step whose error is not
below the previous one lengthens the run, any fall resets it to 0, and the window is
non-decreasing exactly when the run is at least ``k`` long. A :attr:`~ErrorMonitor.tolerance`
``δ ≥ 0`` lets a step fall by at most ``δ`` and still count (``e_{i+1} ≥ e_i − δ``): the
resolution below which two errors are the same (round-off in the desired state, an
encoder's quantum). ``δ = 0``, the default, is the report's test exactly.
"""

from __future__ import annotations

import math
from collections import deque
from typing import Protocol

import numpy as np
from numpy.typing import ArrayLike, NDArray

from cbopt.checks import FloatArray, as_array, positive
from cbopt.errors import InputError, NonFiniteError, ShapeError

MODES = ("norm", "per_dof")

_ndarray = np.ndarray
_F64 = np.dtype(np.float64)
_isfinite = math.isfinite
_sqrt = math.sqrt
_dot = np.dot


class ErrorMonitor:
    """The report's blocked-movement test over the last ``k`` steps (module docstring).

    Parameters
    ----------
    k
        Steps between the compared errors ``e_{t−k}`` and ``e_t`` (an integer ≥ 1).
    epsilon
        The threshold ``ε`` on the rise ``e_t − e_{t−k}`` (rad for joint states; ≥ 0).
    mode
        ``"norm"`` (default) or ``"per_dof"``.
    tolerance
        ``δ``: a fall of at most this much between steps still counts as non-decreasing
        (module docstring; ≥ 0, default 0).
    n_dof
        Size of the states; ``None`` takes it from the first :meth:`update`.
    """

    def __init__(
        self,
        k: int,
        epsilon: float,
        *,
        mode: str = "norm",
        tolerance: float = 0.0,
        n_dof: int | None = None,
    ) -> None:
        if isinstance(k, bool) or not isinstance(k, int | np.integer) or k < 1:
            raise InputError(f"k must be an integer ≥ 1 (steps of history), got {k!r}")
        self.k = int(k)
        self.epsilon = positive(epsilon, "epsilon", allow_zero=True)
        self.tolerance = positive(tolerance, "tolerance", allow_zero=True)
        if mode not in MODES:
            raise InputError(f"mode must be one of {MODES}, got {mode!r}")
        self.mode = mode
        self._per_dof = mode == "per_dof"
        if n_dof is not None and (
            isinstance(n_dof, bool) or not isinstance(n_dof, int | np.integer) or n_dof < 1
        ):
            raise InputError(f"n_dof must be an integer ≥ 1 or None, got {n_dof!r}")
        self._n_dof = None if n_dof is None else int(n_dof)
        self._shape: tuple[int, ...] | None = None if n_dof is None else (int(n_dof),)
        self.reset()

    # ------------------------------------------------------------------ state
    def reset(self) -> None:
        """Forget the history (e.g. after a recovery: the errors before it say nothing
        about the movement after it)."""
        self.increase: float | FloatArray = math.nan
        """The last rise ``e_t − e_{t−k}`` (per DOF in ``"per_dof"`` mode; NaN until
        ``k + 1`` errors were seen)."""
        self.triggered: NDArray[np.bool_] | None = None
        """``"per_dof"`` mode: which DOF passed the test at the last update."""
        self.detected = False
        """Whether the last update detected a blocked movement."""
        self._ring: deque = deque(maxlen=self.k + 1)  # the last k + 1 errors, newest last
        self._reset_counters(self._n_dof or 0)

    def _reset_counters(self, n_dof: int) -> None:
        """The run length of non-decreasing errors and the last error (less ``δ``): per DOF
        in ``"per_dof"`` mode (sized again by the first update when ``n_dof`` is unset)."""
        if self._per_dof:
            self._run: int | NDArray[np.int64] = np.zeros(n_dof, dtype=np.int64)
            self._previous: float | FloatArray = np.full(n_dof, np.inf)
        else:
            self._run, self._previous = 0, math.inf

    def _set_size(self, n_dof: int) -> None:
        self._n_dof, self._shape = n_dof, (n_dof,)
        self._reset_counters(n_dof)

    @property
    def n_dof(self) -> int | None:
        """Size of the monitored states (``None`` before the first update)."""
        return self._n_dof

    @property
    def errors(self) -> FloatArray:
        """The kept errors, oldest first: shape ``(m,)`` (``"norm"``) or ``(m, n_dof)``
        (``"per_dof"``), ``m = min(updates since the reset, k + 1)``; a copy."""
        if not self._ring:
            return np.zeros((0,) if self.mode == "norm" else (0, self._n_dof or 0))
        return np.array(self._ring, dtype=np.float64)

    # ------------------------------------------------------------------ the test
    def update(self, x: ArrayLike, x_desired: ArrayLike) -> bool:
        """Add the error of the measured state ``x`` against the desired ``x_desired``
        (both ``(n_dof,)``) and return whether the movement is blocked (module docstring).

        Raises :class:`~cbopt.errors.ShapeError` if the shapes differ from each other or
        from earlier updates and :class:`~cbopt.errors.NonFiniteError` for NaN or inf.
        """
        shape = self._shape
        if not (
            x.__class__ is _ndarray
            and x_desired.__class__ is _ndarray
            and x.dtype is _F64
            and x_desired.dtype is _F64
            and x.shape == shape
            and x_desired.shape == shape
        ):
            x, x_desired = self._checked(x, x_desired)
        return self.update_difference(x - x_desired)

    def update_difference(self, d: FloatArray) -> bool:
        """:meth:`update` with the difference ``d = x − x'`` ``(n_dof,)`` already formed
        (a caller that builds the desired state from parts saves a vector operation)."""
        if not (d.__class__ is _ndarray and d.dtype is _F64 and d.shape == self._shape):
            d = self._checked(d, d)[0]
        if self._per_dof:
            return self._update_per_dof(d)
        return self.update_norm(_sqrt(d.dot(d)))

    def update_norm(self, e: float) -> bool:
        """``"norm"`` mode: the test on an error ``e = ‖x − x'‖`` already measured (a
        caller that formed the difference itself skips the array checks: the tick's hot
        path)."""
        if self._per_dof:
            raise InputError("update_norm is the norm mode's test; per_dof needs the difference")
        if not _isfinite(e):
            raise NonFiniteError(f"the error ‖x − x'‖ must be finite (finite x, x'), got {e}")
        run: int  # the run length: ``_run`` is an int in norm mode, an array only per DOF
        run = self._run = self._run + 1 if e >= self._previous else 0  # type: ignore[assignment]  # int here
        self._previous = e - self.tolerance
        ring = self._ring
        ring.append(e)
        if len(ring) <= self.k:
            self.detected = False
            return False
        rise = self.increase = e - ring[0]  # e_t − e_{t−k}
        detected = self.detected = run >= self.k and rise > self.epsilon
        return detected

    def _checked(self, x: ArrayLike, x_desired: ArrayLike) -> tuple[FloatArray, FloatArray]:
        """The slow path of :meth:`update`: convert, check the shapes, allocate on the
        first update."""
        x = as_array(x, "x", (None,), finite=False)
        x_desired = as_array(x_desired, "x_desired", (None,), finite=False)
        if x.shape != x_desired.shape:
            raise ShapeError(
                f"x and x_desired must have the same shape, got {x.shape} and {x_desired.shape}"
            )
        if self._shape is not None and x.shape != self._shape:
            raise ShapeError(f"x and x_desired must have shape {self._shape}, got {x.shape}")
        if x.size < 1:
            raise ShapeError("x must hold at least one DOF, got shape (0,)")
        if self._shape is None:
            self._set_size(x.size)
        return x, x_desired

    def _update_per_dof(self, d: FloatArray) -> bool:
        e = np.abs(d)
        if not np.isfinite(e).all():
            raise NonFiniteError(f"x and x_desired must be finite, got the difference {d}")
        rising = e >= self._previous
        self._run = (self._run + 1) * rising
        self._previous = e - self.tolerance
        k, ring = self.k, self._ring
        ring.append(e)
        if len(ring) <= k:
            self.detected = False
            return False
        rise = e - ring[0]
        self.increase = rise
        self.triggered = (self._run >= k) & (rise > self.epsilon)
        self.detected = bool(self.triggered.any())
        return self.detected

    def __repr__(self) -> str:
        return (
            f"ErrorMonitor(k={self.k}, epsilon={self.epsilon:g}, mode={self.mode!r}, "
            f"tolerance={self.tolerance:g})"
        )


class PerTick(Protocol):
    """Values of some columns per movement tick (a
    :class:`~cbopt.dmp.supervisor.NominalOffset`): ``n_dof`` columns, looked up per tick."""

    @property
    def n_dof(self) -> int: ...

    def per_tick(self, dt: float) -> tuple[FloatArray, ...]: ...


class ForceBound:
    """A contact-force bound per link, the companion of :class:`ErrorMonitor`: a link
    pressed harder than its bound is blocked at once, without waiting ``k`` steps for the
    position error to rise (the report's test, the default, sees a blocked limb only once
    the tracking error has grown; meanwhile the contact force is unbounded).

    ``limit`` is one bound (N) for every link of ``links``, or a mapping link → bound
    (``links`` then default to its keys). The test on link ``l`` at movement tick ``i`` is

        |f_l| − n_l(i) > limit_l      for ``window`` consecutive ticks

    with ``f_l`` the world-frame contact force on the link (the simulator's
    :class:`~cbopt.sim.Sensors` ``contact_forces``; a missing link reads zero) and ``n_l`` the
    force an unobstructed execution felt there at the same movement tick (``nominal``, a
    :class:`~cbopt.dmp.supervisor.NominalOffset` of one column per link, e.g.
    :func:`cbopt.execution.nominal_forces`; default 0): a hand that squeezes a box by
    design is not blocked by it, one that presses on anything else is. ``window`` ticks
    (≥ 1) ignore a rigid impact, whose force spikes for a single step.
    """

    def __init__(
        self,
        limit: float | dict[str, float],
        links: tuple[str, ...] | list[str] | None = None,
        *,
        window: int = 1,
        nominal: PerTick | None = None,
    ) -> None:
        if isinstance(limit, dict):
            links = tuple(limit) if links is None else tuple(links)
            bounds = {link: positive(limit[link], f"force limit of {link!r}") for link in links}
        else:
            if not links:
                raise InputError("a single force limit needs the links it bounds")
            value = positive(limit, "force limit")
            bounds = dict.fromkeys(tuple(links), value)
        if not bounds or any(not isinstance(link, str) for link in bounds):
            raise InputError(f"force bound links must be link names, got {list(bounds)}")
        if not isinstance(window, int | np.integer) or window < 1:
            raise InputError(f"window must be an integer ≥ 1, got {window!r}")
        if nominal is not None and getattr(nominal, "n_dof", None) != len(bounds):
            raise ShapeError(
                f"the nominal forces have {getattr(nominal, 'n_dof', None)} columns, the bound "
                f"{len(bounds)} links"
            )
        self.limits = bounds
        self.window = int(window)
        self.nominal = nominal

    @property
    def links(self) -> tuple[str, ...]:
        return tuple(self.limits)

    def __repr__(self) -> str:
        nominal = ", nominal" if self.nominal is not None else ""
        return f"ForceBound({self.limits}, window={self.window}{nominal})"

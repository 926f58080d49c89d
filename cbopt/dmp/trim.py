"""Cutting the quiescent segments out of a demonstration before a DMP learns it.

A Control Basis program waits at every convergence before the next controller starts, so
its recorded demonstration holds stretches where the arm barely moves. A DMP learns time
along with shape, so it would reproduce those pauses too (and spend Gaussians on them):
:func:`trim_quiescent` shortens each such stretch and re-times the rest so the motion stays
continuous. Typical use::

    cut = trim_quiescent(demo.t, demo.q, v=demo.v)
    dmp = DMP(n_dof).fit(cut.t, cut.x, xd=demo.v[cut.index], xdd=demo.a[cut.index])
    t_subgoal = cut.map_time(event.t)   # an event of the original demonstration

The DMP's own rest tail (``fit(..., rest_tail=…)``) already stands in for a pause at the
goal, so the trailing pause can go entirely.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from cbopt.checks import FloatArray, as_array, positive, strictly_increasing
from cbopt.errors import InputError


@dataclass(frozen=True, eq=False)
class TrimResult:
    """A demonstration with its quiescent segments shortened.

    ``t`` (strictly increasing, starting at the original time of the first kept sample)
    and ``x`` are the kept samples, ``index`` their indices in the original arrays (use it
    to pick velocities, accelerations or any other per-sample signal), ``removed`` the
    ``(start, end)`` original times of every interval that was cut out, ``original_t`` the
    demonstration's own time grid.
    """

    t: FloatArray
    x: FloatArray
    index: NDArray[np.intp]
    removed: tuple[tuple[float, float], ...]
    original_t: FloatArray

    def map_time(self, t: ArrayLike) -> FloatArray:
        """Original times (e.g. of events) → times on the trimmed clock; a time inside a
        removed interval lands between the kept samples on either side of it."""
        return np.interp(np.asarray(t, dtype=np.float64), self.original_t[self.index], self.t)


def _runs(mask: NDArray[np.bool_]) -> list[tuple[int, int]]:
    """``(first, last)`` inclusive index pairs of the runs of ``True`` in ``mask``."""
    edges = np.diff(np.concatenate([[0], mask.view(np.int8), [0]]))
    starts = np.flatnonzero(edges == 1)
    ends = np.flatnonzero(edges == -1) - 1
    return list(zip(starts.tolist(), ends.tolist(), strict=True))


def _demonstration(
    t: ArrayLike, x: ArrayLike, v: ArrayLike | None
) -> tuple[FloatArray, FloatArray, FloatArray]:
    """``(t, x, ẋ)`` checked: strictly increasing ``t``, ``x`` of shape ``(n, n_dof)``
    with n ≥ 3, ``ẋ`` given or by finite differences."""
    t = strictly_increasing(t, "t")
    n = t.size
    x = as_array(x, "x", (n, None))
    if n < 3:
        raise InputError(f"a demonstration needs at least 3 samples, got {n}")
    xd = np.gradient(x, t, axis=0, edge_order=2) if v is None else as_array(v, "v", x.shape)
    return t, x, xd


def trim_quiescent(
    t: ArrayLike,
    x: ArrayLike,
    *,
    v: ArrayLike | None = None,
    speed_tol: float = 1e-3,
    min_duration: float = 0.05,
    keep: float = 0.0,
) -> TrimResult:
    """Shorten every stretch of the demonstration ``x(t)`` (shape ``(n, n_dof)``) where
    all DOF move slower than ``speed_tol`` (rad/s, on ``max_j |ẋ_j|``) for at least
    ``min_duration`` seconds, to ``keep`` seconds.

    Velocities come from ``v`` when given, else from finite differences. A pause inside
    the motion keeps its first ``keep`` seconds and its last sample; a leading pause its
    last ``keep`` seconds; a trailing pause its first ``keep`` seconds. Each cut is closed
    with one median sampling step, so the kept samples stay evenly timed across it; the
    positions on either side of a cut differ by at most ``speed_tol`` times the pause.
    """
    t, x, xd = _demonstration(t, x, v)
    n = t.size
    speed_tol = positive(speed_tol, "speed_tol")
    min_duration = positive(min_duration, "min_duration")
    keep = positive(keep, "keep", allow_zero=True)
    quiet = np.abs(xd).max(axis=1) < speed_tol

    kept = np.ones(n, dtype=bool)
    removed = []
    for first, last in _runs(quiet):
        if t[last] - t[first] < min_duration:
            continue
        if first == 0 and last == n - 1:
            raise InputError(
                f"the whole demonstration is quiescent (all speeds < speed_tol={speed_tol})"
            )
        seg = slice(first, last + 1)
        if first == 0:  # leading pause: keep its last `keep` seconds
            drop = t[seg] < t[last] - keep
        elif last == n - 1:  # trailing pause: keep its first `keep` seconds
            drop = t[seg] > t[first] + keep
        else:  # pause inside the motion: keep the first `keep` seconds and the last sample
            drop = t[seg] > t[first] + keep
            drop[-1] = False
        if drop.any():
            kept[seg] &= ~drop
            dropped = np.flatnonzero(drop) + first
            removed.append((float(t[dropped[0]]), float(t[dropped[-1]])))

    index = np.flatnonzero(kept)
    steps = np.diff(t[index])
    gaps = np.diff(index) > 1
    steps[gaps] = float(np.median(np.diff(t)))
    new_t = t[index[0]] + np.concatenate([[0.0], np.cumsum(steps)])
    return TrimResult(new_t, x[index], index, tuple(removed), t)


def compress_slow(
    t: ArrayLike,
    x: ArrayLike,
    *,
    v: ArrayLike | None = None,
    speed_floor: float,
    max_speedup: float = 4.0,
) -> TrimResult:
    """Re-time a demonstration so that it never moves slower than ``speed_floor`` (rad/s,
    on ``max_j |ẋ_j|``) unless that would speed it up by more than ``max_speedup``: the
    same path, with the slow approach tails of a Control Basis demonstration — each
    controller converging exponentially before the next may start — played faster.

    Each sample interval ``Δt_k`` becomes ``Δt_k / r_k`` with ``r_k = clip(speed_floor /
    speed_k, 1, max_speedup)`` (``speed_k`` the mean of the interval's two end speeds), so
    positions are kept exactly and time stays strictly increasing. Returns a
    :class:`TrimResult` with every sample kept (``removed`` empty; :meth:`~TrimResult.map_time`
    maps event times onto the new clock).
    """
    t, x, xd = _demonstration(t, x, v)
    n = t.size
    speed_floor = positive(speed_floor, "speed_floor")
    max_speedup = positive(max_speedup, "max_speedup")
    if max_speedup < 1.0:
        raise InputError(f"max_speedup must be ≥ 1 (1 keeps the timing), got {max_speedup}")
    speed = np.abs(xd).max(axis=1)
    interval_speed = 0.5 * (speed[1:] + speed[:-1])
    with np.errstate(divide="ignore"):
        rate = np.clip(speed_floor / interval_speed, 1.0, max_speedup)
    new_t = t[0] + np.concatenate([[0.0], np.cumsum(np.diff(t) / rate)])
    return TrimResult(new_t, x.copy(), np.arange(n), (), t)

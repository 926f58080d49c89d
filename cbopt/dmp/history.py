"""The online state of a DMP and the bounded history of its past states.

Every online step (and every reset, phase change or restore) leaves the DMP in a new
:class:`DMPState`; :class:`History` keeps the last ``capacity`` of them (a bounded deque) so
that "the state ``k`` steps ago" can be read back and restored bit for bit (the error
recovery of the study report runs the phase back to where it was ``k`` steps earlier).
"""

from __future__ import annotations

from collections import deque
from typing import NamedTuple

import numpy as np

from cbopt.checks import FloatArray
from cbopt.errors import InputError

#: Default number of states kept (the current one included): 1000 steps, i.e. one second
#: at a 1 kHz control rate, ~0.4 MB for 7 DOF.
DEFAULT_HISTORY_LENGTH = 1000


class DMPState(NamedTuple):
    """The DMP at one instant of an online run.

    ``t`` is the run's clock (s since :meth:`~cbopt.dmp.DMP.start`, the sum of the step
    lengths), ``s`` the phase, ``x`` the position and ``v`` the velocity ``ẋ`` along the
    movement (rad/s at phase rate 1), both of shape ``(n_dof,)`` and read-only (the
    history shares them).
    """

    t: float
    s: float
    x: FloatArray
    v: FloatArray


class History:
    """The last ``capacity`` states of a run, newest last; the newest is the current state.

    Each entry is ``(t, s, xva, parity)``: ``xva`` is the read-only ``(3, n_dof)`` stack of
    ``x``, ``ẋ`` and ``ẍ`` a step produced (kept by reference, never copied) and ``parity``
    the run's internal buffer layout at that state, which :meth:`cbopt.dmp.online.DMPRun.restore`
    needs to continue bit for bit.
    """

    def __init__(self, capacity: int) -> None:
        if not isinstance(capacity, int | np.integer) or capacity < 1:
            raise InputError(f"history_length must be an integer ≥ 1, got {capacity!r}")
        self._entries: deque[tuple[float, float, FloatArray, int]] = deque(maxlen=int(capacity))
        self.push = self._entries.append  # push((t, s, xva, parity)): the per-step hot path

    @property
    def capacity(self) -> int:
        """The most states kept."""
        return int(self._entries.maxlen or 0)

    def __len__(self) -> int:
        return len(self._entries)

    def entry(self, k: int = 0) -> tuple[float, float, FloatArray, int]:
        """The raw entry ``k`` steps before the current one (``k = 0``: the current)."""
        if not isinstance(k, int | np.integer) or not 0 <= k < len(self._entries):
            raise InputError(
                f"k must be an integer in [0, {len(self._entries) - 1}] (the history holds "
                f"{len(self._entries)} of at most {self.capacity} states), got {k!r}"
            )
        return self._entries[-1 - int(k)]

    def state(self, k: int = 0) -> DMPState:
        """The state ``k`` steps before the current one (``k = 0``: the current state)."""
        t, s, xva, _ = self.entry(k)
        return DMPState(t, s, xva[0], xva[1])

    def drop(self, k: int) -> None:
        """Forget the ``k`` newest states, so that the one ``k`` steps back becomes current
        (at least one state always stays)."""
        self.entry(k)  # validates 0 ≤ k < len
        for _ in range(int(k)):
            self._entries.pop()

    def states(self) -> tuple[DMPState, ...]:
        """All kept states, oldest first."""
        return tuple(DMPState(t, s, xva[0], xva[1]) for t, s, xva, _ in self._entries)

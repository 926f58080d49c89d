"""The limit protocol of the hierarchical QP: constraints kept above every level.

A :class:`Limit` says, at one control tick, what the command ``x`` — the joint velocity
``v`` held for ``dt`` (velocity level) or the joint acceleration ``a`` (acceleration
level), shape ``(nv,)`` — must satisfy, as one of

- :class:`Box`: ``lower ≤ x ≤ upper`` per DOF (``±inf`` where it says nothing). The boxes
  of a hierarchical QP's limits are merged in their order, each clipped into the
  intersection of those before it (:func:`merge_boxes`): where two conflict the earlier
  one holds and the later is met as closely as it can be (a joint beyond its position
  limit returns at the speed the velocity limit allows). The merged box is a hard bound
  of every level of the cascade;
- :class:`Rows`: ``lower ≤ C x ≤ upper`` (``C`` of shape ``(m, nv)``), solved as the first
  levels of the hierarchy, in order: exactly held when it can be, and then every level
  below is optimised within it; its least violation when it cannot;
- ``None``: nothing at this level.

A new limit implements :meth:`Limit.velocity` and/or :meth:`Limit.acceleration` (each
``(state, dt) → Box | Rows | None``, ``state`` the tick's
:class:`~cbopt.cb.state.ControlState`), documented with its inequality, and
:meth:`Limit.violation` where it keeps something of the configuration (a joint
position, a distance).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import NamedTuple

import numpy as np

from cbopt.cb.state import ControlState
from cbopt.checks import FloatArray


class Box(NamedTuple):
    """``lower ≤ x ≤ upper``, each ``(nv,)``."""

    lower: FloatArray
    upper: FloatArray


class Rows(NamedTuple):
    """``lower ≤ C x ≤ upper``: ``C`` ``(m, nv)``, ``lower`` and ``upper`` ``(m,)``."""

    C: FloatArray
    lower: FloatArray
    upper: FloatArray


class Limit:
    """A constraint of the hierarchical QP (module docstring). Subclasses override the
    level(s) they constrain; ``name`` labels it in solutions and messages."""

    name: str = "limit"

    def velocity(self, state: ControlState, dt: float) -> Box | Rows | None:
        """The constraint on the joint velocity ``v`` held for ``dt`` (``None``: none)."""
        return None

    def acceleration(self, state: ControlState, dt: float) -> Box | Rows | None:
        """The constraint on the joint acceleration ``a`` over ``dt`` (``None``: none)."""
        return None

    def violation(self, state: ControlState) -> float:
        """How far ``state`` is outside what this limit keeps (its own units: rad, m;
        ``0.0`` when it holds). A solver whose steps are long for the limit's
        linearisation (:func:`~cbopt.cb.inverse_kinematics`, one second a step by default)
        puts it above every goal: a step may not increase it. ``0.0`` unless a limit says
        otherwise (a bound on the command alone, as a speed limit, has none)."""
        return 0.0

    def __repr__(self) -> str:
        return f"{type(self).__name__}({self.name!r})"


def merge_boxes(boxes: Sequence[Box], n: int) -> Box:
    """The boxes merged in order (module docstring): each clipped into the intersection
    of those before it, so the result is never empty and an earlier box always holds."""
    if not boxes:
        return Box(np.full(n, -np.inf), np.full(n, np.inf))
    lower = boxes[0].lower  # the first box clipped into ℝⁿ: itself
    upper = np.maximum(boxes[0].upper, lower)
    for box in boxes[1:]:  # np.minimum/np.maximum: np.clip's Python wrapper costs more
        lo = np.minimum(np.maximum(box.lower, lower), upper)
        hi = np.minimum(np.maximum(box.upper, lower), upper)
        lower, upper = lo, np.maximum(hi, lo)
    return Box(lower, upper)

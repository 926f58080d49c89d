"""Time-indexed records shared by the simulator, the controllers and the DMPs.

A :class:`Trajectory` holds samples of positions ``q`` (shape ``(n_steps, n_q)``),
velocities ``v`` and accelerations ``a`` (shape ``(n_steps, n_v)``) at strictly increasing
times ``t`` (shape ``(n_steps,)``), plus the :class:`Event` list of what happened during the
run. For a robot ``n_q`` may exceed ``n_v`` (a continuous joint is stored as cos/sin); for a
DMP both are the number of DOF and ``x`` is the DMP's name for ``q``. Subclasses add the
signals of their producer (torques, contact forces, the phase …).
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from cbopt.checks import FloatArray, as_array, positive, strictly_increasing
from cbopt.errors import ShapeError
from cbopt.sampling import is_uniform, spline_derivatives


@dataclass(frozen=True)
class Event:
    """Something that happened at time ``t`` during a run.

    ``kind`` says what (``"start"``, ``"converged"``, ``"timeout"``, ``"obstacle_removed"``,
    ``"detected"`` …), ``source`` who emitted it (a controller, an obstacle, a monitor) and
    ``data`` carries details (JSON-safe values).
    """

    t: float
    kind: str
    source: str
    data: Mapping[str, Any] = field(default_factory=dict)


@dataclass(frozen=True, eq=False)
class Trajectory:
    """Samples ``q(t), v(t), a(t)`` of a motion, time along axis 0 (SI units): ``t``
    ``(n_steps,)`` strictly increasing (s), ``q`` ``(n_steps, nq)``, ``v`` and ``a``
    ``(n_steps, nv)``, and the ``events`` of the run (:class:`Event`, in time order)."""

    t: FloatArray
    q: FloatArray
    v: FloatArray
    a: FloatArray
    events: tuple[Event, ...] = ()

    def __post_init__(self) -> None:
        t = strictly_increasing(self.t, "t")
        n = t.size
        q = as_array(self.q, "q", (n, None))
        v = as_array(self.v, "v", (n, None))
        a = as_array(self.a, "a", (n, v.shape[1]))
        if q.shape[1] < v.shape[1]:
            raise ShapeError(f"q has {q.shape[1]} columns, fewer than v's {v.shape[1]}")
        for name, arr in (("t", t), ("q", q), ("v", v), ("a", a)):
            object.__setattr__(self, name, arr)
        object.__setattr__(self, "events", tuple(self.events))

    @classmethod
    def from_positions(
        cls, t: ArrayLike, q: ArrayLike, events: tuple[Event, ...] = ()
    ) -> Trajectory:
        """Build a trajectory from positions only: ``v`` and ``a`` by second-order finite
        differences on a uniform grid ``t`` (``numpy.gradient``), and on an uneven one as
        the derivatives of the cubic spline through the positions
        (:func:`cbopt.sampling.spline_derivatives`), which stay consistent with them."""
        t = strictly_increasing(t, "t")
        q = as_array(q, "q", (t.size, None))
        if t.size < 3:
            raise ShapeError(f"need at least 3 samples to differentiate, got {t.size}")
        if not is_uniform(t):
            v, a = spline_derivatives(t, q)
            return cls(t=t, q=q, v=v, a=a, events=events)
        v = np.gradient(q, t, axis=0, edge_order=2)
        a = np.gradient(v, t, axis=0, edge_order=2)
        return cls(t=t, q=q, v=v, a=a, events=events)

    @property
    def x(self) -> FloatArray:
        """The positions under the DMP name ``x`` (same array as ``q``)."""
        return self.q

    @property
    def n_steps(self) -> int:
        """Number of samples."""
        return int(self.t.size)

    @property
    def n_dof(self) -> int:
        """Number of velocity DOF (columns of ``v``)."""
        return int(self.v.shape[1])

    @property
    def duration(self) -> float:
        """``t[-1] - t[0]`` in seconds."""
        return float(self.t[-1] - self.t[0])

    def events_of(self, kind: str) -> list[Event]:
        """The events of one kind, in time order."""
        return [e for e in self.events if e.kind == kind]

    def integrated_squared_jerk(self) -> float:
        """Smoothness cost ``∫ Σ_j (d³q_j/dt³)² dt`` (rad²/s⁵ for joints; lower is smoother;
        Flash & Hogan 1985): the jerk is ``ȧ`` by second-order finite differences of the
        recorded accelerations, the integral by the trapezoid rule over the samples."""
        if self.n_steps < 3:
            raise ShapeError(f"need at least 3 samples for a jerk, got {self.n_steps}")
        jerk = np.gradient(self.a, self.t, axis=0, edge_order=2)
        return float(np.trapezoid(np.einsum("ij,ij->i", jerk, jerk), self.t))

    def settling_time(self, goal: ArrayLike, tolerance: float) -> float | None:
        """Time since ``t[0]`` from which every coordinate of ``q`` stays within
        ``tolerance`` of ``goal`` (shape ``(n_q,)``) to the end of the record, or ``None``
        if the last sample is not within it (coordinates compared as they are stored)."""
        goal = as_array(goal, "goal", (self.q.shape[1],))
        tolerance = positive(tolerance, "tolerance")
        outside = np.flatnonzero(np.abs(self.q - goal).max(axis=1) > tolerance)
        if outside.size == 0:
            return 0.0
        if outside[-1] == self.n_steps - 1:
            return None
        return float(self.t[outside[-1] + 1] - self.t[0])

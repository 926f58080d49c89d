"""One online run of a Cartesian DMP: a :class:`~cbopt.dmp.DMPRun` of the coordinates
``z = (p, e)`` read out as poses (:mod:`cbopt.dmp.pose`).

Everything a joint run does, this one does in ``z``: the phase read, set, slowed and run
backwards (``rate < 0`` retraces the pose path), couplings, and :meth:`restore` back to the
state ``k`` steps earlier bit for bit — the pose is a fixed function of ``z``, so it is
restored bit for bit too.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike

from cbopt.checks import FloatArray, as_vector
from cbopt.dmp import quaternion as quat
from cbopt.dmp.coupling import Coupling
from cbopt.dmp.history import DMPState
from cbopt.dmp.online import DMPRun
from cbopt.dmp.pose import PoseStep, errors_of, orientation_of, pose_step


class CartesianDMPRun:
    """An online run of a :class:`~cbopt.dmp.CartesianDMP` (:meth:`CartesianDMP.start`):
    :attr:`run` is the :class:`~cbopt.dmp.DMPRun` of its coordinates ``z = (p, e)``,
    :attr:`goal_orientation` the quaternion ``e`` is measured against."""

    def __init__(self, run: DMPRun, goal_orientation: FloatArray) -> None:
        self.run = run
        self._goal_q = goal_orientation.copy()

    # ------------------------------------------------------------------ reading
    @property
    def goal(self) -> FloatArray:
        """The goal position (m)."""
        return self.run.goal[:3]

    @property
    def goal_orientation(self) -> FloatArray:
        """The goal orientation (a copy)."""
        return self._goal_q.copy()

    @property
    def tau(self) -> float:
        """The time scale (s)."""
        return self.run.tau

    @property
    def t(self) -> float:
        """Wall time since the start (s)."""
        return self.run.t

    @property
    def movement_time(self) -> float:
        """The movement's own clock (s, :attr:`cbopt.dmp.DMPRun.movement_time`)."""
        return self.run.movement_time

    @property
    def s(self) -> float:
        """The phase (settable, as :attr:`cbopt.dmp.DMPRun.s`)."""
        return self.run.s

    @s.setter
    def s(self, value: float) -> None:
        self.run.s = value

    @property
    def rate(self) -> float:
        """The default phase rate of :meth:`step` (settable)."""
        return self.run.rate

    @rate.setter
    def rate(self, value: float) -> None:
        self.run.rate = value

    @property
    def couplings(self) -> tuple[Coupling, ...]:
        """The coupling terms, on ``z`` (a position term acts on DOF 0–2)."""
        return self.run.couplings

    @couplings.setter
    def couplings(self, value: Coupling | tuple[Coupling, ...] | None) -> None:
        self.run.couplings = value

    @property
    def state(self) -> DMPState:
        """The current state of ``z``."""
        return self.run.state

    def pose_at(self, k: int = 0) -> tuple[FloatArray, FloatArray]:
        """``(position, orientation)`` ``k`` steps back (0: now)."""
        x = self.run.state_at(k).x
        return x[:3].copy(), orientation_of(self._goal_q, x[3:])

    @property
    def pose(self) -> tuple[FloatArray, FloatArray]:
        """The current ``(position, orientation)``."""
        return self.pose_at(0)

    # ------------------------------------------------------------------ stepping
    def step(self, dt: float, rate: float | None = None) -> PoseStep:
        """Advance by ``dt`` s at phase rate ``rate`` (:meth:`cbopt.dmp.DMPRun.step`) and
        return the pose with its wall-time derivatives."""
        x, v, a = self.run.step(dt, rate)
        return pose_step(self._goal_q, x, v, a)

    def restore(self, k: int) -> tuple[FloatArray, FloatArray]:
        """Return bit for bit to the state ``k`` steps back (:meth:`cbopt.dmp.DMPRun.restore`);
        returns its ``(position, orientation)``."""
        self.run.restore(k)
        return self.pose

    def observe(self, position: ArrayLike, orientation: ArrayLike) -> None:
        """Hand the measured pose to the couplings, as coordinates ``z`` (the orientation's
        error of the sign nearest the run's own)."""
        p = as_vector(position, "measured position", 3)
        q = quat.as_quaternions(orientation, "measured orientation")
        e = errors_of(self._goal_q, q, near=self.run.state.x[3:])
        self.run.observe(np.concatenate([p, e]))

    def __repr__(self) -> str:
        return f"CartesianDMPRun(tau={self.tau:g}, t={self.t:g}, s={self.s:g})"

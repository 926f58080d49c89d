"""Actuator effort limits: clip τ to ±effort_limit and report it, never silently.

A joint whose limit is 0 or infinite in the model is taken as unlimited (URDFs without an
``effort`` attribute give 0).
"""

from __future__ import annotations

import numpy as np

from cbopt.checks import FloatArray
from cbopt.model import RobotModel
from cbopt.trajectory import Event


class EffortSaturation:
    """Clips torques at the robot's effort limits and logs ``"saturation"`` (joints that
    reach their limit) and ``"saturation_end"`` (joints that leave it) events.

    Parameters
    ----------
    robot
        Gives the limits ``(nv,)`` and the joint names.
    source
        The ``Event.source`` of the events.
    enabled
        ``False`` passes every torque through (nothing is ever saturated).
    """

    def __init__(self, robot: RobotModel, source: str, *, enabled: bool = True) -> None:
        limit = robot.effort_limit
        self.limited = (np.isfinite(limit) & (limit > 0)) if enabled else np.zeros(limit.size, bool)
        self.limit = np.where(self.limited, limit, np.inf)  # ±∞ for the unlimited joints
        self.source = source
        self._joint_of_dof = [j for j in robot.joint_names for _ in robot.v_indices(j)]
        self.saturated = np.zeros(limit.size, dtype=bool)
        self._any = False
        self._events: list[Event] = []

    def reset(self) -> None:
        """Forget the saturation state and the unread events."""
        self.saturated = np.zeros(self.limit.size, dtype=bool)
        self._any = False
        self._events = []

    @property
    def has_events(self) -> bool:
        """Whether events wait to be popped."""
        return bool(self._events)

    def __call__(self, t: float, tau: FloatArray) -> FloatArray:
        """``tau`` clipped to the limits (the same array when nothing is clipped)."""
        over = np.abs(tau) > self.limit
        clipping = bool(np.count_nonzero(over))  # (cheaper than .any() on a short array)
        if not (clipping or self._any):
            return tau
        for kind, mask in (("saturation", over & ~self.saturated),
                           ("saturation_end", self.saturated & ~over)):  # fmt: skip
            if mask.any():
                joints = sorted({self._joint_of_dof[i] for i in np.flatnonzero(mask)})
                self._events.append(Event(float(t), kind, self.source, {"joints": joints}))
        self.saturated, self._any = over, clipping
        return np.clip(tau, -self.limit, self.limit) if clipping else tau

    def pop_events(self) -> list[Event]:
        """The events since the last call."""
        events, self._events = self._events, []
        return events

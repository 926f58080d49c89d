"""What controllers read at one control tick: a sensor snapshot plus its kinematics."""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np

from cbopt.checks import FloatArray
from cbopt.errors import InputError
from cbopt.model import Kinematics, RobotModel

_ZERO_FORCE = np.zeros(3)
_ZERO_FORCE.setflags(write=False)


class ControlState:
    """The tick's ``t``, ``q``, ``v``, contact forces and a :class:`~cbopt.model.Kinematics`
    snapshot, shared by every controller evaluated at that tick.

    Built for ``robot`` from ``sensors``: a sensor snapshot (anything with ``t``, ``q``,
    ``v``, ``contact_forces``) or a bare configuration ``q`` (then ``t = 0``, ``v = 0``, no
    contact).
    """

    __slots__ = ("contact_forces", "kinematics", "q", "robot", "t", "v")

    def __init__(self, robot: RobotModel, sensors: object) -> None:
        self.robot = robot
        if not isinstance(sensors, np.ndarray) and hasattr(sensors, "q"):
            try:
                t = float(sensors.t)  # type: ignore[attr-defined]  # duck-typed: AttributeError below
                q, v = sensors.q, sensors.v  # type: ignore[attr-defined]  # duck-typed, as above
                forces = sensors.contact_forces  # type: ignore[attr-defined]  # duck-typed, as above
            except AttributeError as exc:
                raise InputError(
                    f"a sensor snapshot needs t, q, v and contact_forces; {exc}"
                ) from None
            if not np.isfinite(t):
                raise InputError(f"sensor time must be finite, got {t}")
            self.t = t
            self.q, self.v = robot.check_q(q), robot.check_v(v)
            self.contact_forces: Mapping[str, FloatArray] = forces
        else:
            self.t = 0.0
            self.q, self.v = robot.check_q(sensors, "q"), np.zeros(robot.nv)  # type: ignore[arg-type]  # a bare q: check_q checks it
            self.contact_forces = {}
        self.kinematics = Kinematics(robot, self.q, self.v)  # q, v checked above

    @classmethod
    def of(cls, robot: RobotModel, sensors: object) -> ControlState:
        """``sensors`` itself if it already is a state of ``robot``, else a new state."""
        if isinstance(sensors, ControlState):
            if sensors.robot is not robot:
                raise InputError(
                    f"this state belongs to {sensors.robot.name!r}, not {robot.name!r}"
                )
            return sensors
        return cls(robot, sensors)

    def force(self, link: str) -> FloatArray:
        """World-frame contact force on ``link`` (N); zero when the link is not listed."""
        force = self.contact_forces.get(link)
        return _ZERO_FORCE if force is None else np.asarray(force, dtype=np.float64)

"""A known load the robot holds over part of a movement: a rigid body attached to a frame.

While held, the payload is part of the robot: its weight and inertia enter the inverse
dynamics as a body *appended to a copy of the Pinocchio model* at the frame
(``pinocchio.Model.appendBodyToJoint`` on the frame's parent joint, at the frame's
placement: :meth:`~cbopt.model.RobotModel.with_payload`) — exactly the wrench a rigid body
moving with the frame exerts, ``f = I_p (a_p) + v_p ×* I_p v_p − I_p a_g`` (Featherstone
2008, eq. 5.9), without writing that wrench by hand. Outside ``[start, end]`` the robot
moves unloaded.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import ArrayLike

from cbopt.checks import FloatArray, as_array, as_vector
from cbopt.errors import InputError


@dataclass(frozen=True, eq=False)
class Payload:
    """A rigid body of ``mass`` (kg) held by ``frame`` of the robot from ``start`` to
    ``end`` (s, movement time; ``end=None``: to the end of the movement).

    ``com`` (m, shape ``(3,)``) is its centre of mass in the frame's coordinates, and
    ``inertia`` (kg·m², shape ``(3, 3)``) its rotational inertia about the centre of mass
    in the frame's axes (default zero: a point mass). ``name`` names it in messages.
    """

    frame: str
    mass: float
    com: FloatArray = field(default_factory=lambda: np.zeros(3))
    inertia: FloatArray = field(default_factory=lambda: np.zeros((3, 3)))
    start: float = 0.0
    end: float | None = None
    name: str = "payload"

    def __post_init__(self) -> None:
        if not isinstance(self.frame, str) or not self.frame:
            raise InputError(f"{self.name}: frame must be a frame name, got {self.frame!r}")
        mass = float(self.mass) if isinstance(self.mass, int | float) else math.nan
        if not (math.isfinite(mass) and mass > 0):
            raise InputError(f"{self.name}: mass must be a finite number > 0 kg, got {self.mass!r}")
        com = as_vector(self.com, f"{self.name} com", 3).copy()
        inertia = as_array(self.inertia, f"{self.name} inertia", (3, 3)).copy()
        moments = np.linalg.eigvalsh(0.5 * (inertia + inertia.T))
        slack = 1e-9 * max(float(np.abs(moments).max()), 1e-12)
        if np.abs(inertia - inertia.T).max() > slack or moments[0] < -slack:
            raise InputError(
                f"{self.name}: inertia must be symmetric positive semi-definite (kg·m²), "
                f"its moments are {np.array2string(moments, precision=4)}"
            )
        start = float(self.start)
        end = None if self.end is None else float(self.end)
        if not (math.isfinite(start) and start >= 0.0):
            raise InputError(f"{self.name}: start must be a time ≥ 0 s, got {self.start!r}")
        if end is not None and not (math.isfinite(end) and end > start):
            raise InputError(
                f"{self.name}: end must be a time after start = {start:g} s, got {self.end!r}"
            )
        for key, value in (("mass", mass), ("com", com), ("inertia", inertia),
                           ("start", start), ("end", end)):  # fmt: skip
            object.__setattr__(self, key, value)

    @classmethod
    def point(
        cls,
        frame: str,
        mass: float,
        at: ArrayLike = (0.0, 0.0, 0.0),
        *,
        start: float = 0.0,
        end: float | None = None,
    ) -> Payload:
        """A point mass ``mass`` at ``at`` (frame coordinates, m) held from ``start`` to
        ``end``."""
        return cls(frame, mass, np.asarray(at, dtype=np.float64), start=start, end=end)

    def held(self, t: FloatArray, duration: float, slack: float = 1e-9) -> np.ndarray:
        """Which of the grid times ``t`` (s) the payload is held at; ``duration`` is the
        movement's (the default ``end``). Raises :class:`~cbopt.errors.InputError` for an
        interval outside ``[0, duration]``."""
        end = duration if self.end is None else self.end
        if self.start >= duration or end > duration + slack:
            raise InputError(
                f"{self.name}: held from {self.start:g} s to {end:g} s, outside the movement "
                f"[0, {duration:g}] s"
            )
        return (t >= self.start - slack) & (t <= end + slack)

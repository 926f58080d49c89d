r"""What a DMP does once its :class:`~cbopt.dmp.monitor.ErrorMonitor` says it is blocked.

Two policies, each a frozen settings record read by :class:`~cbopt.dmp.supervisor.Supervisor`:

- :class:`PhaseReversal` — the study report's §4.1: run the phase backwards for the ``k``
  steps of the monitor's window, ``s_{t+k} = s_{t−k}``, so the movement retraces its own
  path, then restore the logged DMP state of step ``t − k`` exactly (raising ``s`` alone
  does not retrace a second-order system: the history holds the position *and* the
  velocity), hold there for :attr:`PhaseReversal.hold` seconds and play forwards again.
  Retries are counted; past :attr:`PhaseReversal.max_retries` it escalates to
  :attr:`PhaseReversal.then` (a :class:`Deflection`) or ends the run as ``"blocked"``
  instead of repeating forever (the report's open problem).
- :class:`Deflection` — the report's first future direction: read the contact force
  ``F`` on the link that touches, and move that link perpendicular to it, around the
  obstacle, then rejoin the DMP. The contact is remembered (:class:`ContactMemory`: where,
  the force direction ``n = F/‖F‖`` and the sideways direction ``t``) and, near it, the
  reference is displaced in Cartesian space by::

      Δp = w (r n + d t),    t = (δ − (δ·n) n)/‖δ − (δ·n) n‖                      (1)

  with ``δ`` the way the DMP wanted the link to go (its reference minus its measured
  position at the contact), ``r`` the :attr:`~Deflection.retreat` and ``d`` the
  :attr:`~Deflection.detour`; ``w ∈ [0, 1]`` is 1 while the link's reference is within
  :attr:`~Deflection.radius` of the contact point, fades to 0 over
  :attr:`~Deflection.fade` beyond it (the movement rejoins the DMP) and moves at most
  ``dt/ramp`` per tick. ``Δp`` becomes a joint offset by damped least squares on the
  link's position Jacobian ``J`` over the DMP's joints::

      δx = Jᵀ (J Jᵀ + λ² I)⁻¹ Δp                                                   (2)

  Once the reference has left the contact's neighbourhood and ``w`` is back to 0, the
  movement has rejoined the DMP and the deflection ends.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import NamedTuple

import numpy as np

from cbopt.checks import FloatArray, positive
from cbopt.errors import InputError
from cbopt.fields import documented
from cbopt.model import RobotModel


def _count(value: int, name: str) -> int:
    if isinstance(value, bool) or not isinstance(value, int | np.integer) or value < 0:
        raise InputError(f"{name} must be an integer ≥ 0, got {value!r}")
    return int(value)


@documented
@dataclass(frozen=True)
class PhaseReversal:
    """Back up along the DMP's own path (module docstring)."""

    max_retries: int = 3
    """Reversals allowed in one run; the next detection escalates."""
    hold: float = 0.4
    """Seconds spent at the restored state before playing forwards again: the robot,
    which lagged the retreating reference, settles onto the restored posture (a tracker
    of natural frequency 30 rad/s comes within 10⁻³ rad in about 0.3 s), and an obstacle
    has a moment to go."""
    then: Deflection | None = None
    """The escalation: a :class:`Deflection`, or ``None`` to end the run ``"blocked"``."""

    def __post_init__(self) -> None:
        _count(self.max_retries, "max_retries")
        positive(self.hold, "hold", allow_zero=True)
        if self.then is not None and not isinstance(self.then, Deflection):
            raise InputError(f"then must be a Deflection or None, got {self.then!r}")


class ContactMemory(NamedTuple):
    """A remembered contact: the ``link`` that touched, its position ``point`` (m, world)
    when it was blocked, the force direction ``normal`` (unit, pointing from the obstacle
    to the link) and the sideways direction ``tangent`` of eq. (1)."""

    link: str
    point: FloatArray
    normal: FloatArray
    tangent: FloatArray
    force: float


@documented
@dataclass(frozen=True)
class Deflection:
    """Go around the obstacle, perpendicular to the measured contact force (module
    docstring, eqs. 1 and 2)."""

    robot: RobotModel
    """The robot, whose contact forces and link Jacobians the deflection reads."""
    joints: str | tuple[str, ...] = "arms"
    """The joints the DMP drives, in the order of its DOF."""
    links: tuple[str, ...] | None = None
    """Links whose contact forces are read (default: every link the simulator reports);
    the one pressed hardest is deflected."""
    detour: float = 0.04
    """``d``: how far sideways the link goes (m)."""
    retreat: float = 0.01
    """``r``: how far back along the force it goes (m)."""
    radius: float = 0.05
    """Within this distance of the contact point the full detour applies (m)."""
    fade: float = 0.03
    """Beyond :attr:`radius` the detour fades to zero over this distance (m)."""
    ramp: float = 0.15
    """Seconds for the weight ``w`` to go from 0 to 1 (or back)."""
    min_force: float = 1.0
    """A force below this (N) is no contact: nothing to deflect from."""
    damping: float = 1e-3
    """``λ`` of the damped least squares (m)."""
    max_deflections: int = 3
    """Contacts remembered in one run; the next detection ends the run ``"blocked"``."""
    _frames: tuple[int, ...] = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        if not isinstance(self.robot, RobotModel):
            raise InputError(f"robot must be a RobotModel, got {type(self.robot).__name__}")
        for name in ("detour", "retreat", "radius", "fade", "ramp", "min_force", "damping"):
            positive(getattr(self, name), name, allow_zero=name in ("retreat", "fade"))
        _count(self.max_deflections, "max_deflections")
        self.robot.joints_of(self.joints)  # a clear error for unknown joints or groups
        if self.links is not None:
            object.__setattr__(self, "links", tuple(self.links))
            for link in self.links:
                self.robot.frame_position(self.robot.q0, link)

    @property
    def columns(self) -> np.ndarray:
        """Indices into ``v`` of the DMP's joints."""
        return self.robot.v_indices(self.joints)

    @property
    def q_columns(self) -> np.ndarray:
        """Indices into ``q`` of the DMP's joints."""
        return self.robot.q_indices(self.joints)

    def with_dmp_posture(self, q: FloatArray, x: FloatArray) -> FloatArray:
        """The full configuration ``q`` with the DMP's joints set to ``x``."""
        out = q.copy()
        out[self.q_columns] = x
        return out

    def pressed_link(self, forces: Mapping[str, FloatArray]) -> tuple[str, FloatArray] | None:
        """The link pressed hardest (its world-frame force), or ``None`` below
        :attr:`min_force`."""
        links = forces if self.links is None else self.links
        best, force = None, None
        for link in links:
            f = np.asarray(forces[link], dtype=float)
            if force is None or f @ f > force @ force:
                best, force = link, f
        if force is None or math.sqrt(force @ force) < self.min_force:
            return None
        return best, force  # type: ignore[return-value]  # best is set with force

    def remember(
        self, q: FloatArray, x_reference: FloatArray, forces: Mapping[str, FloatArray]
    ) -> ContactMemory | None:
        """The contact to go around, from the measured configuration ``q`` (full), the DMP's
        reference ``x_reference`` (its DOF) and the sensed contact forces (eq. 1); ``None``
        if no link is pressed."""
        pressed = self.pressed_link(forces)
        if pressed is None:
            return None
        link, force = pressed
        point = self.robot.frame_position(q, link)
        wanted = self.robot.frame_position(self.with_dmp_posture(q, x_reference), link) - point
        normal = force / np.linalg.norm(force)
        tangent = wanted - (wanted @ normal) * normal
        size = float(np.linalg.norm(tangent))
        if size < 1e-9:  # pushed straight back: go over the top (or sideways if horizontal)
            tangent = np.array([0.0, 0.0, 1.0]) - normal[2] * normal
            if np.linalg.norm(tangent) < 1e-6:
                tangent = np.array([1.0, 0.0, 0.0]) - normal[0] * normal
            size = float(np.linalg.norm(tangent))
        return ContactMemory(link, point, normal, tangent / size, float(np.linalg.norm(force)))

    def target_weight(self, distance: float) -> float:
        """``w`` for a link reference ``distance`` m from the contact point (eq. 1)."""
        if distance <= self.radius:
            return 1.0
        if self.fade == 0.0 or distance >= self.radius + self.fade:
            return 0.0
        u = (distance - self.radius) / self.fade
        return 1.0 - u * u * (3.0 - 2.0 * u)  # smoothstep down

    def offset(self, q_reference: FloatArray, memory: ContactMemory, weight: float) -> FloatArray:
        """The joint offset ``δx`` over the DMP's DOF (eq. 2) that moves ``memory.link`` by
        ``weight (r n + d t)`` from where the full configuration ``q_reference`` puts it."""
        dp = weight * (self.retreat * memory.normal + self.detour * memory.tangent)
        J = self.robot.frame_jacobian(q_reference, memory.link)[:3, self.columns]
        lam2 = self.damping**2
        return J.T @ np.linalg.solve(J @ J.T + lam2 * np.eye(3), dp)

"""Control Basis resources and the sensor snapshot a controller reads.

- σ (:class:`Sigma`): the *input* resources of a controller — which frames, force
  sensors, joint encoders, the centre of mass or a reference signal it reads.
- τ (:class:`Tau`): the *output* resources — the joints (a group of the
  :class:`~cbopt.model.RobotModel`, a joint, or a list of them) it may drive. A controller
  never moves a joint outside its τ.
- A sensor snapshot is any object with ``t: float``, ``q: (nq,)``, ``v: (nv,)`` and
  ``contact_forces: Mapping[str, (3,)]`` (world-frame force on each robot link, N), read
  by duck typing: the simulator's ``cbopt.sim.Sensors`` and :class:`SensorSnapshot` (for
  use without a simulator) both qualify.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Protocol, cast, runtime_checkable

import numpy as np
from numpy.typing import ArrayLike

from cbopt.checks import FloatArray, as_array
from cbopt.errors import InputError
from cbopt.fields import documented
from cbopt.model import RobotModel


@runtime_checkable
class SensorLike(Protocol):
    """What a controller reads (``cbopt.sim.Sensors`` satisfies it)."""

    t: float
    q: FloatArray
    v: FloatArray
    contact_forces: Mapping[str, FloatArray]


@dataclass(frozen=True, eq=False)
class SensorSnapshot:
    """A sensor snapshot without a simulator: time ``t`` (s), ``q`` ``(nq,)``, ``v``
    ``(nv,)`` and world-frame ``contact_forces`` (N) by link name (missing links read
    zero)."""

    t: float
    q: FloatArray
    v: FloatArray
    contact_forces: Mapping[str, FloatArray] = field(default_factory=dict)

    def __post_init__(self) -> None:
        t = float(self.t)
        if not np.isfinite(t):
            raise InputError(f"t must be finite, got {self.t!r}")
        q = as_array(self.q, "q", (None,))
        v = as_array(self.v, "v", (None,))
        forces = {
            str(name): as_array(f, f"contact_forces[{name!r}]", (3,))
            for name, f in dict(self.contact_forces).items()
        }
        object.__setattr__(self, "t", t)
        object.__setattr__(self, "q", q)
        object.__setattr__(self, "v", v)
        object.__setattr__(self, "contact_forces", forces)

    @classmethod
    def at(
        cls,
        robot: RobotModel,
        q: ArrayLike,
        v: ArrayLike | None = None,
        *,
        t: float = 0.0,
        contact_forces: Mapping[str, ArrayLike] | None = None,
    ) -> SensorSnapshot:
        """A snapshot of ``robot`` at ``q`` (checked against its ``nq``), at rest unless
        ``v`` is given."""
        v = np.zeros(robot.nv) if v is None else robot.check_v(v)
        forces = cast(Mapping[str, FloatArray], contact_forces or {})  # __post_init__ converts
        return cls(t, robot.check_q(q).copy(), np.array(v), dict(forces))


@documented
@dataclass(frozen=True)
class Tau:
    """Output resources τ: the joints a controller may drive, and their indices in ``v``.

    Build with :meth:`of` from a group name (``"left_arm"``), a joint name, a list of
    them, or another ``Tau``: ``name`` and ``joints`` say which, ``v_indices`` and
    ``q_indices`` where their coordinates are in ``v`` and ``q``.
    """

    name: str
    joints: tuple[str, ...]
    v_indices: tuple[int, ...]
    q_indices: tuple[int, ...]
    nv: int
    """Size of the robot's ``v`` (so a mask can be built without the robot)."""

    @classmethod
    def of(cls, robot: RobotModel, resource: str | Sequence[str] | Tau = "all") -> Tau:
        if isinstance(resource, Tau):
            if resource.nv != robot.nv or any(j not in robot.joint_names for j in resource.joints):
                raise InputError(f"{resource} does not belong to robot {robot.name!r}")
            return resource
        joints = robot.joints_of(resource)
        if not joints:
            raise InputError(f"τ = {resource!r} has no joint with a velocity DOF")
        name = resource if isinstance(resource, str) else "+".join(resource)
        return cls(
            name=name,
            joints=joints,
            v_indices=tuple(int(i) for i in robot.v_indices(list(joints))),
            q_indices=tuple(int(i) for i in robot.q_indices(list(joints))),
            nv=robot.nv,
        )

    @property
    def mask(self) -> FloatArray:
        """``(nv,)`` with 1 on τ's velocity indices and 0 elsewhere."""
        m = np.zeros(self.nv)
        m[list(self.v_indices)] = 1.0
        return m

    @property
    def size(self) -> int:
        """Number of velocity DOF in τ."""
        return len(self.v_indices)

    def __str__(self) -> str:
        return f"τ={self.name}"


@documented
@dataclass(frozen=True)
class Sigma:
    """Input resources σ: what a controller reads from the sensor snapshot."""

    frames: tuple[str, ...] = ()
    """Frames whose placement (forward kinematics of ``q``) it reads."""
    forces: tuple[str, ...] = ()
    """Links whose contact force it reads."""
    joints: tuple[str, ...] = ()
    """Joints whose encoders (``q``) it reads directly."""
    com: bool = False
    """Whether it reads the centre of mass."""
    reference: bool = False
    """Whether it reads a time-indexed reference (a trajectory, a DMP)."""

    def __str__(self) -> str:
        parts = [*self.frames, *(f"force:{f}" for f in self.forces)]
        parts += [f"q:{j}" for j in self.joints]
        parts += ["com"] * self.com + ["reference"] * self.reference
        return "σ={" + ", ".join(parts) + "}"

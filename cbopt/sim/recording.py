"""The record of a simulated run: :class:`SimTrajectory`, filled by a :class:`Recorder`.

Sample ``k`` holds the state at ``t[k]`` (``q``, ``v``), the torque ``tau[k]`` applied over
the step that follows, the resulting mean acceleration ``a[k] = (v[k+1] − v[k]) / dt``
(contact impulses included), the contact forces of that step, and the box pose at
``t[k]``. So ``M(q[k]) a[k] + C v + g = tau[k] + Σ Jᵀ f`` holds sample by sample.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field

import numpy as np

from cbopt.checks import FloatArray, as_array
from cbopt.errors import ShapeError
from cbopt.trajectory import Event, Trajectory


@dataclass(frozen=True, eq=False)
class SimTrajectory(Trajectory):
    """A :class:`~cbopt.trajectory.Trajectory` of the simulator, plus:

    Attributes
    ----------
    tau
        Applied joint torques, ``(n_steps, nv)`` (after the actuators' effort limits).
    saturated
        Which joints were at their effort limit, bool ``(n_steps, nv)``.
    contact_forces
        Link name → world-frame force the environment exerts on that robot link,
        ``(n_steps, 3)`` N (zeros while free).
    box_pose
        Box centre position and orientation quaternion ``(x, y, z, qx, qy, qz, qw)``,
        ``(n_steps, 7)``, or ``None`` without a box.
    box_velocity
        Box linear and angular velocity in the world frame, ``(n_steps, 6)``, or ``None``.
    obstacles_present
        Obstacle name → whether it was present, bool ``(n_steps,)``.
    box_name
        Name of the box (for scenes), or ``None``.
    """

    tau: FloatArray = field(default_factory=lambda: np.zeros((0, 0)))
    saturated: np.ndarray = field(default_factory=lambda: np.zeros((0, 0), dtype=bool))
    contact_forces: Mapping[str, FloatArray] = field(default_factory=dict)
    box_pose: FloatArray | None = None
    box_velocity: FloatArray | None = None
    obstacles_present: Mapping[str, np.ndarray] = field(default_factory=dict)
    box_name: str | None = None

    def __post_init__(self) -> None:
        super().__post_init__()
        n, nv = self.n_steps, self.n_dof
        object.__setattr__(self, "tau", as_array(self.tau, "tau", (n, nv)))
        saturated = np.asarray(self.saturated, dtype=bool)
        if saturated.shape != (n, nv):
            raise ShapeError(f"saturated must have shape ({n}, {nv}), got {saturated.shape}")
        object.__setattr__(self, "saturated", saturated)
        forces = {
            k: as_array(f, f"contact_forces[{k!r}]", (n, 3)) for k, f in self.contact_forces.items()
        }
        object.__setattr__(self, "contact_forces", forces)
        if self.box_pose is not None:
            object.__setattr__(self, "box_pose", as_array(self.box_pose, "box_pose", (n, 7)))
            velocity = as_array(self.box_velocity, "box_velocity", (n, 6))
            object.__setattr__(self, "box_velocity", velocity)
        present = {}
        for name, flags in self.obstacles_present.items():
            flags = np.asarray(flags, dtype=bool)
            if flags.shape != (n,):
                raise ShapeError(f"obstacles_present[{name!r}] must have shape ({n},)")
            present[name] = flags
        object.__setattr__(self, "obstacles_present", present)

    def contact_force(self, link: str) -> FloatArray:
        """The ``(n_steps, 3)`` force on one robot link (a clear error for unknown links)."""
        from cbopt.errors import UnknownNameError

        try:
            return self.contact_forces[link]
        except KeyError:
            raise UnknownNameError("robot link", link, list(self.contact_forces)) from None


class Recorder:
    """Preallocated arrays filled step by step during :meth:`Simulator.run`."""

    def __init__(
        self,
        n: int,
        nq: int,
        nv: int,
        links: tuple[str, ...],
        has_box: bool,
        obstacles: tuple[str, ...],
        dt: float,
    ) -> None:
        self.k = 0
        self.dt = dt
        self.t = np.empty(n)
        self.q = np.empty((n, nq))
        self.v = np.empty((n, nv))
        self.a = np.empty((n, nv))
        self.tau = np.empty((n, nv))
        self.saturated = np.zeros((n, nv), dtype=bool)
        self.links = links
        self.forces = np.zeros((n, len(links), 3))
        self.box_pose = np.empty((n, 7)) if has_box else None
        self.box_velocity = np.empty((n, 6)) if has_box else None
        self.obstacles = obstacles
        self.present = np.zeros((n, len(obstacles)), dtype=bool)

    def finish(self, events: list[Event], v_end: FloatArray, box_name: str | None) -> SimTrajectory:
        """The trajectory of the ``k`` steps recorded; ``v_end`` is the velocity after the
        last one (for its mean acceleration)."""
        k = self.k
        if k:
            following = np.concatenate([self.v[1:k], v_end[None]])
            self.a[:k] = (following - self.v[:k]) / self.dt
        box_pose = None if self.box_pose is None else self.box_pose[:k]
        box_velocity = None if self.box_velocity is None else self.box_velocity[:k]
        return SimTrajectory(
            t=self.t[:k],
            q=self.q[:k],
            v=self.v[:k],
            a=self.a[:k],
            events=tuple(events),
            tau=self.tau[:k],
            saturated=self.saturated[:k],
            contact_forces={name: self.forces[:k, i] for i, name in enumerate(self.links)},
            box_pose=box_pose,
            box_velocity=box_velocity,
            obstacles_present={o: self.present[:k, i] for i, o in enumerate(self.obstacles)},
            box_name=box_name,
        )

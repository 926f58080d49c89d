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
    """A :class:`~cbopt.trajectory.Trajectory` of the simulator (``t``, ``q``, ``v``,
    ``a``, ``events``: the actuators' saturations, obstacles appearing or removed …), plus:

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
            if self.box_velocity is None:
                raise ShapeError(f"box_velocity must have shape ({n}, 6) with a box_pose, got None")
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
    """What :meth:`Simulator.run` records, step by step.

    The simulator never changes an array in place once a step has produced it (each step
    makes new state, force and saturation arrays), so the recorder keeps references and
    stacks them once at the end; only the torques, which belong to the controller, are
    copied.
    """

    def __init__(self, n: int, nq: int, nv: int, links: tuple[str, ...], has_box: bool,
                 obstacles: tuple[str, ...], dt: float) -> None:  # fmt: skip
        self.k = 0
        self.dt, self.nq, self.nv = dt, nq, nv
        self.t = np.empty(n)
        self.tau = np.empty((n, nv))
        self.q_full: list[FloatArray] = []  # robot and box coordinates
        self.v_full: list[FloatArray] = []
        self.saturated: list[np.ndarray] = []
        self.forces: list[FloatArray] = []
        self.box_velocity: list[FloatArray] | None = [] if has_box else None
        self.present: list[np.ndarray] = []
        self.links, self.obstacles = links, obstacles

    def finish(self, events: list[Event], v_end: FloatArray, box_name: str | None) -> SimTrajectory:
        """The trajectory of the ``k`` steps recorded; ``v_end`` is the robot velocity after
        the last one (for its mean acceleration)."""
        k, nq, nv = self.k, self.nq, self.nv
        q_full, v_full = np.array(self.q_full[:k]), np.array(self.v_full[:k])
        v = v_full[:, :nv]
        a = (np.concatenate([v[1:], v_end[None]]) - v) / self.dt
        forces = np.array(self.forces[:k]).reshape(k, len(self.links), 3)
        present = np.array(self.present[:k], dtype=bool).reshape(k, len(self.obstacles))
        has_box = self.box_velocity is not None
        return SimTrajectory(
            t=self.t[:k],
            q=q_full[:, :nq],
            v=v,
            a=a,
            events=tuple(events),
            tau=self.tau[:k],
            saturated=np.array(self.saturated[:k], dtype=bool).reshape(k, nv),
            contact_forces={name: forces[:, i] for i, name in enumerate(self.links)},
            box_pose=q_full[:, nq:] if has_box else None,
            box_velocity=(
                np.array(self.box_velocity[:k]).reshape(k, 6)
                if self.box_velocity is not None  # has_box
                else None
            ),
            obstacles_present={o: present[:, i] for i, o in enumerate(self.obstacles)},
            box_name=box_name,
        )

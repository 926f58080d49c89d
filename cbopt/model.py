"""RobotModel: a Pinocchio model with named resources, and the one place that calls Pinocchio.

Notation (SI units, world frame z up):

- ``q`` configuration, shape ``(nq,)``; ``v`` velocity and ``a`` acceleration, ``(nv,)``.
  ``nq > nv`` when the robot has continuous joints (cos/sin pairs) or a floating base.
- ``τ`` joint torques, ``(nv,)``.
- Rigid-body dynamics (Featherstone):  ``M(q) a + C(q, v) v + g(q) = τ``.
  :meth:`RobotModel.inverse_dynamics` evaluates the left side (RNEA),
  :meth:`RobotModel.forward_dynamics` solves it for ``a`` (ABA).
- Control Basis resources: *groups* (name → joints) are the output resources τ a controller
  may drive, *frames* are the input resources σ it may read. :meth:`RobotModel.select`
  takes a group's coordinates out of ``q`` and :meth:`RobotModel.expand` puts them back
  into a full configuration (``expand_v`` / ``select_v`` for ``v``).

A ``RobotModel`` owns one ``pinocchio.Data``: it is not safe to share between threads.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping, Sequence
from pathlib import Path
from typing import Any, NamedTuple
from xml.etree import ElementTree

import numpy as np
import pinocchio as pin
from numpy.typing import ArrayLike

from cbopt.checks import FloatArray, as_array, is_ready, name_of, positive
from cbopt.errors import (
    ArgumentTypeError,
    InputError,
    LimitError,
    ModelError,
    NumericalError,
    ShapeError,
    UnknownNameError,
)

_WORLD_ALIGNED = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED
_LOCAL = pin.ReferenceFrame.LOCAL
#: kg·m²: the absolute slack of :meth:`RobotModel._check_inertias` (a gram at 30 µm). A
#: near-point-mass body's moments are round-off: example-robot-data's iCub has bodies with
#: moments (−5.4e-20, −5.4e-20, 0) and (−1.8e-22, 0, 4.1e-18), no reason to refuse it.
_INERTIA_SLACK = 1e-12

#: Pinocchio joint models of :meth:`RobotModel.kinematic_tree`: short name → (kind, index of
#: the coordinate axis); ``None`` for the unaligned kinds, whose axis is read from the joint.
_ONE_DOF_JOINTS: dict[str, tuple[str, int | None]] = {
    **{
        f"JointModel{p}{c}": (kind, i)
        for p, kind in (("R", "revolute"), ("RUB", "continuous"), ("P", "prismatic"))
        for i, c in enumerate("XYZ")
    },
    "JointModelRevoluteUnaligned": ("revolute", None),
    "JointModelRevoluteUnboundedUnaligned": ("continuous", None),
    "JointModelPrismaticUnaligned": ("prismatic", None),
}


#: How far from 1 the norm of a continuous joint's (cos θ, sin θ) or of a quaternion in a
#: configuration may be (:meth:`RobotModel.check_q`).
NORM_TOLERANCE = 1e-6


class TreeJoint(NamedTuple):
    """One joint of :meth:`RobotModel.kinematic_tree` (its ``name``) and the body it
    carries, in plain numbers (SI units, the joint's frame unless said otherwise).

    ``kind`` is ``"revolute"``, ``"continuous"`` (revolute without limits, stored in ``q``
    as ``(cos θ, sin θ)``) or ``"prismatic"``; ``axis`` the unit joint axis; ``parent`` the
    index of the parent joint in the tree (``-1``: the fixed world); ``rotation`` and
    ``translation`` the joint's placement in its parent's frame at zero joint motion
    (``x_parent = R x + p``); ``mass``, ``com`` and ``inertia`` (rotational, about the centre
    of mass) the body, with every body welded to it by fixed joints merged in; ``iq``, ``iv``
    the joint's first index in ``q`` and ``v``; ``armature`` the reflected rotor inertia
    added to ``M``'s diagonal.
    """

    name: str
    kind: str
    axis: FloatArray
    parent: int
    rotation: FloatArray
    translation: FloatArray
    mass: float
    com: FloatArray
    inertia: FloatArray
    iq: int
    iv: int
    armature: float


def _resource_key(resource: object) -> object:
    """A hashable stand-in for a list of joint / group names (the object itself when it is
    not a sequence of strings: :meth:`RobotModel.joints_of` then names what is wrong)."""
    if isinstance(resource, Sequence) and all(isinstance(r, str) for r in resource):
        return tuple(resource)
    return id(resource)


class RobotModel:
    """A robot: kinematics, dynamics, limits, named joint groups and frames.

    Parameters
    ----------
    model, collision_model, visual_model
        Pinocchio kinematic tree and its geometry (collision and visual may be ``None``).
    name
        Robot name, used in messages and scenes.
    groups
        Joint groups (the actuator resources τ): name → joint names. A group ``"all"`` with
        every joint that has a velocity DOF is always added.
    frames
        Named frames (the sensor resources σ). Defaults to every body and operational frame.
    q0
        Home posture, shape ``(nq,)``; defaults to :meth:`neutral`.
    """

    def __init__(
        self,
        model: pin.Model,
        collision_model: pin.GeometryModel | None = None,
        visual_model: pin.GeometryModel | None = None,
        *,
        name: str | None = None,
        groups: Mapping[str, Sequence[str]] | None = None,
        frames: Sequence[str] | None = None,
        q0: ArrayLike | None = None,
    ) -> None:
        self.model = model
        self.data = model.createData()
        self._kinematics_data: pin.Data | None = None  # shared by Kinematics snapshots
        self._kinematics_stamp = 0
        self.collision_model = collision_model
        self.visual_model = visual_model
        self.name = name or model.name
        self._q_shape, self._v_shape = (model.nq,), (model.nv,)
        self._joint_ids = {
            model.names[j]: j for j in range(1, model.njoints) if model.joints[j].nv > 0
        }
        self.joint_names: tuple[str, ...] = tuple(self._joint_ids)
        self._frame_ids = {f.name: i for i, f in enumerate(model.frames) if f.name != "universe"}
        if frames is None:
            kinds = (pin.FrameType.BODY, pin.FrameType.OP_FRAME)
            frames = [f.name for f in model.frames if f.type in kinds]
        for frame in frames:
            self._frame_id(frame)
        self.frames: tuple[str, ...] = tuple(frames)
        all_groups = {"all": self.joint_names}
        for group, joints in (groups or {}).items():
            for joint in joints:
                self._joint_id(joint)
            all_groups[group] = tuple(joints)
        self.groups: Mapping[str, tuple[str, ...]] = all_groups
        self._index_cache: dict[tuple[str, object], np.ndarray] = {}
        self._frame_joints: dict[str, tuple[str, ...]] = {}  # the tree never changes
        one_dof = [j for j in self._joint_ids.values() if model.nqs[j] == model.nvs[j]]
        self._one_dof_coordinates = (
            np.array([model.idx_qs[j] + k for j in one_dof for k in range(model.nqs[j])], int),
            np.array([model.idx_vs[j] + k for j in one_dof for k in range(model.nvs[j])], int),
        )
        self.coordinate_joints: tuple[str, ...] = tuple(
            j for j in self.joint_names for _ in self.q_indices(j)
        )
        """The joint of each coordinate of ``q``, ``(nq,)`` names."""
        self._unit_parts = tuple(
            (model.names[j], np.arange(model.idx_qs[j], model.idx_qs[j] + model.nqs[j]))
            for j in range(1, model.njoints)
            if model.nqs[j] != model.nvs[j]  # continuous (2 for 1), spherical / free (4 for 3)
        )
        self._check_inertias()
        self._check_limits()
        for kind, geometry in (("collision", collision_model), ("visual", visual_model)):
            foreign = foreign_geometry(model, geometry)
            if foreign:
                raise ModelError(
                    f"{self.name}: {len(foreign)} {kind} geometry object(s) hang from joints "
                    f"or frames the model does not have ({', '.join(foreign[:3])}"
                    f"{' …' if len(foreign) > 3 else ''}): a geometry model of another "
                    "(unreduced) model?"
                )
        self._q0 = self.neutral() if q0 is None else self.check_q(q0, "q0").copy()
        self.check_limits(self._q0, f"{self.name}'s home posture q0")

    # ------------------------------------------------------------------ construction
    @classmethod
    def from_urdf(
        cls,
        path: str | Path,
        *,
        package_dirs: Iterable[str | Path] = (),
        **kwargs: Any,
    ) -> RobotModel:
        """Load a URDF with its collision and visual geometry (fixed base)."""
        path = Path(path)
        if not path.is_file():
            raise ModelError(f"URDF file {path} does not exist")
        _check_urdf_inertials(path)
        dirs = [str(d) for d in package_dirs] or [str(path.parent)]
        try:
            model, collision, visual = pin.buildModelsFromUrdf(str(path), dirs)
        except (RuntimeError, ValueError) as exc:
            raise ModelError(f"cannot load URDF {path}: {exc}") from exc
        return cls(model, collision, visual, **kwargs)

    def _check_inertias(self) -> None:
        """Every body's inertia physical: finite, mass ≥ 0, rotational inertia about the
        centre of mass symmetric positive semi-definite with principal moments obeying the
        triangle inequality ``I₁ + I₂ ≥ I₃`` (a rigid body's moments are sums of
        ``∫ r⊥² dm``), all within a relative ``1e-9`` of the largest moment or
        :data:`_INERTIA_SLACK`, whichever is larger."""
        m = self.model
        for j in range(1, m.njoints):
            body = m.inertias[j]
            mass, inertia, lever = float(body.mass), np.array(body.inertia), np.array(body.lever)
            where = f"{self.name}: the body of joint {m.names[j]!r}"
            if not (np.isfinite(mass) and np.isfinite(inertia).all() and np.isfinite(lever).all()):
                raise ModelError(f"{where} has a non-finite mass, centre of mass or inertia")
            if mass < 0:
                raise ModelError(f"{where} has a negative mass {mass:g} kg; expected ≥ 0")
            moments = np.linalg.eigvalsh(0.5 * (inertia + inertia.T))
            slack = max(1e-9 * float(np.abs(moments).max()), _INERTIA_SLACK)
            if (
                np.abs(inertia - inertia.T).max() > slack
                or moments[0] < -slack
                or (moments[0] + moments[1] < moments[2] - slack)
            ):
                raise ModelError(
                    f"{where} has a rotational inertia that no rigid body has (principal "
                    f"moments {np.array2string(moments, precision=6)} kg·m²); expected a "
                    "symmetric matrix with moments ≥ 0 and I₁ + I₂ ≥ I₃"
                )

    def _check_limits(self) -> None:
        m = self.model
        bounded = np.isfinite(m.lowerPositionLimit) & np.isfinite(m.upperPositionLimit)
        if (m.lowerPositionLimit[bounded] > m.upperPositionLimit[bounded]).any():
            raise ModelError(f"{self.name}: a lower position limit exceeds its upper limit")
        if (m.velocityLimit < 0).any() or (m.effortLimit < 0).any():
            raise ModelError(f"{self.name}: negative velocity or effort limit")

    def with_payload(
        self, frame: str, mass: float, com: ArrayLike, inertia: ArrayLike
    ) -> RobotModel:
        """A copy of this robot carrying a rigid body at ``frame``: ``mass`` (kg), centre of
        mass ``com`` (m, frame coordinates) and rotational inertia ``inertia`` about it
        (kg·m², frame axes) appended to the frame's parent joint at the frame's placement
        (``pinocchio.Model.appendBodyToJoint``: the body's spatial inertia is added to the
        joint's, ``I_j ← I_j + X_f I_p``). Groups, frames and home posture are kept."""
        f = self.model.frames[self._frame_id(frame)]
        model = pin.Model(self.model)
        body = pin.Inertia(float(mass), np.asarray(com, dtype=np.float64),
                           np.asarray(inertia, dtype=np.float64))  # fmt: skip
        model.appendBodyToJoint(f.parentJoint, body, f.placement)
        groups = {g: j for g, j in self.groups.items() if g != "all"}
        return RobotModel(model, self.collision_model, self.visual_model, name=self.name,
                          groups=groups, frames=self.frames, q0=self._q0)  # fmt: skip

    # ------------------------------------------------------------------ sizes and limits
    @property
    def nq(self) -> int:
        """Size of the configuration vector ``q`` (the model's, kept at construction: the
        tree never changes)."""
        return self._q_shape[0]

    @property
    def nv(self) -> int:
        """Number of velocity DOF (size of ``v``, ``a`` and ``τ``)."""
        return self._v_shape[0]

    @property
    def lower(self) -> FloatArray:
        """Lower position limits, shape ``(nq,)`` (very large for unbounded coordinates)."""
        return self.model.lowerPositionLimit.copy()

    @property
    def upper(self) -> FloatArray:
        """Upper position limits, shape ``(nq,)``."""
        return self.model.upperPositionLimit.copy()

    @property
    def velocity_limit(self) -> FloatArray:
        """Maximum joint speed ``|v|``, shape ``(nv,)`` (rad/s or m/s)."""
        return self.model.velocityLimit.copy()

    @property
    def effort_limit(self) -> FloatArray:
        """Maximum joint effort ``|τ|``, shape ``(nv,)`` (N·m or N)."""
        return self.model.effortLimit.copy()

    @property
    def gravity_acceleration(self) -> FloatArray:
        """The gravitational acceleration in the world frame, shape ``(3,)`` (m/s²)."""
        return self.model.gravity.linear.copy()

    @property
    def total_mass(self) -> float:
        """Sum of all link masses in kg."""
        return float(sum(inertia.mass for inertia in self.model.inertias))

    def neutral(self) -> FloatArray:
        """The neutral configuration (all joint angles zero)."""
        return pin.neutral(self.model)

    def random_configuration(
        self, rng: np.random.Generator, *, margin: float = 0.0, resource: str | None = None
    ) -> FloatArray:
        """A configuration drawn uniformly inside the position limits shrunk by ``margin``
        (rad or m) on each side; unbounded joints (continuous, floating base) get tangent
        coordinates uniform in [−π, π). With ``resource`` only those joints move from
        :attr:`q0`. Built in the tangent space and integrated, so cos/sin pairs stay unit.
        """
        margin = positive(margin, "margin", allow_zero=True)
        dq = np.zeros(self.nv)
        q_start = self.q0 if resource is not None else self.neutral()
        joints = self.joints_of(resource) if resource is not None else self.joint_names
        for joint in joints:
            iq, iv = self.q_indices(joint), self.v_indices(joint)
            if iq.size == iv.size and np.all(self.model.upperPositionLimit[iq] < 1e10):
                lo = self.model.lowerPositionLimit[iq] + margin
                hi = self.model.upperPositionLimit[iq] - margin
                if np.any(lo > hi):
                    raise InputError(
                        f"margin {margin} is more than half the range of {joint} "
                        f"([{lo[0] - margin:g}, {hi[0] + margin:g}])"
                    )
                dq[iv] = rng.uniform(lo, hi) - q_start[iq]
            else:
                dq[iv] = rng.uniform(-np.pi, np.pi, iv.size)
        return pin.integrate(self.model, q_start, dq)

    @property
    def q0(self) -> FloatArray:
        """The home posture, shape ``(nq,)`` (a copy)."""
        return self._q0.copy()

    # ------------------------------------------------------------------ names → indices
    def _joint_id(self, joint: str) -> int:
        try:
            return self._joint_ids[joint]
        except (KeyError, TypeError):
            name_of(joint, "joint")
            raise UnknownNameError("joint", joint, self.joint_names) from None

    def _frame_id(self, frame: str) -> int:
        try:
            return self._frame_ids[frame]
        except (KeyError, TypeError):
            name_of(frame, "frame")
            raise UnknownNameError(f"frame of {self.name}", frame, list(self._frame_ids)) from None

    def has_frame(self, frame: str) -> bool:
        """Whether the model has a frame of that name."""
        return frame in self._frame_ids

    def joints_of(self, resource: str | Sequence[str]) -> tuple[str, ...]:
        """The joint names of a group name, of a single joint name, or of a list of them."""
        if isinstance(resource, str):
            if resource in self.groups:
                return self.groups[resource]
            if resource in self._joint_ids:
                return (resource,)
            raise UnknownNameError(
                f"group or joint of {self.name}", resource, [*self.groups, *self.joint_names]
            )
        if not isinstance(resource, Sequence):
            raise ArgumentTypeError(
                f"a joint resource must be a group or joint name or a list of them, got "
                f"{resource!r}"
            )
        joints: list[str] = []
        for item in resource:
            joints.extend(
                j for j in self.joints_of(name_of(item, "joint or group")) if j not in joints
            )
        return tuple(joints)

    def v_indices(self, resource: str | Sequence[str]) -> np.ndarray:
        """Indices into ``v`` (and ``τ``) of the joints of a group / joint / list of them."""
        return self._indices(resource, "v").copy()

    def q_indices(self, resource: str | Sequence[str]) -> np.ndarray:
        """Indices into ``q`` of the joints of a group / joint / list of them."""
        return self._indices(resource, "q").copy()

    def _indices(self, resource: str | Sequence[str], space: str) -> np.ndarray:
        """The indices of ``resource`` into ``q`` or ``v`` (``space``), computed once per
        resource (the groups and joints never change: building a controller asks for
        them several times; 8 µs each on the Panda's arm group)."""
        key = (space, resource if isinstance(resource, str) else _resource_key(resource))
        cached = self._index_cache.get(key)
        if cached is None:
            starts, sizes = (
                (self.model.idx_qs, self.model.nqs) if space == "q"
                else (self.model.idx_vs, self.model.nvs)
            )  # fmt: skip
            idx: list[int] = []
            for joint in self.joints_of(resource):
                j = self._joint_ids[joint]
                idx.extend(range(starts[j], starts[j] + sizes[j]))
            cached = self._index_cache[key] = np.asarray(idx, dtype=int)
        return cached

    def supporting_joints(self, resource: str | Sequence[str]) -> tuple[str, ...]:
        """The joints on the paths from the root to each joint of a group / joint / list of
        them, those joints included, in model order: the joints whose torque the motion of
        ``resource`` changes (Featherstone's support set κ)."""
        ids = {int(j) for joint in self.joints_of(resource)
               for j in self.model.supports[self._joint_ids[joint]]}  # fmt: skip
        return tuple(n for n, j in self._joint_ids.items() if j in ids)

    def frame_id(self, frame: str) -> int:
        """Pinocchio's index of a named frame (for callers that loop over one frame)."""
        return self._frame_id(frame)

    def frame_joints(self, frame: str) -> tuple[str, ...]:
        """The joints (with velocity DOF) that move ``frame``: those on the path from the
        root to the joint it is attached to, in model order."""
        joints = self._frame_joints.get(frame)
        if joints is None:
            parent = self.model.frames[self._frame_id(frame)].parentJoint
            ids = {int(j) for j in self.model.supports[parent]}
            joints = self._frame_joints[frame] = tuple(
                n for n, j in self._joint_ids.items() if j in ids
            )
        return joints

    # ------------------------------------------------------------------ parts of the robot
    def expand(
        self,
        resource: str | Sequence[str],
        q_part: ArrayLike,
        *,
        base: ArrayLike | None = None,
    ) -> FloatArray:
        """The full configuration whose coordinates of ``resource`` (a group, a joint or a
        list of them) are ``q_part`` and whose other coordinates are those of ``base``
        (default :attr:`q0`): ``q[q_indices(resource)] = q_part``, the inverse of
        :meth:`select` (``select(r, expand(r, x)) = x``, ``expand(r, select(r, q), base=q)
        = q``).

        ``q_part`` is one configuration of the part, shape ``(n_part,)``, or a trajectory
        of them, ``(n_steps, n_part)``, with ``n_part = len(q_indices(resource))``: the
        part's ``q`` coordinates in :meth:`q_indices` order (a continuous joint gives its
        ``(cos θ, sin θ)`` pair, a floating base its position and quaternion). Returns
        ``(nq,)`` or ``(n_steps, nq)``. ``base`` is ``(nq,)``, or ``(n_steps, nq)`` for a
        trajectory (each sample filled from its own row).

        >>> import robots
        >>> panda = robots.load("panda")
        >>> panda.expand("arm", [0.0, -0.3, 0.0, -2.2, 0.0, 2.0, 0.8]).shape  # fingers at q0
        (9,)
        """
        return self._expand(resource, q_part, base, velocity=False)

    def expand_v(
        self,
        resource: str | Sequence[str],
        v_part: ArrayLike,
        *,
        base: ArrayLike | None = None,
    ) -> FloatArray:
        """:meth:`expand` for velocities (or accelerations, torques): ``v[v_indices(resource)]
        = v_part``, the other DOF from ``base`` (default zero, at rest). ``v_part`` is
        ``(n_part,)`` or ``(n_steps, n_part)`` with ``n_part = len(v_indices(resource))``;
        returns ``(nv,)`` or ``(n_steps, nv)``; ``base`` is ``(nv,)`` or ``(n_steps, nv)``."""
        return self._expand(resource, v_part, base, velocity=True)

    def select(self, resource: str | Sequence[str], q: ArrayLike) -> FloatArray:
        """The coordinates of ``resource`` in a configuration: ``q[q_indices(resource)]``,
        for ``q`` of shape ``(nq,)`` (returns ``(n_part,)``) or a trajectory ``(n_steps,
        nq)`` (returns ``(n_steps, n_part)``); the inverse of :meth:`expand`. A copy."""
        full = _vector_or_rows(q, "q", self.nq, "a configuration of the whole robot")
        return full[..., self.q_indices(resource)]

    def select_v(self, resource: str | Sequence[str], v: ArrayLike) -> FloatArray:
        """:meth:`select` for velocities: ``v[v_indices(resource)]`` for ``v`` of shape
        ``(nv,)`` or ``(n_steps, nv)``. A copy."""
        full = _vector_or_rows(v, "v", self.nv, "a velocity of the whole robot")
        return full[..., self.v_indices(resource)]

    def _expand(
        self,
        resource: str | Sequence[str],
        part: ArrayLike,
        base: ArrayLike | None,
        *,
        velocity: bool,
    ) -> FloatArray:
        idx = self.v_indices(resource) if velocity else self.q_indices(resource)
        n_full, coords = (self.nv, "v") if velocity else (self.nq, "q")
        label = resource if isinstance(resource, str) else "+".join(resource)
        what = f"the {coords} coordinates of {self.name}'s {label!r}"
        arr = _vector_or_rows(part, f"{coords}_part", idx.size, what, whole=(f"n{coords}", n_full))
        if base is None:
            fill = np.zeros(n_full) if velocity else self._q0
        elif arr.ndim == 2 and np.ndim(base) == 2:
            fill = as_array(base, "base", (arr.shape[0], n_full))
        else:
            fill = as_array(base, "base", (n_full,))
        out = np.array(np.broadcast_to(fill, (*arr.shape[:-1], n_full)), dtype=np.float64)
        out[..., idx] = arr
        return out

    # ------------------------------------------------------------------ input checks
    def check_q(self, q: ArrayLike, name: str = "q") -> FloatArray:
        """``q`` as a finite, real float64 vector of shape ``(nq,)`` whose unit-norm parts —
        a continuous joint's ``(cos θ, sin θ)``, a free or spherical joint's quaternion —
        have norm 1 within ``NORM_TOLERANCE``, else a clear error naming the joint."""
        if not is_ready(q, self._q_shape):
            q = as_array(q, name, self._q_shape)
        if self._unit_parts and not pin.isNormalized(self.model, q, NORM_TOLERANCE):
            self._raise_unnormalised(q, name)
        return q

    def _raise_unnormalised(self, q: FloatArray, name: str) -> None:
        for joint, idx in self._unit_parts:
            norm = float(np.linalg.norm(q[idx]))
            if abs(norm - 1.0) > NORM_TOLERANCE:
                part = "(cos θ, sin θ)" if idx.size == 2 else "quaternion"
                raise InputError(
                    f"{name}: joint {joint!r}'s {part} = {np.array2string(q[idx], precision=6)} "
                    f"has norm {norm:.6g}; expected a unit vector (within {NORM_TOLERANCE:g}): "
                    "build it from an angle, e.g. (cos θ, sin θ), or normalise it with "
                    "pinocchio.normalize(robot.model, q)"
                )

    def _state(
        self, q: ArrayLike, v: ArrayLike, w: ArrayLike, w_name: str
    ) -> tuple[FloatArray, FloatArray, FloatArray]:
        """``(q, v, w)`` checked as by :meth:`check_q` and :meth:`check_v`, with one fast
        path for ready float64 vectors (the dynamics' per-tick calls)."""
        if is_ready(q, self._q_shape) and is_ready(v, self._v_shape) and is_ready(w, self._v_shape):
            if self._unit_parts and not pin.isNormalized(self.model, q, NORM_TOLERANCE):
                self._raise_unnormalised(q, "q")
            return q, v, w
        return self.check_q(q), self.check_v(v), self.check_v(w, w_name)

    def check_v(self, v: ArrayLike, name: str = "v") -> FloatArray:
        """``v`` (or ``a``, ``τ``) as a finite float64 vector of shape ``(nv,)``."""
        if is_ready(v, self._v_shape):
            return v
        return as_array(v, name, self._v_shape)

    def _one_dof_of(self, joints: str | Sequence[str] | None) -> np.ndarray:
        """Indices into ``q`` of the one-DOF joints' coordinates (of ``joints``, default
        all): the ones that may have limits, kept per ``joints`` (the tree never changes)."""
        key = ("one-DOF", None if joints is None else _resource_key(joints))
        cached = self._index_cache.get(key)
        if cached is None:
            cached = self._index_cache[key] = self._of_joints(self._one_dof_coordinates[0], joints)
        return cached

    def _of_joints(self, q_idx: np.ndarray, joints: str | Sequence[str] | None) -> np.ndarray:
        """The entries of ``q_idx`` (indices into ``q``) that belong to ``joints`` (all of
        them for ``None``), by a mask (``np.isin`` costs ~35 µs)."""
        if joints is None:
            return q_idx
        own = np.zeros(self.nq, dtype=bool)
        own[self._indices(joints, "q")] = True
        return q_idx[own[q_idx]]

    def _limit_coordinates(
        self, joints: str | Sequence[str] | None
    ) -> tuple[np.ndarray, list[str]]:
        """Indices into ``q`` of the bounded coordinates (of ``joints``, default all) and
        their joints' names."""
        q_idx = self._of_joints(self.bounded_coordinates()[0], joints)
        return q_idx, [self.coordinate_joints[i] for i in q_idx]

    def check_limits(
        self,
        q: ArrayLike,
        name: str = "q",
        *,
        joints: str | Sequence[str] | None = None,
        tolerance: float = 1e-9,
    ) -> FloatArray:
        """``q`` ``(nq,)`` (checked as by :meth:`check_q`) if every bounded coordinate (of
        ``joints``, default all) is within its position limits (± ``tolerance``), else a
        :class:`~cbopt.errors.LimitError` naming each joint, its value and its limits — and
        saying so when the values look like degrees (outside the limits as radians, inside
        them once converted)."""
        q = self.check_q(q, name)
        # first the one-DOF coordinates of joints against the limits as they are now (a
        # coordinate without limits, ±1e308, passes any finite value): the usual case
        idx = self._one_dof_of(joints)
        values = q[idx]
        if not (
            (values < self.model.lowerPositionLimit[idx] - tolerance)
            | (values > self.model.upperPositionLimit[idx] + tolerance)
        ).any():
            return q
        idx, owners = self._limit_coordinates(joints)
        lo, hi = self.model.lowerPositionLimit[idx], self.model.upperPositionLimit[idx]
        values = q[idx]
        out = np.flatnonzero((values < lo - tolerance) | (values > hi + tolerance))
        if not out.size:
            return q
        violations = tuple((owners[k], float(values[k]), float(lo[k]), float(hi[k])) for k in out)
        shown = "; ".join(f"{j} = {v:.6g} outside [{a:.6g}, {b:.6g}]" for j, v, a, b in violations)
        radians = np.deg2rad(values[out])
        degrees = np.all((radians >= lo[out]) & (radians <= hi[out]))
        hint = (
            " — these look like degrees (converted to radians they are within the limits); "
            "angles are in radians"
            if degrees
            else ""
        )
        raise LimitError(f"{name}: {shown}{hint}", violations)

    def clip_to_limits(
        self, q: ArrayLike, name: str = "q", *, joints: str | Sequence[str] | None = None
    ) -> tuple[FloatArray, tuple[str, ...]]:
        """``q`` with every bounded coordinate (of ``joints``) clipped into its limits, and
        the names of the joints that were clipped (for the caller to report)."""
        q = self.check_q(q, name).copy()
        idx, owners = self._limit_coordinates(joints)
        lo, hi = self.model.lowerPositionLimit[idx], self.model.upperPositionLimit[idx]
        clipped = np.clip(q[idx], lo, hi)
        moved = np.flatnonzero(clipped != q[idx])
        q[idx] = clipped
        return q, tuple(dict.fromkeys(owners[k] for k in moved))

    # ------------------------------------------------------------------ kinematics
    def frame_placement(self, q: ArrayLike, frame: str) -> pin.SE3:
        """World placement ``oMf(q)`` of a frame (a copy)."""
        fid = self._frame_id(frame)
        pin.framesForwardKinematics(self.model, self.data, self.check_q(q))
        return pin.SE3(self.data.oMf[fid])

    def frame_position(self, q: ArrayLike, frame: str) -> FloatArray:
        """World position of a frame's origin, shape ``(3,)``."""
        fid = self._frame_id(frame)
        pin.framesForwardKinematics(self.model, self.data, self.check_q(q))
        return self.data.oMf[fid].translation.copy()

    def frame_jacobian(self, q: ArrayLike, frame: str) -> FloatArray:
        """Frame Jacobian ``J(q)``, shape ``(6, nv)``, rows (linear; angular), expressed in
        the world-aligned frame at the frame origin: ``[ṗ; ω] = J(q) v``."""
        fid = self._frame_id(frame)
        return pin.computeFrameJacobian(self.model, self.data, self.check_q(q), fid, _WORLD_ALIGNED)

    def frame_velocity(self, q: ArrayLike, v: ArrayLike, frame: str) -> FloatArray:
        """World-aligned spatial velocity ``[ṗ; ω] = J(q) v`` of a frame, shape ``(6,)``."""
        fid = self._frame_id(frame)
        pin.forwardKinematics(self.model, self.data, self.check_q(q), self.check_v(v))
        vel = pin.getFrameVelocity(self.model, self.data, fid, _WORLD_ALIGNED)
        return vel.vector.copy()

    def frame_acceleration_drift(self, q: ArrayLike, v: ArrayLike, frame: str) -> FloatArray:
        """``J̇(q, v) v``: the frame's classical acceleration at zero joint acceleration,
        shape ``(6,)`` (so that ``[p̈; ω̇] = J a + J̇ v``)."""
        fid = self._frame_id(frame)
        q, v = self.check_q(q), self.check_v(v)
        pin.forwardKinematics(self.model, self.data, q, v, np.zeros(self.model.nv))
        acc = pin.getFrameClassicalAcceleration(self.model, self.data, fid, _WORLD_ALIGNED)
        return acc.vector.copy()

    def com(self, q: ArrayLike) -> FloatArray:
        """Centre of mass of the whole robot in the world frame, shape ``(3,)``."""
        return pin.centerOfMass(self.model, self.data, self.check_q(q))

    def com_jacobian(self, q: ArrayLike) -> FloatArray:
        """Jacobian of the centre of mass, shape ``(3, nv)``: ``ċ = J_c(q) v``."""
        return pin.jacobianCenterOfMass(self.model, self.data, self.check_q(q)).copy()

    def integrate(self, q: ArrayLike, dq: ArrayLike) -> FloatArray:
        """``q ⊕ dq``: the configuration reached from ``q`` by the tangent step ``dq``."""
        return pin.integrate(self.model, self.check_q(q), self.check_v(dq, "dq"))

    def difference(self, q_from: ArrayLike, q_to: ArrayLike) -> FloatArray:
        """``q_to ⊖ q_from``: the tangent vector taking ``q_from`` to ``q_to``, ``(nv,)``."""
        return pin.difference(
            self.model, self.check_q(q_from, "q_from"), self.check_q(q_to, "q_to")
        )

    def difference_jacobian(self, q_from: ArrayLike, q_to: ArrayLike) -> FloatArray:
        """``∂(q_to ⊖ q_from)/∂q_to``, shape ``(nv, nv)``: the identity for revolute,
        prismatic and continuous joints, the SE(3) log Jacobian for a floating base."""
        q_from, q_to = self.check_q(q_from, "q_from"), self.check_q(q_to, "q_to")
        return pin.dDifference(self.model, q_from, q_to, pin.ARG1)

    @property
    def flat_tangent(self) -> bool:
        """Whether every joint has one velocity DOF (revolute, prismatic, continuous), so
        that ``∂(q ⊖ q_ref)/∂q`` is the identity everywhere (no floating base, no ball)."""
        return all(self.model.nvs[j] == 1 for j in self._joint_ids.values())

    def bounded_coordinates(self) -> tuple[np.ndarray, np.ndarray]:
        """``(q_idx, v_idx)``: the coordinates that have position limits, paired so that
        ``q[q_idx]`` moves with ``v[v_idx]`` — one-DOF joints (``nq = nv``) whose limits
        are finite and below 1e10. Continuous joints (cos/sin) and floating bases have
        none."""
        q_idx, v_idx = self._one_dof_coordinates
        lo, hi = self.model.lowerPositionLimit[q_idx], self.model.upperPositionLimit[q_idx]
        bounded = (np.abs(lo) < 1e10) & (np.abs(hi) < 1e10)  # the limits as they are now
        return q_idx[bounded], v_idx[bounded]

    def kinematics(self, q: ArrayLike, v: ArrayLike | None = None) -> Kinematics:
        """A :class:`Kinematics` snapshot of the state ``(q, v)``: one forward pass for
        every frame placement and Jacobian that a set of controllers reads at one tick."""
        return Kinematics(self, self.check_q(q), None if v is None else self.check_v(v))

    def geometry_bounds(self, q: ArrayLike) -> tuple[FloatArray, FloatArray]:
        """Axis-aligned world box ``(lower, upper)`` around the robot's collision geometry
        (visual geometry if there is none) at ``q``, from coal's local bounding boxes."""
        geom = self.collision_model if self.collision_model is not None else self.visual_model
        if geom is None or not geom.geometryObjects:
            pin.framesForwardKinematics(self.model, self.data, self.check_q(q))
            points = np.array([self.data.oMf[i].translation for i in self._frame_ids.values()])
            return points.min(axis=0), points.max(axis=0)
        geom_data = geom.createData()
        pin.updateGeometryPlacements(self.model, self.data, geom, geom_data, self.check_q(q))
        corners = []
        for obj, placement in zip(geom.geometryObjects, geom_data.oMg, strict=True):
            obj.geometry.computeLocalAABB()
            box = obj.geometry.aabb_local
            local = np.array([[x, y, z] for x in (box.min_[0], box.max_[0])
                              for y in (box.min_[1], box.max_[1])
                              for z in (box.min_[2], box.max_[2])])  # fmt: skip
            local = local * np.asarray(obj.meshScale)
            corners.append(local @ placement.rotation.T + placement.translation)
        points = np.concatenate(corners)
        return points.min(axis=0), points.max(axis=0)

    # ------------------------------------------------------------------ dynamics
    def mass_matrix(self, q: ArrayLike) -> FloatArray:
        """Joint-space inertia matrix ``M(q)``, shape ``(nv, nv)``, symmetric (CRBA)."""
        M = pin.crba(self.model, self.data, self.check_q(q))
        return np.triu(M) + np.triu(M, 1).T

    def gravity(self, q: ArrayLike) -> FloatArray:
        """Generalised gravity torques ``g(q)``, shape ``(nv,)``."""
        return pin.computeGeneralizedGravity(self.model, self.data, self.check_q(q))

    def nonlinear_effects(self, q: ArrayLike, v: ArrayLike) -> FloatArray:
        """``C(q, v) v + g(q)``, shape ``(nv,)``."""
        q, v = self.check_q(q), self.check_v(v)
        return _finite(pin.nonLinearEffects(self.model, self.data, q, v), "C(q, v) v + g(q)", "v")

    def inverse_dynamics(self, q: ArrayLike, v: ArrayLike, a: ArrayLike) -> FloatArray:
        """``τ = M(q) a + C(q, v) v + g(q)`` (RNEA).

        Takes one state (``q`` shape ``(nq,)``, ``v`` and ``a`` shape ``(nv,)``) and returns
        ``(nv,)``, or a whole trajectory (``(n_steps, nq)``, ``(n_steps, nv)`` twice) and
        returns ``(n_steps, nv)``.
        """
        m = self.model
        if np.ndim(q) == 2:
            q, v, a = self._trajectory(q, v, a)
            data, rnea = self.data, pin.rnea
            tau = np.array([rnea(m, data, *state) for state in zip(q, v, a, strict=True)])
            return _finite(tau.reshape(-1, m.nv), "inverse dynamics τ", "v and a")
        if np.ndim(q) != 1:
            raise ShapeError(f"q must have shape (nq,) or (n_steps, nq), got {np.shape(q)}")
        q, v, a = self._state(q, v, a, "a")
        return _finite(pin.rnea(m, self.data, q, v, a), "inverse dynamics τ", "v and a")

    def inverse_dynamics_derivatives(
        self, q: ArrayLike, v: ArrayLike, a: ArrayLike
    ) -> tuple[FloatArray, FloatArray, FloatArray]:
        """Analytical partial derivatives of :meth:`inverse_dynamics`: ``(∂τ/∂q, ∂τ/∂v,
        ∂τ/∂a = M(q))`` (Carpentier & Mansard 2018, ``computeRNEADerivatives``).

        Each is ``(nv, nv)`` for one state, or ``(n_steps, nv, nv)`` for a trajectory (same
        inputs as :meth:`inverse_dynamics`). ``∂τ/∂q`` is taken in the tangent space: its
        column ``k`` is the change of ``τ`` along ``q ⊕ ε e_k`` (for a continuous joint, the
        derivative with respect to its angle).
        """
        _, dq, dv, da = self.inverse_dynamics_and_derivatives(q, v, a)
        return dq, dv, da

    def inverse_dynamics_and_derivatives(
        self, q: ArrayLike, v: ArrayLike, a: ArrayLike
    ) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray]:
        """``(τ, ∂τ/∂q, ∂τ/∂v, ∂τ/∂a)``: :meth:`inverse_dynamics` and
        :meth:`inverse_dynamics_derivatives` in one pass (``computeRNEADerivatives`` also
        leaves the RNEA's ``τ`` in its data), for one state or a trajectory (shapes as
        there)."""
        m, d = self.model, self.data
        if np.ndim(q) == 2:
            q, v, a = self._trajectory(q, v, a)
            n, derivatives = q.shape[0], pin.computeRNEADerivatives
            tau, out = np.empty((n, m.nv)), np.empty((n, 3, m.nv, m.nv))
            # the algorithm writes into these arrays of its data at every call: copied out
            dq, dv, da, t = d.dtau_dq, d.dtau_dv, d.M, d.tau
            for row, torque, state in zip(out, tau, zip(q, v, a, strict=True), strict=True):
                derivatives(m, d, *state)
                row[0], row[1], row[2], torque[...] = dq, dv, da, t
            tau = _finite(tau, "inverse dynamics τ", "v and a")
            return tau, out[:, 0], out[:, 1], out[:, 2]
        if np.ndim(q) != 1:
            raise ShapeError(f"q must have shape (nq,) or (n_steps, nq), got {np.shape(q)}")
        q, v, a = self.check_q(q), self.check_v(v), self.check_v(a, "a")
        dq, dv, da = pin.computeRNEADerivatives(m, d, q, v, a)
        tau = _finite(d.tau.copy(), "inverse dynamics τ", "v and a")
        return tau, dq.copy(), dv.copy(), da.copy()

    def _trajectory(
        self, q: ArrayLike, v: ArrayLike, a: ArrayLike
    ) -> tuple[FloatArray, FloatArray, FloatArray]:
        """A trajectory's ``q`` (``(n_steps, nq)``), ``v`` and ``a`` (``(n_steps, nv)``) checked
        as wholes: finite float64 arrays of those shapes, every sample's unit-norm parts of
        norm 1 within ``NORM_TOLERANCE`` (as :meth:`check_q`, the first bad sample named)."""
        q = as_array(q, "q", (None, self.nq))
        n = q.shape[0]
        v, a = as_array(v, "v", (n, self.nv)), as_array(a, "a", (n, self.nv))
        for _, idx in self._unit_parts:
            bad = np.flatnonzero(np.abs(np.linalg.norm(q[:, idx], axis=1) - 1.0) > NORM_TOLERANCE)
            if bad.size:
                self._raise_unnormalised(q[bad[0]], f"q[{bad[0]}]")
        return q, v, a

    def kinematic_tree(self) -> tuple[TreeJoint, ...]:
        """The joints in model order (parents first) with their placements, axes and bodies
        as plain numbers (:class:`TreeJoint`): what a dynamics algorithm written outside
        Pinocchio needs, e.g. the symbolic RNEA of :mod:`cbopt.dynamics.symbolic`.

        Only one-DOF revolute, continuous and prismatic joints are described; any other
        joint (spherical, free-flyer, planar, helical, mimic …) raises :class:`ModelError`.
        """
        m = self.model
        tree: list[TreeJoint] = []
        for j in range(1, m.njoints):
            joint = m.joints[j]
            short = joint.shortname()
            if short not in _ONE_DOF_JOINTS:
                raise ModelError(
                    f"{self.name}: joint {m.names[j]!r} is a {short}; the kinematic tree "
                    f"describes revolute, continuous and prismatic joints only"
                )
            kind, index = _ONE_DOF_JOINTS[short]
            axis = np.eye(3)[index] if index is not None else np.array(joint.extract().axis)
            placement, body = m.jointPlacements[j], m.inertias[j]
            tree.append(
                TreeJoint(
                    name=m.names[j],
                    kind=kind,
                    axis=axis / np.linalg.norm(axis),
                    parent=int(m.parents[j]) - 1,
                    rotation=placement.rotation.copy(),
                    translation=placement.translation.copy(),
                    mass=float(body.mass),
                    com=body.lever.copy(),
                    inertia=body.inertia.copy(),
                    iq=int(m.idx_qs[j]),
                    iv=int(m.idx_vs[j]),
                    armature=float(m.armature[m.idx_vs[j]]),
                )
            )
        return tuple(tree)

    def forward_dynamics(self, q: ArrayLike, v: ArrayLike, tau: ArrayLike) -> FloatArray:
        """``a = M(q)⁻¹ (τ − C(q, v) v − g(q))`` (ABA), shape ``(nv,)``."""
        q, v, tau = self._state(q, v, tau, "tau")
        return _finite(pin.aba(self.model, self.data, q, v, tau), "forward dynamics a", "v and τ")

    def __repr__(self) -> str:
        return (
            f"RobotModel({self.name!r}, nq={self.nq}, nv={self.nv}, "
            f"groups={list(self.groups)}, frames={len(self.frames)})"
        )


def _check_urdf_inertials(path: Path) -> None:
    """Every ``<inertial>`` of the URDF at ``path`` physical: a finite mass > 0, a finite
    origin and inertia (Pinocchio's parser reads ``nan``/``inf`` as 0 and keeps a negative
    mass, so they are checked in the file itself; the matrix's physical consistency is
    :meth:`RobotModel._check_inertias`'s)."""
    try:
        root = ElementTree.parse(path).getroot()
    except ElementTree.ParseError as exc:
        raise ModelError(f"cannot load URDF {path}: {exc}") from exc
    for link in root.iter("link"):
        inertial = link.find("inertial")
        if inertial is None:
            continue
        where = f"URDF {path}: link {link.get('name')!r}"
        mass = inertial.find("mass")
        value = _urdf_number(None if mass is None else mass.get("value"), f"{where} mass")
        if not value > 0:
            raise ModelError(f"{where} has mass {value:g} kg; expected a finite mass > 0")
        inertia = inertial.find("inertia")
        for key in ("ixx", "ixy", "ixz", "iyy", "iyz", "izz"):
            _urdf_number(None if inertia is None else inertia.get(key), f"{where} inertia {key}")
        origin = inertial.find("origin")
        for text in ("" if origin is None else origin.get("xyz", "")).split():
            _urdf_number(text, f"{where} centre of mass")


def _urdf_number(text: str | None, what: str) -> float:
    try:
        value = float(text) if text is not None else math.nan
    except ValueError:
        value = math.nan
    if not math.isfinite(value):
        raise ModelError(f"{what} is {text!r}; expected a finite number")
    return value


def _finite(value: FloatArray, what: str, inputs: str) -> FloatArray:
    """``value`` if every entry is finite, else a :class:`NumericalError` saying that the
    (finite) ``inputs`` are too large for ``what`` to be represented."""
    if not math.isfinite(sum(value.ravel().tolist())) and not np.isfinite(value).all():
        raise NumericalError(
            f"{what} is not finite (overflow): {inputs} are too large for float64 "
            f"(largest |{what.split()[-1]}| would exceed 1.8e308); expected physical magnitudes"
        )
    return value


def _vector_or_rows(
    value: ArrayLike, name: str, width: int, what: str, *, whole: tuple[str, int] | None = None
) -> FloatArray:
    """``value`` as a finite float64 array of shape ``(width,)`` or ``(n_steps, width)``,
    else a :class:`ShapeError` naming both shapes and what they hold (and, when ``value``
    has ``whole = (name, size)`` columns, that it already covers the whole robot)."""
    try:
        arr = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise InputError(f"{name} must be numeric array-like, got {type(value).__name__}") from exc
    if arr.ndim not in (1, 2) or arr.shape[-1] != width:
        hint = ""
        if whole is not None and arr.ndim in (1, 2) and arr.shape[-1] == whole[1]:
            hint = f": that is already the whole robot ({whole[0]} = {whole[1]}), nothing to expand"
        raise ShapeError(
            f"{name} must have shape ({width},) or (n_steps, {width}) ({what}), "
            f"got {arr.shape}{hint}"
        )
    return as_array(arr, name, arr.shape)


def foreign_geometry(model: pin.Model, geometry: pin.GeometryModel | None) -> list[str]:
    """The geometry objects of ``geometry`` whose parent joint or frame is not in ``model``
    (a geometry model built for the model before it was reduced)."""
    if geometry is None:
        return []
    return [g.name for g in geometry.geometryObjects
            if g.parentJoint >= model.njoints or g.parentFrame >= model.nframes]  # fmt: skip


class Kinematics:
    """Kinematic quantities of one state ``(q, v)``, computed once and read many times.

    Built by :meth:`RobotModel.kinematics` (``robot``, ``q``, ``v``: the model and the
    state, ``v`` ``None`` for zero). The first pass computes every joint placement,
    joint Jacobian and frame placement at ``q``; the centre of mass and the acceleration
    drifts ``J̇(q, v) v`` (which need ``v``) are computed on first request. Every snapshot
    of a model shares one ``pinocchio.Data`` of its own (separate from
    :attr:`RobotModel.data`); a snapshot that another one has overwritten recomputes
    itself transparently, so results are always those of its own ``(q, v)``. Arrays
    returned are copies. Frames are named as in :attr:`RobotModel.frames`.
    """

    __slots__ = ("_com", "_drift", "_frame_ids", "_oMf", "_robot", "_stamp", "q", "v")

    def __init__(self, robot: RobotModel, q: FloatArray, v: FloatArray | None) -> None:
        self._robot = robot
        self._frame_ids = robot._frame_ids
        self.q, self.v = q, v
        self._pass()

    def _pass(self) -> None:
        robot = self._robot
        data = robot._kinematics_data
        if data is None:
            data = robot._kinematics_data = robot.model.createData()
        robot._kinematics_stamp = stamp = robot._kinematics_stamp + 1
        pin.computeJointJacobians(robot.model, data, self.q)
        pin.updateFramePlacements(robot.model, data)
        self._oMf = data.oMf
        self._stamp = stamp
        self._com = self._drift = False

    def _data(self) -> pin.Data:
        if self._robot._kinematics_stamp != self._stamp:
            self._pass()
        return self._robot._kinematics_data

    def _need_v(self, what: str) -> FloatArray:
        if self.v is None:
            raise InputError(f"{what} needs the joint velocity: build with kinematics(q, v)")
        return self.v

    def _placement(self, frame: str) -> pin.SE3:
        try:
            fid = self._frame_ids[frame]
        except KeyError:
            fid = self._robot._frame_id(frame)  # raises the named error
        if self._robot._kinematics_stamp != self._stamp:
            self._pass()
        return self._oMf[fid]

    def placement(self, frame: str) -> pin.SE3:
        """World placement of a frame (a copy)."""
        return pin.SE3(self._placement(frame))

    def position(self, frame: str) -> FloatArray:
        """World position of a frame, shape ``(3,)``."""
        return self._placement(frame).translation.copy()

    def rotation(self, frame: str) -> FloatArray:
        """World orientation of a frame, shape ``(3, 3)``."""
        return self._placement(frame).rotation.copy()

    def jacobian(self, frame: str) -> FloatArray:
        """World-aligned frame Jacobian ``[ṗ; ω] = J v``, shape ``(6, nv)``."""
        fid = self._robot._frame_id(frame)
        return pin.getFrameJacobian(self._robot.model, self._data(), fid, _WORLD_ALIGNED)

    def local_jacobian(self, frame: str) -> FloatArray:
        """Frame Jacobian in the frame's own axes (its body velocity ``V = J_loc v``),
        ``J_loc = diag(Rᵀ, Rᵀ) J``, shape ``(6, nv)``."""
        fid = self._robot._frame_id(frame)
        return pin.getFrameJacobian(self._robot.model, self._data(), fid, _LOCAL)

    def drift(self, frame: str) -> FloatArray:
        """``J̇(q, v) v``, the frame's classical acceleration at ``a = 0``, shape ``(6,)``."""
        fid = self._robot._frame_id(frame)
        data = self._data()
        if not self._drift:
            v = self._need_v("drift")
            pin.forwardKinematics(self._robot.model, data, self.q, v, np.zeros_like(v))
            self._drift = True
        acc = pin.getFrameClassicalAcceleration(self._robot.model, data, fid, _WORLD_ALIGNED)
        return acc.vector.copy()

    def difference(self, q_ref: FloatArray) -> FloatArray:
        """``q ⊖ q_ref`` (tangent vector from ``q_ref`` to this snapshot's ``q``), ``(nv,)``.
        ``q_ref`` must be a valid configuration (checked by the caller)."""
        return pin.difference(self._robot.model, q_ref, self.q)

    def difference_jacobian(self, q_ref: FloatArray) -> FloatArray:
        """``∂(q ⊖ q_ref)/∂q`` at this snapshot, ``(nv, nv)`` (``q_ref`` as above)."""
        return pin.dDifference(self._robot.model, q_ref, self.q, pin.ARG1)

    def _com_pass(self) -> pin.Data:
        data = self._data()
        if not self._com:
            pin.jacobianCenterOfMass(self._robot.model, data, self.q)
            self._com = True
        return data

    def com(self) -> FloatArray:
        """Centre of mass in the world frame, shape ``(3,)``."""
        return self._com_pass().com[0].copy()

    def com_jacobian(self) -> FloatArray:
        """Centre-of-mass Jacobian ``ċ = J_c v``, shape ``(3, nv)``."""
        return self._com_pass().Jcom.copy()

    def com_drift(self) -> FloatArray:
        """``J̇_c(q, v) v``, the centre-of-mass acceleration at ``a = 0``, shape ``(3,)``."""
        v = self._need_v("com_drift")
        data = self._data()
        pin.centerOfMass(self._robot.model, data, self.q, v, np.zeros_like(v))
        self._com = self._drift = False  # the pass above rewrote the com and kinematics
        return data.acom[0].copy()

"""Objects in the simulated scene: a table, a free box, and obstacles that come and go.

Every object is a rigid primitive with a pose in the world frame (x forward, y left, z up,
metres), a Coulomb friction coefficient μ and a colour, and gives its coal collision
geometry with :meth:`geometry`. The shape kinds and their ``dims`` are

- ``"sphere"``: ``(radius,)``,
- ``"box"``: ``(size_x, size_y, size_z)`` (full edge lengths, centred on the pose),
- ``"capsule"``: ``(radius, length)``: a cylinder of ``length`` along the pose's z axis
  capped by two half spheres (coal's ``Capsule(radius, length)``).

The :class:`Floor` (the half space z ≤ 0) and the :class:`Table` are fixed (the table's
top slab is its collision geometry; its legs are drawn only). The :class:`Box` is a
free-floating rigid body of uniform density that the simulator moves. An
:class:`Obstacle` is fixed, and present from ``appear_at`` (default: from the start)
until ``remove_at`` (default: never). A :class:`World` holds them and checks that no two
objects start inside each other. Ready-made worlds: :meth:`World.ubot_box_task` and
:meth:`World.two_link_arm_obstacle`.

Poses are ``pinocchio.SE3``; wherever a pose is asked for, a position ``(3,)``, a 4×4
homogeneous matrix or an ``SE3`` is accepted.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Iterator, Sequence
from dataclasses import dataclass, field, replace
from typing import Any, Protocol

import coal
import numpy as np
import pinocchio as pin
from numpy.typing import ArrayLike

from cbopt.checks import as_array, positive, rotation_defects
from cbopt.errors import InputError, UnknownNameError

RGBA = tuple[float, float, float, float]

#: Shape kind → names of its ``dims`` (for messages).
SHAPES: dict[str, tuple[str, ...]] = {
    "sphere": ("radius",),
    "box": ("size_x", "size_y", "size_z"),
    "capsule": ("radius", "length"),
}

#: Largest interpenetration (m) tolerated between objects at the start.
OVERLAP_TOLERANCE = 1e-6

TABLE_COLOR: RGBA = (0.62, 0.45, 0.28, 1.0)
BOX_COLOR: RGBA = (0.86, 0.72, 0.42, 1.0)
OBSTACLE_COLOR: RGBA = (0.45, 0.3, 0.65, 0.9)


def as_pose(value: pin.SE3 | ArrayLike, name: str = "pose") -> pin.SE3:
    """``value`` as a new ``pinocchio.SE3``: an ``SE3``, a position ``(3,)`` (no rotation)
    or a 4×4 homogeneous matrix whose rotation block is orthonormal."""
    if isinstance(value, pin.SE3):
        pose = pin.SE3(value)
    else:
        arr = np.asarray(value, dtype=float) if not isinstance(value, str) else None
        if arr is not None and arr.shape == (3,):
            pose = pin.SE3(np.eye(3), as_array(arr, name, (3,)))
        elif arr is not None and arr.shape == (4, 4):
            arr = as_array(arr, name, (4, 4))
            if not np.allclose(arr[3], [0, 0, 0, 1]):
                raise InputError(f"{name}: last row of a homogeneous matrix must be 0 0 0 1")
            pose = pin.SE3(arr[:3, :3].copy(), arr[:3, 3].copy())
        else:
            raise InputError(
                f"{name} must be a pinocchio.SE3, a position (3,) or a 4×4 matrix, "
                f"got {type(value).__name__} {getattr(arr, 'shape', '')}"
            )
    # RᵀR = I as numpy.allclose(atol=1e-9) judged it (|·| ≤ 1e-9 + 1e-5 |I_ij|), on floats
    diagonal, off, determinant = rotation_defects(pose.rotation)
    if not (
        diagonal <= 1e-9 + 1e-5
        and off <= 1e-9
        and all(map(math.isfinite, pose.translation.tolist()))
    ):
        raise InputError(f"{name} must have a finite, orthonormal rotation")
    if determinant < 0:
        raise InputError(f"{name} rotation must be proper (det = +1), got a reflection")
    return pose


def _check_dims(shape: str, dims: Sequence[float], name: str) -> tuple[float, ...]:
    if shape not in SHAPES:
        raise UnknownNameError(f"shape of {name}", shape, list(SHAPES))
    labels = SHAPES[shape]
    try:
        values = tuple(float(d) for d in dims)
    except (TypeError, ValueError) as exc:
        raise InputError(f"{name}: dims must be numbers {labels}, got {dims!r}") from exc
    if len(values) != len(labels):
        raise InputError(f"{name}: a {shape} needs dims {labels}, got {values}")
    for label, value in zip(labels, values, strict=True):
        positive(value, f"{name} {label}")
    return values


def make_geometry(shape: str, dims: Sequence[float]) -> coal.CollisionGeometry:
    """A new coal primitive of ``shape`` with ``dims`` (see the module docstring)."""
    if shape == "sphere":
        return coal.Sphere(dims[0])
    if shape == "box":
        return coal.Box(*dims)
    if shape == "capsule":
        return coal.Capsule(dims[0], dims[1])
    raise UnknownNameError("shape", shape, list(SHAPES))


def _check_color(color: Sequence[float], name: str) -> RGBA:
    rgba = tuple(float(c) for c in color)
    if len(rgba) != 4 or not all(0.0 <= c <= 1.0 for c in rgba):
        raise InputError(f"{name}: color must be 4 numbers (r, g, b, a) in [0, 1], got {color}")
    return rgba


def _check_friction(mu: float, name: str) -> float:
    return positive(mu, f"{name} friction", allow_zero=True)


class WorldObject(Protocol):
    """What the simulator and the scene need of an object (read-only: the objects are
    frozen dataclasses)."""

    @property
    def name(self) -> str: ...

    @property
    def friction(self) -> float: ...

    @property
    def color(self) -> RGBA: ...

    @property
    def shape(self) -> str: ...

    @property
    def dims(self) -> tuple[float, ...]: ...

    @property
    def pose(self) -> pin.SE3: ...

    def geometry(self) -> coal.CollisionGeometry: ...


@dataclass(frozen=True, eq=False)
class Table:
    """A fixed table: a top slab of ``size`` (x, y) and ``thickness`` whose upper surface is
    at ``height``, centred at ``position`` (x, y); four legs are drawn, not collided.

    Parameters are in metres; ``friction`` is the Coulomb coefficient μ of its surface,
    ``color`` its RGBA and ``name`` its name in the world.
    """

    height: float = 0.2
    size: tuple[float, float] = (0.4, 0.6)
    position: tuple[float, float] = (0.36, 0.0)
    thickness: float = 0.03
    friction: float = 0.8
    color: RGBA = TABLE_COLOR
    name: str = "table"

    def __post_init__(self) -> None:
        positive(self.height, "table height")
        size = as_array(self.size, "table size", (2,))
        for s in size:
            positive(s, "table size")
        position = as_array(self.position, "table position", (2,))
        positive(self.thickness, "table thickness")
        if self.thickness > self.height:
            raise InputError(
                f"table thickness {self.thickness} m exceeds its height {self.height} m"
            )
        object.__setattr__(self, "size", (float(size[0]), float(size[1])))
        object.__setattr__(self, "position", (float(position[0]), float(position[1])))
        object.__setattr__(self, "friction", _check_friction(self.friction, "table"))
        object.__setattr__(self, "color", _check_color(self.color, "table"))

    @property
    def shape(self) -> str:
        return "box"

    @property
    def dims(self) -> tuple[float, float, float]:
        """The top slab's edge lengths (x, y, z)."""
        return (self.size[0], self.size[1], self.thickness)

    @property
    def pose(self) -> pin.SE3:
        """Pose of the centre of the top slab."""
        x, y = self.position
        return pin.SE3(np.eye(3), np.array([x, y, self.height - self.thickness / 2]))

    def geometry(self) -> coal.CollisionGeometry:
        return coal.Box(*self.dims)

    def legs(self, width: float = 0.03) -> list[tuple[tuple[float, float, float], pin.SE3]]:
        """The drawn legs: ``(box dims, pose)`` for each corner (not collision geometry)."""
        length = self.height - self.thickness
        out = []
        for sx in (-1, 1):
            for sy in (-1, 1):
                x = self.position[0] + sx * (self.size[0] / 2 - width)
                y = self.position[1] + sy * (self.size[1] / 2 - width)
                out.append(
                    ((width, width, length), pin.SE3(np.eye(3), np.array([x, y, length / 2])))
                )
        return out

    def top_z(self) -> float:
        """Height of the top surface (m)."""
        return self.height


@dataclass(frozen=True, eq=False)
class Box:
    """A free-floating rigid box of uniform density.

    Parameters
    ----------
    size
        Edge lengths (x, y, z) in the box frame, m.
    mass
        kg; the inertia is that of a solid box, ``I = m/12 · diag(b²+c², a²+c², a²+b²)``.
    pose
        Initial pose of the box centre (SE3, position or 4×4 matrix).
    friction
        Coulomb coefficient μ of its faces.
    color, name
        RGBA in [0, 1] for scenes and figures; its name in the world and in messages.
    """

    size: tuple[float, float, float] = (0.16, 0.16, 0.16)
    mass: float = 1.5
    pose: pin.SE3 = field(default_factory=lambda: pin.SE3(np.eye(3), np.array([0, 0, 0.08])))
    friction: float = 0.8
    color: RGBA = BOX_COLOR
    name: str = "box"

    def __post_init__(self) -> None:
        object.__setattr__(self, "size", _check_dims("box", self.size, self.name))
        positive(self.mass, f"{self.name} mass")
        object.__setattr__(self, "mass", float(self.mass))
        object.__setattr__(self, "pose", as_pose(self.pose, f"{self.name} pose"))
        object.__setattr__(self, "friction", _check_friction(self.friction, self.name))
        object.__setattr__(self, "color", _check_color(self.color, self.name))

    @classmethod
    def on(
        cls,
        table: Table,
        xy: ArrayLike,
        *,
        yaw: float = 0.0,
        size: tuple[float, float, float] = (0.16, 0.16, 0.16),
        mass: float = 1.5,
        **kwargs: Any,
    ) -> Box:
        """A box resting on ``table``'s top at ``xy`` (m), turned by ``yaw`` (rad) about z."""
        xy = as_array(xy, "xy", (2,))
        z = table.top_z() + float(size[2]) / 2
        pose = pin.SE3(pin.utils.rotate("z", float(yaw)), np.array([xy[0], xy[1], z]))
        return cls(size=size, mass=mass, pose=pose, **kwargs)

    @property
    def shape(self) -> str:
        return "box"

    @property
    def dims(self) -> tuple[float, ...]:
        return self.size

    def geometry(self) -> coal.CollisionGeometry:
        return coal.Box(*self.size)

    def inertia(self) -> pin.Inertia:
        """Spatial inertia about the box centre (solid box of uniform density)."""
        return pin.Inertia.FromBox(self.mass, *self.size)


@dataclass(frozen=True, eq=False)
class Obstacle:
    """A fixed obstacle, present for ``appear_at ≤ t < remove_at``.

    Build one with :meth:`sphere`, :meth:`box` or :meth:`capsule` (which set ``shape``,
    ``"sphere"``, ``"box"`` or ``"capsule"``, and its ``dims`` in m: radius, edge lengths,
    or radius and length), given its ``name`` and ``pose`` (world frame). ``appear_at=None``
    means present from the start, ``remove_at=None`` never removed (seconds of simulated
    time). ``friction`` is its Coulomb coefficient, ``color`` its RGBA. The simulator can
    also add or remove an obstacle by a call during a run.
    """

    name: str
    shape: str
    dims: tuple[float, ...]
    pose: pin.SE3
    appear_at: float | None = None
    remove_at: float | None = None
    friction: float = 0.5
    color: RGBA = OBSTACLE_COLOR

    def __post_init__(self) -> None:
        if not isinstance(self.name, str) or not self.name:
            raise InputError(f"obstacle name must be a non-empty string, got {self.name!r}")
        object.__setattr__(self, "dims", _check_dims(self.shape, self.dims, self.name))
        object.__setattr__(self, "pose", as_pose(self.pose, f"{self.name} pose"))
        for attr in ("appear_at", "remove_at"):
            value = getattr(self, attr)
            if value is not None:
                object.__setattr__(
                    self, attr, positive(value, f"{self.name} {attr}", allow_zero=True)
                )
        if (
            self.appear_at is not None
            and self.remove_at is not None
            and self.remove_at <= self.appear_at
        ):
            raise InputError(
                f"{self.name}: remove_at = {self.remove_at} s must come after "
                f"appear_at = {self.appear_at} s"
            )
        object.__setattr__(self, "friction", _check_friction(self.friction, self.name))
        object.__setattr__(self, "color", _check_color(self.color, self.name))

    @classmethod
    def sphere(cls, name: str, radius: float, position: ArrayLike, **kwargs: Any) -> Obstacle:
        """A sphere of ``radius`` (m) centred at ``position``."""
        return cls(name, "sphere", (radius,), as_pose(position, f"{name} position"), **kwargs)

    @classmethod
    def box(
        cls, name: str, size: Sequence[float], pose: pin.SE3 | ArrayLike, **kwargs: Any
    ) -> Obstacle:
        """A box of edge lengths ``size`` (x, y, z in its frame, m) centred on ``pose``."""
        return cls(name, "box", tuple(size), as_pose(pose, f"{name} pose"), **kwargs)

    @classmethod
    def capsule(
        cls,
        name: str,
        radius: float,
        length: float,
        pose: pin.SE3 | ArrayLike,
        **kwargs: Any,
    ) -> Obstacle:
        """A capsule: a cylinder of ``length`` along the pose's z axis with hemispherical
        caps of ``radius`` (m), centred on ``pose``."""
        return cls(name, "capsule", (radius, length), as_pose(pose, f"{name} pose"), **kwargs)

    def present_at(self, t: float) -> bool:
        """Whether the obstacle is scheduled to be present at time ``t`` (s)."""
        appeared = self.appear_at is None or t >= self.appear_at
        return appeared and (self.remove_at is None or t < self.remove_at)

    def geometry(self) -> coal.CollisionGeometry:
        return make_geometry(self.shape, self.dims)


@dataclass(frozen=True, eq=False)
class Floor:
    """The ground: the half space z ≤ 0 (a coal ``Halfspace``), Coulomb coefficient
    ``friction``, ``color`` (RGBA) and ``name``. Scenes show it as a grid."""

    friction: float = 0.8
    color: RGBA = (0.8, 0.8, 0.8, 1.0)
    name: str = "floor"

    def __post_init__(self) -> None:
        object.__setattr__(self, "friction", _check_friction(self.friction, "floor"))
        object.__setattr__(self, "color", _check_color(self.color, "floor"))

    @property
    def shape(self) -> str:
        return "halfspace"

    @property
    def dims(self) -> tuple[float, ...]:
        return ()

    @property
    def pose(self) -> pin.SE3:
        return pin.SE3.Identity()

    def geometry(self) -> coal.CollisionGeometry:
        return coal.Halfspace(0.0, 0.0, 1.0, 0.0)


def _transform(pose: pin.SE3) -> coal.Transform3s:
    return coal.Transform3s(pose.rotation, pose.translation)


def signed_distance(a: WorldObject, b: WorldObject) -> float:
    """Signed distance (m) between two objects at their poses: > 0 apart, < 0 the depth of
    their interpenetration (coal's GJK/EPA)."""
    ga, gb = a.geometry(), b.geometry()
    request, result = coal.DistanceRequest(), coal.DistanceResult()
    return float(coal.distance(ga, _transform(a.pose), gb, _transform(b.pose), request, result))


@dataclass(frozen=True, eq=False)
class World:
    """The environment of a simulation: an optional table, an optional free box, obstacles,
    and a :class:`Floor` (``floor=None`` for none).

    ``gravity`` is the world's gravity vector (m/s²). Object names must be unique. At
    construction the box must not start inside the table or an obstacle present at t = 0
    (an :class:`InputError` names the pair and the depth).
    """

    table: Table | None = None
    box: Box | None = None
    obstacles: tuple[Obstacle, ...] = ()
    gravity: tuple[float, float, float] = (0.0, 0.0, -9.81)
    floor: Floor | None = field(default_factory=lambda: Floor())

    def __post_init__(self) -> None:
        obstacles = tuple(self.obstacles)
        for obstacle in obstacles:
            if not isinstance(obstacle, Obstacle):
                raise InputError(f"obstacles must be Obstacle objects, got {obstacle!r}")
        object.__setattr__(self, "obstacles", obstacles)
        gravity = as_array(self.gravity, "gravity", (3,))
        object.__setattr__(self, "gravity", tuple(float(g) for g in gravity))
        names = [obj.name for obj in self.objects()]
        duplicates = sorted({n for n in names if names.count(n) > 1})
        if duplicates:
            raise InputError(f"world object names must be unique; repeated: {duplicates}")
        if self.box is not None:
            others = [
                o for o in self.fixed_objects() if not isinstance(o, Obstacle) or o.present_at(0.0)
            ]
            for other in others:
                depth = -signed_distance(self.box, other)
                if depth > OVERLAP_TOLERANCE:
                    raise InputError(
                        f"{self.box.name} starts inside {other.name} "
                        f"(interpenetration {depth * 1e3:.2f} mm); move one of them"
                    )

    def objects(self) -> tuple[WorldObject, ...]:
        """Every object: the table, the box, the obstacles, then the floor."""
        out: list[WorldObject] = []
        if self.table is not None:
            out.append(self.table)
        if self.box is not None:
            out.append(self.box)
        out.extend(self.obstacles)
        if self.floor is not None:
            out.append(self.floor)
        return tuple(out)

    def fixed_objects(self) -> tuple[WorldObject, ...]:
        """Every object but the free box."""
        return tuple(o for o in self.objects() if o is not self.box)

    def __iter__(self) -> Iterator[WorldObject]:
        return iter(self.objects())

    def obstacle(self, name: str) -> Obstacle:
        """The obstacle of that name."""
        for obstacle in self.obstacles:
            if obstacle.name == name:
                return obstacle
        raise UnknownNameError("obstacle", name, [o.name for o in self.obstacles])

    def with_obstacles(self, obstacles: Iterable[Obstacle]) -> World:
        """A copy of this world with ``obstacles`` added."""
        return replace(self, obstacles=(*self.obstacles, *obstacles))

    def without_obstacles(self) -> World:
        """A copy of this world with no obstacles."""
        return replace(self, obstacles=())

    # ------------------------------------------------------------------ ready-made worlds
    @classmethod
    def ubot_box_task(
        cls,
        *,
        box_mass: float = 1.5,
        box_size: tuple[float, float, float] = (0.16, 0.16, 0.16),
        box_x: float = 0.30,
        table_height: float = 0.20,
        friction: float = 0.8,
        obstacle: bool = False,
        obstacle_appear_at: float | None = None,
        obstacle_remove_at: float | None = None,
    ) -> World:
        """The uBot box task: a 1.5 kg box on a low table in front of the uBot, centred
        between its hands.

        The uBot's shoulders are at z ≈ 0.55 m, y = ±0.15 m, 0.42 m from the hand centres
        (ball hands, r = 0.04 m). With the defaults the box (0.16 m cube) rests at
        x = 0.30 m on a table 0.20 m high (top 0.40 × 0.60 m, front edge at x = 0.16 m,
        clear of the wheels and of the hands at the home posture): its centre is at
        z = 0.28 m, and the ball hands can squeeze its ±y faces at the centre height and
        lift it by 0.15 m inside the joint limits (checked by the tests with the model).

        Parameters
        ----------
        box_mass, box_size
            Box mass (kg) and edge lengths (m); ``box_size[1]`` is the width between the
            squeezed faces and must stay below the hands' reach (≈ 0.24 m).
        box_x
            Forward distance of the box centre from the robot's origin (m).
        table_height
            Height of the table top (m).
        friction
            μ of the table and the box (the hands' μ is set in the simulator).
        obstacle
            Add ``"left_post"``: a vertical capsule (r = 0.02 m) standing on the table
            between the left hand's home position and the box's left face, in the path of
            the LEFT arm's reach; ``obstacle_appear_at`` / ``obstacle_remove_at`` schedule
            it (seconds; default present throughout).
        """
        table = Table(
            height=table_height, size=(0.40, 0.60), position=(0.36, 0.0), friction=friction
        )
        box = Box.on(table, (box_x, 0.0), size=box_size, mass=box_mass, friction=friction)
        obstacles: list[Obstacle] = []
        if obstacle:
            radius, length = 0.02, 0.16
            y = box_size[1] / 2 + 0.045
            z = table_height + radius + length / 2
            obstacles.append(
                Obstacle.capsule(
                    "left_post",
                    radius,
                    length,
                    (box_x, y, z),
                    appear_at=obstacle_appear_at,
                    remove_at=obstacle_remove_at,
                )
            )
        return cls(table=table, box=box, obstacles=tuple(obstacles))

    @classmethod
    def two_link_arm_obstacle(
        cls,
        *,
        position: tuple[float, float] = (0.85, 0.75),
        radius: float = 0.08,
        appear_at: float | None = None,
        remove_at: float | None = None,
    ) -> World:
        """A world for the planar two-link arm with one fixed sphere obstacle in its plane
        (y = 0), at ``position`` = (x, z) in m (by default in the path of the arm swinging
        up from its home posture), of ``radius`` m, with optional appear/remove times."""
        x, z = (float(p) for p in position)
        sphere = Obstacle.sphere(
            "sphere", radius, (x, 0.0, z), appear_at=appear_at, remove_at=remove_at
        )
        return cls(obstacles=(sphere,))

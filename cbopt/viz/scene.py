"""meshcat 3-D scenes of a robot: show a posture, animate a trajectory, export offline HTML.

The robot is drawn by Pinocchio's ``MeshcatVisualizer``. Every meshcat command is recorded
in-process (the same scene tree the meshcat server keeps), so :meth:`Scene.save_html` writes
one self-contained HTML file (viewer script inlined, commands replayed in order) without a
server or a browser. With ``server=True`` (or a :class:`~cbopt.viz.server.ServerSettings`)
the commands are also forwarded to a live meshcat server whose URL is :attr:`Scene.url`, a
process cbopt owns (:mod:`cbopt.viz.server`): it dies with this process whatever the signal,
every command to it waits at most ``reply_timeout`` seconds and raises
:class:`~cbopt.errors.ServerError` when the server is gone, and :meth:`Scene.close` (or
leaving the ``with`` block) ends it and releases every descriptor it held.

With a :class:`~cbopt.world.World` the scene also draws the table (top and legs), the box
and the obstacles under ``world/``; :meth:`Scene.animate` then moves the box along a
simulated trajectory's ``box_pose`` and shows or hides each obstacle as its
``obstacles_present`` flags say (meshcat ``visible`` tracks).

What the scene says about a task: :meth:`Scene.add_marker` puts a ball at a target,
:meth:`Scene.add_subgoals` one at each subgoal (a frame's position at the subgoal's joint
positions), :meth:`Scene.add_path` and :meth:`Scene.add_frame_path` draw a line (a hand's
path); contact forces are arrows from each link's frame, ``scale`` metres per newton
(:class:`ForceArrows`), in every frame of :meth:`Scene.animate` (``forces=True``) or in
:meth:`Scene.show` (``forces={link: F}``), under one node ``forces`` that the viewer's
controls show or hide. The floor is a grid of short line segments at z = 0 under the robot
(meshcat's own 20 m grid is hidden: a browser drops a line that passes behind the camera,
and its long lines all do, leaving a fan of far segments near the horizon).

Mesh files (example-robot-data's robots) are sent as compact binary meshes,
``mesh_cell`` = 4 mm vertex clustering (:mod:`cbopt.viz.meshes`): a Panda page is 2.2 MB
instead of 15 MB.
"""

from __future__ import annotations

import base64
import contextlib
import html
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import coal
import meshcat
import meshcat.geometry as mg
import numpy as np
import pinocchio as pin
import umsgpack
from meshcat.animation import Animation, AnimationFrameVisualizer
from meshcat.servers.tree import SceneTree, find_node, walk
from numpy.typing import ArrayLike
from pinocchio.visualize import MeshcatVisualizer

from cbopt import files
from cbopt.checks import FloatArray, as_array, as_vector, instance_of, positive
from cbopt.errors import CBOptError, ServerError, ShapeError, VisualizationError
from cbopt.model import RobotModel
from cbopt.trajectory import Trajectory
from cbopt.viz.meshes import compact_mesh
from cbopt.viz.server import MeshcatServer, ServerSettings
from cbopt.world import Floor, Obstacle, Table, World

if TYPE_CHECKING:
    from cbopt.dmp.subgoals import Subgoal

#: Colours of the markers: targets green, subgoals cyan; contact-force arrows magenta.
TARGET_COLOR = "#2ca02c"
SUBGOAL_COLOR = "#17becf"
FORCE_COLOR = "#d62ad0"
#: The floor grid: line spacing (m) and the least half-width around the robot (m).
GRID_SPACING = 0.25
GRID_HALF_WIDTH = 2.0

#: A callback drawing extra objects at one animation frame: ``(visualizer, t) -> None``.
FrameDrawer = Callable[[Any, float], None]


@dataclass(frozen=True)
class ForceArrows:
    """How contact forces are drawn: an arrow from the link's frame origin along the force
    ``F`` the link feels, ``scale · ‖F‖`` metres long (``scale`` in m/N); forces below
    ``min_force`` (N) are hidden. ``color`` is a ``"#rrggbb"`` string."""

    scale: float = 0.01
    min_force: float = 0.5
    color: str = FORCE_COLOR

    def __post_init__(self) -> None:
        positive(self.scale, "scale")
        positive(self.min_force, "min_force", allow_zero=True)
        _rgb(self.color)


class _CompactVisualizer(MeshcatVisualizer):
    """Pinocchio's meshcat visualiser sending mesh files as compact meshes
    (:func:`cbopt.viz.meshes.compact_mesh`, ``cell`` in m; ``None`` sends the files)."""

    def __init__(self, robot: RobotModel, cell: float | None, collisions: bool) -> None:
        super().__init__(robot.model, robot.collision_model if collisions else None,
                         robot.visual_model, copy_models=False)  # fmt: skip
        self.cell = cell

    def loadMeshFromFile(self, geometry_object: pin.GeometryObject) -> Any:
        if self.cell is not None and isinstance(geometry_object.geometry, coal.BVHModelBase):
            return compact_mesh(geometry_object, self.cell)
        return super().loadMeshFromFile(geometry_object)


class _RecordingWindow:
    """A meshcat window that keeps the scene tree itself (optionally forwarding to a server)."""

    def __init__(self, live: bool | ServerSettings) -> None:
        self.tree = SceneTree()
        self.server: MeshcatServer | None = None
        if live is not False:
            settings = live if isinstance(live, ServerSettings) else None
            try:
                self.server = MeshcatServer(settings)
            except CBOptError:
                raise
            except Exception as exc:  # zmq errors, too many open files …
                raise ServerError(f"cannot start a meshcat server: {exc}") from exc

    @property
    def web_url(self) -> str | None:
        return None if self.server is None else self.server.web_url

    def send(self, command: Any) -> None:
        data = command.lower()
        if data["type"] == "set_animation":
            data = _packed_tracks(data)
        packed = umsgpack.packb(data)
        path = [p for p in data.get("path", "").split("/") if p]
        kind = data["type"]
        if kind == "set_object":
            node = find_node(self.tree, path)
            node.object, node.properties = packed, []
        elif kind == "set_transform":
            find_node(self.tree, path).transform = packed
        elif kind == "set_property":
            find_node(self.tree, path).properties.append(packed)
        elif kind == "set_animation":
            find_node(self.tree, path).animation = packed
        elif kind == "delete":
            if path:
                find_node(self.tree, path[:-1]).pop(path[-1], None)
            else:
                self.tree = SceneTree()
        if self.server is not None:
            self.server.send(command)

    def commands(self) -> list[bytes]:
        """Packed commands that rebuild the scene: objects, properties, transforms, then
        animations (an animation refers to objects that must already exist)."""
        nodes = list(walk(self.tree))
        sent: set[str] = set()
        out = [_share_geometries(n.object, sent) for n in nodes if n.object is not None]
        out += [p for n in nodes for p in n.properties]
        out += [n.transform for n in nodes if n.transform is not None]
        out += [n.animation for n in nodes if n.animation is not None]
        return out

    def close(self) -> None:
        if self.server is not None:
            self.server.close()
            self.server = None


def _share_geometries(packed: bytes, sent: set[str]) -> bytes:
    """A packed ``set_object`` command whose buffer geometries already in ``sent`` (by
    uuid: one compact mesh drawn twice, a robot's left and right link) are replaced by a
    ``cbopt_shared`` stub that the exported page fills in (``_HTML``); the others are
    added to ``sent``."""
    command = umsgpack.unpackb(packed)
    geometries = command["object"].get("geometries", [])
    shared = False
    for k, geometry in enumerate(geometries):
        if geometry.get("type") != "BufferGeometry":
            continue
        if geometry["uuid"] in sent:
            geometries[k] = {"uuid": geometry["uuid"], "type": "cbopt_shared"}
            shared = True
        sent.add(geometry["uuid"])
    return umsgpack.packb(command) if shared else packed


def _packed_tracks(command: dict) -> dict:
    """A ``set_animation`` command whose tracks hold their key times and values as
    ``float32`` arrays (three.js's ``times``/``values`` form) instead of one map per key:
    a quarter of the bytes. Boolean tracks keep their values as a list."""
    for item in command["animations"]:
        for track in item["clip"]["tracks"]:
            keys = track.pop("keys")
            track["times"] = _floats([key["time"] for key in keys])
            values = [key["value"] for key in keys]
            track["values"] = values if track["type"] == "boolean" else _floats(values)
    return command


def _floats(values: list) -> umsgpack.Ext:
    """Numbers (or lists of them) as a msgpack ``Float32Array``."""
    return umsgpack.Ext(0x17, np.asarray(values, dtype=np.float32).tobytes())


class Scene:
    """A meshcat scene of one robot.

    ``robot``: the robot drawn (its visual geometry), at its home posture ``q0``; ``world``:
    the table, box and obstacles drawn with it (:class:`~cbopt.world.World`), or ``None``.
    ``server``: ``False`` records only (the offline HTML export needs nothing else);
    ``True`` also forwards every command to a live meshcat server (:attr:`server`, its page
    at :attr:`url`) with the default :class:`~cbopt.viz.server.ServerSettings`; settings
    give its time limits. A command to a server that has exited or does not answer within
    ``reply_timeout`` raises :class:`~cbopt.errors.ServerError`; the scene keeps recording,
    so :meth:`html` and :meth:`save_html` still work. ``show_collisions`` also draws the
    collision geometry (by default it is not sent at all); ``background`` is the page's
    gradient, top and bottom ``"#rrggbb"``; ``mesh_cell`` (m) is the vertex-clustering cell
    of mesh files (:mod:`cbopt.viz.meshes`), ``None`` to send the files as they are.

    >>> import robots
    >>> with Scene(robots.load("ubot")) as scene:
    ...     scene.show(scene.robot.q0)
    ...     scene.save_html("out/ubot.html")  # doctest: +SKIP
    >>> with Scene(robots.load("ubot"), server=ServerSettings(reply_timeout=2)) as scene:
    ...     print(scene.url)  # doctest: +SKIP
    http://127.0.0.1:7000/static/
    """

    def __init__(
        self,
        robot: RobotModel,
        *,
        world: World | None = None,
        server: bool | ServerSettings = False,
        show_collisions: bool = False,
        background: tuple[str, str] = ("#f4f5f7", "#c9ccd3"),
        mesh_cell: float | None = 4e-3,
    ) -> None:
        self.robot = robot
        self.world = world
        instance_of(server, (bool, ServerSettings), "server")
        self._window = _RecordingWindow(live=server)
        self._camera_target = [0.0, 0.0, 0.0]
        try:
            self.viewer = meshcat.Visualizer(window=self._window)
            cell = None if mesh_cell is None else positive(mesh_cell, "mesh_cell")
            self._viz = _CompactVisualizer(robot, cell, collisions=show_collisions)
            self._viz.initViewer(viewer=self.viewer)
            self._viz.loadViewerModel(rootNodeName=robot.name)
            if show_collisions:
                self._viz.displayCollisions(True)
            self.viewer["/Background"].set_property("top_color", _rgb(background[0]))
            self.viewer["/Background"].set_property("bottom_color", _rgb(background[1]))
            self._frame_drawers: list[FrameDrawer] = []
            self._force_links: set[str] = set()
            self.show(robot.q0)
            if world is not None:
                self._draw_world(world)
            self._draw_floor_grid()
            self.look_at_robot()
        except BaseException:
            self.close()
            raise

    # ------------------------------------------------------------------ life cycle
    @property
    def url(self) -> str | None:
        """URL of the live meshcat server (``None`` without ``server=True`` or once closed)."""
        return self._window.web_url

    @property
    def server(self) -> MeshcatServer | None:
        """The live meshcat server (its ``pid``, ``web_url``, ``alive``), ``None`` without
        ``server=True`` or once the scene is closed."""
        return self._window.server

    def close(self) -> None:
        """End the live meshcat server process, if any, and release its socket and pipes.
        Safe to call twice; the recorded scene (:meth:`html`, :meth:`save_html`) stays."""
        self._window.close()

    def __enter__(self) -> Scene:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def __del__(self) -> None:
        with contextlib.suppress(Exception):
            self.close()

    # ------------------------------------------------------------------ camera
    def set_camera(self, target: np.ndarray, position: np.ndarray) -> None:
        """Point the default camera from ``position`` at ``target`` (world coordinates, m).

        meshcat 0.3.2 has no camera setters: the camera object (whose frame is y-up, hence
        ``[x, z, −y]``) gets its position property; the orbit target is applied by the
        exported HTML (a live server keeps meshcat's default target, the origin).
        """
        target = as_array(target, "target", (3,))
        position = as_array(position, "position", (3,))
        self._camera_target = [float(target[0]), float(target[2]), float(-target[1])]
        camera = self.viewer["/Cameras/default/rotated/<object>"]
        camera.set_property("position", [position[0], position[2], -position[1]])

    def look_at_robot(self, q: np.ndarray | None = None) -> None:
        """Frame the robot at ``q`` (home posture by default), and the world's objects,
        from the front-left, above."""
        lo, hi = self._bounds(q)
        centre, size = (lo + hi) / 2, max(0.3, float(np.max(hi - lo)))
        direction = np.array([1.0, 0.75, 0.45])
        self.set_camera(centre, centre + direction / np.linalg.norm(direction) * 1.6 * size)

    def _bounds(self, q: np.ndarray | None = None) -> tuple[FloatArray, FloatArray]:
        """World box ``(lower, upper)`` (m) around the robot at ``q`` (home posture by
        default) and the centres of the world's objects."""
        q = self.robot.q0 if q is None else self.robot.check_q(q)
        lo, hi = self.robot.geometry_bounds(q)
        for obj in (
            ()
            if self.world is None
            else self.world.fixed_objects() + (() if self.world.box is None else (self.world.box,))
        ):
            if not isinstance(obj, Floor):
                lo, hi = np.minimum(lo, obj.pose.translation), np.maximum(hi, obj.pose.translation)
        return lo, hi

    # ------------------------------------------------------------------ drawing
    def show(
        self,
        q: np.ndarray,
        *,
        forces: Mapping[str, ArrayLike] | None = None,
        arrows: ForceArrows | None = None,
    ) -> None:
        """Place the robot at configuration ``q`` (shape ``(nq,)``) and draw ``forces``:
        link name → the force ``(3,)`` it feels (N, world frame), as arrows from the link's
        frame (``arrows``, default :class:`ForceArrows`); every other force arrow is
        hidden."""
        q = self.robot.check_q(q)
        self._viz.display(q)
        arrows = arrows or ForceArrows()
        given = {link: as_vector(f, f"forces[{link!r}]", 3) for link, f in (forces or {}).items()}
        for link in given:
            self._force_arrow(link, arrows)
        for link in self._force_links:
            self._place_arrow(self.viewer, link, q, given.get(link, np.zeros(3)), arrows)

    def add_frame_drawer(self, drawer: FrameDrawer) -> None:
        """Register a callback that draws extra objects at each animation frame."""
        self._frame_drawers.append(drawer)

    def animate(
        self,
        trajectory: Trajectory,
        *,
        fps: float = 30.0,
        speed: float = 1.0,
        repetitions: int = 1,
        group: str | Sequence[str] | None = None,
        base: ArrayLike | None = None,
        forces: bool | ForceArrows = False,
    ) -> int:
        """Record the trajectory as a meshcat animation, sampled at ``fps`` frames per second
        of playback (``speed`` > 1 plays faster than real time), played ``repetitions``
        times. Returns the frame count.

        With ``forces`` (``True`` or a :class:`ForceArrows`) a simulated trajectory's
        ``contact_forces`` are drawn as arrows in every frame, one per link.

        The sample nearest each frame time is shown (no interpolation between samples, so
        continuous joints and contacts stay exactly as simulated).

        ``trajectory.q`` holds full configurations ``(n_steps, nq)``, or — with ``group``
        naming a group, a joint or a list of them — that part's ``q`` coordinates
        ``(n_steps, n_part)`` (a 7-DOF DMP rollout of the Panda's ``"arm"``): each sample is
        then :meth:`RobotModel.expand <cbopt.model.RobotModel.expand>`-ed, the other joints
        at ``base`` (``(nq,)`` or ``(n_steps, nq)``, default :attr:`RobotModel.q0
        <cbopt.model.RobotModel.q0>`). ``base`` is unused for full configurations.
        """
        fps, speed = positive(fps, "fps"), positive(speed, "speed")
        q = self._configurations(trajectory, group, base)
        t = trajectory.t
        n_frames = int(np.floor((t[-1] - t[0]) / speed * fps)) + 1
        frame_times = t[0] + np.arange(n_frames) * speed / fps
        index = np.clip(np.searchsorted(t, frame_times), 0, t.size - 1)
        earlier = np.clip(index - 1, 0, t.size - 1)
        index = np.where(np.abs(t[earlier] - frame_times) < np.abs(t[index] - frame_times),
                         earlier, index)  # fmt: skip
        arrows = ForceArrows() if forces is True else forces or None
        felt: Mapping[str, np.ndarray] = getattr(trajectory, "contact_forces", {})
        if arrows is not None:
            for link in felt:
                self._force_arrow(link, arrows)
        animation = Animation(default_framerate=fps)
        live_viewer = self._viz.viewer
        try:
            for frame, (i, time) in enumerate(zip(index, frame_times, strict=True)):
                frame_viewer = animation.at_frame(self.viewer, frame)
                self._viz.viewer = frame_viewer
                self._viz.display(q[i])
                self._place_world(frame_viewer, trajectory, int(i))
                if arrows is not None:
                    for link, force in felt.items():
                        self._place_arrow(frame_viewer, link, q[i], force[i], arrows)
                for drawer in self._frame_drawers:
                    drawer(frame_viewer, float(time))
        finally:
            self._viz.viewer = live_viewer
        last = int(index[-1])
        self.show(q[last], forces=None if arrows is None else {k: f[last] for k, f in felt.items()},
                  arrows=arrows)  # fmt: skip
        self._place_world(self.viewer, trajectory, last)
        self.viewer.set_animation(animation, play=True, repetitions=repetitions)
        return n_frames

    def _configurations(
        self,
        trajectory: Trajectory,
        group: str | Sequence[str] | None,
        base: ArrayLike | None,
    ) -> np.ndarray:
        """The full configurations ``(n_steps, nq)`` of a trajectory over the whole robot
        or over ``group`` (see :meth:`animate`)."""
        robot = self.robot
        width = np.shape(trajectory.q)[1]
        n_part = None if group is None else robot.q_indices(group).size  # a known name?
        if width == n_part and width != robot.nq:
            return robot.expand(group, trajectory.q, base=base)  # type: ignore[arg-type]  # n_part: a group
        if width == robot.nq:
            return as_array(trajectory.q, "trajectory.q", (trajectory.n_steps, robot.nq))
        if group is None:
            fits = [g for g in robot.groups if robot.q_indices(g).size == width]
            hint = f" (groups of {width}: {', '.join(fits)})" if fits else ""
            raise ShapeError(
                f"trajectory.q has {width} columns but {robot.name} has nq = {robot.nq}: "
                f"animate full configurations, or pass group= naming the part the "
                f"trajectory covers{hint}"
            )
        raise ShapeError(
            f"trajectory.q has {width} columns; expected {n_part} (the q coordinates of "
            f"group={group!r}) or {robot.nq} (full configurations of {robot.name})"
        )

    # ------------------------------------------------------------------ markers, paths, forces
    def add_marker(
        self,
        name: str,
        position: ArrayLike,
        *,
        color: str = TARGET_COLOR,
        radius: float = 0.02,
    ) -> None:
        """A ball of ``radius`` (m) at the world ``position`` ``(3,)`` (m), ``color``
        ``"#rrggbb"`` (a target: green), under ``markers/<name>``."""
        node = self.viewer["markers"][name]
        node.set_object(mg.Sphere(positive(radius, "radius")), _material(_rgba(color)))
        node.set_transform(_translation(as_vector(position, f"marker {name!r} position", 3)))

    def add_subgoals(
        self,
        subgoals: Sequence[Subgoal],
        frames: str | Sequence[str],
        *,
        group: str | Sequence[str] | None = None,
        base: ArrayLike | None = None,
        color: str = SUBGOAL_COLOR,
        radius: float = 0.015,
    ) -> None:
        """A ball at each of ``frames`` for each subgoal (:class:`cbopt.dmp.Subgoal`): where
        the frame is at the subgoal's joint positions ``q`` — over ``group`` (the DMP's
        joints, the others at ``base``, default ``q0``) or full configurations — under
        ``subgoals/<name>/<frame>``."""
        frames = (frames,) if isinstance(frames, str) else tuple(frames)
        for k, subgoal in enumerate(subgoals):
            q = subgoal.q if group is None else self.robot.expand(group, subgoal.q, base=base)
            for frame in frames:
                node = self.viewer["subgoals"][subgoal.name or f"subgoal {k}"][frame]
                node.set_object(mg.Sphere(positive(radius, "radius")), _material(_rgba(color)))
                node.set_transform(_translation(self.robot.frame_position(q, frame)))

    def add_path(
        self, name: str, points: ArrayLike, *, color: str = TARGET_COLOR, linewidth: float = 2.0
    ) -> None:
        """A line through the world ``points`` ``(n, 3)`` (m), under ``paths/<name>``."""
        points = as_array(points, f"path {name!r} points", (None, 3))
        material = mg.LineBasicMaterial(color=int(color.lstrip("#"), 16), linewidth=linewidth)
        self.viewer["paths"][name].set_object(mg.Line(mg.PointsGeometry(points.T), material))

    def add_frame_path(
        self,
        trajectory: Trajectory,
        frame: str,
        *,
        name: str | None = None,
        color: str = TARGET_COLOR,
        group: str | Sequence[str] | None = None,
        base: ArrayLike | None = None,
        max_points: int = 1000,
    ) -> None:
        """The path of ``frame`` (a hand) along ``trajectory`` as a line (:meth:`add_path`,
        ``name`` defaults to the frame's): at most ``max_points`` evenly spaced samples;
        ``group`` and ``base`` as for :meth:`animate`."""
        q = self._configurations(trajectory, group, base)
        every = max(1, -(-len(q) // int(max_points)))
        samples = np.vstack([q[::every], q[-1:]])
        points = np.array([self.robot.frame_position(qk, frame) for qk in samples])
        self.add_path(name or frame, points, color=color)

    def _force_arrow(self, link: str, arrows: ForceArrows) -> None:
        """Create the arrow of ``link`` (a shaft and a head along its local y axis)."""
        self.robot.frame_id(link)  # an unknown link: a clear error
        material = _material(_rgba(arrows.color))
        node = self.viewer["forces"][link]
        node["shaft"].set_object(mg.Cylinder(1.0, radius=_SHAFT), material)
        node["head"].set_object(
            mg.Cylinder(_HEAD, radiusTop=0.0, radiusBottom=2.5 * _SHAFT), material
        )
        self._force_links.add(link)

    def _place_arrow(
        self, viewer: Any, link: str, q: FloatArray, force: FloatArray, arrows: ForceArrows
    ) -> None:
        """Point ``link``'s arrow along ``force`` (N) at ``q``, live or in a frame."""
        node = viewer["forces"][link]
        magnitude = float(np.linalg.norm(force))
        shown = magnitude >= max(arrows.min_force, 1e-9)
        _set_visible(node, shown)
        if not shown:
            return
        length = arrows.scale * magnitude
        pose = np.eye(4)
        pose[:3, :3] = pin.Quaternion.FromTwoVectors(np.array([0.0, 1.0, 0.0]),
                                                     force / magnitude).matrix()  # fmt: skip
        pose[:3, 3] = self.robot.frame_position(q, link)
        node.set_transform(pose)
        node["head"].set_transform(_translation([0.0, length + _HEAD / 2, 0.0]))
        shaft = _translation([0.0, length / 2, 0.0])
        if isinstance(node, AnimationFrameVisualizer):
            node["shaft"].set_transform(shaft)
            node["shaft"].set_property("scale", "vector3", [1.0, length, 1.0])
        else:
            shaft[1, 1] = length
            node["shaft"].set_transform(shaft)

    def _draw_floor_grid(self) -> None:
        """The floor (z = 0) as a grid of :data:`GRID_SPACING` squares around the robot and
        the world, each line cut into segments one square long (see the module docstring)."""
        self.viewer["/Grid"].set_property("visible", False)
        lo, hi = self._bounds()
        half = max(GRID_HALF_WIDTH, float(np.max(hi[:2] - lo[:2])))
        centre = np.round((lo[:2] + hi[:2]) / 2 / GRID_SPACING) * GRID_SPACING
        ticks = np.arange(-half, half + GRID_SPACING / 2, GRID_SPACING)
        a, b = ticks[:-1], ticks[1:]
        segments = []
        for c in ticks:
            along_x = np.column_stack([a, np.full_like(a, c), b, np.full_like(a, c)])
            segments += [along_x, along_x[:, [1, 0, 3, 2]]]
        ends = np.concatenate(segments).reshape(-1, 2) + centre
        points = np.column_stack([ends, np.zeros(len(ends))])
        material = mg.LineBasicMaterial(color=0x8C8F96)
        self.viewer["floor"].set_object(mg.LineSegments(mg.PointsGeometry(points.T), material))

    # ------------------------------------------------------------------ the world
    def _draw_world(self, world: World) -> None:
        """Draw the table (top and legs), the box and the obstacles under ``world/``;
        obstacles absent at t = 0 start hidden. The floor is meshcat's grid."""
        root = self.viewer["world"]
        for obj in world.objects():
            if isinstance(obj, Floor):
                continue
            node = root[obj.name]
            if isinstance(obj, Table):
                _draw_shape(node["top"], "box", obj.dims, obj.pose, obj.color)
                for k, (dims, pose) in enumerate(obj.legs()):
                    _draw_shape(node[f"leg_{k}"], "box", dims, pose, _darker(obj.color))
                continue
            _draw_shape(node, obj.shape, obj.dims, pin.SE3.Identity(), obj.color)
            node.set_transform(obj.pose.homogeneous)
            if isinstance(obj, Obstacle):
                _set_visible(node, obj.present_at(0.0))

    def show_world(
        self,
        box_pose: pin.SE3 | None = None,
        present: dict[str, bool] | None = None,
    ) -> None:
        """Place the box (``box_pose``) and show or hide obstacles (name → present)."""
        if self.world is None:
            raise VisualizationError("this scene has no world (Scene(robot, world=...))")
        if box_pose is not None:
            if self.world.box is None:
                raise VisualizationError("the scene's world has no box")
            self.viewer["world"][self.world.box.name].set_transform(box_pose.homogeneous)
        for name, flag in (present or {}).items():
            self.world.obstacle(name)  # a clear error for unknown names
            _set_visible(self.viewer["world"][name], bool(flag))

    def _place_world(self, viewer: Any, trajectory: Trajectory, i: int) -> None:
        """Box pose and obstacle visibility of sample ``i`` of a simulated trajectory
        (plain trajectories, without ``box_pose`` / ``obstacles_present``, leave them)."""
        if self.world is None:
            return
        box_pose = getattr(trajectory, "box_pose", None)
        if box_pose is not None and self.world.box is not None:
            pose = pin.XYZQUATToSE3(np.asarray(box_pose[i], dtype=float))
            viewer["world"][self.world.box.name].set_transform(pose.homogeneous)
        known = {o.name for o in self.world.obstacles}
        for name, flags in getattr(trajectory, "obstacles_present", {}).items():
            if name in known:
                _set_visible(viewer["world"][name], bool(flags[i]))

    # ------------------------------------------------------------------ export
    def html(self, title: str | None = None) -> str:
        """The scene as one self-contained HTML document (works offline)."""
        script = (Path(meshcat.__file__).parent / "viewer" / "dist" / "main.min.js").read_text()
        replay = "\n".join(
            f'viewer.handle_command_bytearray(unpack("{base64.b64encode(c).decode()}"));'
            for c in self._window.commands()
        )
        return _HTML.format(
            title=html.escape(title or f"cbopt — {self.robot.name}"),
            script=script.replace("</script>", "<\\/script>"),
            replay=replay,
            target=", ".join(f"{x:.6g}" for x in self._camera_target),
        )

    def save_html(self, path: str | Path, title: str | None = None) -> Path:
        """Write :meth:`html` to ``path`` (parent folders created) through
        :func:`cbopt.files.write_text` and return the path. A path that cannot be written
        raises :class:`~cbopt.errors.WriteError`."""
        return files.write_text(path, self.html(title), what="the HTML scene")


def _set_visible(node: Any, visible: bool) -> None:
    """Show or hide a node, live or in an animation frame (a ``visible`` boolean track)."""
    if isinstance(node, AnimationFrameVisualizer):
        node.set_property("visible", "boolean", visible)
    else:
        node.set_property("visible", visible)


def _material(color: tuple[float, float, float, float]) -> mg.MeshLambertMaterial:
    r, g, b = (round(255 * c) for c in color[:3])
    return mg.MeshLambertMaterial(color=(r << 16) | (g << 8) | b, opacity=color[3],
                                  transparent=color[3] < 1.0)  # fmt: skip


def _darker(color: tuple[float, float, float, float]) -> tuple[float, float, float, float]:
    return (0.7 * color[0], 0.7 * color[1], 0.7 * color[2], color[3])


def _draw_shape(node: Any, shape: str, dims: tuple[float, ...], pose: pin.SE3, color) -> None:
    """A primitive of :mod:`cbopt.world` at ``pose`` relative to ``node``. meshcat has no
    capsule and its cylinders run along y: a capsule is a z cylinder and two spheres."""
    material = _material(color)
    if shape == "box":
        node.set_object(mg.Box(list(dims)), material)
        node.set_transform(pose.homogeneous)
    elif shape == "sphere":
        node.set_object(mg.Sphere(dims[0]), material)
        node.set_transform(pose.homogeneous)
    elif shape == "capsule":
        radius, length = dims
        along_z = pin.SE3(pin.utils.rotate("x", np.pi / 2), np.zeros(3))
        node["body"].set_object(mg.Cylinder(length, radius), material)
        node["body"].set_transform((pose * along_z).homogeneous)
        for side, sign in (("top", 1.0), ("bottom", -1.0)):
            node[side].set_object(mg.Sphere(radius), material)
            end = pin.SE3(np.eye(3), np.array([0.0, 0.0, sign * length / 2]))
            node[side].set_transform((pose * end).homogeneous)
    else:
        raise VisualizationError(f"cannot draw a {shape!r}")


def _rgb(hex_color: str) -> list[float]:
    """``"#rrggbb"`` as three floats in [0, 1]."""
    h = hex_color.lstrip("#") if isinstance(hex_color, str) else ""
    if len(h) != 6 or any(c not in "0123456789abcdefABCDEF" for c in h):
        raise VisualizationError(f"a colour is a '#rrggbb' string, got {hex_color!r}")
    return [int(h[i : i + 2], 16) / 255 for i in (0, 2, 4)]


def _rgba(hex_color: str) -> tuple[float, float, float, float]:
    r, g, b = _rgb(hex_color)
    return (r, g, b, 1.0)


def _translation(p: ArrayLike) -> np.ndarray:
    T = np.eye(4)
    T[:3, 3] = p
    return T


#: Force arrows: shaft radius and head length (m).
_SHAFT, _HEAD = 0.006, 0.04


_HTML = """<!DOCTYPE html>
<html>
<head><meta charset="utf-8"><title>{title}</title>
<style>body {{ margin: 0; }} #meshcat-pane {{ width: 100vw; height: 100vh; overflow: hidden; }}
</style></head>
<body>
<div id="meshcat-pane"></div>
<script>{script}</script>
<script>
// a geometry sent once and drawn by several objects: later objects carry a stub
var sharedGeometries = {{}};
var parseGeometries = MeshCat.THREE.ObjectLoader.prototype.parseGeometries;
MeshCat.THREE.ObjectLoader.prototype.parseGeometries = function (json, shapes) {{
  var filled = (json || []).map(function (g) {{
    if (g.type === "cbopt_shared") return sharedGeometries[g.uuid];
    if (g.type === "BufferGeometry") sharedGeometries[g.uuid] = g;
    return g;
  }});
  return parseGeometries.call(this, filled, shapes);
}};
var viewer = new MeshCat.Viewer(document.getElementById("meshcat-pane"));
function unpack(b64) {{
  var s = atob(b64), bytes = new Uint8Array(s.length);
  for (var i = 0; i < s.length; i++) bytes[i] = s.charCodeAt(i);
  return bytes;
}}
{replay}
viewer.controls.target.set({target});
viewer.controls.update();
viewer.set_dirty();
</script>
</body>
</html>
"""

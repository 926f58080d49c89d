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
"""

from __future__ import annotations

import base64
import contextlib
import html
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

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
from cbopt.checks import as_array, instance_of, positive
from cbopt.errors import CBOptError, ServerError, ShapeError, VisualizationError
from cbopt.model import RobotModel
from cbopt.trajectory import Trajectory
from cbopt.viz.server import MeshcatServer, ServerSettings
from cbopt.world import Floor, Obstacle, Table, World

#: A callback drawing extra objects at one animation frame: ``(visualizer, t) -> None``.
FrameDrawer = Callable[[Any, float], None]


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
        out = [n.object for n in nodes if n.object is not None]
        out += [p for n in nodes for p in n.properties]
        out += [n.transform for n in nodes if n.transform is not None]
        out += [n.animation for n in nodes if n.animation is not None]
        return out

    def close(self) -> None:
        if self.server is not None:
            self.server.close()
            self.server = None


class Scene:
    """A meshcat scene of one robot.

    ``server``: ``False`` records only (the offline HTML export needs nothing else);
    ``True`` also forwards every command to a live meshcat server (:attr:`server`, its page
    at :attr:`url`) with the default :class:`~cbopt.viz.server.ServerSettings`; settings
    give its time limits. A command to a server that has exited or does not answer within
    ``reply_timeout`` raises :class:`~cbopt.errors.ServerError`; the scene keeps recording,
    so :meth:`html` and :meth:`save_html` still work.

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
    ) -> None:
        self.robot = robot
        self.world = world
        instance_of(server, (bool, ServerSettings), "server")
        self._window = _RecordingWindow(live=server)
        self._camera_target = [0.0, 0.0, 0.0]
        try:
            self.viewer = meshcat.Visualizer(window=self._window)
            self._viz = MeshcatVisualizer(
                robot.model, robot.collision_model, robot.visual_model, copy_models=False
            )
            self._viz.initViewer(viewer=self.viewer)
            self._viz.loadViewerModel(rootNodeName=robot.name)
            if show_collisions:
                self._viz.displayCollisions(True)
            self.viewer["/Background"].set_property("top_color", _rgb(background[0]))
            self.viewer["/Background"].set_property("bottom_color", _rgb(background[1]))
            self.viewer["/Grid"].set_property("visible", True)
            self._frame_drawers: list[FrameDrawer] = []
            self.show(robot.q0)
            if world is not None:
                self._draw_world(world)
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
        q = self.robot.q0 if q is None else self.robot.check_q(q)
        lo, hi = self.robot.geometry_bounds(q)
        for obj in (
            ()
            if self.world is None
            else self.world.fixed_objects() + (() if self.world.box is None else (self.world.box,))
        ):
            if not isinstance(obj, Floor):
                lo, hi = np.minimum(lo, obj.pose.translation), np.maximum(hi, obj.pose.translation)
        centre, size = (lo + hi) / 2, max(0.3, float(np.max(hi - lo)))
        direction = np.array([1.0, 0.75, 0.45])
        self.set_camera(centre, centre + direction / np.linalg.norm(direction) * 1.6 * size)

    # ------------------------------------------------------------------ drawing
    def show(self, q: np.ndarray) -> None:
        """Place the robot at configuration ``q`` (shape ``(nq,)``)."""
        self._viz.display(self.robot.check_q(q))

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
    ) -> int:
        """Record the trajectory as a meshcat animation, sampled at ``fps`` frames per second
        of playback (``speed`` > 1 plays faster than real time). Returns the frame count.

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
        animation = Animation(default_framerate=fps)
        live_viewer = self._viz.viewer
        try:
            for frame, (i, time) in enumerate(zip(index, frame_times, strict=True)):
                frame_viewer = animation.at_frame(self.viewer, frame)
                self._viz.viewer = frame_viewer
                self._viz.display(q[i])
                self._place_world(frame_viewer, trajectory, int(i))
                for drawer in self._frame_drawers:
                    drawer(frame_viewer, float(time))
        finally:
            self._viz.viewer = live_viewer
        self.show(q[index[-1]])
        self._place_world(self.viewer, trajectory, int(index[-1]))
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
    h = hex_color.lstrip("#")
    return [int(h[i : i + 2], 16) / 255 for i in (0, 2, 4)]


_HTML = """<!DOCTYPE html>
<html>
<head><meta charset="utf-8"><title>{title}</title>
<style>body {{ margin: 0; }} #meshcat-pane {{ width: 100vw; height: 100vh; overflow: hidden; }}
</style></head>
<body>
<div id="meshcat-pane"></div>
<script>{script}</script>
<script>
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

"""matplotlib figures of cbopt: robot drawings, snapshots of a run, motion plots.

Figures are returned as ``matplotlib.figure.Figure`` objects built without pyplot's global
state, so they work in scripts and headless CI alike (a notebook shows one with
``display(fig)``); :func:`save_figure` writes them to PNG. Every figure has a title.
"""

from __future__ import annotations

import io
import os
from pathlib import Path

import coal
import numpy as np
import pinocchio as pin
from matplotlib.figure import Figure
from matplotlib.patches import Polygon
from mpl_toolkits.mplot3d.art3d import Poly3DCollection
from numpy.typing import ArrayLike
from scipy.spatial import ConvexHull, QhullError

from cbopt import files
from cbopt.checks import as_array
from cbopt.errors import ModelError, VisualizationError
from cbopt.model import RobotModel
from cbopt.trajectory import Event, Trajectory
from cbopt.world import Floor, Obstacle, Table, World

#: Orthographic views: name → (horizontal world axis, vertical world axis, depth axis, sign).
#: The depth sign says which way the viewer looks (points with larger sign·depth are nearer).
VIEWS = {
    "front": (1, 2, 0, 1.0),  # facing the robot (looking along −x): its left (+y) on the right
    "side": (0, 2, 1, -1.0),  # looking along +y from the robot's right
    "top": (0, 1, 2, 1.0),  # looking down −z
}


def save_figure(fig: Figure, path: str | Path, dpi: int = 120) -> Path:
    """Write ``fig`` as PNG (or the format its suffix names: ``.pdf``, ``.svg`` …; parent
    folders created) through :func:`cbopt.files.write_bytes` and return the path. A path
    that cannot be written raises :class:`~cbopt.errors.WriteError`."""
    suffix = Path(os.fspath(path)).suffix.lower().lstrip(".") or "png"
    formats = fig.canvas.get_supported_filetypes()
    if suffix not in formats:
        raise VisualizationError(
            f"cannot save a figure as {path!s}: unknown format {suffix!r}; expected a path "
            f"ending in one of {', '.join('.' + f for f in sorted(formats))}"
        )
    buffer = io.BytesIO()
    fig.savefig(buffer, format=suffix, dpi=dpi, bbox_inches="tight")
    return files.write_bytes(path, buffer.getvalue(), what="the figure")


def _surface_points(geometry: coal.CollisionGeometry, n: int = 16) -> np.ndarray:
    """Points on the surface of a primitive (or the vertices of a mesh), shape ``(k, 3)``."""
    u = np.linspace(0, 2 * np.pi, n, endpoint=False)
    if isinstance(geometry, coal.Box):
        hx, hy, hz = geometry.halfSide
        return np.array([[sx * hx, sy * hy, sz * hz] for sx in (-1, 1) for sy in (-1, 1)
                         for sz in (-1, 1)])  # fmt: skip
    if isinstance(geometry, coal.Sphere):
        w = np.linspace(-np.pi / 2, np.pi / 2, n // 2)
        uu, ww = np.meshgrid(u, w)
        r = geometry.radius
        return r * np.stack(
            [np.cos(ww) * np.cos(uu), np.cos(ww) * np.sin(uu), np.sin(ww)], -1
        ).reshape(-1, 3)
    if isinstance(geometry, coal.Cylinder | coal.Capsule):
        r, h = geometry.radius, geometry.halfLength
        ring = np.stack([r * np.cos(u), r * np.sin(u), np.zeros(n)], -1)
        pts = [ring + [0, 0, -h], ring + [0, 0, h]]
        if isinstance(geometry, coal.Capsule):
            pts += [_surface_points(coal.Sphere(r), n) + [0, 0, s * h] for s in (-1, 1)]
        return np.concatenate(pts)
    if hasattr(geometry, "vertices"):
        return np.asarray(geometry.vertices())
    return np.zeros((1, 3))


def draw_geometry(
    ax,
    geometry_model: pin.GeometryModel,
    placements: list[pin.SE3],
    view: str,
    *,
    alpha: float = 1.0,
) -> None:
    """Fill the projected convex outline of each geometry object on ``ax``, far to near."""
    h, v, d, sign = VIEWS[view]
    shapes = []
    for obj, placement in zip(geometry_model.geometryObjects, placements, strict=True):
        local = _surface_points(obj.geometry) * np.asarray(obj.meshScale)
        world = local @ placement.rotation.T + placement.translation
        shapes.append((sign * world[:, d].mean(), world, np.clip(obj.meshColor, 0, 1)))
    for _, world, color in sorted(shapes, key=lambda s: s[0]):
        pts2 = world[:, [h, v]]
        try:
            hull = pts2[ConvexHull(pts2).vertices]
        except QhullError:  # degenerate (flat) outline: draw it as a line
            hull = pts2
        ax.add_patch(Polygon(hull, closed=True, facecolor=color[:3], alpha=alpha * color[3],
                             edgecolor="0.15", linewidth=0.4))  # fmt: skip


def plot_robot(
    robot: RobotModel,
    q: np.ndarray | None = None,
    *,
    views: tuple[str, ...] = ("front", "side", "top"),
    title: str | None = None,
) -> Figure:
    """Orthographic drawings of the robot's visual geometry at ``q`` (home posture by
    default), one panel per view, axes in metres, with the named frames marked."""
    q = robot.q0 if q is None else robot.check_q(q)
    geom = robot.visual_model if robot.visual_model is not None else robot.collision_model
    if geom is None:
        raise ModelError(f"{robot.name} has no visual or collision geometry to draw")
    geom_data = geom.createData()
    pin.forwardKinematics(robot.model, robot.data, q)
    pin.updateFramePlacements(robot.model, robot.data)
    pin.updateGeometryPlacements(robot.model, robot.data, geom, geom_data)
    placements = list(geom_data.oMg)
    frames = np.array([robot.data.oMf[robot.frame_id(f)].translation for f in robot.frames])
    fig = Figure(figsize=(4.2 * len(views), 4.4))
    axes = fig.subplots(1, len(views))
    axes = np.atleast_1d(axes)
    labels = {0: "x [m]", 1: "y [m]", 2: "z [m]"}
    for ax, view in zip(axes, views, strict=True):
        h, v, _, _ = VIEWS[view]
        draw_geometry(ax, geom, placements, view)
        ax.plot(frames[:, h], frames[:, v], "k.", markersize=3, label="frames σ")
        ax.set_aspect("equal")
        ax.autoscale_view()
        ax.grid(True, linewidth=0.3, alpha=0.5)
        ax.set_title(view)
        ax.set_xlabel(labels[h])
        ax.set_ylabel(labels[v])
    axes[0].legend(loc="lower left", fontsize=7)
    fig.suptitle(title or f"{robot.name}: {robot.nv} DOF, {robot.total_mass:.1f} kg")
    return fig


# ---------------------------------------------------------------------- snapshots
def _world_shapes(world: World, trajectory: Trajectory, i: int) -> list[tuple]:
    """``(coal geometry, placement, rgba, scale)`` of the world's objects at sample ``i`` of
    a simulated trajectory (the box at its ``box_pose``, obstacles only while present)."""
    box_pose = getattr(trajectory, "box_pose", None)
    present = getattr(trajectory, "obstacles_present", {})
    shapes: list[tuple] = []
    for obj in world.objects():
        if isinstance(obj, Floor):
            continue
        if isinstance(obj, Table):
            shapes.append((obj.geometry(), obj.pose, obj.color, 1.0))
            darker = (0.7 * obj.color[0], 0.7 * obj.color[1], 0.7 * obj.color[2], obj.color[3])
            shapes += [(coal.Box(*dims), pose, darker, 1.0) for dims, pose in obj.legs()]
            continue
        if obj is world.box and box_pose is not None:
            shapes.append((obj.geometry(), pin.XYZQUATToSE3(box_pose[i]), obj.color, 1.0))
            continue
        if isinstance(obj, Obstacle):
            shown = present[obj.name][i] if obj.name in present else obj.present_at(trajectory.t[i])
            if not shown:
                continue
        shapes.append((obj.geometry(), obj.pose, obj.color, 1.0))
    return shapes


def _robot_shapes(robot: RobotModel, q: np.ndarray) -> list[tuple]:
    """``(coal geometry, placement, rgba, meshScale)`` of the robot's visual geometry at
    ``q``."""
    geom = robot.visual_model if robot.visual_model is not None else robot.collision_model
    if geom is None:
        raise ModelError(f"{robot.name} has no visual or collision geometry to draw")
    geom_data = geom.createData()
    pin.forwardKinematics(robot.model, robot.data, q)
    pin.updateGeometryPlacements(robot.model, robot.data, geom, geom_data)
    pairs = zip(geom.geometryObjects, geom_data.oMg, strict=True)
    return [(o.geometry, pose, np.clip(o.meshColor, 0, 1), o.meshScale) for o, pose in pairs]


#: Direction the light of :func:`plot_snapshots` comes from (world frame).
LIGHT = np.array([0.5, 0.3, 1.0]) / np.linalg.norm([0.5, 0.3, 1.0])


def _hull_faces(shapes: list[tuple], eye: np.ndarray) -> tuple[list[np.ndarray], list[np.ndarray]]:
    """The convex hull of each shape as triangles (world frame) and their shaded colours,
    only the faces turned towards ``eye`` (the unit direction to the camera): the painter's
    algorithm then never draws a hull's far side over its near one."""
    triangles, colours = [], []
    for geometry, placement, rgba, scale in shapes:
        local = _surface_points(geometry) * np.asarray(scale)
        points = local @ placement.rotation.T + placement.translation
        try:
            hull = ConvexHull(points)
        except QhullError:  # a flat shape: no solid to draw
            continue
        normals = hull.equations[:, :3]
        shade = 0.6 + 0.4 * np.clip(normals @ LIGHT, 0.0, 1.0)
        for simplex, s, n in zip(hull.simplices, shade, normals, strict=True):
            if n @ eye <= 0.0:
                continue
            triangles.append(points[simplex])
            colours.append(np.r_[np.clip(np.asarray(rgba[:3]) * s, 0, 1), rgba[3]])
    return triangles, colours


def plot_snapshots(
    robot: RobotModel,
    trajectory: Trajectory,
    times: list[float],
    *,
    title: str,
    world: World | None = None,
    captions: list[str] | None = None,
    view: tuple[float, float] = (18.0, 35.0),
    focus: tuple[ArrayLike, float] | None = None,
) -> Figure:
    """A film strip: the robot (and the world: table, box where the run carried it,
    obstacles while present) at each of ``times`` (s on the trajectory's clock), side by
    side in 3-D (orthographic), each panel captioned with its time and ``captions``. Each
    part is drawn as the shaded convex hull of its geometry; ``view`` is the camera's
    ``(elevation, azimuth)`` in degrees (the default looks from the front left, above, as
    the meshcat scenes do); ``focus`` ``(centre (3,), half-width)`` in m frames a cube
    around a point (the whole scene, down to the floor, by default). ``trajectory.q``
    holds full configurations ``(n_steps, nq)``."""
    q = as_array(trajectory.q, "trajectory.q", (trajectory.n_steps, robot.nq))
    index = [int(np.clip(np.searchsorted(trajectory.t, t), 0, trajectory.n_steps - 1))
             for t in times]  # fmt: skip
    elevation, azimuth = np.deg2rad(view)
    eye = np.array([np.cos(elevation) * np.cos(azimuth), np.cos(elevation) * np.sin(azimuth),
                    np.sin(elevation)])  # fmt: skip
    scenes = []
    for i in index:
        shapes = _robot_shapes(robot, q[i])
        if world is not None:
            shapes += _world_shapes(world, trajectory, i)
        scenes.append(_hull_faces(shapes, eye))
    if focus is None:
        every = np.concatenate([np.concatenate(tris) for tris, _ in scenes])
        lo, hi = every.min(axis=0), every.max(axis=0)
        lo[2] = 0.0  # down to the floor
        centre, half = (lo + hi) / 2, max(float(np.max(hi - lo)) / 2, 0.1)
    else:
        centre, half = as_array(focus[0], "focus centre", (3,)), float(focus[1])
    fig = Figure(figsize=(3.0 * len(times), 3.7))
    fig.subplots_adjust(left=0.0, right=1.0, bottom=0.0, top=0.8, wspace=0.0)
    for k, (tris, colours) in enumerate(scenes):
        ax = fig.add_subplot(1, len(times), k + 1, projection="3d")
        floor = np.linspace(-half, half, 9)
        for c in floor:  # a floor grid, for scale and depth
            ax.plot(centre[0] + floor, np.full(9, centre[1] + c), 0, color="0.85", lw=0.5)
            ax.plot(np.full(9, centre[0] + c), centre[1] + floor, 0, color="0.85", lw=0.5)
        ax.add_collection3d(
            Poly3DCollection(tris, facecolors=colours, edgecolors=colours, linewidths=0.3)
        )  # edges hide the seams
        ax.set(xlim=(centre[0] - half, centre[0] + half), ylim=(centre[1] - half,
               centre[1] + half), zlim=(centre[2] - half, centre[2] + half))  # fmt: skip
        ax.set_box_aspect((1, 1, 1), zoom=1.25)
        ax.set_proj_type("ortho")
        ax.view_init(*view)
        ax.set_axis_off()
        caption = f"t = {trajectory.t[index[k]] - trajectory.t[0]:.2f} s"
        if captions:
            caption += f"\n{captions[k]}"
        ax.set_title(caption, fontsize=9)
    fig.suptitle(title)
    return fig


# ---------------------------------------------------------------------- motion plots
DEMO_COLOR = "#d62728"  # the report's figures: demonstration red …
DMP_COLOR = "#1f5fbf"  # … and the DMP blue

#: A curve of :func:`plot_joint_trajectories`: ``(label, trajectory, colour)``, optionally
#: with line properties (``{"linestyle": "--", "linewidth": 3, "alpha": 0.5}`` …).
Curve = tuple[str, Trajectory, str] | tuple[str, Trajectory, str, dict]


def plot_joint_trajectories(
    curves: list[Curve],
    columns: list[tuple[int, str] | tuple[int, str, str]],
    *,
    title: str,
    events: list[Event] | None = None,
    normalise_time: bool = False,
) -> Figure:
    """Joint angle against time, one panel per joint column, one line per trajectory.

    ``curves`` are ``(label, trajectory, colour)`` or ``(label, trajectory, colour,
    style)``, ``style`` a dict of matplotlib line properties (a dashed line on top of
    a wide one keeps two curves that coincide both visible); ``columns`` are ``(index
    into q, joint label)`` or ``(index into q, joint label, unit)`` (default ``"rad"``;
    ``"m"`` for a prismatic joint such as a gripper finger). ``title`` heads the figure.
    With ``normalise_time`` the abscissa is t / duration (so movements run at different
    speeds can be compared by shape). ``events`` are drawn as thin vertical lines (e.g.
    controller convergence).
    """
    fig = Figure(figsize=(6.4, 2.6 * len(columns)), layout="constrained")
    axes = np.atleast_1d(fig.subplots(len(columns), 1, sharex=True))
    for ax, (col, joint, *unit) in zip(axes, columns, strict=True):
        for label, traj, color, *style in curves:
            t = traj.t - traj.t[0]
            if normalise_time:
                t = t / max(traj.duration, 1e-12)
            ax.plot(t, traj.q[:, col], **{"color": color, "label": label, "linewidth": 1.6,
                                          **(style[0] if style else {})})  # fmt: skip
        for event in events or []:
            ax.axvline(event.t, color="0.6", linewidth=0.6, linestyle=":")
        ax.set_ylabel(f"{joint} [{unit[0] if unit else 'rad'}]")
        ax.grid(True, linewidth=0.3, alpha=0.6)
    axes[0].legend(loc="best", fontsize=8)
    axes[-1].set_xlabel("normalised time t / T" if normalise_time else "time [s]")
    fig.suptitle(title)
    return fig


def plot_learning_curve(
    returns: np.ndarray,
    successes: np.ndarray,
    window: int = 20,
    *,
    title: str = "Q-learning: return and success rate per episode",
) -> Figure:
    """Episode return and the success rate over the last ``window`` episodes of a
    learning run (``returns`` and ``successes`` one per episode), under ``title``."""
    returns, successes = np.asarray(returns, float), np.asarray(successes, float)
    episodes = np.arange(1, returns.size + 1)
    csum = np.concatenate([[0.0], np.cumsum(successes)])
    start = np.maximum(0, episodes - window)
    trailing = (csum[episodes] - csum[start]) / (episodes - start)  # mean of the last window
    fig = Figure(figsize=(6.4, 3.6), layout="constrained")
    ax = fig.subplots()
    ax.plot(episodes, returns, color="0.6", linewidth=0.8, label="return per episode")
    ax.set_xlabel("episode")
    ax.set_ylabel("return")
    ax.grid(True, linewidth=0.3, alpha=0.6)
    rate = ax.twinx()
    rate.plot(episodes, trailing, color=DMP_COLOR, label=f"success rate (last {window} episodes)")
    rate.set_ylim(-0.05, 1.05)
    rate.set_ylabel("success rate")
    lines = ax.get_lines() + rate.get_lines()
    ax.legend(lines, [str(line.get_label()) for line in lines], loc="lower right", fontsize=8)
    ax.set_title(title)
    return fig


#: Shading of the recovery modes in :func:`plot_recovery`.
RECOVERY_COLORS = {"reversing": "#ff7f0e", "holding": "#ffd27f", "deflecting": "#2ca02c",
                   "retreating": "#9467bd", "blocked": "#7f7f7f"}  # fmt: skip


def plot_recovery(
    panels: list[tuple[str, np.ndarray, np.ndarray, list[tuple[float, float, str]], list[Event]]],
    joint: str,
    *,
    title: str,
) -> Figure:
    """One joint's angle against time in each panel (the report's Figure 6), with the
    spans of the recovery modes shaded and events marked.

    ``panels`` are ``(caption, t, angle, spans, events)``: ``spans`` are ``(start, end,
    mode)`` with ``mode`` a key of :data:`RECOVERY_COLORS`; ``events`` are drawn as vertical
    lines (dashed red for ``"obstacle_removed"``, dotted grey otherwise).
    """
    fig = Figure(figsize=(6.4, 2.3 * len(panels)), layout="constrained")
    axes = np.atleast_1d(fig.subplots(len(panels), 1, sharex=True))
    for ax, (caption, t, angle, spans, events) in zip(axes, panels, strict=True):
        shown = set()
        for start, end, mode in spans:
            label = None if mode in shown else mode
            shown.add(mode)
            ax.axvspan(start, end, color=RECOVERY_COLORS[mode], alpha=0.35, linewidth=0,
                       label=label)  # fmt: skip
        for event in events:
            removed = event.kind == "obstacle_removed"
            ax.axvline(event.t, color=DEMO_COLOR if removed else "0.5", linewidth=1.0,
                       linestyle="--" if removed else ":",
                       label="obstacle removed" if removed else None)  # fmt: skip
        ax.plot(t, angle, color=DMP_COLOR, linewidth=1.5)
        ax.set_title(caption, fontsize=9, loc="left")
        ax.set_ylabel(f"{joint} [rad]")
        ax.grid(True, linewidth=0.3, alpha=0.6)
        if ax.get_legend_handles_labels()[0]:
            ax.legend(loc="best", fontsize=7)
    axes[-1].set_xlabel("time [s]")
    fig.suptitle(title)
    return fig

"""Panda whole-arm IK with collision avoidance: the hand follows a moving pose target round
a sphere and down into a table, while velocity dampers keep every link clear of both and
of the arm itself.

One control step is :func:`cbopt.cb.solve_ik` of the strict stack *hand pose ◁ posture*
(:class:`~cbopt.cb.FramePose` of ``panda_hand_tcp``: position and orientation in one
SE(3) error, the hand pointing down) under the QP's limits — joint positions, velocities —
and a :class:`~cbopt.cb.limits.CollisionAvoidance` barrier: every link against the sphere
and the table, and the self-collision pairs of the Panda's collision model, each pair
within ``d_i`` = 8 cm held by ``ḋ ≥ −ξ (d − d_s)/(d_i − d_s)`` with ``d_s`` = 2 cm. The
target circles the sphere at its height, 16 cm from its centre (9 cm from its surface:
the fingers and the forearm come within ``d_i``), and on one side dips 10 cm below the
table top: the hand stops 2 cm above the table and catches up with the target as it
rises. Kinematic control (``q ← q ⊕ v dt``, ``dt`` = 10 ms).

Writes to ``out_dir``: ``figure_distances.png`` (the closest distance to the sphere, the
table and between links, with ``d_s``; the hand's position error), ``panda_ik.html``
(meshcat: the arm, the sphere, the table, the target as a green ball and its path) and
``metrics.json``. ``quick`` runs one round instead of two. Run ``python -m
problems.panda_ik`` or ``cbopt run panda_ik``.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pinocchio as pin
from matplotlib.figure import Figure

import robots
from cbopt import cb
from cbopt.files import make_dir
from cbopt.model import RobotModel
from cbopt.trajectory import Trajectory
from cbopt.viz.plots import DEMO_COLOR, DMP_COLOR, save_figure
from cbopt.viz.scene import Scene
from cbopt.world import Obstacle, Table, World
from problems import command_line, write_metrics

#: How long the default run takes (s): ``cbopt run panda_ik``, measured on a 2-core machine.
RUN_TIME_S = 15.0

FIGURE = "figure_distances.png"
ANIMATION = "panda_ik.html"
HAND = "panda_hand_tcp"
UNITS = {"steps": "1", "relaxed_steps": "1"}


@dataclass(frozen=True)
class Settings:
    """The scene and the controller (SI units)."""

    dt: float = 0.01
    """Control period (s)."""
    period: float = 6.0
    """Duration of one round of the target (s)."""
    sweeps: int = 2
    """How many rounds."""
    safety_distance: float = 0.02
    """``d_s`` (m)."""
    influence_distance: float = 0.08
    """``d_i`` (m)."""
    gain: float = 10.0
    """The pose task's gain (1/s)."""
    fps: float = 30.0
    """Frames per second of the animation."""


QUICK = Settings(sweeps=1)
BALL = Obstacle.sphere("ball", 0.07, [0.5, 0.0, 0.45])
TABLE = Table(height=0.22, size=(0.5, 0.9), position=(0.55, 0.0))


@dataclass(frozen=True, eq=False)
class PandaIK:
    """A run: the robot, the settings, the closed loop's times ``t`` (s), configurations
    ``q``, commands ``v``, targets, the closest distances (m) to the sphere, the table and
    between links at every step, how many steps had a relaxed barrier, and the median
    time of one control step (s)."""

    robot: RobotModel
    settings: Settings
    t: np.ndarray
    q: np.ndarray
    v: np.ndarray
    targets: np.ndarray
    ball_distance: np.ndarray
    table_distance: np.ndarray
    self_distance: np.ndarray
    relaxed_steps: int
    step_time: float


def target_position(t: float, period: float) -> np.ndarray:
    """The target at time ``t``: once round a horizontal circle of 16 cm about the
    sphere's centre per ``period``, dipping on one side 10 cm below the table top."""
    phase = 2 * np.pi * t / period
    centre = BALL.pose.translation
    dip = (centre[2] - TABLE.height + 0.1) * max(0.0, np.sin(phase)) ** 4
    return centre + np.array([-0.16 * np.cos(phase), 0.16 * np.sin(phase), -dip])


def solve(settings: Settings = Settings(), *, progress: bool = True) -> PandaIK:
    """Run the closed loop (module docstring)."""
    robot = robots.load("panda")
    barrier = cb.limits.CollisionAvoidance(
        robot, [BALL, TABLE], self_pairs="model", safety_distance=settings.safety_distance,
        influence_distance=settings.influence_distance,
    )  # fmt: skip
    hqp = cb.HierarchicalQP(robot, cb.HQPSettings(solver=cb.hqp.LexicographicSettings(
        damping=0.1, damping_threshold=0.05, constrained_damping=0.2)))  # fmt: skip
    hqp.add_limit(barrier)
    down = robot.frame_placement(robot.q0, HAND).rotation
    pose = cb.FramePose(robot, HAND, pin.SE3(down, target_position(0.0, settings.period)),
                        "arm", gain=settings.gain, orientation_weight=0.3)  # fmt: skip
    tasks = cb.stack(pose, cb.Posture(robot, tau="arm"))
    n = round(settings.sweeps * settings.period / settings.dt)
    q = robot.q0
    qs, vs, targets, distances, relaxed, times = [q], [], [], [], 0, []
    for k in range(n):
        target = target_position(k * settings.dt, settings.period)
        pose.target = pin.SE3(down, target)
        start = time.perf_counter()
        v = cb.solve_ik(robot, q, tasks, settings.dt, qp=hqp)
        times.append(time.perf_counter() - start)
        relaxed += hqp.last.solution.status is cb.hqp.LevelStatus.RELAXED
        q = robot.integrate(q, v * settings.dt)
        qs.append(q)
        vs.append(v)
        targets.append(target)
        distances.append(barrier.distances(q))
        if progress and k % 100 == 0:
            print(f"  step {k}/{n}", end="\r")
    closest = {
        kind: np.array([min(d for pair, d in step.items() if _kind(pair) == kind)
                        for step in distances])
        for kind in ("ball", "table", "self")
    }  # fmt: skip
    return PandaIK(robot, settings, settings.dt * np.arange(1, n + 1), np.array(qs[1:]),
                   np.array(vs), np.array(targets), closest["ball"], closest["table"],
                   closest["self"], relaxed, float(np.median(times)))  # fmt: skip


def _kind(pair: tuple[str, str]) -> str:
    return pair[1] if pair[1] in (BALL.name, TABLE.name) else "self"


def measure(result: PandaIK) -> dict:
    """The metrics: closest distances (m) against ``d_s``, the hand's position error (m),
    the steps with a relaxed barrier and the median control step (s)."""
    robot = result.robot
    hand = np.array([robot.frame_position(q, HAND) for q in result.q])
    error = np.linalg.norm(hand - result.targets, axis=1)
    s = result.settings
    return {
        "steps": int(result.t.size),
        "safety_distance_m": s.safety_distance,
        "closest_ball_m": float(result.ball_distance.min()),
        "closest_table_m": float(result.table_distance.min()),
        "closest_self_m": float(result.self_distance.min()),
        "relaxed_steps": result.relaxed_steps,
        "hand_error_median_m": float(np.median(error)),
        "hand_error_max_m": float(error.max()),
        "control_step_median_s": result.step_time,
    }


def figure(result: PandaIK) -> Figure:
    """The closest distances against time with ``d_s``, and the hand's position error."""
    robot, s = result.robot, result.settings
    fig = Figure(figsize=(6.4, 5.0), layout="constrained")
    top, bottom = fig.subplots(2, 1, sharex=True)
    for label, d, colour in (("sphere", result.ball_distance, DEMO_COLOR),
                             ("table", result.table_distance, DMP_COLOR),
                             ("self (link pairs)", result.self_distance, "#7f7f7f")):  # fmt: skip
        top.plot(result.t, 100 * d, color=colour, label=label)
    top.axhline(100 * s.safety_distance, color="k", linestyle="--", label="safety distance")
    top.set_ylim(0, 100 * 2.5 * s.influence_distance)
    top.set_ylabel("closest distance (cm)")
    top.legend(loc="upper right", fontsize=8)
    hand = np.array([robot.frame_position(q, HAND) for q in result.q])
    bottom.plot(result.t, 100 * np.linalg.norm(hand - result.targets, axis=1), color="k")
    bottom.set_ylabel("hand − target (cm)")
    bottom.set_xlabel("t (s)")
    fig.suptitle("Panda IK: a pose target round a sphere and into a table")
    return fig


def scene(result: PandaIK) -> Scene:
    """The arm, the sphere, the table, the moving target (a green ball) and its path."""
    robot = result.robot
    view = Scene(robot, world=World(table=TABLE, obstacles=(BALL,)))
    view.add_marker("target", result.targets[0], radius=0.02)
    view.add_path("target_path", result.targets, linewidth=2)
    t = result.t

    def move_target(frame, now: float) -> None:
        i = min(int(np.searchsorted(t, now)), t.size - 1)
        T = np.eye(4)
        T[:3, 3] = result.targets[i]
        frame["markers"]["target"].set_transform(T)

    view.add_frame_drawer(move_target)
    view.set_camera(np.array([0.45, 0.0, 0.35]), np.array([1.25, -0.8, 0.75]))
    view.animate(
        Trajectory(t, result.q, result.v, np.zeros_like(result.v)), fps=result.settings.fps
    )
    return view


def run(out_dir: Path, *, quick: bool = False, progress: bool = True) -> dict:
    """Run the problem and write the figure, the animation and ``metrics.json`` into
    ``out_dir``; return the metrics."""
    out_dir = make_dir(out_dir)
    result = solve(QUICK if quick else Settings(), progress=progress)
    metrics = measure(result)
    png = save_figure(figure(result), out_dir / FIGURE)
    with scene(result) as view:
        html = view.save_html(out_dir / ANIMATION, title="cbopt — panda_ik")
    metrics["files"] = [png.name, html.name, "metrics.json"]
    write_metrics(out_dir, metrics, UNITS)
    if progress:
        closest = ", ".join(f"{kind} {100 * metrics[f'closest_{key}_m']:.2f} cm"
                            for kind, key in (("sphere", "ball"), ("table", "table"),
                                              ("self", "self")))  # fmt: skip
        print(f"  closest: {closest} (d_s {100 * result.settings.safety_distance:g} cm)")
    return metrics


def main(argv: list[str] | None = None) -> None:
    command_line("panda_ik", run, __doc__, argv)


if __name__ == "__main__":
    main()

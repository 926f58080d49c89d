"""Report Figure 1: a two-link arm reaches a goal by Control Basis, and a DMP learns the motion.

1. **CB demonstration.** A :class:`~cbopt.cb.program.ControlProgram` of one step, ``reach``:
   the tip :class:`~cbopt.cb.FramePosition` in the x–z plane subject to the
   :class:`~cbopt.cb.JointLimits` potential (``reach ◁ joint_limits``,
   :func:`cbopt.tasks.reach.reach_program`), run in the simulator (each control tick the
   HQP's velocity command is integrated into a joint reference that a computed-torque
   tracker follows, :func:`cbopt.execution.run_program`) until its convergence predicate
   is 1.
2. **DMP demonstration.** The recorded arm joints ``q(t)`` (with ``v`` and ``a``), the
   quiescent tail of the exponential approach cut off (:func:`~cbopt.dmp.trim_quiescent`).
3. **DMP.** Fitted by least squares, then rolled out from the demonstration's start ``x0``
   to its goal ``g`` — the CB's final posture — as in the report: "the DMPs are set to the
   same initial and goal positions, so as to recreate the same movement".
4. **DMP execution.** The rollout is tracked in the simulator by the computed-torque
   tracker (:func:`cbopt.execution.follow` of a :class:`~cbopt.execution.TimedReference`),
   so the DMP's motion is also a simulated one.

Joint limits: the HQP always keeps its hard joint bounds (position and velocity) above
every level; the :class:`~cbopt.cb.JointLimits` level adds the Control Basis' own
protection, a potential that pushes the joints out of a margin near their limits at a
higher priority than the reach. So the demonstration — and every DMP learned from it,
which has no limits of its own — keeps that margin, not just the hard limit.

Writes ``figure1_arm_dmp.png``, ``arm_reach.html`` (the CB demonstration, then the DMP
execution) and ``metrics.json``. Run with ``python -m problems.arm_reach`` or
``cbopt run arm_reach`` (``--quick`` for small settings).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import NamedTuple

import numpy as np
from matplotlib.figure import Figure

import robots
from cbopt import cb
from cbopt.cb.program import Demonstration, DriverSettings
from cbopt.checks import positive
from cbopt.dmp import DMP, DMPTrajectory, TrimResult, trim_quiescent
from cbopt.errors import InputError
from cbopt.execution import TimedReference, follow, run_program
from cbopt.files import make_dir
from cbopt.model import RobotModel
from cbopt.sim import SimTrajectory, Simulator
from cbopt.tasks.reach import ReachSettings, reach_program
from cbopt.trajectory import Trajectory
from cbopt.viz.plots import DEMO_COLOR, DMP_COLOR, plot_joint_trajectories, save_figure
from cbopt.viz.scene import Scene
from problems import command_line, write_metrics

#: How long the default run takes (s): ``cbopt run arm_reach``, measured on a 2-core machine.
RUN_TIME_S = 7.0

ROBOT = "two_link_arm"
JOINTS = ("shoulder", "elbow")
FIGURE = "figure1_arm_dmp.png"
ANIMATION = "arm_reach.html"
#: The units of the metrics whose names do not say them (:func:`problems.metric_units`).
UNITS = {"n_basis": "1", "saturation_events": "1", "integrated_squared_jerk": "rad²/s⁵",
         "dmp_tau_over_cb_convergence": "1", "jerk_dmp_over_cb": "1"}  # fmt: skip


#: The reach converges once its potential is flat to 5e-8 of its start over 20 control
#: ticks: a tip error of about 1 mm from a start 1.3 m away.
REACH_CONVERGENCE = cb.ConvergenceSettings(window=20, tolerance=5e-8, floor=1e-6)


@dataclass(frozen=True)
class Settings:
    """The problem's parameters (SI units; angles in rad)."""

    target: tuple[float, float] = (0.55, 1.65)
    """Tip goal ``(x, z)`` in the arm's vertical plane (m); the tip starts at the home
    posture's ``(0.63, 0.36)``, so both joints turn by about 1.1 rad."""
    reach_gain: float = 1.5
    """Gain ``k`` of the reach (1/s): the tip error decays as ``e^{−kt}``. At 1.5 the
    first command stays within the elbow's 20 N·m; 3 already saturates it."""
    limit_margin: float = 0.05
    """Fraction of each joint's range kept free by the joint-limit level."""
    convergence: cb.ConvergenceSettings = REACH_CONVERGENCE
    """When the reach counts as converged (:data:`REACH_CONVERGENCE`)."""
    timeout: float = 10.0
    """Longest the reach may take (s)."""
    dt: float = 1e-3
    """Simulator step (s); the DMP is rolled out on the same grid."""
    tracker_kp: float = 900.0
    """Joint-tracker stiffness (1/s²), for the CB program and the DMP execution alike."""
    trim_speed: float = 1e-2
    """The demonstration's tail is cut from where every joint moves slower than this
    (rad/s): the exponential approach has about ``trim_speed / reach_gain`` rad left, which
    the DMP's own attractor covers."""
    n_basis: int = 50
    """Gaussians per joint of the DMP."""
    goal_tolerance: float = 1e-2
    """Joint-space distance to the goal (rad) counted as arrived, for settling times."""
    fps: float = 30.0
    """Frames per second of the meshcat animation."""

    @property
    def reach(self) -> ReachSettings:
        """The reach's settings (in the arm's x–z plane)."""
        return ReachSettings(gain=self.reach_gain, limit_margin=self.limit_margin,
                             convergence=self.convergence, timeout=self.timeout,
                             axes="xz")  # fmt: skip

    def __post_init__(self) -> None:
        if len(self.target) != 2 or not np.isfinite(self.target).all():
            raise InputError(f"target is a finite tip position (x, z) in m, got {self.target}")
        for name in ("reach_gain", "timeout", "dt", "tracker_kp", "trim_speed", "fps"):
            positive(getattr(self, name), name)
        positive(self.goal_tolerance, "goal_tolerance")
        if int(self.n_basis) != self.n_basis or self.n_basis < 2:
            raise InputError(f"n_basis must be an integer ≥ 2, got {self.n_basis!r}")


#: The problem's settings, and small ones for tests and notebooks: a coarser step, fewer
#: Gaussians and frames.
DEFAULT = Settings()
QUICK = Settings(dt=2e-3, n_basis=30, fps=15.0)


class ArmReach(NamedTuple):
    """Everything the problem produced."""

    settings: Settings
    robot: RobotModel
    demonstration: Demonstration
    """The CB program's run (trajectory, controller events)."""
    trimmed: TrimResult
    """The DMP's demonstration: the CB trajectory without its quiescent tail."""
    dmp: DMP
    rollout: DMPTrajectory
    """The DMP from the CB's start to its final posture, over the CB run's duration."""
    execution: SimTrajectory
    """The rollout tracked in the simulator."""

    @property
    def target(self) -> np.ndarray:
        """The tip goal as a world position ``(3,)`` (m)."""
        return np.array([self.settings.target[0], 0.0, self.settings.target[1]])

    @property
    def goal(self) -> np.ndarray:
        """The joint goal ``g``: the CB's final posture ``(2,)`` (rad)."""
        return self.demonstration.trajectory.q[-1].copy()


def check_reachable(target: tuple[float, float]) -> None:
    """Raise :class:`~cbopt.errors.InputError` unless the tip can reach ``target``."""
    meta = robots.metadata(ROBOT)
    l1, l2 = meta["link_lengths"]
    distance = float(np.hypot(target[0], target[1] - meta["shoulder_height"]))
    if not abs(l1 - l2) <= distance <= l1 + l2:
        raise InputError(
            f"target {tuple(target)} is {distance:.3f} m from the shoulder; the tip reaches "
            f"between {abs(l1 - l2):.2f} and {l1 + l2:.2f} m"
        )


def demonstrate(
    robot: RobotModel,
    settings: Settings,
    *,
    via: tuple[tuple[float, float], ...] = (),
    progress: bool = False,
) -> Demonstration:
    """Run the CB program ``reach ◁ joint_limits`` (:func:`cbopt.tasks.reach.reach_program`:
    the tip in the x–z plane) from the home posture and record it, first through the tip
    positions ``via`` (each a step ``via 1``, ``via 2`` … run to convergence)."""
    for point in (*via, settings.target):
        check_reachable(point)
    program = reach_program(robot, "tip", _world(settings.target), via=[_world(p) for p in via],
                            tau="arm", settings=settings.reach,
                            driver=DriverSettings(kp=settings.tracker_kp))  # fmt: skip
    return run_program(program, Simulator(robot, dt=settings.dt), progress=progress)


def _world(point: tuple[float, float]) -> np.ndarray:
    """A tip position ``(x, z)`` of the arm's plane as a world position (m)."""
    return np.array([point[0], 0.0, point[1]])


def learn(demonstration: Demonstration, settings: Settings) -> tuple[TrimResult, DMP]:
    """Cut the quiescent tail off the recorded joints and fit a DMP to the rest."""
    traj = demonstration.trajectory
    cut = trim_quiescent(traj.t, traj.q, v=traj.v, speed_tol=settings.trim_speed)
    dmp = DMP(traj.n_dof, settings.n_basis)
    dmp.fit(cut.t, cut.x, xd=traj.v[cut.index], xdd=traj.a[cut.index])
    return cut, dmp


def execute(
    robot: RobotModel, rollout: Trajectory, settings: Settings, *, progress: bool = False
) -> SimTrajectory:
    """Track ``rollout`` (from its first posture, at rest) in the simulator."""
    sim = Simulator(robot, dt=settings.dt, q0=rollout.q[0])
    run = follow(sim, TimedReference(rollout), kp=settings.tracker_kp,
                 max_duration=rollout.duration + settings.dt, progress=progress)  # fmt: skip
    return run.trajectory


def solve(settings: Settings | None = None, *, progress: bool = False) -> ArmReach:
    """The whole pipeline (module docstring): CB demonstration → DMP → execution."""
    settings = settings or Settings()
    robot = robots.load(ROBOT)
    demo = demonstrate(robot, settings, progress=progress)
    cut, dmp = learn(demo, settings)
    traj = demo.trajectory
    rollout = dmp.rollout(x0=traj.q[0], goal=traj.q[-1], dt=settings.dt, duration=traj.duration)
    execution = execute(robot, rollout, settings, progress=progress)
    return ArmReach(settings, robot, demo, cut, dmp, rollout, execution)


# ---------------------------------------------------------------------- measures
def _tip_error(result: ArmReach, q: np.ndarray) -> float:
    """Distance of the tip at ``q`` from the target in the arm's plane (m)."""
    return float(np.linalg.norm((result.robot.frame_position(q, "tip") - result.target)[[0, 2]]))


def _per_joint(values: np.ndarray) -> dict[str, float]:
    return {joint: float(v) for joint, v in zip(JOINTS, values, strict=True)}


def measure(result: ArmReach) -> dict:
    """The problem's metrics (angles in rad, times in s, tip errors in m, smoothness as
    ``∫‖x⃛‖² dt`` in rad²/s⁵ over each record)."""
    s, cut, rollout, execution = result.settings, result.trimmed, result.rollout, result.execution
    demo = result.demonstration.trajectory
    goal, tol = result.goal, s.goal_tolerance
    converged = [e.t for e in result.demonstration.controller_events() if e.kind == "converged"]
    # reproduction: the DMP against its demonstration, sample by sample on the DMP's clock
    clock = cut.t - cut.t[0]
    dmp_at = np.column_stack([np.interp(clock, rollout.t, rollout.q[:, j]) for j in range(2)])
    reproduction = dmp_at - cut.x
    tracking = execution.q - rollout.q
    at_tau = np.interp(result.dmp.tau, rollout.t, np.arange(rollout.n_steps))
    jerk_cb, jerk_dmp = demo.integrated_squared_jerk(), rollout.integrated_squared_jerk()
    return {
        "settings": {
            "target_m": list(s.target),
            "reach_gain_per_s": s.reach_gain,
            "dt_s": s.dt,
            "n_basis": s.n_basis,
            "trim_speed_rad_s": s.trim_speed,
            "goal_tolerance_rad": tol,
        },
        "cb": {
            "completed": result.demonstration.completed,
            "program_outcome": result.demonstration.outcome,
            "reach_residual_m": result.demonstration.report("reach", "reach").residual,
            "reach_tolerance_m": result.demonstration.report("reach", "reach").tolerance,
            "convergence_time_s": converged[0] if converged else None,
            "duration_s": demo.duration,
            "settling_time_s": demo.settling_time(goal, tol),
            "tip_error_m": _tip_error(result, demo.q[-1]),
            "peak_speed_rad_s": _per_joint(np.abs(demo.v).max(axis=0)),
            "saturation_events": len(demo.events_of("saturation")),
            "integrated_squared_jerk": jerk_cb,
        },
        "dmp": {
            "tau_s": float(result.dmp.tau),
            "trimmed_s": float(demo.duration - (cut.t[-1] - cut.t[0])),
            "reproduction_rmse_rad": _per_joint(np.sqrt((reproduction**2).mean(axis=0))),
            "reproduction_max_error_rad": _per_joint(np.abs(reproduction).max(axis=0)),
            "goal_error_at_tau_rad": float(np.abs(rollout.q[round(at_tau)] - goal).max()),
            "final_goal_error_rad": float(np.abs(rollout.q[-1] - goal).max()),
            "settling_time_s": rollout.settling_time(goal, tol),
            "tip_error_m": _tip_error(result, rollout.q[-1]),
            "integrated_squared_jerk": jerk_dmp,
        },
        "execution": {
            "tracking_rmse_rad": _per_joint(np.sqrt((tracking**2).mean(axis=0))),
            "tracking_max_error_rad": _per_joint(np.abs(tracking).max(axis=0)),
            "final_goal_error_rad": float(np.abs(execution.q[-1] - goal).max()),
            "settling_time_s": execution.settling_time(goal, tol),
            "tip_error_m": _tip_error(result, execution.q[-1]),
            "saturation_events": len(execution.events_of("saturation")),
            "integrated_squared_jerk": execution.integrated_squared_jerk(),
        },
        "ratios": {
            "dmp_tau_over_cb_convergence": float(result.dmp.tau / converged[0])
            if converged
            else None,
            "jerk_dmp_over_cb": jerk_dmp / jerk_cb,
        },
    }


# ---------------------------------------------------------------------- figure and scene
def figure(result: ArmReach) -> Figure:
    """Report Figure 1: each joint's angle against time, the CB demonstration in red and
    the DMP in blue (same start and goal); the DMP's simulated execution dotted on top,
    the CB's convergence and the DMP's ``τ`` marked."""
    demo = result.demonstration.trajectory
    fig = plot_joint_trajectories(
        [("CB demonstration", demo, DEMO_COLOR, {"linewidth": 3.6}),  # wide under the DMP
         ("DMP (same start and goal)", result.rollout, DMP_COLOR)],
        [(j, joint) for j, joint in enumerate(JOINTS)],
        title="Figure 1: two-link arm, CB demonstration and its DMP",
    )  # fmt: skip
    converged = [e.t for e in result.demonstration.controller_events() if e.kind == "converged"]
    for j, ax in enumerate(fig.axes):
        ax.plot(result.execution.t, result.execution.q[:, j], color="0.1", linestyle=":",
                linewidth=0.9, label="DMP executed in the simulator")  # fmt: skip
        ax.axvline(result.dmp.tau, color=DMP_COLOR, linewidth=0.8, linestyle="--",
                   label=f"DMP τ = {result.dmp.tau:.2f} s")  # fmt: skip
        if converged:
            ax.axvline(converged[0], color=DEMO_COLOR, linewidth=0.8, linestyle="--",
                       label=f"CB converged, {converged[0]:.2f} s")  # fmt: skip
    fig.axes[0].legend(loc="best", fontsize=8)
    return fig


def _tip_path(robot: RobotModel, q: np.ndarray, step: int) -> np.ndarray:
    return np.array([robot.frame_position(qk, "tip") for qk in q[::step]])


def scene(result: ArmReach) -> Scene:
    """A meshcat scene playing the CB demonstration, then (after a pause) the DMP
    execution; the target is a green ball, the tip paths are drawn in the figure's colours
    (red CB, blue DMP) and a ball of the playing motion's colour rides on the tip."""
    robot, demo, execution = result.robot, result.demonstration.trajectory, result.execution
    pause = 0.5
    offset = demo.t[-1] + pause
    t = np.concatenate([demo.t, offset + execution.t])
    q = np.vstack([demo.q, execution.q])
    zeros = np.zeros((t.size, robot.nv))
    both = Trajectory(t, q, zeros, zeros)
    view = Scene(robot)
    view.add_marker("target", result.target, radius=0.03)
    step = max(1, round(1.0 / (result.settings.fps * result.settings.dt)))
    for name, traj, colour in (("cb", demo, DEMO_COLOR), ("dmp", execution, DMP_COLOR)):
        path = _tip_path(robot, traj.q, step) + [0.0, -0.05, 0.0]  # in front of the arm
        view.add_path(name, path, color=colour, linewidth=3)
        view.add_marker(f"{name}_tip", path[0], color=colour, radius=0.045)

    def mark_tip(frame, time: float) -> None:
        i = min(int(np.searchsorted(t, time)), t.size - 1)
        playing = "cb" if time < offset else "dmp"
        for name in ("cb", "dmp"):
            frame["markers"][f"{name}_tip"].set_property("visible", "boolean", name == playing)
        frame["markers"][f"{playing}_tip"].set_transform(
            _translation(robot.frame_position(q[i], "tip"))
        )

    # look at the arm's plane from its front (−y: x to the right, z up)
    centre = np.array([0.3, 0.0, 1.15])
    view.set_camera(centre, centre + [0.45, -1.5, 0.3])
    view.add_frame_drawer(mark_tip)
    view.animate(both, fps=result.settings.fps)
    return view


def _translation(p: np.ndarray) -> np.ndarray:
    T = np.eye(4)
    T[:3, 3] = p
    return T


# ---------------------------------------------------------------------- the problem
def run(out_dir: Path, *, quick: bool = False, progress: bool = True) -> dict:
    """Solve the problem and write the figure, the animation and ``metrics.json`` into
    ``out_dir``; return the metrics."""
    out_dir = make_dir(out_dir)
    result = solve(QUICK if quick else Settings(), progress=progress)
    metrics = measure(result)
    png = save_figure(figure(result), out_dir / FIGURE)
    with scene(result) as view:
        html = view.save_html(out_dir / ANIMATION, title="cbopt — arm_reach: CB, then DMP")
    metrics["files"] = [png.name, html.name, "metrics.json"]
    write_metrics(out_dir, metrics, UNITS)
    if progress:
        rmse = metrics["dmp"]["reproduction_rmse_rad"]
        print(f"  CB converged in {metrics['cb']['convergence_time_s']:.2f} s, DMP τ = "
              f"{metrics['dmp']['tau_s']:.2f} s; reproduction RMSE "
              + ", ".join(f"{j} {v:.2e} rad" for j, v in rmse.items()))  # fmt: skip
    return metrics


def main(argv: list[str] | None = None) -> None:
    command_line("arm_reach", run, __doc__, argv)


if __name__ == "__main__":
    main()

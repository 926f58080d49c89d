"""uBot box pick-up: a learned Control Basis program demonstrates, a DMP reproduces and
generalises (report §4, Figures 2 and 3).

1. **Learn the program.** Q-learning over Control Basis predicate states picks which
   composite controllers to run, in which order (:mod:`problems._box_learning`; the
   transition model was obtained by simulation, see there).
2. **Demonstrate.** The learned program runs in the simulator: each composite until its
   predicates converge. The arm joints' motor command (the tracker's reference ``q_r``,
   which carries the squeeze as an offset from the measured posture) is the demonstration.
3. **Learn the DMP.** The demonstration's quiescent stretches — the CB waiting for each
   convergence — are trimmed, and one 8-DOF DMP (both arms) learns the rest.
4. **Execute.** The DMP rollout is tracked in the simulator by the trajectory-tracking
   controller under the joint-limit level; it must complete the same task, faster and
   smoother than the demonstration.
5. **Generalise.** Goal +5° (both upper-arm yaws) and time scaled ×0.5 and ×2: the task
   still completes and the joint trajectories keep their shape.

Writes to ``out_dir``: ``figure2_box_dmp.png`` (right shoulder and right elbow,
demonstration red, DMP blue), ``figure3a_goal_offset.png``, ``figure3b_time_scaling.png``,
``learning_curve.png``, ``ubot_box_pickup.html`` (meshcat: the CB demonstration, then the
DMP execution) and ``metrics.json``. Run ``python -m problems.ubot_box_pickup`` or
``cbopt run ubot_box_pickup``.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import asdict, replace
from pathlib import Path

import numpy as np
from matplotlib.figure import Figure
from numpy.typing import ArrayLike
from tqdm.auto import tqdm

import robots
from cbopt.cb.learning import QLearningSettings, evaluate, greedy_run, q_learning
from cbopt.cb.program import ControlProgram, Demonstration
from cbopt.dmp import DMP, compress_slow, trim_quiescent
from cbopt.model import RobotModel
from cbopt.sim import SimTrajectory, Simulator
from cbopt.trajectory import Trajectory
from cbopt.viz.plots import (
    DEMO_COLOR,
    DMP_COLOR,
    plot_joint_trajectories,
    plot_learning_curve,
    save_figure,
)
from cbopt.viz.scene import Scene
from cbopt.world import World
from problems import command_line, write_metrics
from problems._box_learning import SimulatorEnvironment, TableEnvironment, load_table
from problems._box_task import DMP_DRIVER, BoxTask, task_outcome, tracking_step

#: Q-learning on the cached transition model. Its transitions are deterministic, so each
#: update takes the whole one-step target (α = 1): with α = 0.5 an action tried once less
#: than a near-equal one (after ``place``: ``release`` 16.6 against ``reach`` 16.3, both
#: let go) could still lose, and some seeds ended the program with ``reach``.
LEARNING = QLearningSettings(episodes=400, alpha=1.0, gamma=0.95, epsilon=0.5,
                             epsilon_decay=0.99, max_actions=12, seed=0)  # fmt: skip
EVALUATIONS = 20
#: Live evaluations of the learned policy in the simulator, the box moved by up to ±1 cm.
LIVE_EVALUATIONS = 4
BOX_JITTER = 0.01
#: DMP: Gaussians; how the demonstration's pauses are cut and its slow convergence tails
#: (the CB waiting for each predicate) played faster before fitting.
N_BASIS = 100
TRIM = {"speed_tol": 0.02, "min_duration": 0.05, "keep": 0.05}
COMPRESS = {"speed_floor": 0.3, "max_speedup": 2.0}
#: Generalisation: the goal of both upper-arm yaws offset by 5° (the hands end turned a
#: little; a pitch or elbow offset would lift and set the box down elsewhere), time scales.
GOAL_OFFSET = np.deg2rad(5.0)
GOAL_JOINTS = ("left_upper_arm_yaw", "right_upper_arm_yaw")
TIME_SCALES = (0.5, 2.0)
FIGURE_JOINTS = ("right_shoulder_pitch", "right_elbow")


# ---------------------------------------------------------------------- stages
def learn(settings: QLearningSettings, progress: bool) -> tuple[tuple[str, ...], dict, object]:
    """Q-learning on the transition model → the greedy program and its evaluation."""
    env = TableEnvironment(load_table())
    result = q_learning(env, settings, progress=progress)
    actions, success = greedy_run(env, result, np.random.default_rng(0), settings.max_actions)
    rate = evaluate(env, result, episodes=EVALUATIONS, seed=1)
    info = {"program": list(actions), "greedy_success": success, "success_rate": rate,
            "episodes": settings.episodes,
            "final_success_rate_last_50": result.curve.success_rate(last=50)}  # fmt: skip
    return tuple(actions), info, result


def evaluate_live(robot: RobotModel, result: object, episodes: int) -> float:
    """Success rate of the greedy policy run live in the simulator from seeded starts with
    the box moved by up to ±BOX_JITTER forwards or back (the controllers' targets follow
    the box pose sensor)."""

    def world_of(rng: np.random.Generator) -> World:
        return World.ubot_box_task(box_x=0.30 + rng.uniform(-BOX_JITTER, BOX_JITTER))

    env = SimulatorEnvironment(robot, world_of)
    return evaluate(env, result, episodes=episodes, seed=2)


def offset_goal(robot: RobotModel, dmp: DMP) -> np.ndarray:
    """The DMP's goal with :data:`GOAL_JOINTS` moved by :data:`GOAL_OFFSET`."""
    goal = dmp.goal.copy()
    arms = robot.groups["arms"]
    goal[[arms.index(j) for j in GOAL_JOINTS]] += GOAL_OFFSET
    return goal


def arm_columns(robot: RobotModel) -> np.ndarray:
    """Indices into q of the arm joints (both arms, revolute: q and v coincide there)."""
    return robot.q_indices("arms")


def retime(
    robot: RobotModel, demo: Demonstration
) -> tuple[Trajectory, Callable[[ArrayLike], np.ndarray]]:
    """The arm-joint motor command with the CB pauses cut and its slow convergence tails
    played faster — what the DMP learns — and the map from the demonstration's times
    (e.g. of its events) to that clock."""
    cols = arm_columns(robot)
    t, x = demo.trajectory.t, demo.reference[:, cols]
    cut = trim_quiescent(t, x, **TRIM)
    fast = compress_slow(cut.t - cut.t[0], cut.x, **COMPRESS)

    def clock(times: ArrayLike) -> np.ndarray:
        return fast.map_time(cut.map_time(times) - cut.t[0])

    return Trajectory.from_positions(fast.t, fast.x), clock


def fit_dmp(robot: RobotModel, demo: Demonstration) -> tuple[DMP, Trajectory, float]:
    """Fit the DMP to the re-timed demonstration (:func:`retime`); also returns the
    seconds saved."""
    shown, _ = retime(robot, demo)
    dmp = DMP(shown.n_dof, n_basis=N_BASIS).fit(shown)
    return dmp, shown, float(demo.trajectory.duration - shown.t[-1])


def execute(task: BoxTask, sim: Simulator, reference: Trajectory) -> Demonstration:
    """Track an arm-joint reference in the simulator (tracking ◁ joint limits)."""
    step = tracking_step(task, reference, sim.t)
    return ControlProgram(task.robot, [step], settings=DMP_DRIVER).run(sim, raise_on_timeout=False)


def completion_time(demo: Demonstration, world: World) -> float:
    """When the task was done: the first sample after which the box is back down, held
    no more, and stays so (s from the start of the run)."""
    traj = demo.trajectory
    start = world.box.pose.translation
    free = np.stack([np.linalg.norm(traj.contact_forces[h], axis=1) < 0.5
                     for h in ("left_hand", "right_hand")]).all(axis=0)  # fmt: skip
    down = np.linalg.norm(traj.box_pose[:, :3] - start, axis=1) <= 0.02
    done = free & down
    lifted = np.flatnonzero(traj.box_pose[:, 2] - start[2] >= 0.1)
    if not lifted.size:
        return float("nan")
    after = np.flatnonzero(~done[lifted[-1] :])
    k = lifted[-1] + (after[-1] + 1 if after.size else 0)
    return float(traj.t[min(k, traj.n_steps - 1)] - traj.t[0])


def profile_correlation(a: Trajectory, b: Trajectory, n: int = 400) -> float:
    """Correlation of the joint-speed profiles after normalising time to [0, 1]
    (all joints stacked)."""
    u = np.linspace(0.0, 1.0, n)

    def profile(traj: Trajectory) -> np.ndarray:
        s = (traj.t - traj.t[0]) / traj.duration
        return np.concatenate([np.interp(u, s, traj.v[:, j]) for j in range(traj.n_dof)])

    return float(np.corrcoef(profile(a), profile(b))[0, 1])


def arm_part(traj: SimTrajectory, robot: RobotModel, start: float = 0.0) -> Trajectory:
    """The arm joints of a simulated run, time from its start."""
    cols = arm_columns(robot)
    iv = robot.v_indices("arms")
    return Trajectory(traj.t - traj.t[0] + start, traj.q[:, cols], traj.v[:, iv], traj.a[:, iv])


# ---------------------------------------------------------------------- the problem
def run(out_dir: Path, *, quick: bool = False, progress: bool = True) -> dict:
    """The whole pipeline (module docstring); ``quick`` learns with half the episodes."""
    out_dir = Path(out_dir)
    stages = tqdm(total=5, desc="ubot_box_pickup", disable=not progress)
    robot = robots.load("ubot")
    world = World.ubot_box_task()
    metrics: dict = {}

    settings = replace(LEARNING, episodes=LEARNING.episodes // 2) if quick else LEARNING
    actions, metrics["learning"], result = learn(settings, progress)
    metrics["learning"]["live_success_rate"] = evaluate_live(
        robot, result, LIVE_EVALUATIONS // 2 if quick else LIVE_EVALUATIONS
    )
    save_figure(plot_learning_curve(result.curve.returns, result.curve.successes),
                out_dir / "learning_curve.png")  # fmt: skip
    stages.update()

    task = BoxTask(robot, world)
    sim = Simulator(robot, world)
    demo = task.program(actions).run(sim, progress=False)
    cb_outcome = task_outcome(demo.trajectory, world)
    metrics["cb"] = {"duration": demo.trajectory.duration, "outcome": asdict(cb_outcome),
                     "success": cb_outcome.success,
                     "completion_time": completion_time(demo, world),
                     "steps": demo.step_spans()}  # fmt: skip
    stages.update()

    dmp, trimmed, saved = fit_dmp(robot, demo)
    rollout = dmp.rollout(dt=sim.dt)
    at_demo_times = np.stack(
        [np.interp(trimmed.t, rollout.t, rollout.q[:, j]) for j in range(rollout.n_dof)], axis=1
    )
    metrics["dmp"] = {
        "n_basis": N_BASIS,
        "tau": dmp.tau,
        "seconds_saved_by_retiming": saved,
        "rmse_to_demo": float(np.sqrt(np.mean((at_demo_times - trimmed.q) ** 2))),
        "max_error_to_demo": float(np.abs(at_demo_times - trimmed.q).max()),
    }
    stages.update()

    runs: dict[str, tuple[Trajectory, Demonstration]] = {}
    variants = {"dmp": rollout}
    variants["goal+5deg"] = dmp.rollout(goal=offset_goal(robot, dmp), dt=sim.dt)
    for scale in TIME_SCALES:
        variants[f"time x{scale:g}"] = dmp.rollout(tau=dmp.tau * scale, dt=sim.dt)
    for name, reference in variants.items():
        sim = Simulator(robot, world)
        runs[name] = (reference, execute(task, sim, reference))
    stages.update()

    cb_time = metrics["cb"]["completion_time"]
    demo_arms = arm_part(demo.trajectory, robot)
    metrics["executions"] = {}
    for name, (reference, run_demo) in runs.items():
        outcome = task_outcome(run_demo.trajectory, world)
        n = min(reference.n_steps, run_demo.trajectory.n_steps)
        commanded = run_demo.reference[:n, arm_columns(robot)]
        metrics["executions"][name] = {
            "outcome": asdict(outcome),
            "success": outcome.success,
            "completed": outcome.completed,
            "completion_time": completion_time(run_demo, world),
            "shape_correlation_to_dmp": profile_correlation(variants["dmp"], reference),
            "shape_correlation_to_demo": profile_correlation(trimmed, reference),
            "reference_error_max": float(np.abs(commanded - reference.q[:n]).max()),
        }
    dmp_run = metrics["executions"]["dmp"]
    metrics["dmp"]["completion_time_ratio"] = dmp_run["completion_time"] / cb_time
    metrics["dmp"]["jerk_demo"] = demo_arms.integrated_squared_jerk()
    metrics["dmp"]["jerk_dmp"] = arm_part(
        runs["dmp"][1].trajectory, robot
    ).integrated_squared_jerk()

    for name, fig in make_figures(robot, trimmed, variants).items():
        save_figure(fig, out_dir / f"{name}.png")
    _scene(out_dir, robot, world, demo, runs["dmp"][1])
    stages.update()
    stages.close()
    write_metrics(out_dir, metrics)
    return metrics


def make_figures(
    robot: RobotModel, demonstration: Trajectory, variants: dict[str, Trajectory]
) -> dict[str, Figure]:
    """Figures 2, 3a and 3b of the report from the (re-timed) demonstration and the DMP
    rollouts (``variants``: ``"dmp"``, ``"goal+5deg"``, ``"time x…"``)."""
    trimmed = demonstration
    arms = robot.groups["arms"]
    columns = [(arms.index(j), j.replace("_", " ")) for j in FIGURE_JOINTS]
    fig2 = plot_joint_trajectories(
        [("demonstration (CB, pauses trimmed)", trimmed, DEMO_COLOR),
         ("DMP", variants["dmp"], DMP_COLOR)],
        columns, title="Figure 2 — uBot box pick-up: demonstration vs DMP",
    )  # fmt: skip

    fig3a = plot_joint_trajectories(
        [("demonstration", trimmed, DEMO_COLOR), ("DMP, same goal", variants["dmp"], "0.55"),
         ("DMP, goal +5°", variants["goal+5deg"], DMP_COLOR)],
        [(arms.index(GOAL_JOINTS[1]), GOAL_JOINTS[1].replace("_", " "))],
        title="Figure 3a — generalisation in joint space (goal +5°)",
    )  # fmt: skip

    scaled = [(name, traj) for name, traj in variants.items() if name.startswith("time")]
    fig3b = plot_joint_trajectories(
        [("demonstration", trimmed, DEMO_COLOR)]
        + [(f"DMP, τ {name[5:]}", traj, color) for (name, traj), color
           in zip(scaled, (DMP_COLOR, "#2ca02c"), strict=False)],
        columns[:1], title="Figure 3b — generalisation in time (τ scaled)",
    )  # fmt: skip
    return {"figure2_box_dmp": fig2, "figure3a_goal_offset": fig3a,
            "figure3b_time_scaling": fig3b}  # fmt: skip


def _scene(out_dir, robot, world, demo, dmp_run) -> None:
    with Scene(robot, world=world) as scene:
        scene.animate(demo.trajectory)
        scene.save_html(out_dir / "ubot_box_pickup_cb.html", title="uBot box pick-up: CB demo")
    with Scene(robot, world=world) as scene:
        scene.animate(dmp_run.trajectory)
        scene.save_html(out_dir / "ubot_box_pickup.html", title="uBot box pick-up: DMP")


def main(argv: list[str] | None = None) -> None:
    metrics = command_line("ubot_box_pickup", run, __doc__, argv)
    print({k: metrics[k].get("success") for k in metrics if isinstance(metrics[k], dict)})


if __name__ == "__main__":
    main()

"""uBot box pick-up: a learned Control Basis program demonstrates, a DMP reproduces and
generalises (report §4, Figures 2 and 3).

1. **Learn the program.** Q-learning over Control Basis predicate states picks which
   composite controllers to run, in which order (:mod:`cbopt.tasks.box.learning`; the
   transition model ``problems/data/ubot_box_transitions.json`` was recorded in the
   simulator by :func:`cbopt.cb.learning.explore` — re-record it after changing the
   task's controllers with ``python -c "from problems.ubot_box_pickup import record;
   record()"``, see :func:`record`). The greedy policy is also run live in the simulator
   from perturbed starts.
2. **Demonstrate.** The learned program runs in the simulator: each composite until its
   predicates converge. The arm joints' motor command (the tracker's reference ``q_r``,
   which carries the squeeze as an offset from the measured posture) is the demonstration.
3. **Learn the DMP.** The demonstration's slow tails — the CB waiting for each
   convergence — are played faster and its still stretches cut
   (:func:`cbopt.execution.retime` with :data:`cbopt.tasks.box.RETIME`), and one 8-DOF
   DMP (both arms) learns the rest by the rollout fit (least squares on the movement
   itself, :mod:`cbopt.dmp.rollout_fit`); the metrics give its RMSE and largest error to
   the demonstration.
4. **Execute.** The DMP rollout is tracked in the simulator by the trajectory-tracking
   controller under the joint-limit level (:func:`cbopt.execution.execute_trajectory`);
   it must complete the same task, faster and smoother than the demonstration, keeping
   the box within 10° of level while it carries it (the metrics give each run's largest
   tilt, ``max_tilt_deg``).
5. **Generalise.** Goal +5° (both upper-arm yaws) and time scaled ×0.5 and ×1.5: the task
   still completes and the joint trajectories keep their shape. Every rollout is kept
   within the arms' joint-speed limits (3 rad/s) by slowing its phase where a limit binds
   (:mod:`cbopt.dmp.limits`, ``time_scaling="local"``: the same path, played slower
   there); the metrics give each variant's peak speed against the limit.

Writes to ``out_dir``: ``figure2_box_dmp.png`` (right shoulder and right elbow,
demonstration red, DMP blue), ``figure3a_goal_offset.png``, ``figure3b_time_scaling.png``,
``learning_curve.png``, ``ubot_box_pickup.html`` (meshcat: the DMP execution),
``ubot_box_pickup_cb.html`` (the CB demonstration) and ``metrics.json``. Run
``python -m problems.ubot_box_pickup`` or ``cbopt run ubot_box_pickup``.

Swept (``cbopt sweep``, :data:`SWEEP`): how far the learned DMP generalises — goal offset ×
time scale × the box's position and mass, one execution each (:func:`cell`).
"""

from __future__ import annotations

import functools
import warnings
from dataclasses import asdict, replace
from pathlib import Path

import numpy as np
from matplotlib.figure import Figure
from tqdm.auto import tqdm

import robots
from cbopt.cb.learning import (
    QLearningSettings,
    TableEnvironment,
    TransitionTable,
    evaluate,
    explore,
    learn_program,
)
from cbopt.cb.program import Demonstration
from cbopt.dmp import DMP, DMPTrajectory, MotionLimits
from cbopt.errors import FitWarning
from cbopt.execution import Retimed, execute_trajectory, retime, run_program
from cbopt.execution.environment import SimulatorEnvironment
from cbopt.model import RobotModel
from cbopt.sim import Simulator
from cbopt.sweep import Parameter, SweepProblem
from cbopt.tasks import box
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

#: How long the default run takes (s): ``cbopt run ubot_box_pickup``, measured on a 2-core machine.
RUN_TIME_S = 68.0

#: The transition model Q-learning runs on (recorded by cbopt.cb.learning.explore).
TABLE = Path(__file__).resolve().parent / "data" / "ubot_box_transitions.json"
#: Greedy evaluations on the recorded model (Q-learning itself takes the task's settings,
#: :data:`cbopt.tasks.box.LEARNING`).
EVALUATIONS = 20
#: Live evaluations of the learned policy in the simulator, the box moved by up to ±1 cm.
LIVE_EVALUATIONS = 4
BOX_JITTER = 0.01
#: DMP: Gaussians per joint over the re-timed demonstration (≈ 9.8 s, ``box.RETIME``), learned
#: by the rollout fit (the default; RMSE 2.1e-3 rad, max 0.029 rad, against 1.3e-2 and 0.042 of
#: the forcing-term fit through the recording's velocities, measured). 50 follow it closely
#: enough to keep the box level (2.6°) and smooth the CB's velocity steps: 100 reproduce it to
#: 8.9e-4 rad, velocity steps included, and the executed DMP's jerk then exceeds the demo's
#: (4.2e9 against 3.0e9; 2.0e9 with 50, measured).
N_BASIS = 50
#: Generalisation: the goal of both upper-arm yaws offset by 5° (the hands end turned a
#: little; a pitch or elbow offset would lift and set the box down elsewhere), time scales.
GOAL_OFFSET = np.deg2rad(5.0)
GOAL_JOINTS = ("left_upper_arm_yaw", "right_upper_arm_yaw")
#: Time scales of the generalisation. Slower than ×1.5 is beyond the demonstrated grip: the
#: demonstration itself replayed twice as slowly lets the box slip down in the hands at the top
#: of the lift and tilt 17° (15° at ×1.75; 2.6° up to ×1.5, measured), and the DMP, which
#: reproduces it, does the same. (The forcing-term fit through the recording's velocities held
#: it at ×2 only by missing the demonstration: it squeezed up to 1.3 cm tighter.)
TIME_SCALES = (0.5, 1.5)
FIGURE_JOINTS = ("right_shoulder_pitch", "right_elbow")
LEARNING_TITLE = "Q-learning of the box pick-up program (recorded transition model)"
#: The units of the metrics whose names do not say them (:func:`problems.metric_units`).
UNITS = {
    "duration": "s", "completion_time": "s", "tau": "s", "seconds_saved_by_retiming": "s",
    "steps": "s", "max_lift": "m", "final_offset": "m", "max_tilt": "deg",
    "rmse_to_demo": "rad", "max_error_to_demo": "rad", "reference_error_max": "rad",
    "residual": "m or N (the controller's task units)", "jerk_demo": "rad²/s⁵",
    "jerk_dmp": "rad²/s⁵", "n_basis": "1", "episodes": "1", "success_rate": "1",
    "greedy_success": "1", "final_success_rate_last_50": "1", "live_success_rate": "1",
    "reproduction_error_of_span": "1", "completion_time_ratio": "1", "time_scale": "1",
    "shape_correlation_to_dmp": "1", "shape_correlation_to_demo": "1",
    "limit_violations": "1", "peak_speed_over_limit": "1", "free_peak_speed_over_limit": "1",
}  # fmt: skip


def environment(robot: RobotModel) -> SimulatorEnvironment:
    """The box task live in the simulator, from the task's world (what the table records)."""
    return SimulatorEnvironment(robot, box.BoxEpisodes(robot), lambda rng: World.ubot_box_task(),
                                driver=box.DRIVER)  # fmt: skip


def record(progress: bool = True) -> TransitionTable:
    """Record the transition model anew into ``TABLE`` and return it: from the start, every
    action of :data:`cbopt.tasks.box.ACTIONS` once from the first situation of each state
    reachable in at most 8 actions (:func:`cbopt.cb.learning.explore`)."""
    table = explore(environment(robots.load("ubot")), box.PREDICATES, max_depth=8,
                    progress=progress)  # fmt: skip
    TABLE.write_text(table.to_json())
    return table


def learn(settings: QLearningSettings, progress: bool) -> tuple[tuple[str, ...], dict, object]:
    """Q-learning on the recorded transition model → the greedy program, its evaluation."""
    table = TransitionTable.from_json(TABLE.read_text(), predicates=box.PREDICATES,
                                      actions=box.ACTIONS)  # fmt: skip
    env = TableEnvironment(table)
    actions, success, result = learn_program(env, settings, progress=progress)
    info = {"program": list(actions), "greedy_success": success, "episodes": settings.episodes,
            "success_rate": evaluate(env, result, episodes=EVALUATIONS, seed=1),
            "final_success_rate_last_50": result.curve.success_rate(last=50)}  # fmt: skip
    return tuple(actions), info, result


def evaluate_live(robot: RobotModel, result: object, episodes: int) -> float:
    """Success rate of the greedy policy run live in the simulator from seeded starts with
    the box moved by up to ±BOX_JITTER forwards or back (the controllers' targets follow
    the box pose sensor)."""

    def world_of(rng: np.random.Generator) -> World:
        return World.ubot_box_task(box_x=0.30 + rng.uniform(-BOX_JITTER, BOX_JITTER))

    env = SimulatorEnvironment(robot, box.BoxEpisodes(robot), world_of, driver=box.DRIVER)
    return evaluate(env, result, episodes=episodes, seed=2)  # type: ignore[arg-type]


def profile_correlation(a: Trajectory, b: Trajectory, n: int = 400) -> float:
    """Correlation of the joint-speed profiles after normalising time to [0, 1]
    (all joints stacked)."""
    u = np.linspace(0.0, 1.0, n)

    def profile(traj: Trajectory) -> np.ndarray:
        s = (traj.t - traj.t[0]) / traj.duration
        return np.concatenate([np.interp(u, s, traj.v[:, j]) for j in range(traj.n_dof)])

    return float(np.corrcoef(profile(a), profile(b))[0, 1])


def goal_residuals(demo) -> dict[str, dict[str, float | bool]]:
    """Per program step, its goal controllers' residuals (task units: m, N) and whether each
    reached its goal (not only converged)."""
    ends = {e.source: e.data["residuals"] for e in demo.controller_events()
            if e.kind in ("converged", "stalled")}  # fmt: skip
    return {step: {name: {"residual": value, "reached": demo.report(step, name).reached}
                   for name, value in ends.get(step, {}).items()}
            for step in demo.steps}  # fmt: skip


def path_deviation(kept: DMPTrajectory, free: DMPTrajectory) -> float:
    """The largest distance (rad) of a limit-kept rollout from the unconstrained one at the
    same phase: slowing the phase changes when, not where, the joints go."""
    return float(max(np.abs(kept.x[:, j] - np.interp(-kept.s, -free.s, free.x[:, j])).max()
                     for j in range(kept.n_dof)))  # fmt: skip


def arms_of(robot: RobotModel, traj: Trajectory) -> Trajectory:
    """The arm joints of a robot trajectory, time from its start."""
    q, v = robot.q_indices("arms"), robot.v_indices("arms")
    return Trajectory(traj.t - traj.t[0], traj.q[:, q], traj.v[:, v], traj.a[:, v])


def demonstrate(
    robot: RobotModel, world: World, actions: tuple[str, ...]
) -> tuple[Demonstration, Retimed, DMP]:
    """The program ``actions`` run in the simulator (the demonstration), re-timed for the
    DMP (:data:`cbopt.tasks.box.RETIME`), and the DMP of :data:`N_BASIS` Gaussians fitted
    to it."""
    demo = run_program(box.BoxTask(robot, world).program(actions), Simulator(robot, world))
    shown = retime(demo, robot, "arms", box.RETIME)
    return demo, shown, DMP(shown.trajectory.n_dof, n_basis=N_BASIS).fit(shown.trajectory)


def offset_goal(robot: RobotModel, dmp: DMP, offset: float) -> np.ndarray:
    """The DMP's goal with both upper-arm yaws (:data:`GOAL_JOINTS`) turned by ``offset``
    (rad)."""
    goal = dmp.goal.copy()
    goal[[robot.groups["arms"].index(j) for j in GOAL_JOINTS]] += offset
    return goal


def run(out_dir: Path, *, quick: bool = False, progress: bool = True) -> dict:
    """The whole pipeline (module docstring); ``quick`` learns with half the episodes."""
    out_dir = Path(out_dir)
    stages = tqdm(total=5, desc="ubot_box_pickup", disable=not progress)
    robot = robots.load("ubot")
    world = World.ubot_box_task()
    metrics: dict = {}

    settings = replace(box.LEARNING, episodes=box.LEARNING.episodes // (2 if quick else 1))
    actions, metrics["learning"], result = learn(settings, progress)
    curve = result.curve  # type: ignore[attr-defined]
    save_figure(plot_learning_curve(curve.returns, curve.successes, title=LEARNING_TITLE),
                out_dir / "learning_curve.png")  # fmt: skip
    metrics["learning"]["live_success_rate"] = evaluate_live(
        robot, result, LIVE_EVALUATIONS // 2 if quick else LIVE_EVALUATIONS
    )
    stages.update()

    demo, shown, dmp = demonstrate(robot, world, actions)
    cb_outcome = box.task_outcome(demo.trajectory, world)
    metrics["cb"] = {"duration": demo.trajectory.duration, "outcome": asdict(cb_outcome),
                     "success": cb_outcome.success, "max_tilt_deg": cb_outcome.max_tilt_deg,
                     "completion_time": box.completion_time(demo.trajectory, world),
                     "steps": demo.step_spans(), "program_outcome": demo.outcome,
                     "goal_residuals": goal_residuals(demo)}  # fmt: skip
    stages.update()

    trimmed = shown.trajectory
    dt = 1e-3  # the simulator's step
    rollout = dmp.rollout(dt=dt)
    at_demo_times = np.column_stack([np.interp(trimmed.t, rollout.t, rollout.q[:, j])
                                     for j in range(rollout.n_dof)])  # fmt: skip
    metrics["dmp"] = {
        "n_basis": N_BASIS,
        "fit_method": dmp.fit_info.method,
        "reproduces": dmp.fit_info.reproduces,
        "tau": dmp.tau,
        "seconds_saved_by_retiming": shown.saved,
        "rmse_to_demo": float(np.sqrt(np.mean((at_demo_times - trimmed.q) ** 2))),
        "max_error_to_demo": float(np.abs(at_demo_times - trimmed.q).max()),
        "reproduction_error_of_span": dmp.fit_info.reproduction_error,
    }
    stages.update()

    goal = offset_goal(robot, dmp, GOAL_OFFSET)
    # every variant within the arms' limits: the phase slowed where a speed bound binds
    limits = MotionLimits.of(robot, "arms")
    within = {"dt": dt, "limits": limits, "time_scaling": "local"}
    requests: dict[str, dict] = {"dmp": {}, "goal+5deg": {"goal": goal}}
    for scale in TIME_SCALES:
        requests[f"time x{scale:g}"] = {"tau": dmp.tau * scale}
    variants = {name: dmp.rollout(**asked, **within) for name, asked in requests.items()}
    free = {name: dmp.rollout(**asked, dt=dt) for name, asked in requests.items()}
    runs = {name: execute_trajectory(Simulator(robot, world), reference, "arms",
                                     convergence=box.CONVERGENCE, name="dmp")
            for name, reference in variants.items()}  # fmt: skip
    stages.update()

    metrics["executions"] = {}
    for name, reference in variants.items():
        executed = runs[name]
        outcome = box.task_outcome(executed.trajectory, world)
        n = min(reference.n_steps, executed.trajectory.n_steps)
        commanded = executed.reference[:n, robot.q_indices("arms")]
        metrics["executions"][name] = {
            "outcome": asdict(outcome),
            "success": outcome.success,
            "completed": outcome.completed,
            "max_tilt_deg": outcome.max_tilt_deg,
            "completion_time": box.completion_time(executed.trajectory, world),
            "shape_correlation_to_dmp": profile_correlation(variants["dmp"], reference),
            "shape_correlation_to_demo": profile_correlation(trimmed, reference),
            "reference_error_max": float(np.abs(commanded - reference.q[:n]).max()),
            "time_scale": reference.time_scale,
            "path_deviation_rad": path_deviation(reference, free[name]),
            "limit_violations": len(reference.violations),
            "peak_speed_over_limit": float((np.abs(reference.v) / limits.velocity).max()),
            "free_peak_speed_over_limit": float((np.abs(free[name].v) / limits.velocity).max()),
            "peak_speed_rad_s": dict(
                zip(limits.names, np.abs(reference.v).max(axis=0).tolist(), strict=True)
            ),
            "speed_limit_rad_s": dict(zip(limits.names, limits.velocity.tolist(), strict=True)),
        }
    own = metrics["executions"]["dmp"]
    metrics["dmp"]["completion_time_ratio"] = (
        own["completion_time"] / metrics["cb"]["completion_time"]
    )
    metrics["dmp"]["jerk_demo"] = arms_of(robot, demo.trajectory).integrated_squared_jerk()
    metrics["dmp"]["jerk_dmp"] = arms_of(robot, runs["dmp"].trajectory).integrated_squared_jerk()

    for name, fig in make_figures(robot, trimmed, variants).items():
        save_figure(fig, out_dir / f"{name}.png")
    for trajectory, name, title, colour in (
        (demo.trajectory, "ubot_box_pickup_cb", "uBot box pick-up: CB demo", DEMO_COLOR),
        (runs["dmp"].trajectory, "ubot_box_pickup", "uBot box pick-up: DMP", DMP_COLOR),
    ):
        with Scene(robot, world=world) as scene:
            for hand in box.HANDS:
                scene.add_frame_path(trajectory, hand, color=colour)
            scene.animate(trajectory, forces=True)  # the squeeze, the box's weight
            scene.save_html(out_dir / f"{name}.html", title=title)
    stages.update()
    stages.close()
    write_metrics(out_dir, metrics, UNITS)
    return metrics


def make_figures(
    robot: RobotModel, demonstration: Trajectory, variants: dict[str, Trajectory]
) -> dict[str, Figure]:
    """Figures 2, 3a and 3b of the report from the (re-timed) demonstration and the DMP
    rollouts (``variants``: ``"dmp"``, ``"goal+5deg"``, ``"time x…"``)."""
    arms = robot.groups["arms"]
    columns = [(arms.index(j), j.replace("_", " ")) for j in FIGURE_JOINTS]
    fig2 = plot_joint_trajectories(
        [("demonstration (CB, pauses trimmed)", demonstration, DEMO_COLOR,
          {"linewidth": 4.5, "alpha": 0.45}),
         ("DMP", variants["dmp"], DMP_COLOR)],
        columns, title="Figure 2 — uBot box pick-up: demonstration vs DMP",
    )  # fmt: skip
    # the DMP follows its demonstration closely: the demonstration wide and pale under the
    # DMP's dashed line, so that both show where they coincide
    fig3a = plot_joint_trajectories(
        [("demonstration", demonstration, DEMO_COLOR, {"linewidth": 4.5, "alpha": 0.45}),
         ("DMP, same goal", variants["dmp"], "0.15", {"linestyle": "--", "linewidth": 1.3}),
         ("DMP, goal +5°", variants["goal+5deg"], DMP_COLOR)],
        [(arms.index(GOAL_JOINTS[1]), GOAL_JOINTS[1].replace("_", " "))],
        title="Figure 3a — generalisation in joint space (goal +5°)",
    )  # fmt: skip
    scaled = [(name, traj) for name, traj in variants.items() if name.startswith("time")]
    fig3b = plot_joint_trajectories(
        [("demonstration", demonstration, DEMO_COLOR, {"linewidth": 4.5, "alpha": 0.45})]
        + [(f"DMP, τ {name[5:]}", traj, color) for (name, traj), color
           in zip(scaled, (DMP_COLOR, "#2ca02c"), strict=False)],
        columns[:1], title="Figure 3b — generalisation in time (τ scaled)",
    )  # fmt: skip
    return {"figure2_box_dmp": fig2, "figure3a_goal_offset": fig3a,
            "figure3b_time_scaling": fig3b}  # fmt: skip


# ---------------------------------------------------------------------- the sweep
@functools.cache
def skill() -> tuple[RobotModel, DMP]:
    """The uBot and the DMP learned from the learned program's demonstration — computed
    once per process (no cell parameter changes them; about 20 s). Every cell reports the
    fit's own check (``dmp_reproduces``): its warning would reach only a process's first."""
    robot = robots.load("ubot")
    actions, _, _ = learn(box.LEARNING, progress=False)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", FitWarning)
        return robot, demonstrate(robot, World.ubot_box_task(), actions)[2]


def cell(
    *,
    seed: int,
    goal_offset: float,
    time_scale: float,
    box_x: float,
    box_mass: float,
    box_jitter: float,
    dt: float,
) -> dict:
    """One sweep cell: the learned DMP with both upper-arm yaws' goal turned by
    ``goal_offset`` (rad) and ``τ`` scaled by ``time_scale`` (kept within the joint-speed
    limits, as :func:`run` keeps its variants), executed on a simulator of step ``dt`` (s)
    with the box of ``box_mass`` (kg) at ``box_x`` (m) moved forwards or back by up to
    ``box_jitter`` (m, drawn from ``seed``) — does the task still succeed?"""
    robot, dmp = skill()
    placed = box_x + np.random.default_rng(seed).uniform(-box_jitter, box_jitter)
    world = World.ubot_box_task(box_x=placed, box_mass=box_mass)
    limits = MotionLimits.of(robot, "arms")
    reference = dmp.rollout(goal=offset_goal(robot, dmp, goal_offset), tau=dmp.tau * time_scale,
                            dt=dt, limits=limits, time_scaling="local")  # fmt: skip
    executed = execute_trajectory(Simulator(robot, world, dt=dt), reference, "arms",
                                  convergence=box.CONVERGENCE, name="dmp")  # fmt: skip
    outcome = box.task_outcome(executed.trajectory, world)
    return {
        "dmp_reproduces": bool(dmp.fit_info and dmp.fit_info.reproduces),
        "success": outcome.success,
        "completed": outcome.completed,
        "kept_level": outcome.kept_level,
        "lifted_while_held": outcome.lifted_while_held,
        "placed_while_held": outcome.placed_while_held,
        "released": outcome.released,
        "max_tilt_deg": outcome.max_tilt_deg,
        "max_lift_m": outcome.max_lift,
        "final_offset_m": outcome.final_offset,
        "completion_time_s": box.completion_time(executed.trajectory, world),
        "tracking_outcome": executed.outcome,
        "box_x_placed_m": placed,
        "applied_time_scale": reference.time_scale,
        "limit_violations": len(reference.violations),
        "peak_speed_over_limit": float((np.abs(reference.v) / limits.velocity).max()),
    }


SWEEP = SweepProblem(
    cell,
    {
        "goal_offset": Parameter(0.0, -0.5, 0.5, unit="rad", doc="goal of both upper-arm yaws"),
        "time_scale": Parameter(1.0, 0.25, 4.0, doc="τ over the learned DMP's"),
        "box_x": Parameter(0.30, 0.2, 0.4, unit="m", doc="the box's forward position"),
        "box_mass": Parameter(1.5, 0.1, 5.0, unit="kg", doc="the box's mass"),
        "box_jitter": Parameter(0.0, 0.0, 0.05, unit="m", doc="box_x moved by up to ± this"),
        "dt": Parameter(1e-3, 2.5e-4, 5e-3, unit="s", doc="simulator step"),
    },
    name="ubot_box_pickup",
)


def main(argv: list[str] | None = None) -> None:
    metrics = command_line("ubot_box_pickup", run, __doc__, argv)
    print({k: metrics[k].get("success") for k in metrics if isinstance(metrics[k], dict)})


if __name__ == "__main__":
    main()

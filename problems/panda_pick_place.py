"""Franka Panda pick-and-place: a learned Control Basis program demonstrates; a DMP reproduces
it, goes to a new goal and backs off from an obstacle.

Q-learning picks the program, the Panda's gripper squeezes the box.

The task is :mod:`cbopt.tasks.panda`: a 5 cm, 0.2 kg box on a table, the hand frame
``panda_hand_tcp`` between the finger pads, pointing down. The Panda is example-robot-data's
(``robots.load("panda")``, groups ``arm`` and ``gripper``); its fingers collide as the
model's Box primitives (4 per finger), the other links as the convex hulls of their meshes.

1. **Learn the program.** Actions ``reach`` (hand ◁ joint limits, 8 cm above the box),
   ``descend``, ``squeeze`` (the fingers' :class:`~cbopt.cb.Squeeze`, 10 N), ``lift``
   (+10 cm), ``place``, ``release`` and the distractor ``home``, every target bound to the
   box pose sensor when its step starts, each step ending when the controllers that define
   it converge. Q-learning over 8 predicates read from the simulator (hand above the box,
   at its grasp point, squeezing, box raised, box in place, fingers open; memory: lifted,
   then put down while held); −(1 + duration) per action, +20 on success (put down within
   2 cm, let go, the hand back above the box), −20 for a box knocked away. It runs on the
   transition model ``problems/data/panda_transitions.json``, recorded once in the
   simulator by :func:`cbopt.cb.learning.explore` (re-record it, about 20 s, with
   ``python -c "from problems.panda_pick_place import record; record()"``); the greedy
   policy is evaluated on it and run live from starts with the box moved by up to ±1 cm.
   (The learned program ends with a second ``reach``: back up above the box, the retreat.)
2. **Demonstrate.** The learned program in the simulator: lift, placement error, release.
3. **Learn the DMP** of all 9 joints from the re-timed motor command
   (:func:`cbopt.execution.retime`; the rollout fit, which follows the fingers' step closure
   to 6 mm where the forcing-term fit through the recording's velocities missed it by
   2.5 cm) and execute it with the plain reference follower
   (:func:`cbopt.execution.follow` of a :class:`~cbopt.execution.DMPReference`, fingers at
   kp 10⁴/s², arm 900/s²): the finger reference must go past the joint limit to squeeze.
4. **Generalise**: the box 3 cm further along y, the DMP goal moved there by the hand's
   inverse kinematics (:func:`cbopt.sim.scripted.solve_positions`).
5. **Monitor**: a ball in the reach's way. The :class:`~cbopt.dmp.ErrorMonitor` (k = 200
   ticks, ε = 0.1 on the norm over all 9 joints — rad, the fingers m — against the
   :class:`~cbopt.dmp.NominalOffset` of an unobstructed run) detects it and the
   :class:`~cbopt.dmp.PhaseReversal` backs off:
   (b) the ball stays → ``"blocked"`` after 2 retries; (c) removed after the first back-up
   → the task completes.

``quick`` learns with half the episodes and runs one live episode instead of four. Writes to
``out_dir``: ``figure_dmp.png`` (joints 1 and 4 and a finger, whose motor command goes past
its joint limit while it squeezes: demonstration, DMP, new goal),
``figure_monitored.png`` (a–c), ``learning_curve.png``, ``panda_pick_place_cb.html``
(meshcat: the CB demonstration), ``panda_pick_place.html`` (the DMP run) and
``metrics.json``. Run ``python -m problems.panda_pick_place`` or ``cbopt run panda_pick_place``.
"""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import numpy as np
import pinocchio as pin
from tqdm.auto import tqdm

import robots
from cbopt.cb import learning
from cbopt.dmp import DMP, ErrorMonitor, PhaseReversal, Supervisor
from cbopt.dmp.supervisor import MODES
from cbopt.execution import (
    DMPReference,
    follow,
    nominal_offset,
    retime,
    run_program,
    run_supervised,
)
from cbopt.execution.environment import SimulatorEnvironment
from cbopt.files import write_text
from cbopt.sim import Simulator
from cbopt.sim.scripted import solve_positions
from cbopt.tasks import panda
from cbopt.viz import plots
from cbopt.viz.scene import Scene
from cbopt.world import Obstacle, World
from problems import command_line, write_metrics

#: How long the default run takes (s): ``cbopt run panda_pick_place``, measured on a 2-core machine.
RUN_TIME_S = 42.0

#: The transition model (learning.explore in the simulator; ``record()`` rebuilds it).
TABLE = Path(__file__).resolve().parent / "data" / "panda_transitions.json"
EVALUATIONS, LIVE_EVALUATIONS, JITTER = 20, 4, 0.01  # greedy runs: table, live (±1 cm)
N_BASIS, DT, SHIFT = 100, 1e-3, np.array([0.0, 0.03, 0.0])  # DMP; the new goal (m)
MONITOR = {"k_ticks": 200, "epsilon_rad": 0.1, "tolerance_rad": 1e-4}
#: The units of the metrics whose names do not say them (:func:`problems.metric_units`).
UNITS = {name: "1" for name in (
    "greedy_success", "episodes", "transitions", "states", "success_rate", "live_episodes",
    "live_success_rate", "n_basis", "reproduction_error_of_span", "detections", "reversals",
    "max_retries", "calibration_detections_without_nominal_offset")}  # fmt: skip
REVERSAL = PhaseReversal(max_retries=2, hold=0.4)
BALL = Obstacle.sphere("ball", 0.025, (0.40, 0.0, 0.40))  # on the hand's way to the box
FIGURE_JOINTS = ("panda_joint1", "panda_joint4", "panda_finger_joint1")


def environment(robot, world_of=lambda rng: panda.pick_place_world()) -> SimulatorEnvironment:
    """The task live in the simulator, one action at a time."""
    return SimulatorEnvironment(robot, panda.PickPlace(robot), world_of, driver=panda.DRIVER)


def record(progress: bool = True) -> learning.TransitionTable:
    """Record the transition model anew into ``TABLE`` (about 20 s) and return it."""
    table = learning.explore(environment(robots.load("panda")), panda.PREDICATES, max_depth=7,
                             progress=progress)  # fmt: skip
    write_text(TABLE, table.to_json(), what="the transition table")
    return table


def load_table() -> learning.TransitionTable:
    return learning.TransitionTable.from_json(TABLE.read_text(), predicates=panda.PREDICATES,
                                              actions=panda.ACTIONS)  # fmt: skip


def jittered(rng: np.random.Generator) -> World:
    """The task's world with the box moved by up to ±JITTER in x and y."""
    return panda.pick_place_world(np.array([0.50, 0.0]) + rng.uniform(-JITTER, JITTER, 2))


def monitored(robot, dmp: DMP, world: World, recovery, nominal=None):
    """A DMP run on all joints watched by the error monitor (and recovered by ``recovery``)."""
    monitor = ErrorMonitor(MONITOR["k_ticks"], MONITOR["epsilon_rad"],
                           tolerance=MONITOR["tolerance_rad"])  # fmt: skip
    supervisor = Supervisor(dmp, monitor, recovery, dt=DT, nominal=nominal)
    return run_supervised(supervisor, Simulator(robot, world, DT), joints="all",
                          kp=panda.DRIVER.gains(robot))  # fmt: skip


def spans(run) -> list[tuple[float, float, str]]:
    """``(start, end, mode)`` of the stretches a monitored run spent recovering."""
    t, mode = run.trajectory.t, run.mode
    edges = np.flatnonzero(np.diff(mode)) + 1
    bounds = zip(np.r_[0, edges], np.r_[edges, mode.size], strict=True)
    return [(float(t[a]), float(t[b - 1]), MODES[mode[a]]) for a, b in bounds
            if MODES[mode[a]] in ("reversing", "holding", "blocked")]  # fmt: skip


def first_contact(trajectory) -> float | None:
    """When a robot link first touched anything (force above FREE_FORCE), s."""
    forces = np.stack([np.linalg.norm(f, axis=1) for f in trajectory.contact_forces.values()])
    touching = np.flatnonzero((forces > panda.FREE_FORCE).any(axis=0))
    return float(trajectory.t[touching[0]]) if touching.size else None


def run(out_dir: Path, *, quick: bool = False, progress: bool = True) -> dict:
    """The whole pipeline (module docstring); ``quick``: half the episodes, one live run."""
    out_dir, stages = Path(out_dir), tqdm(total=5, desc="panda_pick_place", disable=not progress)
    robot, world, table = robots.load("panda"), panda.pick_place_world(), load_table()
    settings = replace(panda.LEARNING, episodes=panda.LEARNING.episodes // (2 if quick else 1))
    replay = learning.TableEnvironment(table)
    actions, greedy, result = learning.learn_program(replay, settings, progress=progress)
    lives = 1 if quick else LIVE_EVALUATIONS
    metrics: dict = {"learning": {
        "program": list(actions), "greedy_success": greedy, "episodes": settings.episodes,
        "transitions": len(table), "states": len(table.states()),
        "success_rate": learning.evaluate(replay, result, episodes=EVALUATIONS),
        "live_episodes": lives, "live_success_rate": learning.evaluate(
            environment(robot, jittered), result, episodes=lives, seed=2)}}  # fmt: skip
    curve = result.curve
    plots.save_figure(plots.plot_learning_curve(curve.returns, curve.successes,
                                                title="Q-learning of the Panda's pick-and-place"),
                      out_dir / "learning_curve.png")  # fmt: skip
    stages.update()

    demo = run_program(panda.PickPlace(robot, world).program(actions), Simulator(robot, world))
    cb_run = demo.trajectory
    held = panda.pressing(cb_run.contact_forces).all(axis=0)
    grip = panda.squeeze_forces(robot, cb_run)[held]
    metrics["cb"] = {"outcome": panda.task_outcome(cb_run, world).metrics(),
                     "program_completed": demo.completed, "duration_s": cb_run.duration,
                     "squeeze_while_held_n": float(np.mean(grip)) if grip.size else 0.0,
                     "steps_s": {k: b - a for k, (a, b) in demo.step_spans().items()}}  # fmt: skip
    stages.update()

    shown = retime(demo, robot, "all")
    model = DMP(robot.nq, n_basis=N_BASIS).fit(shown.trajectory)
    rollout = model.rollout(dt=DT)
    error = np.column_stack([np.interp(shown.trajectory.t, rollout.t, x) for x in rollout.q.T])
    error -= shown.trajectory.q
    tcp = robot.frame_placement(model.goal, panda.TCP)
    goal = solve_positions(robot, {panda.TCP: tcp.translation + SHIFT}, model.goal, joints="arm")
    turn = pin.log3(tcp.rotation.T @ robot.frame_placement(goal, panda.TCP).rotation)
    moved = panda.pick_place_world(np.array([0.50, 0.0]) + SHIFT[:2])
    runs = {name: follow(Simulator(robot, w, DT), DMPReference(model.start(goal=g), DT),
                         kp=panda.DRIVER.gains(robot), settle=0.5, max_duration=model.tau + 1.0)
            for name, w, g in (("dmp", world, None), ("new_goal", moved, goal))}  # fmt: skip
    metrics["dmp"] = {
        "n_basis": N_BASIS,
        "fit_method": model.fit_info.method,
        "tau_s": model.tau,
        "retiming_saved_s": shown.saved,
        "rmse_to_demo_rad": float(np.sqrt(np.mean(error**2))),
        "max_error_to_demo_rad": float(np.abs(error).max()),
        "reproduces": model.fit_info.reproduces,
        "reproduction_error_of_span": model.fit_info.reproduction_error,
        "duration_s": runs["dmp"].trajectory.duration,
        "outcome": panda.task_outcome(runs["dmp"].trajectory, world).metrics(),
    }
    metrics["new_goal"] = {
        "hand_shift_m": SHIFT.tolist(), "hand_turn_rad": float(np.linalg.norm(turn)),
        "goal_offset_rad": float(np.linalg.norm(goal - model.goal)),
        "box_final_m": runs["new_goal"].trajectory.box_pose[-1, :3].tolist(),
        "outcome": panda.task_outcome(runs["new_goal"].trajectory, moved).metrics()}  # fmt: skip
    stages.update()

    free = monitored(robot, model, world, None)
    nominal = nominal_offset(free, DT)
    worlds = {"blocked": world.with_obstacles([BALL])}
    blocked = monitored(robot, model, worlds["blocked"], REVERSAL, nominal)
    removed_at = blocked.events_of("reversal_end")[0].t + REVERSAL.hold / 2
    worlds["removed"] = world.with_obstacles([replace(BALL, remove_at=removed_at)])
    watched = {
        "blocked": blocked,
        "removed": monitored(robot, model, worlds["removed"], REVERSAL, nominal),
    }
    metrics["monitored"] = {**MONITOR, "max_retries": REVERSAL.max_retries,
                            "hold_s": REVERSAL.hold, "ball_radius_m": BALL.dims[0],
                            "ball_position_m": BALL.pose.translation.tolist(),
                            "calibration_detections_without_nominal_offset": free.detections,
                            "removed_at_s": removed_at}  # fmt: skip
    for name, sup in watched.items():
        metrics["monitored"][name] = {
            "outcome": sup.outcome, "detections": sup.detections, "reversals": sup.reversals,
            "first_detection_s": sup.events_of("detected")[0].t if sup.detections else None,
            "first_contact_s": first_contact(sup.trajectory),
            "task": panda.task_outcome(sup.trajectory, worlds[name]).metrics()}  # fmt: skip
    stages.update()

    columns = [(int(robot.q_indices(j)[0]), j.replace("_", " "), "m" if "finger" in j else "rad")
               for j in FIGURE_JOINTS]  # fmt: skip
    curves = [("demonstration (CB, re-timed)", shown.trajectory, plots.DEMO_COLOR,
               {"linewidth": 4.5, "alpha": 0.45}),  # wide and pale: the DMP on it shows
              ("DMP", rollout, plots.DMP_COLOR),
              ("DMP, goal 3 cm along y", model.rollout(goal=goal, dt=DT), "#2ca02c",
               {"linestyle": "--"})]  # fmt: skip
    title = "Panda pick-and-place: demonstration vs DMP"
    plots.save_figure(plots.plot_joint_trajectories(curves, columns, title=title),
                      out_dir / "figure_dmp.png")  # fmt: skip
    joint = int(robot.q_indices("panda_joint2")[0])
    panels = [(caption, sup.trajectory.t, sup.measured[:, joint], spans(sup),
               sup.events_of("obstacle_removed", "detected")) for caption, sup in
              (("(a) no obstacle", free), ("(b) the ball stays: blocked", blocked),
               ("(c) the ball removed after the first back-up", watched["removed"]))]  # fmt: skip
    title = "Panda: a ball in the reach's way"
    plots.save_figure(plots.plot_recovery(panels, "panda joint2", title=title),
                      out_dir / "figure_monitored.png")  # fmt: skip
    for trajectory, name in ((cb_run, "panda_pick_place_cb"),
                             (runs["dmp"].trajectory, "panda_pick_place")):  # fmt: skip
        with Scene(robot, world=world) as scene:
            scene.add_frame_path(trajectory, panda.TCP, color=plots.DMP_COLOR)
            scene.animate(trajectory, forces=True)
            scene.save_html(out_dir / f"{name}.html", title=name.replace("_", " "))
    stages.update()
    stages.close()
    write_metrics(out_dir, metrics, UNITS)
    return metrics


def main(argv: list[str] | None = None) -> None:
    metrics = command_line("panda_pick_place", run, __doc__, argv)
    print({k: metrics[k]["outcome"]["success"] for k in ("cb", "dmp", "new_goal")})


if __name__ == "__main__":
    main()

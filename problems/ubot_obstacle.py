"""uBot box pick-up by DMP with an obstacle in the left arm's way: the error monitor sees the
blocked movement and the DMP recovers (report §4.1, Figures 4–6).

1. **Demonstrate and learn** as ``ubot_box_pickup`` does: Q-learning on the recorded
   transition model picks the Control Basis program, which demonstrates; one 8-DOF DMP
   (both arms) learns the re-timed motor command.
2. **Calibrate the monitor.** The DMP runs once unobstructed; at every tick the measured
   arm angles minus the DMP state are kept as the :class:`~cbopt.dmp.NominalOffset` (the
   tracker lags its reference, and squeezing the box keeps the hands short of it: both are
   expected). The monitor's desired state is the DMP state plus that offset.
3. **Execute, monitored** (:func:`~cbopt.execution.run_supervised`: the DMP stepped online, a
   computed-torque tracker, the simulator; the report's test with ``k`` = 200 ticks,
   ``ε`` = 0.1 rad on the norm, a step tolerance of 10⁻⁴ rad ≈ a 16-bit encoder's quantum):

   (a) no obstacle: smooth, no detection (Figure 6a);
   (b) the ``left_post`` between the left hand and the box, removed after the second
       back-up: the pattern repeats twice, then the task completes (Figure 6b);
   (c) the post never removed: three reversals, then the run ends ``"blocked"`` and backs
       off once more (the retreat, named and counted apart from the retries) instead of
       repeating for ever;
   (d) a small ball hanging in the left hand's reach, a :class:`~cbopt.dmp.Deflection`
       policy: the hand is moved perpendicular to the contact force, around the ball, and
       rejoins the DMP (the ball is taken away once the box is up: it hangs where the
       release ends);
   (e) the post of (c) with a contact-force bound on the arm links
       (:class:`~cbopt.dmp.ForceBound`: 10 N beyond what the unobstructed run felt at the
       same phase, for 3 ticks) beside the report's test: the arm backs off as soon as it
       presses on the post, where the report's test — the default, used in (a)–(d) — waits
       until the position error has risen for ``k`` ticks; the same bound on the
       unobstructed run raises no alarm. Every scenario reports the peak contact force
       before its first detection.

   Also unobstructed runs the calibration did not see — a heavier and a lighter box, a
   box 1 cm further — must raise no alarm (false-alarm checks).

Writes to ``out_dir``: ``figure4_no_obstacle.png`` and ``figure5_obstacle.png`` (the
report's film strips: scenario a, and scenario b blocked, backed off, then free),
``figure6_left_shoulder.png`` (a, b), ``figure_recovery.png`` (c, d, e; captions from the
metrics' counts), ``ubot_obstacle.html`` (meshcat, scenario b: the post shown, then
removed), ``ubot_obstacle_deflection.html`` (scenario d) and ``metrics.json``. Run
``python -m problems.ubot_obstacle`` or ``cbopt run ubot_obstacle``.

Swept (``cbopt sweep``, :data:`SWEEP`): what the detection settings cost — the post's
position and removal time × the monitor's ``k`` and ``ε``, one monitored execution each
(:func:`cell`): the detection delay against false alarms.
"""

from __future__ import annotations

import functools
import math
import warnings
from dataclasses import asdict, replace
from pathlib import Path

import numpy as np
from matplotlib.figure import Figure
from tqdm.auto import tqdm

import robots
from cbopt.cb.learning import TableEnvironment, TransitionTable, learn_program
from cbopt.dmp import (
    DMP,
    Deflection,
    ErrorMonitor,
    ForceBound,
    NominalOffset,
    PhaseReversal,
    Supervisor,
)
from cbopt.dmp.supervisor import MODES
from cbopt.errors import FitWarning
from cbopt.execution import (
    SupervisedRun,
    nominal_forces,
    nominal_offset,
    retime,
    run_program,
    run_supervised,
)
from cbopt.model import RobotModel
from cbopt.sim import SensorNoise, Simulator
from cbopt.sweep import Parameter, SweepProblem
from cbopt.tasks import box
from cbopt.viz.plots import plot_recovery, plot_snapshots, save_figure
from cbopt.viz.scene import Scene
from cbopt.world import Obstacle, World, signed_distance
from problems import command_line, write_metrics

#: How long the default run takes (s): ``cbopt run ubot_obstacle``, measured on a 2-core machine.
RUN_TIME_S = 78.0

#: The box task's transition model (Q-learning on it with the task's settings; quick runs
#: take half the episodes), and the DMP's Gaussians per joint.
TABLE = Path(__file__).resolve().parent / "data" / "ubot_box_transitions.json"
N_BASIS = 100
HAND_RADIUS = 0.04  # m, the uBot's ball hands

#: The report's test: k ticks (1 kHz), ε on the norm of the arm-joint error (rad), and the
#: per-step tolerance of "non-decreasing" (rad).
MONITOR = {"k": 200, "epsilon": 0.1, "tolerance": 1e-4}
REVERSAL = PhaseReversal(max_retries=3, hold=0.4)
#: Deflection geometry (m) and the links whose contact forces it reads.
DEFLECTION = {"detour": 0.05, "retreat": 0.02, "radius": 0.03, "fade": 0.03}
LINKS = ("left_hand", "left_forearm", "right_hand", "right_forearm")
#: Scenario (d): a ball of radius 5 mm in the left hand's reach — 3 cm ahead of and 1.2 cm
#: below its path from home to the pre-grasp point — taken away at 3 s.
BALL = Obstacle.sphere("ball", 0.005, (0.32, 0.18, 0.295), remove_at=3.0)
#: Within this clearance (m) the hand touches the ball (the contact solver holds a resting
#: contact a few µm apart).
TOUCH = 1e-4
#: Scenario (e): the contact-force bound (N) on the arm links beyond what the unobstructed
#: run felt at the same phase, sustained for a few ticks (a rigid impact spikes for one).
#: 5 N tripped once without an obstacle, at 8.43 s: with the box gripped above its centre the
#: left hand pressed 5.2 N more at the place than in the calibration run (measured).
FORCE_BOUND, FORCE_WINDOW = 10.0, 3
#: Scenario (b): the post goes halfway through the hold after the second back-up.
REMOVE_AFTER = 2
JOINT = "left_shoulder_roll"
#: False-alarm checks: unobstructed runs that differ from the calibration's. Gripped above
#: its centre with the hands held level, the box is near what the arms can hold: at 1.55 kg
#: the shoulder rolls saturate during the carry (946 saturated steps; none at 1.52 kg,
#: measured), the arm then truly fails to follow and the test rightly fires. Each check
#: reports its saturated steps, so a detection is told from a false alarm.
CHECKS = {"box 1.55 kg": {"box_mass": 1.55}, "box 1.0 kg": {"box_mass": 1.0},
          "box 1 cm further": {"box_x": 0.31}}  # fmt: skip
QUICK_CHECKS = ("box 1.55 kg", "box 1.0 kg")
#: The units of the metrics whose names do not say them (:func:`problems.metric_units`).
UNITS = {
    "cb_duration": "s", "tau": "s", "seconds_saved_by_retiming": "s", "greedy_success": "1",
    "k": "ticks", "epsilon": "rad", "tolerance": "rad", "max_retries": "1", "hold": "s",
    "detour": "m", "retreat": "m", "radius": "m", "fade": "m", "detections": "1",
    "detections_without_nominal_offset": "1", "saturated_steps": "1", "reversals": "1",
    "retreats": "1", "deflections": "1", "reversing_bands": "1", "retreating_bands": "1",
    "max_lift": "m", "final_offset": "m", "duration": "s", "events": "s", "t": "s",
    "state_error": "rad", "left_hand_force": "N", "unobstructed_detections_with_the_bound": "1",
    "obstacle_removed_at": "s", "first_contact": "s", "first_detection": "s",
    "delay_steps": "ticks", "contacts": "s", "min_clearance_after_first_contact": "m",
    "max_clearance_after_first_contact": "m",
}  # fmt: skip


# ---------------------------------------------------------------------- stages
def demonstrate(robot: RobotModel, quick: bool, progress: bool) -> tuple[DMP, dict]:
    """The CB program learned and run in the simulator, and the DMP fitted to it."""
    table = TransitionTable.from_json(TABLE.read_text(), predicates=box.PREDICATES,
                                      actions=box.ACTIONS)  # fmt: skip
    settings = replace(box.LEARNING, episodes=box.LEARNING.episodes // (2 if quick else 1))
    actions, success, _ = learn_program(TableEnvironment(table), settings, progress=progress)
    world = World.ubot_box_task()
    demo = run_program(box.BoxTask(robot, world).program(actions), Simulator(robot, world))
    shown = retime(demo, robot, "arms", box.RETIME)
    dmp = DMP(shown.trajectory.n_dof, n_basis=N_BASIS).fit(shown.trajectory)
    info = {"program": list(actions), "greedy_success": success,
            "cb_duration": demo.trajectory.duration, "tau": dmp.tau,
            "seconds_saved_by_retiming": shown.saved}  # fmt: skip
    return dmp, info


def monitor() -> ErrorMonitor:
    return ErrorMonitor(MONITOR["k"], MONITOR["epsilon"], tolerance=MONITOR["tolerance"])


def execute(
    robot: RobotModel,
    dmp: DMP,
    world: World,
    recovery: PhaseReversal | Deflection | None,
    nominal: NominalOffset | None,
    force_bound: ForceBound | None = None,
    *,
    sim: Simulator | None = None,
    watch: ErrorMonitor | None = None,
    max_duration: float | None = None,
) -> SupervisedRun:
    """One monitored DMP execution on a fresh simulator of ``world`` (or on ``sim``, a
    simulator of it), by the report's test (or ``watch``)."""
    sim = Simulator(robot, world) if sim is None else sim
    supervisor = Supervisor(dmp, monitor() if watch is None else watch, recovery, dt=sim.dt,
                            nominal=nominal, force_bound=force_bound)  # fmt: skip
    return run_supervised(supervisor, sim, joints="arms", max_duration=max_duration)


def calibrate(robot: RobotModel, dmp: DMP, dt: float = 1e-3) -> tuple[NominalOffset, SupervisedRun]:
    """The nominal offset of an unobstructed execution on a simulator of step ``dt`` (s;
    detections only logged)."""
    world = World.ubot_box_task()
    run = execute(robot, dmp, world, None, None, sim=Simulator(robot, world, dt=dt))
    return nominal_offset(run, dt), run


def deflection(robot: RobotModel) -> Deflection:
    return Deflection(robot, "arms", links=LINKS, **DEFLECTION)


# ---------------------------------------------------------------------- measures
def hand_clearance(robot: RobotModel, run: SupervisedRun, obstacle: Obstacle) -> np.ndarray:
    """Signed distance (m) of the left ball hand to ``obstacle`` at every sample (coal)."""
    positions = [robot.frame_position(q, "left_hand") for q in run.trajectory.q]
    return np.array(
        [signed_distance(Obstacle.sphere("hand", HAND_RADIUS, p), obstacle) for p in positions]
    )


def spans(run: SupervisedRun) -> list[tuple[float, float, str]]:
    """``(start, end, mode)`` of every stretch the supervisor spent recovering."""
    t, mode = run.trajectory.t, run.mode
    edges = np.flatnonzero(np.diff(mode)) + 1
    starts, ends = np.concatenate([[0], edges]), np.concatenate([edges, [mode.size]])
    recovering = ("reversing", "holding", "deflecting", "retreating", "blocked")
    return [
        (float(t[a]), float(t[b - 1]), MODES[mode[a]])
        for a, b in zip(starts, ends, strict=True)
        if MODES[mode[a]] in recovering
    ]


def summary(robot: RobotModel, run: SupervisedRun, world: World) -> dict:
    """What a run did: outcome, counts, the task's outcome, every supervisor event, and per
    reversal the state error and the left-hand force at the end of its hold."""
    traj = run.trajectory
    task = box.task_outcome(traj, world)
    force = np.linalg.norm(traj.contact_forces["left_hand"], axis=1)
    dt = traj.t[1] - traj.t[0]
    bands = [mode for _, _, mode in spans(run)]
    detected = run.events_of("detected")
    first = round(detected[0].t / dt) if detected else traj.n_steps
    links = np.stack([np.linalg.norm(traj.contact_forces[link], axis=1) for link in LINKS])
    out = {
        "outcome": run.outcome,
        "reversals": run.reversals,
        "retreats": run.retreats,
        "deflections": run.deflections,
        "detections": run.detections,
        "reversing_bands": bands.count("reversing"),
        "retreating_bands": bands.count("retreating"),
        "peak_force_before_detection_n": float(links[:, : first + 1].max()),
        # the largest force held for the force bound's window (an impact spikes for a tick)
        "peak_pressing_before_detection_n": _sustained(links[:, : first + 1], FORCE_WINDOW),
        "peak_force_n": float(links.max()),
        "detected_by": [e.data["cause"] for e in detected],
        "task": asdict(task),
        "task_success": task.success,
        "duration": traj.duration,
        "events": [[round(e.t, 4), e.kind] for e in run.events],
    }
    reversals = []
    for end in run.events_of("reversal_end"):
        i = min(round((end.t + REVERSAL.hold) / dt) - 1, traj.n_steps - 1)
        reversals.append({
            "t": end.t,
            "state_error": float(np.abs(run.measured[i] - end.data["x"]).max()),
            "left_hand_force": float(force[i]),
        })  # fmt: skip
    out["reversal_checks"] = reversals
    return out


def _sustained(forces: np.ndarray, window: int) -> float:
    """The largest force (N) any link held for ``window`` consecutive ticks."""
    if forces.shape[1] < window:
        return 0.0
    held = np.lib.stride_tricks.sliding_window_view(forces, window, axis=1).min(axis=2)
    return float(held.max())


def first_contact_and_detection(run: SupervisedRun, obstacle: Obstacle, robot) -> dict:
    """When the left hand first touched ``obstacle`` and when the monitor first fired."""
    clearance = hand_clearance(robot, run, obstacle)
    t = run.trajectory.t
    touching = np.flatnonzero(clearance <= 0.0)
    detected = run.events_of("detected")
    out = {"first_contact": float(t[touching[0]]) if touching.size else None,
           "first_detection": detected[0].t if detected else None}  # fmt: skip
    if touching.size and detected:
        out["delay_steps"] = round((detected[0].t - out["first_contact"]) / (t[1] - t[0]))
    return out


def ball_contacts(robot: RobotModel, run: SupervisedRun) -> dict:
    """Scenario (d): the stretches of contact between the left hand and :data:`BALL` while
    it is there (clearance within :data:`TOUCH`), and the least clearance after the first
    stretch ended."""
    clearance = hand_clearance(robot, run, BALL)
    t = run.trajectory.t
    present = t < BALL.remove_at
    touching = (clearance <= TOUCH) & present
    edges = np.diff(touching.astype(np.int8))
    starts = np.flatnonzero(edges == 1) + 1
    ends = np.flatnonzero(edges == -1) + 1
    if touching[0]:
        starts = np.concatenate([[0], starts])
    if not starts.size:
        return {"contacts": []}
    first_end = ends[0] if ends.size else t.size
    after = clearance[first_end:][present[first_end:]]
    return {
        "contacts": [[float(t[a]), float(t[min(b, t.size - 1)])] for a, b in
                     zip(starts, np.concatenate([ends, [t.size]])[: starts.size], strict=True)],
        "min_clearance_after_first_contact": float(after.min()) if after.size else None,
        "max_clearance_after_first_contact": float(after.max()) if after.size else None,
    }  # fmt: skip


# ---------------------------------------------------------------------- the problem
def run(out_dir: Path, *, quick: bool = False, progress: bool = True) -> dict:
    """The whole problem (module docstring); ``quick`` learns with half the episodes and
    runs one false-alarm check."""
    out_dir = Path(out_dir)
    stages = tqdm(total=5, desc="ubot_obstacle", disable=not progress)
    robot = robots.load("ubot")
    dmp, metrics = demonstrate(robot, quick, progress)
    metrics = {
        "demonstration": metrics,
        "monitor": dict(MONITOR),
        "reversal": {"max_retries": REVERSAL.max_retries, "hold": REVERSAL.hold},
        "deflection": DEFLECTION,
    }
    stages.update()

    nominal, calibration = calibrate(robot, dmp)
    # what the same test reports against the bare DMP state (the squeeze looks blocked)
    metrics["calibration"] = {"detections_without_nominal_offset": calibration.detections}
    checks = {}
    for name in QUICK_CHECKS if quick else CHECKS:
        world = World.ubot_box_task(**CHECKS[name])
        check = execute(robot, dmp, world, REVERSAL, nominal)
        success = box.task_outcome(check.trajectory, world).success
        saturated = int(check.trajectory.saturated.any(axis=1).sum())
        checks[name] = {"detections": check.detections, "outcome": check.outcome,
                        "task_success": success, "saturated_steps": saturated}  # fmt: skip
    metrics["false_alarm_checks"] = checks
    stages.update()

    post = World.ubot_box_task(obstacle=True)
    worlds = {"a": World.ubot_box_task(), "c": post}
    runs = {key: execute(robot, dmp, worlds[key], REVERSAL, nominal) for key in ("a", "c")}
    # (b): the same post, removed halfway through the hold after the second back-up
    ends = runs["c"].events_of("reversal_end")
    remove_at = ends[REMOVE_AFTER - 1].t + REVERSAL.hold / 2
    worlds["b"] = World.ubot_box_task(obstacle=True, obstacle_remove_at=remove_at)
    runs["b"] = execute(robot, dmp, worlds["b"], REVERSAL, nominal)
    worlds["d"] = World.ubot_box_task().with_obstacles([BALL])
    runs["d"] = execute(robot, dmp, worlds["d"], deflection(robot), nominal)
    # (e): the post of (c) with the contact-force bound on the arm links as well (beyond what
    # the unobstructed run felt at the same phase: the hands squeeze the box by design)
    felt = nominal_forces(calibration, LINKS, calibration.trajectory.t[1])
    bound = ForceBound(FORCE_BOUND, LINKS, window=FORCE_WINDOW, nominal=felt)
    worlds["e"] = post
    runs["e"] = execute(robot, dmp, post, REVERSAL, nominal, bound)
    free_with_bound = execute(robot, dmp, worlds["a"], REVERSAL, nominal, bound)
    stages.update()

    scenarios = {key: summary(robot, runs[key], worlds[key]) for key in "abcde"}
    scenarios["e"]["force_bound_n"] = FORCE_BOUND
    scenarios["e"]["force_window_ticks"] = FORCE_WINDOW
    scenarios["e"]["unobstructed_detections_with_the_bound"] = free_with_bound.detections
    scenarios["b"]["obstacle_removed_at"] = remove_at
    for key in "ce":
        scenarios[key].update(first_contact_and_detection(runs[key], post.obstacle("left_post"),
                                                          robot))  # fmt: skip
    scenarios["d"].update(ball_contacts(robot, runs["d"]))
    metrics["scenarios"] = scenarios
    stages.update()

    for name, fig in make_figures(robot, runs, scenarios, worlds).items():
        save_figure(fig, out_dir / f"{name}.png")
    for key, name, title in (("b", "ubot_obstacle", "uBot: post removed after two back-ups"),
                             ("d", "ubot_obstacle_deflection", "uBot: deflection")):  # fmt: skip
        with Scene(robot, world=worlds[key]) as scene:
            scene.add_frame_path(runs[key].trajectory, "left_hand")
            scene.animate(runs[key].trajectory, forces=True)  # the push on the obstacle
            scene.save_html(out_dir / f"{name}.html", title=title)
    stages.update()
    stages.close()
    write_metrics(out_dir, metrics, UNITS)
    return metrics


def film_strips(
    robot: RobotModel, runs: dict[str, SupervisedRun], worlds: dict[str, World]
) -> dict[str, Figure]:
    """The report's Figures 4 and 5 as film strips of scenarios (a) and (b), by file name:
    the task without an obstacle (start, both hands on the box, the box at its highest,
    put down and let go), and with the post, around the left arm (blocked at the first
    detection, backed off at the end of the first reversal, the post removed, the box at
    its highest)."""
    free, post = runs["a"].trajectory, runs["b"].trajectory

    def highest(traj) -> float:
        return float(traj.t[np.argmax(traj.box_pose[:, 2])])

    grasped = float(free.t[np.argmax(box.hands_pressing(free).all(axis=0))])
    strips = {
        "figure4_no_obstacle": plot_snapshots(
            robot, free, [0.0, grasped, highest(free), free.t[-1]], world=worlds["a"],
            captions=["start", "both hands on the box", "the box at its highest",
                      "put down, let go"],
            title="Figure 4 — the DMP picks up the box, no obstacle (scenario a)",
        ),
    }  # fmt: skip
    events = [runs["b"].events_of(kind)[0].t
              for kind in ("detected", "reversal_end", "obstacle_removed")]  # fmt: skip
    around = worlds["b"].obstacle("left_post").pose.translation + [0.0, 0.0, 0.18]
    strips["figure5_obstacle"] = plot_snapshots(
        robot, post, [*events, highest(post)], world=worlds["b"], focus=(around, 0.32),
        captions=["blocked by the post: detected", "phase run backwards: backed off",
                  "the post removed", "the box at its highest"],
        title="Figure 5 — a post in the left arm's way: blocked, backing off, then free (b)",
    )  # fmt: skip
    return strips


def make_figures(
    robot: RobotModel,
    runs: dict[str, SupervisedRun],
    scenarios: dict[str, dict],
    worlds: dict[str, World],
) -> dict[str, Figure]:
    """Figures 4 and 5 (:func:`film_strips`), Figure 6 (a, b) and the escalation /
    deflection figure (c, d, e), by file name; the captions' counts are the metrics'
    (``scenarios``)."""
    col = robot.groups["arms"].index(JOINT)
    c, e = scenarios["c"], scenarios["e"]
    captions = {
        "a": "(a) no obstacle",
        "b": f"(b) post removed after back-up {REMOVE_AFTER}: {scenarios['b']['reversals']} "
        "back-ups, then completed",
        "c": f"(c) post never removed: {c['reversals']} retries, blocked, backed off "
        f"({c['retreats']} retreat); pressing peak {c['peak_pressing_before_detection_n']:.1f} N",
        "d": f"(d) deflection around a ball: {scenarios['d']['deflections']} deflection",
        "e": f"(e) as (c) with a {e['force_bound_n']:.0f} N force bound: {e['reversals']} "
        f"retries, blocked; pressing peak {e['peak_pressing_before_detection_n']:.1f} N",
    }  # fmt: skip

    def panel(key: str):
        run = runs[key]
        events = run.events_of("obstacle_removed", "detected")
        return captions[key], run.trajectory.t, run.measured[:, col], spans(run), events

    label = JOINT.replace("_", " ")
    title = "Figure 6 — left shoulder, without and with an obstacle"
    return {
        **film_strips(robot, runs, worlds),
        "figure6_left_shoulder": plot_recovery([panel("a"), panel("b")], label, title=title),
        "figure_recovery": plot_recovery([panel("c"), panel("d"), panel("e")], label,
                                         title="Escalation, deflection, force bound"),
    }  # fmt: skip


# ---------------------------------------------------------------------- the sweep
@functools.cache
def learned() -> tuple[RobotModel, DMP]:
    """The uBot and the DMP learned from the learned program's demonstration, once per
    process (no cell parameter changes them). Every cell reports the fit's own check
    (``dmp_reproduces``): its warning would reach only a process's first."""
    robot = robots.load("ubot")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", FitWarning)
        return robot, demonstrate(robot, quick=False, progress=False)[0]


@functools.cache
def calibrated(dt: float) -> NominalOffset:
    """The nominal offset of the learned DMP on a simulator of step ``dt``, once per process
    and step."""
    robot, dmp = learned()
    return calibrate(robot, dmp, dt)[0]


def post_at(x: float, y: float, remove_at: float) -> Obstacle:
    """The ``left_post`` moved to ``(x, y)`` on the table (m), removed at ``remove_at``
    (s; ``inf``: never)."""
    post = World.ubot_box_task(obstacle=True).obstacle("left_post")
    return replace(post, pose=(x, y, post.pose.translation[2]),
                   remove_at=None if math.isinf(remove_at) else remove_at)  # fmt: skip


def cell(
    *,
    seed: int,
    obstacle_x: float,
    obstacle_y: float,
    remove_at: float,
    k: int,
    epsilon: float,
    tolerance: float,
    box_mass: float,
    mass_jitter: float,
    noise: float,
    dt: float,
    max_duration: float,
) -> dict:
    """One sweep cell: the learned DMP executed under the error monitor ``(k, ε, δ)`` with
    phase reversal (:data:`REVERSAL`), the ``left_post`` at ``(obstacle_x, obstacle_y)``
    (m) removed at ``remove_at`` (s; 0: no post, ``inf``: never), the box's mass
    ``box_mass`` (kg) changed by up to ``± mass_jitter`` and the joint sensors' noise of
    standard deviation ``noise`` (rad), both drawn from ``seed``, on a simulator of step
    ``dt`` (s) for at most ``max_duration`` (s). What it costs to detect: the delay from the
    left hand's first touch of the post (while present) to the first detection, and
    whether the monitor fired before any touch — a false alarm (the calibration saw the
    nominal box, without noise)."""
    robot, dmp = learned()
    nominal = calibrated(dt)
    mass = box_mass + np.random.default_rng(seed).uniform(-mass_jitter, mass_jitter)
    world = World.ubot_box_task(box_mass=mass)
    post = post_at(obstacle_x, obstacle_y, remove_at) if remove_at > 0 else None
    if post is not None:
        world = world.with_obstacles([post])
    sim = Simulator(robot, world, dt=dt, seed=seed, noise=SensorNoise(q_std=noise))
    run = execute(robot, dmp, world, REVERSAL, nominal, sim=sim,
                  watch=ErrorMonitor(k, epsilon, tolerance=tolerance),
                  max_duration=None if math.isinf(max_duration) else max_duration)  # fmt: skip
    t = run.trajectory.t
    touching = np.zeros(t.size, dtype=bool)
    if post is not None:
        present = np.array([post.present_at(time) for time in t])
        touching = (hand_clearance(robot, run, post) <= 0.0) & present
    detected = run.events_of("detected")
    contact = float(t[np.argmax(touching)]) if touching.any() else math.nan
    detection = detected[0].t if detected else math.nan
    true_detection = bool(detected) and touching.any() and detection >= contact
    task = box.task_outcome(run.trajectory, world)
    return {
        "dmp_reproduces": bool(dmp.fit_info and dmp.fit_info.reproduces),
        "box_mass_drawn_kg": mass,
        "contact": bool(touching.any()),
        "first_contact_s": contact,
        "detected": bool(detected),
        "first_detection_s": detection,
        "detection_delay_s": detection - contact if true_detection else math.nan,
        "false_alarm": bool(detected) and not true_detection,
        "missed": bool(touching.any()) and not detected,
        "detections": run.detections,
        "reversals": run.reversals,
        "retreats": run.retreats,
        "outcome": run.outcome,
        "task_success": task.success,
        "task_completed": task.completed,
        "max_tilt_deg": task.max_tilt_deg,
        "duration_s": run.trajectory.duration,
    }


SWEEP = SweepProblem(
    cell,
    {
        "obstacle_x": Parameter(0.30, 0.15, 0.5, unit="m", doc="the post's forward position"),
        "obstacle_y": Parameter(0.125, -0.35, 0.35, unit="m", doc="the post's lateral position"),
        "remove_at": Parameter(math.inf, 0.0, math.inf, unit="s",
                               doc="when the post goes (0: no post, inf: never)"),
        "k": Parameter(MONITOR["k"], 1, 5000, unit="ticks", doc="the monitor's window"),
        "epsilon": Parameter(MONITOR["epsilon"], 0.0, 1.0, unit="rad", doc="the rise ε"),
        "tolerance": Parameter(MONITOR["tolerance"], 0.0, 0.01, unit="rad", doc="step δ"),
        "box_mass": Parameter(1.5, 0.5, 3.0, unit="kg", doc="the box's nominal mass"),
        "mass_jitter": Parameter(0.0, 0.0, 0.4, unit="kg", doc="± drawn from the seed"),
        "noise": Parameter(0.0, 0.0, 0.01, unit="rad", doc="joint sensors' noise (std)"),
        "dt": Parameter(1e-3, 2.5e-4, 5e-3, unit="s", doc="simulator step = monitor tick"),
        "max_duration": Parameter(math.inf, 0.1, math.inf, unit="s",
                                  doc="longest run (inf: 3 τ)"),
    },
    name="ubot_obstacle",
)  # fmt: skip


def main(argv: list[str] | None = None) -> None:
    metrics = command_line("ubot_obstacle", run, __doc__, argv)
    print({key: (s["outcome"], s["reversals"], s["deflections"], s["task_success"])
           for key, s in metrics["scenarios"].items()})  # fmt: skip


if __name__ == "__main__":
    main()

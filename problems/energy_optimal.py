"""Energy-optimal DMPs that keep their subgoals: the two-link arm through a via point and the
uBot's right arm in the box task.

The report's last two future directions: find the subgoals of a demonstration and enforce
them, and optimise a learned DMP for energy while the movement stays the same task.

Two cases, each a Control Basis demonstration, the DMP learned from it, the subgoals
detected in it (:mod:`cbopt.dmp.detection`) and the DMP's weights optimised for
``∫ ‖τ‖² dt`` (:func:`cbopt.dmp.optimize.optimize_energy`: Pinocchio's inverse dynamics,
CasADi SQP) under every subgoal, the goal at rest, and the joint, velocity and torque
limits:

1. **Two-link arm.** The CB program ``via 1`` then ``reach`` (each ``reach ◁ joint_limits``,
   :func:`cbopt.tasks.reach.reach_program`, as ``arm_reach`` runs it) swings the tip
   through a via point to the target; the DMP learns the recorded joints, their quiescent
   tail cut; the via point's convergence is the subgoal. Both DMPs are executed in the
   simulator by the computed-torque tracker (:func:`cbopt.execution.follow`).
2. **uBot right arm in the box task, without the box in the dynamics** (the comparison). The
   learned program's demonstration and its 8-DOF DMP (as ``ubot_box_pickup`` learns them);
   subgoals pre-grasp, grasp, lifted, placed, released and the convergences in between, and
   — as this optimisation knows neither the box nor the table — the grip's whole course
   (``holding k``) and a ±0.1 rad tube around the learned movement (``tube k``,
   :func:`cbopt.dmp.subgoals.tube`); their positions are the learned DMP's own at those
   moments (:func:`cbopt.execution.demonstration_subgoals`). The right arm's four DOF are
   optimised (the other joints hold their posture in the dynamics model; the carried box is
   not in it). The DMP with the optimised right arm is executed in the simulator as the
   pick-up problem executes its DMP (``tracking ◁ joint limits``,
   :func:`cbopt.execution.execute_trajectory`) and must still complete the task
   (:func:`cbopt.tasks.box.task_outcome`); run again with its subgoals enforced
   (:func:`cbopt.execution.run_enforced`), the phase waits at each subgoal until its
   predicate holds.
3. **uBot right arm with the box in the dynamics.** The same DMP optimised with the share
   of the box its hand carries in the inverse dynamics while held (:func:`box_payload`: half
   the box's mass and inertia at the pose the demonstration held it in, from the first
   sample both hands press on it to the last; a :class:`~cbopt.dynamics.Payload`), the
   grip's course as subgoals and a 0.1 rad trust region on the joint path instead of the
   tube. It is executed in the simulator with the real box, must complete the task, and
   its energy is recomputed from the torques the simulated robot applied
   (:func:`simulated_energy`), beside the learned DMP's and case 2's.

The two-link arm's energy–deviation trade-off (the Pareto curve: the cut against the
trust region's bound ``max_deviation``) is solved again for each bound of :data:`PARETO`.

All optimised DMPs are executed on their optimisation grid (the reference's samples are
the grid's, interpolated linearly between them by the tracker).

Writes to ``out_dir``: ``two_link_energy.png``, ``ubot_arm_energy.png`` and
``ubot_arm_loaded_energy.png`` (joint angles with the subgoals' tolerance boxes, and
torques, before and after), ``energy_bars.png``, ``energy_pareto.png``,
``energy_optimal.html`` (meshcat: the uBot executing the optimised DMP),
``two_link_energy.html`` and ``metrics.json``. Run ``python -m problems.energy_optimal``
or ``cbopt run energy_optimal`` (``--quick``: coarser grids, half the learning).

Swept (``cbopt sweep``, :data:`SWEEP`): the two-link case over its via point and the
optimiser's trust weight, one cell each (:func:`cell`).
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import asdict, dataclass, replace
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np
import pinocchio as pin
from matplotlib.figure import Figure
from tqdm.auto import tqdm

import robots
from cbopt import cb
from cbopt.cb.learning import TableEnvironment, TransitionTable, learn_program
from cbopt.cb.program import DriverSettings
from cbopt.checks import positive
from cbopt.dmp import DMP, Subgoal, trim_quiescent
from cbopt.dmp.detection import detect_subgoals
from cbopt.dmp.enforce import EnforcementReport, EnforcementSettings, SubgoalEnforcer
from cbopt.dmp.optimize import EnergyResult, EnergySettings, optimize_energy
from cbopt.dmp.subgoals import tube
from cbopt.dynamics import Payload
from cbopt.errors import InputError
from cbopt.execution import (
    TimedReference,
    demonstration_subgoals,
    execute_trajectory,
    follow,
    retime,
    run_enforced,
    run_program,
)
from cbopt.files import make_dir
from cbopt.model import RobotModel
from cbopt.sim import SimTrajectory, Simulator
from cbopt.sweep import Parameter, SweepProblem
from cbopt.tasks import box
from cbopt.tasks.reach import ReachSettings, reach_program
from cbopt.trajectory import Trajectory
from cbopt.viz.plots import DMP_COLOR, save_figure
from cbopt.viz.scene import Scene
from cbopt.world import World
from problems import command_line, write_metrics

#: How long the default run takes (s): ``cbopt run energy_optimal``, measured on a 2-core machine.
RUN_TIME_S = 40.0

BEFORE, AFTER = DMP_COLOR, "#2ca02c"  # learned DMP blue, optimised green
#: The box task's transition model (Q-learning on it with the task's settings), and the
#: uBot DMP's Gaussians per joint (as ubot_box_pickup learns them).
TABLE = Path(__file__).resolve().parent / "data" / "ubot_box_transitions.json"
N_BASIS = 100


#: The optimisers' settings: the library's defaults, whose trust region keeps every joint
#: within ``max_deviation`` (0.3 rad) of the learned movement (without it the two-link arm
#: swings to and fro like a pendulum, up to 1.7 rad from the learned path).
ARM_ENERGY = EnergySettings(progress=False)
#: The allowed deviations of the two-link arm's Pareto curve (rad; ``inf``: none).
PARETO = (0.05, 0.1, 0.2, 0.3, 0.5, 1.0, float("inf"))
#: The two-link arm's reaches (the tip in its x–z plane): at 1.5/s the first command stays
#: within the elbow's 20 N·m; the reach converges once its potential is flat to 5e-8 of its
#: start over 20 control ticks (a tip error of about 1 mm).
ARM_REACH = ReachSettings(gain=1.5, limit_margin=0.05, axes="xz",
                          convergence=cb.ConvergenceSettings(window=20, tolerance=5e-8,
                                                             floor=1e-6))  # fmt: skip
ARM_JOINTS = ("shoulder", "elbow")
UBOT_ENERGY = EnergySettings(progress=False, max_deviation=float("inf"))
#: The uBot arm with the box in its dynamics: a trust region of 0.1 rad (the tube's
#: tolerance) instead of the tube's 139 subgoals; at the default 0.3 rad the carry broke.
UBOT_LOADED = EnergySettings(progress=False, max_deviation=0.1)
#: The hand of each uBot arm (where it carries its share of the box).
HAND = {"right_arm": "right_hand", "left_arm": "left_hand"}
ENFORCEMENT = EnforcementSettings()
#: The units of the metrics whose names do not say them (:func:`problems.metric_units`):
#: a subgoal's violation is in rad, the limits' in theirs.
UNITS = {
    "energy_before": "N²·m²·s", "energy_after": "N²·m²·s", "reduction": "1",
    "iterations": "1", "n_weights": "1", "n_samples": "1", "n_holding_subgoals": "1",
    "n_tube_subgoals": "1", "grid_violations": "rad", "torque limits": "N·m",
    "velocity limits": "rad/s", "goal velocity": "rad/s", "goal acceleration": "rad/s²",
    "grid_violation_max": "rad, rad/s, rad/s² or N·m (the worst group's)",
    "subgoals": "rad", "goal": "rad", "joint_limits": "rad", "saturation_events": "1",
    "max_lift": "m", "final_offset": "m", "max_deviation_rad": "rad", "payload_kg": "kg",
    "simulated_energy_before": "N²·m²·s", "simulated_energy_after": "N²·m²·s",
    "simulated_reduction": "1", "path deviation": "rad", "max_tilt_deg": "deg",
}  # fmt: skip


@dataclass(frozen=True)
class Settings:
    """The problem's parameters (SI units)."""

    target: tuple[float, float] = (0.55, 1.65)
    """The two-link arm's tip goal ``(x, z)`` in its vertical plane (m)."""
    via: tuple[float, float] = (0.9, 0.95)
    """The two-link arm's via point, tip ``(x, z)`` (m), between home and the target."""
    reach: ReachSettings = ARM_REACH
    """The two-link arm's reaches (:data:`ARM_REACH`)."""
    sim_dt: float = 1e-3
    """Simulator step of the two-link arm's demonstration and executions (s)."""
    tracker_kp: float = 900.0
    """Joint-tracker stiffness of the two-link arm (1/s²)."""
    trim_speed: float = 1e-2
    """The two-link demonstration's quiescent tail is cut where every joint moves slower
    than this (rad/s)."""
    n_basis: int = 50
    """Gaussians per joint of the two-link arm's DMP."""
    arm_dt: float = 5e-3
    """Optimisation grid of the two-link arm (s)."""
    ubot_dt: float = 0.02
    """Optimisation grid of the uBot arm (s)."""
    ubot_arm: str = "right_arm"
    """The uBot arm whose DOF are optimised."""
    arm_energy: EnergySettings = ARM_ENERGY
    ubot_energy: EnergySettings = UBOT_ENERGY
    """The uBot arm without the box in its dynamics, fenced by the tube (as before the
    payload existed: the comparison)."""
    ubot_loaded: EnergySettings = UBOT_LOADED
    """The uBot arm with the box in its dynamics (:func:`box_payload`)."""
    enforcement: EnforcementSettings = ENFORCEMENT
    holding: bool = True
    """Keep the grip's whole course as subgoals (:data:`cbopt.tasks.box.HOLDING`):
    the optimiser does not know the box, and in contact the motor command carries the
    squeeze."""
    tube: tuple[float, float] = (0.1, 0.1)
    """``(spacing, tol)``: the uBot arm also passes within ``tol`` rad of the learned DMP
    every ``spacing`` s (``tube k`` subgoals) — the optimiser knows neither the box nor the
    table, and without the tube its free reach swings the arm down into them."""
    quick_learning: bool = False
    """Learn the box program with half the episodes."""

    def __post_init__(self) -> None:
        for name in ("target", "via"):
            point = getattr(self, name)
            if len(point) != 2 or not np.isfinite(point).all():
                raise InputError(f"{name} is a finite tip position (x, z) in m, got {point}")
        for name in ("sim_dt", "tracker_kp", "trim_speed"):
            positive(getattr(self, name), name)
        if int(self.n_basis) != self.n_basis or self.n_basis < 2:
            raise InputError(f"n_basis must be an integer ≥ 2, got {self.n_basis!r}")
        positive(self.arm_dt, "arm_dt")
        positive(self.ubot_dt, "ubot_dt")
        if len(self.tube) != 2:
            raise InputError(f"tube is (spacing, tol), got {self.tube}")
        positive(self.tube[0], "tube spacing")
        if not self.tube[1] >= 0.0:
            raise InputError(f"tube tol must be ≥ 0 rad (inf: no tube), got {self.tube[1]!r}")


#: Small settings for tests: coarser grids and steps, fewer Gaussians on the arm.
QUICK = Settings(sim_dt=2e-3, n_basis=30, arm_dt=0.01, ubot_dt=0.025, quick_learning=True)


class Case(NamedTuple):
    """One optimisation: the robot, the DMP learned from the CB demonstration, the
    subgoals detected in it (on the DMP's DOF), the optimiser's result, and both DMPs
    executed in the simulator (their DOF's columns of ``q`` are ``columns``)."""

    name: str
    robot: RobotModel
    dmp: DMP
    subgoals: tuple[Subgoal, ...]
    result: EnergyResult
    before: SimTrajectory
    after: SimTrajectory
    columns: np.ndarray
    labels: tuple[str, ...]


# ---------------------------------------------------------------------- two-link arm
def _tip(point: tuple[float, float]) -> np.ndarray:
    return np.array([point[0], 0.0, point[1]])


def _execute(robot: RobotModel, rollout: Trajectory, settings: Settings) -> SimTrajectory:
    """Track ``rollout`` (from its first posture, at rest) in the simulator."""
    sim = Simulator(robot, dt=settings.sim_dt, q0=rollout.q[0])
    run = follow(sim, TimedReference(rollout), kp=settings.tracker_kp,
                 max_duration=rollout.duration + settings.sim_dt)  # fmt: skip
    return run.trajectory


def two_link_demonstration(settings: Settings) -> tuple[RobotModel, DMP, tuple[Subgoal, ...]]:
    """The two-link arm, the DMP learned from its CB demonstration (the reach through the
    via point, its quiescent tail cut) and the subgoals detected in it: what the two-link
    case optimises (``benchmarks/energy_vs_cmaes.py`` times that solve too)."""
    robot = robots.load("two_link_arm")
    program = reach_program(robot, "tip", _tip(settings.target), via=[_tip(settings.via)],
                            tau="arm", settings=settings.reach,
                            driver=DriverSettings(kp=settings.tracker_kp))  # fmt: skip
    demo = run_program(program, Simulator(robot, dt=settings.sim_dt))
    traj = demo.trajectory
    cut = trim_quiescent(traj.t, traj.q, v=traj.v, speed_tol=settings.trim_speed)
    dmp = DMP(traj.n_dof, settings.n_basis).fit(cut.t, cut.x, xd=traj.v[cut.index],
                                                xdd=traj.a[cut.index])  # fmt: skip
    subgoals = detect_subgoals(traj.t, traj.q, demo.controller_events(),
                               time_map=lambda t: cut.map_time(t) - cut.t[0])  # fmt: skip
    return robot, dmp, subgoals


def two_link(settings: Settings) -> Case:
    """The two-link arm case (module docstring, 1)."""
    robot, dmp, subgoals = two_link_demonstration(settings)
    result = optimize_energy(dmp, robot, subgoals, dt=settings.arm_dt, settings=settings.arm_energy)
    before = _execute(robot, result.trajectory_before, settings)
    after = _execute(robot, result.trajectory, settings)
    columns = robot.q_indices(ARM_JOINTS)
    return Case("two_link", robot, dmp, subgoals, result, before, after, columns, ARM_JOINTS)


# ---------------------------------------------------------------------- uBot arm
class UbotCase(NamedTuple):
    """The uBot case: the optimisation :class:`Case` over one arm, both arms' DMPs before
    and after, the box world, the demonstrated subgoals (both arms, the demonstration's
    positions: what the enforced run holds the phase for), the execution outcomes and the
    enforced run."""

    case: Case
    world: World
    dmp_before: DMP
    dmp_after: DMP
    subgoals: tuple[Subgoal, ...]
    outcome_before: dict
    outcome_after: dict
    reference_after: np.ndarray
    """The joint reference ``(n, nq)`` the execution of the optimised DMP tracked (the
    rollout, bent by the joint-limit level where it must)."""
    enforced: SimTrajectory
    enforcement: EnforcementReport
    loaded: Case
    """The optimisation with the carried box in the dynamics (:func:`box_payload`), the
    grip's course and the default trust region instead of the tube; its ``after`` is the
    run of the whole DMP in the simulator with the real box."""
    payload: Payload
    outcome_loaded: dict


def box_payload(
    demo_run: SimTrajectory, robot: RobotModel, world: World, clock, hand: str
) -> Payload:
    """The share of the box ``hand`` carries, as a :class:`~cbopt.dynamics.Payload`: half its
    mass and inertia (the two hands squeeze it between them), its centre and axes where the
    demonstration held it when both hands first pressed on it, held from then until they
    let go (times on the DMP's ``clock``)."""
    assert world.box is not None and demo_run.box_pose is not None
    both = np.flatnonzero(box.hands_pressing(demo_run).all(axis=0))
    first, last = int(both[0]), int(both[-1])
    pose = demo_run.box_pose[first]
    box_in_world = pin.XYZQUATToSE3(pose)
    box_in_hand = robot.frame_placement(demo_run.q[first], hand).actInv(box_in_world)
    R = box_in_hand.rotation
    inertia = R @ np.asarray(world.box.inertia().inertia) @ R.T
    start, end = (float(v) for v in clock(demo_run.t[[first, last]]))
    return Payload(hand, world.box.mass / 2, box_in_hand.translation.copy(), inertia / 2,
                   start=start, end=end, name="half the box")  # fmt: skip


def simulated_energy(run: SimTrajectory, joints: tuple[str, ...], robot: RobotModel) -> float:
    """``∫ Σ_j τ_j² dt`` (trapezoid) of the torques the simulated robot applied at ``joints``
    (the optimisation's torque joints), N²·m²·s."""
    tau = run.tau[:, robot.v_indices(joints)]
    return float(np.trapezoid((tau**2).sum(axis=1), run.t))


def ubot_arm(settings: Settings, *, progress: bool = False) -> UbotCase:
    """The uBot case (module docstring, 2)."""
    learning = box.LEARNING
    if settings.quick_learning:
        learning = replace(learning, episodes=learning.episodes // 2)
    table = TransitionTable.from_json(TABLE.read_text(), predicates=box.PREDICATES,
                                      actions=box.ACTIONS)  # fmt: skip
    actions, _, _ = learn_program(TableEnvironment(table), learning, progress=progress)
    robot = robots.load("ubot")
    world = World.ubot_box_task()
    demo = run_program(box.BoxTask(robot, world).program(actions), Simulator(robot, world))
    shown = retime(demo, robot, "arms", box.RETIME)
    dmp = DMP(shown.trajectory.n_dof, n_basis=N_BASIS).fit(shown.trajectory)
    detection = box.HOLDING if settings.holding else box.DETECTION
    found = {"hands": box.HANDS, "time_map": shown.clock}
    subgoals = demonstration_subgoals(demo, robot, "arms", settings=detection, dmp=dmp, **found)
    demonstrated = demonstration_subgoals(demo, robot, "arms", settings=box.DETECTION, **found)
    arms = robot.groups["arms"]
    index = np.array([arms.index(j) for j in robot.groups[settings.ubot_arm]])
    arm = dmp.select_dof(index)
    arm_subgoals = tuple(sg.select(index) for sg in subgoals) + tube(arm, *settings.tube)
    result = optimize_energy(arm, robot, arm_subgoals, joints=settings.ubot_arm,
                             dt=settings.ubot_dt, settings=settings.ubot_energy)  # fmt: skip
    before = dmp.copy(dt=result.dt)
    after = dmp.replace_dof(index, result.dmp).copy(dt=result.dt)
    runs, outcomes = {}, {}
    for name, both in (("before", before), ("after", after)):
        run = execute_trajectory(Simulator(robot, world), both.rollout(), "arms",
                                 convergence=box.CONVERGENCE, name="dmp")  # fmt: skip
        runs[name] = run
        outcome = box.task_outcome(run.trajectory, world)
        outcomes[name] = {**asdict(outcome), "completed": outcome.completed,
                          "success": outcome.success}  # fmt: skip
    payload = box_payload(demo.trajectory, robot, world, shown.clock, HAND[settings.ubot_arm])
    holding = tuple(sg.select(index) for sg in subgoals)
    loaded = optimize_energy(arm, robot, holding, joints=settings.ubot_arm, dt=settings.ubot_dt,
                             settings=settings.ubot_loaded, payload=payload)  # fmt: skip
    with_load = dmp.replace_dof(index, loaded.dmp).copy(dt=loaded.dt)
    runs["loaded"] = execute_trajectory(Simulator(robot, world), with_load.rollout(), "arms",
                                        convergence=box.CONVERGENCE, name="dmp")  # fmt: skip
    outcome = box.task_outcome(runs["loaded"].trajectory, world)
    outcomes["loaded"] = {**asdict(outcome), "completed": outcome.completed,
                          "success": outcome.success, "kept_level": outcome.kept_level}  # fmt: skip
    enforcer = SubgoalEnforcer(after, demonstrated, settings.enforcement)
    enforced = run_enforced(enforcer, Simulator(robot, world), joints="arms", kp=box.DRIVER.kp)
    columns = robot.q_indices(settings.ubot_arm)
    labels = tuple(robot.groups[settings.ubot_arm])
    case = Case("ubot_arm", robot, arm, arm_subgoals, result, runs["before"].trajectory,
                runs["after"].trajectory, columns, labels)  # fmt: skip
    loaded_case = Case("ubot_arm_loaded", robot, arm, holding, loaded, runs["before"].trajectory,
                       runs["loaded"].trajectory, columns, labels)  # fmt: skip
    return UbotCase(case, world, before, after, demonstrated, outcomes["before"], outcomes["after"],
                    runs["after"].reference, enforced.trajectory, enforced.report, loaded_case,
                    payload, outcomes["loaded"])  # fmt: skip


def _minor(sg: Subgoal) -> bool:
    """A subgoal of the grip's course or of the tube (drawn small, counted apart)."""
    return sg.name.startswith(("holding", "tube"))


# ---------------------------------------------------------------------- measures
def _at(t: np.ndarray, q: np.ndarray, time: float, columns: np.ndarray) -> np.ndarray:
    """Positions of ``columns`` of ``q`` ``(n, nq)`` at ``time`` after ``t[0]``."""
    return np.array([np.interp(time, t - t[0], q[:, c]) for c in columns])


def executed_errors(case: Case, q: np.ndarray, subgoals: tuple[Subgoal, ...] | None = None) -> dict:
    """How far joint positions ``q`` ``(n, nq)`` at the samples of the optimised DMP's
    execution pass outside the box of each of ``subgoals`` (default all the case's), end
    from the goal and go beyond the joint limits (rad); the worst subgoal named (``None``
    and 0 for no subgoals), and the execution's torque-saturation events counted."""
    t = case.after.t
    errors = {sg.name: sg.violation(_at(t, q, sg.time, case.columns))
              for sg in (case.subgoals if subgoals is None else subgoals)}  # fmt: skip
    worst = max(errors, key=errors.get, default=None)
    end = _at(t, q, case.result.trajectory.t[-1], case.columns)
    joints = case.result.joints
    x = q[:, case.columns]
    beyond = np.maximum(joints.lower - x, x - joints.upper).max()
    return {"subgoals": errors.get(worst, 0.0), "worst_subgoal": worst,
            "goal": float(np.abs(end - case.result.dmp.goal).max()),
            "joint_limits": float(max(beyond, 0.0)),
            "saturation_events": len(case.after.events_of("saturation"))}  # fmt: skip


def _optimisation(case: Case) -> dict:
    r = case.result
    named = [sg.name for sg in case.subgoals if not _minor(sg)]
    return {
        "status": str(r.status),
        "message": r.message,
        "energy_before": r.energy_before,
        "energy_after": r.energy_after,
        "reduction": r.reduction,
        "iterations": r.iterations,
        "solve_time_s": r.solve_time,
        "grid_dt_s": r.dt,
        "n_weights": int(case.dmp.weights.size),
        "n_samples": int(r.trajectory.n_steps),
        "subgoals": named,
        "n_holding_subgoals": sum(sg.name.startswith("holding") for sg in case.subgoals),
        "n_tube_subgoals": sum(sg.name.startswith("tube") for sg in case.subgoals),
        "grid_violations": dict(r.violations),
        "grid_violation_max": max(r.violations.values()),
        "max_change_rad": float(np.abs(r.trajectory.x - r.trajectory_before.x).max()),
        "max_deviation_rad": None
        if np.isinf(r.settings.max_deviation)
        else r.settings.max_deviation,
    }


def _bound(delta: float) -> float | None:
    """A trust region's bound for the metrics (``None``: no bound)."""
    return None if np.isinf(delta) else float(delta)


def pareto(case: Case, settings: EnergySettings, deviations=PARETO) -> list[dict]:
    """The energy–deviation trade-off of ``case``: optimised again with each allowed
    deviation ``δ`` (rad, ``inf``: none) — the energy cut, the largest deviation reached
    and the solve time."""
    points = []
    for delta in deviations:
        r = optimize_energy(case.dmp, case.robot, case.subgoals, dt=case.result.dt,
                            settings=replace(settings, max_deviation=delta))  # fmt: skip
        points.append({
            "max_deviation_rad": _bound(delta),
            "status": str(r.status),
            "reduction": r.reduction,
            "reached_deviation_rad": float(np.abs(r.trajectory.x - r.trajectory_before.x).max()),
            "solve_time_s": r.solve_time,
        })  # fmt: skip
    return points


def pareto_figure(points: list[dict], default: float) -> Figure:
    """Energy cut against the allowed path deviation (the Pareto front of the two-link
    arm); no bound at the right, the default marked."""
    fig = Figure(figsize=(6.4, 3.6), layout="constrained")
    ax = fig.subplots()
    bounded = [p for p in points if p["max_deviation_rad"] is not None]
    x = [p["max_deviation_rad"] for p in bounded]
    ax.plot(x, [100 * p["reduction"] for p in bounded], "o-", color=AFTER, label="energy cut")
    free = [p for p in points if p["max_deviation_rad"] is None]
    if free:
        reached = free[0]["reached_deviation_rad"]
        ax.axhline(100 * free[0]["reduction"], color="0.5", linestyle="--", linewidth=0.8,
                   label=f"no bound (reaches {reached:.2f} rad)")  # fmt: skip
    ax.axvline(
        default, color="black", linestyle=":", linewidth=0.8, label=f"default δ = {default} rad"
    )
    ax.set_xscale("log")
    ax.set_xlabel("allowed path deviation δ [rad]")
    ax.set_ylabel("energy cut [%]")
    ax.grid(True, linewidth=0.3, alpha=0.6)
    ax.legend(loc="lower right", fontsize=8)
    ax.set_title("two-link arm: energy saved against the trust region's bound")
    return fig


def measure(arm: Case, ubot: UbotCase) -> dict:
    """The problem's metrics (energies in N²·m²·s, angles in rad, times in s)."""
    metrics = {"two_link": _optimisation(arm), "ubot_arm": _optimisation(ubot.case),
               "ubot_arm_loaded": _optimisation(ubot.loaded)}  # fmt: skip
    torque_joints = ubot.loaded.result.joints.torque_joints
    energies = [simulated_energy(run, torque_joints, ubot.case.robot)
                for run in (ubot.loaded.before, ubot.loaded.after, ubot.case.after)]  # fmt: skip
    metrics["ubot_arm"].update(simulated_energy_before=energies[0],
                               simulated_energy_after=energies[2],
                               simulated_reduction=1.0 - energies[2] / energies[0])  # fmt: skip
    payload = ubot.payload
    metrics["ubot_arm_loaded"].update(
        payload={"frame": payload.frame, "payload_kg": payload.mass, "start_s": payload.start,
                 "end_s": payload.end},
        outcome_after=ubot.outcome_loaded,
        simulated_energy_before=energies[0],
        simulated_energy_after=energies[1],
        simulated_reduction=1.0 - energies[1] / energies[0],
    )  # fmt: skip
    metrics["two_link"]["simulated"] = executed_errors(arm, arm.after.q)
    free = tuple(sg for sg in ubot.case.subgoals if sg.predicate is None and not _minor(sg))
    report = ubot.enforcement
    metrics["ubot_arm"].update(
        simulated_reference=executed_errors(ubot.case, ubot.reference_after),
        simulated_free_subgoals=executed_errors(ubot.case, ubot.case.after.q, free),
        outcome_before=ubot.outcome_before,
        outcome_after=ubot.outcome_after,
        enforced={
            "reached": list(report.reached),
            "timed_out": list(report.timed_out),
            "total_wait_s": report.total_wait,
            "waits_s": {o.name: o.wait for o in report.outcomes if o.wait > 0},
            "outcome": asdict(box.task_outcome(ubot.enforced, ubot.world)),
        },
    )
    return metrics


# ---------------------------------------------------------------------- figures
def case_figure(case: Case, title: str) -> Figure:
    """Per DOF, the joint angle (left) and its torque (right) of the learned (blue) and
    the optimised (green) DMP on the optimisation grid; each named subgoal a black bar of
    its tolerance, at a dotted line labelled at the top (names less than :data:`NEAR` of
    the duration apart share a label), the uBot's grip-holding subgoals an orange band and
    its tube a grey one."""
    r = case.result
    n = case.dmp.n_dof
    fig = Figure(figsize=(10.0, 2.3 + 1.9 * n), layout="constrained")
    axes = fig.subplots(n, 2, sharex=True, squeeze=False)
    torque_of = {j: i for i, j in enumerate(r.joints.torque_joints)}
    named = [sg for sg in case.subgoals if not _minor(sg)]
    groups = _label_groups(named, NEAR * r.trajectory.t[-1])
    for j, label in enumerate(case.labels):
        ax, tx = axes[j]
        for name, traj, tau, colour, style in (  # the learned DMP wide and pale underneath
            ("learned DMP", r.trajectory_before, r.torques_before, BEFORE,
             {"linewidth": 3.2, "alpha": 0.5}),
            ("energy-optimal DMP", r.trajectory, r.torques, AFTER, {"linewidth": 1.3}),
        ):  # fmt: skip
            ax.plot(traj.t, traj.x[:, j], color=colour, label=name, **style)
            tx.plot(traj.t, tau[:, torque_of[label]], color=colour, label=name, **style)
        for prefix, colour, what in (
            ("tube", "0.9", "tube around the learned DMP"),
            ("holding", "#f5b971", "the grip's course ± tol"),
        ):
            _band(ax, [sg for sg in case.subgoals if sg.name.startswith(prefix)], j,
                  color=colour, label=what)  # fmt: skip
        for sg in named:
            ax.errorbar(sg.time, sg.q[j], yerr=sg.tol[j], fmt="o", color="black",
                        markersize=4, capsize=3, linewidth=0.8, zorder=3)  # fmt: skip
        for at, _ in groups:
            ax.axvline(at, color="0.7", linewidth=0.6, linestyle=":", zorder=0)
        ax.set_ylabel(f"{label} [rad]", fontsize=8)
        tx.set_ylabel(f"τ {label} [N·m]", fontsize=8)
        for a in (ax, tx):
            a.grid(True, linewidth=0.3, alpha=0.6)
    top = axes[0, 0].secondary_xaxis("top")
    top.set_xticks([at for at, _ in groups], [text for _, text in groups], rotation=90,
                   fontsize=7)  # fmt: skip
    axes[0, 0].errorbar([], [], yerr=[], fmt="o", color="black", label="subgoal ± tol")
    axes[0, 0].legend(loc="best", fontsize=7)
    for a in axes[-1]:
        a.set_xlabel("time [s]")
    fig.suptitle(f"{title}: energy {r.energy_before:.4g} → {r.energy_after:.4g} N²·m²·s "
                 f"(−{100 * r.reduction:.1f} %), {r.solve_time:.2f} s")  # fmt: skip
    return fig


#: Subgoals closer in time than this fraction of the movement share one label.
NEAR = 0.03


def _label_groups(subgoals: list[Subgoal], near: float) -> list[tuple[float, str]]:
    """``(time, "name, name …")`` of each run of subgoals less than ``near`` s apart."""
    groups: list[list[Subgoal]] = []
    for sg in sorted(subgoals, key=lambda sg: sg.time):
        if groups and sg.time - groups[-1][-1].time < near:
            groups[-1].append(sg)
        else:
            groups.append([sg])
    return [(float(np.mean([sg.time for sg in g])), ", ".join(sg.name for sg in g))
            for g in groups]  # fmt: skip


def _band(ax, subgoals: list[Subgoal], j: int, **style) -> None:
    """Subgoals of DOF ``j`` as a band ``q ± tol`` over their times, one stretch per run
    of evenly spaced ones (a gap of more than twice the spacing ends a stretch)."""
    if not subgoals:
        return
    at = np.array([sg.time for sg in subgoals])
    q = np.array([sg.q[j] for sg in subgoals])
    tol = np.array([np.broadcast_to(sg.tol, sg.q.shape)[j] for sg in subgoals])
    gaps = np.diff(at)
    breaks = np.flatnonzero(gaps > 2 * np.median(gaps)) + 1 if gaps.size else []
    label = style.pop("label")
    for k, part in enumerate(np.split(np.arange(at.size), breaks)):
        ax.fill_between(at[part], q[part] - tol[part], q[part] + tol[part], linewidth=0,
                        zorder=1, label=label if k == 0 else None, **style)  # fmt: skip


def energy_bars(cases: list[Case]) -> Figure:
    """Energy ``∫ ‖τ‖² dt`` of the learned and the optimised DMP per case, relative to the
    learned one (absolute values written on the bars)."""
    fig = Figure(figsize=(6.4, 3.6), layout="constrained")
    ax = fig.subplots()
    x = np.arange(len(cases))
    for k, (label, colour) in enumerate((("learned DMP", BEFORE), ("energy-optimal", AFTER))):
        values = [(c.result.energy_before, c.result.energy_after)[k] for c in cases]
        rel = [v / c.result.energy_before for v, c in zip(values, cases, strict=True)]
        bars = ax.bar(x + (k - 0.5) * 0.38, rel, 0.36, color=colour, label=label)
        for bar, v in zip(bars, values, strict=True):
            ax.text(bar.get_x() + bar.get_width() / 2, bar.get_height() + 0.02, f"{v:.3g}",
                    ha="center", fontsize=8)  # fmt: skip
    ax.set_xticks(x, [f"{c.name.replace('_', ' ')}\n−{100 * c.result.reduction:.1f} %"
                      for c in cases])  # fmt: skip
    ax.set_ylabel("energy / learned DMP's")
    ax.set_ylim(0, 1.2)
    ax.legend(loc="upper right", fontsize=8)
    ax.set_title("∫‖τ‖² dt before and after the optimisation (N²·m²·s on the bars)")
    return fig


# ---------------------------------------------------------------------- the problem
def run(out_dir: Path, *, quick: bool = False, progress: bool = True) -> dict:
    """Solve both cases and write the figures, the animations and ``metrics.json`` into
    ``out_dir``; return the metrics."""
    out_dir = make_dir(out_dir)
    settings = QUICK if quick else Settings()
    stages = tqdm(total=3, desc="energy_optimal", disable=not progress)
    arm = two_link(settings)
    stages.update()
    ubot = ubot_arm(settings, progress=progress)
    stages.update()
    metrics = measure(arm, ubot)
    metrics["two_link"]["pareto"] = pareto(arm, settings.arm_energy)
    files = [
        save_figure(pareto_figure(metrics["two_link"]["pareto"], settings.arm_energy.max_deviation),
                    out_dir / "energy_pareto.png"),
        save_figure(case_figure(arm, "two-link arm"), out_dir / "two_link_energy.png"),
        save_figure(case_figure(ubot.case, "uBot right arm, box task"),
                    out_dir / "ubot_arm_energy.png"),
        save_figure(case_figure(ubot.loaded, "uBot right arm, box in the dynamics"),
                    out_dir / "ubot_arm_loaded_energy.png"),
        save_figure(energy_bars([arm, ubot.case, ubot.loaded]), out_dir / "energy_bars.png"),
    ]  # fmt: skip
    named = [sg for sg in ubot.case.subgoals if not _minor(sg)]
    with Scene(ubot.case.robot, world=ubot.world) as scene:
        scene.add_subgoals(named, "right_hand", group=settings.ubot_arm)
        scene.add_frame_path(ubot.case.after, "right_hand", color=AFTER)
        scene.animate(ubot.case.after, forces=True)
        files.append(scene.save_html(out_dir / "energy_optimal.html",
                                     title="uBot box task, energy-optimal right arm"))  # fmt: skip
    with Scene(arm.robot) as scene:
        scene.add_subgoals(arm.subgoals, "tip")
        scene.add_frame_path(arm.before, "tip", name="learned", color=BEFORE)
        scene.add_frame_path(arm.after, "tip", name="optimised", color=AFTER)
        scene.animate(arm.after)
        files.append(scene.save_html(out_dir / "two_link_energy.html",
                                     title="two-link arm, energy-optimal DMP"))  # fmt: skip
    metrics["files"] = [f.name for f in files] + ["metrics.json"]
    write_metrics(out_dir, metrics, UNITS)
    stages.update()
    stages.close()
    if progress:
        for name in ("two_link", "ubot_arm", "ubot_arm_loaded"):
            m = metrics[name]
            print(f"  {name}: energy −{100 * m['reduction']:.1f} % in {m['solve_time_s']:.2f} s"
                  f" ({m['status']})")  # fmt: skip
    return metrics


# ---------------------------------------------------------------------- the sweep
#: A simulated execution passes a subgoal when it misses the subgoal's box by at most this
#: much (rad): the computed-torque tracker lags its reference a little.
SUBGOAL_SLACK = 1e-3


def cell(
    *,
    seed: int,
    via_x: float,
    via_z: float,
    trust_weight: float,
    sim_dt: float,
    arm_dt: float,
    n_basis: int,
) -> dict:
    """One sweep cell: the two-link case (module docstring, 1) through the via point
    ``(via_x, via_z)`` (m) with the optimiser's ``trust_weight`` — how much energy the
    optimisation saves there and whether the simulated execution still passes the via
    point. The case is deterministic: ``seed`` is recorded, not used."""
    del seed
    settings = replace(Settings(), via=(via_x, via_z), sim_dt=sim_dt, arm_dt=arm_dt,
                       n_basis=n_basis,
                       arm_energy=replace(ARM_ENERGY, trust_weight=trust_weight))  # fmt: skip
    case = two_link(settings)
    m = _optimisation(case)
    simulated = executed_errors(case, case.after.q)
    optimal = m["status"] == "optimal"
    return {
        "status": m["status"],
        "optimal": optimal,
        "energy_before": m["energy_before"],
        "energy_after": m["energy_after"],
        "energy_reduction": m["reduction"],
        "iterations": m["iterations"],
        "max_change_rad": m["max_change_rad"],
        "grid_violation_max": m["grid_violation_max"],
        "subgoal_miss_sim_rad": simulated["subgoals"],
        "goal_error_sim_rad": simulated["goal"],
        "joint_limit_excess_sim_rad": simulated["joint_limits"],
        "saturation_events": simulated["saturation_events"],
        "success": optimal
        and simulated["subgoals"] <= SUBGOAL_SLACK
        and simulated["joint_limits"] == 0.0,
    }


def _reachable(params: Mapping[str, Any]) -> None:
    """Refuse a via point the arm's tip cannot reach (between ``|l1 − l2|`` and ``l1 + l2``
    from the shoulder)."""
    meta = robots.metadata("two_link_arm")
    (l1, l2), x, z = meta["link_lengths"], params["via_x"], params["via_z"]
    distance = float(np.hypot(x, z - meta["shoulder_height"]))
    if not abs(l1 - l2) <= distance <= l1 + l2:
        raise InputError(f"the via point ({x}, {z}) is {distance:.3f} m from the shoulder; the "
                         f"tip reaches between {abs(l1 - l2):.2f} and {l1 + l2:.2f} m")  # fmt: skip


SWEEP = SweepProblem(
    cell,
    {
        "via_x": Parameter(0.9, -1.1, 1.1, unit="m", doc="the via point's x"),
        "via_z": Parameter(0.95, 0.1, 2.3, unit="m", doc="the via point's height"),
        "trust_weight": Parameter(ARM_ENERGY.trust_weight, 0.0, 1e3, unit="rad⁻²",
                                  doc="the optimiser's trust weight λ"),
        "sim_dt": Parameter(1e-3, 2.5e-4, 1e-2, unit="s", doc="simulator step"),
        "arm_dt": Parameter(5e-3, 1e-3, 5e-2, unit="s", doc="optimisation grid"),
        "n_basis": Parameter(50, 5, 200, doc="Gaussians per joint"),
    },
    validate=_reachable,
    name="energy_optimal",
)  # fmt: skip


def main(argv: list[str] | None = None) -> None:
    command_line("energy_optimal", run, __doc__, argv)


if __name__ == "__main__":
    main()

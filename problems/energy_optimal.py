"""Energy-optimal DMPs that keep their subgoals (issue 8): the report's last two future
directions — find the subgoals of a demonstration and enforce them, and optimise a learned
DMP for energy while the movement stays the same task.

Two cases, each a Control Basis demonstration, the DMP learned from it, the subgoals
detected in it (:mod:`cbopt.dmp.detection`) and the DMP's weights optimised for
``∫ ‖τ‖² dt`` (:func:`cbopt.dmp.optimize.optimize_energy`: Pinocchio's inverse dynamics,
CasADi SQP) under every subgoal, the goal at rest, and the joint, velocity and torque
limits:

1. **Two-link arm.** The CB program ``via 1`` then ``reach`` (each ``reach ◁ joint_limits``,
   :func:`problems.arm_reach.demonstrate`) swings the tip through a via point to the
   target; the DMP learns the recorded joints (:func:`problems.arm_reach.learn`); the via
   point's convergence is the subgoal. Both DMPs are executed in the simulator by the
   computed-torque tracker (:func:`problems.arm_reach.execute`).
2. **uBot right arm in the box task.** The learned program's demonstration and its
   8-DOF DMP (:mod:`problems.ubot_box_pickup`); subgoals pre-grasp, grasp, lifted, placed,
   released and the convergences in between, and — as the optimiser knows neither the box
   nor the table — the grip's whole course (``holding k``) and a ±0.1 rad tube around the
   learned movement (``tube k``); their positions are the learned DMP's own at those
   moments (:func:`problems._box_subgoals.demonstration_subgoals`). The right arm's four
   DOF are optimised (the other joints hold their posture in the dynamics model; the
   carried box is not in it).
   The DMP with the optimised right arm is executed in the simulator as the pick-up
   problem executes its DMP (``tracking ◁ joint limits``) and must still complete the
   task (:func:`problems._box_task.task_outcome`); run again with its subgoals enforced
   (:mod:`cbopt.dmp.enforce`), the phase waits at each subgoal until its predicate holds.

Both optimised DMPs are executed on their optimisation grid (the reference's samples are
the grid's, interpolated linearly between them by the tracker).

Writes to ``out_dir``: ``two_link_energy.png`` and ``ubot_arm_energy.png`` (joint angles
with the subgoals' tolerance boxes, and torques, before and after), ``energy_bars.png``,
``energy_optimal.html`` (meshcat: the uBot executing the optimised DMP),
``two_link_energy.html`` and ``metrics.json``. Run ``python -m problems.energy_optimal``
or ``cbopt run energy_optimal`` (``--quick``: coarser grids, half the learning).
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, replace
from pathlib import Path
from typing import NamedTuple

import numpy as np
from matplotlib.figure import Figure
from tqdm.auto import tqdm

import robots
from cbopt.checks import positive
from cbopt.dmp import DMP, Subgoal
from cbopt.dmp.detection import detect_subgoals
from cbopt.dmp.enforce import EnforcementReport, EnforcementSettings
from cbopt.dmp.optimize import EnergyResult, EnergySettings, optimize_energy
from cbopt.errors import InputError
from cbopt.model import RobotModel
from cbopt.sim import SimTrajectory, Simulator
from cbopt.viz.plots import DMP_COLOR, save_figure
from cbopt.viz.scene import Scene
from cbopt.world import World
from problems import arm_reach, command_line, ubot_box_pickup, write_metrics
from problems._box_subgoals import DETECTION, HOLDING, demonstration_subgoals, execute_enforced
from problems._box_task import BoxTask, task_outcome

BEFORE, AFTER = DMP_COLOR, "#2ca02c"  # learned DMP blue, optimised green


#: The optimisers' settings. On the two-link arm a trust weight of 3e-2 (the default is
#: 1e-4) keeps the shape — the arm hangs lower before it rises through the via point (37 %
#: less energy; 1e-4 cuts 83 % by swinging the arm to and fro like a pendulum, up to 1.7
#: rad from the learned path). The uBot arm keeps the default and its tube (``tube``).
ARM_ENERGY = EnergySettings(trust_weight=3e-2, progress=False)
UBOT_ENERGY = EnergySettings(progress=False)
ENFORCEMENT = EnforcementSettings()


@dataclass(frozen=True)
class Settings:
    """The problem's parameters (SI units)."""

    via: tuple[float, float] = (0.9, 0.95)
    """The two-link arm's via point, tip ``(x, z)`` (m), between home and the target."""
    reach: arm_reach.Settings = arm_reach.DEFAULT
    """The two-link arm's CB program, DMP and simulation."""
    arm_dt: float = 5e-3
    """Optimisation grid of the two-link arm (s)."""
    ubot_dt: float = 0.02
    """Optimisation grid of the uBot arm (s)."""
    ubot_arm: str = "right_arm"
    """The uBot arm whose DOF are optimised."""
    arm_energy: EnergySettings = ARM_ENERGY
    ubot_energy: EnergySettings = UBOT_ENERGY
    enforcement: EnforcementSettings = ENFORCEMENT
    holding: bool = True
    """Keep the grip's whole course as subgoals (:data:`problems._box_subgoals.HOLDING`):
    the optimiser does not know the box, and in contact the motor command carries the
    squeeze."""
    tube: tuple[float, float] = (0.1, 0.1)
    """``(spacing, tol)``: the uBot arm also passes within ``tol`` rad of the learned DMP
    every ``spacing`` s (``tube k`` subgoals) — the optimiser knows neither the box nor the
    table, and without the tube its free reach swings the arm down into them."""
    quick_learning: bool = False
    """Learn the box program with half the episodes."""

    def __post_init__(self) -> None:
        if len(self.via) != 2 or not np.isfinite(self.via).all():
            raise InputError(f"via is a finite tip position (x, z) in m, got {self.via}")
        positive(self.arm_dt, "arm_dt")
        positive(self.ubot_dt, "ubot_dt")
        if len(self.tube) != 2:
            raise InputError(f"tube is (spacing, tol), got {self.tube}")
        positive(self.tube[0], "tube spacing")
        if not self.tube[1] >= 0.0:
            raise InputError(f"tube tol must be ≥ 0 rad (inf: no tube), got {self.tube[1]!r}")


#: Small settings for tests: coarser grids and steps, fewer Gaussians on the arm.
QUICK = Settings(reach=arm_reach.QUICK, arm_dt=0.01, ubot_dt=0.025, quick_learning=True)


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
def two_link(settings: Settings) -> Case:
    """The two-link arm case (module docstring, 1)."""
    robot = robots.load(arm_reach.ROBOT)
    reach = settings.reach
    demo = arm_reach.demonstrate(robot, reach, via=(settings.via,))
    cut, dmp = arm_reach.learn(demo, reach)
    traj = demo.trajectory
    subgoals = detect_subgoals(traj.t, traj.q, demo.controller_events(),
                               time_map=lambda t: cut.map_time(t) - cut.t[0])  # fmt: skip
    result = optimize_energy(dmp, robot, subgoals, dt=settings.arm_dt, settings=settings.arm_energy)
    before = arm_reach.execute(robot, result.trajectory_before, reach)
    after = arm_reach.execute(robot, result.trajectory, reach)
    columns = robot.q_indices(arm_reach.JOINTS)
    return Case("two_link", robot, dmp, subgoals, result, before, after, columns,
                arm_reach.JOINTS)  # fmt: skip


# ---------------------------------------------------------------------- uBot arm
def select_dof(dmp: DMP, index: np.ndarray) -> DMP:
    """The DMP of some of ``dmp``'s DOF (each DOF of a DMP is learned on its own, so this
    is the DMP those DOF would have learned alone)."""
    data = dmp.to_dict()
    for key in ("weights", "x0", "goal", "v0"):
        data[key] = np.asarray(data[key])[index].tolist()
    data["n_dof"] = len(index)
    return DMP.from_dict(data)


def merge_dof(dmp: DMP, index: np.ndarray, part: DMP) -> DMP:
    """``dmp`` with the weights of DOF ``index`` replaced by ``part``'s (same start, goal
    and ``τ``), and ``part``'s step."""
    data = dmp.to_dict()
    weights = np.asarray(data["weights"])
    weights[index] = part.weights
    data.update(weights=weights.tolist(), dt=part.dt)
    return DMP.from_dict(data)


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


def ubot_arm(settings: Settings, *, progress: bool = False) -> UbotCase:
    """The uBot case (module docstring, 2)."""
    learning = ubot_box_pickup.LEARNING
    if settings.quick_learning:
        learning = replace(learning, episodes=learning.episodes // 2)
    actions, _, _ = ubot_box_pickup.learn(learning, progress)
    robot = robots.load("ubot")
    world = World.ubot_box_task()
    task = BoxTask(robot, world)
    demo = task.program(actions).run(Simulator(robot, world))
    dmp, _, _ = ubot_box_pickup.fit_dmp(robot, demo)
    detection = HOLDING if settings.holding else DETECTION
    subgoals = demonstration_subgoals(robot, demo, detection, dmp=dmp)
    demonstrated = demonstration_subgoals(robot, demo)
    arms = robot.groups["arms"]
    index = np.array([arms.index(j) for j in robot.groups[settings.ubot_arm]])
    arm = select_dof(dmp, index)
    arm_subgoals = tuple(sg.select(index) for sg in subgoals) + tube(arm, *settings.tube)
    result = optimize_energy(arm, robot, arm_subgoals, joints=settings.ubot_arm,
                             dt=settings.ubot_dt, settings=settings.ubot_energy)  # fmt: skip
    before = _with_step(dmp, result.dt)
    after = merge_dof(dmp, index, result.dmp)
    runs, outcomes = {}, {}
    for name, both in (("before", before), ("after", after)):
        run = ubot_box_pickup.execute(task, Simulator(robot, world), both.rollout())
        runs[name] = run
        outcome = task_outcome(run.trajectory, world)
        outcomes[name] = {**asdict(outcome), "completed": outcome.completed,
                          "success": outcome.success}  # fmt: skip
    enforced = execute_enforced(robot, world, after, demonstrated, settings=settings.enforcement)
    columns = robot.q_indices(settings.ubot_arm)
    labels = tuple(robot.groups[settings.ubot_arm])
    case = Case("ubot_arm", robot, arm, arm_subgoals, result, runs["before"].trajectory,
                runs["after"].trajectory, columns, labels)  # fmt: skip
    return UbotCase(case, world, before, after, demonstrated, outcomes["before"], outcomes["after"],
                    runs["after"].reference, enforced.trajectory, enforced.report)  # fmt: skip


def tube(dmp: DMP, spacing: float, tol: float) -> tuple[Subgoal, ...]:
    """Subgoals ``tube 1``, ``tube 2`` … every ``spacing`` s of the learned movement, within
    ``tol`` of it (none if ``tol`` is infinite)."""
    if not np.isfinite(tol):
        return ()
    own = dmp.rollout()
    times = np.arange(spacing, dmp.tau - spacing / 2, spacing)
    return tuple(Subgoal(t, [np.interp(t, own.t, own.x[:, j]) for j in range(dmp.n_dof)], tol,
                         f"tube {k + 1}") for k, t in enumerate(times))  # fmt: skip


def _minor(sg: Subgoal) -> bool:
    """A subgoal of the grip's course or of the tube (drawn small, counted apart)."""
    return sg.name.startswith(("holding", "tube"))


def _with_step(dmp: DMP, dt: float) -> DMP:
    data = dmp.to_dict()
    data["dt"] = dt
    return DMP.from_dict(data)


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
    }


def measure(arm: Case, ubot: UbotCase) -> dict:
    """The problem's metrics (energies in N²·m²·s, angles in rad, times in s)."""
    metrics = {"two_link": _optimisation(arm), "ubot_arm": _optimisation(ubot.case)}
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
            "outcome": asdict(task_outcome(ubot.enforced, ubot.world)),
        },
    )
    return metrics


# ---------------------------------------------------------------------- figures
def case_figure(case: Case, title: str) -> Figure:
    """Per DOF, the joint angle (left) and its torque (right) of the learned (blue) and
    the optimised (green) DMP on the optimisation grid; each subgoal a black bar of its
    tolerance (the uBot's grip-holding subgoals small grey ones, its tube a grey band)."""
    r = case.result
    n = case.dmp.n_dof
    fig = Figure(figsize=(10.0, 2.0 + 1.9 * n), layout="constrained")
    axes = fig.subplots(n, 2, sharex=True, squeeze=False)
    torque_of = {j: i for i, j in enumerate(r.joints.torque_joints)}
    for j, label in enumerate(case.labels):
        ax, tx = axes[j]
        for name, traj, tau, colour in (
            ("learned DMP", r.trajectory_before, r.torques_before, BEFORE),
            ("energy-optimal DMP", r.trajectory, r.torques, AFTER),
        ):
            ax.plot(traj.t, traj.x[:, j], color=colour, linewidth=1.5, label=name)
            tx.plot(traj.t, tau[:, torque_of[label]], color=colour, linewidth=1.3, label=name)
        tube_of = [sg for sg in case.subgoals if sg.name.startswith("tube")]
        if tube_of:
            at = np.array([sg.time for sg in tube_of])
            q, tol = (np.array([getattr(sg, f)[j] for sg in tube_of]) for f in ("q", "tol"))
            ax.fill_between(at, q - tol, q + tol, color="0.9", zorder=0,
                            label="tube around the learned DMP")  # fmt: skip
        for sg in case.subgoals:
            if sg.name.startswith("tube"):
                continue
            holding = _minor(sg)
            ax.errorbar(sg.time, sg.q[j], yerr=sg.tol[j], fmt="." if holding else "o",
                        color="0.6" if holding else "black", markersize=2 if holding else 4,
                        capsize=0 if holding else 3, linewidth=0.8, zorder=3)  # fmt: skip
        ax.set_ylabel(f"{label} [rad]", fontsize=8)
        tx.set_ylabel(f"τ {label} [N·m]", fontsize=8)
        for a in (ax, tx):
            a.grid(True, linewidth=0.3, alpha=0.6)
    named = [sg for sg in case.subgoals if not _minor(sg)]
    line = {"arrowstyle": "-", "color": "0.5", "linewidth": 0.5}
    for i, sg in enumerate(named):  # staggered, so that neighbours do not overlap
        axes[0, 0].annotate(sg.name, (sg.time, sg.q[0]), textcoords="offset points",
                            xytext=(0, 8 + 10 * (i % 2)), fontsize=6, ha="center",
                            arrowprops=line)  # fmt: skip
    axes[0, 0].errorbar([], [], yerr=[], fmt="o", color="black", label="subgoal ± tol")
    axes[0, 0].legend(loc="best", fontsize=7)
    for a in axes[-1]:
        a.set_xlabel("time [s]")
    fig.suptitle(f"{title}: energy {r.energy_before:.4g} → {r.energy_after:.4g} N²·m²·s "
                 f"(−{100 * r.reduction:.1f} %), {r.solve_time:.2f} s")  # fmt: skip
    return fig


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
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    settings = QUICK if quick else Settings()
    stages = tqdm(total=3, desc="energy_optimal", disable=not progress)
    arm = two_link(settings)
    stages.update()
    ubot = ubot_arm(settings, progress=progress)
    stages.update()
    metrics = measure(arm, ubot)
    files = [
        save_figure(case_figure(arm, "two-link arm"), out_dir / "two_link_energy.png"),
        save_figure(case_figure(ubot.case, "uBot right arm, box task"),
                    out_dir / "ubot_arm_energy.png"),
        save_figure(energy_bars([arm, ubot.case]), out_dir / "energy_bars.png"),
    ]  # fmt: skip
    with Scene(ubot.case.robot, world=ubot.world) as scene:
        scene.animate(ubot.case.after)
        files.append(scene.save_html(out_dir / "energy_optimal.html",
                                     title="uBot box task, energy-optimal right arm"))  # fmt: skip
    with Scene(arm.robot) as scene:
        scene.animate(arm.after)
        files.append(scene.save_html(out_dir / "two_link_energy.html",
                                     title="two-link arm, energy-optimal DMP"))  # fmt: skip
    metrics["files"] = [f.name for f in files] + ["metrics.json"]
    write_metrics(out_dir, metrics)
    stages.update()
    stages.close()
    if progress:
        for name in ("two_link", "ubot_arm"):
            m = metrics[name]
            print(f"  {name}: energy −{100 * m['reduction']:.1f} % in {m['solve_time_s']:.2f} s"
                  f" ({m['status']})")  # fmt: skip
    return metrics


def main(argv: list[str] | None = None) -> None:
    command_line("energy_optimal", run, __doc__, argv)


if __name__ == "__main__":
    main()

"""Closed-loop control steps: cbopt's strict hierarchical QP against pink's weighted IK.

Same robot, same moving targets, same closed loop (``q ← q ⊕ v dt`` every step), median
µs per control step *including* building the tasks (kinematics, errors, Jacobians) and
setting the new targets:

- Panda, frame task + posture: pink's ``solve_ik`` (one weighted QP, DAQP — its fastest
  solver here — and ProxQP) against cbopt's strict 2 levels (frame ◁ … ◁ posture);
- Panda, cbopt's strict 3 levels (position ◁ orientation ◁ posture) against the same pink
  step (the aim: ≤ 50 µs on the reference machine and faster than pink);
- uBot (both hands ◁ head orientation ◁ posture) and Talos (both feet ◁ centre of mass ◁
  posture), 3 levels, against pink's weighted equivalent.

The two loops of a row run step by step in alternation, so the load of a shared machine
weighs on both alike. It also prints, per cbopt back-end, the Panda 3-level step time and
what the back-end did (level QPs solved, failures, largest bound violation), once with
targets in reach and once with a far target at a high gain, where the velocity limits
bind and the level QPs go to the back-end.

Run: ``python benchmarks/hqp_vs_pink.py`` (needs the ``bench`` extra for pin-pink).
"""

from __future__ import annotations

import statistics
import time
import warnings
from collections.abc import Callable

import numpy as np
import pinocchio as pin
from _timing import report  # benchmarks/ is on sys.path when run as a script

import robots
from cbopt import cb

DT = 0.01
STEPS = 600
WARMUP = 50
RATE = 5.0  # 1/s: task convergence rate in both libraries (pink's gain = RATE·dt per step)


def median_step(step: Callable[[int], object], steps: int = STEPS) -> float:
    """Median wall time (s) of one closed-loop step over ``steps`` steps, after warm-up."""
    return paired_median_steps(step, None, steps)[0]


def paired_median_steps(
    ours: Callable[[int], object], peer: Callable[[int], object] | None, steps: int = STEPS
) -> tuple[float, float]:
    """Median step times (s) of two closed loops run step by step in alternation, so that
    the load of a shared machine weighs on both alike."""
    runners = [f for f in (ours, peer) if f is not None]
    for k in range(WARMUP):
        for f in runners:
            f(k)
    times: list[list[float]] = [[] for _ in runners]
    for k in range(WARMUP, WARMUP + steps):
        for f, record in zip(runners, times, strict=True):
            start = time.perf_counter()
            f(k)
            record.append(time.perf_counter() - start)
    medians = [statistics.median(t) for t in times]
    return medians[0], (medians[1] if peer is not None else float("nan"))


def circle(center: np.ndarray, k: int, radius: float = 0.05, period: float = 2.0) -> np.ndarray:
    """A target moving on a horizontal circle through ``center`` (m)."""
    phase = 2 * np.pi * k * DT / period
    return center + radius * np.array([np.cos(phase) - 1.0, np.sin(phase), 0.0])


# ---------------------------------------------------------------------- the cases
class Case:
    """A robot, its cbopt composite, the moving targets, and the same tasks for pink:
    ``pink_tasks`` lists ``("frame", name, position_cost, orientation_cost)`` and
    ``("com",)``; ``moving`` maps a task index to the centre of its moving target."""

    def __init__(self, name, robot, composite, movers, pink_tasks, backend="daqp") -> None:
        self.name, self.robot, self.composite, self.movers = name, robot, composite, movers
        self.pink_tasks = pink_tasks
        self.hqp = cb.HierarchicalQP(robot, cb.HQPSettings(backend=backend))
        self.q = robot.q0.copy()
        self.qp_solves = self.failures = 0
        self.bound_violation = 0.0

    def step(self, k: int) -> None:
        """One closed-loop step (what is timed)."""
        for controller, center in self.movers:
            controller.target = circle(center, k)
        v = self.hqp.solve(self.q, self.composite, DT)
        self.q = self.robot.integrate(self.q, v * DT)

    def step_and_record(self, k: int) -> None:
        """A step, then what the back-end did in it (not timed)."""
        self.step(k)
        sol = self.hqp.last.solution
        self.qp_solves += sol.qp_solves
        self.failures += not sol.ok
        self.bound_violation = max(self.bound_violation, sol.bound_violation)


def panda_case(levels: int, backend: str = "daqp", far: bool = False) -> Case:
    panda = robots.load("panda")
    start = panda.frame_placement(panda.q0, "panda_hand")
    offset = [0.5, 0.3, -0.3] if far else [0.05, 0.05, -0.05]
    center = start.translation + np.array(offset)
    pos = cb.FramePosition(panda, "panda_hand", center, gain=4 * RATE if far else RATE)
    ori = cb.FrameOrientation(panda, "panda_hand", start.rotation, gain=RATE)
    posture = cb.Posture(panda, gain=RATE)
    composite = cb.stack((pos, ori), posture) if levels == 2 else cb.stack(pos, ori, posture)
    pink_tasks = {0: ("frame", "panda_hand", 1.0, 1.0, center)}
    return Case(f"panda {levels} levels", panda, composite, [(pos, center)], pink_tasks, backend)


def ubot_case() -> Case:
    ubot = robots.load("ubot")
    hands, movers, pink_tasks = [], [], {}
    for k, side in enumerate(("left", "right")):
        p = ubot.frame_position(ubot.q0, f"{side}_hand") + np.array([0.08, 0.0, 0.05])
        c = cb.FramePosition(ubot, f"{side}_hand", p, tau=f"{side}_arm", gain=RATE)
        hands.append(c)
        movers.append((c, p))
        pink_tasks[k] = ("frame", f"{side}_hand", 1.0, 0.0, p)
    head = cb.FrameOrientation(ubot, "head", np.eye(3), tau="head", gain=RATE)
    pink_tasks[2] = ("frame", "head", 0.0, 1.0, None)
    posture = cb.Posture(ubot, gain=RATE)
    composite = cb.stack(tuple(hands), head, posture)
    return Case("ubot 3 levels", ubot, composite, movers, pink_tasks)


def talos_case() -> Case:
    talos = robots.load("talos")
    feet, pink_tasks = [], {}
    for k, sole in enumerate(("left_sole_link", "right_sole_link")):
        T = talos.frame_placement(talos.q0, sole)
        feet += [cb.FramePosition(talos, sole, T.translation, gain=RATE),
                 cb.FrameOrientation(talos, sole, T.rotation, gain=RATE)]  # fmt: skip
        pink_tasks[k] = ("frame", sole, 1.0, 1.0, None)
    c0 = talos.com(talos.q0) + np.array([0.0, 0.0, -0.05])
    com = cb.CenterOfMass(talos, c0, gain=RATE)
    pink_tasks[2] = ("com", c0)
    posture = cb.Posture(talos, gain=RATE)
    composite = cb.stack(tuple(feet), com, posture)
    return Case("talos 3 levels", talos, composite, [(com, c0)], pink_tasks)


def pink_step_for(case: Case, solver: str) -> Callable[[int], None]:
    """pink's weighted single-QP step on the same tasks and moving targets as ``case``."""
    import pink
    from pink.tasks import ComTask, FrameTask, PostureTask

    robot = case.robot
    config = pink.Configuration(robot.model, robot.model.createData(), robot.q0.copy())
    gain = RATE * DT  # pink's gain is per step
    tasks, movers = [], []
    for spec in case.pink_tasks.values():
        if spec[0] == "frame":
            _, frame, pos_cost, ori_cost, center = spec
            task = FrameTask(frame, position_cost=pos_cost, orientation_cost=ori_cost, gain=gain)
            task.set_target(robot.frame_placement(robot.q0, frame))
        else:
            task, center = ComTask(cost=1.0, gain=gain), spec[1]
            task.set_target(center)
        tasks.append(task)
        if center is not None and any(np.allclose(center, c) for _, c in case.movers):
            movers.append((task, center))
    posture = PostureTask(cost=1e-3, gain=gain)
    posture.set_target(robot.q0)
    tasks.append(posture)
    state = {"q": robot.q0.copy()}

    def step(k: int) -> None:
        for task, center in movers:
            target = circle(center, k)
            if isinstance(task, FrameTask):
                task.set_target(pin.SE3(task.transform_target_to_world.rotation, target))
            else:
                task.set_target(target)
        config.update(state["q"])
        v = pink.solve_ik(config, tasks, DT, solver=solver, safety_break=False)
        state["q"] = pin.integrate(robot.model, state["q"], v * DT)

    return step


def main() -> None:
    warnings.simplefilter("ignore")  # qpsolvers' sparse-conversion notices for OSQP
    cases = [panda_case(2), panda_case(3), ubot_case(), talos_case()]
    rows = []
    for case in cases:
        rows.append((f"{case.name} vs pink(daqp)",
                     *paired_median_steps(case.step, pink_step_for(case, "daqp"))))  # fmt: skip
        if case.name.startswith("panda 2"):
            fresh = panda_case(2)
            times = paired_median_steps(fresh.step, pink_step_for(fresh, "proxqp"))
            rows.append((f"{case.name} vs pink(proxqp)", *times))
    report(rows, ours="cbopt", peer="pink")
    print()
    print("panda 3 levels by back-end, targets within reach (bounds idle) and 0.5 m away at")
    print("a high gain (velocity limits bind: the back-end's QP runs):")
    print(f"{'':<24} {'µs/step':>8}  level QPs  failures  bound viol.")
    for backend in cb.hqp.backends.available():
        if backend == "numpy":
            continue
        for label, far in (("idle", False), ("binding", True)):
            case = panda_case(3, backend, far=far)
            t = median_step(case.step)
            for k in range(STEPS):
                case.step_and_record(k)
            print(f"{backend + ' ' + label:<24} {t * 1e6:8.1f}  {case.qp_solves:9d}"
                  f"  {case.failures:8d}  {case.bound_violation:10.1e}")  # fmt: skip


if __name__ == "__main__":
    main()

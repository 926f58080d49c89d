"""Whole IK solves: cbopt's one call, ``inverse_kinematics``, against pink's integrate loop.

Per robot, the same reachable targets for both (the frame's placement at random
configurations within the limits, ``pinocchio.randomConfiguration`` with a fixed seed),
every solve started from the robot's home posture:

- arms (Panda hand, UR5 and UR10 tool, Kinova and Unitree Z1 last link): a frame pose
  target over a posture;
- Talos: both feet held where they stand, the centre of mass moved by a random offset of
  up to 3 cm per axis, a posture last; and, the feet held, the left hand sent to the pose
  it has with the left arm's joints drawn within their limits (the others at home).

cbopt: ``inverse_kinematics`` with its defaults (strict levels, backtracked Gauss–Newton
steps), the pose and CoM tolerances 1e-6 (m, rad). pink: ``solve_ik`` with DAQP (its fastest
solver here), the same tasks weighted (posture cost ``POSTURE_COST``), a Gauss–Newton step
(``dt = 1``, gain 1) integrated until the same error norm is within the same tolerance, the
same budget of steps (a step QP pink finds infeasible — ``NoSolutionFound`` — ends its
solve, unreached). Success is judged for both by Pinocchio: the frame's SE(3) log error
(and the CoM offset, the feet's drift) within the tolerance. Per robot: solves that reached
the target, the median steps and milliseconds of a solve, the two libraries alternating
target by target, BLAS on one thread for both.

Run: ``python benchmarks/ik_solve_vs_pink.py`` (needs the ``bench`` extra for pin-pink).
"""

from __future__ import annotations

import logging
import statistics
import time
import warnings
from collections.abc import Callable

import numpy as np
import pinocchio as pin
from threadpoolctl import threadpool_limits

import robots
from cbopt import cb

TOLERANCE = 1e-6  # m, rad
BUDGET = 200  # steps per solve, both libraries
TARGETS = 20  # per robot
POSTURE_COST = 1e-6  # pink's posture weight (1e-3 biases the pose beyond the tolerance)
ARMS = (("panda", "panda_hand"), ("ur5", "tool0"), ("ur10", "tool0"), ("kinova", None),
        ("z1", None))  # fmt: skip
SOLES = ("left_sole_link", "right_sole_link")
TALOS_HAND = "gripper_left_base_link"


class Solve:
    """One library's answer: whether every task is within the tolerance, steps, seconds."""

    def __init__(self, reached: bool, steps: int, seconds: float) -> None:
        self.reached, self.steps, self.seconds = reached, steps, seconds


def pose_error(robot: cb.RobotModel, q: np.ndarray, frame: str, target: pin.SE3) -> float:
    """``‖log₆(T*⁻¹ T(q))‖``: Pinocchio's measure of a pose task's residual."""
    return float(np.linalg.norm(pin.log6(target.actInv(robot.frame_placement(q, frame))).vector))


def pink_loop(robot: cb.RobotModel, tasks: list, done: Callable[[np.ndarray], bool]) -> Solve:
    """pink's Gauss–Newton loop: ``q ← q ⊕ solve_ik(…, dt = 1)`` until ``done(q)``."""
    import pink

    model = robot.model
    configuration = pink.Configuration(model, model.createData(), robot.q0.copy())
    q, start = robot.q0.copy(), time.perf_counter()
    for step in range(1, BUDGET + 1):
        try:
            v = pink.solve_ik(configuration, tasks, 1.0, solver="daqp", safety_break=False)
        except pink.exceptions.NoSolutionFound:  # an infeasible step QP ends pink's solve
            return Solve(False, step, time.perf_counter() - start)
        q = pin.integrate(model, q, v)
        configuration.update(q)
        if done(q):
            return Solve(True, step, time.perf_counter() - start)
    return Solve(False, BUDGET, time.perf_counter() - start)


def cbopt_solve(robot: cb.RobotModel, tasks: list, done: Callable[[np.ndarray], bool]) -> Solve:
    start = time.perf_counter()
    result = cb.inverse_kinematics(robot, robot.q0, tasks, max_iterations=BUDGET)
    seconds = time.perf_counter() - start
    return Solve(result.success and done(result.q), result.iterations, seconds)


def arm_targets(robot: cb.RobotModel) -> list[pin.SE3]:
    model = robot.model
    lower = np.maximum(model.lowerPositionLimit, -np.pi)
    upper = np.minimum(model.upperPositionLimit, np.pi)
    return [pin.randomConfiguration(model, lower, upper) for _ in range(TARGETS)]


def arm_case(name: str, frame: str | None) -> tuple[str, list[tuple[Callable, Callable]]]:
    """The arm's solves: per target, a cbopt solve and a pink loop."""
    from pink.tasks import FrameTask, PostureTask

    robot = robots.load(name)
    frame = frame or robot.model.frames[robot.model.nframes - 1].name
    pairs = []
    for q_target in arm_targets(robot):
        target = robot.frame_placement(q_target, frame)

        def done(q, target=target) -> bool:
            return pose_error(robot, q, frame, target) <= TOLERANCE

        def ours(target=target, done=done) -> Solve:
            pose = cb.FramePose(robot, frame, target, tolerance=TOLERANCE)
            return cbopt_solve(robot, [pose, cb.Posture(robot)], done)

        def theirs(target=target, done=done) -> Solve:
            task = FrameTask(frame, position_cost=1.0, orientation_cost=1.0)
            task.set_target(target)
            posture = PostureTask(cost=POSTURE_COST)
            posture.set_target(robot.q0)
            return pink_loop(robot, [task, posture], done)

        pairs.append((ours, theirs))
    return f"{name} ({frame})", pairs


def _held_feet(talos: cb.RobotModel) -> dict[str, pin.SE3]:
    """The soles' placements at the home posture, held by every Talos solve."""
    return {sole: talos.frame_placement(talos.q0, sole) for sole in SOLES}


def _feet_drift(talos: cb.RobotModel, q: np.ndarray, soles: dict[str, pin.SE3]) -> float:
    return max(pose_error(talos, q, s, T) for s, T in soles.items())


def _our_feet(talos: cb.RobotModel, soles: dict[str, pin.SE3]) -> tuple[cb.FramePose, ...]:
    return tuple(cb.FramePose(talos, s, T, tolerance=TOLERANCE) for s, T in soles.items())


def _pink_feet(soles: dict[str, pin.SE3]) -> list:
    from pink.tasks import FrameTask

    tasks = []
    for sole, T in soles.items():
        task = FrameTask(sole, position_cost=1.0, orientation_cost=1.0)
        task.set_target(T)
        tasks.append(task)
    return tasks


def _pink_posture(q0: np.ndarray):
    from pink.tasks import PostureTask

    posture = PostureTask(cost=POSTURE_COST)
    posture.set_target(q0)
    return posture


def talos_case() -> tuple[str, list[tuple[Callable, Callable]]]:
    """Talos's CoM shifts over its held feet: per offset, a cbopt solve and a pink loop."""
    from pink.tasks import ComTask

    talos = robots.load("talos")
    q0 = talos.q0
    soles = _held_feet(talos)
    rng = np.random.default_rng(0)
    pairs = []
    for _ in range(TARGETS):
        goal = talos.com(q0) + rng.uniform(-0.03, 0.03, 3)

        def done(q, goal=goal) -> bool:
            com = float(np.linalg.norm(talos.com(q) - goal))
            return max(_feet_drift(talos, q, soles), com) <= TOLERANCE

        def ours(goal=goal, done=done) -> Solve:
            com = cb.CenterOfMass(talos, goal, tolerance=TOLERANCE)
            return cbopt_solve(talos, [_our_feet(talos, soles), com, cb.Posture(talos)], done)

        def theirs(goal=goal, done=done) -> Solve:
            com = ComTask(cost=1.0)
            com.set_target(goal)
            return pink_loop(talos, [*_pink_feet(soles), com, _pink_posture(q0)], done)

        pairs.append((ours, theirs))
    return "talos (feet held, CoM ±3 cm)", pairs


def talos_hand_case() -> tuple[str, list[tuple[Callable, Callable]]]:
    """Talos's left hand sent to reachable poses over its held feet (the left arm's joints
    drawn within their limits, every other joint at home): per pose, a cbopt solve and a
    pink loop."""
    from pink.tasks import FrameTask

    talos = robots.load("talos")
    q0, model = talos.q0, talos.model
    soles = _held_feet(talos)
    arm = talos.q_indices("left_arm")
    lower = np.maximum(model.lowerPositionLimit[arm], -np.pi)
    upper = np.minimum(model.upperPositionLimit[arm], np.pi)
    rng = np.random.default_rng(0)
    pairs = []
    for _ in range(TARGETS):
        q = q0.copy()
        q[arm] = rng.uniform(lower, upper)
        target = talos.frame_placement(q, TALOS_HAND)

        def done(q, target=target) -> bool:
            hand = pose_error(talos, q, TALOS_HAND, target)
            return max(_feet_drift(talos, q, soles), hand) <= TOLERANCE

        def ours(target=target, done=done) -> Solve:
            hand = cb.FramePose(talos, TALOS_HAND, target, tolerance=TOLERANCE)
            return cbopt_solve(talos, [_our_feet(talos, soles), hand, cb.Posture(talos)], done)

        def theirs(target=target, done=done) -> Solve:
            hand = FrameTask(TALOS_HAND, position_cost=1.0, orientation_cost=1.0)
            hand.set_target(target)
            return pink_loop(talos, [*_pink_feet(soles), hand, _pink_posture(q0)], done)

        pairs.append((ours, theirs))
    return "talos (feet held, left hand pose)", pairs


def summary(solves: list[Solve]) -> tuple[str, float]:
    reached = [s for s in solves if s.reached]
    steps = statistics.median(s.steps for s in reached) if reached else float("nan")
    seconds = statistics.median(s.seconds for s in solves)
    return f"{len(reached):2d}/{len(solves)} {steps:5.1f} {seconds * 1e3:8.2f}", seconds


def main() -> None:
    warnings.simplefilter("ignore")
    logging.getLogger().setLevel(logging.ERROR)  # pink's notices of q a hair past a limit
    pin.seed(1)
    cases = [arm_case(name, frame) for name, frame in ARMS] + [talos_case(), talos_hand_case()]
    print(
        f"whole IK solves from the home posture, tolerance {TOLERANCE:g}, budget {BUDGET} "
        "steps; per library: reached, median steps (of the reached), median ms/solve"
    )
    print(f"{'case':<36} {'cbopt':>21}   {'pink (daqp)':>21}   ms ratio cbopt/pink")
    with threadpool_limits(1):
        for name, pairs in cases:
            ours, theirs = [], []
            for cbopt_run, pink_run in pairs:  # alternate, target by target
                ours.append(cbopt_run())
                theirs.append(pink_run())
            (a, ta), (b, tb) = summary(ours), summary(theirs)
            print(f"{name:<36} {a:>21}   {b:>21}   {ta / tb:5.2f}×")


if __name__ == "__main__":
    main()

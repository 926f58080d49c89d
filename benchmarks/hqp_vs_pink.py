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
weighs on both alike.

Then every cbopt back-end on the same problems: the lexicographic problems of the ticks
of those closed loops (``HierarchicalQP.problem``, recorded once, the default back-end
driving), plus the Panda with a far target at a high gain (the velocity limits bind and
the level QPs go to the back-end) and a uBot torque-control loop (acceleration level,
effort limits as an inequality level). Per back-end and case: the median µs per problem
(one back-end instance through the sequence, warm-started as in closed loop), the level
QPs it solved, its failures alone (``fallback=()``), the failures and fall-backs used
with the default fall-backs, and the largest bound violation.

First, the IK table (:func:`ik_table`): the Panda and Talos with 1–4 strict levels (Panda:
hand pose; pose ◁ posture; position ◁ orientation ◁ posture; and the elbow's height as a
third level; Talos: both feet and the left hand; feet ◁ posture; feet ◁ CoM ◁ posture; and
the hand as a third level), one moving target, each closed loop timed over 1000 interleaved
steps: cbopt's cascade with every back-end, cbopt with DAQP's hierarchical mode, pink's
``solve_ik`` (the same tasks weighted, a posture at cost 1e-3) with every solver
qpsolvers has here, and the floor — FK and the tasks' frame Jacobians in Pinocchio alone;
and the Panda pose ◁ posture with self-collision avoidance, cbopt's
:class:`~cbopt.cb.limits.CollisionAvoidance` on the model's pairs against pink's
``SelfCollisionBarrier`` on the same pairs.

Run: ``python benchmarks/hqp_vs_pink.py`` (needs the ``bench`` extra for pin-pink); pin BLAS
to one thread (``OMP_NUM_THREADS=1``). ``--before REF`` first runs the IK table on the library of
git revision ``REF`` (this file's harness, in a subprocess) and then prints, per case,
cbopt's ratio to pink's fastest before → after; ``--ik-only`` stops after the IK tables.
"""

from __future__ import annotations

import argparse
import logging
import os
import pathlib
import re
import shutil
import statistics
import subprocess
import sys
import tempfile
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


def paired_median_steps(
    ours: Callable[[int], object], peer: Callable[[int], object], steps: int = STEPS
) -> tuple[float, float]:
    """Median step times (s) of two closed loops run step by step in alternation, so that
    the load of a shared machine weighs on both alike."""
    runners = [ours, peer]
    for k in range(WARMUP):
        for f in runners:
            f(k)
    times: list[list[float]] = [[] for _ in runners]
    for k in range(WARMUP, WARMUP + steps):
        for f, record in zip(runners, times, strict=True):
            start = time.perf_counter()
            f(k)
            record.append(time.perf_counter() - start)
    return statistics.median(times[0]), statistics.median(times[1])


def circle(center: np.ndarray, k: int, radius: float = 0.05, period: float = 2.0) -> np.ndarray:
    """A target moving on a horizontal circle through ``center`` (m)."""
    phase = 2 * np.pi * k * DT / period
    return center + radius * np.array([np.cos(phase) - 1.0, np.sin(phase), 0.0])


# ---------------------------------------------------------------------- the cases
class Case:
    """A robot, its cbopt composite, the moving targets, and the same tasks for pink:
    ``pink_tasks`` lists ``("frame", name, position_cost, orientation_cost)`` and
    ``("com",)``; ``moving`` maps a task index to the centre of its moving target."""

    def __init__(self, name, robot, composite, movers, pink_tasks, backend=None) -> None:
        self.name, self.robot, self.composite, self.movers = name, robot, composite, movers
        self.pink_tasks = pink_tasks
        settings = cb.HQPSettings() if backend is None else cb.HQPSettings(backend=backend)
        self.hqp = cb.HierarchicalQP(robot, settings)
        self.q = robot.q0.copy()

    def step(self, k: int) -> None:
        """One closed-loop step (what is timed)."""
        for controller, center in self.movers:
            controller.target = circle(center, k)
        v = self.hqp.solve(self.q, self.composite, DT)
        self.q = self.robot.integrate(self.q, v * DT)

    def problems(self, steps: int = STEPS) -> list[cb.TickProblem]:
        """The lexicographic problems of ``steps`` closed-loop ticks (recorded, then the
        tick is run)."""
        recorded = []
        for k in range(steps):
            for controller, center in self.movers:
                controller.target = circle(center, k)
            recorded.append(self.hqp.problem(self.q, self.composite, DT))
            self.step(k)
        return recorded


def panda_case(levels: int, backend: str | None = None, far: bool = False) -> Case:
    panda = robots.load("panda")
    start = panda.frame_placement(panda.q0, "panda_hand")
    offset = [0.5, 0.3, -0.3] if far else [0.05, 0.05, -0.05]
    center = start.translation + np.array(offset)
    pos = cb.FramePosition(panda, "panda_hand", center, gain=4 * RATE if far else RATE)
    ori = cb.FrameOrientation(panda, "panda_hand", start.rotation, gain=RATE)
    posture = cb.Posture(panda, gain=RATE)
    composite = cb.stack((pos, ori), posture) if levels == 2 else cb.stack(pos, ori, posture)
    pink_tasks = {0: ("frame", "panda_hand", 1.0, 1.0, center)}
    name = f"panda {levels} levels" + (" far" if far else "")
    return Case(name, panda, composite, [(pos, center)], pink_tasks, backend)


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


def ubot_torque_problems(steps: int = STEPS) -> list[cb.TickProblem]:
    """The acceleration-level problems of a uBot torque-control loop: both hands to far
    targets at a high gain ◁ posture, effort limits as an inequality level (recorded,
    then the tick is run: ``a`` integrated to ``v`` and ``q``)."""
    ubot = robots.load("ubot")
    hands = [cb.FramePosition(ubot, f"{side}_hand",
                              ubot.frame_position(ubot.q0, f"{side}_hand") + [0.25, 0.0, 0.2],
                              tau=f"{side}_arm", gain=4 * RATE)
             for side in ("left", "right")]  # fmt: skip
    composite = cb.stack(tuple(hands), cb.Posture(ubot, gain=RATE))
    hqp = cb.HierarchicalQP(ubot)
    q, v, recorded = ubot.q0.copy(), np.zeros(ubot.nv), []
    for k in range(steps):
        sensors = cb.SensorSnapshot(k * DT, q, v)
        recorded.append(hqp.problem(sensors, composite, DT, acceleration=True))
        v = v + DT * hqp.solve_acceleration(sensors, composite, DT)
        q = ubot.integrate(q, v * DT)
    return recorded


def backends_on_the_same_problems(cases: dict[str, list[cb.TickProblem]]) -> None:
    """Print, per case and back-end, the time and the failures on the same problems."""
    settings = cb.HQPSettings().solver
    names = [b for b in cb.hqp.backends.available() if b != "numpy"]
    print(f"{'':<24} {'backend':<10} {'µs/problem':>10} {'level QPs':>9} {'failures alone':>14}"
          f" {'with fall-back':>14} {'fall-backs':>10} {'bound viol.':>11}")  # fmt: skip
    for label, problems in cases.items():
        for backend in names:
            solver = cb.hqp.backends.make(backend)  # warm-started through the sequence
            times, qps, failures, violation = [], 0, 0, 0.0
            for levels, lower, upper in problems:
                start = time.perf_counter()
                sol = cb.hqp.solve_lexicographic(levels, lower, upper, backend=solver,
                                                 fallback=(), settings=settings)  # fmt: skip
                times.append(time.perf_counter() - start)
                qps += sol.qp_solves
                failures += not sol.ok
                violation = max(violation, sol.bound_violation)
            chain = cb.hqp.backends.chain(backend)
            rescued = [cb.hqp.solve_lexicographic(levels, lower, upper, backend=chain[0],
                                                  fallback=chain[1:], settings=settings)
                       for levels, lower, upper in problems]  # fmt: skip
            print(f"{label:<24} {backend:<10} {statistics.median(times) * 1e6:10.1f} {qps:9d} "
                  f"{failures:14d} {sum(not s.ok for s in rescued):14d} "
                  f"{sum(sum(s.fallback) for s in rescued):10d} {violation:11.1e}")  # fmt: skip


# ---------------------------------------------------------------------- the IK table
IK_STEPS = 1000  # timed steps per runner (after WARMUP), medians printed


def paired_medians(runners: dict[str, Callable[[int], object]], steps: int) -> dict[str, float]:
    """Median step time (s) of each closed loop, all run step by step in alternation, in
    a new random order every step: the runner after a heavy one finds the caches cold, and
    a fixed cyclic order (even rotated) always puts the same runner after the same one —
    measured, it made cbopt's first runner up to 1.5× slower than an identical second."""
    for k in range(WARMUP):
        for f in runners.values():
            f(k)
    times: dict[str, list[float]] = {name: [] for name in runners}
    order = list(runners.items())
    rng = np.random.default_rng(0)
    for k in range(WARMUP, WARMUP + steps):
        for i in rng.permutation(len(order)):
            name, f = order[i]
            start = time.perf_counter()
            f(k)
            times[name].append(time.perf_counter() - start)
    return {name: statistics.median(values) for name, values in times.items()}


class IKCase:
    """A robot and ``levels`` strict levels of pose-type tasks over a posture, one moving
    target (the first task's frame on a circle), for cbopt; the same tasks weighted for
    pink (``pink_specs``: ``(frame, position_cost, orientation_cost)`` or ``("com",)``);
    ``frames``: what the floor computes (FK and one Jacobian per frame)."""

    def __init__(self, robot_name: str, levels: int, *, barrier: bool = False) -> None:
        robot = robots.load(robot_name)
        self.robot, self.levels, self.barrier = robot, levels, barrier
        if robot_name == "panda":
            hand, elbow = "panda_hand", "panda_link4"
            self.moving_frame = hand
            start = robot.frame_placement(robot.q0, hand)
            pose = cb.FramePose(robot, hand, start, "arm", gain=RATE)
            position = cb.FramePosition(robot, hand, start.translation, "arm", gain=RATE)
            orientation = cb.FrameOrientation(robot, hand, start.rotation, "arm", gain=RATE)
            height = cb.FramePosition(robot, elbow, robot.frame_position(robot.q0, elbow),
                                      "arm", axes="z", gain=RATE)  # fmt: skip
            posture = cb.Posture(robot, tau="arm", gain=RATE)
            stacks = {1: [pose], 2: [pose, posture], 3: [position, orientation, posture],
                      4: [position, orientation, height, posture]}  # fmt: skip
            specs = {1: [(hand, 1.0, 1.0)], 2: [(hand, 1.0, 1.0)], 3: [(hand, 1.0, 1.0)],
                     4: [(hand, 1.0, 1.0), (elbow, [0.0, 0.0, 0.1], 0.0)]}  # fmt: skip
            self.movers = [pose if levels <= 2 else position]
        else:
            feet = []
            for sole in ("left_sole_link", "right_sole_link"):
                T = robot.frame_placement(robot.q0, sole)
                feet.append(cb.FramePose(robot, sole, T, gain=RATE))
            c0 = robot.com(robot.q0) + np.array([0.0, 0.0, -0.03])
            com = cb.CenterOfMass(robot, c0, gain=RATE)
            hand = "gripper_left_base_link"
            self.moving_frame = hand
            reach = cb.FramePose(robot, hand, robot.frame_placement(robot.q0, hand),
                                 "left_arm", gain=RATE)  # fmt: skip
            posture = cb.Posture(robot, gain=RATE)
            both = tuple(feet)
            stacks = {1: [(*feet, reach)], 2: [both, posture], 3: [both, com, posture],
                      4: [both, com, reach, posture]}  # fmt: skip
            sole_specs = [("left_sole_link", 1.0, 1.0), ("right_sole_link", 1.0, 1.0)]
            grip = (hand, 1.0, 1.0)
            specs = {1: [*sole_specs, grip], 2: sole_specs, 3: [*sole_specs, ("com",)],
                     4: [*sole_specs, ("com",), grip]}  # fmt: skip
            self.movers = [reach] if levels in (1, 4) else [com]
        self.composite = cb.stack(*stacks[levels])
        self.pink_specs = specs[levels]
        self.frames = sorted({spec[0] for spec in self.pink_specs if spec[0] != "com"})
        self.name = f"{robot_name} {levels} level{'s' if levels > 1 else ''}" + (
            " + self-collision" if barrier else "")  # fmt: skip

    def target(self, controller: cb.Controller, k: int) -> object:
        """The moving target of ``controller`` at step ``k`` (a circle of 5 cm)."""
        if isinstance(controller, cb.FramePose):
            start = self.robot.frame_placement(self.robot.q0, controller.frame)
            return pin.SE3(start.rotation, circle(start.translation, k))
        if isinstance(controller, cb.CenterOfMass):
            return circle(self.robot.com(self.robot.q0) + np.array([0, 0, -0.03]), k, 0.02)
        return circle(self.robot.frame_position(self.robot.q0, self.moving_frame), k)

    def cbopt_step(self, settings: cb.HQPSettings) -> Callable[[int], None]:
        robot = self.robot
        hqp = cb.HierarchicalQP(robot, settings)
        if self.barrier:
            hqp.add_limit(cb.limits.CollisionAvoidance(robot, self_pairs="model"))
        targets = {c: [self.target(c, k) for k in range(WARMUP + IK_STEPS)] for c in self.movers}
        state = {"q": robot.q0.copy()}

        def step(k: int) -> None:
            for controller, path in targets.items():
                controller.target = path[k]
            v = hqp.solve(state["q"], self.composite, DT)
            state["q"] = robot.integrate(state["q"], v * DT)

        return step

    def pink_step(self, solver: str) -> Callable[[int], None]:
        import pink
        from pink.barriers import SelfCollisionBarrier
        from pink.tasks import ComTask, FrameTask, PostureTask

        robot = self.robot
        extra = {}
        if self.barrier:
            extra = {"collision_model": robot.collision_model,
                     "collision_data": robot.collision_model.createData()}  # fmt: skip
        config = pink.Configuration(robot.model, robot.model.createData(), robot.q0.copy(),
                                    **extra)  # fmt: skip
        gain = RATE * DT
        tasks, movers = [], []
        for spec in self.pink_specs:
            if spec[0] == "com":
                task = ComTask(cost=1.0, gain=gain)
                task.set_target(robot.com(robot.q0) + np.array([0, 0, -0.03]))
                if any(isinstance(c, cb.CenterOfMass) for c in self.movers):
                    movers.append(("com", task))
            else:
                frame, position_cost, orientation_cost = spec
                task = FrameTask(frame, position_cost=position_cost,
                                 orientation_cost=orientation_cost, gain=gain)  # fmt: skip
                task.set_target(robot.frame_placement(robot.q0, frame))
                if frame == self.moving_frame and not any(
                    isinstance(c, cb.CenterOfMass) for c in self.movers
                ):
                    movers.append((frame, task))
            tasks.append(task)
        posture = PostureTask(cost=1e-3, gain=gain)
        posture.set_target(robot.q0)
        tasks.append(posture)
        barriers = []
        if self.barrier:
            pairs = len(robot.collision_model.collisionPairs)
            barriers = [SelfCollisionBarrier(n_collision_pairs=pairs, d_min=0.01)]
        state = {"q": robot.q0.copy()}

        def step(k: int) -> None:
            for which, task in movers:
                if which == "com":
                    task.set_target(circle(robot.com(robot.q0) + np.array([0, 0, -0.03]), k, 0.02))
                else:
                    start = robot.frame_placement(robot.q0, which)
                    task.set_target(pin.SE3(start.rotation, circle(start.translation, k)))
            config.update(state["q"])
            v = pink.solve_ik(config, tasks, DT, solver=solver, barriers=barriers or None,
                              safety_break=False)  # fmt: skip
            state["q"] = pin.integrate(robot.model, state["q"], v * DT)

        return step

    def floor_step(self) -> Callable[[int], None]:
        """FK and the frame Jacobians of the tasks' frames (and the CoM Jacobian)."""
        model = self.robot.model
        data = model.createData()
        ids = [model.getFrameId(f) for f in self.frames]
        com = any(spec[0] == "com" for spec in self.pink_specs)
        q = self.robot.q0.copy()

        def step(k: int) -> None:
            pin.computeJointJacobians(model, data, q)
            pin.updateFramePlacements(model, data)
            for i in ids:
                pin.getFrameJacobian(model, data, i, pin.LOCAL_WORLD_ALIGNED)
            if com:
                pin.jacobianCenterOfMass(model, data, q, False)

        return step


def ik_table() -> dict[str, dict[str, float]]:
    """µs per closed-loop control step (targets, task build, solve, integration), medians
    of IK_STEPS interleaved steps, per case: cbopt's cascade with each back-end and DAQP's
    hierarchy, pink's solve_ik with each solver, and the FK + Jacobian floor; ratios to
    pink's fastest solver. Returns the medians (µs) per case and runner."""
    import qpsolvers

    backends = [b for b in cb.hqp.backends.available() if b != "numpy"]
    pink_solvers = [s for s in ("daqp", "proxqp", "osqp", "quadprog")
                    if s in qpsolvers.available_solvers]  # fmt: skip
    specs = [(robot, levels, False) for robot in ("panda", "talos") for levels in (1, 2, 3, 4)]
    specs += [("panda", 2, True)]
    print(f"control steps, µs (medians of {IK_STEPS} interleaved steps); ratio = / pink's fastest")
    table = {}
    for robot, levels, barrier in specs:
        case = IKCase(robot, levels, barrier=barrier)
        settings = {f"cbopt {b}": cb.HQPSettings(backend=b) for b in backends}
        settings["cbopt daqp-hierarchy"] = cb.HQPSettings(hierarchy="daqp")
        runners: dict[str, Callable[[int], object]] = {
            # each its own robot and controllers: no shared Pinocchio data between loops
            name: IKCase(robot, levels, barrier=barrier).cbopt_step(s)
            for name, s in settings.items()
        }
        for solver in pink_solvers:
            runners[f"pink {solver}"] = case.pink_step(solver)
        runners["floor (FK + J)"] = case.floor_step()
        medians = paired_medians(runners, IK_STEPS)
        fastest_pink = _fastest(medians, "pink")
        cells = "  ".join(f"{name} {t * 1e6:7.1f} ({t / fastest_pink:4.2f}×)"
                          for name, t in medians.items())  # fmt: skip
        print(f"{case.name:<26} {cells}")
        table[case.name] = {name: t * 1e6 for name, t in medians.items()}
    return table


_CELL = re.compile(r"(cbopt [\w-]+|pink \w+|floor \(FK \+ J\)) +([\d.]+) \(")


def baseline_ik_table(ref: str) -> dict[str, dict[str, float]]:
    """The IK table of the cbopt of git revision ``ref``: this file's :func:`ik_table` run
    in a subprocess on that revision's library (the same harness, only the library
    differs; each row interleaves that cbopt with pink, so its ratios to pink compare
    with this run's), parsed from what it prints."""
    here = pathlib.Path(__file__).resolve()
    with tempfile.TemporaryDirectory() as tmp:
        archive = subprocess.run(["git", "-C", str(here.parent.parent), "archive", ref],
                                 check=True, capture_output=True).stdout  # fmt: skip
        subprocess.run(["tar", "-x", "-C", tmp], input=archive, check=True)
        shutil.copy(here, pathlib.Path(tmp, "benchmarks", here.name))
        code = ("import sys, warnings, logging; sys.path.insert(0, 'benchmarks'); "
                "warnings.simplefilter('ignore'); logging.getLogger().setLevel(logging.ERROR); "
                "import hqp_vs_pink; hqp_vs_pink.ik_table()")  # fmt: skip
        env = {**os.environ, "PYTHONPATH": tmp}
        out = subprocess.run([sys.executable, "-c", code], cwd=tmp, env=env, check=True,
                             capture_output=True, text=True).stdout  # fmt: skip
    print(f"before ({ref}):")
    print(out, end="")
    table = {}
    for line in out.splitlines():
        cells = _CELL.findall(line)
        if cells:
            table[line[:26].strip()] = {name: float(t) for name, t in cells}
    return table


def _fastest(times: dict[str, float], prefix: str) -> float:
    return min(t for name, t in times.items() if name.startswith(prefix))


def before_after(before: dict[str, dict[str, float]], after: dict[str, dict[str, float]]) -> None:
    """Per case: cbopt's default (cascade, DAQP back-end) and its fastest runner, each as a
    ratio to pink's fastest solver of the same run, before → after."""
    print(f"\n{'case':<27} {'default / pink':>16}  {'fastest cbopt / pink':>22}")
    for case, now in after.items():
        if case not in before:
            continue
        picks = (lambda t: t["cbopt daqp"], lambda t: _fastest(t, "cbopt"))
        cells = [" → ".join(f"{pick(t) / _fastest(t, 'pink'):4.2f}×" for t in (before[case], now))
                 for pick in picks]  # fmt: skip
        print(f"{case:<27} {cells[0]:>16}  {cells[1]:>22}")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--before", metavar="REF",
                        help="also run the IK table of git revision REF and print ratios "
                             "before → after")  # fmt: skip
    parser.add_argument("--ik-only", action="store_true", help="the IK table(s) only")
    args = parser.parse_args()
    warnings.simplefilter("ignore")  # qpsolvers' sparse-conversion notices for OSQP
    logging.getLogger().setLevel(logging.ERROR)  # pink's notices of q a hair past a limit
    before = baseline_ik_table(args.before) if args.before else None
    after = ik_table()
    if before is not None:
        before_after(before, after)
    if args.ik_only:
        return
    print()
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
    print(
        f"cbopt back-ends on the same problems ({STEPS} closed-loop ticks each; the "
        f"default is {cb.hqp.DEFAULT_BACKEND!r}):"
    )
    recorded = {case.name: case.problems() for case in
                [panda_case(3), panda_case(3, far=True), ubot_case(), talos_case()]}  # fmt: skip
    recorded["ubot torque (accel.)"] = ubot_torque_problems()
    backends_on_the_same_problems(recorded)


if __name__ == "__main__":
    main()

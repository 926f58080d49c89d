"""Simulator speed on the uBot box scene (dt = 1 ms, the joint tracker in the loop), beside
a loop of bare ``pinocchio.aba`` calls on the same model (the floor of any simulator built
on it) and beside MuJoCo running the same scene (:mod:`_mujoco_ubot`: the project's URDF
through MuJoCo's URDF compiler, the same world, dt, μ and soft fingers) driven by the same
tracker: µs per step, real-time factor, the ratio of a step to one ABA and to MuJoCo's.

Cases: the box resting on the table, hands free — asleep (the default: nothing moves near
it, so its contacts are not solved) and with sleeping off (4 box–table contacts solved
every step) —, the box grasped and held up by the two ball hands (2 hand–box contacts;
soft fingers, the default, and plain point contacts: the cost of the torsional-friction
passes; and ``torsion_warm_start``, an opt-in that changes the trajectory: one pass while
the contacts persist, started from the last step's torsional impulses), and the whole
scripted box task (approach, squeeze, lift, put back, release; also with the warm start).
Every case runs cbopt and MuJoCo in turn, ``--repeat`` times, and reports medians (a
shared machine's slow spells fall on both alike). MuJoCo's time is given twice: its whole
loop (the same Python tracker, Pinocchio's RNEA, plus ``mj_step``) — the like-for-like
figure — and ``mj_step`` alone. Then the box height of the whole task in each simulator:
does MuJoCo lift the box with the same control law too?

Each loop is timed step by step (the wall clock at each call of the controller): the
rounds replay the same steps (both simulators are deterministic from the same start), so
a case's time is the mean over its steps of each step's least time over the rounds — what
other work on a shared machine takes from a step (a preemption, a busy spell) falls out,
as the median of whole-run times cannot do on a machine loaded 2–7 on 2 cores; ``mj_step``
alone is timed by the wall clock around each call (median over the rounds).
``--compare REV`` then times the cbopt cases of revision ``REV`` (a temporary git
worktree) and of this tree in alternating processes and prints both and their ratio (the
before/after of a change).

``--breakdown`` then times each compiled call (Pinocchio, coal, DAQP) inside a held-box
run and the whole task (:mod:`_sim_breakdown`): their sum is the floor of a step made of
those calls, the rest is Python.

Aims of issue 16 (one core): the whole task ≥ 20× real time, a held box ≤ 60 µs/step.
Run: ``python benchmarks/sim_speed.py [--quick] [--repeat N] [--compare REV]
[--breakdown]`` (MuJoCo is the ``bench`` extra; without it the MuJoCo columns are left
out).
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

for _name in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_name, "1")  # one core (before numpy is imported)

import numpy as np  # noqa: E402
import pinocchio as pin  # noqa: E402
from _timing import best_time  # noqa: E402  # benchmarks/ is on sys.path as a script

import robots  # noqa: E402
from cbopt.sim import ContactSettings, JointTracker, Simulator  # noqa: E402
from cbopt.sim.scripted import box_task_script  # noqa: E402
from cbopt.world import World  # noqa: E402

try:
    from _mujoco_ubot import MujocoScene
except ImportError:  # the bench extra is not installed
    MujocoScene = None  # type: ignore[assignment, misc]


CLOCK = time.perf_counter
THREADS = {v: "1" for v in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS")}
ROOT = Path(__file__).resolve().parent.parent
#: Rounds per process in ``--compare`` (each step's least time over them, see the docstring).
ROUNDS = 3


class _Stopwatch:
    """A controller that times the loop around it: the wall clock at each of its calls,
    so that ``steps()`` are the durations of the loop's steps (sensors, controller,
    recording and the simulator's step)."""

    def __init__(self, controller, n: int) -> None:
        self.controller, self.stamps, self.k = controller, np.empty(n + 1), 0

    def __call__(self, t, sensors):
        self.stamps[self.k] = CLOCK()
        self.k += 1
        return self.controller(t, sensors)

    def steps(self) -> np.ndarray:
        self.stamps[self.k] = CLOCK()
        return np.diff(self.stamps[: self.k + 1])


def per_step(rounds: list[np.ndarray]) -> float:
    """Seconds per step: the mean over the steps of each step's least time over the rounds
    (the rounds replay the same steps)."""
    return float(np.min(np.stack(rounds), axis=0).mean())


def _cbopt(sim: Simulator, controller, duration: float, prepare) -> tuple[np.ndarray, np.ndarray]:
    """The time of each step of one run of ``duration`` s after ``prepare()``, and the box
    height after each step."""
    prepare()
    watch = _Stopwatch(controller, round(duration / sim.dt))
    traj = sim.run(watch, duration)
    z = np.append(traj.box_pose[1:, 2], sim.box_pose.translation[2])
    return watch.steps(), z


def _mujoco(scene, controller, duration: float, prepare) -> tuple[np.ndarray, float, np.ndarray]:
    """The time of each step of the whole loop, wall time per step of ``mj_step`` alone,
    box height."""
    prepare()
    watch = _Stopwatch(controller, round(duration / scene.dt))
    z, stepping = scene.run(watch, duration)
    return watch.steps(), stepping / z.size, z


def _side(tree: Path, repeat: int, quick: bool) -> dict[str, list[float]]:
    """One process importing ``tree``'s cbopt: its cbopt cases as JSON (``--json``)."""
    env = {**os.environ, **THREADS, "PYTHONPATH": str(tree)}
    command = [sys.executable, __file__, "--json", "--repeat", str(repeat)]
    out = subprocess.run(command + (["--quick"] if quick else []), env=env, check=True,
                         capture_output=True, text=True).stdout  # fmt: skip
    return json.loads(out.strip().splitlines()[-1])


def compare(revision: str, repeat: int, quick: bool) -> None:
    """This tree's cbopt against ``revision``'s on the same cases, one process per side
    and round, interleaved: medians of the µs per step and the ratio this/revision."""
    with tempfile.TemporaryDirectory() as tmp:
        old = Path(tmp) / "old"
        subprocess.run(["git", "-C", str(ROOT), "worktree", "add", "--detach", str(old),
                        revision], check=True, capture_output=True)  # fmt: skip
        try:
            runs: dict[str, list[dict[str, list[float]]]] = {"this": [], revision: []}
            for _ in range(repeat):
                runs["this"].append(_side(ROOT, ROUNDS, quick))
                runs[revision].append(_side(old, ROUNDS, quick))
        finally:
            subprocess.run(["git", "-C", str(ROOT), "worktree", "remove", "--force", str(old)],
                           check=False, capture_output=True)  # fmt: skip
    print(f"\ncbopt, µs per step: medians over {repeat} alternating processes per side of "
          f"each process's per-step least time over {ROUNDS} rounds; this tree vs "
          f"{revision}")  # fmt: skip
    print(f"{'case':<24}  {'this':>8}  {revision:>8}  ratio  × real time (this ← then)")
    for case in runs["this"][0]:
        new = statistics.median(min(r[case]) for r in runs["this"])
        if case not in runs[revision][0]:  # a case that revision cannot run
            print(f"{case:<24}  {new * 1e6:8.1f}  {'—':>8}")
            continue
        before = statistics.median(min(r[case]) for r in runs[revision])
        print(f"{case:<24}  {new * 1e6:8.1f}  {before * 1e6:8.1f}  {new / before:5.2f}×  "
              f"{1e-3 / new:6.1f} ← {1e-3 / before:5.1f}")  # fmt: skip


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--quick", action="store_true", help="short runs (for a smoke test)")
    parser.add_argument("--repeat", type=int, default=5, help="rounds per case (median)")
    parser.add_argument(
        "--json", action="store_true", help="the cbopt cases only, as JSON (what --compare reads)"
    )
    parser.add_argument(
        "--compare", metavar="REV", help="also time the cbopt cases of revision REV, interleaved"
    )
    parser.add_argument(
        "--breakdown", action="store_true", help="also time each compiled call inside a step"
    )
    args = parser.parse_args()
    duration, repeat = (0.1, 1) if args.quick else (0.25, args.repeat)
    ubot = robots.load("ubot")
    world = World.ubot_box_task()
    sim = Simulator(ubot, world, dt=1e-3)
    dt = sim.dt
    script = box_task_script(ubot, world)
    scene = None if MujocoScene is None or args.json else MujocoScene(ubot, world, dt)

    # the floor: bare ABA on the simulator's own model (robot + free box)
    model = sim.full_model
    data = model.createData()
    q = np.concatenate([ubot.q0, pin.SE3ToXYZQUAT(world.box.pose)])
    v, tau = np.zeros(model.nv), np.zeros(model.nv)
    t_aba = best_time(lambda: pin.aba(model, data, q, v, tau), number=2000)

    hold = JointTracker(ubot)
    tracker = script.tracker(ubot)
    task = script.reference.duration
    lift = script.phases["lift"]
    held = JointTracker(ubot, kp=script.kp, joints="arms",
                        reference=script.postures["lift"][ubot.q_indices("arms")])  # fmt: skip
    sim.run(tracker, lift)  # squeeze and lift, not timed
    lifted = (sim.q, sim.v, sim.box_pose, sim.box_velocity)
    mj_reset = mj_grasp = None
    if scene is not None:
        scene.reset()
        scene.run(tracker, lift)
        mj_lifted = scene.snapshot()
        mj_reset = scene.reset

        def mj_grasp() -> None:
            scene.restore(mj_lifted)

    awake = Simulator(ubot, world, contact=ContactSettings(sleep=False))
    point = Simulator(ubot, world, contact=ContactSettings(torsional_friction=0.0))
    # the torsion started from the last step's (where this cbopt has it: --compare runs
    # this file on older trees too)
    warm = None
    if "torsion_warm_start" in ContactSettings.__dataclass_fields__:
        warm = Simulator(ubot, world, contact=ContactSettings(torsion_warm_start=True))

    def settle(simulator: Simulator) -> None:
        simulator.reset()
        simulator.run(hold, 0.3)  # long enough to fall asleep

    def grasp(simulator: Simulator) -> None:
        simulator.set_state(lifted[0], lifted[1], box_pose=lifted[2], box_velocity=lifted[3])

    # case: (cbopt simulator, controller, duration, prepare, MuJoCo's prepare or None)
    cases = {
        "box resting (asleep)": (sim, hold, duration, lambda: settle(sim), mj_reset),
        "box resting (sleep off)": (awake, hold, duration, lambda: settle(awake), None),
        "box grasped (held up)": (sim, held, duration, lambda: grasp(sim), mj_grasp),
        "  … point contacts": (point, held, duration, lambda: grasp(point), None),
        "whole box task": (sim, tracker, 0.5 if args.quick else task, sim.reset, mj_reset),
    }
    if warm is not None:
        cases["  … torsion warm start"] = (warm, held, duration, lambda: grasp(warm), None)
        cases["whole, torsion warm"] = (warm, tracker, cases["whole box task"][2], warm.reset,
                                       None)  # fmt: skip
    ours: dict[str, list[np.ndarray]] = {name: [] for name in cases}
    theirs: dict[str, list[tuple[np.ndarray, float]]] = {name: [] for name in cases}
    heights: dict[str, tuple[np.ndarray, np.ndarray | None]] = {}
    for _ in range(repeat):
        for name, (simulator, controller, length, prepare, mj_prepare) in cases.items():
            elapsed, z = _cbopt(simulator, controller, length, prepare)
            ours[name].append(elapsed)
            z_mj = None
            if mj_prepare:
                loop, stepping, z_mj = _mujoco(scene, controller, length, mj_prepare)
                theirs[name].append((loop, stepping))
            heights[name] = (z, z_mj)
    if args.json:
        print(json.dumps({name: [per_step(rounds)] for name, rounds in ours.items()}))
        return

    print(f"uBot box scene, dt = {dt * 1e3:g} ms, one thread; bare pinocchio.aba on the "
          f"same model: {t_aba * 1e6:.2f} µs/call; {repeat} interleaved rounds, each "
          "step's least time over them")  # fmt: skip
    header = f"{'case':<24}  {'µs/step':>8}  {'× real time':>11}  {'step/aba':>8}"
    if scene is not None:
        header += f"  {'MuJoCo loop':>11}  {'mj_step':>7}  {'cbopt/MuJoCo loop':>17}  "
        header += f"{'cbopt/mj_step':>13}"
    print(header)
    for name in cases:
        t_ours = per_step(ours[name])
        row = f"{name:<24}  {t_ours * 1e6:8.1f}  {dt / t_ours:11.1f}  {t_ours / t_aba:7.1f}×"
        if theirs[name]:
            loop = per_step([t for t, _ in theirs[name]])
            step = statistics.median(s for _, s in theirs[name])
            row += f"  {loop * 1e6:9.1f}µs  {step * 1e6:5.1f}µs  {t_ours / loop:16.1f}×"
            row += f"  {t_ours / step:12.1f}×"
        print(row)

    if hasattr(Simulator, "copy"):  # batched short runs: a new simulator or a copy per run
        from cbopt.tasks import panda

        held_step = per_step(ours["box grasped (held up)"])
        arm = robots.load("panda")
        print("\nbatched short runs: build a Simulator per run, or copy one")
        for label, make in (("uBot box scene", lambda: Simulator(ubot, world)),
                            ("Panda pick-and-place (meshes)",
                             lambda: Simulator(arm, panda.pick_place_world()))):  # fmt: skip
            built = best_time(make, number=5, repeat=5)
            copied = best_time(make().copy, number=5, repeat=5)
            print(f"  {label}: new {built * 1e3:.2f} ms, copy() {copied * 1e3:.2f} ms "
                  f"({built / copied:.1f}× less); saved per 0.5 s run "
                  f"{(built - copied) / (500 * held_step):.1%} of a held-box run")  # fmt: skip

    z_ours, z_mj = heights["whole box task"]
    if z_mj is not None:
        z0 = world.box.pose.translation[2]
        print(f"\nbox height above its start (mm) in the whole task, same tracker "
              f"(lift target {script.lift * 1e3:.0f} mm):")  # fmt: skip
        print(f"{'at':<10}  {'t (s)':>6}  {'cbopt':>7}  {'MuJoCo':>7}")
        n = min(z_ours.size, z_mj.size)
        for phase, t in script.phases.items():
            k = round(t / dt) - 1
            if 0 <= k < n:
                print(f"{phase:<10}  {t:6.2f}  {(z_ours[k] - z0) * 1e3:7.1f}  "
                      f"{(z_mj[k] - z0) * 1e3:7.1f}")  # fmt: skip
        print(f"{'highest':<10}  {'':>6}  {(z_ours[:n].max() - z0) * 1e3:7.1f}  "
              f"{(z_mj[:n].max() - z0) * 1e3:7.1f}")  # fmt: skip
        z_held, z_held_mj = heights["box grasped (held up)"]
        if z_held_mj is not None:
            print(f"held up for {z_held.size * dt:g} s: the box moves by "
                  f"{(z_held[-1] - z_held[0]) * 1e3:+.2f} mm (cbopt), "
                  f"{(z_held_mj[-1] - z_held_mj[0]) * 1e3:+.2f} mm (MuJoCo)")  # fmt: skip
    if args.breakdown:
        from _sim_breakdown import breakdown

        def run_case(name: str) -> int:
            simulator, controller, length, prepare, _ = cases[name]
            prepare()
            return simulator.run(controller, length).n_steps

        breakdown({name: (lambda name=name: run_case(name))
                   for name in ("box grasped (held up)", "whole box task")})  # fmt: skip
    if args.compare:
        compare(args.compare, repeat, args.quick)


if __name__ == "__main__":
    main()

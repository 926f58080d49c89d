"""Wall time of each stage of the pipelines, and how the execution layer changed them.

Stages of the uBot box pick-up: Q-learning on the recorded transition model, the CB
demonstration in the simulator, the DMP fit (and rollout), the DMP execution in the
simulator; then the simulated completion times of the task by the DMP and by the CB program
(the DMP does not wait for each convergence). The Panda pick-and-place's stages beside
them: Q-learning, the CB demonstration, the DMP fit, its execution and a monitored run
with an obstacle in the reach's way (detected, reversed, blocked).

``--compare REV`` (default: the last commit before :mod:`cbopt.execution`, when this is a
git checkout that has it) runs the same uBot stages, interleaved and repeated, in this
tree and in a temporary worktree of ``REV`` (each side its own process, BLAS pinned to
one thread on both), and prints the median CPU time of each stage
(``time.process_time``: what another process on this shared machine takes from a stage's
wall time does not count) and the ratio this/REV — no stage may be more than 5 % slower.
The baseline's stages are that revision's own ``pipeline.py --stages`` when it has one
(the same stages on the same API), else :data:`BASELINE_STAGES`, the same work on the API of
:data:`BASELINE`. The stages that simulate also print their real-time factor (simulated s
per CPU s).

Run: ``python benchmarks/pipeline.py [--compare REV] [--repeat N]``; ``--stages`` prints one
run's stage times as JSON (what ``--compare`` reads from each side).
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

ROOT = Path(__file__).resolve().parent.parent
#: The last commit before the execution layer (cbopt.execution) and the library/problem move.
BASELINE = "ab53258"
STAGES = (
    "learning (Q-learning on the model)",
    "CB demonstration (simulated)",
    "DMP fit + rollout",
    "DMP execution (simulated)",
)
#: The simulated time of the stages that simulate (for their real-time factors).
SIMULATED = {STAGES[1]: "CB demonstration (simulated s)", STAGES[3]: "DMP execution (simulated s)"}
#: The uBot stages on the API of :data:`BASELINE` (run in its worktree, printing JSON).
BASELINE_STAGES = """
import json, time
import robots
from cbopt.sim import Simulator
from cbopt.world import World
from problems import ubot_box_pickup as pipeline
from problems._box_task import BoxTask

robot, world = robots.load("ubot"), World.ubot_box_task()
cpu = {}
start = time.process_time()
actions, _, _ = pipeline.learn(pipeline.LEARNING, progress=False)
cpu[STAGES[0]] = time.process_time() - start
start = time.process_time()
demo = BoxTask(robot, world).program(actions).run(Simulator(robot, world))
cpu[STAGES[1]] = time.process_time() - start
start = time.process_time()
dmp, _, _ = pipeline.fit_dmp(robot, demo)
rollout = dmp.rollout(dt=1e-3)
cpu[STAGES[2]] = time.process_time() - start
start = time.process_time()
pipeline.execute(BoxTask(robot, world), Simulator(robot, world), rollout)
cpu[STAGES[3]] = time.process_time() - start
print(json.dumps(cpu))
"""
#: One thread for BLAS on both sides of a comparison.
THREADS = {v: "1" for v in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS")}


def ubot_stages(clock=time.perf_counter) -> dict[str, float]:
    """The uBot pipeline's stages on this tree (seconds of ``clock``), plus the simulated
    completion times of the task."""
    import robots
    from cbopt.dmp import DMP
    from cbopt.execution import execute_trajectory, retime, run_program
    from cbopt.sim import Simulator
    from cbopt.tasks import box
    from cbopt.world import World
    from problems import ubot_box_pickup as pipeline

    robot, world = robots.load("ubot"), World.ubot_box_task()
    stamps: dict[str, float] = {}
    start = clock()
    actions, _, _ = pipeline.learn(box.LEARNING, progress=False)
    stamps[STAGES[0]] = clock() - start
    start = clock()
    demo = run_program(box.BoxTask(robot, world).program(actions), Simulator(robot, world))
    stamps[STAGES[1]] = clock() - start
    start = clock()
    shown = retime(demo, robot, "arms").trajectory
    rollout = DMP(shown.n_dof, n_basis=pipeline.N_BASIS).fit(shown).rollout(dt=1e-3)
    stamps[STAGES[2]] = clock() - start
    start = clock()
    run = execute_trajectory(Simulator(robot, world), rollout, "arms",
                             convergence=box.CONVERGENCE)  # fmt: skip
    stamps[STAGES[3]] = clock() - start
    stamps["completion CB (simulated s)"] = box.completion_time(demo.trajectory, world)
    stamps["completion DMP (simulated s)"] = box.completion_time(run.trajectory, world)
    stamps[SIMULATED[STAGES[1]]] = demo.trajectory.duration
    stamps[SIMULATED[STAGES[3]]] = run.trajectory.duration
    return stamps


def panda_stages(clock=time.perf_counter) -> dict[str, float]:
    """The Panda pipeline's stages (seconds of ``clock``) and simulated durations."""
    import robots
    from cbopt.cb.learning import TableEnvironment, learn_program
    from cbopt.dmp import DMP, ErrorMonitor, Supervisor
    from cbopt.execution import DMPReference, follow, retime, run_program, run_supervised
    from cbopt.sim import Simulator
    from cbopt.tasks import panda
    from problems import panda_pick_place as script

    robot, world = robots.load("panda"), panda.pick_place_world()
    gains = panda.DRIVER.gains(robot)
    stamps: dict[str, float] = {}
    start = clock()
    actions, _, _ = learn_program(TableEnvironment(script.load_table()), panda.LEARNING,
                                  progress=False)  # fmt: skip
    stamps["learning (Q-learning on the model)"] = clock() - start
    start = clock()
    demo = run_program(panda.PickPlace(robot, world).program(actions), Simulator(robot, world))
    stamps["CB demonstration (simulated)"] = clock() - start
    start = clock()
    shown = retime(demo, robot, "all").trajectory
    dmp = DMP(robot.nq, n_basis=script.N_BASIS).fit(shown)
    stamps["DMP fit"] = clock() - start
    start = clock()
    run = follow(Simulator(robot, world), DMPReference(dmp.start(), script.DT), kp=gains,
                 settle=0.5, max_duration=dmp.tau + 1.0)  # fmt: skip
    stamps["DMP execution (simulated)"] = clock() - start
    start = clock()
    monitor = ErrorMonitor(200, 0.1, tolerance=1e-4)
    supervisor = Supervisor(dmp, monitor, script.REVERSAL, dt=script.DT)
    blocked = run_supervised(supervisor, Simulator(robot, world.with_obstacles([script.BALL])),
                             joints="all", kp=gains)  # fmt: skip
    stamps["monitored run, ball in the way (simulated)"] = clock() - start
    stamps["CB demonstration (simulated s)"] = demo.trajectory.duration
    stamps["DMP execution (simulated s)"] = run.trajectory.duration
    stamps["monitored run (simulated s)"] = blocked.trajectory.duration
    return stamps


def _side(tree: Path, code: list[str]) -> dict[str, float]:
    """One run of the stages in ``tree`` (a subprocess importing that tree's code)."""
    env = {**os.environ, **THREADS, "PYTHONPATH": str(tree)}
    out = subprocess.run([sys.executable, *code], cwd=tree, env=env, check=True,
                         capture_output=True, text=True).stdout  # fmt: skip
    return json.loads(out.strip().splitlines()[-1])


def compare(revision: str, repeat: int) -> None:
    """Interleaved runs of this tree and of ``revision``; medians and ratios per stage."""
    with tempfile.TemporaryDirectory() as tmp:
        old = Path(tmp) / "old"
        subprocess.run(["git", "-C", str(ROOT), "worktree", "add", "--detach", str(old),
                        revision], check=True, capture_output=True)  # fmt: skip
        try:
            runs: dict[str, list[dict[str, float]]] = {"this": [], revision: []}
            this = [str(ROOT / "benchmarks" / "pipeline.py"), "--stages"]
            script = old / "benchmarks" / "pipeline.py"
            same_api = script.exists() and "def ubot_stages" in script.read_text()
            baseline = ([str(script), "--stages"] if same_api
                        else ["-c", f"STAGES = {STAGES!r}\n{BASELINE_STAGES}"])  # fmt: skip
            for _ in range(repeat):
                runs["this"].append(_side(ROOT, this))
                runs[revision].append(_side(old, baseline))
        finally:
            subprocess.run(["git", "-C", str(ROOT), "worktree", "remove", "--force", str(old)],
                           check=False, capture_output=True)  # fmt: skip
    width = max(len(s) for s in STAGES)
    print(f"uBot stages, CPU s, medians of {repeat} interleaved runs: this tree vs {revision}"
          " (× real time: simulated s / CPU s)")  # fmt: skip
    print(f"{'stage':<{width}}  {'this':>8}  {revision:>8}  ratio  {'× real time':>15}")
    for stage in STAGES:
        new = statistics.median(r[stage] for r in runs["this"])
        before = statistics.median(r[stage] for r in runs[revision])
        flag = "" if new <= 1.05 * before else "  SLOWER by more than 5 %"
        simulated = SIMULATED.get(stage)
        factor = ""
        if simulated is not None:  # this tree's; the revision's too when it reports them
            factor = f"{statistics.median(r[simulated] for r in runs['this']) / new:6.2f}"
            if simulated in runs[revision][0]:
                then_s = statistics.median(r[simulated] for r in runs[revision])
                factor += f" ← {then_s / before:5.2f}"
        print(f"{stage:<{width}}  {new:8.3f}  {before:8.3f}  {new / before:5.2f}×  "
              f"{factor:>15}{flag}")  # fmt: skip


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--stages", action="store_true", help="one run's stages as JSON")
    parser.add_argument("--compare", default=BASELINE, help="the revision to compare with")
    parser.add_argument("--repeat", type=int, default=3, help="interleaved runs per side")
    args = parser.parse_args(argv)
    if args.stages:
        print(json.dumps(ubot_stages(time.process_time)))
        return
    stamps = ubot_stages()
    width = max(len(k) for k in stamps)
    print("uBot box pick-up, one run:")
    for stage, seconds in stamps.items():
        simulated = SIMULATED.get(stage)
        factor = "" if simulated is None else f"  ({stamps[simulated] / seconds:.2f}× real time)"
        print(f"  {stage:<{width}}  {seconds:8.3f}{factor}")
    ratio = stamps["completion DMP (simulated s)"] / stamps["completion CB (simulated s)"]
    print(f"  task completion, simulated time: DMP/CB {ratio:.2f}×")
    stamps = panda_stages()
    width = max(len(k) for k in stamps)
    print("Panda pick-and-place, one run:")
    for stage, seconds in stamps.items():
        print(f"  {stage:<{width}}  {seconds:8.3f}")
    known = subprocess.run(["git", "-C", str(ROOT), "cat-file", "-e", f"{args.compare}^{{commit}}"],
                           capture_output=True).returncode == 0  # fmt: skip
    if known:
        compare(args.compare, args.repeat)
    else:
        print(f"(no comparison: {args.compare} is not a commit of this checkout)")


if __name__ == "__main__":
    main()

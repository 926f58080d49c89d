"""Wall time of each stage of the uBot box pick-up pipeline, and DMP / CB execution time.

Stages: Q-learning on the cached transition model, the CB demonstration in the simulator,
the DMP fit, the DMP execution in the simulator. The ratio of interest is the simulated
completion time of the task by the DMP over that of the CB program (the DMP does not wait
for each convergence), and the same for wall time. Run: ``python benchmarks/pipeline.py``.
"""

from __future__ import annotations

import time

import robots
from cbopt.dmp import DMP
from cbopt.execution import execute_trajectory, retime, run_program
from cbopt.sim import Simulator
from cbopt.tasks import box
from cbopt.world import World
from problems import ubot_box_pickup as pipeline


def main() -> None:
    robot = robots.load("ubot")
    world = World.ubot_box_task()
    task = box.BoxTask(robot, world)
    stamps = {}

    start = time.perf_counter()
    actions, _, _ = pipeline.learn(box.LEARNING, progress=False)
    stamps["learning (Q-learning on the model)"] = time.perf_counter() - start

    start = time.perf_counter()
    demo = run_program(task.program(actions), Simulator(robot, world))
    stamps["CB demonstration (simulated)"] = time.perf_counter() - start

    start = time.perf_counter()
    shown = retime(demo, robot, "arms").trajectory
    dmp = DMP(shown.n_dof, n_basis=pipeline.N_BASIS).fit(shown)
    rollout = dmp.rollout(dt=1e-3)
    stamps["DMP fit + rollout"] = time.perf_counter() - start

    start = time.perf_counter()
    run = execute_trajectory(Simulator(robot, world), rollout, "arms", convergence=box.CONVERGENCE)
    stamps["DMP execution (simulated)"] = time.perf_counter() - start

    width = max(len(k) for k in stamps)
    for stage, seconds in stamps.items():
        print(f"{stage:<{width}}  {seconds:8.3f} s")
    cb_time = box.completion_time(demo.trajectory, world)
    dmp_time = box.completion_time(run.trajectory, world)
    print(
        f"task completion (simulated time): CB {cb_time:.2f} s, DMP {dmp_time:.2f} s, "
        f"ratio DMP/CB {dmp_time / cb_time:.2f}×"
    )
    wall = stamps["DMP execution (simulated)"] / stamps["CB demonstration (simulated)"]
    print(f"execution wall time ratio DMP/CB {wall:.2f}×")


if __name__ == "__main__":
    main()

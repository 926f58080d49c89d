"""Simulator speed on the uBot box scene (dt = 1 ms, the joint tracker running), beside a
loop of bare ``pinocchio.aba`` calls on the same model (the floor of any simulator built
on it): steps per second, real-time factor, and the ratio of a simulator step to one ABA.

Cases: the box resting on the table, hands free — asleep (the default: nothing moves near
it, so its contacts are not solved) and with sleeping off (4 box–table contacts solved
every step) —, the box grasped and held up by the two ball hands (2 hand–box contacts;
soft fingers, the default, and plain point contacts: the cost of the torsional-friction
passes), and the whole scripted box task (approach, squeeze, lift, put back, release).
Aim: ≥ 10× real time on one core.
Run: ``python benchmarks/sim_speed.py [--quick]``.
"""

from __future__ import annotations

import argparse
import time

import numpy as np
import pinocchio as pin
from _timing import best_time  # benchmarks/ is on sys.path when run as a script

import robots
from cbopt.sim import ContactSettings, JointTracker, Simulator
from cbopt.sim.scripted import box_task_script
from cbopt.world import World


def _time_run(sim: Simulator, controller, duration: float, repeat: int, prepare) -> float:
    """Best wall time per step over ``repeat`` runs of ``duration`` s after ``prepare()``."""
    best = np.inf
    for _ in range(repeat):
        prepare()
        start = time.perf_counter()
        traj = sim.run(controller, duration)
        best = min(best, (time.perf_counter() - start) / traj.n_steps)
    return best


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--quick", action="store_true", help="short runs (for a smoke test)")
    args = parser.parse_args()
    # many short runs, best of them: the least disturbed by other work on a shared machine
    duration, repeat = (0.2, 1) if args.quick else (0.25, 20)
    ubot = robots.load("ubot")
    world = World.ubot_box_task()
    sim = Simulator(ubot, world, dt=1e-3)
    script = box_task_script(ubot, world)

    # the floor: bare ABA on the simulator's own model (robot + free box)
    model = sim.full_model
    data = model.createData()
    q = np.concatenate([ubot.q0, pin.SE3ToXYZQUAT(world.box.pose)])
    v, tau = np.zeros(model.nv), np.zeros(model.nv)
    t_aba = best_time(lambda: pin.aba(model, data, q, v, tau), number=2000)

    rows = []
    hold = JointTracker(ubot)
    awake = Simulator(ubot, world, contact=ContactSettings(sleep=False))
    for label, simulator in (("box resting (asleep)", sim), ("box resting (sleep off)", awake)):

        def settle(simulator=simulator):
            simulator.reset()
            simulator.run(hold, 0.3)  # long enough to fall asleep

        rows.append((label, _time_run(simulator, hold, duration, repeat, settle)))

    tracker = script.tracker(ubot)
    sim.reset()
    sim.run(tracker, script.phases["lift"])  # squeeze and lift, not timed
    lifted = (sim.q, sim.v, sim.box_pose, sim.box_velocity)
    held = JointTracker(ubot, kp=script.kp, joints="arms",
                        reference=script.postures["lift"][ubot.q_indices("arms")])  # fmt: skip

    point = Simulator(ubot, world, contact=ContactSettings(torsional_friction=0.0))
    for label, simulator in (("box grasped (held up)", sim), ("  … point contacts", point)):

        def grasp(simulator=simulator):
            simulator.set_state(lifted[0], lifted[1], box_pose=lifted[2],
                                box_velocity=lifted[3])  # fmt: skip

        rows.append((label, _time_run(simulator, held, duration, repeat, grasp)))
        z = simulator.box_pose.translation[2]
        assert z > world.box.pose.translation[2] + 0.1, "dropped the box"
    task = script.reference.duration
    rows.append(
        ("whole box task", _time_run(sim, tracker, task, 1 if args.quick else 3, sim.reset))
    )

    dt = sim.dt
    width = max(len(r[0]) for r in rows)
    print(f"uBot box scene, dt = {dt * 1e3:g} ms; bare pinocchio.aba on the same model: "
          f"{t_aba * 1e6:.2f} µs/call ({1 / t_aba:,.0f} calls/s)")  # fmt: skip
    print(f"{'case':<{width}}  {'µs/step':>8}  {'steps/s':>9}  {'× real time':>11}  "
          f"{'step / aba':>10}")  # fmt: skip
    for case, t_step in rows:
        print(f"{case:<{width}}  {t_step * 1e6:8.1f}  {1 / t_step:9,.0f}  {dt / t_step:11.1f}  "
              f"{t_step / t_aba:9.1f}×")  # fmt: skip


if __name__ == "__main__":
    main()

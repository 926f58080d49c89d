"""The simulator's speed work keeps the algorithm: a short closed-loop run of the uBot box
task (the box resting and falling asleep, the ball hands approaching and waking it, the
soft-finger squeeze and the lift: box–table, hand–box and torsion contacts) gives the same
trajectory as the one stored in ``tests/data/ubot_squeeze_lift.npz``, recorded from the
code before the optimisations.

With the build it was recorded with (numpy, Pinocchio 4.1, coal 3.0, DAQP 0.11 and their
BLAS on x86-64) the run is the stored one bit for bit: the same operations in the same
order give the same floating-point numbers, and every optimisation of the speed work kept
it so. The test allows ``TOLERANCE`` (1e-9, in each field's SI unit) so that another
build's rounding passes, while any change of the algorithm fails: the smallest one tried,
Anderson acceleration of the contact solver, moved the box by 4e-7 m. To re-record after a
deliberate change of the algorithm, run this file as a script:
``python tests/sim/test_reference_run.py``.

The stored run is compared with a run in a fresh process: coal's collision queries depend on
the queries its process made before (the table–box face contact's normal is tilted 5e-6 rad
in a fresh process and exact after some other simulations: a centauro standing up under the
joint tracker), and the box task amplifies that to 1e-3 N within the second. The run in this
process — after whatever tests ran here first — must equal itself when repeated.
"""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import numpy as np

import robots
from cbopt.sim import Simulator
from cbopt.sim.recording import SimTrajectory
from cbopt.sim.scripted import box_task_script
from cbopt.world import World

REFERENCE = Path(__file__).resolve().parent.parent / "data" / "ubot_squeeze_lift.npz"
FIELDS = ("q", "v", "tau", "box_pose", "box_velocity", "forces")
#: Every ``EVERY``-th sample is stored (a difference anywhere propagates to the later ones).
EVERY = 10
#: Largest difference allowed from the stored run (module docstring).
TOLERANCE = 1e-9


def _run(sim: Simulator | None = None) -> dict[str, np.ndarray]:
    """The reference run (1.05 s, 1050 steps: approach, squeeze, lift with soft fingers),
    every ``EVERY``-th sample."""
    ubot, world = robots.load("ubot"), World.ubot_box_task()
    script = box_task_script(ubot, world, move_time=0.3, squeeze_time=0.2, hold_time=0.05)
    sim = Simulator(ubot, world) if sim is None else sim
    traj: SimTrajectory = sim.run(script.tracker(ubot), script.phases["lift"] + 0.1)
    assert traj.box_pose is not None and traj.box_velocity is not None
    forces = np.stack([traj.contact_forces[link] for link in sim.link_names], axis=1)
    record = {
        "q": traj.q,
        "v": traj.v,
        "tau": traj.tau,
        "box_pose": traj.box_pose,
        "box_velocity": traj.box_velocity,
        "forces": forces,
    }
    return {name: values[::EVERY] for name, values in record.items()}


def test_the_run_is_the_stored_one(tmp_path):
    stored = np.load(REFERENCE)
    fresh = tmp_path / "run.npz"
    subprocess.run([sys.executable, __file__, str(fresh)], check=True, timeout=300)
    run = np.load(fresh)
    for name in FIELDS:
        np.testing.assert_allclose(run[name], stored[name], rtol=0.0, atol=TOLERANCE,
                                   err_msg=name)  # fmt: skip
    # and it is the run it claims to be: the box lifted by the squeeze
    z = run["box_pose"][:, 2]
    assert z[-1] > z[0] + 0.14


def test_a_run_repeated_in_one_process_is_the_same():
    first, second = _run(), _run()
    for name in FIELDS:
        np.testing.assert_array_equal(first[name], second[name], err_msg=name)


if __name__ == "__main__":  # python tests/sim/test_reference_run.py [FILE] (default: REFERENCE)
    out = Path(sys.argv[1]) if len(sys.argv) > 1 else REFERENCE
    np.savez_compressed(out, **_run())
    print(f"wrote {out}")

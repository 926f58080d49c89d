"""Passive joint forces (a URDF's ``<dynamics damping friction>``) in cbopt's simulator and
in MuJoCo, from the same URDF: trajectories and step times.

The project's two-link arm with ``<dynamics damping="0.3" friction="F"/>`` on both joints,
read by Pinocchio (``model.damping``, ``model.friction``: :mod:`cbopt.sim.passive`) and by
MuJoCo's URDF compiler (``dof_damping``, ``dof_frictionloss``; contacts off, MuJoCo's
default semi-implicit Euler, which also integrates damping implicitly), dt = 1 ms, the
same torque law in both loops (gravity compensation from Pinocchio plus a constant push):

- a free swing (no torque) from q = (−0.5, 0) with damping only (F = 0): the energy each
  loses and the largest joint-angle difference between the two over 3 s;
- the same swing with dry friction F = 0.5 N·m;
- a push of (3, −2) N·m below F = 5 N·m from rest: cbopt holds the joints exactly (its
  friction is a hard constraint); MuJoCo's ``frictionloss`` is a soft constraint (default
  ``solref``), which lets the joints creep — how far, over 1 s;
- a push of (8, 0) N·m above F = 5 on the shoulder with the elbow held (F = 1000 there): both
  should give the shoulder 3 t / M₀₀.

Per case the median µs per step of each loop (alternating, 5 rounds), one BLAS thread.

Run: ``python benchmarks/passive_vs_mujoco.py`` (needs the ``bench`` extra for MuJoCo).
"""

from __future__ import annotations

import re
import statistics
import tempfile
import time
from pathlib import Path

import mujoco
import numpy as np
import pinocchio as pin
from threadpoolctl import threadpool_limits

import robots
from cbopt.model import RobotModel
from cbopt.sim import Simulator
from cbopt.world import World

URDF = Path(robots.__file__).resolve().parent / "two_link_arm.urdf"
DT = 1e-3
ROUNDS = 5


def urdf_with(damping: float, friction: tuple[float, float]) -> str:
    """The arm's URDF with ``<dynamics>`` on the shoulder and the elbow."""
    text = URDF.read_text()
    for joint, f in zip(("shoulder", "elbow"), friction, strict=True):
        pattern = rf'(<joint name="{joint}".*?)(</joint>)'
        dynamics = f'<dynamics damping="{damping}" friction="{f}"/>'
        text = re.sub(pattern, rf"\1{dynamics}\2", text, count=1, flags=re.S)
    return text


def cbopt_arm(text: str) -> RobotModel:
    with tempfile.TemporaryDirectory() as folder:
        path = Path(folder) / "arm.urdf"
        path.write_text(text)
        return RobotModel.from_urdf(path, name="two_link_arm")


def mujoco_arm(text: str) -> mujoco.MjModel:
    head = text.index(">", text.index("<robot")) + 1
    text = text[:head] + '<mujoco><compiler discardvisual="true"/></mujoco>' + text[head:]
    model = mujoco.MjModel.from_xml_string(text)
    model.opt.timestep = DT
    model.opt.disableflags |= mujoco.mjtDisableBit.mjDSBL_CONTACT
    return model


def torque(arm: RobotModel, q: np.ndarray, push: np.ndarray | None) -> np.ndarray:
    """Gravity compensation plus ``push``; none at all (a free swing) for ``None``."""
    return np.zeros(2) if push is None else arm.gravity(q) + push


def run_cbopt(arm: RobotModel, q0: np.ndarray, push: np.ndarray | None, steps: int):
    sim = Simulator(arm, World(floor=None), dt=DT, q0=q0, effort_limits=False)
    start = time.perf_counter()
    traj = sim.run(lambda t, s: torque(arm, s.q, push), steps * DT)
    return traj.q, traj.v, (time.perf_counter() - start) / steps


def run_mujoco(arm: RobotModel, model: mujoco.MjModel, q0, push, steps: int):
    data = mujoco.MjData(model)
    data.qpos[:] = q0
    qs, vs = np.empty((steps, 2)), np.empty((steps, 2))
    start = time.perf_counter()
    for k in range(steps):
        qs[k], vs[k] = data.qpos, data.qvel
        data.qfrc_applied[:] = torque(arm, data.qpos, push)
        mujoco.mj_step(model, data)
    return qs, vs, (time.perf_counter() - start) / steps


def energy(arm: RobotModel, q: np.ndarray, v: np.ndarray) -> float:
    m, d = arm.model, arm.model.createData()
    return float(pin.computeKineticEnergy(m, d, q, v) + pin.computePotentialEnergy(m, d, q))


def case(name: str, friction, q0, push, duration: float) -> None:
    text = urdf_with(0.3, friction)
    arm, model = cbopt_arm(text), mujoco_arm(text)
    steps = round(duration / DT)
    q0 = np.asarray(q0, float)
    push = None if push is None else np.asarray(push, float)
    ours, theirs = [], []
    for _ in range(ROUNDS):  # alternate
        a = run_cbopt(arm, q0, push, steps)
        b = run_mujoco(arm, model, q0, push, steps)
        ours.append(a[2])
        theirs.append(b[2])
    (qa, va, _), (qb, vb, _) = a, b
    lost = [energy(arm, q[0], v[0]) - energy(arm, q[-1], v[-1]) for q, v in ((qa, va), (qb, vb))]
    print(f"{name}")
    print(f"  MuJoCo read damping {model.dof_damping.tolist()}, frictionloss "
          f"{model.dof_frictionloss.tolist()}")  # fmt: skip
    print(
        f"  max |q_cbopt − q_mujoco| {np.abs(qa - qb).max():.2e} rad over {duration:g} s; "
        f"moved: cbopt {np.abs(qa - qa[0]).max():.2e}, MuJoCo {np.abs(qb - qb[0]).max():.2e} rad"
    )
    print(f"  energy lost (J): cbopt {lost[0]:.4f}, MuJoCo {lost[1]:.4f}")
    if push is not None and push[0] > friction[0]:  # the sliding shoulder
        expected = (push[0] - friction[0]) / arm.mass_matrix(q0)[0, 0] * (steps - 1) * DT
        print(
            f"  shoulder speed at the end: cbopt {va[-1, 0]:.4f}, MuJoCo {vb[-1, 0]:.4f} "
            f"rad/s; (push − F) t / M00 = {expected:.4f} (damping 0.3 takes a little)"
        )
    t_a, t_b = statistics.median(ours), statistics.median(theirs)
    print(f"  µs/step: cbopt {t_a * 1e6:.1f}, MuJoCo {t_b * 1e6:.1f} ({t_a / t_b:.1f}×)")


def main() -> None:
    with threadpool_limits(1):
        case("free swing, damping 0.3", (0.0, 0.0), (-0.5, 0.0), None, 3.0)
        case("free swing, damping 0.3, friction 0.5", (0.5, 0.5), (-0.5, 0.0), None, 3.0)
        case("push (3, −2) below friction 5", (5.0, 5.0), (0.3, 0.4), (3.0, -2.0), 1.0)
        case("push (8, 0) above friction 5, elbow held", (5.0, 1000.0), (0.3, 0.4), (8.0, 0.0),
             0.1)  # fmt: skip


if __name__ == "__main__":
    main()

"""Overhead of RobotModel over raw Pinocchio calls (aim: ≤ 2× the raw call).

Same robot, same random state, frame Jacobian (world-aligned) and RNEA, on the uBot and the
Panda. Run: ``python benchmarks/model_overhead.py``.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin
from _timing import best_time, report  # benchmarks/ is on sys.path when run as a script

import robots

CASES = {"ubot": "right_hand", "panda": "panda_hand"}


def main() -> None:
    rng = np.random.default_rng(0)
    rows = []
    for name, frame in CASES.items():
        robot = robots.load(name)
        model, data = robot.model, robot.model.createData()
        fid = model.getFrameId(frame)
        q = robot.random_configuration(rng)
        v, a = rng.normal(size=robot.nv), rng.normal(size=robot.nv)
        wa = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED
        rows.append((
            f"{name} frame_jacobian",
            best_time(lambda: robot.frame_jacobian(q, frame)),  # noqa: B023
            best_time(lambda: pin.computeFrameJacobian(model, data, q, fid, wa)),  # noqa: B023
        ))  # fmt: skip
        rows.append((
            f"{name} inverse_dynamics",
            best_time(lambda: robot.inverse_dynamics(q, v, a)),  # noqa: B023
            best_time(lambda: pin.rnea(model, data, q, v, a)),  # noqa: B023
        ))  # fmt: skip
        qs = np.array([robot.random_configuration(rng) for _ in range(1000)])
        vs, as_ = rng.normal(size=(1000, robot.nv)), rng.normal(size=(1000, robot.nv))

        def raw_batch(model=model, data=data, qs=qs, vs=vs, as_=as_):
            for i in range(len(qs)):
                pin.rnea(model, data, qs[i], vs[i], as_[i])

        rows.append((
            f"{name} inverse_dynamics ×1000",
            best_time(lambda: robot.inverse_dynamics(qs, vs, as_), number=5),  # noqa: B023
            best_time(raw_batch, number=5),
        ))  # fmt: skip
    report(rows, ours="RobotModel", peer="pinocchio")


if __name__ == "__main__":
    main()

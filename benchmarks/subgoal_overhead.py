"""Per-tick cost of subgoal enforcement beside the bare DMP step, and the cost of detection.

An 8-DOF DMP with 100 Gaussians (the size of the uBot box pick-up's) steps at 1 kHz:

- ``bare``: ``run.step(dt)`` of a ``DMPRun`` alone;
- ``enforced``: :meth:`SubgoalEnforcer.step` with 8 subgoals on the DMP's own path (each
  arrival is a partial step, one predicate check and a release: the phase never waits);
- ``holding``: a tick while the phase is held at a subgoal that is never reached (the
  predicate check and the correction's update).

Detection: :func:`detect_subgoals` on a 12 s record at 1 kHz with 5 controller events and
two hands' contact forces (the size of the box task's demonstration).

Run: ``python benchmarks/subgoal_overhead.py``.
"""

from __future__ import annotations

import time

import numpy as np
from _timing import best_time, report  # benchmarks/ is on sys.path when run as a script

from cbopt.dmp import DMP
from cbopt.dmp.detection import ContactRecord, DetectionSettings, detect_subgoals
from cbopt.dmp.enforce import EnforcementSettings, SubgoalEnforcer
from cbopt.dmp.subgoals import Subgoal
from cbopt.trajectory import Event

DT = 1e-3
N_DOF, N_BASIS, DURATION = 8, 100, 6.0
TICKS = 2000


def fitted_dmp() -> DMP:
    t = np.linspace(0.0, DURATION, 600)
    phases = np.linspace(0.0, np.pi, N_DOF)
    x = 0.5 * np.sin(np.outer(t / DURATION * 2 * np.pi, np.ones(N_DOF)) + phases) * t[:, None]
    return DMP(N_DOF, n_basis=N_BASIS).fit(t, x)


def main() -> None:
    dmp = fitted_dmp()
    path = dmp.rollout(dt=DT)
    on_path = [Subgoal(k * 0.25, path.x[round(k * 0.25 / DT)], 0.01, name=f"s{k}")
               for k in range(1, 9)]  # fmt: skip

    def bare() -> None:
        run = dmp.start()
        for _ in range(TICKS):
            run.step(DT)

    def enforced() -> None:
        enforcer = SubgoalEnforcer(dmp, on_path)
        for _ in range(TICKS):
            enforcer.step(DT)

    never = Subgoal(0.001, path.x[0] + 1.0, 0.01, predicate=lambda check: False)
    waiting = EnforcementSettings(max_wait=1e6)

    def holding() -> None:
        enforcer = SubgoalEnforcer(dmp, [never], waiting)
        for _ in range(TICKS):
            enforcer.step(DT)

    t_bare = best_time(bare, number=1, repeat=7) / TICKS
    rows = [(f"{name} tick", best_time(fn, number=1, repeat=7) / TICKS, t_bare)
            for name, fn in (("enforced", enforced), ("holding", holding))]  # fmt: skip
    report(rows, ours="enforcer", peer="run.step")

    t = np.arange(12001) * DT
    x = np.tile(np.sin(t)[:, None], (1, N_DOF))
    force = np.where((t > 2) & (t < 10), 25.0, 0.0)
    height = 0.3 + 0.15 * ((t > 5.5) & (t < 7.5))
    contacts = ContactRecord({"left": force, "right": force}, height)
    events = [Event(s, "converged", f"step {i}") for i, s in enumerate((1.9, 5.5, 6.7, 9.7, 11.9))]
    settings = DetectionSettings(grasp_force=20.0, hold_spacing=0.05)
    start = time.perf_counter()
    found = detect_subgoals(t, x, events, contacts=contacts, settings=settings)
    print(f"detection: {len(found)} subgoals from {t.size} samples in "
          f"{1e3 * (time.perf_counter() - start):.1f} ms")  # fmt: skip


if __name__ == "__main__":
    main()

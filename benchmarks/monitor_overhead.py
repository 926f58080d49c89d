"""Per-tick cost of the error monitor and the recovery logic beside the bare DMP step
(aim: ≤ 2 µs added per tick).

An 8-DOF DMP with 100 Gaussians (the size of the uBot box pick-up's) steps at 1 kHz:

- ``bare``: the DMP's online step alone (the same call the supervisor makes);
- ``monitored``: :meth:`Supervisor.tick` in its nominal mode — the DMP step, the report's
  test (:class:`ErrorMonitor`, norm) against the desired state, the mode logic — without
  and with the nominal offset lookup;
- ``per_dof``: the same with the per-DOF test;
- ``force bound``: the norm test with the nominal offset and a
  :class:`~cbopt.dmp.ForceBound` on four links beside it, against the nominal forces of an
  unobstructed run (aim: ≤ 1 µs more than without it);
- ``reversing``: a tick of a phase reversal (a step at rate −1).

Run: ``python benchmarks/monitor_overhead.py``.
"""

from __future__ import annotations

import time
from collections.abc import Callable

import numpy as np

from cbopt.dmp import DMP, ForceBound
from cbopt.dmp.monitor import ErrorMonitor
from cbopt.dmp.recovery import PhaseReversal
from cbopt.dmp.supervisor import NominalOffset, Supervisor
from cbopt.sim.simulator import LinkForces

DT = 1e-3
N_DOF, N_BASIS, DURATION = 8, 100, 6.0
TICKS = 2000  # per timed call: the run must not reach its end (6000 ticks)
LINKS = ("left_hand", "left_forearm", "right_hand", "right_forearm")


def fitted_dmp() -> DMP:
    t = np.linspace(0.0, DURATION, 600)
    phases = np.linspace(0.0, np.pi, N_DOF)
    x = 0.5 * np.sin(np.outer(t / DURATION * 2 * np.pi, np.ones(N_DOF)) + phases) * t[:, None]
    return DMP(N_DOF, n_basis=N_BASIS).fit(t, x)


def bare(dmp: DMP):
    def run() -> None:
        step = dmp.start().step  # the call the supervisor makes
        for _ in range(TICKS):
            step(DT)

    return run


def monitored(dmp: DMP, mode: str, nominal: NominalOffset | None, bound: ForceBound | None = None):
    x = np.zeros(N_DOF)
    q = np.zeros(N_DOF)
    # the simulator's contact forces: 20 robot links, as the uBot box scene reports them
    links = (*LINKS, *(f"link {k}" for k in range(20 - len(LINKS))))
    forces = LinkForces({link: k for k, link in enumerate(links)}, np.zeros((len(links), 3)))

    def run() -> None:
        monitor = ErrorMonitor(50, 1e9, mode=mode)
        sup = Supervisor(dmp, monitor, PhaseReversal(), dt=DT, nominal=nominal,
                         force_bound=bound)  # fmt: skip
        tick = sup.tick
        if bound is None:
            for _ in range(TICKS):
                tick(x)
        else:
            for _ in range(TICKS):
                tick(x, q, forces)

    return run


def reversing(dmp: DMP):
    """``TICKS`` forward ticks whose error rises steadily, a detection at the last one, then
    ``TICKS`` ticks of the reversal it starts (its back-up of ``k = TICKS`` ticks)."""

    def run() -> None:
        sup = Supervisor(dmp, ErrorMonitor(TICKS - 1, 0.0), PhaseReversal(max_retries=1),
                         dt=DT)  # fmt: skip
        for k in range(TICKS):
            sup.tick(sup.compared + 1e-3 * k)  # the error grows: detected at the last tick
        assert sup.mode == "reversing"
        for _ in range(TICKS):
            sup.tick(sup.compared)

    return run


def interleaved(cases: dict[str, Callable[[], None]], repeat: int = 40) -> dict[str, float]:
    """Best time per tick of each case, the cases timed in turn ``repeat`` times (so a
    busy spell on a shared machine slows every case alike, not one)."""
    best = dict.fromkeys(cases, float("inf"))
    for fn in cases.values():
        fn()  # warm up
    for _ in range(repeat):
        for name, fn in cases.items():
            start = time.perf_counter()
            fn()
            best[name] = min(best[name], (time.perf_counter() - start) / TICKS)
    return best


def main() -> None:
    dmp = fitted_dmp()
    grid = np.arange(0.0, DURATION, DT)
    nominal = NominalOffset(grid, np.zeros((grid.size, N_DOF)))
    felt = NominalOffset(grid, np.full((grid.size, len(LINKS)), 2.0))
    bound = ForceBound(50.0, LINKS, window=3, nominal=felt)
    per_tick = interleaved({
        "bare DMP step": bare(dmp),
        "monitored (norm)": monitored(dmp, "norm", None),
        "monitored (norm) + nominal offset": monitored(dmp, "norm", nominal),
        "monitored (per_dof) + nominal offset": monitored(dmp, "per_dof", nominal),
        "monitored (norm) + nominal offset + force bound": monitored(dmp, "norm", nominal,
                                                                     bound),
        "forwards then reversing": reversing(dmp),
    })  # fmt: skip
    # the last case times TICKS forward ticks and TICKS reversing ticks
    both = per_tick.pop("forwards then reversing")
    per_tick["reversing (rate −1 step)"] = both - per_tick["monitored (norm)"]
    base = per_tick["bare DMP step"]
    width = max(map(len, per_tick))
    print(f"{'case':<{width}}  {'µs/tick':>8}  {'added':>8}  ratio to the bare step")
    for case, seconds in per_tick.items():
        print(f"{case:<{width}}  {seconds * 1e6:8.2f}  {(seconds - base) * 1e6:+8.2f}  "
              f"{seconds / base:6.2f}×")  # fmt: skip
    added = (per_tick["monitored (norm) + nominal offset"] - base) * 1e6
    print(f"monitor + recovery logic (default: norm, nominal offset): {added:.2f} µs added per "
          f"tick (aim ≤ 2 µs)")  # fmt: skip
    force = (per_tick["monitored (norm) + nominal offset + force bound"]
             - per_tick["monitored (norm) + nominal offset"]) * 1e6  # fmt: skip
    print(f"force bound on {len(LINKS)} links: {force:.2f} µs more per tick (aim ≤ 1 µs)")


if __name__ == "__main__":
    main()

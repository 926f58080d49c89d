"""Per-tick cost of the error monitor and the recovery logic beside the bare DMP step
(aim: ≤ 2 µs added per tick).

An 8-DOF DMP with 100 Gaussians (the size of the uBot box pick-up's) steps at 1 kHz:

- ``bare``: the DMP's online step alone (the same call the supervisor makes);
- ``monitored``: :meth:`Supervisor.tick` in its nominal mode — the DMP step, the report's
  test (:class:`ErrorMonitor`, norm) against the desired state, the mode logic — without
  and with the nominal offset lookup;
- ``per_dof``: the same with the per-DOF test;
- ``reversing``: a tick of a phase reversal (a step at rate −1).

Run: ``python benchmarks/monitor_overhead.py``.
"""

from __future__ import annotations

import time
from collections.abc import Callable

import numpy as np

from cbopt.dmp import DMP
from cbopt.dmp.monitor import ErrorMonitor
from cbopt.dmp.recovery import PhaseReversal
from cbopt.dmp.supervisor import NominalOffset, Supervisor

DT = 1e-3
N_DOF, N_BASIS, DURATION = 8, 100, 6.0
TICKS = 2000  # per timed call: the run must not reach its end (6000 ticks)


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


def monitored(dmp: DMP, mode: str, nominal: NominalOffset | None, reversing: bool = False):
    x = np.zeros(N_DOF)

    def run() -> None:
        monitor = ErrorMonitor(10**6 if reversing else 50, 1e9, mode=mode)
        sup = Supervisor(dmp, monitor, PhaseReversal(), dt=DT, nominal=nominal)
        if reversing:  # walk forwards, then time ticks that run the phase back
            for _ in range(TICKS):
                sup.tick(x)
            sup.mode, sup._countdown = "reversing", 10**9
        tick = sup.tick
        for _ in range(TICKS):
            tick(x)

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
    per_tick = interleaved({
        "bare DMP step": bare(dmp),
        "monitored (norm)": monitored(dmp, "norm", None),
        "monitored (norm) + nominal offset": monitored(dmp, "norm", nominal),
        "monitored (per_dof) + nominal offset": monitored(dmp, "per_dof", nominal),
        "forwards then reversing": monitored(dmp, "norm", None, reversing=True),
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


if __name__ == "__main__":
    main()

"""Sweep scaling: the same 16-cell sweep (the energy problem's two-link arm, 4 via points × 4
trust weights, small settings: about 1.5 s a cell) as a plain loop of cell calls, through
``run_sweep(mode="serial")``, and on LocalClusters of 1 and 2 workers.

Prints the cells per second of each, the parallel efficiency at 2 workers (the plain loop's
time over twice the 2-worker time) and the per-cell overhead of each path over the plain
loop (``(workers × time − plain loop) / cells``). Each time is the best of ``REPEAT`` runs
(the least noisy estimate on a shared machine; the load average is printed). The clusters
are started and their workers warmed (the problem imported, one cell run) before the timed
sweeps, which measure the steady state; the start itself is printed apart. BLAS threads are
pinned to 1 in this process and on the workers (Dask's nanny sets the same variables for
its workers). The plain loop records the cells' warnings as a sweep does.
"""

from __future__ import annotations

import os

for variable in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ[variable] = "1"  # before numpy is imported, here and in the spawned workers

import tempfile  # noqa: E402
import time  # noqa: E402
import warnings  # noqa: E402
from pathlib import Path  # noqa: E402

from distributed import Client, LocalCluster  # noqa: E402

from cbopt.sweep import plan, run_sweep  # noqa: E402

SPEC = {
    "problem": "problems.energy_optimal",
    "fixed": {"sim_dt": 5e-3, "arm_dt": 0.02, "n_basis": 30},
    "grid": {"via_z": [0.8, 0.95, 1.1, 1.25], "trust_weight": [1e-4, 1e-3, 1e-2, 1e-1]},
}
WARM_UP = {"seed": 0, "via_x": 0.9, "via_z": 1.0, "trust_weight": 3e-2,
           **SPEC["fixed"]}  # fmt: skip
REPEAT = 3


def warm() -> None:
    """Import the problem and run one cell outside the sweep (imports, first-call caches)."""
    from problems.energy_optimal import cell

    cell(**WARM_UP)


def sweep(folder: Path, name: str, **options: object) -> float:
    """Best wall time (s) of ``REPEAT`` whole sweeps, each into a fresh table."""
    best = float("inf")
    for i in range(REPEAT):
        start = time.perf_counter()
        result = run_sweep({**SPEC, "output": folder / f"{name}{i}.parquet"}, progress=False,
                           **options)  # fmt: skip
        best = min(best, time.perf_counter() - start)
        assert result.computed == 16 and result.failed == 0, result
    return best


def plain_loop() -> float:
    """Best wall time (s) of ``REPEAT`` loops calling the cell function on every cell."""
    _, problem, cells = plan({**SPEC, "output": "unused.parquet"})
    best = float("inf")
    for _ in range(REPEAT):
        start = time.perf_counter()
        for task in cells:
            with warnings.catch_warnings(record=True):
                warnings.simplefilter("always")
                problem.cell(seed=task.seed, **task.params)
        best = min(best, time.perf_counter() - start)
    return best


def main() -> None:
    load = os.getloadavg()[0]
    warm()
    loop = plain_loop()
    n = 16
    with tempfile.TemporaryDirectory() as tmp:
        folder = Path(tmp)
        times = {"plain loop": loop, "serial": sweep(folder, "serial", mode="serial")}
        starts = {}
        for workers in (1, 2):
            start = time.perf_counter()
            cluster = LocalCluster(n_workers=workers, threads_per_worker=1, processes=True,
                                   dashboard_address=None)  # fmt: skip
            with cluster, Client(cluster) as client:
                client.run(warm)
                starts[workers] = time.perf_counter() - start
                times[f"{workers} worker{'s' * (workers > 1)}"] = sweep(
                    folder, f"dask{workers}", scheduler=cluster.scheduler_address
                )
    print(f"{n} cells, {loop / n:.2f} s a cell in a plain loop (best of {REPEAT}); load average "
          f"{load:.1f} → {os.getloadavg()[0]:.1f} on {os.cpu_count()} cores")  # fmt: skip
    print(f"{'path':<12} {'time':>8} {'cells/s':>8} {'overhead/cell':>14}")
    for path, seconds in times.items():
        workers = 2 if path == "2 workers" else 1
        note = "" if path == "plain loop" else f"{(workers * seconds - loop) / n * 1e3:11.1f} ms"
        print(f"{path:<12} {seconds:7.2f}s {n / seconds:8.2f} {note:>14}")
    efficiency = loop / (2 * times["2 workers"])
    print(f"parallel efficiency at 2 workers: {100 * efficiency:.0f} % (plain loop / (2 × time))")
    print("cluster start and warm-up (not in the times above): "
          + ", ".join(f"{w} worker(s) {s:.1f} s" for w, s in starts.items()))  # fmt: skip


if __name__ == "__main__":
    main()

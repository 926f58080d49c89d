"""Timing helpers shared by the benchmarks: median wall time per call over repeated runs."""

from __future__ import annotations

import statistics
import time
from collections.abc import Callable


def best_time(fn: Callable[[], object], *, number: int = 2000, repeat: int = 9) -> float:
    """Best over ``repeat`` runs of the mean time of one call (seconds) of ``fn`` (the
    minimum is the least noisy estimate of a call's cost on a shared machine)."""
    fn()  # warm up
    runs = []
    for _ in range(repeat):
        start = time.perf_counter()
        for _ in range(number):
            fn()
        runs.append((time.perf_counter() - start) / number)
    return min(runs)


def report(rows: list[tuple[str, float, float]], ours: str = "cbopt", peer: str = "peer") -> None:
    """Print ``(case, our seconds, peer seconds)`` rows with the ratio ours/peer."""
    width = max(len(r[0]) for r in rows)
    print(f"{'case':<{width}}  {ours:>10}  {peer:>10}  ratio {ours}/{peer}")
    for case, t_ours, t_peer in rows:
        ratio = t_ours / t_peer
        print(f"{case:<{width}}  {t_ours * 1e6:8.2f}µs  {t_peer * 1e6:8.2f}µs  {ratio:6.2f}×")


def interleaved(
    functions: dict[str, Callable[[], object]], *, number: int = 20, repeat: int = 15
) -> dict[str, float]:
    """Median over ``repeat`` rounds of the mean time of one call (seconds) of each of
    ``functions``; every round times each function once, in turn, so that a shared
    machine's slow spells fall on all of them alike."""
    for fn in functions.values():
        fn()  # warm up
    runs: dict[str, list[float]] = {name: [] for name in functions}
    for _ in range(repeat):
        for name, fn in functions.items():
            start = time.perf_counter()
            for _ in range(number):
                fn()
            runs[name].append((time.perf_counter() - start) / number)
    return {name: statistics.median(values) for name, values in runs.items()}

"""One cell evaluated where it runs (a Dask worker, or the sweep's own process) into the row
the results table keeps: the cell's identity, parameters and seed, its metrics, and how it
ran — its error (a failing cell is a row too), the warnings it issued, its wall time, the
worker (``host:pid``) and the cbopt version there.

Warnings are recorded, never raised: a cell behaves the same under any warning filter, in
the sweep's process and on a worker alike. For the same reason a cell runs with one
BLAS/OpenMP thread (:func:`cbopt.threads.blas_threads`): a multi-threaded BLAS sums in
another order, so a cell evaluated in the sweep's own process (all cores) would differ in
its last bits from the same cell on a Dask worker (which pins one thread) — and one thread
per cell is also what a sweep that runs one cell per core wants.
"""

from __future__ import annotations

import importlib.metadata
import math
import os
import socket
import time
import warnings
from collections.abc import Mapping

import numpy as np

from cbopt.errors import SweepError
from cbopt.sweep.grid import CellTask
from cbopt.sweep.problem import Cell, Metric
from cbopt.threads import blas_threads

#: The columns of every row besides the parameters and the metrics.
IDENTITY = ("cell_id", "problem", "seed")
BOOKKEEPING = ("error", "warnings", "wall_time_s", "worker", "version")
#: What differs between two runs of the same cell (everything else must not).
RUN_DEPENDENT = ("wall_time_s", "worker")


def version() -> str:
    """The installed cbopt's version (``"unknown"`` from a source tree not installed)."""
    try:
        return importlib.metadata.version("cbopt")
    except importlib.metadata.PackageNotFoundError:
        return "unknown"


def worker_name() -> str:
    """``host:pid`` of the process evaluating a cell."""
    return f"{socket.gethostname()}:{os.getpid()}"


def run_cell(cell: Cell, task: CellTask) -> dict[str, Metric]:
    """Evaluate ``cell(seed=…, **params)`` for ``task`` on one BLAS thread and return its
    row (module docstring); an exception the cell raises becomes the row's ``error``
    (``"Type: message"``) with no metrics."""
    start = time.perf_counter()
    error: str | None = None
    metrics: dict[str, Metric] = {}
    with blas_threads(1), warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        try:
            metrics = flat_metrics(cell(seed=task.seed, **task.params), task)
        except Exception as exc:  # a failing cell is a result, not a stop
            error = f"{type(exc).__name__}: {exc}"
    issued = sorted({f"{w.category.__name__}: {w.message}" for w in caught})
    return {
        "cell_id": task.cell_id,
        "problem": task.problem,
        "seed": task.seed,
        **task.params,
        **metrics,
        "error": error,
        "warnings": "\n".join(issued) or None,
        "wall_time_s": time.perf_counter() - start,
        "worker": worker_name(),
        "version": version(),
    }


def failed_row(task: CellTask, error: str) -> dict[str, Metric]:
    """The row of a cell that could not run at all (its worker died …)."""
    return {"cell_id": task.cell_id, "problem": task.problem, "seed": task.seed, **task.params,
            "error": error, "warnings": None, "wall_time_s": math.nan, "worker": None,
            "version": None}  # fmt: skip


def flat_metrics(metrics: object, task: CellTask) -> dict[str, Metric]:
    """A cell's metrics checked: a mapping of names to numbers, flags, texts or ``None``
    (numpy scalars converted) whose names are neither parameters nor the table's own
    columns; :class:`SweepError` otherwise."""
    if not isinstance(metrics, Mapping):
        raise SweepError(f"a cell returns a dict of metrics, got {type(metrics).__name__}")
    taken = {*IDENTITY, *BOOKKEEPING, *task.params}
    out: dict[str, Metric] = {}
    for name, value in metrics.items():
        if not isinstance(name, str) or name in taken:
            raise SweepError(f"metric name {name!r} is taken (a parameter or a table column)")
        if isinstance(value, np.generic):
            value = value.item()
        if value is not None and not isinstance(value, bool | int | float | str):
            raise SweepError(
                f"metric {name!r} must be a number, a flag, a text or None, got "
                f"{type(value).__name__} (flatten nested results into several metrics)"
            )
        out[name] = value
    return out

"""Run a sweep: its cells on Dask distributed, each row written as the cell finishes.

Without an address the cells run on a ``LocalCluster`` started for the sweep (processes,
one thread each, as many workers as cores by default); with one (``scheduler=``, or the
``DASK_SCHEDULER_ADDRESS`` environment variable) on that cluster — the same code path:
a client submits every cell still missing from the table and writes each row as its
future completes. ``mode="serial"`` evaluates the cells one after the other in this
process (for tests and debugging). The cluster and the client are closed on the way out,
whether the sweep finished, failed or was interrupted; connecting, starting and closing
wait at most ``timeout`` seconds, and a sweep in which no cell finishes for
``stall_timeout`` seconds stops with a :class:`~cbopt.errors.SweepError`.
"""

from __future__ import annotations

import logging
import os
import time
from collections.abc import Callable, Iterator, Mapping
from contextlib import ExitStack, contextmanager
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Literal

import dask.config
from distributed import Client, LocalCluster, wait
from tqdm.auto import tqdm

from cbopt.errors import SpecError, SweepError
from cbopt.sweep.cell import failed_row, run_cell
from cbopt.sweep.grid import CellTask, expand
from cbopt.sweep.problem import Metric, SweepProblem, load_entry
from cbopt.sweep.spec import SweepSpec, load_spec, spec_from_dict
from cbopt.sweep.table import ResultsTable

MODES = ("distributed", "serial")
#: Part files merged into the table every this many finished cells (and at the end).
CONSOLIDATE_EVERY = 256

Row = dict[str, Metric]
Resolver = Callable[[str], SweepProblem]


@dataclass(frozen=True)
class SweepResult:
    """What a run did: the table's ``path``, the spec's ``total`` cells, those ``skipped``
    (already in the table), ``computed`` now and of those ``failed``; the ``workers`` that
    ran them (1 when serial) and the run's ``wall_time`` (s)."""

    path: Path
    total: int
    skipped: int
    computed: int
    failed: int
    workers: int
    wall_time: float


def resolve_problem(spec: SweepSpec, resolve: Resolver | None = None) -> SweepProblem:
    """The spec's problem: itself, an entry ``"module:ATTRIBUTE"`` (or a dotted module), or
    a bare name looked up by ``resolve`` (the ``cbopt`` command's looks in ``problems``)."""
    if isinstance(spec.problem, SweepProblem):
        return spec.problem
    if ":" in spec.problem or "." in spec.problem:
        return load_entry(spec.problem)
    if resolve is None:
        raise SpecError(
            f"problem {spec.problem!r}: name it as 'module:ATTRIBUTE', or pass resolve= "
            "(`cbopt sweep` resolves the names of `cbopt list`)"
        )
    return resolve(spec.problem)


def plan(
    spec: SweepSpec | Mapping[str, Any] | str | Path, resolve: Resolver | None = None
) -> tuple[SweepSpec, SweepProblem, list[CellTask]]:
    """The spec read, its problem resolved and its cells expanded and checked — everything a
    sweep does before its first cell runs."""
    if isinstance(spec, str | Path):
        spec = load_spec(spec)
    elif not isinstance(spec, SweepSpec):
        spec = spec_from_dict(spec)
    problem = resolve_problem(spec, resolve)
    return spec, problem, expand(spec, problem)


def run_sweep(
    spec: SweepSpec | Mapping[str, Any] | str | Path,
    *,
    resolve: Resolver | None = None,
    mode: Literal["distributed", "serial"] = "distributed",
    scheduler: str | None = None,
    workers: int | None = None,
    retry_failed: bool = False,
    progress: bool = True,
    timeout: float = 60.0,
    stall_timeout: float = 3600.0,
) -> SweepResult:
    """Run the cells of ``spec`` (a :class:`SweepSpec`, its dict, or a TOML file) missing
    from its table (module docstring), and consolidate the table. ``workers`` sizes the
    LocalCluster (default: the cores); ``retry_failed`` runs cells recorded with an error
    again."""
    if mode not in MODES:
        raise SpecError(f"mode is one of {MODES}, got {mode!r}")
    if workers is not None and (isinstance(workers, bool) or not isinstance(workers, int)
                                or workers < 1):  # fmt: skip
        raise SpecError(f"workers is a count ≥ 1, got {workers!r}")
    start = time.perf_counter()
    spec, problem, cells = plan(spec, resolve)
    table = ResultsTable(spec.output)
    others = table.problems() - {problem.name}
    if others:
        raise SweepError(f"{spec.output} holds cells of {sorted(others)}, not of {problem.name}")
    done = table.done()
    parameters = list(problem.parameters)
    todo = [c for c in cells if c.cell_id not in done or (retry_failed and done[c.cell_id])]
    bar = tqdm(total=len(cells), initial=len(cells) - len(todo), unit="cell",
               desc=f"sweep {problem.name}", disable=not progress)  # fmt: skip
    failed, n_workers = 0, 1
    try:
        with ExitStack() as stack:
            if mode == "serial" or not todo:
                rows: Iterator[Row] = (run_cell(problem.cell, task) for task in todo)
            else:
                client = stack.enter_context(_client(scheduler, workers, timeout))
                n_workers = len(client.scheduler_info()["workers"])
                rows = _submitted(client, problem, todo, stall_timeout)
            for i, row in enumerate(rows, 1):
                table.write_row(row, parameters)
                failed += row["error"] is not None
                bar.update()
                if i % CONSOLIDATE_EVERY == 0:
                    table.consolidate()
    finally:
        bar.close()
        table.consolidate()
    return SweepResult(spec.output, len(cells), len(cells) - len(todo), len(todo), failed,
                       n_workers, time.perf_counter() - start)  # fmt: skip


def _submitted(
    client: Client, problem: SweepProblem, todo: list[CellTask], stall_timeout: float
) -> Iterator[Row]:
    """Every cell submitted to ``client``; their rows as they complete (a cell whose worker
    died is a row with that error). Pending cells are cancelled when the caller stops."""
    futures = {client.submit(run_cell, problem.cell, task, key=f"cell-{task.cell_id}"): task
               for task in todo}  # fmt: skip
    pending = set(futures)
    try:
        while pending:
            finished, pending = wait(pending, timeout=stall_timeout, return_when="FIRST_COMPLETED")
            if not finished:
                raise SweepError(f"no cell finished in {stall_timeout:g} s ({len(pending)} left)")
            for future in finished:
                task = futures[future]
                if future.status == "finished":
                    yield future.result()
                else:
                    error = future.exception()
                    yield failed_row(task, f"{type(error).__name__}: {error}")
                future.release()
    finally:
        if pending:
            client.cancel(list(pending))


@contextmanager
def _client(scheduler: str | None, workers: int | None, timeout: float) -> Iterator[Client]:
    """A client of the cluster at ``scheduler`` (or ``DASK_SCHEDULER_ADDRESS``), or of a
    LocalCluster of ``workers`` processes (default: the cores) started for it; both closed
    on exit."""
    address = scheduler or dask.config.get("scheduler-address", None)
    with ExitStack() as stack:
        try:
            with dask.config.set({"distributed.comm.timeouts.connect": f"{timeout}s"}):
                if address is None:
                    # the scheduler serves HTTP (health, metrics; the dashboard with
                    # bokeh) even without a dashboard, by default on 8787 — which a
                    # notebook's own cluster often holds: a free port instead, no warning
                    cluster = LocalCluster(n_workers=workers or os.cpu_count() or 1,
                                           threads_per_worker=1, processes=True,
                                           dashboard_address=":0",
                                           silence_logs=logging.ERROR)  # fmt: skip
                    stack.callback(cluster.close, timeout=timeout)
                    client = Client(cluster, timeout=timeout)
                else:
                    client = Client(address, timeout=timeout)
                stack.callback(client.close, timeout=timeout)
                client.wait_for_workers(1, timeout=timeout)
        except (OSError, TimeoutError) as exc:
            where = f"the scheduler at {address}" if address else "a LocalCluster"
            raise SweepError(
                f"could not start or reach {where} within {timeout:g} s: {exc}"
            ) from exc
        yield client

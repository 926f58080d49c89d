"""Sweeps: one problem evaluated over a grid of parameters and seeds, on Dask distributed,
into one Parquet table — how far a learned skill generalises, what detection settings cost.

- :mod:`~cbopt.sweep.problem`: what a problem declares (:class:`SweepProblem`: its cell
  function and its :class:`Parameter` ranges);
- :mod:`~cbopt.sweep.spec`: the spec (TOML or dict: problem, grid, zip, random samples,
  seeds, output), :func:`load_spec`;
- :mod:`~cbopt.sweep.grid`: the spec's cells, checked before any runs; a cell's identity;
- :mod:`~cbopt.sweep.cell`: one cell evaluated into its row (metrics, error, wall time,
  worker, version);
- :mod:`~cbopt.sweep.table`: the results table, written as cells finish, resumable;
- :mod:`~cbopt.sweep.runner`: :func:`run_sweep` on a LocalCluster, an existing cluster or
  serially;
- :mod:`~cbopt.sweep.summary` and :mod:`~cbopt.sweep.figures`: success maps, detection
  delay against false alarms, a parameter against a metric.

The runner and the table load Dask, distributed and pandas (seconds of start-up): their
names are imported on first use (PEP 562), so that a problem declaring its
:class:`SweepProblem`, and ``cbopt run`` / ``cbopt demo``, do not pay for them.
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING, Any

from cbopt.sweep.problem import Parameter, SweepProblem
from cbopt.sweep.spec import RandomSamples, SweepSpec, load_spec

if TYPE_CHECKING:
    from cbopt.sweep.runner import SweepResult, plan, run_sweep
    from cbopt.sweep.table import read_results

#: The names imported on first use, and their modules.
_ON_FIRST_USE = {
    "SweepResult": "cbopt.sweep.runner",
    "plan": "cbopt.sweep.runner",
    "run_sweep": "cbopt.sweep.runner",
    "read_results": "cbopt.sweep.table",
}


def __getattr__(name: str) -> Any:
    if name in _ON_FIRST_USE:
        return getattr(importlib.import_module(_ON_FIRST_USE[name]), name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


__all__ = [
    "Parameter",
    "RandomSamples",
    "SweepProblem",
    "SweepResult",
    "SweepSpec",
    "load_spec",
    "plan",
    "read_results",
    "run_sweep",
]

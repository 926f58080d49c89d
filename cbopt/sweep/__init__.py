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
"""

from cbopt.sweep.problem import Parameter, SweepProblem
from cbopt.sweep.runner import SweepResult, plan, run_sweep
from cbopt.sweep.spec import RandomSamples, SweepSpec, load_spec
from cbopt.sweep.table import read_results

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

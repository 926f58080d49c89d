"""A spec's cells: the product of its grid, zip rows, random samples and seeds, each cell's
parameters complete (defaults filled in) and checked against the problem before any runs.

A cell's identity (:attr:`CellTask.cell_id`) is a hash of the problem's name, every
parameter and the seed: the results table knows a cell by it, so a re-run of the same spec
skips what is done, and a cell's result cannot depend on where or in which order it ran.
"""

from __future__ import annotations

import hashlib
import itertools
import json
from collections.abc import Iterator, Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

from cbopt.errors import CBOptError, SpecError, UnknownNameError
from cbopt.sweep.problem import Scalar, SweepProblem
from cbopt.sweep.spec import SweepSpec


@dataclass(frozen=True)
class CellTask:
    """One cell: the problem's name, all its parameters (by name, sorted) and the seed."""

    problem: str
    params: Mapping[str, Scalar]
    seed: int

    @property
    def cell_id(self) -> str:
        """16 hex digits of the SHA-256 of the cell's canonical JSON."""
        text = json.dumps({"problem": self.problem, "params": dict(self.params), "seed": self.seed},
                          sort_keys=True, separators=(",", ":"))  # fmt: skip
        return hashlib.sha256(text.encode()).hexdigest()[:16]


def expand(spec: SweepSpec, problem: SweepProblem) -> list[CellTask]:
    """Every cell of ``spec`` on ``problem``: an unknown parameter raises
    :class:`UnknownNameError`, a value of the wrong type or outside its range, a cell the
    problem's ``validate`` refuses or one listed twice :class:`SpecError`."""
    known = problem.parameters
    named = [*spec.fixed, *spec.grid, *spec.zip, *(spec.random.ranges if spec.random else ())]
    for name in named:
        if name not in known:
            raise UnknownNameError(f"parameter of {problem.name}", name, known)
    fixed = {n: known[n].check(n, v) for n, v in spec.fixed.items()}
    grid = {n: [known[n].check(n, v) for v in values] for n, values in spec.grid.items()}
    zipped = {n: [known[n].check(n, v) for v in values] for n, values in spec.zip.items()}
    cells = []
    for drawn in _samples(spec, problem):
        for combination in itertools.product(*grid.values()):
            for row in zip(*zipped.values(), strict=True) if zipped else [()]:
                params = {**problem.defaults(), **fixed, **drawn,
                          **dict(zip(grid, combination, strict=True)),
                          **dict(zip(zipped, row, strict=True))}  # fmt: skip
                _validate(problem, params)
                ordered = dict(sorted(params.items()))
                cells += [CellTask(problem.name, ordered, seed) for seed in spec.seeds]
    seen: dict[str, CellTask] = {}
    for cell in cells:
        if cell.cell_id in seen:
            raise SpecError(f"the spec lists a cell twice: {dict(cell.params)}, seed {cell.seed}")
        seen[cell.cell_id] = cell
    return cells


def _samples(spec: SweepSpec, problem: SweepProblem) -> Iterator[dict[str, Scalar]]:
    """The random section's samples (one empty draw when there is none)."""
    if spec.random is None:
        yield {}
        return
    names = sorted(spec.random.ranges)
    for name in names:
        for bound in spec.random.ranges[name]:
            problem.parameters[name].check(name, bound)
    rng = np.random.default_rng(spec.random.seed)
    for _ in range(spec.random.samples):
        drawn: dict[str, Scalar] = {}
        for name in names:
            low, high = spec.random.ranges[name]
            if isinstance(problem.parameters[name].default, int):
                drawn[name] = int(rng.integers(int(low), int(high), endpoint=True))
            else:
                drawn[name] = float(rng.uniform(low, high))
        yield drawn


def _validate(problem: SweepProblem, params: Mapping[str, Any]) -> None:
    if problem.validate is None:
        return
    try:
        problem.validate(params)
    except CBOptError as exc:
        raise SpecError(f"{problem.name} refuses the cell {params}: {exc}") from exc

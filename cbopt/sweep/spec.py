"""A sweep specification: which problem, which cells, where the results go.

A spec is a TOML file (or the same keys as a dict, or a :class:`SweepSpec`)::

    problem = "energy_optimal"          # a problem name (`cbopt list`) or "module:ATTRIBUTE"
    output = "out/sweeps/energy.parquet"  # relative to the current folder
    seeds = 2                           # 0 and 1; or a list [0, 7]; default [0]

    [fixed]                             # the same in every cell
    sim_dt = 5e-3
    [grid]                              # every combination (product)
    via_x = [0.8, 0.9]
    trust_weight = [1e-4, 3e-2]
    [zip]                               # taken together, element by element
    via_z = [0.9, 1.0]
    [random]                            # samples drawn uniformly in [low, high]
    samples = 8
    seed = 0
    box_mass = [1.0, 2.0]

The cells are the product of the grid's axes, the zip's rows, the random samples and the
seeds (each section optional); a parameter no section names keeps its default. Every
parameter and every cell is checked against the problem (:mod:`cbopt.sweep.problem`) by
:func:`cbopt.sweep.grid.expand` before any cell runs.
"""

from __future__ import annotations

import tomllib
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from cbopt.errors import SpecError, UnknownNameError
from cbopt.sweep.problem import Scalar, SweepProblem

SECTIONS = ("fixed", "grid", "zip", "random")
KEYS = ("problem", "output", "seeds", *SECTIONS)


@dataclass(frozen=True)
class RandomSamples:
    """``samples`` cells whose parameters are drawn uniformly from their ``ranges``
    (``name → (low, high)``; integers for an integer parameter) by
    ``numpy.random.default_rng(seed)``, in the order of the names sorted."""

    samples: int
    seed: int
    ranges: Mapping[str, tuple[float, float]]


@dataclass(frozen=True)
class SweepSpec:
    """A sweep (module docstring): ``problem`` is a name, an entry ``"module:ATTRIBUTE"`` or
    the :class:`SweepProblem` itself; ``output`` the Parquet table. The cells are the
    product of the ``grid`` lists (parameter → values), times the ``zip`` lists taken
    side by side (same lengths), times the ``random`` samples; ``fixed`` sets parameters
    for every cell, and each cell runs once per seed in ``seeds``."""

    problem: str | SweepProblem
    output: Path
    grid: Mapping[str, tuple[Scalar, ...]] = field(default_factory=dict)
    zip: Mapping[str, tuple[Scalar, ...]] = field(default_factory=dict)
    random: RandomSamples | None = None
    fixed: Mapping[str, Scalar] = field(default_factory=dict)
    seeds: tuple[int, ...] = (0,)

    def __post_init__(self) -> None:
        object.__setattr__(self, "output", Path(self.output))
        if not self.seeds:
            raise SpecError("seeds is empty: give a count ≥ 1 or a list of seeds")
        for seed in self.seeds:
            if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
                raise SpecError(f"seeds are integers ≥ 0, got {seed!r}")
        for name, values in {**self.grid, **self.zip}.items():
            if not values:
                raise SpecError(f"parameter {name!r} has an empty list of values")
        lengths = {len(v) for v in self.zip.values()}
        if len(lengths) > 1:
            sizes = {name: len(v) for name, v in self.zip.items()}
            raise SpecError(f"the zip's lists must have the same length, got {sizes}")
        named = [*self.fixed, *self.grid, *self.zip, *(self.random.ranges if self.random else ())]
        twice = sorted({n for n in named if named.count(n) > 1})
        if twice:
            raise SpecError(f"parameters given in more than one section: {', '.join(twice)}")

    @property
    def problem_name(self) -> str:
        """The problem as the spec names it."""
        return self.problem if isinstance(self.problem, str) else self.problem.name


def load_spec(path: str | Path) -> SweepSpec:
    """Read a TOML spec (module docstring)."""
    path = Path(path)
    try:
        data = tomllib.loads(path.read_text())
    except FileNotFoundError as exc:
        raise SpecError(f"no sweep spec at {path}") from exc
    except tomllib.TOMLDecodeError as exc:
        raise SpecError(f"{path} is not valid TOML: {exc}") from exc
    return spec_from_dict(data)


def spec_from_dict(data: Mapping[str, Any]) -> SweepSpec:
    """A spec from the keys of the TOML file (module docstring); from Python, ``problem``
    may also be the :class:`SweepProblem` and ``output`` a path."""
    for key in data:
        if key not in KEYS:
            raise UnknownNameError("sweep spec key", key, KEYS)
    for key in ("problem", "output"):
        if key not in data:
            raise SpecError(f"a sweep spec needs {key!r}")
    for key in SECTIONS:
        if not isinstance(data.get(key, {}), Mapping):
            raise SpecError(f"[{key}] is a table of parameters, got {data[key]!r}")
    seeds = data.get("seeds", 1)
    if isinstance(seeds, int) and not isinstance(seeds, bool):
        if seeds < 1:
            raise SpecError(f"seeds is a count ≥ 1 or a list of seeds, got {seeds}")
        seeds = range(seeds)
    if not isinstance(seeds, Sequence | range) or isinstance(seeds, str):
        raise SpecError(f"seeds is a count ≥ 1 or a list of seeds, got {seeds!r}")
    problem = data["problem"]
    output = data["output"]
    return SweepSpec(
        problem=problem if isinstance(problem, SweepProblem) else _text(problem, "problem"),
        output=output if isinstance(output, Path) else Path(_text(output, "output")),
        grid=_axes(data.get("grid", {}), "grid"),
        zip=_axes(data.get("zip", {}), "zip"),
        random=_random(data["random"]) if "random" in data else None,
        fixed=dict(data.get("fixed", {})),
        seeds=tuple(seeds),
    )


def _text(value: object, key: str) -> str:
    if not isinstance(value, str) or not value:
        raise SpecError(f"{key!r} is a text, got {value!r}")
    return value


def _axes(table: Mapping[str, Any], section: str) -> dict[str, tuple[Scalar, ...]]:
    axes = {}
    for name, values in table.items():
        if not isinstance(values, list):
            raise SpecError(f"[{section}] {name} is a list of values, got {values!r}")
        axes[name] = tuple(values)
    return axes


def _random(table: Mapping[str, Any]) -> RandomSamples:
    entries = dict(table)
    samples, seed = entries.pop("samples", None), entries.pop("seed", 0)
    if isinstance(samples, bool) or not isinstance(samples, int) or samples < 1:
        raise SpecError(f"[random] samples is a count ≥ 1, got {samples!r}")
    if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
        raise SpecError(f"[random] seed is an integer ≥ 0, got {seed!r}")
    if not entries:
        raise SpecError("[random] names no parameter to draw")
    ranges = {}
    for name, bounds in entries.items():
        if (
            not isinstance(bounds, list)
            or len(bounds) != 2
            or not all(isinstance(b, int | float) and not isinstance(b, bool) for b in bounds)
            or not bounds[0] <= bounds[1]
        ):
            raise SpecError(f"[random] {name} is [low, high] with low ≤ high, got {bounds!r}")
        ranges[name] = (bounds[0], bounds[1])
    return RandomSamples(samples, seed, ranges)

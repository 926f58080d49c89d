"""What a problem declares to be swept: its cell function and the parameters it takes.

A *cell* is one evaluation of a problem: a pure function of its parameters and a seed that
returns a flat dict of metrics (numbers, flags, short texts)::

    def cell(*, seed: int, via_x: float, trust_weight: float, ...) -> dict[str, Metric]

A problem script exposes it as ``SWEEP = SweepProblem(cell, {name: Parameter(...)})``; each
:class:`Parameter` has a default (its type is the parameter's type) and, for numbers, the
closed range ``[low, high]`` it must lie in, or for texts the ``choices``. A spec
(:mod:`cbopt.sweep.spec`) is checked against them before any cell runs.
"""

from __future__ import annotations

import importlib
import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from typing import Any

from cbopt.errors import ArgumentTypeError, InputError, SpecError

#: The value of a parameter or of a metric: a number, a flag, a text (``None``: no value).
Scalar = bool | int | float | str
Metric = Scalar | None
Cell = Callable[..., Mapping[str, Metric]]


@dataclass(frozen=True)
class Parameter:
    """One parameter of a cell function.

    ``default`` is used where a spec does not give the parameter, and its type is the
    parameter's: a ``float`` parameter takes any real number (integers too), an ``int`` one
    only integers, a ``bool`` one only ``true``/``false``, a ``str`` one one of ``choices``.
    ``low`` and ``high`` (inclusive, either may be omitted) bound a number; ``math.inf`` is
    allowed where ``high`` is (e.g. "never removed"). ``unit`` and ``doc`` describe it.
    """

    default: Scalar
    low: float | None = None
    high: float | None = None
    choices: tuple[str, ...] = ()
    unit: str = ""
    doc: str = ""

    def __post_init__(self) -> None:
        if isinstance(self.default, str) and not self.choices:
            raise InputError("a text parameter needs its choices")
        if not isinstance(self.default, bool | int | float | str):
            raise ArgumentTypeError(
                f"a parameter's default is a number, a flag or a text, got {self.default!r}"
            )

    def check(self, name: str, value: object) -> Scalar:
        """``value`` as this parameter's type, or :class:`SpecError` naming ``name`` and what
        was expected."""
        kind = type(self.default)
        if kind is bool or isinstance(value, bool):
            if kind is not bool or not isinstance(value, bool):
                raise SpecError(f"parameter {name!r} is {kind.__name__}, got {value!r}")
            return value
        if kind is str:
            if value not in self.choices:
                raise SpecError(f"parameter {name!r} is one of {self.choices}, got {value!r}")
            return str(value)
        if kind is int and not isinstance(value, int):
            raise SpecError(f"parameter {name!r} is an integer, got {value!r}")
        if not isinstance(value, int | float) or math.isnan(value):
            raise SpecError(f"parameter {name!r} is a number, got {value!r}")
        low = -math.inf if self.low is None else self.low
        high = math.inf if self.high is None else self.high
        if not low <= value <= high:
            unit = f" {self.unit}" if self.unit else ""
            raise SpecError(
                f"parameter {name!r} = {value!r} is outside its range [{low:g}, {high:g}]{unit}"
            )
        return kind(value)


@dataclass(frozen=True)
class SweepProblem:
    """A problem's cell function, its parameters and an optional check of a whole cell's
    parameters (``validate(params)`` raises a :class:`~cbopt.errors.CBOptError`, e.g. for a
    via point out of the arm's reach), run on every cell before any runs; ``name`` (default
    the cell function's module) labels the sweep in tables and figures."""

    cell: Cell
    parameters: Mapping[str, Parameter]
    validate: Callable[[Mapping[str, Scalar]], None] | None = None
    name: str = field(default="")

    def __post_init__(self) -> None:
        if not callable(self.cell):
            raise ArgumentTypeError(f"cell must be callable, got {self.cell!r}")
        if "seed" in self.parameters:
            raise InputError("'seed' is every cell's own argument, not a parameter")
        if not self.name:
            object.__setattr__(self, "name", getattr(self.cell, "__module__", "cell"))

    def defaults(self) -> dict[str, Any]:
        """Every parameter at its default."""
        return {name: p.default for name, p in self.parameters.items()}


#: The attribute of a problem module that holds its :class:`SweepProblem`.
ENTRY_ATTRIBUTE = "SWEEP"


def load_entry(entry: str) -> SweepProblem:
    """The :class:`SweepProblem` of ``"package.module:ATTRIBUTE"`` (``ATTRIBUTE`` defaults to
    :data:`ENTRY_ATTRIBUTE`), imported by name at run time."""
    module_name, _, attribute = entry.partition(":")
    try:
        module = importlib.import_module(module_name)
    except ImportError as exc:
        raise SpecError(f"cannot import the sweep problem's module {module_name!r}: {exc}") from exc
    attribute = attribute or ENTRY_ATTRIBUTE
    problem = getattr(module, attribute, None)
    if not isinstance(problem, SweepProblem):
        raise SpecError(f"{module_name}.{attribute} is no SweepProblem (got {problem!r})")
    return problem

"""Composite controllers: strict priority stacks of primitives.

``φ2 ◁ φ1`` (φ2 *subject to* φ1) is ``phi2.subject_to(phi1)``; chains nest:
``phi3.subject_to(phi2.subject_to(phi1))`` equals ``stack(phi1, phi2, phi3)``, which lists
the highest priority first. Controllers given together, ``stack((left, right), posture)``,
share one priority level (their rows are solved together, least squares between them);
``stack((Weighted(left, 1.0), Weighted(right, 4.0)), posture)`` weighs them: that level
then minimises ``Σ_i w_i ‖J_i v − b_i‖²`` (its rows scaled by ``√w_i``), while the
priorities between levels stay strict. Weights matter only between controllers that
share a level: a lone controller's optimum does not depend on its weight.
"""

from __future__ import annotations

from collections.abc import Iterator, Sequence
from dataclasses import dataclass
from typing import TypeAlias

from cbopt.cb.controllers.base import Controller
from cbopt.checks import positive
from cbopt.errors import InputError
from cbopt.fields import documented


@documented
@dataclass(frozen=True)
class Weighted:
    """A controller with its weight ``w_i > 0`` among the controllers of its level (module
    docstring)."""

    controller: Controller
    """The controller."""
    weight: float = 1.0
    """``w_i`` (unitless; only ratios between the controllers of one level matter)."""

    def __post_init__(self) -> None:
        if not isinstance(self.controller, Controller):
            raise InputError(f"Weighted holds a controller, got {type(self.controller).__name__}")
        object.__setattr__(self, "weight", positive(self.weight, f"{self.controller.name} weight"))


#: What stack() and subject_to() take.
Item: TypeAlias = "Controller | Weighted | Sequence[Controller | Weighted] | Composite"


class Composite:
    """A priority stack: ``levels[0]`` first; each level a tuple of controllers, each
    given bare or as :class:`Weighted` (``weights`` gives theirs, 1 for a bare one)."""

    def __init__(self, levels: Sequence[Sequence[Controller | Weighted]]) -> None:
        checked: list[tuple[Controller, ...]] = []
        weights: list[tuple[float, ...]] = []
        seen: set[int] = set()
        robot = None
        for k, items in enumerate(levels):
            items = tuple(items)
            if not items:
                raise InputError(f"priority level {k} of a composite is empty")
            level = tuple(i.controller if isinstance(i, Weighted) else i for i in items)
            weights.append(tuple(i.weight if isinstance(i, Weighted) else 1.0 for i in items))
            for c in level:
                if not isinstance(c, Controller):
                    raise InputError(
                        f"a composite holds controllers, got {type(c).__name__} at level {k}"
                    )
                if id(c) in seen:
                    raise InputError(f"{c.name} appears twice in one composite")
                if robot is not None and c.robot is not robot:
                    raise InputError(
                        f"{c.name} drives {c.robot.name!r}, the others drive {robot.name!r}"
                    )
                seen.add(id(c))
                robot = c.robot
            checked.append(level)
        if not checked:
            raise InputError("a composite needs at least one controller")
        self.levels: tuple[tuple[Controller, ...], ...] = tuple(checked)
        self.weights: tuple[tuple[float, ...], ...] = tuple(weights)
        """Each controller's weight within its level, in the order of :attr:`levels`."""
        self._controllers = tuple(c for level in self.levels for c in level)

    @classmethod
    def of(cls, item: Item) -> Composite:
        """A composite from a controller, a tuple of same-priority controllers, or a
        composite (returned as is)."""
        return item if isinstance(item, Composite) else cls(_levels_of(item))

    def then(self, *items: Item) -> Composite:
        """This stack with ``items`` appended below it (lower priority, in order)."""
        levels = self._weighted()
        for item in items:
            levels.extend(_levels_of(item))
        return Composite(levels)

    def upto(self, count: int) -> Composite:
        """The stack of this one's first ``count`` levels (1 ≤ ``count`` ≤ its length),
        weights kept."""
        if not 1 <= count <= len(self.levels):
            raise InputError(f"a composite of {len(self.levels)} levels has no first {count}")
        head = object.__new__(Composite)  # a prefix of a checked stack needs no new checks
        head.levels, head.weights = self.levels[:count], self.weights[:count]
        head._controllers = tuple(c for level in head.levels for c in level)
        return head

    def _weighted(self) -> list[tuple[Controller | Weighted, ...]]:
        """The levels as :meth:`__init__` takes them: a controller of weight 1 bare."""
        return [tuple(c if w == 1.0 else Weighted(c, w) for c, w in zip(level, ws, strict=True))
                for level, ws in zip(self.levels, self.weights, strict=True)]  # fmt: skip

    def subject_to(self, other: Item) -> Composite:
        """``self ◁ other``: the whole stack acts in the null space of ``other``."""
        return Composite.of(other).then(self)

    @property
    def robot(self):
        """The robot every controller drives."""
        return self.levels[0][0].robot

    @property
    def controllers(self) -> tuple[Controller, ...]:
        """Every controller, highest priority first."""
        return self._controllers

    def __len__(self) -> int:
        return len(self.levels)

    def __iter__(self) -> Iterator[tuple[Controller, ...]]:
        return iter(self.levels)

    def __str__(self) -> str:
        def text(level: tuple[Controller, ...], weights: tuple[float, ...]) -> str:
            names = ", ".join(c.name if w == 1.0 else f"{w:g}·{c.name}"
                              for c, w in zip(level, weights, strict=True))  # fmt: skip
            return names if len(level) == 1 else f"({names})"

        pairs = zip(self.levels, self.weights, strict=True)
        return " ◁ ".join(text(level, ws) for level, ws in reversed(list(pairs)))

    def __repr__(self) -> str:
        return f"Composite({self})"


def stack(*items: Item) -> Composite:
    """A priority stack, highest priority first: ``stack(φ1, φ2, φ3) = φ3 ◁ φ2 ◁ φ1``.

    Each item is a controller, a tuple of controllers sharing one level, or a composite
    (its levels are inserted in place).
    """
    if not items:
        raise InputError("stack() needs at least one controller")
    if len(items) == 1:
        return Composite.of(items[0])
    return Composite([level for item in items for level in _levels_of(item)])


def _levels_of(item: Item) -> list[tuple[Controller | Weighted, ...]]:
    """The levels ``item`` stands for (a composite's, with their weights; one level for a
    controller or a tuple of controllers), as :class:`Composite` takes them."""
    if isinstance(item, Composite):
        return item._weighted()
    if isinstance(item, Controller | Weighted):
        return [(item,)]
    if isinstance(item, Sequence) and not isinstance(item, str):
        return [tuple(item)]
    raise InputError(
        f"cannot build a composite from {type(item).__name__}: give controllers, "
        "tuples of same-priority controllers, or composites"
    )

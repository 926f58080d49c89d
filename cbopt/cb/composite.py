"""Composite controllers: strict priority stacks of primitives.

``φ2 ◁ φ1`` (φ2 *subject to* φ1) is ``phi2.subject_to(phi1)``; chains nest:
``phi3.subject_to(phi2.subject_to(phi1))`` equals ``stack(phi1, phi2, phi3)``, which lists
the highest priority first. Controllers given together, ``stack((left, right), posture)``,
share one priority level (their rows are solved together, least squares between them).
"""

from __future__ import annotations

from collections.abc import Iterator, Sequence
from typing import TypeAlias

from cbopt.cb.controllers.base import Controller
from cbopt.errors import InputError

#: What stack() and subject_to() take.
Item: TypeAlias = "Controller | Sequence[Controller] | Composite"


class Composite:
    """A priority stack: ``levels[0]`` first; each level a tuple of controllers."""

    def __init__(self, levels: Sequence[Sequence[Controller]]) -> None:
        checked: list[tuple[Controller, ...]] = []
        seen: set[int] = set()
        robot = None
        for k, level in enumerate(levels):
            level = tuple(level)
            if not level:
                raise InputError(f"priority level {k} of a composite is empty")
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
        self._controllers = tuple(c for level in self.levels for c in level)

    @classmethod
    def of(cls, item: Item) -> Composite:
        """A composite from a controller, a tuple of same-priority controllers, or a
        composite (returned as is)."""
        if isinstance(item, Composite):
            return item
        if isinstance(item, Controller):
            return cls([(item,)])
        if isinstance(item, Sequence) and not isinstance(item, str):
            return cls([tuple(item)])
        raise InputError(
            f"cannot build a composite from {type(item).__name__}: give controllers, "
            "tuples of same-priority controllers, or composites"
        )

    def then(self, *items: Item) -> Composite:
        """This stack with ``items`` appended below it (lower priority, in order)."""
        levels = list(self.levels)
        for item in items:
            levels.extend(Composite.of(item).levels)
        return Composite(levels)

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
        def text(level: tuple[Controller, ...]) -> str:
            names = ", ".join(c.name for c in level)
            return names if len(level) == 1 else f"({names})"

        return " ◁ ".join(text(level) for level in reversed(self.levels))

    def __repr__(self) -> str:
        return f"Composite({self})"


def stack(*items: Item) -> Composite:
    """A priority stack, highest priority first: ``stack(φ1, φ2, φ3) = φ3 ◁ φ2 ◁ φ1``.

    Each item is a controller, a tuple of controllers sharing one level, or a composite
    (its levels are inserted in place).
    """
    if not items:
        raise InputError("stack() needs at least one controller")
    return Composite.of(items[0]).then(*items[1:])

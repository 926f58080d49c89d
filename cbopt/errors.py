"""The one exception hierarchy of cbopt.

Every error cbopt raises on purpose is a :class:`CBOptError`. The subclasses also derive
from the matching built-in (``ValueError``, ``LookupError``, ``RuntimeError``) so that code
written against the standard exceptions keeps working. Messages say what was wrong and what
was expected.
"""

from __future__ import annotations


class CBOptError(Exception):
    """Base class of every error raised by cbopt."""


class InputError(CBOptError, ValueError):
    """An argument has the wrong value: out of range, inconsistent, or of the wrong kind."""


class ShapeError(InputError):
    """An array has the wrong shape (the message gives the expected one)."""


class NonFiniteError(InputError):
    """An array holds NaN or infinite values where finite numbers are required."""


class UnknownNameError(CBOptError, LookupError):
    """A name (robot, frame, joint, group, problem, back-end …) is not known.

    ``str(err)`` is the plain message (``KeyError`` would quote it).
    """

    def __init__(self, kind: str, name: str, known: list[str] | tuple[str, ...]) -> None:
        self.kind = kind
        self.name = name
        self.known = tuple(known)
        shown = ", ".join(self.known[:30]) + (" …" if len(self.known) > 30 else "")
        super().__init__(f"unknown {kind} {name!r}; expected one of: {shown}")


class ModelError(CBOptError, ValueError):
    """A robot description cannot be loaded or is inconsistent."""


class SolverError(CBOptError, RuntimeError):
    """A numerical solver failed in a way that cannot be reported as a result."""


class SimulationError(CBOptError, RuntimeError):
    """The simulation reached an invalid state (non-finite values, interpenetration …)."""


class VisualizationError(CBOptError, RuntimeError):
    """The 3-D scene or a figure could not be produced."""

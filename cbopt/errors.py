"""The one exception hierarchy of cbopt.

Every error cbopt raises on purpose is a :class:`CBOptError`. The subclasses also derive
from the matching built-in (``ValueError``, ``LookupError``, ``RuntimeError``) so that code
written against the standard exceptions keeps working. Messages say what was wrong and what
was expected.
"""

from __future__ import annotations

import difflib
from collections.abc import Iterable


class CBOptError(Exception):
    """Base class of every error raised by cbopt."""


class InputError(CBOptError, ValueError):
    """An argument has the wrong value: out of range, inconsistent, or of the wrong kind."""


class ArgumentTypeError(InputError, TypeError):
    """An argument has the wrong type (a list where a name is expected, ``None`` for a
    group, a dict for settings …); the message names the parameter and the type expected.
    It is also a ``TypeError``."""


class SizeLimitError(InputError):
    """An input asks for an allocation beyond a documented limit (``cbopt.sizes``); the
    message names the limit and how to raise it."""


class ShapeError(InputError):
    """An array has the wrong shape (the message gives the expected one)."""


class NonFiniteError(InputError):
    """An array holds NaN or infinite values where finite numbers are required."""


class LimitError(InputError):
    """A position (a target, a posture, an initial state, a goal) lies outside a joint's
    limits. ``violations`` holds ``(joint, value, lower, upper)`` for every such joint."""

    def __init__(
        self, message: str, violations: tuple[tuple[str, float, float, float], ...] = ()
    ) -> None:
        super().__init__(message)
        self.violations = violations


class UnknownNameError(CBOptError, LookupError):
    """A name (robot, frame, joint, group, problem, back-end …) is not known.

    The message names what was asked for, suggests the closest known names (up to three,
    by :func:`difflib.get_close_matches` on the lower-cased names, ratio ≥ 0.6) and lists
    the known ones::

        unknown group or joint of panda 'arms'; did you mean 'arm'? expected one of: all, …

    ``kind``, ``name`` and ``known`` keep the parts, ``suggestions`` the close matches
    (best first, possibly empty). ``str(err)`` is the plain message (``KeyError`` would
    quote it).
    """

    def __init__(self, kind: str, name: str, known: Iterable[str]) -> None:
        self.kind = kind
        self.name = name
        self.known = tuple(known)
        self.suggestions = _close_matches(name, self.known)
        shown = ", ".join(self.known[:30]) + (" …" if len(self.known) > 30 else "")
        hint = ""
        if self.suggestions:
            quoted = [repr(s) for s in self.suggestions]
            either = quoted[0] if len(quoted) == 1 else ", ".join(quoted[:-1]) + " or " + quoted[-1]
            hint = f" did you mean {either}?"
        super().__init__(f"unknown {kind} {name!r};{hint} expected one of: {shown}")

    def __reduce__(self) -> tuple[type[UnknownNameError], tuple[str, str, tuple[str, ...]], dict]:
        """Pickle by the constructor's arguments (the default passes the message alone) and
        the instance's attributes (notes), so that the error crosses process boundaries (a
        sweep's Dask workers)."""
        return type(self), (self.kind, self.name, self.known), self.__dict__


def _close_matches(name: object, known: Iterable[str], n: int = 3) -> tuple[str, ...]:
    """The known names closest to ``name``, best first: at most ``n`` whose
    :class:`difflib.SequenceMatcher` ratio with ``name`` is ≥ 0.6, compared lower-cased
    (so ``'Panda'`` finds ``'panda'``). Empty when ``name`` is not a string."""
    if not isinstance(name, str):
        return ()
    by_lower: dict[str, str] = {}
    for k in known:
        by_lower.setdefault(str(k).lower(), str(k))
    matches = difflib.get_close_matches(name.lower(), list(by_lower), n=n, cutoff=0.6)
    return tuple(by_lower[m] for m in matches)


class SpecError(InputError):
    """A sweep specification is wrong: an empty grid, a parameter given twice or outside its
    range, a malformed file (:mod:`cbopt.sweep`); the message names the key."""


class ModelError(CBOptError, ValueError):
    """A robot description cannot be loaded or is inconsistent."""


class NumericalError(CBOptError, ArithmeticError):
    """A computation from finite inputs would return non-finite values (an overflow, a
    division by a vanishing quantity); the message names the input that drove it there."""


class SolverError(CBOptError, RuntimeError):
    """A numerical solver failed in a way that cannot be reported as a result."""


class SimulationError(CBOptError, RuntimeError):
    """The simulation reached an invalid state (non-finite values, interpenetration …)."""


class SweepError(CBOptError, RuntimeError):
    """A sweep could not run or record its cells: a scheduler that does not answer in time,
    a results table that is not one of the sweep's, a cell that returns no flat metrics."""


class VisualizationError(CBOptError, RuntimeError):
    """The 3-D scene or a figure could not be produced."""


class WriteError(CBOptError, OSError):
    """A file or folder cannot be written (every write of cbopt goes through
    :mod:`cbopt.files`). ``path`` is what was to be written, ``reason`` why it failed (the
    operating system's words, and where it failed when that is another path), ``errno``
    the error number when the operating system gave one::

        cannot write the HTML scene '/proc/x/ubot.html': cannot create its folder '/proc/x':
        No such file or directory (ENOENT); expected a path in a folder that can be written
    """

    def __init__(self, path: object, reason: str, what: str = "file", errno: int | None = None):
        self.path, self.reason, self.what = str(path), reason, what
        super().__init__(
            f"cannot write {what} {self.path!r}: {reason}; "
            "expected a path in a folder that can be written"
        )
        self.errno = errno  # OSError's own field, None when unknown

    def __reduce__(self) -> tuple[type, tuple[str, str, str, int | None], dict]:
        """Pickle by the constructor's arguments and the attributes (notes)."""
        return type(self), (self.path, self.reason, self.what, self.errno), self.__dict__


class ServerError(VisualizationError):
    """A live meshcat server did not start, did not answer in time, or is gone. ``pid`` is
    the server's process id (``None`` when it never started)."""

    def __init__(self, message: str, pid: int | None = None) -> None:
        super().__init__(message)
        self.pid = pid

    def __reduce__(self) -> tuple[type, tuple[str, int | None], dict]:
        """Pickle by the constructor's arguments and the attributes (notes)."""
        return type(self), (str(self), self.pid), self.__dict__


class CBOptWarning(UserWarning):
    """A result that cbopt returns but whose check did not hold (the result's own flag,
    e.g. ``fit_info.reproduces``, says the same)."""


class ModelWarning(CBOptWarning):
    """A robot description was loaded with a repair that the message names (e.g. a
    published home posture outside the robot's own joint limits, moved inside them)."""


class FitWarning(CBOptWarning):
    """A fitted movement does not reproduce its demonstration within the fit's tolerance."""

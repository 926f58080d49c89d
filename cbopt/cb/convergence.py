"""The Control Basis convergence predicate of a controller: X, −, 0 or 1.

- ``X``: not running (not in the composite being executed, or never started);
- ``−``: running but undefined — the controller has no reference (no target set);
- ``0``: running, not converged;
- ``1``: converged — its potential φ has stopped changing *because the controller stopped
  asking for change*.

"Stopped changing" alone cannot tell convergence from a blocked run: a hand pressed
against an obstacle also has a flat potential. What differs is the command: at a
(possibly constrained) minimum of φ the hierarchical QP gives the controller no motion,
while a blocked controller keeps commanding motion that does not happen. So, over a
window of the last ``w`` samples (never one sample), with ``φ̂ = max(φ_peak, floor)``
the largest potential seen since the start:

    flat:    max φ − min φ              ≤ tolerance · φ̂     (the potential did not change)
    quiet:   Σ Δt · (−φ̇_cmd)⁺            ≤ tolerance · φ̂     (and the command did not ask)

where ``φ̇_cmd = ∇φ · q̇_cmd`` is the rate of change the commanded motion predicts. The
predicate is 1 when both hold (and the reference, if any, has settled), else 0; flat but
not quiet is *blocked*, reported by :attr:`ConvergencePredicate.blocked`. A converged
controller whose potential rises again (a disturbance, a moved target) returns to 0.

A predicate is the state of a *run* of a controller, not of the controller: the
:class:`~cbopt.cb.HierarchicalQP` keeps one per running controller
(:meth:`~cbopt.cb.HierarchicalQP.status`, :meth:`~cbopt.cb.HierarchicalQP.blocked`), fed by
:meth:`~cbopt.cb.Controller.convergence_sample` each tick; the controller carries only
its :class:`ConvergenceSettings`.
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass
from enum import StrEnum

from cbopt.errors import InputError
from cbopt.fields import documented


class Status(StrEnum):
    """Value of the convergence predicate (``str(status)`` is the Control Basis symbol)."""

    NOT_RUNNING = "X"
    UNDEFINED = "−"
    MOVING = "0"
    CONVERGED = "1"


@documented
@dataclass(frozen=True)
class ConvergenceSettings:
    """When a potential counts as converged (see the module docstring)."""

    window: int = 10
    """Number of samples the flat and quiet tests look back over (≥ 2)."""
    tolerance: float = 1e-4
    """Flatness and quietness, relative to the largest potential seen since the start
    (with a first-order law of gain k sampled every dt, the predicate turns 1 once
    φ/φ_peak ≲ tolerance / (1 − (1 − k dt)^(2(window−1))))."""
    floor: float = 1e-10
    """Smallest potential scale, in the potential's units (so a controller that starts at
    its minimum converges instead of comparing zero with zero)."""

    def __post_init__(self) -> None:
        if int(self.window) != self.window or self.window < 2:
            raise InputError(f"window must be an integer ≥ 2, got {self.window!r}")
        if not (self.tolerance > 0 and self.floor > 0):
            raise InputError("tolerance and floor must be > 0")


class ConvergencePredicate:
    """The running state of one controller's predicate, fed one sample per control tick;
    ``settings`` (:class:`ConvergenceSettings`, the defaults if ``None``) say when it
    converges."""

    def __init__(self, settings: ConvergenceSettings | None = None) -> None:
        self.settings = settings or ConvergenceSettings()
        self._potentials: deque[float] = deque(maxlen=self.settings.window)
        self._commanded: deque[float] = deque(maxlen=self.settings.window - 1)
        self._peak = 0.0
        self._status = Status.NOT_RUNNING
        self._blocked = False

    @property
    def status(self) -> Status:
        """The current value."""
        return self._status

    @property
    def blocked(self) -> bool:
        """Running, potential flat, yet still commanding change (see the module docstring)."""
        return self._blocked

    @property
    def samples(self) -> int:
        """Samples in the window so far."""
        return len(self._potentials)

    def stop(self) -> None:
        """The controller left the running composite: ``X``, history cleared."""
        self._potentials.clear()
        self._commanded.clear()
        self._peak = 0.0
        self._status = Status.NOT_RUNNING
        self._blocked = False

    def undefined(self) -> Status:
        """The controller runs without a reference this tick: ``−``, history cleared."""
        self.stop()
        self._status = Status.UNDEFINED
        return self._status

    def update(
        self, potential: float, commanded_decrease: float, *, settled: bool = True
    ) -> Status:
        """Add one sample: the potential φ now, and ``Δt·(−φ̇_cmd)`` the decrease the
        command of this tick predicts (negative if it predicts an increase). ``settled``
        is false while the controller's reference is still moving."""
        s = self.settings
        potentials = self._potentials
        potentials.append(potential)
        if potential > self._peak:
            self._peak = potential
        self._commanded.append(commanded_decrease if commanded_decrease > 0.0 else 0.0)
        if len(potentials) < s.window:
            self._status, self._blocked = Status.MOVING, False
            return self._status
        bound = s.tolerance * (self._peak if self._peak > s.floor else s.floor)
        flat = max(potentials) - min(potentials) <= bound
        quiet = sum(self._commanded) <= bound
        self._blocked = flat and not quiet
        self._status = Status.CONVERGED if flat and quiet and settled else Status.MOVING
        return self._status

r"""Subgoal enforcement: hold the DMP's phase at each subgoal until its predicate holds.

A DMP run to completion may miss a subgoal — a small error in its goal and the hands close
beside the box — and carry on as if it had not. :class:`SubgoalEnforcer` runs the DMP
online (:meth:`cbopt.dmp.DMPRun.step`, notation :mod:`cbopt.dmp`) and, at the movement time
``t_i`` of each :class:`~cbopt.dmp.subgoals.Subgoal` (a partial step lands on it exactly),
holds the phase (rate 0) while it checks the subgoal's predicate every tick. While held,
the commanded reference ``r = x + c`` is pulled towards the subgoal's positions ``q_i`` by
a correction ``c`` that follows the first-order law (exact per step ``Δt``)::

    ċ = k (q_i − x − c)          c ← c + (1 − e^{−k Δt}) (q_i − x − c)

When the predicate holds (for ``dwell`` seconds) the phase runs on; after ``max_wait``
seconds it runs on anyway and the subgoal is reported as timed out. The correction found at
a subgoal is carried unchanged to the next one (where it is found again), and after the
last it fades with the phase, ``c(s) = c_last s / s_last``, so the movement still ends at
its goal. Without a miss the correction stays near zero and the run is the DMP's own.

Each subgoal's outcome — reached or timed out, when the phase arrived and how long it
waited, how far the reference still was from the box — is a :class:`SubgoalOutcome` in the
:class:`EnforcementReport`, with the matching :class:`~cbopt.trajectory.Event` s
(``subgoal_hold``, ``subgoal_reached``, ``subgoal_timeout``). The enforcer is pure
mathematics on arrays; :mod:`cbopt.execution.enforcement` runs it in the simulator (a
computed-torque tracker follows the reference, the predicates read the sensors).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any, NamedTuple

import numpy as np
from numpy.typing import ArrayLike

from cbopt.checks import FloatArray, as_vector, positive
from cbopt.dmp.dmp import DMP
from cbopt.dmp.online import StepResult
from cbopt.dmp.subgoals import Subgoal, SubgoalCheck
from cbopt.errors import InputError, ShapeError, UnknownNameError
from cbopt.trajectory import Event

#: Subgoals closer than this to the current movement time are arrived at (s).
_ARRIVAL = 1e-9


@dataclass(frozen=True)
class EnforcementSettings:
    """How subgoals are enforced (module docstring): ``max_wait`` the longest hold at one
    subgoal (s), ``gain`` ``k`` of the correction (1/s), ``dwell`` how long the predicate
    must hold without a break before the phase runs on (s)."""

    max_wait: float = 2.0
    gain: float = 4.0
    dwell: float = 0.0

    def __post_init__(self) -> None:
        positive(self.max_wait, "EnforcementSettings.max_wait")
        positive(self.gain, "EnforcementSettings.gain", allow_zero=True)
        positive(self.dwell, "EnforcementSettings.dwell", allow_zero=True)
        if self.dwell > self.max_wait:
            raise InputError(
                f"EnforcementSettings.dwell ({self.dwell} s) exceeds max_wait ({self.max_wait} s)"
            )


class SubgoalOutcome(NamedTuple):
    """One subgoal's enforcement: ``name``, its movement ``time`` (s), the wall time the
    phase ``arrived`` there, the ``wait`` it was held (s), whether it was ``reached``
    (else it timed out), and ``error``, the reference's :meth:`Subgoal.violation` when the
    phase ran on (rad)."""

    name: str
    time: float
    arrived: float
    wait: float
    reached: bool
    error: float


@dataclass(frozen=True)
class EnforcementReport:
    """The outcomes of the subgoals the phase has arrived at, in order, and the events."""

    outcomes: tuple[SubgoalOutcome, ...]
    events: tuple[Event, ...]

    @property
    def reached(self) -> tuple[str, ...]:
        return tuple(o.name for o in self.outcomes if o.reached)

    @property
    def timed_out(self) -> tuple[str, ...]:
        return tuple(o.name for o in self.outcomes if not o.reached)

    @property
    def total_wait(self) -> float:
        """Seconds the phase was held in all (s)."""
        return float(sum(o.wait for o in self.outcomes))

    def outcome(self, name: str) -> SubgoalOutcome:
        for o in self.outcomes:
            if o.name == name:
                return o
        raise UnknownNameError("subgoal outcome", name, [o.name for o in self.outcomes])


class _Hold(NamedTuple):
    index: int  # type: ignore[assignment]  # shadows tuple.index, which nothing calls
    arrived: float
    wait: float
    held_for: float


class SubgoalEnforcer:
    """Runs ``dmp`` online and enforces ``subgoals`` (module docstring).

    The enforcer steps its own online run of ``dmp`` (:meth:`DMP.start`; the DMP is not
    changed); ``x0``, ``goal``, ``tau`` choose the movement as for :meth:`DMP.start`, and
    ``settings`` (:class:`EnforcementSettings`, the defaults if ``None``) how long and
    how hard a subgoal is waited for.
    Every subgoal must have the DMP's ``n_dof`` and a time within ``[0, τ]``; unnamed
    ones are called ``subgoal 1`` … After each :meth:`step` the commanded reference is
    :attr:`reference` (a :class:`~cbopt.dmp.online.StepResult`: ``x``, ``v``, ``a`` with
    respect to wall time).
    """

    def __init__(
        self,
        dmp: DMP,
        subgoals: Sequence[Subgoal],
        settings: EnforcementSettings | None = None,
        *,
        x0: ArrayLike | None = None,
        goal: ArrayLike | None = None,
        tau: float | None = None,
    ) -> None:
        if not isinstance(dmp, DMP):
            raise InputError(f"dmp must be a DMP, got {type(dmp).__name__}")
        self.settings = EnforcementSettings() if settings is None else settings
        if not isinstance(self.settings, EnforcementSettings):
            raise InputError(
                f"settings must be EnforcementSettings, got {type(self.settings).__name__}"
            )
        self._run = dmp.start(x0, goal, tau)
        state = self._run.state
        tau = tau if tau is not None else dmp.tau
        if tau is None:  # dmp.start above needs one too
            raise InputError("the DMP has no tau: fit it or give tau")
        self.tau = float(tau)
        self.subgoals = self._checked(subgoals)
        self._decay = dmp.alpha / self.tau
        self._t_move = 0.0
        self._t = 0.0
        self._c = np.zeros(dmp.n_dof)
        self._c_last: FloatArray | None = None
        self._s_last = 1.0
        self._next = 0
        self._hold: _Hold | None = None
        self._outcomes: list[SubgoalOutcome] = []
        self._events: list[Event] = []
        self._fresh: list[Event] = []
        self.reference = StepResult(state.x.copy(), state.v.copy(), np.zeros(dmp.n_dof))

    def _checked(self, subgoals: Sequence[Subgoal]) -> tuple[Subgoal, ...]:
        named = []
        for i, sg in enumerate(subgoals):
            if not isinstance(sg, Subgoal):
                raise InputError(f"subgoal {i + 1} must be a Subgoal, got {type(sg).__name__}")
            if sg.n_dof != self._run.n_dof:
                raise ShapeError(
                    f"subgoal {sg.name or i + 1!r} has {sg.n_dof} DOF, the DMP {self._run.n_dof}"
                )
            if sg.time > self.tau + _ARRIVAL:
                raise InputError(
                    f"subgoal {sg.name or i + 1!r} at {sg.time:g} s lies after the movement's "
                    f"end τ = {self.tau:g} s"
                )
            named.append(sg if sg.name else Subgoal(sg.time, sg.q, sg.tol, f"subgoal {i + 1}",
                                                    sg.predicate))  # fmt: skip
        return tuple(sorted(named, key=lambda sg: sg.time))

    # ------------------------------------------------------------------ state
    @property
    def movement_time(self) -> float:
        """The DMP's own clock (s): wall time minus the holds."""
        return self._t_move

    @property
    def holding(self) -> Subgoal | None:
        """The subgoal the phase is held at, or ``None``."""
        return None if self._hold is None else self.subgoals[self._hold.index]

    @property
    def correction(self) -> FloatArray:
        """The correction ``c`` added to the DMP's output (rad)."""
        return self._c.copy()

    @property
    def finished(self) -> bool:
        """Whether the movement has run to ``τ`` with every subgoal dealt with."""
        return self._hold is None and self._next == len(self.subgoals) and self._t_move >= self.tau

    def report(self) -> EnforcementReport:
        return EnforcementReport(tuple(self._outcomes), tuple(self._events))

    def pop_events(self) -> list[Event]:
        """The events since the last call (for :meth:`cbopt.sim.Simulator.run`'s log)."""
        fresh, self._fresh = self._fresh, []
        return fresh

    def _emit(self, kind: str, sg: Subgoal, **data: Any) -> None:
        event = Event(self._t, kind, sg.name, {"movement_time": sg.time, **data})
        self._events.append(event)
        self._fresh.append(event)

    # ------------------------------------------------------------------ stepping
    def step(self, dt: float, x: ArrayLike | None = None, sensors: Any = None) -> StepResult:
        """Advance by ``dt`` s of wall time and return the new :attr:`reference`. ``x``
        ``(n_dof,)`` are the measured positions of the DMP's DOF and ``sensors`` what the
        predicates read (default: the reference itself, no sensors)."""
        dt = positive(dt, "dt")
        measured = self.reference.x if x is None else as_vector(x, "x", self._run.n_dof)
        if self._hold is not None and self._judge(measured, sensors, dt):
            self.reference = self._held(dt)
        else:
            self.reference = self._advance(dt)
        self._t += dt
        return self.reference

    def _judge(self, measured: FloatArray, sensors: Any, dt: float) -> bool:
        """Check the held subgoal; ``True`` while the phase stays held."""
        hold = self._hold
        assert hold is not None
        sg = self.subgoals[hold.index]
        holds = sg.holds(SubgoalCheck(self._t, measured, self.reference.x, sensors))
        held_for = hold.held_for + dt if holds else 0.0
        s = self.settings
        reached = holds and held_for >= s.dwell
        if not reached and hold.wait < s.max_wait:
            self._hold = hold._replace(wait=hold.wait + dt, held_for=held_for)
            return True
        error = sg.violation(self.reference.x)
        self._outcomes.append(SubgoalOutcome(sg.name, sg.time, hold.arrived, hold.wait,
                                             reached, error))  # fmt: skip
        self._emit("subgoal_reached" if reached else "subgoal_timeout", sg,
                   wait=hold.wait, error=error)  # fmt: skip
        self._hold = None
        self._c_last, self._s_last = self._c.copy(), self._run.s
        return False

    def _held(self, dt: float) -> StepResult:
        """One tick at rate 0 with the correction pulled towards the subgoal."""
        sg = self.subgoals[self._hold.index]  # type: ignore[union-attr]  # set while holding
        x = self._run.step(dt, 0.0).x
        gap = sg.q - x - self._c
        delta = -math.expm1(-self.settings.gain * dt) * gap
        self._c = self._c + delta
        return StepResult(x + self._c, delta / dt, np.zeros_like(x))

    def _advance(self, dt: float) -> StepResult:
        """One tick of the movement, landing exactly on the next subgoal's time."""
        rate = 1.0
        arrive = None
        if self._next < len(self.subgoals):
            t_sg = self.subgoals[self._next].time
            if self._t_move + dt >= t_sg - _ARRIVAL:
                rate, arrive = max(t_sg - self._t_move, 0.0) / dt, self._next
        out = self._run.step(dt, rate)
        self._t_move += rate * dt
        v = out.v
        if self._c_last is not None and self._next >= len(self.subgoals):
            fade = self._run.s / self._s_last
            self._c = self._c_last * fade
            v = v - self._decay * rate * self._c
        if arrive is not None:
            self._next += 1
            self._hold = _Hold(arrive, self._t + dt, 0.0, 0.0)
            self._emit("subgoal_hold", self.subgoals[arrive])
        return StepResult(out.x + self._c, v, out.a)

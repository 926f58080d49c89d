r"""One online DMP run watched by an :class:`~cbopt.dmp.monitor.ErrorMonitor` and recovered
by a policy of :mod:`cbopt.dmp.recovery`: the per-tick logic, without a simulator.

Each control tick :meth:`Supervisor.tick` receives the measured state ``x_t`` (the DMP's
DOF) and returns the reference ``(x, ẋ, ẍ)`` to track. In the nominal mode it compares
``x_t`` with the desired state ``x'_t = x_DMP(s_t) + o(s_t)`` — the DMP's own state plus,
optionally, the :class:`NominalOffset` ``o`` that an unobstructed execution measured at the
same phase (a tracker lags its reference, a hand squeezing a box stays short of it; after
Pastor et al. 2011, who compare a skill's sensor traces with those of its successful
executions) — then advances the DMP by one tick. On a detection it runs the policy:

``"reversing"``  the phase runs backwards for the monitor's ``k`` ticks (rate −1); then
                 the logged state of tick ``t − k`` is restored exactly (``restore(2k)``)
``"holding"``    the restored posture is held (``ẋ = ẍ = 0``) for ``hold`` seconds, then
                 the monitor is reset and the DMP plays forwards again
``"deflecting"`` nominal stepping with the contact-dependent offset of
                 :class:`~cbopt.dmp.recovery.Deflection` added to the reference, until
                 the reference has passed the contact and the offset has faded out
``"blocked"``    the retries are spent: back up once more, then hold for good
``"done"``       the DMP reached ``τ`` (its movement time ``−τ ln s / α``); it plays on,
                 unmonitored, converging onto its goal

Every detection and recovery is an :class:`~cbopt.trajectory.Event` (:meth:`pop_events`):
``detected``, ``reversal_start``, ``reversal_end`` (with the restored state),
``resumed``, ``deflection_start``, ``rejoined``, ``blocked``, ``completed``.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from math import sqrt as _sqrt
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from cbopt.checks import FloatArray, as_array, positive, strictly_increasing
from cbopt.dmp.dmp import DMP
from cbopt.dmp.monitor import ErrorMonitor
from cbopt.dmp.online import StepResult
from cbopt.dmp.recovery import ContactMemory, Deflection, PhaseReversal
from cbopt.errors import InputError, ShapeError
from cbopt.trajectory import Event

MODES = ("nominal", "reversing", "holding", "deflecting", "blocked", "done")
OUTCOMES = ("running", "completed", "blocked")


class NominalOffset:
    """``o(s)``: the measured-minus-reference offset an unobstructed execution showed at
    each movement time ``t_m = −τ ln s / α`` (s), sampled on ``t`` ``(n,)`` with values
    ``offset`` ``(n, n_dof)``; looked up at the nearest sample (clamped at the ends), or
    tabulated per control tick (:meth:`per_tick`)."""

    def __init__(self, t: ArrayLike, offset: ArrayLike) -> None:
        t = strictly_increasing(t, "t")
        if t.size < 2:
            raise InputError(f"a nominal offset needs at least 2 samples, got {t.size}")
        self.t = t
        self.offset = as_array(offset, "offset", (t.size, None))
        steps = np.diff(t)
        if np.ptp(steps) > 1e-6 * steps.mean():
            raise InputError("the nominal offset must be sampled on a uniform grid")
        self._t0, self._step, self._last = float(t[0]), float(steps.mean()), t.size - 1
        self._rows = tuple(self.offset)

    @property
    def n_dof(self) -> int:
        return int(self.offset.shape[1])

    def at(self, t_m: float) -> FloatArray:
        """The offset at movement time ``t_m`` (s)."""
        i = int((t_m - self._t0) / self._step + 0.5)
        return self._rows[0 if i < 0 else (self._last if i > self._last else i)]

    def per_tick(self, dt: float) -> tuple[FloatArray, ...]:
        """The offsets at ``t_m = 0, dt, 2 dt …`` up to the last sample (read-only)."""
        n = max(int(self.t[-1] / positive(dt, "dt")) + 1, 1)
        index = np.floor((np.arange(n) * dt - self._t0) / self._step + 0.5).astype(np.int64)
        rows = self.offset[np.clip(index, 0, self._last)]
        rows.flags.writeable = False
        return tuple(rows)


class Supervisor:
    """The monitored, recoverable online run of ``dmp`` (module docstring).

    ``dt`` is the control tick (s); ``recovery`` a :class:`PhaseReversal`, a
    :class:`Deflection`, or ``None`` (detections are only logged); ``nominal`` an optional
    :class:`NominalOffset`; ``reset`` keyword arguments of :meth:`DMP.start` (``x0``,
    ``goal``, ``tau``, ``v0``). The supervisor's own online run of the DMP is :attr:`run`
    (its history long enough for a reversal); the DMP itself is not changed.
    """

    def __init__(
        self,
        dmp: DMP,
        monitor: ErrorMonitor,
        recovery: PhaseReversal | Deflection | None,
        *,
        dt: float,
        nominal: NominalOffset | None = None,
        reset: Mapping[str, Any] | None = None,
    ) -> None:
        if not isinstance(dmp, DMP) or not dmp.is_fitted:
            raise InputError("dmp must be a fitted DMP")
        if not isinstance(monitor, ErrorMonitor):
            raise InputError(f"monitor must be an ErrorMonitor, got {monitor!r}")
        if recovery is not None and not isinstance(recovery, PhaseReversal | Deflection):
            raise InputError(
                f"recovery must be a PhaseReversal, a Deflection or None, got {recovery!r}"
            )
        if monitor.n_dof not in (None, dmp.n_dof):
            raise ShapeError(f"the monitor watches {monitor.n_dof} DOF, the DMP has {dmp.n_dof}")
        if nominal is not None and nominal.n_dof != dmp.n_dof:
            raise ShapeError(f"the nominal offset has {nominal.n_dof} DOF, the DMP {dmp.n_dof}")
        self.dmp, self.monitor, self.recovery, self.nominal = dmp, monitor, recovery, nominal
        self.dt = positive(dt, "dt")
        reset = dict(reset or {})
        reset.setdefault("history_length", max(2 * monitor.k + 2, 1000))
        self.run = dmp.start(**reset)
        start = self.run.state
        self._step = self.run.step
        # the norm test takes ‖x − x'‖ straight (the difference is formed here, so its
        # shape and type need no checking per tick)
        self._norm = monitor.mode == "norm"
        self._update: Callable[[Any], bool] = (  # the error's norm, or the difference
            monitor.update_norm if self._norm else monitor.update_difference
        )
        tau = reset.get("tau") or dmp.tau
        if tau is None:  # dmp.start above needs one too
            raise InputError("the DMP has no tau: fit it or give reset={'tau': ...}")
        self._tau = positive(tau, "tau")
        self._alpha = dmp.alpha
        self._n = dmp.n_dof
        self._zero = np.zeros(self._n)
        self._current = StepResult(start.x, start.v, self._zero)
        self.mode = "nominal"
        self.outcome = "running"
        self.reversals = 0
        self.deflections = 0
        self.detections = 0
        self.contacts: list[ContactMemory] = []
        self._weight = 0.0  # w of eq. (1) of the current deflection
        self._events: list[Event] = []
        self._countdown = 0
        self._ticks = 0  # ticks since the start (event times: ticks · dt, the simulator's clock)
        self._i = 0  # movement time in ticks: +1 forwards, −1 backwards (t_m = i dt)
        self._end = round(self._tau / self.dt)  # the tick at which t_m = τ
        # the offsets per movement tick, the last repeated up to the end (nominal mode never
        # looks further; the "done" mode is not monitored)
        self._offsets = () if nominal is None else nominal.per_tick(self.dt)
        if self._offsets:
            self._offsets += (self._offsets[-1],) * max(self._end + 1 - len(self._offsets), 0)
        self._deflection = recovery if isinstance(recovery, Deflection) else (
            recovery.then if isinstance(recovery, PhaseReversal) else None
        )  # fmt: skip
        self._then_block = False

    # ------------------------------------------------------------------ reading
    @property
    def tau(self) -> float:
        """The time scale of the run (s)."""
        return self._tau

    @property
    def needs_contacts(self) -> bool:
        """Whether :meth:`tick` needs the configuration and the contact forces (a
        :class:`Deflection` is part of the policy)."""
        return self._deflection is not None

    @property
    def movement_time(self) -> float:
        """The DMP's own clock ``t_m = −τ ln s / α`` (s): it runs back during a reversal."""
        return self._i * self.dt

    @property
    def finished(self) -> bool:
        """Whether the run is over (the DMP done, or blocked and backed off)."""
        return self.mode == "done" or (self.mode == "blocked" and self._countdown <= 0)

    @property
    def compared(self) -> FloatArray:
        """The DMP state the next tick compares the measured state with (in the nominal
        and deflecting modes; the reference being held or retraced otherwise)."""
        return self._current.x

    @property
    def reference(self) -> StepResult:
        """The reference ``(x, ẋ, ẍ)`` for now: the state the next tick compares with (the
        DMP's, or the one being held or retraced), with its velocity and acceleration."""
        return self._current

    def desired(self, x: FloatArray) -> FloatArray:
        """``x'_t``: the DMP state ``x`` plus the nominal offset at the current phase."""
        if self.nominal is None:
            return x
        return x + self._offset()

    def _offset(self) -> FloatArray:
        return self._offsets[min(self._i, len(self._offsets) - 1)]

    def pop_events(self) -> list[Event]:
        """The detections and recoveries since the last call."""
        events, self._events = self._events, []
        return events

    def _emit(self, kind: str, **data: Any) -> None:
        self._events.append(Event(self._ticks * self.dt, kind, "supervisor", data))

    # ------------------------------------------------------------------ the tick
    def tick(
        self,
        x_measured: FloatArray,
        q: FloatArray | None = None,
        forces: Mapping[str, FloatArray] | None = None,
    ) -> StepResult:
        """One control tick: the measured state of the DMP's DOF ``x_measured`` (and, for a
        :class:`Deflection`, the full configuration ``q`` and the contact ``forces``) in,
        the reference to track until the next tick out."""
        mode = self.mode
        if mode == "nominal":
            d = x_measured - self._current.x  # x − x' (the offset below, if any)
            if self._offsets:
                d -= self._offsets[self._i]
            if self._update(_sqrt(d.dot(d)) if self._norm else d):
                self._detected(x_measured, q, forces)
            else:
                self._current = self._step(self.dt)
                i = self._i = self._i + 1
                if i >= self._end:
                    self._finish()
        elif mode == "deflecting":
            self._deflect(x_measured, q, forces)
        elif mode == "done":  # unmonitored: the DMP converges onto its goal
            self._current = self._step(self.dt)
            self._i += 1
        else:
            self._recovering()
        self._ticks += 1
        return self._current

    def _finish(self) -> None:
        self.mode, self.outcome = "done", "completed"
        self._emit("completed", reversals=self.reversals, deflections=self.deflections)

    def _detected(self, x_measured: FloatArray, q: FloatArray | None, forces) -> None:
        self.detections += 1
        increase = self.monitor.increase
        self._emit("detected", increase=np.asarray(increase).tolist(),
                   movement_time=self.movement_time)  # fmt: skip
        policy = self.recovery
        if isinstance(policy, PhaseReversal) and self.reversals < policy.max_retries:
            self._start_reversal()
        elif self._deflection is not None and self.deflections < self._deflection.max_deflections:
            self._start_deflection(q, forces)
        elif policy is None:
            self.monitor.reset()
            self._current = self._step(self.dt)
            self._i += 1
            if self._i >= self._end:
                self._finish()
        else:
            self._block()

    def _start_reversal(self) -> None:
        self.reversals += 1
        self.mode, self._countdown = "reversing", self.monitor.k
        self._emit("reversal_start", retry=self.reversals, from_phase=self.run.s)
        self._recovering()

    def _block(self) -> None:
        self.outcome = "blocked"
        self._emit("blocked", reversals=self.reversals, deflections=self.deflections)
        self.mode, self._countdown = "reversing", self.monitor.k
        self._then_block = True
        self._recovering()

    def _recovering(self) -> None:
        """A tick of ``"reversing"`` / ``"holding"`` / ``"blocked"``."""
        if self.mode == "reversing":
            if self._countdown > 0:
                self._current = self._step(self.dt, -1.0)
                self._i -= 1
                self._countdown -= 1
                return
            k = self.monitor.k
            state = self.run.restore(2 * k)  # the logged state of tick i (= t − k)
            self._current = StepResult(state.x, self._zero, self._zero)
            self._emit("reversal_end", phase=state.s, x=state.x.tolist())
            hold = self.recovery.hold if isinstance(self.recovery, PhaseReversal) else 0.0
            self.mode = "blocked" if self._then_block else "holding"
            self._countdown = round(hold / self.dt)
            return
        self._countdown -= 1
        if self.mode == "holding" and self._countdown <= 0:
            self.monitor.reset()
            self.mode = "nominal"
            self._emit("resumed", phase=self.run.s)

    # ------------------------------------------------------------------ deflection
    def _start_deflection(self, q: FloatArray | None, forces) -> None:
        if q is None or forces is None:
            raise InputError("a Deflection needs the full configuration q and the contact forces")
        memory = self._deflection.remember(q, self._current.x, forces)  # type: ignore[union-attr]  # _detected checked it
        if memory is None:  # blocked without a felt contact: nothing to go around
            self._block()
            return
        self.deflections += 1
        self.contacts.append(memory)
        self._weight = 0.0
        self.monitor.reset()
        self.mode = "deflecting"
        self._emit("deflection_start", link=memory.link, force=memory.force,
                   normal=memory.normal.tolist(), tangent=memory.tangent.tolist())  # fmt: skip
        self._deflect(None, q, forces)

    def _deflect(self, x_measured: FloatArray | None, q: FloatArray | None, forces) -> None:
        """Nominal stepping with the detour of the remembered contact added (eq. 2 of
        :mod:`cbopt.dmp.recovery`); the monitor keeps watching the deflected reference
        (afresh whenever the detour has moved: the robot lags a moving detour).
        Once the reference has left the contact's neighbourhood and the detour has faded
        out, the movement has rejoined the DMP: back to the nominal mode."""
        if q is None:  # every deflecting tick needs it (needs_contacts)
            raise InputError("a Deflection needs the full configuration q and the contact forces")
        policy: Deflection = self._deflection  # type: ignore[assignment]  # set: deflecting
        if x_measured is not None and self.monitor.update(
            x_measured, self.desired(self._current.x)
        ):
            self._detected(x_measured, q, forces)
            return
        step = self._step(self.dt)
        self._i += 1
        q_ref = policy.with_dmp_posture(q, step.x)
        memory = self.contacts[-1]
        gap = float(np.linalg.norm(policy.robot.frame_position(q_ref, memory.link) - memory.point))
        target, w = policy.target_weight(gap), self._weight
        rate = self.dt / policy.ramp
        if target != w:  # the detour moves: the robot lags it, so the errors start afresh
            self.monitor.reset()
        w = self._weight = min(target, w + rate) if target > w else max(target, w - rate)
        if w > 0.0:
            self._current = StepResult(step.x + policy.offset(q_ref, memory, w), step.v, step.a)
        else:
            self._current = step
        if w == 0.0 and target == 0.0:
            self.mode = "nominal"
            self.monitor.reset()
            self._emit("rejoined", link=memory.link)
        if self._i >= self._end and w == 0.0:  # the nominal mode runs only before τ
            self._finish()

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
``"retreating"`` the retries are spent: the run is blocked; back up once more (the same
                 ``k`` ticks, but no retry: ``retreat_start`` / ``retreat_end``), then
``"blocked"``    hold for good
``"done"``       the DMP reached ``τ`` (its movement time ``−τ ln s / α``); it plays on,
                 unmonitored, converging onto its goal

Every detection and recovery is an :class:`~cbopt.trajectory.Event` (:meth:`pop_events`):
``detected``, ``reversal_start``, ``reversal_end`` (with the restored state),
``resumed``, ``deflection_start``, ``rejoined``, ``blocked``, ``retreat_start``,
``retreat_end``, ``completed``. :attr:`Supervisor.reversals` counts the retries (the
``reversal_end`` events), :attr:`Supervisor.retreats` the final back-off (0 or 1).

Beside the report's position-error test, an optional :class:`~cbopt.dmp.monitor.ForceBound`
(``force_bound``) detects a link pressed beyond its contact-force bound at once — the same
recovery follows; the ``detected`` event says which test fired (``cause``: ``"error"`` or
``"force"``, with the link and its force). Without it, the report's test alone decides.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from math import sqrt as _sqrt
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from cbopt.checks import FloatArray, as_array, positive, strictly_increasing
from cbopt.dmp.dmp import DMP
from cbopt.dmp.monitor import ErrorMonitor, ForceBound
from cbopt.dmp.online import StepResult
from cbopt.dmp.recovery import ContactMemory, Deflection, PhaseReversal
from cbopt.errors import InputError, ShapeError
from cbopt.trajectory import Event

MODES = ("nominal", "reversing", "holding", "deflecting", "blocked", "done", "retreating")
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

    ``monitor`` is the :class:`ErrorMonitor` that watches the tracking error, ``dt`` the
    control tick (s); ``force_bound`` an optional :class:`ForceBound` that also detects a
    link pressing harder than expected; ``recovery`` a :class:`PhaseReversal`, a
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
        force_bound: ForceBound | None = None,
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
        if force_bound is not None and not isinstance(force_bound, ForceBound):
            raise InputError(f"force_bound must be a ForceBound, got {force_bound!r}")
        self.dmp, self.monitor, self.recovery, self.nominal = dmp, monitor, recovery, nominal
        self.force_bound = force_bound
        self._force_links: tuple[str, ...] = ()
        # per movement tick, per link, the squared force magnitude beyond which the link
        # presses too hard: (limit + nominal force)² (plain floats: the per-tick test)
        self._force_thresholds: tuple[tuple[float, ...], ...] = ()
        self._pressing = 0  # consecutive ticks beyond the force bound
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
        self.retreats = 0
        self.deflections = 0
        self.detections = 0
        self.contacts: list[ContactMemory] = []
        self._weight = 0.0  # w of eq. (1) of the current deflection
        self._events: list[Event] = []
        self._countdown = 0
        self._back = 0  # ticks of the current back-up
        self._ticks = 0  # ticks since the start (event times: ticks · dt, the simulator's clock)
        self._i = 0  # movement time in ticks: +1 forwards, −1 backwards (t_m = i dt)
        self._end = round(self._tau / self.dt)  # the tick at which t_m = τ
        # the offsets per movement tick, the last repeated up to the end (nominal mode never
        # looks further; the "done" mode is not monitored)
        self._offsets = () if nominal is None else nominal.per_tick(self.dt)
        if self._offsets:
            self._offsets += (self._offsets[-1],) * max(self._end + 1 - len(self._offsets), 0)
        if force_bound is not None:
            self._force_links = force_bound.links
            limits = np.array(list(force_bound.limits.values()))
            felt = (np.zeros((1, limits.size)) if force_bound.nominal is None
                    else np.array(force_bound.nominal.per_tick(self.dt)))  # fmt: skip
            self._force_thresholds = tuple(map(tuple, ((felt + limits) ** 2).tolist()))
        self._deflection = recovery if isinstance(recovery, Deflection) else (
            recovery.then if isinstance(recovery, PhaseReversal) else None
        )  # fmt: skip

    # ------------------------------------------------------------------ reading
    @property
    def tau(self) -> float:
        """The time scale of the run (s)."""
        return self._tau

    @property
    def needs_contacts(self) -> bool:
        """Whether :meth:`tick` needs the configuration and the contact forces (a
        :class:`Deflection` is part of the policy, or a force bound watches)."""
        return self._deflection is not None or self.force_bound is not None

    @property
    def movement_time(self) -> float:
        """The DMP's own clock ``t_m = −τ ln s / α`` (s): it runs back during a reversal."""
        return self._i * self.dt

    @property
    def finished(self) -> bool:
        """Whether the run is over (the DMP done, or blocked and retreated)."""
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
            pressed = None if self.force_bound is None else self._pressed(forces)
            if pressed is not None:
                self._detected(x_measured, q, forces, pressed)
            elif self._update(_sqrt(d.dot(d)) if self._norm else d):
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

    def _pressed(self, forces: Mapping[str, FloatArray] | None) -> tuple[str, float] | None:
        """``(link, |f|)`` once a link has pressed beyond its bound for the window's ticks
        (:class:`~cbopt.dmp.monitor.ForceBound`), else ``None``."""
        if forces is None:
            raise InputError("a force bound needs the contact forces at every tick")
        thresholds = self._force_thresholds
        i = self._i
        squared = thresholds[i if 0 <= i < len(thresholds) else (0 if i < 0 else -1)]
        get, hit = forces.get, None
        for link, threshold in zip(self._force_links, squared, strict=True):
            f = get(link)
            if f is not None:
                x, y, z = f.tolist()
                if x * x + y * y + z * z > threshold:
                    hit = (link, _sqrt(x * x + y * y + z * z))
                    break
        self._pressing = self._pressing + 1 if hit is not None else 0
        return hit if self._pressing >= self.force_bound.window else None  # type: ignore[union-attr]

    def _detected(
        self, x_measured: FloatArray, q: FloatArray | None, forces,
        pressed: tuple[str, float] | None = None,
    ) -> None:  # fmt: skip
        self.detections += 1
        if pressed is None:
            self._emit("detected", cause="error", movement_time=self.movement_time,
                       increase=np.asarray(self.monitor.increase).tolist())  # fmt: skip
        else:
            self._emit("detected", cause="force", movement_time=self.movement_time,
                       link=pressed[0], force=pressed[1])  # fmt: skip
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

    def _back_up(self, mode: str) -> None:
        """Start running the phase back ``k`` ticks — fewer if the run has not come that
        far (a force bound can fire sooner than the error test's ``k`` ticks)."""
        self._back = min(self.monitor.k, len(self.run.states) - 1)
        self.mode, self._countdown = mode, self._back

    def _start_reversal(self) -> None:
        self.reversals += 1
        self._back_up("reversing")
        self._emit("reversal_start", retry=self.reversals, from_phase=self.run.s,
                   ticks=self._back)  # fmt: skip
        self._recovering()

    def _block(self) -> None:
        self.outcome = "blocked"
        self._emit("blocked", reversals=self.reversals, deflections=self.deflections)
        self.retreats += 1
        self._back_up("retreating")
        self._emit("retreat_start", from_phase=self.run.s, ticks=self._back)
        self._recovering()

    def _recovering(self) -> None:
        """A tick of ``"reversing"`` / ``"retreating"`` / ``"holding"`` / ``"blocked"``."""
        if self.mode in ("reversing", "retreating"):
            if self._countdown > 0:
                self._current = self._step(self.dt, -1.0)
                self._i -= 1
                self._countdown -= 1
                return
            state = self.run.restore(2 * self._back)  # the logged state of tick i − back
            self._current = StepResult(state.x, self._zero, self._zero)
            retreat = self.mode == "retreating"
            self._emit("retreat_end" if retreat else "reversal_end", phase=state.s,
                       x=state.x.tolist())  # fmt: skip
            hold = self.recovery.hold if isinstance(self.recovery, PhaseReversal) else 0.0
            self.mode = "blocked" if retreat else "holding"
            self._countdown = round(hold / self.dt)
            return
        self._countdown -= 1
        if self.mode == "holding" and self._countdown <= 0:
            self.monitor.reset()
            self._pressing = 0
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
        if x_measured is not None:
            pressed = None if self.force_bound is None else self._pressed(forces)
            if pressed is not None or self.monitor.update(
                x_measured, self.desired(self._current.x)
            ):
                self._detected(x_measured, q, forces, pressed)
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

"""One online run of a DMP: control-rate steps with a phase that can be read, set, slowed,
stopped and run backwards (notation: :mod:`cbopt.dmp`).

A :class:`DMPRun` is started by :meth:`cbopt.dmp.DMP.start`; it copies the DMP's weights,
so the DMP stays a description that any number of runs can use at once, and a run is
never affected by later changes of the DMP (a refit, new weights).

The run integrates the DMP in its own time ``t_s`` (the movement's clock, ``s = e^{−α t_s/τ}``).
A step of wall time ``dt`` at phase rate ``ρ`` advances ``t_s`` by ``h = ρ dt`` with the exact
discretisation of :mod:`cbopt.dmp.integrate`: ``ρ = 1`` plays the movement, ``0 < ρ < 1``
slows it, ``ρ = 0`` holds it, and ``ρ < 0`` retraces it backwards (``x`` returns along the
path it came by while ``s`` grows). Derivatives returned by a step are with respect to
wall time: ``ρ ẋ`` and ``ρ² ẍ``.

The phase stays within ``[MIN_PHASE, MAX_PHASE]``: forwards it decays to the smallest
normal float and stops there (the movement has long ended), backwards a step that would
take it beyond :data:`MAX_PHASE` — ``ln(10⁶)/α`` movement durations before the start, where
the attractor ``g + (x0 − g) s + f(s)`` is 10⁶ spans away — is refused with a
:class:`~cbopt.errors.NumericalError` and leaves the run as it was.
"""

from __future__ import annotations

import math
import sys
from typing import NamedTuple

import numpy as np

from cbopt.checks import FloatArray, number, positive
from cbopt.dmp.basis import Basis
from cbopt.dmp.coupling import Coupling, CouplingState, couplings_of
from cbopt.dmp.history import DMPState, History
from cbopt.dmp.integrate import Discretisation, discretise
from cbopt.dmp.limits import MotionLimits
from cbopt.errors import InputError, NumericalError

_new_tuple = tuple.__new__  # builds a StepResult without NamedTuple.__new__'s Python frame

#: Distinct step lengths ``h`` whose discretisation a run keeps at hand.
_MAX_STEP_LENGTHS = 64
#: The phase's range (module docstring).
MIN_PHASE = sys.float_info.min
MAX_PHASE = 1e6
_LOG_MAX_PHASE = math.log(MAX_PHASE)


class StepResult(NamedTuple):
    """The DMP's output after one online step, each of shape ``(n_dof,)``: position ``x``,
    velocity ``v`` and acceleration ``a`` with respect to wall time (as in a
    :class:`~cbopt.trajectory.Trajectory`). ``x`` (and at rate 1 also ``v`` and ``a``) are
    read-only views of the arrays the history keeps: copy them to modify them."""

    x: FloatArray
    v: FloatArray
    a: FloatArray


class DMPRun:
    """One online run of a DMP, started by :meth:`cbopt.dmp.DMP.start`: its own phase,
    state, clock and history.

    :meth:`DMP.start` passes the DMP's ``basis``, ``weights`` ``(n_dof, n_basis)``, gains
    ``K`` and ``D``, phase decay ``alpha``, and the movement: start ``x0``, ``goal``, time
    scale ``tau`` (s), initial velocity ``v0``, ``history_length`` and ``limits``.

    It copies the weights, start, goal and time scale it was started with; the last
    ``history_length`` states are kept (:attr:`states`, :meth:`state_at`) and any of them
    can be returned to bit for bit (:meth:`restore`). :attr:`rate` is the phase rate a
    :meth:`step` uses when it is given none (1: play the movement). With :attr:`limits`
    (:class:`~cbopt.dmp.limits.MotionLimits`) every step's rate is capped so that the
    wall-time velocity ``ρ ẋ`` and acceleration ``ρ² ẍ`` at the current state stay within
    the bounds (the phase slows where they bind; the path is the movement's own).
    :attr:`couplings` (:mod:`cbopt.dmp.coupling`) are evaluated at the start of every step:
    their rate factors multiply the step's rate (before the limits cap it), their
    accelerations are added to ``ẍ`` over the step (held; exact as an attractor shift
    ``τ² a / K``); :meth:`observe` hands them the measured positions.

    Per step the work is three small products and four vector operations: the features
    ``φ(s)`` (:meth:`Basis.features_into`: a product, ``exp``, a sum and a scaling),
    ``u = [w | x0 − g | g] @ [φ, s, 1]`` written into the state buffer, and
    ``[x, ẋ, ẍ]_{k+1} = step_matrix @ [x_k, ẋ_k, u_k, u_{k+1}]``, whose first two rows are
    copied back. The two attractor rows alternate (``parity``) so ``u`` is never copied,
    and the fresh output is stored in the history as is.
    """

    def __init__(
        self,
        basis: Basis,
        weights: FloatArray,
        *,
        K: float,
        D: float,
        alpha: float,
        x0: FloatArray,
        goal: FloatArray,
        tau: float,
        v0: FloatArray,
        history_length: int,
        limits: MotionLimits | None = None,
        coupling: Coupling | tuple[Coupling, ...] | None = None,
    ) -> None:
        n_dof, n_basis = weights.shape
        self.limits = limits
        self.couplings = couplings_of(coupling)
        self._basis = basis
        self._K, self._D, self._tau = K, D, tau
        self._x0, self._goal = x0.copy(), goal.copy()
        self._rate = 1.0
        self._decay = alpha / tau
        # u(s) = [w | x0 − g | g] @ [φ(s), s, 1]
        self._w_aug = np.hstack([weights, (x0 - goal)[:, None], goal[:, None]])
        self._features = np.empty(n_basis + 2)
        self._features[-1] = 1.0
        self._phi = self._features[:n_basis]
        self._n_basis = n_basis
        # rows: x_k, ẋ_k and the attractor samples u_k, u_{k+1} in rows 2 + parity, 3 − parity
        self._buf = np.empty((4, n_dof))
        self._rows = tuple(self._buf)  # row views, so the hot path indexes no arrays
        self._state = self._buf[:2]
        self._discs: dict[float, Discretisation] = {}
        self._history = History(history_length)
        self._load(0.0, 1.0, x0, v0, 0)
        self._record()

    def _attractor_into(self, s: float, row: int) -> None:
        """``u(s) = g + (x0 − g) s + f(s)`` into row ``row`` of the buffer."""
        self._basis.features_into(s, self._phi)
        self._features[self._n_basis] = s
        np.dot(self._w_aug, self._features, out=self._rows[row])

    def _load(self, t: float, s: float, x: FloatArray, v: FloatArray, parity: int) -> None:
        """Make ``(t, s, x, ẋ)`` the current state (without recording it)."""
        self._t, self._s, self._parity = t, s, parity
        buf = self._buf
        buf[0] = x
        buf[1] = v
        self._attractor_into(s, 2 + parity)

    def _record(self) -> None:
        """Push the current state (with the model's ``ẍ`` at it) into the history."""
        buf = self._buf
        k, d = self._K / self._tau**2, self._D / self._tau
        xva = np.stack([buf[0], buf[1], k * (buf[2 + self._parity] - buf[0]) - d * buf[1]])
        xva.flags.writeable = False
        self._history.push((self._t, self._s, xva, self._parity))

    # ------------------------------------------------------------------ reading
    @property
    def n_dof(self) -> int:
        """Number of DOF."""
        return int(self._buf.shape[1])

    @property
    def x0(self) -> FloatArray:
        """The start of this run's movement (a copy)."""
        return self._x0.copy()

    @property
    def goal(self) -> FloatArray:
        """The goal of this run's movement (a copy)."""
        return self._goal.copy()

    @property
    def tau(self) -> float:
        """The time scale of this run (s)."""
        return self._tau

    @property
    def alpha(self) -> float:
        """The phase's decay rate ``α`` (``τ ṡ = −α s``)."""
        return self._decay * self._tau

    @property
    def movement_time(self) -> float:
        """The movement's own clock ``t_m = −τ ln s / α`` (s): ``τ`` at ``s = e^{−α}``; it
        runs back while the phase runs backwards."""
        return -math.log(self._s) / self._decay

    @property
    def s(self) -> float:
        """The phase. Setting it moves the run to that phase (``x`` and ``ẋ`` stay, the
        forcing term continues from the new phase) and records the new state in the
        history; any ``s`` in ``(0, MAX_PHASE]`` (``s > 1`` lies before the start)."""
        return self._s

    @s.setter
    def s(self, value: float) -> None:
        value = number(value, "s")
        if not 0.0 < value <= MAX_PHASE:
            raise InputError(f"the phase s must lie in (0, {MAX_PHASE:g}], got {value!r}")
        self._s = max(value, MIN_PHASE)
        self._attractor_into(value, 2 + self._parity)
        self._record()

    @property
    def rate(self) -> float:
        """The phase rate ``ρ`` of a :meth:`step` that is given none (1 plays the movement,
        0 holds it, −1 runs it backwards; see the module docstring)."""
        return self._rate

    @rate.setter
    def rate(self, value: float) -> None:
        value = number(value, "rate")
        if not math.isfinite(value):
            raise InputError(f"rate must be finite, got {value!r}")
        self._rate = value

    @property
    def t(self) -> float:
        """Wall time since the start (the sum of the step lengths)."""
        return self._t

    @property
    def state(self) -> DMPState:
        """The current state ``(t, s, x, ẋ)``."""
        return self._history.state(0)

    @property
    def states(self) -> tuple[DMPState, ...]:
        """The kept states, oldest first; the last is :attr:`state`."""
        return self._history.states()

    @property
    def history_length(self) -> int:
        """The most states the run keeps."""
        return self._history.capacity

    def state_at(self, k: int) -> DMPState:
        """The state ``k`` steps (a phase change counts as one) before the current one;
        ``0 ≤ k < len(states)``."""
        return self._history.state(k)

    @property
    def couplings(self) -> tuple[Coupling, ...]:
        """The coupling terms of this run (:mod:`cbopt.dmp.coupling`); assign one, several
        or ``None`` to change them."""
        return self._couplings

    @couplings.setter
    def couplings(self, value: Coupling | tuple[Coupling, ...] | None) -> None:
        self._couplings = couplings_of(value)

    def observe(self, measured: FloatArray) -> None:
        """Hand the measured positions ``(n_dof,)`` to every coupling (phase stopping reads
        them at the next step)."""
        for coupling in self._couplings:
            coupling.observe(measured)

    # ------------------------------------------------------------------ stepping
    def step(self, dt: float, rate: float | None = None) -> StepResult:
        """Advance by ``dt`` seconds of wall time at phase rate ``rate`` (default
        :attr:`rate`) and return ``(x, v, a)`` with respect to wall time.

        ``rate = 1`` plays the movement, ``0 ≤ rate < 1`` slows or holds it and
        ``rate < 0`` runs it backwards: the phase grows and ``x`` retraces its path, so
        ``k`` steps at ``−1`` followed by ``k`` at ``+1`` return to the same state (up to
        rounding; :meth:`restore` returns exactly). Exact integration over ``rate · dt``
        (:mod:`cbopt.dmp.integrate`); each new step length costs one matrix exponential,
        the last :data:`_MAX_STEP_LENGTHS` are cached.
        """
        if type(dt) is not float or not 0.0 < dt < math.inf:  # the hot path: floats only
            dt = positive(dt, "dt")
        if rate is None:
            rate = self._rate
        elif type(rate) is not float or not math.isfinite(rate):
            rate = number(rate, "rate")
            if not math.isfinite(rate):
                raise InputError(f"rate must be finite, got {rate!r}")
        push = None
        if self._couplings:
            rate, push = self._coupled(rate)
        if self.limits is not None and rate != 0.0:
            rate = self._limited(rate, dt)
        h = rate * dt
        if h < 0.0 and math.log(self._s) - self._decay * h > _LOG_MAX_PHASE:
            raise NumericalError(
                f"a step of {dt:g} s at rate {rate:g} would take the phase from "
                f"{self._s:.6g} beyond {MAX_PHASE:g} (running backwards "
                f"{-math.log(MAX_PHASE / self._s) / self._decay:.3g} s of the movement's "
                "clock before its start); the run is left where it was"
            )
        disc = self._discs.get(h)
        if disc is None:
            if len(self._discs) >= _MAX_STEP_LENGTHS:  # a jittery clock: don't grow forever
                self._discs.clear()
            disc = self._discs[h] = discretise(self._K, self._D, self._tau, h)
        s = max(self._s * math.exp(-self._decay * h), MIN_PHASE)
        parity = self._parity
        self._attractor_into(s, 3 - parity)
        xva = np.dot(disc.step_matrix_swapped if parity else disc.step_matrix, self._buf)
        if push is not None:
            self._pushed(xva, disc, push, self._rows[3 - parity])
        self._state[...] = xva[:2]
        xva.flags.writeable = False
        self._s, self._parity = s, 1 - parity
        self._t += dt
        self._history.push((self._t, s, xva, 1 - parity))
        if rate == 1.0:
            return _new_tuple(StepResult, (xva[0], xva[1], xva[2]))
        return StepResult(xva[0], rate * xva[1], (rate * rate) * xva[2])

    def _coupled(self, rate: float) -> tuple[float, FloatArray | None]:
        """The couplings at the current state: ``rate`` times their rate factors, and the
        sum of their accelerations (``None`` when none gives one)."""
        buf = self._buf
        state = CouplingState(self._t, self._s, buf[0].copy(), buf[1].copy())
        state.x.flags.writeable = state.v.flags.writeable = False
        push: FloatArray | None = None
        for coupling in self._couplings:
            returned = coupling.rate(state)
            try:
                factor = float(returned)
            except (TypeError, ValueError):
                factor = math.nan
            if not (math.isfinite(factor) and factor >= 0):
                raise InputError(
                    f"{coupling!r}.rate() must return a finite number ≥ 0, got {returned!r}"
                )
            rate *= factor
            a = coupling.acceleration(state)
            if a is not None:
                a = np.asarray(a, dtype=np.float64)
                if a.shape != (self.n_dof,) or not np.isfinite(a).all():
                    raise InputError(
                        f"{coupling!r}.acceleration() must return {self.n_dof} finite "
                        f"values or None, got {a!r}"
                    )
                push = a.copy() if push is None else push + a
        return rate, push

    def _pushed(self, xva: FloatArray, disc: Discretisation, a: FloatArray, u: FloatArray) -> None:
        """Add a coupling acceleration ``a`` held over the step to its result ``xva``: the
        attractor shifted by ``δ = τ² a / K`` in both of the step's samples moves the state
        by ``(β0 + β1) δ``; ``ẍ`` at the new sample is the model's with the shift (``u``:
        the attractor there)."""
        shift = (self._tau * self._tau / self._K) * a
        total = disc.b0 + disc.b1
        xva[0] += total[0] * shift
        xva[1] += total[1] * shift
        k, d = self._K / self._tau**2, self._D / self._tau
        xva[2] = k * (u + shift - xva[0]) - d * xva[1]

    def _limited(self, rate: float, dt: float) -> float:
        """``rate`` lowered (keeping its sign) so that over the step the wall-time velocity
        ``ρ ẋ`` and acceleration ``ρ² ẍ`` stay within :attr:`limits`; the speed bound is
        applied to ``|ẋ| + |ẍ| |ρ| dt`` (where the step may take it), refined once."""
        limits = self.limits
        assert limits is not None
        buf = self._buf
        v = np.abs(buf[1])
        acc = np.abs((self._K / self._tau**2) * (buf[2 + self._parity] - buf[0])
                     - (self._D / self._tau) * buf[1])  # fmt: skip
        cap = abs(rate)
        with np.errstate(divide="ignore"):
            cap = min(cap, float(np.sqrt(np.min(limits.acceleration / acc))))
            for _ in range(2):
                cap = min(cap, float(np.min(limits.velocity / (v + acc * cap * dt))))
        return rate if abs(rate) <= cap else math.copysign(cap, rate)

    def restore(self, k: int) -> DMPState:
        """Return exactly (bit for bit) to the state ``k`` steps back, forgetting the ``k``
        newer ones; returns the restored state. Stepping on from it repeats the original
        steps exactly."""
        self._history.drop(k)
        t, s, xva, parity = self._history.entry(0)
        self._load(t, s, xva[0], xva[1], parity)
        return self._history.state(0)

    def __repr__(self) -> str:
        return (
            f"DMPRun(n_dof={self.n_dof}, tau={self._tau:g}, t={self._t:g}, s={self._s:g}, "
            f"rate={self._rate:g})"
        )

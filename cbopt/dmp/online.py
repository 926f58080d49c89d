"""One online run of a DMP: control-rate steps with a phase that can be read, set, slowed,
stopped and run backwards (notation: :mod:`cbopt.dmp`).

The run integrates the DMP in its own time ``t_s`` (the movement's clock, ``s = e^{−α t_s/τ}``).
A step of wall time ``dt`` at phase rate ``ρ`` advances ``t_s`` by ``h = ρ dt`` with the exact
discretisation of :mod:`cbopt.dmp.integrate`: ``ρ = 1`` plays the movement, ``0 < ρ < 1``
slows it, ``ρ = 0`` holds it, and ``ρ < 0`` retraces it backwards (``x`` returns along the
path it came by while ``s`` grows). Derivatives returned by a step are with respect to
wall time: ``ρ ẋ`` and ``ρ² ẍ``.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from cbopt.checks import FloatArray
from cbopt.dmp.basis import Basis
from cbopt.dmp.history import History
from cbopt.dmp.integrate import Discretisation, discretise
from cbopt.errors import InputError

_new_tuple = tuple.__new__  # builds a StepResult without NamedTuple.__new__'s Python frame

#: Distinct step lengths ``h`` whose discretisation a run keeps at hand.
_MAX_STEP_LENGTHS = 64


class StepResult(NamedTuple):
    """The DMP's output after one online step, each of shape ``(n_dof,)``: position ``x``,
    velocity ``v`` and acceleration ``a`` with respect to wall time (as in a
    :class:`~cbopt.trajectory.Trajectory`). ``x`` (and at rate 1 also ``v`` and ``a``) are
    read-only views of the arrays the history keeps: copy them to modify them."""

    x: FloatArray
    v: FloatArray
    a: FloatArray


class OnlineRun:
    """The mutable state of one run started by :meth:`cbopt.dmp.DMP.reset`.

    It copies the weights, start, goal and time scale it was started with; the last
    ``history_length`` states are kept in :attr:`history`.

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
    ) -> None:
        n_dof, n_basis = weights.shape
        self._basis = basis
        self._K, self._D, self._tau = K, D, tau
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
        self.history = History(history_length)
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
        self.history.push((self._t, self._s, xva, self._parity))

    @property
    def s(self) -> float:
        """The phase."""
        return self._s

    @s.setter
    def s(self, value: float) -> None:
        value = float(value)
        if not (math.isfinite(value) and value > 0.0):
            raise InputError(f"the phase s must be finite and > 0, got {value!r}")
        self._s = value
        self._attractor_into(value, 2 + self._parity)
        self._record()

    @property
    def t(self) -> float:
        """Wall time since the reset (the sum of the step lengths)."""
        return self._t

    def step(self, dt: float, rate: float = 1.0) -> StepResult:
        """Advance by ``dt`` seconds of wall time at phase rate ``rate``."""
        if not (dt > 0.0 and math.isfinite(dt)):
            raise InputError(f"dt must be finite and > 0, got {dt!r}")
        if not math.isfinite(rate):
            raise InputError(f"rate must be finite, got {rate!r}")
        h = rate * dt
        disc = self._discs.get(h)
        if disc is None:
            if len(self._discs) >= _MAX_STEP_LENGTHS:  # a jittery clock: don't grow forever
                self._discs.clear()
            disc = self._discs[h] = discretise(self._K, self._D, self._tau, h)
        s = self._s * math.exp(-self._decay * h)
        parity = self._parity
        self._attractor_into(s, 3 - parity)
        xva = np.dot(disc.step_matrix_swapped if parity else disc.step_matrix, self._buf)
        self._state[...] = xva[:2]
        xva.flags.writeable = False
        self._s, self._parity = s, 1 - parity
        self._t += dt
        self.history.push((self._t, s, xva, 1 - parity))
        if rate == 1.0:
            return _new_tuple(StepResult, (xva[0], xva[1], xva[2]))
        return StepResult(xva[0], rate * xva[1], (rate * rate) * xva[2])

    def restore(self, k: int) -> None:
        """Return exactly to the state ``k`` steps back, forgetting the ``k`` newer ones."""
        self.history.drop(k)
        t, s, xva, parity = self.history.entry(0)
        self._load(t, s, xva[0], xva[1], parity)

"""Canonical system and the Gaussian basis of the forcing term (notation: :mod:`cbopt.dmp`).

The canonical system ``τ ṡ = −α s`` with ``s(0) = 1`` has the closed form
``s(t) = exp(−α t / τ)`` (:func:`phase`). The forcing term is linear in the weights,
``f(s) = Σ_i w_i φ_i(s)`` with the features ``φ_i(s) = s ψ_i(s) / Σ_j ψ_j(s)`` and
``ψ_i(s) = exp(−h_i (s − c_i)²)`` (:class:`Basis`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import ArrayLike

from cbopt import sizes
from cbopt.checks import FloatArray, as_array, count
from cbopt.errors import InputError

#: Default decay rate of the phase: ``s(τ) = e^{−α} = 0.01``, i.e. the phase has fallen to
#: 1 % at the end of the demonstrated movement (the common convention, e.g.
#: movement_primitives' ``goal_z = 0.01``), so that the ``(g − x0) s`` and ``f(s)`` terms
#: have all but vanished when the movement should be over.
DEFAULT_ALPHA = math.log(100.0)

#: Default value of a Gaussian at its neighbour's centre, ``ψ_i(c_{i+1})``: ``e^{−2}``, i.e.
#: each Gaussian's standard deviation is half the distance to the next centre. Wider
#: Gaussians (0.5–0.8) fit marginally better inside the movement but let the last weights
#: drift apart, so that the DMP creeps away from its goal after ``τ`` (by ~1e-2 rad at
#: 0.8 on a 7-DOF reaching demonstration, against ~1e-4 here); narrower ones fit worse.
DEFAULT_OVERLAP = math.exp(-2.0)


#: Neighbouring Gaussians must reach ``e^{−100}`` at each other's centre, and exponents are
#: floored at ``−100`` (:meth:`Basis.design`).
_EXPONENT_FLOOR = 100.0


def phase(t: ArrayLike, tau: float, alpha: float) -> FloatArray:
    """``s(t) = exp(−α t / τ)``: the solution of the canonical system ``τ ṡ = −α s``,
    ``s(0) = 1`` (Ijspeert et al. 2013)."""
    return np.exp((-alpha / tau) * np.asarray(t, dtype=np.float64))


@dataclass(frozen=True, eq=False)
class Basis:
    """Gaussians ``ψ_i(s) = exp(−h_i (s − c_i)²)`` of the forcing term.

    ``centres`` (``c_i``, strictly decreasing, in ``(0, 1]``) and ``widths`` (``h_i > 0``)
    both have shape ``(n_basis,)``. Neighbouring Gaussians must overlap,
    ``h_i (c_i − c_{i+1})² ≤ 100`` and ``h_{i+1} (c_i − c_{i+1})² ≤ 100``, so that the
    forcing term has no gaps between centres.
    """

    centres: FloatArray
    widths: FloatArray
    _quadratic: FloatArray = field(init=False, repr=False)  # set by __post_init__
    _powers: FloatArray = field(init=False, repr=False)  # (1, s, s²) of features_into

    def __post_init__(self) -> None:
        c = as_array(self.centres, "centres", (None,))
        h = as_array(self.widths, "widths", (c.size,))
        if c.size < 2:
            raise InputError(f"a basis needs at least 2 Gaussians, got {c.size}")
        sizes.check_count(c.size, "MAX_BASIS", "the number of Gaussians")
        if (h <= 0).any():
            raise InputError(f"widths must be > 0, got min {h.min()}")
        gaps = np.diff(c)
        if (gaps >= 0).any() or c[-1] <= 0:
            raise InputError("centres must be > 0 and strictly decreasing")
        reach = np.maximum(h[:-1], h[1:]) * gaps**2
        if (reach > _EXPONENT_FLOOR).any():
            i = int(np.argmax(reach))
            raise InputError(
                f"Gaussians {i} and {i + 1} do not overlap (ψ at the neighbour's centre is "
                f"e^-{reach[i]:.3g} < e^-{_EXPONENT_FLOOR:g}): widen them or add centres"
            )
        object.__setattr__(self, "centres", c)
        object.__setattr__(self, "widths", h)
        # −h (s − c)² = −h c² + 2 h c · s − h · s², as a (3, n_basis) matrix
        object.__setattr__(self, "_quadratic", np.stack([-h * c * c, 2.0 * h * c, -h]))
        object.__setattr__(self, "_powers", np.ones(3))

    @classmethod
    def evenly_in_time(
        cls, n_basis: int, alpha: float = DEFAULT_ALPHA, overlap: float = DEFAULT_OVERLAP
    ) -> Basis:
        """Centres at the phases of ``n_basis`` instants spaced evenly over the movement,
        ``c_i = exp(−α i / (n_basis − 1))`` (Ijspeert et al. 2013: centres equally spaced in
        time, so that every part of the movement gets the same number of Gaussians), and
        widths ``h_i = ln(1/overlap) / (c_i − c_{i+1})²`` so that ``ψ_i(c_{i+1}) = overlap``
        (the last Gaussian takes its neighbour's width)."""
        n_basis = count(n_basis, "n_basis", 2, "MAX_BASIS")
        if not 0.0 < overlap < 1.0:
            raise InputError(f"overlap must lie in (0, 1), got {overlap!r}")
        centres = np.exp(-alpha * np.linspace(0.0, 1.0, int(n_basis)))
        widths = np.log(1.0 / overlap) / np.diff(centres) ** 2
        return cls(centres, np.append(widths, widths[-1]))

    @property
    def n_basis(self) -> int:
        """Number of Gaussians."""
        return int(self.centres.size)

    def design(self, s: FloatArray) -> FloatArray:
        """Features ``φ_i(s_k) = s_k ψ_i(s_k) / Σ_j ψ_j(s_k)``, shape ``(len(s), n_basis)``:
        ``f(s_k) = Φ[k] @ w``.

        The exponents ``−h_i (s − c_i)²`` come from one product with the expanded quadratic
        (absolute error ~1e-16 · max_i h_i c_i², i.e. ~1e-13 relative in ``ψ`` for 50
        Gaussians). Between the centres the largest exponent is ≥ −25 (the overlap the
        constructor demands); outside them (long rollouts, a phase run back past the
        start) each row is shifted by its maximum, which leaves the ratio unchanged and
        keeps the normalisation finite where every ``ψ_i`` underflows. Exponents are
        floored at −100: a change of < e^{−75} relative that keeps subnormal numbers (slow
        on every CPU) out of the arithmetic.
        """
        powers = np.empty((s.size, 3))
        powers[:, 0] = 1.0
        powers[:, 1] = s
        np.multiply(s, s, out=powers[:, 2])
        q = powers @ self._quadratic
        outside = np.flatnonzero((s > self.centres[0]) | (s < self.centres[-1]))
        if outside.size:
            q[outside] -= q[outside].max(axis=1, keepdims=True)
        np.maximum(q, -_EXPONENT_FLOOR, out=q)
        np.exp(q, out=q)
        q *= (s / q.sum(axis=1))[:, None]
        return q

    def features_into(self, s: float, out: FloatArray) -> None:
        """Write ``φ(s)`` for one phase ``s`` into ``out`` (shape ``(n_basis,)``): the
        allocation-free form of :meth:`design` used by the online step (without the floor,
        which changes nothing there but costs a pass)."""
        powers = self._powers
        powers[1] = s
        powers[2] = s * s
        np.dot(powers, self._quadratic, out=out)
        if s > self.centres[0] or s < self.centres[-1]:
            out -= out.max()
        np.exp(out, out=out)
        out *= s / out.sum()

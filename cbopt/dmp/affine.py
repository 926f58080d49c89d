r"""A rollout on a fixed grid as the affine map of the weights it is (notation: :mod:`cbopt.dmp`).

The attractor ``u(s) = g + (x0 − g) s + Φ(s) w`` is affine in the weights and the exact
integrator (:mod:`cbopt.dmp.integrate`) is linear in ``(z_0, u)``, so on a fixed grid::

    x = Sx w + ox,    ẋ = Sv w + ov,    ẍ = Sa w + oa

where ``Sx, Sv`` integrate each feature column ``Φ[:, i]`` from rest at zero, ``ox, ov``
integrate the weight-free attractor ``g + (x0 − g) s`` from ``(x0, ẋ0)``, and ``Sa, oa``
are the model's accelerations ``ẍ = (K (u − x) − D τ ẋ)/τ²`` of each part. The energy
optimisation (:mod:`cbopt.dmp.optimize`) and the rollout fit
(:mod:`cbopt.dmp.rollout_fit`) work on this map.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike

from cbopt.checks import FloatArray, as_array
from cbopt.dmp.basis import Basis, phase
from cbopt.dmp.integrate import discretise, integrate
from cbopt.fields import documented


@documented
@dataclass(frozen=True, eq=False)
class AffineRollout:
    """A rollout on a fixed grid as an affine function of the weights ``w``
    (shape ``(n_dof, n_basis)``)::

        x[:, j] = Sx @ w[j] + ox[:, j]    (likewise ẋ with Sv, ov and ẍ with Sa, oa)

    ``Sx``, ``Sv``, ``Sa`` have shape ``(n_steps, n_basis)`` and are shared by all DOF (they
    depend only on ``K, D, α, τ``, the basis and the grid); ``ox``, ``ov``, ``oa`` (shape
    ``(n_steps, n_dof)``) are the motion with ``w = 0``, which carries ``x0``, ``g`` and the
    initial velocity.
    """

    t: FloatArray
    """The grid's times (s), shape ``(n_steps,)``."""
    s: FloatArray
    """The phase on the grid, ``s(t) = exp(−α t/τ)``, shape ``(n_steps,)``."""
    Sx: FloatArray
    Sv: FloatArray
    Sa: FloatArray
    ox: FloatArray
    ov: FloatArray
    oa: FloatArray

    def evaluate(self, weights: ArrayLike) -> tuple[FloatArray, FloatArray, FloatArray]:
        """``(x, ẋ, ẍ)`` of the rollout with ``weights``, each ``(n_steps, n_dof)``."""
        w = as_array(weights, "weights", (self.ox.shape[1], self.Sx.shape[1]))
        return self.Sx @ w.T + self.ox, self.Sv @ w.T + self.ov, self.Sa @ w.T + self.oa


def accelerations(u: FloatArray, x: FloatArray, v: FloatArray, K: float, D: float,
                  tau: float) -> FloatArray:  # fmt: skip
    """``ẍ = (K (u − x) − D τ ẋ) / τ²`` of the transformation system."""
    a = u - x
    a *= K / tau**2
    a -= (D / tau) * v
    return a


def affine_map(
    basis: Basis,
    *,
    K: float,
    D: float,
    alpha: float,
    x0: FloatArray,
    goal: FloatArray,
    v0: FloatArray,
    tau: float,
    t: FloatArray,
) -> AffineRollout:
    """The :class:`AffineRollout` of the movement from ``(x0, v0)`` towards ``goal`` with
    time scale ``tau`` on the uniform grid ``t = 0, dt, 2 dt, …`` (module docstring)."""
    dt = float(t[1] - t[0]) if t.size > 1 else tau
    s = phase(t, tau, alpha)
    disc = discretise(K, D, tau, dt)
    phi = basis.design(s)
    zero = np.zeros(phi.shape[1])
    sx, sv = integrate(disc, zero, zero, phi)
    u0 = np.multiply.outer(s, x0 - goal) + goal
    ox, ov = integrate(disc, x0, v0, u0)
    sa = accelerations(phi, sx, sv, K, D, tau)
    oa = accelerations(u0, ox, ov, K, D, tau)
    return AffineRollout(t, s, sx, sv, sa, ox, ov, oa)

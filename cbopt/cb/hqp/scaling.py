"""Equilibration of a level QP before any back-end sees it.

A level QP (:class:`~cbopt.cb.hqp.backends.LevelQP`)

    minimise ½ zᵀ H z + gᵀ z   subject to   l ≤ G z ≤ u      (0 ∈ feasible set)

is handed to the back-end as the equivalent problem

    minimise ½ zᵀ (H/c) z + (g/c)ᵀ z   subject to   l_i/ν_i ≤ (G_i/ν_i) z ≤ u_i/ν_i,

    ν_i = ‖G_i‖₂ (rows with ν_i ≤ row_floor · max(1, max_j ν_j) dropped),
    c   = max(max_i H_ii, ‖g‖∞)

(row equilibration and objective scaling; OSQP and ProxQP equilibrate internally too, by
Ruiz's method, but judge convergence and infeasibility in the units they were given).
The minimiser is unchanged: dividing the objective by ``c > 0`` or a constraint row and
its bounds by ``ν_i > 0`` changes neither the feasible set nor the argmin. What changes
is what the back-ends' absolute tolerances mean:

- unit rows make a primal tolerance a distance in ``z``, the same for a joint bound
  (a row of the orthonormal null-space basis ``N``, norm ≤ 1) and a torque row (a row
  of ``M N``, norm up to ~10). Without it ProxQP's infeasibility test fires on feasible
  levels whose rows are short (measured: 732 of 2 987 uBot velocity-level QPs, none
  with unit rows);
- ``c`` brings the gradient to at most 1, so a target 10¹⁵ away (``‖g‖ ~ 10¹⁵``, an
  unconstrained minimiser far outside bounds of size 1) becomes a problem with
  ``|g| ≤ 1`` and a tiny Hessian, which every back-end solves; unscaled, DAQP failed
  from ``|g| = 10¹⁵`` on and ProxQP from 10¹⁴;
- a row of ``N`` with ``ν_i ≈ 10⁻¹⁶`` (a joint that the levels above already fix)
  is round-off pointing in a random direction: normalised, it would become a unit
  constraint through ``z = 0`` that is not in the problem at all, so it is dropped
  (it moves the joint by at most ``ν_i ‖z‖``; the cascade checks the answer against
  the original rows).
"""

from __future__ import annotations

import numpy as np

from cbopt.cb.hqp.backends.base import LevelQP


def equilibrate(qp: LevelQP, row_floor: float) -> LevelQP:
    """The level QP with unit constraint rows and objective scaled by ``c`` (module
    docstring; ``row_floor`` is
    :attr:`~cbopt.cb.hqp.cascade.LexicographicSettings.row_floor`); ``qp`` itself is not
    modified."""
    H, g, G, lower, upper = qp.H, qp.g, qp.G, qp.lower, qp.upper
    if G is not None and G.shape[0]:
        norms = np.sqrt(np.einsum("ij,ij->i", G, G))
        floor = row_floor * max(1.0, float(norms.max()))
        if norms.min() > floor:  # every row kept (the usual case): no copies to select them
            G, lower, upper = G / norms[:, None], lower / norms, upper / norms
        else:
            keep = norms > floor
            nu = norms[keep]
            G, lower, upper = G[keep] / nu[:, None], lower[keep] / nu, upper[keep] / nu
    # c = max(0, max_i H_ii, ‖g‖∞) (a NaN has been refused before)
    c = max(0.0, float(H.diagonal().max()) if H.size else 0.0,
            float(np.abs(g).max()) if g.size else 0.0)  # fmt: skip
    if c > 0.0:
        H, g = H / c, g / c
    return LevelQP(H, g, G, lower, upper, qp.key)

"""Active-set polishing of an iterative back-end's answer to a level QP.

ADMM (OSQP) and the proximal augmented Lagrangian (ProxQP) stop at a tolerance: a bound
that is active at the optimum is met to ~``eps_abs``, not exactly. In a cascade that
matters beyond the level itself: the levels below start from that ``x``, so a bound
crossed by 10⁻⁸ raises the violation of an inequality level above (a leak), and a joint
left 10⁻¹⁰ inside its bound turns an active bound (a vertex at ``z = 0``) into a sliver
of that width — the degenerate feasible sets on which the same solvers then stall.

So the cascade polishes such an answer ``ẑ`` (the idea of OSQP's polishing, Stellato et
al. 2020 §5.2, with the optimality test it lacks, osqp/osqp#790). From the working set
``𝒲 = {i : G_i ẑ within τ of l_i or u_i}`` and ``c_𝒲`` the bound each row is at:

    z_p = ẑ + G_𝒲⁺ (c_𝒲 − G_𝒲 ẑ)                    (the nearest point on the set),
    z̃  = z_p + Z w,  w = −(ZᵀHZ)⁺ Zᵀ(H z_p + g)      (Z an orthonormal basis of null G_𝒲),

the minimiser of the level's objective over the affine hull of ``𝒲``. ``z̃`` is optimal
(KKT; the problem is convex) when it meets every constraint and

    H z̃ + g = G_𝒲ᵀ ν   for some ν with ν_i ≥ 0 on rows at their lower bound, ≤ 0 at
                       their upper bound (free on a row whose bounds coincide),

which non-negative least squares decides even when ``𝒲`` has more rows than ``z`` has
variables (a degenerate vertex, where the multipliers are not unique). Otherwise the row
whose least-squares multiplier has the most wrong sign leaves ``𝒲`` and the step
repeats — a few iterations of a primal active-set method started from the back-end's
guess (Nocedal & Wright 2006, §16.5). A ``z̃`` that never passes leaves ``ẑ`` as it was.
"""

from __future__ import annotations

import numpy as np
from scipy.optimize import nnls

from cbopt.cb.hqp.backends.base import LevelQP
from cbopt.checks import FloatArray


def polish(qp: LevelQP, z: FloatArray, active: float, tol: float) -> FloatArray | None:
    """The polished, KKT-certified answer ``z̃`` (module docstring) of the (equilibrated)
    level QP ``qp`` from its approximate minimiser ``z``, or ``None``. ``active`` is
    ``τ``; ``tol`` bounds the constraint violation and the relative stationarity
    residual of ``z̃``."""
    G = np.eye(qp.n) if qp.G is None else qp.G
    Gz = G @ z
    at_lower = np.abs(Gz - qp.lower) <= active
    at_upper = np.abs(Gz - qp.upper) <= active
    working = list(np.flatnonzero(at_lower | at_upper))
    while working:
        rows = np.array(working)
        B = G[rows]
        c = np.where(at_lower[rows], qp.lower[rows], qp.upper[rows])
        z_p, nu, gradient = _on_working_set(qp, z, B, c)
        if qp.violation(z_p) > tol:
            return None
        # the sign each multiplier must have: +1 at a lower bound, −1 at an upper one,
        # 0 (free) on a row at both: an equality
        sign = np.where(at_lower[rows], 1.0, -1.0)
        sign[at_lower[rows] & at_upper[rows]] = 0.0
        if _signed_multipliers_fit(B, sign, gradient, tol):
            return z_p
        signed = np.where(sign == 0.0, np.inf, sign * nu)
        del working[int(np.argmin(signed))]
    return None


def _signed_multipliers_fit(
    B: FloatArray, sign: FloatArray, gradient: FloatArray, tol: float
) -> bool:
    """Whether ``gradient = Bᵀν`` (relative residual ``≤ tol``) for some ``ν`` with
    ``sign_i ν_i ≥ 0`` (``sign_i = 0``: free), by non-negative least squares on the
    columns ``sign_i B_iᵀ`` (both ``±B_iᵀ`` for a free row)."""
    free = sign == 0.0
    columns = np.hstack([(B * np.where(free, 1.0, sign)[:, None]).T, -B[free].T])
    weights = nnls(columns, gradient, maxiter=50 * columns.shape[1])[0]
    residual = float(np.abs(columns @ weights - gradient).max())
    return residual <= tol * max(1.0, float(np.abs(gradient).max()))


def _on_working_set(
    qp: LevelQP, z: FloatArray, B: FloatArray, c: FloatArray
) -> tuple[FloatArray, FloatArray, FloatArray]:
    """``(z̃, ν, H z̃ + g)`` of ``min ½zᵀHz + gᵀz s.t. B z = c`` from ``z`` (module
    docstring), ``ν`` the least-squares multipliers."""
    U, sigma, Vt = np.linalg.svd(B)
    rank = int(np.count_nonzero(sigma > 1e-10 * max(1.0, float(sigma[0]))))
    z_p = z + Vt[:rank].T @ ((U[:, :rank].T @ (c - B @ z)) / sigma[:rank])
    Z = Vt[rank:].T
    if Z.shape[1]:
        w = np.linalg.lstsq(Z.T @ qp.H @ Z, -(Z.T @ (qp.H @ z_p + qp.g)), rcond=1e-12)[0]
        z_p = z_p + Z @ w
    gradient = qp.H @ z_p + qp.g
    return z_p, np.linalg.lstsq(B.T, gradient, rcond=1e-12)[0], gradient

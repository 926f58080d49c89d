"""The cascade's answer in closed form, without an SVD, where that is certified.

For a stack of equality levels that each have full row rank in the null space of the
levels above (the last one may be an identity level: a posture on every joint left), the
strict hierarchy's unconstrained solution is the projector recursion of Siciliano &
Slotine (1991), with ``x_0 = min(max(0, l), u)`` and ``P_0 = I``:

    M_k = A_k P_{k−1},   M_k⁺ = M_kᵀ (M_k M_kᵀ)⁻¹   (Cholesky of the m_k × m_k Gram matrix)
    x_k = x_{k−1} + M_k⁺ (b_k − A_k x_{k−1}),   P_k = P_{k−1} − M_k⁺ M_k
    an identity level:  x_k = x_{k−1} + P_{k−1} (b_k − x_{k−1}),   P_k = 0

and finally ``x = x_K − P_K x_K`` (the minimum norm over the last optimal set). If that
``x`` lies in the box (to the feasibility tolerance), it is the cascade's solution
(:mod:`.cascade`): every level's unconstrained optimal set, an affine set, then meets the
box at ``x``, so each level's constrained optimum is its unconstrained one and the optimal
sets are the affine ones cut by the box, whose minimum-norm point ``x`` is. A level is
taken only when ``σ_min(M_k) ≥ 1/‖R⁻¹‖_F`` (``R`` the Cholesky factor,
``R⁻¹`` by LAPACK's ``dtrtri``) certifies its conditioning ``σ_min/σ_ref`` to be at least
the floor — the damping threshold when damping is on (so the cascade would not damp it,
with ``σ_ref ≤ max(‖M_k‖_F, longest row of A_k)`` as in
:attr:`~.cascade.LexicographicSettings.damping`), and at least 1e-3 in any case, so that
the normal equations lose at most ~κ²·ε ≈ 1e-10. Anything else — an inequality level, a
level with more rows than the freedom left, an uncertified level, an ``x`` outside the
box — returns ``None``, and the cascade solves the stack as before.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
from scipy.linalg import lapack

from cbopt.cb.hqp.levels import Equality, Level
from cbopt.checks import FloatArray

NORMAL_EQUATIONS_FLOOR = 1e-3
"""``σ_min/σ_max`` above which normal equations lose at most ~1e-10."""
_potrf, _potrs, _trtri = lapack.dpotrf, lapack.dpotrs, lapack.dtrtri


def eligible(levels: Sequence[Level], identity: Sequence[bool], n: int) -> bool:
    """Whether the stack's structure allows the closed form: equality levels only, an
    identity level at most last, and never more rows than the freedom left."""
    rows = 0
    last = len(levels) - 1
    for k, level in enumerate(levels):
        if not isinstance(level, Equality):
            return False
        if level.identity or identity[k]:
            if k != last:
                return False
        else:
            rows += level.A.shape[0]
            if rows > n:
                return False
    return True


def closed_form(
    levels: Sequence[Level],
    identity: Sequence[bool],
    lower: FloatArray,
    upper: FloatArray,
    *,
    columns: slice | np.ndarray | None,
    floor: float,
    rank_tolerance: float,
    feasibility_tolerance: float,
    minimum_norm: bool,
) -> tuple[FloatArray, list[int], int] | None:
    """``(x, ranks, nullity)`` of the stack (module docstring; ``lower``, ``upper`` and
    ``x`` on ``columns`` when given, the levels' matrices then sliced to them), or
    ``None`` where the closed form is not certified; ``minimum_norm`` as the cascade's
    setting, ``identity[k]``: level k is the identity on those columns."""
    floor = max(floor, NORMAL_EQUATIONS_FLOOR)
    n = lower.shape[0]
    # x_0 = min(max(0, l), u); None while it is 0 (then b − A x_0 = b)
    x: FloatArray | None = None
    if n and (lower[lower.argmax()] > 0.0 or upper[upper.argmin()] < 0.0):
        x = np.minimum(np.maximum(0.0, lower), upper)
    # P_k = P − Mᵀ (M Mᵀ)⁻¹ M: the last level's term is kept apart, as (M, its Gram
    # matrix's Cholesky factor), until a level needs P itself (an identity level and the
    # minimum norm only need P d: two products and a solve with one right-hand side)
    P: FloatArray | None = None  # None: the identity
    term: tuple[FloatArray, FloatArray] | None = None
    ranks, freedom = [], n
    for k, level in enumerate(levels):
        assert isinstance(level, Equality)  # eligible() has checked
        if level.identity or identity[k]:
            d = level.b.copy() if x is None else level.b - x
            step = _project(P, term, d)
            x = step if x is None else x + step
            ranks.append(freedom)
            freedom = 0  # P_k = 0: the identity level is the last one (eligible())
            continue
        if term is not None:
            M_last, factor_last = term
            P = (np.eye(n) if P is None else P) - M_last.T @ _potrs(factor_last, M_last)[0]
        A = level.A if columns is None else level.A[:, columns]
        M = A if P is None else A @ P
        G = M @ M.T
        size = math.sqrt(float(G.trace()))  # ‖M‖_F ≥ σ_max(M)
        factor, info = _potrf(G, lower=0, overwrite_a=1)
        if info != 0:
            return None
        inverse, info = _trtri(factor, lower=0)
        if P is not None:  # σ_ref: also A's longest row (a level squeezed from above)
            size = max(size, math.sqrt(float(np.einsum("ij,ij->i", A, A).max())))
        flat = inverse.ravel("K")
        smallest = 1.0 / math.sqrt(float(flat @ flat)) if info == 0 else 0.0  # ≤ σ_min(M)
        if smallest < floor * size or smallest <= rank_tolerance * max(1.0, size):
            return None
        y, _ = _potrs(factor, level.b if x is None else level.b - A @ x)
        x = M.T @ y if x is None else x + M.T @ y
        term = (M, factor)
        ranks.append(M.shape[0])
        freedom -= M.shape[0]
    if x is None:  # no level: the box's minimum-norm point, 0
        return np.zeros(n), ranks, freedom
    if minimum_norm and freedom and term is not None:  # x − P_K x (P_K ≠ 0)
        x = x - _project(P, term, x)
    slack = np.minimum(x - lower, upper - x)  # a NaN, from an overflow, fails too
    if slack.size and not slack[slack.argmin()] >= -feasibility_tolerance:
        return None
    return x, ranks, freedom


def _project(
    P: FloatArray | None, term: tuple[FloatArray, FloatArray] | None, d: FloatArray
) -> FloatArray:
    """``P_k d = P d − Mᵀ (M Mᵀ)⁻¹ M d`` with ``term = (M, R)``, ``RᵀR = M Mᵀ`` (module
    docstring; ``P`` ``None``: the identity, ``term`` ``None``: no last term)."""
    step = d if P is None else P @ d
    if term is None:
        return step
    M, factor = term
    return step - M.T @ _potrs(factor, M @ d)[0]

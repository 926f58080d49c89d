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
    x = np.minimum(np.maximum(0.0, lower), upper)
    n = x.shape[0]
    # P_k = P − Mᵀ W with W = (M Mᵀ)⁻¹ M: the last level's term is kept apart until a
    # level needs P itself (an identity level only needs P d)
    P: FloatArray | None = None  # None: the identity
    term: tuple[FloatArray, FloatArray] | None = None
    ranks, freedom = [], n
    for k, level in enumerate(levels):
        assert isinstance(level, Equality)  # eligible() has checked
        if level.identity or identity[k]:
            d = level.b - x
            step = d if P is None else P @ d
            if term is not None:
                step = step - term[0].T @ (term[1] @ d)
            x = x + step
            ranks.append(freedom)
            P, term, freedom = np.zeros((n, n)), None, 0
            continue
        if term is not None:
            P = (np.eye(n) if P is None else P) - term[0].T @ term[1]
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
        y, _ = _potrs(factor, level.b - A @ x)
        x = x + M.T @ y
        term = (M, _potrs(factor, M)[0])
        ranks.append(M.shape[0])
        freedom -= M.shape[0]
    if minimum_norm and freedom and term is not None:  # x − P_K x
        x = x - ((x if P is None else P @ x) - term[0].T @ (term[1] @ x))
    slack = np.minimum(x - lower, upper - x)  # a NaN, from an overflow, fails too
    if slack.size and not slack[slack.argmin()] >= -feasibility_tolerance:
        return None
    return x, ranks, freedom

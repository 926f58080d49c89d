"""The cascade's answer in closed form, without its SVDs, where that is certified.

For a stack of equality levels that each have full row rank in the null space of the
levels above (the last one may be an identity level, a posture on every joint left, or a
block-identity level, below), the
strict hierarchy's unconstrained solution is the projector recursion of Siciliano &
Slotine (1991), with ``x_0 = min(max(0, l), u)`` and ``P_0 = I``:

    M_k = A_k P_{k−1},   M_k⁺ = M_kᵀ (M_k M_kᵀ)⁻¹   (Cholesky of the m_k × m_k Gram matrix)
    x_k = x_{k−1} + M_k⁺ (b_k − A_k x_{k−1}),   P_k = P_{k−1} − M_k⁺ M_k
    an identity level:  x_k = x_{k−1} + P_{k−1} (b_k − x_{k−1}),   P_k = 0

and finally ``x = x_K − P_K x_K`` (the minimum norm over the last optimal set). If that
``x`` lies in the box (to the feasibility tolerance), it is the cascade's solution
(:mod:`.cascade`): every level's unconstrained optimal set, an affine set, then meets the
box at ``x``, so each level's constrained optimum is its unconstrained one and the optimal
sets are the affine ones cut by the box, whose minimum-norm point ``x`` is. ``P_k`` is
never formed: it is ``I − Σ_j M_jᵀ (M_j M_jᵀ)⁻¹ M_j`` (the ``M_j`` are orthogonal to one
another), kept as the pairs ``(M_j, R_j)`` with ``R_j`` the Cholesky factor, so ``A P`` and
``P d`` cost products with the levels' rows only.

A level is taken only when its singular values, ``σ² = eig(M_k M_kᵀ)`` (LAPACK's
``dsyevd``), show its conditioning ``σ_min/σ_ref`` to be at least the floor — the damping
threshold when damping is on (so the cascade would not damp it, with ``σ_ref =
max(σ_max(M_k), longest row of A_k)`` as in
:attr:`~.cascade.LexicographicSettings.damping`), and at least 1e-3 in any case, so that
the normal equations lose at most ~κ²·ε ≈ 1e-10 — and its rank full. (The eigenvalues are
exact to ``ε σ_max²``; where that decides, the cascade's damping is continuous and still
~0 there.) With damping on, a level conditioned between 1e-3 and the threshold is taken
damped as the cascade damps it, ``Mᵀ U diag(1/(σ² + λ²)) Uᵀ r`` from the Gram matrix's
eigenvectors ``U`` (``= V Σ (Σ² + λ²)⁻¹ Uᵀ r`` of the SVD), its null space undamped; its
step must then lie in the box, as must every step under ``constrained_damping`` (the
cascade's QP there would be damped, and its answer differ).

A last level that is square and the identity outside a diagonal block — a posture over a
floating base, :meth:`~cbopt.cb.Controller.jacobian_block` — is solved through that block
(:func:`block_identity_level`): with the levels above attained, it is an equality-
constrained least squares in ``y = D x``. Anything else — an inequality level, a level
with more rows than the freedom left, an uncertified level, an ``x`` outside the box —
returns ``None``, and the cascade solves the stack as before.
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
_potrf, _potrs, _syevd, _gesdd = lapack.dpotrf, lapack.dpotrs, lapack.dsyevd, lapack.dgesdd


def eligible(
    levels: Sequence[Level], identity: Sequence[bool], n: int, block: slice | None = None
) -> bool:
    """Whether the stack's structure allows the closed form: equality levels only, an
    identity level (or, with ``block``, a block-identity level) at most last, and never
    more rows than the freedom left."""
    rows = 0
    last = len(levels) - 1
    for k, level in enumerate(levels):
        if not isinstance(level, Equality):
            return False
        if level.identity or identity[k] or (block is not None and k == last):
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
    block: slice | None = None,
    steps_in_box: bool = False,
    damping: float = 0.0,
) -> tuple[FloatArray, list[int], int] | None:
    """``(x, ranks, nullity)`` of the stack (module docstring; ``lower``, ``upper`` and
    ``x`` on ``columns`` when given, the levels' matrices then sliced to them), or
    ``None`` where the closed form is not certified; ``minimum_norm`` as the cascade's
    setting, ``identity[k]``: level k is the identity on those columns; ``block``: the
    last level is square and the identity outside its diagonal block ``A[block, block]``
    (:func:`block_identity_level`; no ``columns`` then); ``steps_in_box``: every level's
    step must lie in the box too (with the cascade's ``constrained_damping`` a step
    outside it is damped there, and the answer then differs); ``damping``: the cascade's
    (with ``floor`` its threshold), so that a level of conditioning between
    ``NORMAL_EQUATIONS_FLOOR`` and the threshold is taken damped as the cascade damps it
    — its step then in the box too."""
    threshold, floor = floor, max(floor, NORMAL_EQUATIONS_FLOOR)
    n = lower.shape[0]
    # x_0 = min(max(0, l), u); None while it is 0 (then b − A x_0 = b)
    x: FloatArray | None = None
    if n and (lower[lower.argmax()] > 0.0 or upper[upper.argmin()] < 0.0):
        x = np.minimum(np.maximum(0.0, lower), upper)
    # P_k = I − Σ_j M_jᵀ (M_j M_jᵀ)⁻¹ M_j (the M_j are orthogonal to one another), kept as
    # its terms (M_j, the Cholesky factor of M_j M_jᵀ): A P and P d then cost products
    # with the m_j rows only, never an n × n matrix
    terms: list[tuple[FloatArray, FloatArray]] = []
    above: list[FloatArray] = []  # the rows A_j of the levels so far
    ranks, freedom = [], n
    last = len(levels) - 1
    for k, level in enumerate(levels):
        assert isinstance(level, Equality)  # eligible() has checked
        if block is not None and k == last:
            x = block_identity_level(level.A, level.b, block, above, x, floor, rank_tolerance)
            if x is None:
                return None
            ranks.append(freedom)
            freedom = 0
            continue
        if level.identity or identity[k]:
            d = level.b.copy() if x is None else level.b - x
            step = _project(terms, d)
            x = step if x is None else x + step
            ranks.append(freedom)
            freedom = 0  # P_k = 0: the identity level is the last one (eligible())
            continue
        A = level.A if columns is None else level.A[:, columns]
        M = A
        for M_j, factor_j in terms:  # A P = A − Σ_j ((M_j M_jᵀ)⁻¹ M_j Aᵀ)ᵀ M_j
            M = M - _potrs(factor_j, M_j @ A.T)[0].T @ M_j
        # σ_ref: also A's longest row (a level squeezed from above)
        reference = float(np.einsum("ij,ij->i", A, A).max()) if terms else 0.0
        certified = _certified_cholesky(M, reference, floor, rank_tolerance, damping, threshold)
        if certified is None:
            return None
        factor, damped = certified
        above.append(A)
        r = level.b if x is None else level.b - A @ x
        if damped is None:
            y, _ = _potrs(factor, r)
        else:  # the damped step, Mᵀ U diag(1/(σ² + λ²)) Uᵀ r
            U, weights = damped
            y = U @ (weights * (U.T @ r))
        x = M.T @ y if x is None else x + M.T @ y
        # a step outside the box: the cascade's QP there would be damped (and differ)
        if (steps_in_box or damped is not None) and not _in_box(
            x, lower, upper, feasibility_tolerance
        ):
            return None
        terms.append((M, factor))
        ranks.append(M.shape[0])
        freedom -= M.shape[0]
    if x is None:  # no level: the box's minimum-norm point, 0
        return np.zeros(n), ranks, freedom
    if minimum_norm and freedom and terms:  # x − P_K x
        x = x - _project(terms, x)
    if not _in_box(x, lower, upper, feasibility_tolerance):
        return None
    return x, ranks, freedom


def _in_box(x: FloatArray, lower: FloatArray, upper: FloatArray, tolerance: float) -> bool:
    """``lower − tolerance ≤ x ≤ upper + tolerance`` (a NaN, from an overflow, fails)."""
    slack = np.minimum(x - lower, upper - x)
    return not slack.size or bool(slack[slack.argmin()] >= -tolerance)


def _certified_cholesky(
    M: FloatArray,
    reference: float,
    floor: float,
    rank_tolerance: float,
    damping: float = 0.0,
    threshold: float = 0.0,
) -> tuple[FloatArray, tuple[FloatArray, FloatArray] | None] | None:
    """``(R, damped)``: the Cholesky factor ``R`` of ``G = M Mᵀ`` when ``M``'s
    conditioning ``c = σ_min/σ_ref ≥ floor`` and its rank is full (``σ_min >
    rank_tolerance · max(1, σ_ref)``), with ``σ_ref = max(σ_max(M), √reference)`` (module
    docstring), ``damped`` then ``None``; with ``damping``, also where
    ``NORMAL_EQUATIONS_FLOOR ≤ c < threshold``, the cascade's damped level: ``damped =
    (U, 1/(σ² + λ²))`` with ``G = U diag(σ²) Uᵀ`` and ``λ² = (damping · σ_ref)² (1 −
    (c/threshold)²)`` (:attr:`~.cascade.LexicographicSettings.damping`), so that its step
    is ``Mᵀ U diag(1/(σ² + λ²)) Uᵀ r``. Else ``None``. The ``σ²`` are ``G``'s
    eigenvalues (LAPACK's ``dsyevd``, to round-off ``ε σ_max²``: where that decides, ``c``
    is within ~1e-15 of the threshold, where the damping ``λ² ∝ 1 − (c/ε)²`` is still
    ~0)."""
    G = M @ M.T
    values, _, info = _syevd(G, compute_v=0, lower=0)  # ascending; G kept
    if info != 0:
        return None
    smallest = math.sqrt(max(float(values[0]), 0.0))
    size = math.sqrt(max(float(values[-1]), reference))
    if smallest <= rank_tolerance * max(1.0, size):
        return None
    damped = None
    if smallest < floor * size:
        conditioning = smallest / size
        if not (damping and NORMAL_EQUATIONS_FLOOR <= conditioning < threshold):
            return None
        squares, U, info = _syevd(G, compute_v=1, lower=0)
        if info != 0:
            return None
        lam2 = (damping * size) ** 2 * (1.0 - (conditioning / threshold) ** 2)
        damped = (U, 1.0 / (squares + lam2))
    factor, info = _potrf(G, lower=0, overwrite_a=1)
    return (factor, damped) if info == 0 else None


def block_identity_level(
    D: FloatArray,
    b: FloatArray,
    block: slice,
    above: Sequence[FloatArray],
    x: FloatArray | None,
    floor: float,
    rank_tolerance: float,
) -> FloatArray | None:
    """The last level ``min ‖D x' − b‖²`` of a stack whose levels above, of stacked rows
    ``C`` (``above``, full row rank), are attained at ``x`` (``None``: no level above):
    ``D`` square, the identity outside its diagonal block ``D_s = D[block, block]`` (a
    posture over a floating base). With ``y = D x'`` (``D⁻¹`` is ``D_s⁻¹`` on the
    block, the identity elsewhere) and ``B = C D⁻¹``, the level is
    ``min ‖y − b‖² s.t. B y = C x``, so

        y = b + Bᵀ (B Bᵀ)⁻¹ (C x − B b),    x' = D⁻¹ y

    (Cholesky of ``B Bᵀ``, certified as the levels' Gram matrices are). Taken only when
    the singular values of ``D_s`` (its SVD, 6 × 6 for a free flyer, which also gives
    ``D_s⁻¹``) certify that the
    cascade would not damp the level nor drop a direction of it: ``σ(D) = σ(D_s) ∪ {1}``
    bounds those of ``D N`` for any orthonormal ``N`` and ``D``'s rows, so
    ``min(σ_min(D_s), 1) ≥ floor · max(σ_max(D_s), 1)``; else ``None``."""
    u, sigma, vt, info = _gesdd(D[block, block])  # D_s = U diag(σ) Vᵀ
    if info != 0:
        return None
    low, high = min(float(sigma[-1]), 1.0), max(float(sigma[0]), 1.0)
    if low < floor * high or low <= rank_tolerance * high:
        return None
    inverse = (vt.T / sigma) @ u.T  # D_s⁻¹ = V diag(1/σ) Uᵀ
    if x is None or not above:
        y = b.copy()
    else:
        C = above[0] if len(above) == 1 else np.vstack(above)
        B = C.copy()
        B[:, block] = C[:, block] @ inverse
        certified = _certified_cholesky(B, 0.0, NORMAL_EQUATIONS_FLOOR, rank_tolerance)
        if certified is None:
            return None
        w, _ = _potrs(certified[0], C @ x - B @ b)
        y = b + B.T @ w
    y[block] = inverse @ y[block]
    return y


def _project(terms: Sequence[tuple[FloatArray, FloatArray]], d: FloatArray) -> FloatArray:
    """``P d = d − Σ_j M_jᵀ (M_j M_jᵀ)⁻¹ M_j d`` with ``terms`` the ``(M_j, R_j)``,
    ``R_jᵀR_j = M_j M_jᵀ``."""
    for M, factor in terms:
        d = d - M.T @ _potrs(factor, M @ d)[0]
    return d

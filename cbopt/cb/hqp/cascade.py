"""Strict lexicographic least squares by null-space cascade.

Problem (levels k = 1 … K, highest priority first, box ``l ≤ x ≤ u`` above all of them):

    S_0 = {x : l ≤ x ≤ u}
    S_k = argmin_{x ∈ S_{k−1}} f_k(x),
    f_k = ‖A_k x − b_k‖²   or   f_k = ‖max(0, C_k x − u_k, l_k − C_k x)‖²

and finally, if ``minimum_norm``, the unique ``x = argmin_{x ∈ S_K} ‖x‖²``.

Method (Kanoun, Lamiraux & Wieber 2011; Escande, Mansard & Wieber 2014). Every S_k is a
polyhedron ``{x_k + N_k z} ∩ (inequalities)`` with ``N_k`` an orthonormal basis of the
null space of the equality levels so far, because ``A_k x`` is unique over ``S_k``
(``f_k`` is strictly convex in ``A_k x``) and the least violation of an inequality level
is unique too. So level k is solved in the coordinates ``z`` of ``N_{k−1}``:

    minimise ‖A_k N_{k−1} z − (b_k − A_k x_{k−1})‖²  subject to the inequalities so far,

then ``N_k = N_{k−1} · null(A_k N_{k−1})`` from the SVD, and an inequality level adds its
rows with bounds relaxed by its least violation. Lower levels can only move along
``N_k``, so higher equality levels keep their residual to round-off (~1e-15) whatever
the back-end's tolerance, and ``z = 0`` is always feasible, so no level QP is ever
infeasible. (Stacking the higher levels as equality constraints instead makes the
feasible set degenerate once bounds are active, and interior/ALM solvers then report
false infeasibility.)

Each equality level first tries the closed-form minimum-norm least-squares step
``z = (A_k N_{k−1})⁺ r``: if it satisfies every inequality it is optimal (the unconstrained
minimum is attained inside the feasible set) and no QP is solved. Only levels whose step
would cross a bound go to the back-end.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from cbopt.cb.hqp.backends import Backend, LevelQP
from cbopt.cb.hqp.levels import Equality, Level
from cbopt.cb.hqp.solution import HQPSolution, LevelStatus
from cbopt.checks import FloatArray


@dataclass(frozen=True)
class LexicographicSettings:
    """Numerical settings of the cascade (the back-end has its own)."""

    rank_tolerance: float = 1e-10
    """A singular value ``σ ≤ rank_tolerance · max(1, σ_max)`` of a level (restricted to the
    null space above) counts as zero: that direction stays free for the levels below. A
    lower level moving ``δ`` along it changes the level's residual by at most ``σ·δ``."""
    feasibility_tolerance: float = 1e-9
    """How far a closed-form step may cross a bound or inequality and still be accepted."""
    minimum_norm: bool = True
    """Spend the freedom left after the last level on ``min ‖x‖²`` (unique solution)."""


_OPTIMAL, _RELAXED, _FAILED = LevelStatus.OPTIMAL, LevelStatus.RELAXED, LevelStatus.FAILED


class _Cascade:
    """The state of one solve: ``x``, the null-space basis ``N`` (``None`` = identity) and
    the inequality rows gathered so far (the box, plus relaxed inequality levels)."""

    def __init__(
        self,
        n: int,
        lower: FloatArray,
        upper: FloatArray,
        backend: Backend,
        settings: LexicographicSettings,
    ) -> None:
        self.n = n
        self.x = np.zeros(n)
        self.N: FloatArray | None = None
        self.lower, self.upper = lower, upper
        self.boxed = np.flatnonzero(np.isfinite(lower) | np.isfinite(upper))
        self.rows: list[tuple[FloatArray, FloatArray, FloatArray]] = []  # (C, lo, hi)
        self.backend = backend
        self.settings = settings
        self.qp_solves = 0

    @property
    def freedom(self) -> int:
        return self.n if self.N is None else int(self.N.shape[1])

    # ------------------------------------------------------------------ feasibility
    def violation(self, x: FloatArray) -> float:
        """Largest violation of the box and the gathered inequality rows at ``x``."""
        worst = 0.0
        if self.boxed.size:
            worst = float(np.max(np.maximum(self.lower - x, x - self.upper)))
        for C, lo, hi in self.rows:
            cx = C @ x
            worst = max(worst, float(np.max(np.maximum(lo - cx, cx - hi))))
        return worst

    def constraints(self) -> tuple[FloatArray | None, FloatArray, FloatArray]:
        """All inequalities as ``lo ≤ G z ≤ hi`` in the coordinates of ``N`` around the
        current ``x``, widened to contain ``z = 0`` (so round-off never makes them empty)."""
        x, N = self.x, self.N
        blocks, los, his = [], [], []
        if N is None and not self.rows:
            return None, np.minimum(self.lower - x, 0.0), np.maximum(self.upper - x, 0.0)
        if self.boxed.size:
            b = self.boxed
            blocks.append(np.eye(self.n)[b] if N is None else N[b])
            los.append(np.minimum(self.lower[b] - x[b], 0.0))
            his.append(np.maximum(self.upper[b] - x[b], 0.0))
        for C, lo, hi in self.rows:
            cx = C @ x
            blocks.append(C if N is None else C @ N)
            los.append(np.minimum(lo - cx, 0.0))
            his.append(np.maximum(hi - cx, 0.0))
        if not blocks:
            d = self.freedom
            return np.zeros((0, d)), np.zeros(0), np.zeros(0)
        return np.vstack(blocks), np.concatenate(los), np.concatenate(his)

    def move(self, z: FloatArray) -> FloatArray:
        """``x + N z``."""
        return self.x + (z if self.N is None else self.N @ z)

    # ------------------------------------------------------------------ levels
    def equality(self, A: FloatArray, b: FloatArray, key: int) -> tuple[LevelStatus, int]:
        """Solve ``min ‖A x − b‖²`` over the current optimal set, then shrink ``N``."""
        if self.freedom == 0 or A.shape[0] == 0:
            return _OPTIMAL, 0
        N = self.N
        M = A if N is None else A @ N
        r = b - A @ self.x
        U, sigma, Vt = np.linalg.svd(M)
        tol = self.settings.rank_tolerance * max(1.0, float(sigma[0]) if sigma.size else 0.0)
        rank = int(np.count_nonzero(sigma > tol))
        status = _OPTIMAL
        if rank:
            z = Vt[:rank].T @ ((U[:, :rank].T @ r) / sigma[:rank])
            x = self.move(z)
            if self.violation(x) <= self.settings.feasibility_tolerance:
                self.x = x
            else:
                status = self._qp(M.T @ M, -(M.T @ r), key)
        null = Vt[rank:].T
        self.N = null if N is None else N @ null
        return status, rank

    def inequality(self, C: FloatArray, lo: FloatArray, hi: FloatArray, key: int) -> LevelStatus:
        """Solve ``min ‖max(0, C x − hi, lo − C x)‖²`` over the current optimal set, then
        keep its rows, relaxed by the least violation, for the levels below."""
        status = _OPTIMAL
        cx = C @ self.x
        if self.freedom and float(np.max(np.maximum(lo - cx, cx - hi), initial=0.0)) > (
            self.settings.feasibility_tolerance
        ):
            status = self._slack_qp(C, lo, hi, key)
            cx = C @ self.x
        violation = float(np.max(np.maximum(lo - cx, cx - hi), initial=0.0))
        if status is _OPTIMAL and violation > self.settings.feasibility_tolerance:
            status = _RELAXED
        self.rows.append((C, np.minimum(lo, cx), np.maximum(hi, cx)))
        return status

    def minimum_norm(self, key: int) -> None:
        """``min ‖x‖²`` over the final optimal set: ``z = −Nᵀx`` unless a bound is hit."""
        if self.freedom == 0:
            return
        N = self.N
        z = -self.x if N is None else -(N.T @ self.x)
        x = self.move(z)
        if self.violation(x) <= self.settings.feasibility_tolerance:
            self.x = x
        else:
            self._qp(np.eye(self.freedom), -z, key)

    # ------------------------------------------------------------------ back-end calls
    def _solve(self, H: FloatArray, g: FloatArray, G, lo, hi, key: int) -> FloatArray | None:
        """One back-end call, on the QP scaled to unit largest Hessian diagonal (the
        minimiser is unchanged; back-end tolerances become relative)."""
        scale = float(np.max(np.diag(H), initial=0.0))
        if scale > 0.0:
            H, g = H / scale, g / scale
        self.qp_solves += 1
        result = self.backend.solve(LevelQP(H, g, G, lo, hi, key))
        return result.z if result.ok else None

    def _qp(self, H: FloatArray, g: FloatArray, key: int) -> LevelStatus:
        G, lo, hi = self.constraints()
        z = self._solve(H, g, G, lo, hi, key)
        if z is None:
            return _FAILED
        self.x = self.move(z)
        return _OPTIMAL

    def _slack_qp(self, C: FloatArray, lo: FloatArray, hi: FloatArray, key: int) -> LevelStatus:
        """Variables ``(z, w)``: ``min ½‖w‖²`` s.t. ``lo − w ≤ C(x + N z) ≤ hi + w``, ``w ≥ 0``."""
        d, p = self.freedom, C.shape[0]
        G, glo, ghi = self.constraints()
        if G is None:
            G = np.eye(d)
        CN = C if self.N is None else C @ self.N
        cx = C @ self.x
        eye, zeros = np.eye(p), np.zeros((p, d))
        big = np.block([[G, np.zeros((G.shape[0], p))], [CN, -eye], [CN, eye], [zeros, eye]])
        inf = np.full(p, np.inf)
        big_lo = np.concatenate([glo, -inf, lo - cx, np.zeros(p)])
        big_hi = np.concatenate([ghi, hi - cx, inf, inf])
        H = np.zeros((d + p, d + p))
        H[d:, d:] = eye
        z = self._solve(H, np.zeros(d + p), big, big_lo, big_hi, key)
        if z is None:
            return _FAILED
        self.x = self.move(z[:d])
        return _OPTIMAL


def run_cascade(
    levels: list[Level],
    lower: FloatArray,
    upper: FloatArray,
    backend: Backend,
    settings: LexicographicSettings,
) -> HQPSolution:
    """Solve validated levels (see the module docstring); inputs are not checked here."""
    n = lower.shape[0]
    state = _Cascade(n, lower, upper, backend, settings)
    statuses, ranks = [], []
    for key, level in enumerate(levels):
        if isinstance(level, Equality):
            status, rank = state.equality(level.A, level.b, key)
        else:
            status, rank = state.inequality(level.C, level.lower, level.upper, key), 0
        statuses.append(status)
        ranks.append(rank)
    nullity = state.freedom
    if settings.minimum_norm:
        state.minimum_norm(len(levels))
    x = state.x
    bound_violation = max(0.0, float(np.max(np.maximum(lower - x, x - upper), initial=0.0)))
    return HQPSolution(
        x=x,
        residuals=tuple(level.residual(x) for level in levels),
        level_status=tuple(statuses),
        ranks=tuple(ranks),
        nullity=nullity,
        bound_violation=bound_violation,
        backend=backend.name,
        qp_solves=state.qp_solves,
    )

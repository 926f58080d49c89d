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
would cross a bound go to the back-end. A level flagged ``identity`` (a posture on every
joint) needs no factorisation at all: in the orthonormal basis ``N`` its step is
``z = Nᵀ(b − x)``.

Two shortcuts with the same answer come first: columns that no level touches are left
out (:mod:`.columns`, ``run_cascade(columns=…)``), and a stack of equality levels of
certified full row rank whose closed-form answer lies in the box is solved by Cholesky
projectors without any SVD (:mod:`.projected`); anything else goes through the cascade.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import cast

import numpy as np
from scipy.linalg import lapack

from cbopt.cb.hqp.backends import Backend, LevelQP
from cbopt.cb.hqp.columns import embed
from cbopt.cb.hqp.levels import Equality, Level
from cbopt.cb.hqp.polish import polish
from cbopt.cb.hqp.projected import NORMAL_EQUATIONS_FLOOR, closed_form, eligible
from cbopt.cb.hqp.scaling import equilibrate
from cbopt.cb.hqp.solution import Attempt, HQPSolution, LevelStatus
from cbopt.checks import FloatArray, flags, positive
from cbopt.fields import documented


@documented
@dataclass(frozen=True)
class LexicographicSettings:
    """Numerical settings of the cascade (the back-end has its own)."""

    rank_tolerance: float = 1e-10
    """A singular value ``σ ≤ rank_tolerance · max(1, σ_max)`` of a level (restricted to the
    null space above) counts as zero: that direction stays free for the levels below. A
    lower level moving ``δ`` along it changes the level's residual by at most ``σ·δ``."""
    feasibility_tolerance: float = 1e-9
    """How far a closed-form step may cross a bound or inequality and still be accepted."""
    answer_tolerance: float = 1e-6
    """How far a back-end's answer may cross a bound or inequality (in its units), or rise
    above the objective at ``z = 0`` (relative to the equilibrated objective, see
    :mod:`cbopt.cb.hqp.scaling`), and still be taken. Beyond it the answer is refused as
    a failure and the next back-end is tried. Active-set answers (DAQP) meet bounds to
    round-off; ADMM and ALM answers (OSQP, ProxQP) to about their ``eps_abs``."""
    polish_tolerance: float = 1e-5
    """``τ`` of the polishing of an inexact back-end's answer (:mod:`cbopt.cb.hqp.polish`):
    a constraint row within ``τ`` of a bound (a distance in the equilibrated rows) starts
    in the working set. The polished answer must pass the KKT test to
    ``feasibility_tolerance``. 0 turns polishing off."""
    row_floor: float = 1e-12
    """A constraint row of a level QP shorter than ``row_floor · max(1, longest row)`` is
    round-off and dropped before the rows are equilibrated (:mod:`cbopt.cb.hqp.scaling`)."""
    minimum_norm: bool = True
    """Spend the freedom left after the last level on ``min ‖x‖²`` (unique solution)."""
    damping: float = 0.0
    """``λ_max/σ_ref`` of singularity-robust (variable) damping, 0 = exact least squares.
    A level whose conditioning ``c = σ_min/σ_ref`` falls below ``damping_threshold``
    ``ε`` minimises ``‖A_k x − b_k‖² + λ²‖x_k‖²`` instead, with
    ``λ² = (damping·σ_ref)² (1 − (c/ε)²)`` (Maciejewski & Klein 1988; Chiaverini 1997,
    made scale-free) and ``x_k`` its own step: near a singularity the step stays small
    and smooth instead of saturating, and the fixed point (zero error where reachable) is
    unchanged. ``σ_min`` is the smallest kept singular value of the level restricted to
    the null space above, ``A_k N``, and ``σ_ref`` the larger of its largest one and the
    longest row of ``A_k`` itself: so a level squeezed by the levels above (an
    algorithmic singularity, Chiaverini 1997 — a single row whose restriction is nearly
    zero) is damped like a level at its own singularity, not judged by ``A_k N`` alone,
    whose one singular value is always "well conditioned". The null space handed to the
    levels below is not damped, so priorities stay strict: no lower level can change the
    level's residual."""
    damping_threshold: float = 0.0
    """``ε``: the conditioning ``σ_min/σ_ref`` below which damping starts."""
    constrained_damping: float = 0.0
    """``μ/σ_max``, 0 = none: an equality level whose least-squares step crosses a
    constraint (so that its QP is solved) minimises ``‖A_k x − b_k‖² + μ²‖x_k‖²`` instead.
    Near an active barrier the constrained optimum can sit on a far vertex of the box,
    bought with large joint velocities for a vanishing gain (the barrier's rows nearly
    parallel to the task's); this keeps that step small, as the singularity damping does
    for an unconstrained level. The null space handed down is not damped: priorities
    stay strict. Steps inside every constraint are exact."""

    def __post_init__(self) -> None:
        for name in ("rank_tolerance", "feasibility_tolerance", "answer_tolerance", "row_floor"):
            positive(getattr(self, name), f"LexicographicSettings.{name}")
        for name in ("polish_tolerance", "damping", "damping_threshold", "constrained_damping"):
            positive(getattr(self, name), f"LexicographicSettings.{name}", allow_zero=True)
        flags(self, ("minimum_norm",), "LexicographicSettings.")


_OPTIMAL, _RELAXED, _FAILED = LevelStatus.OPTIMAL, LevelStatus.RELAXED, LevelStatus.FAILED


def _dips_below(a: FloatArray, b: FloatArray) -> bool:
    """Whether some ``a_i < b_i`` or is NaN (``argmin`` is a C call, and it finds a NaN
    first; ``.any()`` goes through Python)."""
    d = a - b
    return not bool(d[d.argmin()] >= 0.0) if d.size else False


_gesdd, _potrf, _potrs, _pocon = lapack.dgesdd, lapack.dpotrf, lapack.dpotrs, lapack.dpocon
_trtri = lapack.dtrtri


def _svd(M: FloatArray) -> tuple[FloatArray, FloatArray, FloatArray]:
    """``(Uᵀ, σ, V)`` of ``M = U diag(σ) Vᵀ``: ``V`` square (its trailing columns span the
    null space), ``Uᵀ`` at least its first ``min(m, d)`` rows.

    LAPACK's divide-and-conquer SVD called on ``Mᵀ`` (Fortran-ordered for a C-ordered
    ``M``, so nothing is copied): it returns ``V`` and ``Uᵀ`` directly, at half the call
    overhead of ``numpy.linalg.svd``; a tall ``M`` skips the unneeded full ``U``."""
    full = M.shape[0] < M.shape[1]
    v, sigma, ut, info = _gesdd(M.T, compute_uv=1, full_matrices=full)
    if info != 0:  # no convergence (practically never): the slower, more careful driver
        U, sigma, Vt = np.linalg.svd(M)
        return U.T, sigma, Vt.T
    return ut, sigma, v


def _well_posed_normal_equations(M: FloatArray, floor: float) -> FloatArray | None:
    """Cholesky factor of ``MᵀM`` when ``M`` has full column rank with conditioning
    ``σ_min/σ_max ≥ floor`` (estimated by LAPACK's ``dpocon``), else ``None``."""
    G = M.T @ M
    norm1 = float(np.abs(G).sum(axis=0).max())  # ‖G‖₁, before the factorisation overwrites G
    factor, info = _potrf(G, lower=0, overwrite_a=1)
    if info != 0:
        return None
    rcond, info = _pocon(factor, norm1)
    return factor if info == 0 and rcond >= floor * floor else None


class _Cascade:
    """The state of one solve: ``x``, the null-space basis ``N`` (``None`` = identity) and
    the inequality rows gathered so far (the box, plus relaxed inequality levels)."""

    def __init__(
        self,
        n: int,
        lower: FloatArray,
        upper: FloatArray,
        backends: Sequence[Backend],
        settings: LexicographicSettings,
    ) -> None:
        self.n = n
        # Start from the minimum-norm point of the box (0 unless the box excludes it).
        self.x = np.zeros(n)
        self.at_origin = True  # x = 0 saves A x on the first level
        if n and (lower[lower.argmax()] > 0.0 or upper[upper.argmin()] < 0.0):
            self.x = np.minimum(np.maximum(self.x, lower), upper)
            self.at_origin = False
        self.N: FloatArray | None = None
        self.lower, self.upper = lower, upper
        self._tolerance = -settings.feasibility_tolerance
        self.rows: list[tuple[FloatArray, FloatArray, FloatArray]] = []  # (C, lo, hi)
        self._boxed: np.ndarray | None = None  # the coordinates with a finite bound
        self.backends = backends
        self.settings = settings
        self.qp_solves = 0
        self.attempts: list[Attempt] = []  # of the current step

    @property
    def freedom(self) -> int:
        return self.n if self.N is None else int(self.N.shape[1])

    # ------------------------------------------------------------------ feasibility
    def feasible(self, x: FloatArray) -> bool:
        """Whether ``x`` satisfies the box and the gathered inequality rows, up to the
        feasibility tolerance (a NaN, from a step that overflowed, satisfies nothing)."""
        slack = x - self.lower
        np.minimum(slack, self.upper - x, out=slack)
        if slack.size and not slack[slack.argmin()] >= self._tolerance:
            return False
        tol = self.settings.feasibility_tolerance
        for C, lo, hi in self.rows:
            cx = C @ x
            if _dips_below(cx, lo - tol) or _dips_below(hi + tol, cx):
                return False
        return True

    def constraints(self) -> tuple[FloatArray | None, FloatArray, FloatArray]:
        """All inequalities as ``lo ≤ G z ≤ hi`` in the coordinates of ``N`` around the
        current ``x``, widened to contain ``z = 0`` (so round-off never makes them empty)."""
        x, N = self.x, self.N
        blocks, los, his = [], [], []
        if N is None and not self.rows:
            return None, np.minimum(self.lower - x, 0.0), np.maximum(self.upper - x, 0.0)
        b = self._boxed
        if b is None:  # the bounded coordinates, once per solve
            b = self._boxed = np.flatnonzero(np.isfinite(self.lower) | np.isfinite(self.upper))
        if b.size:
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
        if len(blocks) == 1:  # the box alone (the usual case): nothing to stack
            return blocks[0], los[0], his[0]
        return np.vstack(blocks), np.concatenate(los), np.concatenate(his)

    def move(self, z: FloatArray) -> FloatArray:
        """``x + N z``."""
        return self.x + (z if self.N is None else self.N @ z)

    # ------------------------------------------------------------------ levels
    def equality(self, A: FloatArray, b: FloatArray, key: int) -> tuple[LevelStatus, int]:
        """Solve ``min ‖A x − b‖²`` over the current optimal set, then shrink ``N``."""
        N = self.N
        if A.shape[0] == 0 or (N is not None and N.shape[1] == 0):
            return _OPTIMAL, 0

        M = A if N is None else A @ N
        r = b if self.at_origin else b - A @ self.x
        if M.shape[0] >= M.shape[1]:
            taken = self._takes_all(A, M, r, key)
            if taken is not None:
                return taken
        Ut, sigma, V = _svd(M)
        values = sigma.tolist()
        tol = self.settings.rank_tolerance * max(1.0, values[0]) if values else 0.0
        rank = 0
        for value in values:  # σ is sorted, largest first
            if value <= tol:
                break
            rank += 1
        NV = V if N is None else N @ V  # the level's directions, then its null space
        status = _OPTIMAL
        if rank:
            damping = (
                self._damping(A, N, values[0], values[rank - 1]) if self.settings.damping else 0.0
            )
            full = rank == len(values)  # every singular value kept: no slicing
            kept = sigma if full else sigma[:rank]
            y = (Ut @ r if full and Ut.shape[0] == rank else Ut[:rank] @ r) / (
                (kept * kept + damping) / kept if damping else kept
            )
            step = NV[:, :rank] @ y
            x = step if self.at_origin else self.x + step

            def hessian() -> FloatArray:
                H = M.T @ M
                if damping:
                    H += damping * (V[:, :rank] @ V[:, :rank].T)
                if self.settings.constrained_damping:
                    mu = self.settings.constrained_damping * values[0]
                    H[np.diag_indices_from(H)] += mu * mu
                return H

            status = self._accept_or_qp(x, hessian, lambda: -(M.T @ r), key)
        self.N = NV[:, rank:]
        return status, rank

    def _takes_all(
        self, A: FloatArray, M: FloatArray, r: FloatArray, key: int
    ) -> tuple[LevelStatus, int] | None:
        """A level ``A`` with full column rank in the null space above (``M = A N``: a
        posture over every remaining direction) leaves no null space to hand down, so when
        it is well conditioned its least squares needs no SVD: the normal equations
        ``(MᵀM) z = Mᵀr`` by Cholesky ``MᵀM = RᵀR`` (error ~ κ²·ε, with κ ≤ 1/floor).
        ``None`` when the level is not that well conditioned, or, with damping, when the
        bound ``σ_min(M) ≥ 1/‖R⁻¹‖_F`` does not show it above the damping threshold
        (then the SVD path, with its damping)."""
        s = self.settings
        floor = max(s.damping_threshold if s.damping else 0.0, NORMAL_EQUATIONS_FLOOR)
        factor = _well_posed_normal_equations(M, floor)
        if factor is None:
            return None
        if s.damping and self.N is not None:  # squeezed by the levels above? (σ_ref)
            inverse, info = _trtri(factor, lower=0)
            reference = math.sqrt(float(np.einsum("ij,ij->i", A, A).max()))
            if info != 0 or np.linalg.norm(inverse) * s.damping_threshold * reference > 1.0:
                return None
        g = M.T @ r
        z, _ = _potrs(factor, g)
        status = self._accept_or_qp(self.move(z), lambda: M.T @ M, lambda: -g, key)
        d = M.shape[1]
        self.N = np.zeros((self.n, 0))
        return status, d

    def _damping(
        self, A: FloatArray, N: FloatArray | None, largest: float, smallest: float
    ) -> float:
        """``λ²`` of the variable damping of level ``A`` restricted to ``N``, with kept
        singular values from ``largest`` down to ``smallest`` (``σ_ref``: see
        :attr:`LexicographicSettings.damping`)."""
        s = self.settings
        if N is not None:  # σ_max(A_k N) may be far below A_k's own scale
            largest = max(largest, math.sqrt(float(np.einsum("ij,ij->i", A, A).max())))
        conditioning = smallest / largest
        if s.damping <= 0.0 or conditioning >= s.damping_threshold:
            return 0.0
        return (s.damping * largest) ** 2 * (1.0 - (conditioning / s.damping_threshold) ** 2)

    def identity(self, b: FloatArray, key: int) -> tuple[LevelStatus, int]:
        """``min ‖x − b‖²`` over the current optimal set, with no factorisation: ``N`` has
        orthonormal columns, so ``z = Nᵀ(b − x)``; the level fixes every direction left."""
        d = self.freedom
        if d == 0:
            return _OPTIMAL, 0
        r = b - self.x
        z = r if self.N is None else self.N.T @ r
        # H = NᵀN = I, g = −Nᵀr
        status = self._accept_or_qp(self.move(z), lambda: np.eye(d), lambda: -z, key)
        self.N = np.zeros((self.n, 0))
        return status, d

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

    def minimum_norm(self, key: int) -> LevelStatus:
        """``min ‖x‖²`` over the final optimal set: ``z = −Nᵀx`` unless a bound is hit."""
        if self.freedom == 0:
            return _OPTIMAL
        N = self.N
        z = -self.x if N is None else -(N.T @ self.x)
        d = self.freedom
        return self._accept_or_qp(self.move(z), lambda: np.eye(d), lambda: -z, key)

    # ------------------------------------------------------------------ back-end calls
    def _accept_or_qp(
        self,
        x: FloatArray,
        hessian: Callable[[], FloatArray],
        gradient: Callable[[], FloatArray],
        key: int,
    ) -> LevelStatus:
        """Take the level's closed-form step to ``x`` if it is feasible — the unconstrained
        optimum inside the feasible set is the constrained one — else solve the level's
        QP ``min ½ zᵀHz + gᵀz`` (``H`` and ``g`` built only then)."""
        if self.feasible(x):
            self.x = x
            self.at_origin = False
            return _OPTIMAL
        return self._qp(hessian(), gradient(), key)

    def _solve(
        self,
        H: FloatArray,
        g: FloatArray,
        G: FloatArray | None,
        lo: FloatArray,
        hi: FloatArray,
        key: int,
        start: FloatArray | None = None,
    ) -> FloatArray | None:
        """The level QP ``min ½ zᵀHz + gᵀz s.t. lo ≤ G z ≤ hi`` by the first back-end whose
        answer passes :meth:`_refusal` against the feasible point ``start`` (default
        ``z = 0``), each solving the equilibrated QP
        (:func:`~cbopt.cb.hqp.scaling.equilibrate`, same minimiser); every try is
        recorded in :attr:`attempts`. ``None`` when all of them fail."""
        self.qp_solves += 1
        qp = LevelQP(H, g, G, lo, hi, key)
        if not (np.isfinite(H).all() and np.isfinite(g).all()):
            self.attempts.append(Attempt("cascade", False, "the QP overflows float64"))
            return None
        scaled = equilibrate(qp, self.settings.row_floor)
        bar = 0.0 if start is None else scaled.objective(start)
        s = self.settings
        for backend in self.backends:
            result = backend.solve(scaled)
            z, info = result.z, result.info
            if result.ok and z is not None and not backend.exact and s.polish_tolerance > 0.0:
                polished = polish(scaled, z, s.polish_tolerance, s.feasibility_tolerance)
                if polished is not None:
                    z, info = polished, f"{info}, polished"
            refusal = self._refusal(qp, scaled, z, bar) if result.ok else info
            self.attempts.append(Attempt(backend.name, refusal is None, refusal or info))
            if refusal is None:
                return z
        return None

    def _refusal(
        self, qp: LevelQP, scaled: LevelQP, z: FloatArray | None, bar: float
    ) -> str | None:
        """Why a back-end's "solved" answer cannot be taken, or ``None``: it must be finite,
        meet the constraints to :attr:`~LexicographicSettings.answer_tolerance` and have
        an (equilibrated) objective no more than that above ``bar``, the objective at a
        known feasible point."""
        tol = self.settings.answer_tolerance
        if z is None or z.shape != qp.g.shape or not np.isfinite(z).all():
            return "its answer is not a finite vector"
        violation = qp.violation(z)
        if violation > tol:
            return f"its answer violates a constraint by {violation:.1e}"
        excess = scaled.objective(z) - bar
        if excess > tol:
            return f"its answer is worse than a known feasible point by {excess:.1e}"
        return None

    def _qp(self, H: FloatArray, g: FloatArray, key: int) -> LevelStatus:
        G, lo, hi = self.constraints()
        z = self._solve(H, g, G, lo, hi, key)
        if z is None:
            return _FAILED
        self.x = self.move(z)
        self.at_origin = False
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
        start = np.concatenate([np.zeros(d), np.maximum(np.maximum(lo - cx, cx - hi), 0.0)])
        z = self._solve(H, np.zeros(d + p), big, big_lo, big_hi, key, start)
        if z is None:
            return _FAILED
        self.x = self.move(z[:d])
        self.at_origin = False
        return _OPTIMAL


def run_cascade(
    levels: list[Level],
    lower: FloatArray,
    upper: FloatArray,
    backends: Sequence[Backend],
    settings: LexicographicSettings,
    *,
    columns: slice | np.ndarray | None = None,
    identity: Sequence[bool] = (),
    block: slice | None = None,
    try_closed_form: bool = True,
) -> HQPSolution:
    """Solve validated levels (see the module docstring); inputs are not checked here.
    ``backends`` is the primary back-end, then its fall-backs in order. With ``columns``
    (every level zero on the other columns) the cascade runs on those columns alone
    (:mod:`.columns`: the same solution), ``identity[k]`` saying that level k is the
    identity matrix on them. ``block`` (without ``columns``): the last level is square
    and the identity outside its diagonal block ``A[block, block]`` (a posture over a
    floating base; :func:`~.projected.block_identity_level`). ``try_closed_form``:
    ``False`` goes straight to the cascade (:attr:`HQPSolution.closed_form` says what
    happened)."""
    lo, hi = (lower, upper) if columns is None else (lower[columns], upper[columns])
    flags = identity if columns is not None else [False] * len(levels)
    block = block if columns is None else None
    tried: bool | None = None
    if try_closed_form and eligible(levels, flags, lo.shape[0], block):
        s = settings
        taken = closed_form(levels, flags, lo, hi, columns=columns,
                            floor=s.damping_threshold if s.damping else 0.0,
                            rank_tolerance=s.rank_tolerance,
                            feasibility_tolerance=s.feasibility_tolerance,
                            minimum_norm=s.minimum_norm, block=block,
                            steps_in_box=s.constrained_damping > 0.0,
                            damping=s.damping)  # fmt: skip
        if taken is not None:
            x, ranks, nullity = taken
            return _solution(levels, lower, upper, backends, columns, x, ranks, nullity,
                             closed_form=True)  # fmt: skip
        tried = False
    state = _Cascade(lo.shape[0], lo, hi, backends, settings)
    statuses, ranks, attempts = [], [], []
    no_attempts: tuple[Attempt, ...] = ()
    for key, level in enumerate(levels):
        state.attempts = []
        if isinstance(level, Equality):
            if level.identity or (columns is not None and identity[key]):
                status, rank = state.identity(level.b, key)
            else:
                A = level.A if columns is None else level.A[:, columns]
                status, rank = state.equality(A, level.b, key)
        else:
            # the bounds are arrays once the level is built (Inequality.__post_init__)
            C = level.C if columns is None else level.C[:, columns]
            c_lo, c_hi = cast(FloatArray, level.lower), cast(FloatArray, level.upper)
            status, rank = state.inequality(C, c_lo, c_hi, key), 0
        statuses.append(status)
        ranks.append(rank)
        attempts.append(tuple(state.attempts) if state.attempts else no_attempts)
    nullity = state.freedom
    state.attempts = []
    final = state.minimum_norm(len(levels)) if settings.minimum_norm else _OPTIMAL
    attempts.append(tuple(state.attempts) if state.attempts else no_attempts)
    return _solution(levels, lower, upper, backends, columns, state.x, ranks, nullity,
                     statuses, state.qp_solves, attempts, final, closed_form=tried)  # fmt: skip


def _solution(
    levels: list[Level],
    lower: FloatArray,
    upper: FloatArray,
    backends: Sequence[Backend],
    columns: slice | np.ndarray | None,
    x: FloatArray,
    ranks: list[int],
    nullity: int,
    statuses: list[LevelStatus] | None = None,
    qp_solves: int = 0,
    attempts: list[tuple[Attempt, ...]] | None = None,
    final: LevelStatus = _OPTIMAL,
    *,
    closed_form: bool | None,
) -> HQPSolution:
    """The record of a solve (on ``columns`` when given: ``x`` then embedded in the whole
    problem, :mod:`.columns`); no ``statuses`` and no ``attempts``: every level optimal
    in closed form."""
    if columns is not None:
        nullity += lower.shape[0] - x.shape[0]
        x = embed(x, columns, lower, upper)
    return HQPSolution(
        x=x,
        level_status=tuple(statuses) if statuses is not None else (_OPTIMAL,) * len(levels),
        ranks=tuple(ranks),
        nullity=nullity,
        backend=backends[0].name,
        qp_solves=qp_solves,
        levels=tuple(levels),
        lower=lower,
        upper=upper,
        attempts=tuple(attempts) if attempts is not None else ((),) * (len(levels) + 1),
        minimum_norm_status=final,
        closed_form=closed_form,
    )

r"""The torque energy with Pinocchio's dynamics: a Gauss–Newton SQP over DAQP, built once.

The NLP of :mod:`cbopt.dmp.energy_problem` for ``objective="torque"``, in the weights
``w = vec(W)`` (``n_w = n_dof n_basis``), is a constrained nonlinear least-squares problem::

    minimise  J(w) = ‖r(w)‖² + λ ‖w − w₀‖² / n_w,   r = vec(√(c_k / E(w₀)) T_k(w))
    s.t.      lower ≤ A w + b ≤ upper               (the linear groups, merged rows)
              −τ_max,i ≤ T_k,i(w) ≤ τ_max,i         (the torque limits)

:class:`GaussNewtonSQP` solves it with its structure (Nocedal & Wright 2006, §10.3 and
§18.3). It replaced CasADi's ``sqpmethod`` here, which builds its NLP per solve,
cold-starts DAQP at every iteration (70 % of a 7-DOF Panda's 20 s went to DAQP setting up
the same 1400 rows again) and stops only at an absolute stationarity tolerance:

- **Affine kinematics, sample-local dynamics.** ``X = Sx W + ox`` … are constant, so the
  residuals' Jacobian is ``∂T[k, i]/∂W[b, j] = ∂τ_i/∂x_j Sx[k, b] + ∂τ_i/∂ẋ_j Sv[k, b] +
  ∂τ_i/∂ẍ_j Sa[k, b]`` from Pinocchio's RNEA derivatives at each sample — one sweep per
  iterate, which leaves the torques too (``computeRNEADerivatives`` runs the RNEA; every
  trial point of the line search is evaluated with its Jacobian, since the first is
  nearly always accepted and then it is the next QP's), no automatic differentiation;
  the constant rows are built once per problem.
- **Gauss–Newton QPs, condensed and dense.** Each iteration solves, with DAQP, the convex QP
  of the step ``d``::

      min ½ dᵀ H d + gᵀ d,   H = 2 JᵣᵀJᵣ + 2λ/n_w I,   g = 2 Jᵣᵀ r + 2λ/n_w (w − w₀)
      s.t. the linear rows at w + d, the torque rows linearised (T + J_T d)

  ``H`` is positive definite: no convexification, and ``−(gᵀd + ½ dᵀHd)`` is the decrease
  the model predicts, zero exactly at a KKT point. The QP goes to DAQP in its
  least-distance form (``H = L Lᵀ``, ``u = Lᵀd + L⁻¹g``: ``min ½‖u‖²`` over the rows of
  ``G L⁻ᵀ``), the triangular solves done once per row and iteration by LAPACK/BLAS rather
  than inside DAQP's setup at every call.
- **Screened rows, warm-started active set.** Most of the every-sample limit and
  trust-region rows stay far from their bounds, and DAQP's work grows with its rows. Each
  QP holds the equalities, the rows of the last working set and, of the rows within
  ``settings.screening`` (a fraction of the row's bound width) of a bound, the peaks of
  each such stretch — the rows nearer to their bound than both neighbours (:func:`_peaks`:
  a path that hugs its trust region touches it at its peaks; ``energy_optimal``'s two-link
  arm on its 5 ms grid ends with 1340 of its 2680 trust rows within 1 % of the bound and
  57 active). Of the rows its step breaks, the peaks of each violated stretch join and it
  is solved again from its own multipliers (``dual_start``), until its step meets every
  row — so it is the step of the QP with every row. The next iteration starts from this
  working set.
- **Why a fine grid takes iterations.** Where the energy is concave in the path (gravity
  torques, ``d²cos²q/dq² < 0``) the optimum presses the path against its trust region:
  on ``energy_optimal``'s two-link arm (5 ms grid) 1340 of the 2680 trust rows end
  within 1 % of their bound and 57 are active, mostly pairs of neighbouring samples (the
  peaks where the path touches the bound), and the exact Hessian is indefinite
  (eigenvalues −6e-3 … 4e-3). Each step moves the touching samples by one or two; the
  full steps are always accepted yet decrease the cost about twice as much as the convex
  model predicts, and the predicted decrease falls slowly: 15 iterations to ``1e-5``
  from the learned weights (11 with the exact Hessian by finite differences, its
  eigenvalues clipped — no gain for their cost). Started from the optimum on a coarser
  grid (``settings.coarse_start``, :mod:`cbopt.dmp.optimize`) the peaks are nearly in
  place: 5 iterations.
- **Globalisation:** an Armijo backtracking line search on the ℓ₁ merit function
  ``J + ν Σ max(0, violation)`` (``ν`` above the largest multiplier; N&W §18.3).
- **Termination at the requested relative tolerance:** ``optimal`` when every row holds
  within ``feasibility_tolerance`` and the decrease the QP model predicts is at most
  ``settings.relative_tolerance · J(w)`` — a first-order check (the step vanishes only at a
  KKT point) and the Gauss–Newton estimate of ``J(w) − J(w*)``; where the torques'
  curvature, which Gauss–Newton leaves out, lowers the cost faster than the model says it
  underestimates (measured: ``energy_optimal``'s two-link arm on its 5 ms grid stopped at
  ``1e-5`` with the cost 4.7e-5 above the optimum found at ``1e-10``). Otherwise it stops
  at ``max_iterations`` or when the line search cannot decrease the merit function; the
  outcome's ``status`` names the criterion.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, NamedTuple

import daqp
import numpy as np
from scipy.linalg import cholesky, solve_triangular
from scipy.linalg.blas import dsyrk as syrk
from tqdm.auto import tqdm

from cbopt.checks import FloatArray
from cbopt.dmp.energy_nlp import DAQP_TIGHTER, LINE_SEARCH_STEPS, NlpOutcome, merged_linear_rows
from cbopt.dmp.energy_problem import EnergyProblem

if TYPE_CHECKING:
    from cbopt.dmp.optimize import EnergySettings

#: DAQP reads a bound of magnitude ≥ 1e30 as none; its senses for an inequality and an
#: equality row.
_INF, _INEQUALITY, _EQUALITY = 1e30, 0, 5

#: Armijo's sufficient-decrease fraction of the merit function's directional derivative.
ARMIJO = 1e-4

#: The merit weight ``ν`` is kept this factor above the largest QP multiplier.
MERIT_MARGIN = 2.0

#: Re-solves of one QP at most, each adding the rows its step broke (then all rows).
MAX_ADDITIONS = 12


class _Point(NamedTuple):
    """An iterate: weights ``w``, cost ``J``, every row's value, the torques ``T``
    (``(n, n_tau)``) and their Jacobian ``∂vec(T)/∂w`` (``(n n_tau, n_w)``, ``vec``
    column-major: a torque joint's samples are consecutive rows)."""

    w: FloatArray
    cost: float
    values: FloatArray
    tau: FloatArray
    jac: FloatArray


class _Step(NamedTuple):
    """A QP step ``d``, its multipliers on every row (0 for rows left out), the decrease the
    model predicts and how the QP ended."""

    d: FloatArray
    multipliers: FloatArray
    slope: float
    """``gᵀd``: the cost's directional derivative along ``d``."""
    predicted: float
    status: str


class GaussNewtonSQP:
    """The Gauss–Newton SQP of one :class:`~cbopt.dmp.energy_problem.EnergyProblem` with the
    torque objective (module docstring). Built once per problem — the merged linear rows,
    the torque rows' indices and the residual weights — and reused by every solve of it
    (the energy solve, and again after a torque-limit restoration)."""

    def __init__(self, problem: EnergyProblem, settings: EnergySettings) -> None:
        self.problem, self.settings = problem, settings
        A, b, lower, upper, _ = merged_linear_rows(problem)
        self._A, self._b = A, b
        n, n_tau = problem.amap.t.size, problem.joints.n_tau
        index, lo, hi = [np.zeros(0, dtype=np.intp)], [lower], [upper]
        for group in problem.nonlinear_constraints:  # entries of T (n, n_tau) column-major
            cols = np.asarray(group.columns, dtype=np.intp)
            index.append((cols[:, None] * n + np.arange(n)[None, :]).ravel())
            lo.append(group.lower)
            hi.append(group.upper)
        self._torque_rows = np.concatenate(index)
        self._G = np.vstack([A, np.zeros((self._torque_rows.size, A.shape[1]))])
        self._lower, self._upper = np.concatenate(lo), np.concatenate(hi)
        self._equal = self._lower == self._upper
        width = self._upper - self._lower
        self._width = np.where(np.isfinite(width), width, 1.0)
        amap = problem.amap
        self._maps = (amap.Sx, amap.Sv, amap.Sa)
        self._root = np.sqrt(problem.quadrature / problem.energy_scale)  # √(c_k / E(w₀))
        self._roots = np.tile(self._root, n_tau)[:, None]  # per row of vec(T)
        self._trust = 2.0 * problem.trust_weight / problem.n_weights
        self._w0 = problem.weights.T.ravel()

    # ------------------------------------------------------------------ evaluations
    def _signals(self, w: FloatArray) -> tuple[FloatArray, FloatArray, FloatArray]:
        W = w.reshape(self.problem.weights.shape[::-1]).T
        a = self.problem.amap
        return a.Sx @ W + a.ox, a.Sv @ W + a.ov, a.Sa @ W + a.oa

    def point(self, w: FloatArray) -> _Point:
        """Cost, row values, torques and their Jacobian at ``w`` (one Pinocchio pass: the
        RNEA derivatives leave the torques too; a trial point of the line search is nearly
        always accepted, and then its Jacobian is the next QP's)."""
        x, xd, xdd = self._signals(w)
        tau, blocks = self.problem.joints.torques_and_derivatives(x, xd, xdd)
        r = tau * self._root[:, None]
        step = w - self._w0
        cost = float(np.sum(r * r)) + 0.5 * self._trust * float(step @ step)
        values = np.concatenate([self._A @ w + self._b, tau.T.ravel()[self._torque_rows]])
        return _Point(w, cost, values, tau, self._jacobian(blocks))

    def _excess(self, values: FloatArray) -> FloatArray:
        return np.maximum(self._lower - values, 0.0) + np.maximum(values - self._upper, 0.0)

    def _jacobian(self, blocks: tuple[FloatArray, FloatArray, FloatArray]) -> FloatArray:
        """``∂vec(T)/∂w`` (``(n n_tau, n_w)``, ``vec`` column-major) from the RNEA
        derivatives ``blocks`` (module docstring)."""
        (n, n_tau, n_dof), n_basis = blocks[0].shape, self._maps[0].shape[1]
        jac = np.zeros((n_tau, n, n_dof, n_basis))
        for d, S in zip(blocks, self._maps, strict=True):
            jac += d.transpose(1, 0, 2)[:, :, :, None] * S[None, :, None, :]
        return jac.reshape(n_tau * n, n_dof * n_basis)

    # ------------------------------------------------------------------ the QP
    def _step(self, p: _Point, working: np.ndarray, multipliers: FloatArray) -> _Step:
        """The Gauss–Newton QP step at ``p`` over every row (module docstring), screened and
        warm-started from the rows ``working`` and their ``multipliers``."""
        jac = p.jac
        jr = jac * self._roots
        r = (p.tau * self._root[:, None]).T.ravel()
        H = syrk(2.0, jr.T, lower=1)  # the lower triangle of 2 JᵣᵀJᵣ (no copy: Fortran order)
        H[np.diag_indices_from(H)] += self._trust
        g = 2.0 * (jr.T @ r) + self._trust * (p.w - self._w0)
        G = self._G  # every row's Jacobian: the linear rows' constant, the torque rows' now
        G[self._A.shape[0] :] = jac[self._torque_rows]
        lo, hi = self._lower - p.values, self._upper - p.values
        gap = np.minimum(-lo, hi)
        screening = self.settings.screening
        near = np.maximum(screening * self._width - gap, 0.0)  # depth into the band
        keep = self._equal | working | _peaks(near, 0.0) | (screening >= 1.0)
        tol = self.settings.feasibility_tolerance
        # the least-distance form: H = L Lᵀ, u = Lᵀd + L⁻¹g, min ½‖u‖² s.t. the rows of
        # M = G L⁻ᵀ shifted by M L⁻¹g (the products by BLAS, not in DAQP's setup)
        L = cholesky(H, lower=True, overwrite_a=True, check_finite=False)
        h = solve_triangular(L, g, lower=True, check_finite=False)
        lam, start = np.zeros(G.shape[0]), multipliers.copy()
        d, status = np.zeros_like(p.w), "QP: no solve"
        M_all, done = np.empty_like(G), np.zeros(G.shape[0], dtype=bool)
        for addition in range(MAX_ADDITIONS + 1):
            new = np.flatnonzero(keep & ~done)  # rows of M not computed yet
            M_all[new] = solve_triangular(L, G[new].T, lower=True, check_finite=False).T
            done[new] = True
            rows = np.flatnonzero(keep)
            M = M_all[rows]
            shift = M @ h
            sense = np.where(self._equal[rows], _EQUALITY, _INEQUALITY).astype(np.intc)
            u, _, flag, info = daqp.solve(
                None, None, M, np.minimum(hi[rows] + shift, _INF),
                np.maximum(lo[rows] + shift, -_INF), sense, dual_start=start[rows],
                primal_tol=tol * DAQP_TIGHTER,
            )  # fmt: skip
            if flag != 1:
                status = f"QP failed (DAQP exit flag {flag})"
                return _Step(np.zeros_like(p.w), lam, 0.0, 0.0, status)
            d = solve_triangular(L, u - h, lower=True, trans="T", check_finite=False)
            lam[:] = 0.0
            lam[rows] = info["lam"]
            start = lam.copy()
            moved = G @ d
            over = np.where(keep, 0.0, np.maximum(lo - moved, 0.0) + np.maximum(moved - hi, 0.0))
            if not (over > tol).any():
                status = "QP solved"
                break
            keep |= _peaks(over, tol)
            if addition == MAX_ADDITIONS - 1:
                keep[:] = True
        slope, curvature = float(g @ d), float(np.sum((L.T @ d) ** 2))  # dᵀHd = ‖Lᵀd‖²
        return _Step(d, lam, slope, -(slope + 0.5 * curvature), status)

    # ------------------------------------------------------------------ the iterations
    def solve(self, start: FloatArray | None = None) -> NlpOutcome:
        """Iterate from ``start`` (default the learned weights; ``(n_basis, n_dof)``) until
        the relative-tolerance test holds, the line search fails or ``max_iterations``."""
        settings, problem = self.settings, self.problem
        w = (problem.weights if start is None else start).T.ravel().copy()
        p = self.point(w)
        working = np.zeros(p.values.size, dtype=bool)
        multipliers = np.zeros(p.values.size)
        nu, success, status = 0.0, False, "max_iterations"
        bar = tqdm(desc="energy", unit="it", delay=0.5, disable=not settings.progress, leave=False)
        for iteration in range(settings.max_iterations + 1):
            step = self._step(p, working, multipliers)
            excess = self._excess(p.values)
            bar.update(1)
            bar.set_postfix(cost=f"{p.cost:.6g}", refresh=False)
            if settings.verbose:
                print(f"{iteration:4d}  J {p.cost:.9e}  predicted {step.predicted:.2e}  "
                      f"violation {excess.max(initial=0.0):.2e}  {step.status}")  # fmt: skip
            if step.status != "QP solved":
                status = step.status
                break
            if excess.max(initial=0.0) <= settings.feasibility_tolerance and (
                step.predicted <= settings.relative_tolerance * abs(p.cost)
            ):
                success = True
                status = (
                    f"converged: predicted decrease {step.predicted:.2e} ≤ "
                    f"{settings.relative_tolerance:g} × J"
                )
                break
            if iteration == settings.max_iterations:
                status = f"max_iterations ({settings.max_iterations})"
                break
            working, multipliers = step.multipliers != 0.0, step.multipliers
            nu = max(nu, MERIT_MARGIN * float(np.abs(step.multipliers).max(initial=0.0)))
            # the ℓ₁ merit's directional derivative along a step meeting the linearised
            # rows (N&W eq. 18.29)
            slope = step.slope - nu * float(excess.sum())
            merit = p.cost + nu * float(excess.sum())
            alpha, accepted = 1.0, None
            for _ in range(LINE_SEARCH_STEPS):
                trial = self.point(p.w + alpha * step.d)
                trial_merit = trial.cost + nu * float(self._excess(trial.values).sum())
                if trial_merit <= merit + ARMIJO * alpha * slope:
                    accepted = trial
                    break
                alpha *= 0.5
            if accepted is None:
                status = "line search: no decrease of the merit function"
                break
            p = accepted
        bar.close()
        n_basis, n_dof = problem.weights.shape
        return NlpOutcome(
            weights=p.w.reshape(n_dof, n_basis).T,
            success=success,
            status=status,
            iterations=iteration,
        )


def _peaks(over: FloatArray, tol: float) -> np.ndarray:
    """The rows with ``over`` (an excess over a bound, or the depth into the screening band)
    above ``tol`` and at least their neighbours' in row order (an every-sample group's rows
    are consecutive samples: the peaks of a stretch, the rows that become active; the rest
    of the stretch joins only if a step breaks it)."""
    peaks = over > tol
    peaks[1:] &= over[1:] >= over[:-1]
    peaks[:-1] &= over[:-1] >= over[1:]
    return peaks


def solve_gauss_newton(
    problem: EnergyProblem, settings: EnergySettings, start: FloatArray | None = None
) -> NlpOutcome:
    """Solve the torque-energy NLP of ``problem`` from ``start`` (default: the learned
    weights; shape ``(n_basis, n_dof)``) by :class:`GaussNewtonSQP`."""
    return GaussNewtonSQP(problem, settings).solve(start)

r"""Learning the weights from a demonstration (notation: :mod:`cbopt.dmp`).

The demonstration's samples ``x(t_k)`` with velocities ``ẋ`` and accelerations ``ẍ`` give
the forcing term the transformation system would have needed (the report's eq. for
``f_target``, with ``v = τ ẋ``)::

    f_target(s_k) = (τ² ẍ_k + D τ ẋ_k) / K − (g − x_k) + (g − x0) s_k

and the weights minimise ``J(w) = Σ_k (f_target(s_k) − Φ[k] w)² + λ ‖w‖²`` (ridge ``λ ≥ 0``,
one independent problem per DOF, all sharing the features ``Φ``). :func:`solve_lstsq`
solves it exactly; :func:`solve_gd` is the report's gradient-descent alternative and
converges to the same minimiser.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy.linalg.blas import dsyrk
from scipy.linalg.lapack import dpotrf, dpotrs

from cbopt.checks import FloatArray
from cbopt.errors import InputError, SolverError

#: A Cholesky factor whose squared diagonal spread is below this is treated as singular and
#: the minimum-norm least-squares solution is used instead (a demonstration that leaves
#: some Gaussians without samples).
_SINGULAR = 1e-13


@dataclass(frozen=True)
class GDSettings:
    """Settings of the gradient descent of :func:`solve_gd`.

    Nesterov's accelerated gradient on the Jacobi-preconditioned problem (every feature
    column scaled to unit norm), with step ``1/L`` and momentum
    ``(√L − √μ)/(√L + √μ)`` from the extreme eigenvalues ``L``, ``μ`` of the scaled
    normal matrix. Stops when every component of the gradient is at most ``tol`` times the
    largest component of the gradient at ``w = 0``, or after ``max_iter`` iterations.
    """

    max_iter: int = 100_000
    tol: float = 1e-12

    def __post_init__(self) -> None:
        if self.max_iter < 1:
            raise InputError(f"max_iter must be ≥ 1, got {self.max_iter}")
        if not (math.isfinite(self.tol) and self.tol > 0):
            raise InputError(f"tol must be finite and > 0, got {self.tol}")


class FiniteDifference:
    """The time derivative on a strictly increasing, possibly non-uniform grid ``t``
    (``n ≥ 3``): the second-order three-point formulas of ``numpy.gradient(...,
    edge_order=2)`` (central inside, one-sided at both ends), with the weights computed
    once for the grid. Applied to ``x`` it gives ``ẋ``, applied to ``ẋ`` it gives ``ẍ``.
    """

    def __init__(self, t: FloatArray) -> None:
        h = np.diff(t)
        h1, h2 = h[:-1], h[1:]
        self._prev = (-h2 / (h1 * (h1 + h2)))[:, None]
        self._mid = ((h2 - h1) / (h1 * h2))[:, None]
        self._next = (h1 / (h2 * (h1 + h2)))[:, None]
        a, b = h[0], h[1]
        self._first = (-(2 * a + b) / (a * (a + b)), (a + b) / (a * b), -a / (b * (a + b)))
        a, b = h[-2], h[-1]
        self._last = (b / (a * (a + b)), -(a + b) / (a * b), (2 * b + a) / (b * (a + b)))

    def __call__(self, y: FloatArray) -> FloatArray:
        """``dy/dt`` of samples ``y``, shape ``(n, n_dof)``."""
        out = np.empty_like(y)
        inner = out[1:-1]
        np.multiply(self._prev, y[:-2], out=inner)
        inner += self._mid * y[1:-1]
        inner += self._next * y[2:]
        c0, c1, c2 = self._first
        out[0] = c0 * y[0] + c1 * y[1] + c2 * y[2]
        c0, c1, c2 = self._last
        out[-1] = c0 * y[-3] + c1 * y[-2] + c2 * y[-1]
        return out


def forcing_target(
    x: FloatArray,
    xd: FloatArray,
    xdd: FloatArray,
    s: FloatArray,
    *,
    x0: FloatArray,
    goal: FloatArray,
    tau: float,
    K: float,
    D: float,
) -> FloatArray:
    """``f_target = (τ² ẍ + D τ ẋ)/K − (g − x) + (g − x0) s``, shape ``(n, n_dof)``."""
    f = (tau * tau / K) * xdd
    f += (D * tau / K) * xd
    f += x
    f -= goal
    f += np.multiply.outer(s, goal - x0)
    return f


def normal_equations(
    phi: FloatArray, targets: FloatArray, ridge: float
) -> tuple[FloatArray, FloatArray, FloatArray]:
    """Column scaling ``d`` (``1/‖Φ_i‖``), the scaled normal matrix ``d (ΦᵀΦ + λI) d``
    (upper triangle only) and right-hand side ``d Φᵀ F`` of ``J``."""
    gram = dsyrk(1.0, phi.T)  # ΦᵀΦ by a symmetric rank-k update: half the work of Φᵀ @ Φ
    gram[np.diag_indices_from(gram)] += ridge
    diag = np.diag(gram).copy()
    d = np.ones_like(diag)
    d[diag > 0] = 1.0 / np.sqrt(diag[diag > 0])
    gram *= d[:, None]
    gram *= d[None, :]
    return d, gram, d[:, None] * (phi.T @ targets)


def solve_lstsq(phi: FloatArray, targets: FloatArray, ridge: float = 0.0) -> FloatArray:
    """The minimiser of ``J`` for every DOF, shape ``(n_basis, n_dof)``.

    Cholesky factorisation of the column-scaled normal equations (the features of one
    Gaussian scale with ``s``, so the scaling removes most of their ill-conditioning); when
    the factor is (numerically) singular, the minimum-norm solution by SVD
    (``numpy.linalg.lstsq``) instead.
    """
    d, gram, rhs = normal_equations(phi, targets, ridge)
    factor, info = dpotrf(gram, lower=0, overwrite_a=1)
    diag = np.abs(np.diag(factor))
    if info == 0 and diag.min() ** 2 >= _SINGULAR * diag.max() ** 2:
        return d[:, None] * dpotrs(factor, rhs, lower=0)[0]
    n_basis = phi.shape[1]
    a = np.vstack([phi, math.sqrt(ridge) * np.eye(n_basis)]) if ridge > 0 else phi
    rhs_full = np.vstack([targets, np.zeros((n_basis, targets.shape[1]))]) if ridge else targets
    return np.linalg.lstsq(a * d, rhs_full, rcond=None)[0] * d[:, None]


def solve_gd(
    phi: FloatArray, targets: FloatArray, ridge: float = 0.0, settings: GDSettings | None = None
) -> tuple[FloatArray, int]:
    """Minimise ``J`` by gradient descent (:class:`GDSettings`); returns the weights,
    shape ``(n_basis, n_dof)``, and the number of iterations.

    Raises :class:`~cbopt.errors.SolverError` when ``max_iter`` is reached first.
    """
    settings = settings or GDSettings()
    d, gram, rhs = normal_equations(phi, targets, ridge)
    gram = np.triu(gram) + np.triu(gram, 1).T
    eig = np.linalg.eigvalsh(gram)
    big, small = float(eig[-1]), max(float(eig[0]), 0.0)
    if big <= 0:
        return np.zeros_like(rhs), 0
    momentum = (math.sqrt(big) - math.sqrt(small)) / (math.sqrt(big) + math.sqrt(small))
    stop = settings.tol * float(np.abs(rhs).max())
    y = y_prev = g_y = g_prev = np.zeros_like(rhs)  # iterates and their products gram @ y
    for it in range(1, settings.max_iter + 1):
        ahead = y + momentum * (y - y_prev)
        g_ahead = g_y + momentum * (g_y - g_prev)  # gram @ ahead, by linearity
        y_prev, g_prev = y, g_y
        y = ahead - (g_ahead - rhs) / big
        g_y = gram @ y
        if float(np.abs(g_y - rhs).max()) <= stop:
            return d[:, None] * y, it
    raise SolverError(
        f"gradient descent did not reach tol={settings.tol} in {settings.max_iter} "
        f"iterations (condition number {big / max(small, 1e-300):.1e}); raise "
        "GDSettings.max_iter, add a ridge, or use method='lstsq'"
    )

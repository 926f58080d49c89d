r"""Learning the weights from the rollout itself: least squares on the movement, not on the
forcing term (notation: :mod:`cbopt.dmp`).

The forcing-term fit (:mod:`cbopt.dmp.fitting`) makes ``f(s)`` match the forcing the
demonstration would have needed, which is exact only when ``ẋ`` and ``ẍ`` are the true
derivatives of ``x``; errors in them (finite differences of a recorded motor command, a
recording's own velocities that were never its positions' derivatives) pass into the
rollout unweighted, and a small forcing residual can still integrate into a large position
error. On a fixed grid the rollout is affine in the weights (:mod:`cbopt.dmp.affine`),
``x(w) = Sx w + ox``, so the error of the movement itself can be minimised directly::

    J(w) = Σ_k ‖x_k(w) − x̂_k‖²
         + λ_v Σ_k ‖τ (ẋ_k(w) − ẋ̂_k)‖² + λ_a Σ_k ‖τ² (ẍ_k(w) − ẍ̂_k)‖²  + λ ‖w‖²

over the demonstration's samples ``x̂_k`` (and ``ẋ̂_k``, ``ẍ̂_k``) plus the virtual rest
samples at the goal after ``τ`` (``x̂ = g``, ``ẋ̂ = ẍ̂ = 0``). The velocity and
acceleration weights ``λ_v``, ``λ_a`` (:class:`RolloutFitSettings`, default 0) are
dimensionless: ``τ`` and ``τ²`` scale the derivatives to the positions' units. The design
``[Sx; √λ_v τ Sv; √λ_a τ² Sa]`` is the same for every DOF (it depends only on ``K, D, α,
τ``, the basis and the grid), so one Cholesky factorisation of its column-scaled normal
matrix serves all DOF at once (:func:`cbopt.dmp.fitting.solve_lstsq`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from cbopt.checks import FloatArray
from cbopt.dmp.affine import AffineRollout
from cbopt.dmp.fitting import solve_lstsq
from cbopt.errors import InputError


@dataclass(frozen=True)
class RolloutFitSettings:
    """The derivative weights of the rollout fit's cost (module docstring):
    ``velocity_weight`` ``λ_v`` and ``acceleration_weight`` ``λ_a``, dimensionless, ≥ 0.
    Both 0 (the default) fit the positions alone; a small ``λ_a`` (1e-5 …) trades a little
    of the positions' accuracy for a movement that follows the demonstration's
    accelerations (fewer wiggles where the demonstration's own are smooth)."""

    velocity_weight: float = 0.0
    acceleration_weight: float = 0.0

    def __post_init__(self) -> None:
        for name in ("velocity_weight", "acceleration_weight"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int | float):
                raise InputError(f"{name} must be a number ≥ 0, got {value!r}")
            if not (math.isfinite(value) and value >= 0):
                raise InputError(f"{name} must be finite and ≥ 0, got {value!r}")


def with_rest(samples: FloatArray, rest: FloatArray, n_rest: int) -> FloatArray:
    """``samples`` ``(n, n_dof)`` followed by ``n_rest`` copies of ``rest`` ``(n_dof,)``."""
    return np.vstack([samples, np.broadcast_to(rest, (n_rest, samples.shape[1]))])


def solve_rollout(
    affine: AffineRollout,
    x: FloatArray,
    xd: FloatArray,
    xdd: FloatArray,
    *,
    tau: float,
    ridge: float = 0.0,
    settings: RolloutFitSettings | None = None,
) -> tuple[FloatArray, float, FloatArray]:
    """The minimiser of ``J`` (module docstring) for every DOF, shape ``(n_basis, n_dof)``,
    the minimum ``J`` (all DOF) and the position residual ``x(w) − x̂``
    ``(n_steps, n_dof)``. ``x``, ``xd``, ``xdd``
    are the targets on the affine map's grid (rest samples included), each
    ``(n_steps, n_dof)``."""
    settings = settings or RolloutFitSettings()
    rows, rhs = [affine.Sx], [x - affine.ox]
    for weight, scale, design, offset, target in (
        (settings.velocity_weight, tau, affine.Sv, affine.ov, xd),
        (settings.acceleration_weight, tau * tau, affine.Sa, affine.oa, xdd),
    ):
        if weight > 0:
            factor = math.sqrt(weight) * scale
            rows.append(factor * design)
            rhs.append(factor * (target - offset))
    design = rows[0] if len(rows) == 1 else np.vstack(rows)
    targets = rhs[0] if len(rhs) == 1 else np.vstack(rhs)
    w = solve_lstsq(design, targets, ridge)
    cost = float(((design @ w - targets) ** 2).sum() + ridge * (w**2).sum())
    return w, cost, affine.Sx @ w + affine.ox - x

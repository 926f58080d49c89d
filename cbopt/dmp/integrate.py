r"""Exact discretisation of the DMP's spring–damper (notation: :mod:`cbopt.dmp`).

With the state ``z = (x, ẋ)`` of one DOF the transformation system is linear::

    ż = A z + B u(t),   A = [[0, 1], [−K/τ², −D/τ]],   B = [0, K/τ²]ᵀ

driven by the moving attractor ``u(t) = g + (x0 − g) s(t) + f(s(t))``. Over a step of
length ``h``, with ``u`` linear between its samples (first-order hold), the solution is
exact::

    z_{k+1} = Φ z_k + β0 u_k + β1 u_{k+1},     Φ = e^{A h},
    β0 + β1 = ∫_0^h e^{A ρ} dρ B,              β1 = (1/h) ∫_0^h e^{A ρ} (h − ρ) dρ B

(all three from one 4×4 matrix exponential, after Van Loan 1978). The only approximation
is the linear interpolation of ``u`` within a step, an O(h²) error: ~1e-6 rad RMS at 1 kHz
on a 1 s, 1 rad reach, a tenth of what its 50-Gaussian basis leaves after the
forcing-term fit (tested in ``tests/dmp``), so the reproduction error of a DMP is that of
its basis; the rollout fit (:mod:`cbopt.dmp.rollout_fit`) fits the discrete rollout
itself, so on its own grid it absorbs even this error. A negative ``h``
runs the same system exactly backwards in time: ``Φ(−h) = Φ(h)⁻¹``, and a step back undoes
a step forward up to rounding.

The map is linear in ``(z_0, u)``, so a rollout with a fixed grid is affine in the weights
of ``f``: :func:`integrate` is applied to the weight-free part and to each feature column
alike (:meth:`cbopt.dmp.DMP.affine_rollout`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import lru_cache

import numpy as np
from scipy.linalg import expm
from scipy.signal import lfilter

from cbopt.checks import FloatArray
from cbopt.errors import NumericalError


@dataclass(frozen=True, eq=False)
class Discretisation:
    """One step of length ``h`` of the spring–damper ``τ² ẍ = K (u − x) − D τ ẋ``.

    ``transition`` is ``Φ`` (2×2), ``b0``/``b1`` the first-order-hold input vectors ``β0``,
    ``β1`` (shape ``(2,)``). ``step_matrix`` (3×4) maps the stacked rows
    ``[x_k, ẋ_k, u_k, u_{k+1}]`` to ``[x_{k+1}, ẋ_{k+1}, ẍ_{k+1}]``, the acceleration being
    the model's at the new sample; ``step_matrix_swapped`` takes ``u_{k+1}`` in row 2 and
    ``u_k`` in row 3 (the online run alternates the two rows). ``recurrences`` holds the
    ``(b, a)`` filter coefficients of the scalar recurrences of ``x`` and ``ẋ``
    (:func:`_recurrence`).
    """

    K: float
    D: float
    tau: float
    h: float
    transition: FloatArray
    b0: FloatArray
    b1: FloatArray
    step_matrix: FloatArray
    step_matrix_swapped: FloatArray
    recurrences: tuple[tuple[FloatArray, FloatArray], tuple[FloatArray, FloatArray]]


def _recurrence(
    transition: FloatArray, b0: FloatArray, b1: FloatArray, row: int
) -> tuple[FloatArray, FloatArray]:
    """``(b, a)`` of the scalar recurrence obeyed by component ``row`` of ``z`` (0: ``x``,
    1: ``ẋ``) for ``k ≥ 0``, by Cayley–Hamilton (``Φ² = tr Φ · Φ − det Φ · I``)::

        y_{k+2} − tr Φ y_{k+1} + det Φ y_k
            = β1 u_{k+2} + ((Φ − tr Φ I) β1 + β0) u_{k+1} + (Φ − tr Φ I) β0 u_k
    """
    tr = transition[0, 0] + transition[1, 1]
    det = transition[0, 0] * transition[1, 1] - transition[0, 1] * transition[1, 0]
    p = transition - tr * np.eye(2)
    b = np.array([b1[row], (p @ b1 + b0)[row], (p @ b0)[row]])
    return b, np.array([1.0, -tr, det])


@lru_cache(maxsize=256)
def discretise(K: float, D: float, tau: float, h: float) -> Discretisation:
    """The exact first-order-hold step of length ``h`` (any sign) for gains ``K``, ``D`` and
    time scale ``τ``; cached, so a fixed control period costs one matrix exponential.
    A ``τ`` or ``h`` so extreme that ``K/τ²`` or ``e^{A h}`` overflows is a
    :class:`~cbopt.errors.NumericalError` naming them."""
    try:
        k, d = K / tau**2, D / tau
    except (ZeroDivisionError, OverflowError):
        k = d = math.inf
    if not (math.isfinite(k) and math.isfinite(d) and math.isfinite(k * h * h)):
        raise _unrepresentable(K, D, tau, h)
    aug = np.zeros((4, 4))
    aug[:2, :2] = [[0.0, h], [-k * h, -d * h]]  # A h
    aug[1, 2] = k * h  # B h
    aug[2, 3] = 1.0  # u' h, with u' = (u_{k+1} − u_k) / h
    with np.errstate(over="ignore", invalid="ignore"):
        e = expm(aug)
        transition, total, b1 = e[:2, :2].copy(), e[:2, 2].copy(), e[:2, 3].copy()
        b0 = total - b1
        step = np.zeros((3, 4))
        step[:2, :2] = transition
        step[:2, 2] = b0
        step[:2, 3] = b1
        step[2] = -k * step[0] - d * step[1]
        step[2, 3] += k
        recurrences = (
            _recurrence(transition, b0, b1, 0),
            _recurrence(transition, b0, b1, 1),
        )
    if not (np.isfinite(step).all() and all(np.isfinite(c).all() for r in recurrences for c in r)):
        raise _unrepresentable(K, D, tau, h)
    swapped = step[:, [0, 1, 3, 2]]
    return Discretisation(K, D, tau, h, transition, b0, b1, step, swapped, recurrences)


def _unrepresentable(K: float, D: float, tau: float, h: float) -> NumericalError:
    return NumericalError(
        f"the DMP's spring–damper (K = {K:g}, D = {D:g}) cannot be stepped by h = {h:g} s "
        f"at τ = {tau:g} s: K/τ² or e^(A h) overflows; expected τ and the step within a "
        "few hundred orders of magnitude of 1 s and |h| of a few τ at most"
    )


def integrate(
    disc: Discretisation, x0: FloatArray, v0: FloatArray, u: FloatArray
) -> tuple[FloatArray, FloatArray]:
    """Positions and velocities ``(x, ẋ)``, each of ``u``'s shape ``(n, m)``, of ``m``
    independent spring–dampers started at ``(x0, v0)`` (shape ``(m,)``) and driven by the
    attractor samples ``u`` on the uniform grid of step ``disc.h``.

    ``z_1`` comes from one explicit step; the rest from the scalar recurrences of
    ``disc.recurrences`` run by ``scipy.signal.lfilter`` along time, with its
    initial conditions set from ``(z_0, z_1, u_0, u_1)`` — O(n) and vectorised over ``m``.
    """
    n = u.shape[0]
    x = np.empty_like(u)
    v = np.empty_like(u)
    x[0], v[0] = x0, v0
    if n == 1:
        return x, v
    phi, b0, b1 = disc.transition, disc.b0, disc.b1
    x[1] = phi[0, 0] * x0 + phi[0, 1] * v0 + b0[0] * u[0] + b1[0] * u[1]
    v[1] = phi[1, 0] * x0 + phi[1, 1] * v0 + b0[1] * u[0] + b1[1] * u[1]
    if n == 2:
        return x, v
    for (b, a), y in zip(disc.recurrences, (x, v), strict=True):
        zi = np.stack([
            b[1] * u[1] + b[2] * u[0] - a[1] * y[1] - a[2] * y[0],
            b[2] * u[1] - a[2] * y[1],
        ])  # fmt: skip
        y[2:] = lfilter(b, a, u[2:], axis=0, zi=zi)[0]
    return x, v

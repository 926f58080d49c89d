r"""Unit quaternions and rotation vectors, the arithmetic of the Cartesian DMP's orientation.

A quaternion is an array ``(w, x, y, z)`` (scalar first), shape ``(4,)`` or ``(n, 4)``;
every function here works on one or on a stack (leading axes broadcast). Products are
Hamilton's, ``R(p ∗ q) = R(p) R(q)``, and ``q̄`` is the conjugate (the inverse of a unit
quaternion). A rotation vector ``r`` (rad, ``(3,)`` or ``(n, 3)``) is the axis times the
angle: ``exp(r) = (cos(θ/2), sin(θ/2) r/θ)`` with ``θ = ‖r‖`` is the quaternion of the
rotation ``Exp(r)``, and :func:`log` is its inverse (Ude et al. 2014 write the same pair as
``exp(r/2)`` and ``2 log(q)`` of the quaternion's own exponential and logarithm).

:func:`log` reads the angle as ``2 atan2(‖v‖, w)`` for ``q = (w, v)``, so it lies in
``[0, 2π)``: along a continuous quaternion path (consecutive samples with positive dot
products, :func:`continuous`) the rotation vector is continuous as long as the rotation
stays short of a full turn, and for ``w ≥ 0`` (:func:`canonical`) it is the shortest one,
``θ ≤ π``.

The rotation ``R = Exp(r) R_g`` moves with the world-frame angular velocity
``ω = J(r) ṙ`` and acceleration ``ω̇ = J(r) r̈ + J̇(r, ṙ) ṙ``, ``J`` the left Jacobian of
SO(3) (:func:`angular_velocity`, :func:`angular_acceleration`)::

    J(r) = I + a(θ) r̂ + b(θ) r̂²,    a = (1 − cos θ)/θ²,    b = (θ − sin θ)/θ³

References
----------
A. Ude, B. Nemec, T. Petrič, J. Morimoto (2014). Orientation in Cartesian space dynamic
movement primitives. ICRA 2014, 2997–3004.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike

from cbopt.checks import FloatArray, as_array
from cbopt.errors import InputError

#: Quaternions in the input must have ``| ‖q‖ − 1 | ≤`` this (they are then normalised).
UNIT_TOLERANCE = 1e-6
#: Below this angle (rad) the Jacobian's coefficients come from their Taylor series.
SMALL_ANGLE = 1e-2


def multiply(p: FloatArray, q: FloatArray) -> FloatArray:
    """The Hamilton product ``p ∗ q`` (``R(p ∗ q) = R(p) R(q)``)."""
    pw, px, py, pz = np.moveaxis(p, -1, 0)
    qw, qx, qy, qz = np.moveaxis(q, -1, 0)
    return np.stack([
        pw * qw - px * qx - py * qy - pz * qz,
        pw * qx + px * qw + py * qz - pz * qy,
        pw * qy - px * qz + py * qw + pz * qx,
        pw * qz + px * qy - py * qx + pz * qw,
    ], axis=-1)  # fmt: skip


def conjugate(q: FloatArray) -> FloatArray:
    """``q̄ = (w, −v)``: the inverse of a unit quaternion."""
    return q * np.array([1.0, -1.0, -1.0, -1.0])


def exp(r: FloatArray) -> FloatArray:
    """The unit quaternion of the rotation vector ``r``: ``(cos(θ/2), sin(θ/2) r/θ)``
    (``sin(θ/2)/θ = sinc(θ/2π)/2`` keeps it exact at ``θ → 0``; unit norm to rounding)."""
    theta = np.linalg.norm(r, axis=-1)
    half = 0.5 * np.sinc(theta / (2.0 * np.pi))
    return np.concatenate([np.cos(0.5 * theta)[..., None], half[..., None] * r], axis=-1)


def log(q: FloatArray) -> FloatArray:
    """The rotation vector of the unit quaternion ``q = (w, v)``: ``2 atan2(‖v‖, w) v/‖v‖``
    (angle in ``[0, 2π)``, module docstring)."""
    w, v = q[..., 0], q[..., 1:]
    n = np.linalg.norm(v, axis=-1)
    with np.errstate(divide="ignore", invalid="ignore"):
        factor = np.where(n > 1e-12, 2.0 * np.arctan2(n, w) / n, 2.0 / w)
    return factor[..., None] * v


def canonical(q: FloatArray) -> FloatArray:
    """``q`` or ``−q`` (the same rotation), whichever has ``w ≥ 0``: the shortest rotation
    vector under :func:`log`."""
    return np.where((q[..., :1] < 0), -q, q)


def continuous(q: FloatArray) -> FloatArray:
    """A quaternion path ``(n, 4)`` with each sample's sign chosen so that consecutive
    samples have a non-negative dot product (no jumps between ``q`` and ``−q``)."""
    dots = np.einsum("ij,ij->i", q[1:], q[:-1])
    flips = np.concatenate([[1.0], np.cumprod(np.where(dots < 0, -1.0, 1.0))])
    return q * flips[:, None]


def angle(p: FloatArray, q: FloatArray) -> FloatArray:
    """The angle (rad, ``[0, π]``) of the rotation between ``p`` and ``q``, either sign:
    ``2 atan2(‖v‖, |w|)`` of ``p ∗ q̄`` (exact also for tiny angles, where ``arccos`` of a
    dot product loses half the digits)."""
    relative = multiply(p, conjugate(q))
    return 2.0 * np.arctan2(np.linalg.norm(relative[..., 1:], axis=-1), np.abs(relative[..., 0]))


def as_quaternions(value: ArrayLike, name: str, n: int | None = None) -> FloatArray:
    """``value`` as unit quaternions ``(n, 4)`` (or ``(4,)`` when ``n`` is ``None``), from
    quaternions ``(w, x, y, z)`` within :data:`UNIT_TOLERANCE` of unit norm (normalised)
    or rotation matrices ``(…, 3, 3)``; else :class:`~cbopt.errors.InputError`."""
    if np.shape(value)[-2:] == (3, 3):
        return from_matrix(as_array(value, name, (3, 3) if n is None else (n, 3, 3)))
    q = as_array(value, name, (4,) if n is None else (n, 4))
    norm = np.linalg.norm(q, axis=-1)
    if (np.abs(norm - 1.0) > UNIT_TOLERANCE).any():
        worst = float(np.max(np.abs(norm - 1.0)))
        raise InputError(
            f"{name} must be unit quaternions (w, x, y, z) or rotation matrices; a norm "
            f"is off 1 by {worst:.3g} (tolerance {UNIT_TOLERANCE:g})"
        )
    return q / norm[..., None]


def from_matrix(R: FloatArray) -> FloatArray:
    """The unit quaternion (``w ≥ 0``) of each rotation matrix ``(…, 3, 3)``: the row of
    the symmetric ``4 q qᵀ`` (written in ``R``'s entries) with the largest diagonal entry,
    over twice its square root (Shepperd 1978). Not a rotation (``RᵀR ≠ I`` or
    ``det R < 0`` beyond 1e-6) is an :class:`~cbopt.errors.InputError`."""
    R = np.asarray(R, dtype=np.float64)
    eye = np.broadcast_to(np.eye(3), R.shape)
    if not (np.allclose(np.swapaxes(R, -1, -2) @ R, eye, atol=1e-6)
            and (np.linalg.det(R) > 0).all()):  # fmt: skip
        raise InputError("rotation matrices must be orthonormal with det R = +1 (RᵀR = I)")
    m = R.reshape(-1, 3, 3)
    r = {(i, j): m[:, i, j] for i in range(3) for j in range(3)}
    tr = r[0, 0] + r[1, 1] + r[2, 2]
    diagonal = (1 + tr, 1 + 2 * r[0, 0] - tr, 1 + 2 * r[1, 1] - tr, 1 + 2 * r[2, 2] - tr)
    wx, wy, wz = r[2, 1] - r[1, 2], r[0, 2] - r[2, 0], r[1, 0] - r[0, 1]
    xy, xz, yz = r[0, 1] + r[1, 0], r[0, 2] + r[2, 0], r[1, 2] + r[2, 1]
    outer = np.stack([  # 4 q qᵀ for q = (w, x, y, z)
        np.stack([diagonal[0], wx, wy, wz], -1),
        np.stack([wx, diagonal[1], xy, xz], -1),
        np.stack([wy, xy, diagonal[2], yz], -1),
        np.stack([wz, xz, yz, diagonal[3]], -1),
    ], axis=1)  # fmt: skip
    pick = np.argmax(np.diagonal(outer, axis1=1, axis2=2), axis=1)
    row = outer[np.arange(m.shape[0]), pick]
    q = row / (2.0 * np.sqrt(row[np.arange(m.shape[0]), pick]))[:, None]
    q = canonical(q / np.linalg.norm(q, axis=1, keepdims=True))
    return q.reshape((*R.shape[:-2], 4))


def to_matrix(q: FloatArray) -> FloatArray:
    """The rotation matrix ``(…, 3, 3)`` of each unit quaternion."""
    w, x, y, z = np.moveaxis(q, -1, 0)
    return np.stack([
        np.stack([1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)], -1),
        np.stack([2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)], -1),
        np.stack([2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)], -1),
    ], axis=-2)  # fmt: skip


def _coefficients(theta: FloatArray) -> tuple[FloatArray, ...]:
    """``a, b`` of the left Jacobian and ``a'/θ, b'/θ`` (their derivatives over ``θ``),
    by Taylor series below :data:`SMALL_ANGLE`."""
    t2 = theta * theta
    small = theta < SMALL_ANGLE
    safe = np.where(small, 1.0, theta)
    s, c = np.sin(safe), np.cos(safe)
    a = np.where(small, 0.5 - t2 / 24 + t2 * t2 / 720, (1 - c) / safe**2)
    b = np.where(small, 1 / 6 - t2 / 120 + t2 * t2 / 5040, (safe - s) / safe**3)
    da = np.where(small, -1 / 12 + t2 / 180 - t2 * t2 / 6720, s / safe**3 - 2 * (1 - c) / safe**4)
    db = np.where(small, -1 / 60 + t2 / 1260 - t2 * t2 / 60480,
                  (1 - c) / safe**4 - 3 * (safe - s) / safe**5)  # fmt: skip
    return a, b, da, db


def angular_velocity(r: FloatArray, rdot: FloatArray) -> FloatArray:
    """``ω = J(r) ṙ = ṙ + a r × ṙ + b r × (r × ṙ)``: the world-frame angular velocity of
    ``Exp(r) R_g`` (module docstring)."""
    a, b, _, _ = _coefficients(np.linalg.norm(r, axis=-1))
    cross = np.cross(r, rdot)
    return rdot + a[..., None] * cross + b[..., None] * np.cross(r, cross)


def angular_acceleration(r: FloatArray, rdot: FloatArray, rddot: FloatArray) -> FloatArray:
    """``ω̇ = J(r) r̈ + J̇ ṙ`` with ``J̇ ṙ = ȧ r × ṙ + ḃ r × (r × ṙ) + b ṙ × (r × ṙ)``,
    ``ȧ = (a'/θ)(r·ṙ)``, ``ḃ = (b'/θ)(r·ṙ)`` (module docstring)."""
    a, b, da, db = _coefficients(np.linalg.norm(r, axis=-1))
    rate = np.sum(r * rdot, axis=-1)
    cross = np.cross(r, rdot)
    double = np.cross(r, cross)
    jdot = (da * rate)[..., None] * cross + (db * rate)[..., None] * double
    jdot += b[..., None] * np.cross(rdot, cross)
    cross2 = np.cross(r, rddot)
    return rddot + a[..., None] * cross2 + b[..., None] * np.cross(r, cross2) + jdot


def rotation_vector_rate(r: FloatArray, omega: FloatArray) -> FloatArray:
    """``ṙ = J(r)⁻¹ ω``: the rotation vector's rate for an angular velocity ``ω`` (one
    sample, ``(3,)``)."""
    a, b, _, _ = _coefficients(np.asarray(np.linalg.norm(r)))
    hat = np.array([[0.0, -r[2], r[1]], [r[2], 0.0, -r[0]], [-r[1], r[0], 0.0]])
    return np.linalg.solve(np.eye(3) + a * hat + b * hat @ hat, omega)

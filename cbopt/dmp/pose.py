r"""Poses and the Cartesian DMP's coordinates (notation: :mod:`cbopt.dmp`,
:mod:`cbopt.dmp.quaternion`).

A Cartesian DMP (:mod:`cbopt.dmp.cartesian`) runs six DOF ``z = (p, e)``: the frame's
position ``p`` (m) and the logarithmic-map error of its orientation ``q`` to the goal
orientation ``g`` (Ude et al. 2014)::

    e = 2 log(g ∗ q̄)  (rad; here ``quaternion.log(g ∗ q̄)``, the rotation vector of R_g Rᵀ)
    q = exp(−e) ∗ g        R = Exp(−e) R_g

which is ``0`` exactly at the goal. With ``r = −e``, ``R = Exp(r) R_g``, so the frame's
world angular velocity and acceleration are those of :mod:`cbopt.dmp.quaternion`,
``ω = J(r) ṙ`` and ``ω̇ = J(r) r̈ + J̇ ṙ``. This module maps ``(z, ż, z̈)`` to poses and
back, and measures a pose against another for the error monitor (:func:`pose_error`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np
from numpy.typing import ArrayLike

from cbopt.checks import FloatArray, as_array, as_vector
from cbopt.dmp import quaternion as quat
from cbopt.dmp.dmp import DMPTrajectory
from cbopt.errors import ShapeError


class PoseStep(NamedTuple):
    """A Cartesian DMP's output at one instant, with respect to wall time: ``position``
    (m, ``(3,)``), ``orientation`` (a unit quaternion ``(w, x, y, z)``), ``velocity``
    (m/s), ``angular_velocity`` ``ω`` (rad/s, world frame), ``acceleration`` (m/s²) and
    ``angular_acceleration`` ``ω̇`` (rad/s²)."""

    position: FloatArray
    orientation: FloatArray
    velocity: FloatArray
    angular_velocity: FloatArray
    acceleration: FloatArray
    angular_acceleration: FloatArray


@dataclass(frozen=True, eq=False, kw_only=True)
class PoseTrajectory(DMPTrajectory):
    """A Cartesian DMP rollout: a :class:`~cbopt.dmp.DMPTrajectory` whose ``q`` holds the
    position and the orientation quaternion ``(n_steps, 7)`` = ``[p | w x y z]``, ``v``
    the velocity and the world angular velocity ``[ṗ | ω]`` and ``a`` ``[p̈ | ω̇]``
    ``(n_steps, 6)``; ``s`` is the phase. ``z`` holds the DMP's own coordinates
    ``[p | e]`` (module docstring). ``t`` (s), ``events``, ``time_scale`` and
    ``violations`` are :class:`~cbopt.dmp.DMPTrajectory`'s."""

    z: FloatArray

    def __post_init__(self) -> None:
        super().__post_init__()
        if self.q.shape[1] != 7 or self.v.shape[1] != 6:
            raise ShapeError(
                f"a pose trajectory has q (n, 7) = [p | quaternion] and v, a (n, 6), got q "
                f"{self.q.shape} and v {self.v.shape}"
            )
        object.__setattr__(self, "z", as_array(self.z, "z", (self.t.size, 6)))

    @property
    def position(self) -> FloatArray:
        """Positions ``(n_steps, 3)`` (m)."""
        return self.q[:, :3]

    @property
    def orientation(self) -> FloatArray:
        """Unit quaternions ``(n_steps, 4)``, ``(w, x, y, z)``."""
        return self.q[:, 3:]

    @property
    def velocity(self) -> FloatArray:
        """Linear velocities ``(n_steps, 3)`` (m/s)."""
        return self.v[:, :3]

    @property
    def angular_velocity(self) -> FloatArray:
        """World-frame angular velocities ``ω`` ``(n_steps, 3)`` (rad/s)."""
        return self.v[:, 3:]

    @property
    def angular_acceleration(self) -> FloatArray:
        """World-frame angular accelerations ``ω̇`` ``(n_steps, 3)`` (rad/s²)."""
        return self.a[:, 3:]

    def rotations(self) -> FloatArray:
        """The orientations as rotation matrices ``(n_steps, 3, 3)``."""
        return quat.to_matrix(self.orientation)


def orientation_of(goal: FloatArray, e: FloatArray) -> FloatArray:
    """``q = exp(−e) ∗ g``: the orientation whose error to ``goal`` is ``e``."""
    return quat.multiply(quat.exp(-e), goal)


def pose_of(
    goal: FloatArray, z: FloatArray, zd: FloatArray, zdd: FloatArray
) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray, FloatArray, FloatArray]:
    """``(p, q, ṗ, ω, p̈, ω̇)`` of the coordinates ``z = (p, e)`` and their derivatives
    (one sample ``(6,)`` or a stack ``(n, 6)``; module docstring)."""
    e, ed, edd = z[..., 3:], zd[..., 3:], zdd[..., 3:]
    omega = quat.angular_velocity(-e, -ed)
    omega_dot = quat.angular_acceleration(-e, -ed, -edd)
    return (z[..., :3], orientation_of(goal, e), zd[..., :3], omega, zdd[..., :3], omega_dot)


def pose_step(goal: FloatArray, z: FloatArray, zd: FloatArray, zdd: FloatArray) -> PoseStep:
    """:func:`pose_of` for one sample ``(6,)``, as a :class:`PoseStep`: the same formulas
    on Python floats (an online step's few dozen operations cost less than the array calls
    they would take; equal to :func:`pose_of` to rounding)."""
    rx, ry, rz = -float(z[3]), -float(z[4]), -float(z[5])
    dx, dy, dz = -float(zd[3]), -float(zd[4]), -float(zd[5])
    ax, ay, az = -float(zdd[3]), -float(zdd[4]), -float(zdd[5])
    theta = math.sqrt(rx * rx + ry * ry + rz * rz)
    t2 = theta * theta
    if theta < quat.SMALL_ANGLE:
        half = 0.5 - t2 / 48.0 + t2 * t2 / 3840.0  # sin(θ/2)/θ
        a = 0.5 - t2 / 24 + t2 * t2 / 720
        b = 1 / 6 - t2 / 120 + t2 * t2 / 5040
        da = -1 / 12 + t2 / 180 - t2 * t2 / 6720
        db = -1 / 60 + t2 / 1260 - t2 * t2 / 60480
    else:
        sin, cos = math.sin(theta), math.cos(theta)
        half = math.sin(0.5 * theta) / theta
        a = (1 - cos) / t2
        b = (theta - sin) / (t2 * theta)
        da = sin / (t2 * theta) - 2 * (1 - cos) / (t2 * t2)
        db = (1 - cos) / (t2 * t2) - 3 * (theta - sin) / (t2 * t2 * theta)
    pw, px, py, pz = math.cos(0.5 * theta), half * rx, half * ry, half * rz
    gw, gx, gy, gz = float(goal[0]), float(goal[1]), float(goal[2]), float(goal[3])
    q = (pw * gw - px * gx - py * gy - pz * gz, pw * gx + px * gw + py * gz - pz * gy,
         pw * gy - px * gz + py * gw + pz * gx, pw * gz + px * gy - py * gx + pz * gw)  # fmt: skip
    cx, cy, cz = ry * dz - rz * dy, rz * dx - rx * dz, rx * dy - ry * dx  # r × ṙ
    wx, wy, wz = ry * cz - rz * cy, rz * cx - rx * cz, rx * cy - ry * cx  # r × (r × ṙ)
    omega = (dx + a * cx + b * wx, dy + a * cy + b * wy, dz + a * cz + b * wz)
    rate = rx * dx + ry * dy + rz * dz
    ux, uy, uz = ry * az - rz * ay, rz * ax - rx * az, rx * ay - ry * ax  # r × r̈
    vx, vy, vz = ry * uz - rz * uy, rz * ux - rx * uz, rx * uy - ry * ux  # r × (r × r̈)
    sx, sy, sz = dy * cz - dz * cy, dz * cx - dx * cz, dx * cy - dy * cx  # ṙ × (r × ṙ)
    ka, kb = da * rate, db * rate
    omega_dot = (ax + a * ux + b * vx + ka * cx + kb * wx + b * sx,
                 ay + a * uy + b * vy + ka * cy + kb * wy + b * sy,
                 az + a * uz + b * vz + ka * cz + kb * wz + b * sz)  # fmt: skip
    return PoseStep(z[:3].copy(), np.array(q), zd[:3].copy(), np.array(omega), zdd[:3].copy(),
                    np.array(omega_dot))  # fmt: skip


def errors_of(goal: FloatArray, q: FloatArray, near: FloatArray | None = None) -> FloatArray:
    """``e = log(g ∗ q̄)`` of orientations ``q`` (``(4,)`` or a continuous path ``(n, 4)``).
    Of the two signs of ``g ∗ q̄`` (the same rotation), the one whose ``e`` lies nearest
    ``near`` (``(3,)``; of the first sample for a path), else the shortest (``θ ≤ π``)."""
    relative = quat.multiply(goal, quat.conjugate(q))
    first = relative if relative.ndim == 1 else relative[0]
    if near is None:
        flip = first[0] < 0
    else:
        flip = np.linalg.norm(quat.log(-first) - near) < np.linalg.norm(quat.log(first) - near)
    return quat.log(-relative if flip else relative)


def pose_error(
    position: ArrayLike, orientation: ArrayLike, position_ref: ArrayLike,
    orientation_ref: ArrayLike,
) -> FloatArray:  # fmt: skip
    """The error ``[p − p_ref, log(q ∗ q̄_ref)]`` ``(6,)`` (m, rad; the shortest rotation)
    of a measured pose against a reference: what :class:`~cbopt.dmp.ErrorMonitor` watches
    for a Cartesian DMP (``update_difference``)."""
    p, p_ref = as_vector(position, "position", 3), as_vector(position_ref, "position_ref", 3)
    q = quat.as_quaternions(orientation, "orientation")
    q_ref = quat.as_quaternions(orientation_ref, "orientation_ref")
    turn = quat.log(quat.canonical(quat.multiply(q, quat.conjugate(q_ref))))
    return np.concatenate([p - p_ref, turn])

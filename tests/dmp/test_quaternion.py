"""Unit quaternions: exp/log, matrices, products, and the angular velocity and acceleration
of a moving rotation vector, against Pinocchio and finite differences."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

from cbopt.dmp import quaternion as quat
from cbopt.errors import InputError


def test_exp_log_and_matrices_agree_with_pinocchio(rng):
    for scale in (1e-9, 1e-3, 1.0, 3.0):
        r = rng.normal(size=3)
        r *= scale / np.linalg.norm(r)
        R = pin.exp3(r)
        q = quat.exp(r)
        assert abs(np.linalg.norm(q) - 1.0) < 1e-15
        np.testing.assert_allclose(quat.to_matrix(q), R, atol=1e-14)
        np.testing.assert_allclose(quat.log(q), r, rtol=1e-12, atol=1e-15)
        np.testing.assert_allclose(quat.to_matrix(quat.from_matrix(R)), R, atol=1e-14)
    Rs = np.stack([pin.exp3(rng.normal(size=3) * 2) for _ in range(50)])
    np.testing.assert_allclose(quat.to_matrix(quat.from_matrix(Rs)), Rs, atol=1e-13)
    p, q = quat.exp(rng.normal(size=3)), quat.exp(rng.normal(size=3))
    np.testing.assert_allclose(quat.to_matrix(quat.multiply(p, q)),
                               quat.to_matrix(p) @ quat.to_matrix(q), atol=1e-14)  # fmt: skip
    np.testing.assert_allclose(quat.multiply(q, quat.conjugate(q)), [1, 0, 0, 0], atol=1e-15)
    assert quat.angle(p, -p) == pytest.approx(0.0, abs=1e-7)


def test_log_is_continuous_past_half_a_turn():
    axis = np.array([0.0, 0.6, 0.8])
    angles = np.linspace(0.0, 1.9 * np.pi, 200)
    path = quat.continuous(quat.canonical(quat.exp(np.outer(angles, axis))))
    np.testing.assert_allclose(quat.log(path), np.outer(angles, axis), atol=1e-12)


@pytest.mark.parametrize("scale", [0.0, 1e-3, 0.5, 2.5])
def test_angular_velocity_and_acceleration_are_the_rotations_derivatives(rng, scale):
    g = quat.exp(rng.normal(size=3))
    r0, rd, rdd = rng.normal(size=3) * scale, rng.normal(size=3), rng.normal(size=3)

    def rotation(t):
        return quat.to_matrix(quat.multiply(quat.exp(r0 + rd * t + 0.5 * rdd * t * t), g))

    h = 1e-6
    W = (rotation(h) - rotation(-h)) / (2 * h) @ rotation(0.0).T
    np.testing.assert_allclose(quat.angular_velocity(r0, rd), [W[2, 1], W[0, 2], W[1, 0]],
                               atol=1e-8)  # fmt: skip

    def omega(t):
        return quat.angular_velocity(r0 + rd * t + 0.5 * rdd * t * t, rd + rdd * t)

    h = 1e-5
    np.testing.assert_allclose(quat.angular_acceleration(r0, rd, rdd),
                               (omega(h) - omega(-h)) / (2 * h), atol=1e-8)  # fmt: skip
    np.testing.assert_allclose(quat.rotation_vector_rate(r0, omega(0.0)), rd, atol=1e-12)


def test_bad_orientations_are_named():
    with pytest.raises(InputError, match="unit quaternions"):
        quat.as_quaternions([1.0, 0.1, 0.0, 0.0], "q")
    with pytest.raises(InputError, match="orthonormal"):
        quat.as_quaternions(2 * np.eye(3), "R")
    with pytest.raises(InputError, match="orthonormal"):
        quat.from_matrix(-np.eye(3))
    with pytest.raises(InputError):
        quat.as_quaternions(np.ones((5, 4)) / 2, "q", n=4)
    np.testing.assert_allclose(quat.as_quaternions(np.eye(3), "R"), [1, 0, 0, 0])

"""The Cartesian DMP: a pose path with a 170° turn learned, reproduced, generalised in goal
and time, run online, backwards and restored, watched by the error monitor, saved."""

from __future__ import annotations

import json

import numpy as np
import pytest

from cbopt.dmp import CartesianDMP, ErrorMonitor, SphereObstacle, pose_error
from cbopt.dmp import quaternion as quat
from cbopt.dmp.pose import pose_of, pose_step
from cbopt.errors import CBOptError, InputError

TURN = np.deg2rad(170.0)


def pose_path(t: np.ndarray, duration: float = 1.0):
    """A reach that turns the frame by 170° about a tilted axis (with a detour about z)
    while its origin moves 0.5 m along an arc; at rest at both ends."""
    r = t / duration
    mj = 10 * r**3 - 15 * r**4 + 6 * r**5
    axis = np.array([1.0, 2.0, -0.5]) / np.linalg.norm([1.0, 2.0, -0.5])
    bump = np.sin(np.pi * r) ** 2
    turn = TURN * np.outer(mj, axis) + 0.4 * np.outer(bump, [0.0, 0.0, 1.0])
    q = quat.multiply(quat.exp(turn), quat.exp(np.array([0.3, -0.2, 0.1])))
    p = np.stack([0.4 * mj, 0.1 * bump, 0.3 + 0.2 * mj], axis=1)
    return p, q


@pytest.fixture(scope="module")
def demo():
    t = np.linspace(0.0, 1.0, 1001)
    p, q = pose_path(t)
    return t, p, q


@pytest.fixture(scope="module")
def cartesian(demo):
    return CartesianDMP().fit(*demo)


def test_the_demonstration_turns_170_degrees(demo):
    _, _, q = demo
    assert quat.angle(q[0], q[-1]) == pytest.approx(TURN, abs=0.05)


def test_reproduces_the_pose_path(demo, cartesian):
    """Orientation within 1e-3 rad of the demonstration along the whole path (measured
    1.4e-4), position within 1e-4 m, every quaternion of unit norm to 1e-12."""
    t, p, q = demo
    roll = cartesian.rollout()
    np.testing.assert_allclose(roll.t, t, atol=1e-12)
    assert quat.angle(roll.orientation, q).max() <= 1e-3
    assert np.abs(roll.position - p).max() <= 1e-4
    assert np.abs(np.linalg.norm(roll.orientation, axis=1) - 1.0).max() <= 1e-12
    np.testing.assert_allclose(cartesian.q0 * np.sign(cartesian.q0 @ q[0]), q[0], atol=1e-12)
    assert cartesian.fit_info.reproduces


def test_ends_at_its_goal_and_reaches_a_new_one(demo, cartesian):
    _, p, q = demo
    settled = cartesian.rollout(duration=2 * cartesian.tau)
    assert quat.angle(settled.orientation[-1], q[-1]) <= 1e-4  # measured 1.7e-5 rad
    assert np.abs(settled.position[-1] - p[-1]).max() <= 1e-4
    goal_q = quat.multiply(quat.exp(np.array([0.0, 0.5, 0.3])), q[-1])
    goal_p = p[-1] + [0.05, -0.1, 0.02]
    moved = cartesian.rollout(goal=goal_p, goal_orientation=goal_q, duration=2 * cartesian.tau)
    assert quat.angle(moved.orientation[-1], goal_q) <= 1e-3  # measured 2.2e-4 rad
    assert np.abs(moved.position[-1] - goal_p).max() <= 1e-3
    assert np.abs(np.linalg.norm(moved.orientation, axis=1) - 1.0).max() <= 1e-12
    # the same start: the new goal bends the path only gradually
    assert quat.angle(moved.orientation[0], q[0]) <= 1e-12
    early = np.flatnonzero(moved.t <= 0.1)
    assert quat.angle(moved.orientation[early], q[early]).max() < 0.05


def test_a_new_goal_and_time_scale_together(cartesian, demo):
    """A new goal orientation starts with the demonstration's angular velocity, scaled to
    the new τ as a joint DMP's velocity is."""
    _, _, q = demo
    goal = quat.multiply(quat.exp(np.array([0.2, 0.0, 0.0])), q[-1])
    slow = cartesian.rollout(goal_orientation=goal, tau=2 * cartesian.tau)
    own = cartesian.rollout().angular_velocity[0]
    np.testing.assert_allclose(slow.angular_velocity[0], own / 2, rtol=1e-9, atol=1e-15)
    assert quat.angle(slow.orientation[0], q[0]) < 1e-12


def test_a_new_time_scale_plays_the_same_path(cartesian):
    """Twice as slow: the same poses at twice the times (the default step scales with τ),
    at half the angular velocity."""
    roll, slow = cartesian.rollout(), cartesian.rollout(tau=2 * cartesian.tau)
    np.testing.assert_allclose(slow.t, 2 * roll.t, atol=1e-12)
    assert quat.angle(slow.orientation, roll.orientation).max() < 1e-9
    np.testing.assert_allclose(2 * slow.angular_velocity, roll.angular_velocity, atol=1e-9)
    np.testing.assert_allclose(slow.position, roll.position, atol=1e-12)


def test_velocities_are_the_paths_derivatives(cartesian):
    """ω and ω̇ against central differences of the rotations and of ω, on a 0.1 ms grid
    (the differences' own error is ~3e-5 of the peak there)."""
    roll = cartesian.rollout(dt=1e-4)
    R, dt = roll.rotations(), roll.t[1] - roll.t[0]
    W = (R[2:] - R[:-2]) / (2 * dt) @ np.transpose(R[1:-1], (0, 2, 1))
    omega = np.stack([W[:, 2, 1], W[:, 0, 2], W[:, 1, 0]], axis=1)
    peak = np.abs(roll.angular_velocity).max()
    assert np.abs(omega - roll.angular_velocity[1:-1]).max() <= 1e-4 * peak
    alpha = (roll.angular_velocity[2:] - roll.angular_velocity[:-2]) / (2 * dt)
    assert np.abs(alpha - roll.angular_acceleration[1:-1]).max() <= 1e-4 * np.abs(alpha).max()
    vel = (roll.position[2:] - roll.position[:-2]) / (2 * dt)
    assert np.abs(vel - roll.velocity[1:-1]).max() <= 1e-4 * np.abs(vel).max()


def test_online_steps_are_the_rollout(cartesian):
    roll = cartesian.rollout()
    run = cartesian.start()
    steps = [run.step(cartesian.dt) for _ in range(roll.n_steps - 1)]
    positions = np.array([s.position for s in steps])
    orientations = np.array([s.orientation for s in steps])
    np.testing.assert_allclose(positions, roll.position[1:], atol=1e-12)
    assert quat.angle(orientations, roll.orientation[1:]).max() < 1e-7
    omega = np.array([s.angular_velocity for s in steps])
    np.testing.assert_allclose(omega, roll.angular_velocity[1:], atol=1e-9)
    assert np.abs(np.linalg.norm(orientations, axis=1) - 1.0).max() <= 1e-12


def test_the_phase_runs_back_and_restores_the_pose_bit_for_bit(cartesian):
    run = cartesian.start()
    for _ in range(400):
        run.step(cartesian.dt)
    k = 120
    earlier = run.pose
    forward = [run.step(cartesian.dt) for _ in range(k)]
    for _ in range(k):
        back = run.step(cartesian.dt, rate=-1.0)
    assert np.abs(back.position - earlier[0]).max() < 1e-9  # retraced, to rounding
    assert quat.angle(back.orientation, earlier[1]) < 1e-9
    for _ in range(k):
        run.step(cartesian.dt)
    position, orientation = run.restore(2 * k)
    assert np.array_equal(position, forward[-1].position)
    assert np.array_equal(orientation, forward[-1].orientation)
    position, orientation = run.restore(k)
    assert np.array_equal(position, earlier[0]) and np.array_equal(orientation, earlier[1])
    again = [run.step(cartesian.dt) for _ in range(k)]
    assert all(np.array_equal(a.orientation, b.orientation) for a, b in zip(forward, again,
                                                                          strict=True))  # fmt: skip


def test_the_error_monitor_watches_a_pose(cartesian):
    """The report's monitor on the pose error ``[p − p', log(q ∗ q̄')]``: quiet while the
    frame follows, it fires when the frame is held."""
    run = cartesian.start()
    free, held = ErrorMonitor(50, 0.05), ErrorMonitor(50, 0.05)
    stop = run.pose
    fired = []
    for _ in range(400):
        step = run.step(cartesian.dt)
        assert not free.update_difference(
            pose_error(step.position, step.orientation, step.position, step.orientation)
        )
        fired.append(held.update_difference(pose_error(*stop, step.position, step.orientation)))
    assert any(fired) and not any(fired[:50])


def test_the_obstacle_field_bends_the_frames_path(cartesian, demo):
    _, p, q = demo
    sphere = SphereObstacle(p[500] + [0.0, 0.0, 0.01], 0.03, clearance=0.01, gain=20.0)
    roll = cartesian.rollout(duration=2 * cartesian.tau, coupling=sphere)
    gaps = np.linalg.norm(roll.position - sphere.centre, axis=1) - sphere.radius
    assert gaps.min() >= sphere.clearance
    assert np.abs(roll.position[-1] - p[-1]).max() <= 1e-3
    assert quat.angle(roll.orientation[-1], q[-1]) <= 1e-4  # the field leaves the orientation


def test_signs_and_matrices_describe_the_same_orientations(demo, cartesian):
    t, p, q = demo
    flipped = q.copy()
    flipped[::7] *= -1
    as_matrices = quat.to_matrix(q)
    for other in (CartesianDMP().fit(t, p, flipped), CartesianDMP().fit(t, p, as_matrices)):
        assert quat.angle(other.rollout().orientation, cartesian.rollout().orientation).max() < 1e-9


def test_round_trips_exactly(cartesian):
    data = json.loads(json.dumps(cartesian.to_dict()))
    back = CartesianDMP.from_dict(data)
    a, b = cartesian.rollout(), back.rollout()
    assert np.array_equal(a.q, b.q) and np.array_equal(a.v, b.v)
    assert back.to_dict() == cartesian.to_dict()
    assert not CartesianDMP.from_dict(CartesianDMP().to_dict()).is_fitted


def test_bad_input_is_named(demo, cartesian):
    t, p, q = demo
    with pytest.raises(InputError, match="unit quaternions"):
        CartesianDMP().fit(t, p, 2 * q)
    with pytest.raises(CBOptError):
        CartesianDMP().fit(t, p[:, :2], q)
    with pytest.raises(InputError, match="needs positions"):
        CartesianDMP().fit(t, p)
    with pytest.raises(InputError, match="has not learned"):
        CartesianDMP().rollout()
    with pytest.raises(InputError, match="format"):
        CartesianDMP.from_dict({"format": "cbopt.dmp.DMP/1"})
    with pytest.raises(InputError, match="lacks"):
        CartesianDMP.from_dict({"format": "cbopt.dmp.CartesianDMP/1"})
    with pytest.raises(InputError, match="goal_orientation"):
        cartesian.rollout(goal_orientation=[1.0, 0.0, 0.0, 0.5])
    with pytest.raises(CBOptError, match="position"):
        pose_error([0.0, 0.0], q[0], p[0], q[0])
    with pytest.raises(InputError, match="orientation_ref"):
        pose_error(p[0], q[0], p[0], [2.0, 0.0, 0.0, 0.0])


@pytest.mark.parametrize("scale", [0.0, 1e-4, 1e-2, 0.5, 2.5])
def test_an_online_steps_pose_is_the_rollouts_formula(scale, rng):
    """The per-step pose (floats) and the rollout's (arrays) are one formula."""
    goal = quat.exp(rng.normal(size=3))
    z, zd, zdd = rng.normal(size=(3, 6))
    z[3:] *= scale / np.linalg.norm(z[3:])
    for a, b in zip(pose_step(goal, z, zd, zdd), pose_of(goal, z, zd, zdd), strict=True):
        np.testing.assert_allclose(a, b, rtol=0, atol=1e-14)

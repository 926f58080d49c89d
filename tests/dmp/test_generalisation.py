"""The issue's acceptance properties: reproduction, settling, generalisation in goal and time."""

from __future__ import annotations

import numpy as np
import pytest

from cbopt.dmp import DMP, DMPTrajectory
from cbopt.trajectory import Trajectory

from .conftest import GOAL, X0, smooth_demo


def rmse(a, b):
    return float(np.sqrt(np.mean((np.asarray(a) - np.asarray(b)) ** 2)))


def test_reproduces_a_smooth_7dof_demonstration(demo, fitted):
    t, x, _, _ = demo
    roll = fitted.rollout()
    assert isinstance(roll, DMPTrajectory) and isinstance(roll, Trajectory)
    np.testing.assert_allclose(roll.t, t, atol=1e-12)  # same grid as the demonstration
    assert rmse(roll.x, x) <= 1e-4
    assert roll.x is roll.q and roll.s[0] == 1.0
    np.testing.assert_allclose(roll.s, np.exp(-fitted.alpha * roll.t / fitted.tau))
    # v and a are the time derivatives of x (not the scaled v = τẋ of the equations)
    np.testing.assert_allclose(np.gradient(roll.x, roll.t, axis=0)[5:-5], roll.v[5:-5], atol=2e-3)
    np.testing.assert_allclose(np.gradient(roll.v, roll.t, axis=0)[5:-5], roll.a[5:-5], atol=0.2)


def test_learns_start_goal_and_time_scale(demo, fitted):
    t, x, _, _ = demo
    np.testing.assert_array_equal(fitted.x0, x[0])
    np.testing.assert_array_equal(fitted.goal, x[-1])
    assert fitted.tau == pytest.approx(1.0) and fitted.dt == pytest.approx(t[1])
    assert fitted.is_fitted and fitted.fit_info.n_samples == 1000


def test_stays_at_the_goal_after_the_movement(fitted):
    roll = fitted.rollout(duration=2 * fitted.tau)
    after = roll.t >= fitted.tau - 1e-12
    assert np.abs(roll.x[after] - fitted.goal).max() <= 1e-3
    assert np.abs(roll.v[-1]).max() <= 1e-3


def test_the_rest_tail_is_what_keeps_it_at_the_goal(demo):
    """Without the virtual rest samples the last Gaussians extrapolate the final
    deceleration: with wide Gaussians (movement_primitives' overlap 0.8) the DMP then drifts
    by ~1e-2 rad after τ; the tail brings it back under 1e-3 at no cost in reproduction."""
    t, x, _, _ = demo

    def drift(overlap, tail):
        dmp = DMP(7, overlap=overlap).fit(t, x, rest_tail=tail)
        roll = dmp.rollout(duration=2.0)
        assert rmse(roll.x[: t.size], x) <= 1e-4
        return np.abs(roll.x[roll.t >= 1.0] - dmp.goal).max()

    assert drift(0.8, 0.0) > 5e-3 and drift(0.8, 0.1) <= 1e-3
    default = DMP(1).overlap
    assert drift(default, 0.1) < drift(default, 0.0) / 3


def test_new_goal_is_reached_with_the_same_shape(demo, fitted):
    _, _, xd, _ = demo
    goal = fitted.goal + 0.1
    roll = fitted.rollout(goal=goal, duration=3 * fitted.tau)
    assert np.abs(roll.x[-1] - goal).max() <= 1e-3
    for j in range(7):
        corr = np.corrcoef(roll.v[: xd.shape[0], j], xd[:, j])[0, 1]
        assert corr >= 0.99, f"joint {j}: velocity correlation {corr:.4f}"


def test_new_start_is_followed_to_the_same_goal(fitted):
    roll = fitted.rollout(x0=fitted.x0 - 0.2, duration=3 * fitted.tau)
    np.testing.assert_allclose(roll.x[0], fitted.x0 - 0.2)
    assert np.abs(roll.x[-1] - fitted.goal).max() <= 1e-3


def test_time_scaling_stretches_the_demonstration(fitted):
    roll = fitted.rollout(tau=2.0)
    assert roll.t[-1] == pytest.approx(2.0)
    _, stretched, vel, _ = smooth_demo(t=roll.t, duration=2.0)
    assert rmse(roll.x, stretched) <= 1e-3
    assert np.abs(roll.x[-1] - fitted.goal).max() <= 1e-3
    assert np.abs(roll.v - vel).max() <= 1e-2  # velocities halve with the doubled τ


def test_a_movement_back_to_its_start_reproduces_and_generalises():
    """g = x0: the (g − x0) factor of other DMP forms would scale the forcing term to 0."""
    t = np.linspace(0.0, 1.0, 1000)
    r = t
    x = X0 + np.outer((16 * r**2 * (1 - r) ** 2) ** 2, GOAL - X0)
    dmp = DMP(7).fit(t, x)
    np.testing.assert_allclose(dmp.goal, dmp.x0, atol=1e-15)
    assert rmse(dmp.rollout().x, x) <= 1e-4
    roll = dmp.rollout(goal=dmp.x0 + 0.1, duration=3.0)
    assert np.isfinite(roll.x).all()
    assert np.abs(roll.x).max() <= np.abs(x).max() + 0.2
    assert np.abs(roll.x[-1] - (dmp.x0 + 0.1)).max() <= 1e-3


def test_one_dof_accepts_flat_arrays():
    t, x, _, _ = smooth_demo()
    dmp = DMP(1).fit(t, x[:, 2])
    assert rmse(dmp.rollout().x[:, 0], x[:, 2]) <= 1e-4


def test_non_uniform_sampling_and_given_derivatives():
    """A simulator's demonstration: jittered clock, recorded velocities/accelerations."""
    rng = np.random.default_rng(7)
    t = np.cumsum(rng.uniform(0.5e-3, 1.5e-3, 1000))
    t -= t[0]
    _, x, xd, xdd = smooth_demo(t=t, duration=float(t[-1]))
    for kwargs in ({}, {"xd": xd, "xdd": xdd}, {"xd": xd}):
        dmp = DMP(7).fit(t, x, **kwargs)
        roll = dmp.rollout()
        _, ref, _, _ = smooth_demo(t=roll.t, duration=dmp.tau)
        assert rmse(roll.x, ref) <= 1e-4, kwargs
    demo = Trajectory(t, x, xd, xdd)
    from_record = DMP(7).fit(demo)
    np.testing.assert_array_equal(from_record.weights, DMP(7).fit(t, x, xd=xd, xdd=xdd).weights)


def test_initial_velocity_is_kept_and_scaled(fitted):
    np.testing.assert_allclose(fitted.v0, 0.0, atol=1e-4)
    roll = fitted.rollout(v0=np.full(7, 0.5), tau=2.0)
    np.testing.assert_array_equal(roll.v[0], 0.5)

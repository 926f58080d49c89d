"""Several demonstrations: the weights' mean and spread, a DMP conditioned on the goal, and
their descriptions."""

from __future__ import annotations

import json

import numpy as np
import pytest

from cbopt.dmp import DMP, ConditionedDMP, DMPDistribution
from cbopt.errors import InputError

#: Goals of the five demonstrated reaches (m) and the held-out one.
GOALS = [[0.5, 0.2], [0.9, -0.1], [0.6, 0.6], [1.1, 0.4], [0.8, 0.1]]
HELD_OUT = [0.75, 0.3]


def reach(goal, n: int = 800):
    """A planar reach from the origin to ``goal`` whose duration and sideways detour grow
    with the goal (a farther goal: slower, a wider arc), at rest at both ends."""
    goal = np.asarray(goal, dtype=float)
    tau = 0.8 + 0.4 * goal[0]
    t = np.linspace(0.0, tau, n)
    r = t / tau
    mj = 10 * r**3 - 15 * r**4 + 6 * r**5
    bump = (16 * r**2 * (1 - r) ** 2) ** 2
    detour = np.outer(bump, [0.2 * goal[1], 0.1 + 0.3 * goal[0] - 0.2 * goal[1]])
    return t, np.outer(mj, goal) + detour


def rmse(dmp: DMP, t: np.ndarray, x: np.ndarray) -> float:
    roll = dmp.rollout()
    at = np.column_stack([np.interp(t, roll.t, roll.x[:, j]) for j in range(x.shape[1])])
    return float(np.sqrt(np.mean((at - x) ** 2)))


@pytest.fixture(scope="module")
def demos():
    return [reach(g) for g in GOALS]


def test_a_conditioned_dmp_generalises_better_than_one_demonstration_moved(demos):
    """For the held-out goal the regression on the goal gives the held-out reach (its
    duration and its arc), closer than any single demonstration's DMP sent to that goal
    (measured 8e-7 against 0.05–0.11 m)."""
    conditioned = ConditionedDMP(2).fit(demos)
    t, x = reach(HELD_OUT)
    dmp = conditioned.dmp(HELD_OUT)
    np.testing.assert_allclose(dmp.goal, HELD_OUT, atol=1e-9)
    assert dmp.tau == pytest.approx(t[-1], rel=1e-6)
    ours = rmse(dmp, t, x)
    for demo in demos:
        single = DMP(2).fit(*demo)
        assert ours < rmse(single.copy(goal=HELD_OUT), t, x) / 10
    assert ours < 1e-4
    # the demonstrations themselves are reproduced
    for goal, (t_k, x_k) in zip(GOALS, demos, strict=True):
        assert rmse(conditioned.dmp(goal), t_k, x_k) < 1e-4


def test_contexts_other_than_the_goal(demos):
    """Conditioned on the goal's x alone (the goal's y then regressed from it)."""
    contexts = np.array(GOALS)[:, :1]
    conditioned = ConditionedDMP(2).fit(demos, contexts)
    assert conditioned.n_context == 1
    dmp = conditioned.dmp(0.75, goal=HELD_OUT)
    np.testing.assert_allclose(dmp.goal, HELD_OUT)
    assert dmp.tau == pytest.approx(0.8 + 0.4 * 0.75, rel=1e-6)


def test_the_distribution_of_the_weights(demos):
    dist = DMPDistribution(2).fit(demos)
    assert dist.n_demonstrations == 5 and dist.mean.shape == (2, 50)
    weights = np.array([d.weights for d in dist.dmps])
    np.testing.assert_allclose(dist.mean, weights.mean(axis=0))
    np.testing.assert_allclose(dist.std, weights.std(axis=0, ddof=1))
    assert dist.covariance.shape == (100, 100)
    np.testing.assert_allclose(np.sqrt(np.diag(dist.covariance)), dist.std.ravel())
    mean = dist.dmp()
    assert mean.tau == pytest.approx(np.mean([t[-1] for t, _ in demos]))
    np.testing.assert_allclose(mean.goal, np.mean(GOALS, axis=0))
    draws = dist.sample(200, seed=4)
    again = dist.sample(200, seed=4)
    assert all(np.array_equal(a.weights, b.weights) for a, b in zip(draws, again, strict=True))
    spread = np.array([d.weights for d in draws]).std(axis=0, ddof=1)
    assert np.abs(spread - dist.std).max() <= 0.25 * dist.std.max()


def test_same_movement_at_different_speeds_has_one_weight_vector():
    """Phase normalisation: one reach at 0.6, 1 and 1.7 s has the same weights."""
    _, x = reach([0.8, 0.3], n=1000)
    demos = [(np.linspace(0.0, tau, 1000), x) for tau in (0.6, 1.0, 1.7)]
    dist = DMPDistribution(2).fit(demos)
    assert dist.std.max() <= 1e-6 * np.abs(dist.mean).max()


def test_descriptions_round_trip_exactly(demos):
    for model in (DMPDistribution(2).fit(demos), ConditionedDMP(2).fit(demos)):
        data = json.loads(json.dumps(model.to_dict()))
        back = type(model).from_dict(data)
        assert back.to_dict() == model.to_dict()
        a = model.dmp(HELD_OUT) if isinstance(model, ConditionedDMP) else model.dmp()
        b = back.dmp(HELD_OUT) if isinstance(back, ConditionedDMP) else back.dmp()
        assert np.array_equal(a.rollout().x, b.rollout().x)


def test_bad_input_is_named(demos):
    with pytest.raises(InputError, match="at least 2 demonstrations"):
        DMPDistribution(2).fit(demos[:1])
    with pytest.raises(InputError, match="demonstration 1 must be"):
        ConditionedDMP(2).fit([demos[0], "demo"])
    with pytest.raises(InputError, match="sequence of Trajectory"):
        DMPDistribution(2).fit(DMP(2).fit(*demos[0]).rollout())
    with pytest.raises(InputError, match="not learned"):
        DMPDistribution(2).dmp()
    with pytest.raises(InputError, match="not learned"):
        ConditionedDMP(2).dmp([0.0, 0.0])
    with pytest.raises(InputError, match="contexts"):
        ConditionedDMP(2).fit(demos, np.ones((4, 2)))
    with pytest.raises(InputError, match="format"):
        ConditionedDMP.from_dict(DMPDistribution(2).fit(demos).to_dict())
    with pytest.raises(InputError, match="context"):
        ConditionedDMP(2).fit(demos).dmp([1.0, 2.0, 3.0])

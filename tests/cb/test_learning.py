"""Q-learning learns an ordered control program on a toy predicate-state task."""

from __future__ import annotations

import numpy as np
import pytest

from cbopt.cb.learning import (
    QLearningSettings,
    Transition,
    evaluate,
    greedy_run,
    q_learning,
)
from cbopt.errors import InputError

ORDER = ["reach", "squeeze", "lift", "place", "release"]


class ChainTask:
    """Five controllers must converge in order; state = tuple of predicate values.

    Running the next controller in the order converges it with probability ``p`` (else the
    state does not change: the action timed out); any other action drops a grasp if one is
    held (back to state 1) or does nothing. Each action costs −1, success pays +10.
    """

    def __init__(self, p: float = 0.9):
        self.p = p
        self.distractors = ["wave", "look_around", "lift_without_grasp"]

    def reset(self, rng):
        self.rng = rng
        self.k = 0
        return self._state()

    def _state(self):
        return tuple("1" if i < self.k else "X" for i in range(len(ORDER)))

    def actions(self, state):
        return ORDER + self.distractors

    def step(self, action):
        if self.k < len(ORDER) and action == ORDER[self.k]:
            if self.rng.random() < self.p:
                self.k += 1
        elif self.k >= 2:
            self.k = 1  # a distractor while holding the box drops it
        done = self.k == len(ORDER)
        return Transition(self._state(), 10.0 if done else -1.0, done, {"success": done})


def test_learns_the_ordered_program():
    env = ChainTask()
    result = q_learning(env, QLearningSettings(episodes=250, seed=3), progress=False)
    actions, success = greedy_run(env, result, np.random.default_rng(0), 25)
    assert success
    assert [a for a in actions if a in ORDER] == ORDER  # retries of a timed-out step allowed
    assert all(a in ORDER for a in actions)
    assert evaluate(env, result, episodes=20, seed=7) >= 0.95
    # the learning curve improves: later episodes succeed more and take fewer actions
    curve = result.curve
    assert curve.success_rate(last=50) > curve.success_rate() - 1e-12
    assert curve.lengths[-50:].mean() < curve.lengths[:50].mean()


def test_same_seed_same_learning():
    a = q_learning(ChainTask(), QLearningSettings(episodes=60, seed=5), progress=False)
    b = q_learning(ChainTask(), QLearningSettings(episodes=60, seed=5), progress=False)
    assert a.q == b.q
    assert np.array_equal(a.curve.returns, b.curve.returns)


@pytest.mark.parametrize(
    "bad",
    [
        {"episodes": 0},
        {"alpha": 0.0},
        {"alpha": 1.5},
        {"gamma": 1.2},
        {"epsilon": -0.1},
        {"max_actions": 0},
    ],
)
def test_bad_settings(bad):
    with pytest.raises(InputError):
        QLearningSettings(**bad)

"""Tabular Q-learning of control programs.

The report: "a control policy is a sequence of controllers that is learned via RL subject
to input and output resources". Here the learner sees the discrete Control Basis state — the
tuple of every controller's convergence-predicate value (X, −, 0, 1) — and its actions are
composite controllers (their σ/τ resource binding included in the action). An action runs
until the predicate state changes, so the problem is a semi-Markov decision process and one
update is made per action (Watkins & Dayan 1992; Sutton & Barto 2018, §6.5):

    Q(s, a) ← Q(s, a) + α [ r + γ max_{a' ∈ A(s')} Q(s', a') − Q(s, a) ],

with the bracket's max term 0 when s' is terminal. Exploration is ε-greedy with a seeded
``numpy.random.Generator``; ties between equal values are broken at random, so an untrained
table explores evenly. The environment decides what a transition costs and when an
episode succeeds; :mod:`cbopt.cb.box_task` builds the uBot box task's environment.
"""

from __future__ import annotations

from collections.abc import Hashable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any, Protocol

import numpy as np
from tqdm.auto import tqdm

from cbopt.checks import positive
from cbopt.errors import InputError

State = Hashable
Action = str


@dataclass(frozen=True)
class Transition:
    """The outcome of running one action: the next state, its reward, whether the episode
    ended (``info["success"]`` then says whether the task was achieved)."""

    state: State
    reward: float
    done: bool
    info: Mapping[str, Any] = field(default_factory=dict)


class Environment(Protocol):
    """What Q-learning needs of a task: a start state, the actions allowed in a state, and a
    step that runs one action to its end."""

    def reset(self, rng: np.random.Generator) -> State:
        """Start an episode and return its first state."""

    def actions(self, state: State) -> Sequence[Action]:
        """The actions (composite controller names) allowed in ``state``."""

    def step(self, action: Action) -> Transition:
        """Run ``action`` until the predicate state changes (or it times out)."""


@dataclass(frozen=True)
class QLearningSettings:
    """Hyper-parameters of :func:`q_learning` (defaults suit tasks of a few dozen states).

    ε decays geometrically per episode from ``epsilon`` to ``epsilon_min``.
    """

    episodes: int = 300
    alpha: float = 0.5
    gamma: float = 0.95
    epsilon: float = 0.5
    epsilon_min: float = 0.02
    epsilon_decay: float = 0.98
    max_actions: int = 25
    seed: int = 0

    def __post_init__(self) -> None:
        if self.episodes < 1 or self.max_actions < 1:
            raise InputError(
                f"episodes and max_actions must be ≥ 1, got {self.episodes}, {self.max_actions}"
            )
        positive(self.alpha, "alpha")
        for name in ("gamma", "epsilon", "epsilon_min", "epsilon_decay"):
            value = getattr(self, name)
            if not 0.0 <= value <= 1.0:
                raise InputError(f"{name} must lie in [0, 1], got {value}")
        if self.alpha > 1.0:
            raise InputError(f"alpha must lie in (0, 1], got {self.alpha}")


@dataclass(frozen=True)
class LearningCurve:
    """Per-episode return, number of actions and success flag, shape ``(episodes,)`` each."""

    returns: np.ndarray
    lengths: np.ndarray
    successes: np.ndarray

    def success_rate(self, last: int | None = None) -> float:
        """Fraction of successful episodes (over the ``last`` ones if given)."""
        s = self.successes if last is None else self.successes[-last:]
        return float(np.mean(s)) if s.size else 0.0


@dataclass(frozen=True)
class QLearningResult:
    """The learned action values and how learning went."""

    q: Mapping[tuple[State, Action], float]
    curve: LearningCurve
    settings: QLearningSettings

    def value(self, state: State, action: Action) -> float:
        """Q(state, action), 0 for a pair never tried."""
        return self.q.get((state, action), 0.0)

    def greedy(self, state: State, actions: Sequence[Action]) -> Action:
        """The best-valued action in ``state`` (the first listed among exact ties)."""
        if not actions:
            raise InputError(f"no action is allowed in state {state!r}")
        return max(actions, key=lambda a: self.value(state, a))


def _choose(
    q: Mapping[tuple[State, Action], float],
    state: State,
    actions: Sequence[Action],
    epsilon: float,
    rng: np.random.Generator,
) -> Action:
    """ε-greedy choice with random tie-breaking."""
    if rng.random() < epsilon:
        return actions[int(rng.integers(len(actions)))]
    values = np.array([q.get((state, a), 0.0) for a in actions])
    best = np.flatnonzero(values == values.max())
    return actions[int(best[int(rng.integers(best.size))])]


def q_learning(
    env: Environment, settings: QLearningSettings | None = None, *, progress: bool = True
) -> QLearningResult:
    """Learn action values on ``env`` by one-step Q-learning (module docstring)."""
    settings = settings or QLearningSettings()
    rng = np.random.default_rng(settings.seed)
    q: dict[tuple[State, Action], float] = {}
    returns = np.zeros(settings.episodes)
    lengths = np.zeros(settings.episodes, dtype=int)
    successes = np.zeros(settings.episodes, dtype=bool)
    epsilon = settings.epsilon
    bar = tqdm(range(settings.episodes), desc="Q-learning", disable=not progress, leave=False)
    for episode in bar:
        state = env.reset(rng)
        for n in range(1, settings.max_actions + 1):
            actions = env.actions(state)
            if not actions:
                break
            action = _choose(q, state, actions, epsilon, rng)
            step = env.step(action)
            future = 0.0
            if not step.done:
                next_actions = env.actions(step.state)
                future = max((q.get((step.state, a), 0.0) for a in next_actions), default=0.0)
            old = q.get((state, action), 0.0)
            q[(state, action)] = old + settings.alpha * (
                step.reward + settings.gamma * future - old
            )
            returns[episode] += step.reward
            lengths[episode] = n
            state = step.state
            if step.done:
                successes[episode] = bool(step.info.get("success", False))
                break
        epsilon = max(settings.epsilon_min, epsilon * settings.epsilon_decay)
        if progress:
            recent = successes[max(0, episode - 19) : episode + 1].mean()
            bar.set_postfix(success=f"{recent:.2f}", refresh=False)  # drawn at tqdm's own pace
    curve = LearningCurve(returns, lengths, successes)
    return QLearningResult(q=q, curve=curve, settings=settings)


def greedy_run(
    env: Environment, result: QLearningResult, rng: np.random.Generator, max_actions: int
) -> tuple[list[Action], bool]:
    """Run the greedy policy once: the actions taken and whether the episode succeeded."""
    state = env.reset(rng)
    taken: list[Action] = []
    for _ in range(max_actions):
        actions = env.actions(state)
        if not actions:
            break
        action = result.greedy(state, actions)
        taken.append(action)
        step = env.step(action)
        state = step.state
        if step.done:
            return taken, bool(step.info.get("success", False))
    return taken, False


def evaluate(
    env: Environment, result: QLearningResult, *, episodes: int = 20, seed: int = 1
) -> float:
    """Success rate of the greedy policy over ``episodes`` seeded runs."""
    rng = np.random.default_rng(seed)
    wins = [greedy_run(env, result, rng, result.settings.max_actions)[1] for _ in range(episodes)]
    return float(np.mean(wins))

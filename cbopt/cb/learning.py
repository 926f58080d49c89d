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
episode succeeds.

Simulating every action of every episode can take minutes when each action is a
controller run to convergence in a simulator. :func:`explore` records the transition model
once instead — breadth first over the predicate states reachable from the start, every
action once from the first situation in which each state was met — into a
:class:`TransitionTable` (saved as JSON), and :class:`TableEnvironment` replays it, so
Q-learning runs in milliseconds; the learned program is then executed for real
(:class:`cbopt.execution.environment.SimulatorEnvironment` is the live environment).
"""

from __future__ import annotations

import json
from collections import deque
from collections.abc import Hashable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any, NamedTuple, Protocol, cast

import numpy as np
from tqdm.auto import tqdm

from cbopt.checks import positive
from cbopt.errors import InputError, UnknownNameError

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


class RestorableEnvironment(Environment, Protocol):
    """An environment whose situation can be saved and returned to (what :func:`explore`
    needs to try every action from one situation)."""

    def situation(self) -> object:
        """The whole current situation (e.g. a simulator snapshot and the episode memory)."""

    def resume(self, situation: object) -> None:
        """Return to a :meth:`situation`."""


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


class LearnedProgram(NamedTuple):
    """What :func:`learn_program` found: the greedy policy's ``actions`` from the start,
    whether that episode ``succeeded``, and the learner's ``result`` (values, curve)."""

    actions: tuple[Action, ...]
    succeeded: bool
    result: QLearningResult


def learn_program(
    env: Environment, settings: QLearningSettings | None = None, *, progress: bool = True
) -> LearnedProgram:
    """Q-learning on ``env`` (:func:`q_learning`), then one greedy episode from the start
    (:func:`greedy_run`, seeded 0): the control program the learner chose."""
    result = q_learning(env, settings, progress=progress)
    actions, success = greedy_run(env, result, np.random.default_rng(0),
                                  result.settings.max_actions)  # fmt: skip
    return LearnedProgram(tuple(actions), success, result)


def evaluate(
    env: Environment, result: QLearningResult, *, episodes: int = 20, seed: int = 1
) -> float:
    """Success rate of the greedy policy over ``episodes`` seeded runs."""
    rng = np.random.default_rng(seed)
    wins = [greedy_run(env, result, rng, result.settings.max_actions)[1] for _ in range(episodes)]
    return float(np.mean(wins))


# ---------------------------------------------------------------------- recorded model
@dataclass(frozen=True)
class Outcome:
    """One recorded transition: the next state, its reward, whether the episode ended and
    succeeded, and how long the action ran (s)."""

    next_state: tuple[str, ...]
    reward: float
    done: bool
    success: bool
    duration: float


_TABLE_FORMAT = "cbopt.cb.learning.TransitionTable/1"


class TransitionTable:
    """A recorded transition model: ``(state, action) → Outcome`` from a ``start`` state.

    States are tuples of predicate symbols (``"0"``, ``"1"`` …), one per name of
    ``predicates``; ``actions`` names the actions. :meth:`to_json` / :meth:`from_json`
    save and load it (states written as strings of their symbols)."""

    def __init__(
        self,
        start: Sequence[str],
        predicates: Sequence[str],
        actions: Sequence[Action],
        outcomes: Mapping[tuple[tuple[str, ...], Action], Outcome] | None = None,
    ) -> None:
        self.predicates, self.actions = tuple(predicates), tuple(actions)
        self.start = self._state(start, "start")
        self.outcomes: dict[tuple[tuple[str, ...], Action], Outcome] = {}
        for (state, action), outcome in (outcomes or {}).items():
            self.record(state, action, outcome)

    def _state(self, state: Sequence[str], what: str) -> tuple[str, ...]:
        state = tuple(state)
        if len(state) != len(self.predicates) or not all(
            isinstance(v, str) and len(v) == 1 for v in state
        ):
            raise InputError(
                f"{what} state {state!r} must hold one symbol per predicate {self.predicates}"
            )
        return state

    def record(self, state: Sequence[str], action: Action, outcome: Outcome) -> None:
        """Record what ``action`` did in ``state``."""
        if action not in self.actions:
            raise UnknownNameError("action", str(action), self.actions)
        key = (self._state(state, "a"), action)
        self._state(outcome.next_state, "a next")
        self.outcomes[key] = outcome

    def __len__(self) -> int:
        return len(self.outcomes)

    def states(self) -> set[tuple[str, ...]]:
        """Every state the table knows (visited or reached)."""
        return (
            {self.start}
            | {s for s, _ in self.outcomes}
            | {o.next_state for o in self.outcomes.values()}
        )

    def to_json(self) -> str:
        """The table as JSON text (sorted, one transition per entry)."""
        rows = [
            {"state": "".join(s), "action": a, "next": "".join(o.next_state),
             "reward": round(o.reward, 6), "done": o.done, "success": o.success,
             "duration": round(o.duration, 6)}
            for (s, a), o in sorted(self.outcomes.items())
        ]  # fmt: skip
        data = {"format": _TABLE_FORMAT, "predicates": list(self.predicates),
                "actions": list(self.actions), "start": "".join(self.start),
                "transitions": rows}  # fmt: skip
        return json.dumps(data, indent=1) + "\n"

    @classmethod
    def from_json(
        cls,
        text: str,
        *,
        predicates: Sequence[str] | None = None,
        actions: Sequence[Action] | None = None,
    ) -> TransitionTable:
        """Load :meth:`to_json`'s text; with ``predicates`` / ``actions`` given, the table
        must have been recorded for exactly those (else :class:`InputError`)."""
        try:
            data = json.loads(text)
            table = cls(
                tuple(data["start"]),
                data["predicates"],
                data["actions"],
                {
                    (tuple(r["state"]), r["action"]): Outcome(
                        tuple(r["next"]), float(r["reward"]), bool(r["done"]),
                        bool(r["success"]), float(r["duration"])
                    )
                    for r in data["transitions"]
                },
            )  # fmt: skip
        except (json.JSONDecodeError, KeyError, TypeError) as exc:
            raise InputError(f"not a transition table: {exc}") from exc
        for name, want, got in (("predicates", predicates, table.predicates),
                                ("actions", actions, table.actions)):  # fmt: skip
            if want is not None and tuple(want) != got:
                raise InputError(
                    f"the transition table was recorded for {name} {list(got)}, not {list(want)}"
                )
        return table


def explore(
    env: RestorableEnvironment,
    predicates: Sequence[str],
    *,
    max_depth: int = 8,
    seed: int = 0,
    progress: bool = True,
) -> TransitionTable:
    """Record the transition model of ``env`` (module docstring): from the first situation
    of every state reachable in at most ``max_depth`` actions from the start, each allowed
    action once. States must be tuples of one-character predicate symbols, one per name of
    ``predicates``."""
    if not isinstance(max_depth, int) or max_depth < 1:
        raise InputError(f"max_depth must be an integer ≥ 1, got {max_depth!r}")
    rng = np.random.default_rng(seed)
    start = tuple(cast(Sequence[str], env.reset(rng)))  # a tuple of symbols (docstring)
    actions = tuple(env.actions(start))
    table = TransitionTable(start, predicates, actions)
    frontier = deque([(start, env.situation(), 0)])
    seen = {start}
    bar = tqdm(desc="exploring", unit="transition", disable=not progress, leave=False)
    while frontier:
        state, situation, depth = frontier.popleft()
        for action in env.actions(state):
            env.resume(situation)
            step = env.step(action)
            next_state = tuple(cast(Sequence[str], step.state))
            table.record(state, action, Outcome(next_state, float(step.reward), step.done,
                                                bool(step.info.get("success")),
                                                float(step.info.get("duration", 0.0))))  # fmt: skip
            bar.update()
            if not step.done and next_state not in seen and depth + 1 < max_depth:
                seen.add(next_state)
                frontier.append((next_state, env.situation(), depth + 1))
    bar.close()
    return table


class TableEnvironment:
    """Q-learning's environment over a :class:`TransitionTable` (every action of the table
    allowed in every state); a pair the table does not know (a state met only at the depth
    limit of :func:`explore`) ends the episode without reward."""

    def __init__(self, table: TransitionTable) -> None:
        if not isinstance(table, TransitionTable):
            raise InputError(f"table must be a TransitionTable, got {type(table).__name__}")
        self.table = table
        self.state: tuple[str, ...] = table.start

    def reset(self, rng: np.random.Generator) -> State:
        self.state = self.table.start
        return self.state

    def actions(self, state: State) -> Sequence[Action]:
        return self.table.actions

    def step(self, action: Action) -> Transition:
        outcome = self.table.outcomes.get((self.state, action))
        if outcome is None:
            return Transition(self.state, 0.0, True, {"success": False, "unknown": True})
        self.state = outcome.next_state
        return Transition(outcome.next_state, outcome.reward, outcome.done,
                          {"success": outcome.success, "duration": outcome.duration})  # fmt: skip

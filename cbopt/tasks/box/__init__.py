"""The two-hand box pick-up of the study report (§4): pick the box up with both ball hands,
lift it, put it back down and let go.

- :mod:`~cbopt.tasks.box.task`: the primitives (reach, squeeze, lift, place, release and
  three distractors) as program steps bound to the box pose sensor when they start
  (:class:`BoxTask`), with the task's geometry, forces and convergence settings;
- :mod:`~cbopt.tasks.box.outcome`: :func:`task_outcome` (lifted and put down while held,
  its largest tilt while carried, where it ended, let go), :func:`box_tilt` and
  :func:`completion_time`;
- :mod:`~cbopt.tasks.box.learning`: the predicate state and rewards of Q-learning
  (:class:`BoxEpisodes`, a task for :class:`cbopt.execution.environment.SimulatorEnvironment`).

:data:`LEARNING` are the learner's settings on the task's recorded transition model;
:data:`RETIME` re-times a demonstration of the task for a DMP
(:func:`cbopt.execution.retime`);
:data:`DETECTION` finds the task's subgoals in a demonstration (a hand touches above the
free force, grips above :data:`GRIP` of the squeeze force, the box is lifted and set down
by the task's thresholds); :data:`HOLDING` adds the grip's whole course every 0.05 s.
"""

from dataclasses import replace

from cbopt.cb.learning import QLearningSettings
from cbopt.dmp.detection import DetectionSettings
from cbopt.execution.demonstration import RetimeSettings
from cbopt.tasks.box.learning import PREDICATES, BoxEpisodes, predicate_state
from cbopt.tasks.box.outcome import (
    HANDS,
    CarryMemory,
    TaskOutcome,
    box_tilt,
    completion_time,
    hands_pressing,
    task_outcome,
)
from cbopt.tasks.box.task import (
    ACTIONS,
    CONVERGENCE,
    DISTRACTORS,
    DRIVER,
    FREE_FORCE,
    LIFTED,
    RESTING,
    SQUEEZE_FORCE,
    TASK_ACTIONS,
    TILT,
    BoxGeometry,
    BoxTask,
)

#: Q-learning of the task's program on its recorded transition model. The transitions are
#: deterministic, so each update takes the whole one-step target (α = 1): with α = 0.5 an
#: action tried once less than a near-equal one (after ``place``: ``release`` 16.6 against
#: ``reach`` 16.3, both let go) could still lose, and some seeds ended with ``reach``.
LEARNING = QLearningSettings(episodes=400, alpha=1.0, gamma=0.95, epsilon=0.5,
                             epsilon_decay=0.99, max_actions=12, seed=0)  # fmt: skip
#: A demonstration's slow tails are played up to twice as fast, but only where the motor
#: command stands still is a pause cut (the default ``speed_tol`` 0.02 rad/s also cut the
#: end of the reach and of the squeeze: each cut leaves a step of up to ``speed_tol`` × the
#: pause, ≈ 0.01 rad, a one-sample velocity spike the DMP's fit rings around — its rollout
#: then missed the level carry's joint coordination and tilted the box 12–25°; measured
#: 1.9–2.3° over the four DMP variants of ``ubot_box_pickup`` with these settings).
RETIME = RetimeSettings(speed_tol=1e-6)
#: Of ``SQUEEZE_FORCE``: the hands grip the box.
GRIP = 0.8
DETECTION = DetectionSettings(contact_force=FREE_FORCE, grasp_force=GRIP * SQUEEZE_FORCE,
                              lift=LIFTED, resting=RESTING)  # fmt: skip
#: ... and a subgoal every 0.05 s of the DMP's clock while the hands hold the box.
HOLDING = replace(DETECTION, hold_spacing=0.05, tol=0.005)

__all__ = [
    "ACTIONS",
    "CONVERGENCE",
    "DETECTION",
    "DISTRACTORS",
    "DRIVER",
    "GRIP",
    "HANDS",
    "HOLDING",
    "LEARNING",
    "PREDICATES",
    "RETIME",
    "TASK_ACTIONS",
    "TILT",
    "BoxEpisodes",
    "BoxGeometry",
    "BoxTask",
    "CarryMemory",
    "TaskOutcome",
    "box_tilt",
    "completion_time",
    "hands_pressing",
    "predicate_state",
    "task_outcome",
]

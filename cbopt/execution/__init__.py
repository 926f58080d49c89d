"""Where references meet the simulator: one controller that follows a joint reference, and
everything that produces one.

The library's layers below this one are peers that know nothing of each other's runs:
:mod:`cbopt.cb` composes controllers and turns a program into a joint reference,
:mod:`cbopt.dmp` is DMP mathematics on arrays (online runs, the error monitor, recovery
rules, subgoal enforcement), :mod:`cbopt.sim` simulates. This package joins them:

- :mod:`~cbopt.execution.tracking`: the protocol of a *reference source* — called every
  tick with the time and the sensors, it returns ``(q_r, v_r, a_r)`` and says when it has
  finished — and :class:`ReferenceTracking`, the one controller that follows any source
  with the computed-torque tracker (:func:`follow` runs it); torques are limited in one
  place, the simulator's actuators, so every saturation reaches the run's record;
  :class:`TimedReference` (a trajectory or a function of time), :class:`DMPReference`
  (a DMP's online run);
- :mod:`~cbopt.execution.program`: :func:`run_program` (a Control Basis program →
  :class:`~cbopt.cb.program.Demonstration`) and :func:`execute_trajectory` (a recorded
  trajectory followed under the joint-limit level);
- :mod:`~cbopt.execution.supervised`: :func:`run_supervised` (a DMP watched by the error
  monitor and recovered by phase reversal or deflection);
- :mod:`~cbopt.execution.enforcement`: :func:`run_enforced` (a DMP whose phase is held at
  each subgoal until its predicate holds);
- :mod:`~cbopt.execution.cartesian`: :func:`run_pose` (a Cartesian DMP's run as the pose
  reference of a frame, followed through the hierarchical QP);
- :mod:`~cbopt.execution.demonstration`: the CB → DMP join — :func:`retime` (what a DMP
  learns from a demonstration), :func:`demonstration_subgoals`, :func:`achieved_subgoals`.

>>> import robots
>>> from cbopt.execution import DMPReference, follow
>>> from cbopt.sim import Simulator
>>> run = follow(Simulator(arm), DMPReference(dmp.start(), 1e-3), max_duration=2.0)
... # doctest: +SKIP
"""

from cbopt.execution.cartesian import PoseReference, PoseRun, pose_tracking_step, run_pose
from cbopt.execution.demonstration import (
    Retimed,
    RetimeSettings,
    achieved_subgoals,
    demonstration_subgoals,
    retime,
)
from cbopt.execution.enforcement import EnforcedReference, EnforcedRun, run_enforced
from cbopt.execution.program import execute_trajectory, run_program
from cbopt.execution.supervised import (
    SupervisedReference,
    SupervisedRun,
    nominal_forces,
    nominal_offset,
    run_supervised,
)
from cbopt.execution.tracking import (
    DMPReference,
    JointReference,
    ReferenceSource,
    ReferenceTracking,
    TimedReference,
    TrackedRun,
    follow,
)

__all__ = [
    "DMPReference",
    "EnforcedReference",
    "EnforcedRun",
    "JointReference",
    "PoseReference",
    "PoseRun",
    "ReferenceSource",
    "ReferenceTracking",
    "RetimeSettings",
    "Retimed",
    "SupervisedReference",
    "SupervisedRun",
    "TimedReference",
    "TrackedRun",
    "achieved_subgoals",
    "demonstration_subgoals",
    "execute_trajectory",
    "follow",
    "nominal_forces",
    "nominal_offset",
    "pose_tracking_step",
    "retime",
    "run_enforced",
    "run_pose",
    "run_program",
    "run_supervised",
]

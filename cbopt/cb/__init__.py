"""Control Basis: closed-loop controllers composed by strict priority.

A primitive controller φ_σ^τ descends a potential φ computed from input resources σ
(sensors) by driving output resources τ (joints). ``φ2 ◁ φ1`` (φ2 *subject to* φ1) lets
φ2 act only in the null space of φ1; each primitive is one level of a strict
hierarchical QP.

>>> import robots
>>> from cbopt import cb
>>> ubot = robots.load("ubot")
>>> reach = cb.FramePosition(ubot, "right_hand", [0.35, -0.15, 0.75], tau="right_arm", gain=2.0)
>>> rest = cb.Posture(ubot, tau="arms")
>>> program = rest.subject_to(reach)          # posture ◁ reach
>>> hqp = cb.HierarchicalQP(ubot)
>>> q = ubot.q0
>>> for _ in range(400):
...     q = ubot.integrate(q, hqp.solve(q, program, dt=0.02) * 0.02)
>>> bool(reach.potential(q) < 1e-6), str(hqp.status(reach))
(True, '1')

Controllers that share a level may be weighed (:class:`Weighted`: the level minimises
``Σ_i w_i ‖J_i v − b_i‖²``, strict between levels); :func:`solve_ik` and
:func:`inverse_kinematics` are the one-call IK (:mod:`.ik`).

Modules: :mod:`.resources` (σ, τ, sensor snapshots), :mod:`.controllers` (the kinds),
:mod:`.composite` (``subject_to``, :func:`stack`), :mod:`.convergence` (X / − / 0 / 1),
:mod:`.limits` (the QP's limits as objects), :mod:`.hierarchical_qp` (:class:`HierarchicalQP`) and
:mod:`.hqp` (the strict lexicographic solver on plain matrices, and its back-ends),
:mod:`.ik` (:func:`solve_ik`, one step; :func:`inverse_kinematics`, a whole solve).
"""

from __future__ import annotations

from cbopt.cb import hqp, limits
from cbopt.cb.composite import Composite, Weighted, stack
from cbopt.cb.controllers import (
    CenterOfMass,
    Controller,
    FrameOrientation,
    FrameOrientationTracking,
    FramePose,
    FramePosition,
    FramePositionTracking,
    JointLimits,
    Posture,
    Reference,
    RelativeFramePose,
    SampledReference,
    Squeeze,
    TaskRows,
    TrajectoryTracking,
)
from cbopt.cb.convergence import ConvergencePredicate, ConvergenceSettings, Status
from cbopt.cb.hierarchical_qp import (
    ControllerReport,
    HierarchicalQP,
    HQPSettings,
    HQPStep,
    TickProblem,
)
from cbopt.cb.ik import IKResult, IKStatus, inverse_kinematics, solve_ik
from cbopt.cb.resources import SensorLike, SensorSnapshot, Sigma, Tau
from cbopt.cb.state import ControlState

__all__ = [
    "CenterOfMass",
    "Composite",
    "ControlState",
    "Controller",
    "ControllerReport",
    "ConvergencePredicate",
    "ConvergenceSettings",
    "FrameOrientation",
    "FrameOrientationTracking",
    "FramePose",
    "FramePosition",
    "FramePositionTracking",
    "HQPSettings",
    "HQPStep",
    "HierarchicalQP",
    "IKResult",
    "IKStatus",
    "JointLimits",
    "Posture",
    "Reference",
    "RelativeFramePose",
    "SampledReference",
    "SensorLike",
    "SensorSnapshot",
    "Sigma",
    "Squeeze",
    "Status",
    "TaskRows",
    "Tau",
    "TickProblem",
    "TrajectoryTracking",
    "Weighted",
    "hqp",
    "inverse_kinematics",
    "limits",
    "solve_ik",
    "stack",
]

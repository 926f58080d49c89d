r"""Dynamic Movement Primitives in the form of Pastor et al. (2009).

A DMP learns one demonstrated movement and reproduces it at a new start, a new goal and a new
time scale, offline (:meth:`DMP.rollout`) or online, one control tick at a time, with a phase
that can be read, set, slowed and run backwards (:meth:`DMP.start` returns such a run, a
:class:`~cbopt.dmp.online.DMPRun`; the DMP itself stays a description).

Notation (used by every module of this package)
-----------------------------------------------
=========  ==================================================================================
``t``      time (s); a rollout starts at ``t = 0``
``x``      position, shape ``(n_dof,)`` per sample (rad for joints); what records call ``q``
``ẋ, ẍ``   velocity and acceleration (rad/s, rad/s²): what records call ``v`` and ``a``
``v``      in the equations only: the report's *scaled* velocity ``v = τ ẋ``. Every array
           the package accepts or returns holds ``ẋ`` and ``ẍ`` in SI units instead
``x0``     start of the movement; ``g`` (``goal``) its end (the attractor)
``τ``      temporal scaling (``tau``, s): the demonstration's duration when learned; ``2τ``
           runs the same movement twice as slowly
``s``      phase, ``1`` at the start, decaying towards ``0``: the DMP's clock
``α``      decay rate of the phase (``alpha``); ``s(τ) = e^{-α}``
``K, D``   stiffness and damping of the transformation system (dimensionless: ``τ`` carries
           the time units); ``D = 2√K`` is critically damped
``f``      forcing term: a normalised sum of Gaussians ``ψ_i`` in ``s`` with weights ``w``
``c, h``   centres ``c_i`` and widths ``h_i`` of the Gaussians ``ψ_i``
``w``      weights, shape ``(n_dof, n_basis)``
=========  ==================================================================================

Equations (the study report's, after Pastor et al. 2009)::

    τ v̇ = K (g − x) − D v − K (g − x0) s + K f(s)         transformation system
    τ ẋ = v                                                 (v = τ ẋ)
    τ ṡ = −α s                                              canonical system
    f(s) = Σ_i w_i ψ_i(s) s / Σ_i ψ_i(s),    ψ_i(s) = exp(−h_i (s − c_i)²)

Written for ``x`` alone, the transformation system is a critically damped spring pulling
``x`` towards a moving attractor ``u(s)``::

    τ² ẍ = K (u(s) − x) − D τ ẋ,     u(s) = g + (x0 − g) s + f(s)

Everything that depends on the weights enters through ``u`` and the integrator is linear,
so a rollout on a fixed grid is exactly affine in ``w`` (:meth:`DMP.affine_rollout`).

Learning from a demonstration ``x̂(t)`` minimises, by default, the rollout's own error
``J = Σ_t ‖x(t; w) − x̂(t)‖²`` through that affine map (:mod:`cbopt.dmp.rollout_fit`), or
the forcing term's, ``J = Σ_t (f_target(s(t)) − f(s(t)))²`` with ``f_target = (τ v̇ + D v)/K
− (g − x) + (g − x0) s = (τ² ẍ + D τ ẋ)/K − (g − x) + (g − x0) s``
(:mod:`cbopt.dmp.fitting`).

A coupling term ``C`` (:mod:`cbopt.dmp.coupling`) adds an acceleration to the
transformation system and a factor to the canonical system's rate; a Cartesian DMP
(:mod:`cbopt.dmp.cartesian`) runs the same system on a frame's position and on the
logarithmic-map error ``e = 2 log(g ∗ q̄)`` of its orientation quaternion ``q``.

Modules: :mod:`~cbopt.dmp.basis` (canonical system, Gaussian basis),
:mod:`~cbopt.dmp.integrate` (exact discretisation of the spring–damper),
:mod:`~cbopt.dmp.affine` (a rollout as the affine map of its weights),
:mod:`~cbopt.dmp.rollout_fit` (least squares on the rollout, the default fit),
:mod:`~cbopt.dmp.fitting` (forcing targets, least squares, gradient descent),
:mod:`~cbopt.dmp.coupling` (coupling terms: the interface, phase stopping, a sphere's
potential field), :mod:`~cbopt.dmp.quaternion` (unit quaternions, rotation vectors,
angular velocity), :mod:`~cbopt.dmp.pose` (poses and the Cartesian coordinates),
:mod:`~cbopt.dmp.cartesian` and :mod:`~cbopt.dmp.cartesian_online` (the
:class:`CartesianDMP` and its online run), :mod:`~cbopt.dmp.demonstrations` (one DMP from
several demonstrations: the weights' distribution, a DMP conditioned on the goal),
:mod:`~cbopt.dmp.sequence` (DMPs one after the other),
:mod:`~cbopt.dmp.online` (:class:`DMPRun`, one online run: phase forwards, held, backwards),
:mod:`~cbopt.dmp.history` (the online state record and its bounded history),
:mod:`~cbopt.dmp.limits` (a movement's position, speed and acceleration bounds, its
violations, and slowing it to keep them), :mod:`~cbopt.dmp.trim` (cutting the quiescent
segments out of a demonstration, and playing its slow convergence tails faster),
:mod:`~cbopt.dmp.dmp` (the :class:`DMP` itself), :mod:`~cbopt.dmp.subgoals` (the
:class:`Subgoal` record), :mod:`~cbopt.dmp.detection` (subgoals found in a demonstration's
events and contact changes), :mod:`~cbopt.dmp.enforce` (the phase held at each subgoal
until its predicate holds), :mod:`~cbopt.dmp.optimize` (energy-optimal weights under subgoal,
goal and limit constraints, with :mod:`~cbopt.dmp.energy_problem` and
:mod:`~cbopt.dmp.energy_nlp`; imported on first use, as it loads CasADi),
:mod:`~cbopt.dmp.monitor` (the report's blocked-movement test),
:mod:`~cbopt.dmp.recovery` (phase reversal, deflection around the contact) and
:mod:`~cbopt.dmp.supervisor` (a monitored, recoverable online run; these two are imported
on first use, as a deflection reads the robot model).

This package is mathematics on arrays: it imports neither the simulator nor the Control
Basis. :mod:`cbopt.execution` runs DMPs in the simulator (a plain, a supervised and an
enforced run) and joins them with Control Basis demonstrations.

References
----------
P. Pastor, H. Hoffmann, T. Asfour, S. Schaal (2009). Learning and generalization of motor
skills by learning from demonstration. ICRA 2009, 763–768.

A. J. Ijspeert, J. Nakanishi, H. Hoffmann, P. Pastor, S. Schaal (2013). Dynamical movement
primitives: learning attractor models for motor behaviors. Neural Computation 25(2),
328–373.

A. Ude, B. Nemec, T. Petrič, J. Morimoto (2014). Orientation in Cartesian space dynamic
movement primitives. ICRA 2014, 2997–3004.
"""

import importlib
from typing import Any

from cbopt.dmp.cartesian import CartesianDMP
from cbopt.dmp.cartesian_online import CartesianDMPRun
from cbopt.dmp.coupling import Coupling, CouplingState, PhaseStopping, SphereObstacle
from cbopt.dmp.demonstrations import ConditionedDMP, DMPDistribution
from cbopt.dmp.detection import ContactRecord, DetectionSettings, detect_subgoals
from cbopt.dmp.dmp import DMP, AffineRollout, DMPTrajectory, FitInfo
from cbopt.dmp.fitting import GDSettings
from cbopt.dmp.history import DMPState
from cbopt.dmp.limits import LimitViolation, MotionLimits
from cbopt.dmp.monitor import ErrorMonitor, ForceBound
from cbopt.dmp.online import DMPRun, StepResult
from cbopt.dmp.pose import PoseStep, PoseTrajectory, pose_error
from cbopt.dmp.rollout_fit import RolloutFitSettings
from cbopt.dmp.sequence import DMPSequence, SequenceRun
from cbopt.dmp.subgoals import Subgoal
from cbopt.dmp.trim import TrimResult, compress_slow, trim_quiescent

_OPTIMIZE = ("EnergyResult", "EnergySettings", "EnergyStatus", "optimize_energy")
_LAZY = {
    **dict.fromkeys(_OPTIMIZE, "optimize"),
    **dict.fromkeys(("Deflection", "PhaseReversal"), "recovery"),
    **dict.fromkeys(("NominalOffset", "Supervisor"), "supervisor"),
    **dict.fromkeys(("EnforcementReport", "EnforcementSettings", "SubgoalEnforcer"), "enforce"),
}

__all__ = [
    "DMP",
    "AffineRollout",
    "CartesianDMP",
    "CartesianDMPRun",
    "ConditionedDMP",
    "ContactRecord",
    "Coupling",
    "CouplingState",
    "DMPDistribution",
    "DMPRun",
    "DMPSequence",
    "DMPState",
    "DMPTrajectory",
    "Deflection",
    "DetectionSettings",
    "EnergyResult",
    "EnergySettings",
    "EnergyStatus",
    "EnforcementReport",
    "EnforcementSettings",
    "ErrorMonitor",
    "FitInfo",
    "ForceBound",
    "GDSettings",
    "LimitViolation",
    "MotionLimits",
    "NominalOffset",
    "PhaseReversal",
    "PhaseStopping",
    "PoseStep",
    "PoseTrajectory",
    "RolloutFitSettings",
    "SequenceRun",
    "SphereObstacle",
    "StepResult",
    "Subgoal",
    "SubgoalEnforcer",
    "Supervisor",
    "TrimResult",
    "compress_slow",
    "detect_subgoals",
    "optimize_energy",
    "pose_error",
    "trim_quiescent",
]


def __getattr__(name: str) -> Any:
    """The names of :mod:`cbopt.dmp.optimize` (CasADi) and of the recovery and subgoal
    enforcement modules (the robot model, the simulator), imported on first use."""
    if name in _LAZY:
        return getattr(importlib.import_module(f"cbopt.dmp.{_LAZY[name]}"), name)
    raise AttributeError(f"module 'cbopt.dmp' has no attribute {name!r}")

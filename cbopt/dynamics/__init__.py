"""Inverse dynamics of a robot as CasADi functions, for optimisation over trajectories.

A trajectory drives some joints of a :class:`~cbopt.model.RobotModel` (one DOF each) while
the others hold a posture (:class:`DrivenJoints`). Its joint torques ``τ(x, ẋ, ẍ)``, sample
by sample (RNEA, ``τ = M(q) q̈ + C(q, q̇) q̇ + g(q)``), are available to CasADi in two ways
with the same signature ``(X, Ẋ, Ẍ) → T`` (columns are samples):

- :class:`InverseDynamicsCallback` (:mod:`~cbopt.dynamics.callback`): a ``casadi.Callback``
  over Pinocchio's RNEA whose Jacobian comes from Pinocchio's analytical RNEA derivatives;
  its second derivatives are declared zero, so CasADi's Hessian of a least-squares
  objective in ``τ`` is the Gauss–Newton one. Works for every one-DOF joint Pinocchio has.
- :func:`symbolic_inverse_dynamics` (:mod:`~cbopt.dynamics.symbolic`): the RNEA written
  in CasADi SX from the model's numbers (revolute, continuous and prismatic joints), with
  exact derivatives of every order: the cross-check of the first, and exact Hessians.

A known held load (:class:`Payload`: a rigid body at a frame over a time interval) is in
the first one's torques over its interval (:meth:`DrivenJoints.carrying`).
"""

from cbopt.dynamics.callback import InverseDynamicsCallback
from cbopt.dynamics.joints import DrivenJoints
from cbopt.dynamics.payload import Payload
from cbopt.dynamics.symbolic import symbolic_inverse_dynamics, symbolic_rnea

__all__ = [
    "DrivenJoints",
    "InverseDynamicsCallback",
    "Payload",
    "symbolic_inverse_dynamics",
    "symbolic_rnea",
]

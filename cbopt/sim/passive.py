"""The passive joint forces of the robot description: viscous damping and dry friction.

A URDF's ``<dynamics damping="b" friction="f"/>`` (Pinocchio's ``model.damping``,
``model.friction``) puts on each joint a viscous torque ``−b q̇`` (N·m·s/rad or N·s/m) and
a dry friction torque of magnitude at most ``f`` (N·m or N) opposing the motion — holding
the joint still while the other torques on it stay below ``f``. A simulator step adds both
to its free velocity ``v_free``, in this order, before the contact impulses:

- damping by backward Euler on the damping term alone (:class:`JointDamping`):

      (M(q_m) + h B) v_d = M(q_m) v_free,        B = diag(b)

  unconditionally stable for any ``b ≥ 0`` (example-robot-data's Tiago has
  ``b = 1000``, its PR2 ``2·10⁴``: an explicit ``−h b v`` would diverge at ``h = 1 ms``),
  removing ``h vᵀB v + O(h²)`` of energy per step, ``∫ q̇ᵀ B q̇ dt`` to first order;
- dry friction as impulses ``p`` on the joints with ``f > 0`` (:class:`JointFriction`), by
  the principle of maximal dissipation (Moreau 1988; MuJoCo's ``frictionloss`` is the same
  constraint):

      p = argmin ½ pᵀ W p + pᵀ v_d   s.t.  |p_j| ≤ h f_j,     W = S M⁻¹ Sᵀ

  ``v = v_d + M⁻¹ Sᵀ p``: a joint whose impulse is inside its bound stops (its velocity
  is zero), one at the bound slides with ``h f_j`` taken from it. DAQP solves the box QP.

The contact impulses of the step then act on ``v`` (:mod:`cbopt.sim.contacts`): the
passive forces are finite, so they do no work during an impulse, and the joints' friction
and the contacts are solved one after the other (operator splitting).
"""

from __future__ import annotations

import daqp
import numpy as np
import pinocchio as pin
from scipy.linalg import lapack

from cbopt.checks import FloatArray
from cbopt.errors import ModelError, NumericalError, SimulationError
from cbopt.model import RobotModel


def _coefficients(robot: RobotModel, name: str) -> FloatArray:
    """The robot's ``model.<name>`` (``damping`` or ``friction``), checked finite and
    ≥ 0."""
    values = np.asarray(getattr(robot.model, name), dtype=float)
    bad = np.flatnonzero(~np.isfinite(values) | (values < 0))
    if bad.size:
        raise ModelError(
            f"{robot.name}: joint {name} must be finite and ≥ 0, got {values[bad[0]]} on "
            f"velocity coordinate {bad[0]}"
        )
    return values


class _PassiveForce:
    """A passive joint force of ``robot`` (module docstring) in a simulated model of ``nv``
    velocity coordinates whose first ``robot.nv`` are the robot's (the rest, a free box,
    feel none); ``enabled=False`` leaves it out. :attr:`active`: whether it acts at all.

    Parameters
    ----------
    robot
        The robot whose ``model.<coefficients>`` are applied.
    nv
        Velocity coordinates of the simulated model.
    enabled
        Apply it (the default of :class:`~cbopt.sim.Simulator`).
    """

    coefficients: str  # "damping" or "friction": the pinocchio.Model field

    def __init__(self, robot: RobotModel, nv: int, *, enabled: bool = True) -> None:
        values = _coefficients(robot, self.coefficients)
        self.active = enabled and bool(values.any())
        self._set_up(values, nv)

    def _set_up(self, values: FloatArray, nv: int) -> None:
        raise NotImplementedError


class JointDamping(_PassiveForce):
    """The implicit viscous damping ``model.damping`` of ``robot``'s joints in a model of
    ``nv`` velocity coordinates, left out with ``enabled=False`` (:class:`_PassiveForce`)."""

    coefficients = "damping"

    def _set_up(self, values: FloatArray, nv: int) -> None:
        self.damping = np.zeros(nv)
        self.damping[: values.size] = values
        self._diagonal = np.diag_indices(nv)

    def __call__(
        self, model: pin.Model, data: pin.Data, q: FloatArray, v_free: FloatArray, dt: float
    ) -> FloatArray:
        """``v_d = v_free − dt (M(q) + dt B)⁻¹ B v_free``, the same as the module
        docstring's ``(M + dt B)⁻¹ M v_free``: one Cholesky factorisation of the upper
        triangle that ``pinocchio.crba`` fills."""
        damped = pin.crba(model, data, q).copy()  # its upper triangle is M's
        damped[self._diagonal] += dt * self.damping
        factor, info = _potrf(damped, lower=0, overwrite_a=1, clean=0)
        if info:  # M is positive definite for every physical model (checked inertias)
            raise NumericalError(f"M + dt·B is not positive definite (LAPACK info {info})")
        x, _ = _potrs(factor, self.damping * v_free, lower=0)
        return np.asarray(v_free - dt * x)


class JointFriction(_PassiveForce):
    """The dry friction ``model.friction`` of ``robot``'s joints in a model of ``nv``
    velocity coordinates, left out with ``enabled=False`` (:class:`_PassiveForce`)."""

    coefficients = "friction"

    def _set_up(self, values: FloatArray, nv: int) -> None:
        self.joints = np.flatnonzero(values > 0)
        """Velocity coordinates with friction."""
        self.friction = values[self.joints]
        """Their bounds ``f_j`` (N·m or N)."""
        k = self.joints.size
        self._lower = np.tril_indices(nv, -1)
        self._no_rows = (np.zeros((0, k)), np.zeros(k, dtype=np.intc))

    def __call__(
        self, model: pin.Model, data: pin.Data, q: FloatArray, v: FloatArray, dt: float
    ) -> FloatArray:
        """``v + M⁻¹ Sᵀ p`` with the maximal-dissipation impulses ``p`` (module
        docstring)."""
        inverse = pin.computeMinverse(model, data, q).copy()  # its upper triangle is M⁻¹'s
        inverse[self._lower] = inverse.T[self._lower]
        columns = inverse[:, self.joints]
        bound = dt * self.friction
        p, _, flag, _ = daqp.solve(
            columns[self.joints], v[self.joints], self._no_rows[0], bound, -bound,
            self._no_rows[1],
        )  # fmt: skip
        if flag <= 0:
            raise SimulationError(f"the joints' dry-friction QP was not solved (DAQP flag {flag})")
        return np.asarray(v + columns @ p)


_potrf, _potrs = lapack.dpotrf, lapack.dpotrs

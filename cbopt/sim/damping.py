"""The viscous joint damping of the robot description, integrated implicitly.

A URDF's ``<dynamics damping="b"/>`` (Pinocchio's ``model.damping``, N·m·s/rad or N·s/m)
is a passive torque ``τ_d = −b q̇`` on each joint. The simulator adds it to a step's free
velocity by backward Euler on the damping term alone:

    (M(q_m) + h B) v_d = M(q_m) v_free,        B = diag(b)

which is unconditionally stable for any ``b ≥ 0`` (example-robot-data's Tiago has
``b = 1000``, its PR2 ``2·10⁴``: an explicit ``−h b v`` would diverge at ``h = 1 ms``) and
removes ``h vᵀB v + O(h²)`` of energy per step, the continuous ``∫ q̇ᵀB q̇ dt`` to first
order. The contact impulses of the step act on ``v_d`` (:mod:`cbopt.sim.contacts`): the
damping force is finite, so it does no work during an impulse.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin
from scipy.linalg import lapack

from cbopt.checks import FloatArray
from cbopt.errors import ModelError, NumericalError
from cbopt.model import RobotModel


class JointDamping:
    """The implicit joint damping of ``robot`` (module docstring) inside a simulated model
    of ``nv`` velocity coordinates whose first ``robot.nv`` are the robot's (the rest, a
    free box, undamped); ``enabled=False`` leaves it out. :attr:`active`: whether there is
    any damping to apply.

    Parameters
    ----------
    robot
        The robot whose ``model.damping`` is applied.
    nv
        Velocity coordinates of the simulated model.
    enabled
        Apply it (the default of :class:`~cbopt.sim.Simulator`).
    """

    def __init__(self, robot: RobotModel, nv: int, *, enabled: bool = True) -> None:
        b = np.asarray(robot.model.damping, dtype=float)
        if not np.isfinite(b).all() or (b < 0).any():
            bad = int(np.flatnonzero(~np.isfinite(b) | (b < 0))[0])
            raise ModelError(
                f"{robot.name}: joint damping must be finite and ≥ 0, got {b[bad]} on "
                f"velocity coordinate {bad}"
            )
        self.damping = np.zeros(nv)
        self.damping[: robot.nv] = b
        self.active = enabled and bool(b.any())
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


_potrf, _potrs = lapack.dpotrf, lapack.dpotrs

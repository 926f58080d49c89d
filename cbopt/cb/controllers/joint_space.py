"""Joint-space controllers: posture and the joint-limit potential (σ = joint encoders)."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from numpy.typing import ArrayLike

from cbopt.cb.controllers.base import Controller, TargetController, selector
from cbopt.cb.convergence import ConvergenceSettings
from cbopt.cb.resources import Sigma
from cbopt.cb.state import ControlState
from cbopt.checks import FloatArray, as_vector, is_ready, positive
from cbopt.errors import InputError, ShapeError
from cbopt.model import RobotModel


class Posture(TargetController):
    """Bring τ's joints to a posture ``q*`` (the robot's home posture by default).

    ``e = (q ⊖ q*)[τ]`` (rad or m, one row per velocity DOF of τ) and
    ``J = ∂(q ⊖ q*)/∂q`` restricted to τ's rows — the identity for revolute, prismatic and
    continuous joints (so the wheels of the uBot are compared as angles), the SE(3) log
    Jacobian for a floating base. Drift 0 (exact except for a floating base).

    The target is τ's own ``q`` coordinates, shape ``(len(τ.q_indices),)`` as
    :meth:`RobotModel.select <cbopt.model.RobotModel.select>` gives them (a Panda posture
    on ``tau="arm"`` takes 7 angles), or a full configuration ``(nq,)`` of which only τ's
    coordinates matter. :attr:`target` reads back the full configuration, τ's coordinates
    over :attr:`RobotModel.q0 <cbopt.model.RobotModel.q0>`. τ's coordinates must lie within
    their joints' position limits (a :class:`~cbopt.errors.LimitError` names the joint, its
    value and its limits, and says so when the values look like degrees); with ``clip``
    they are clipped into them instead and :attr:`clipped` names the joints that were.

    ``robot``: the robot; ``tau``: the joints (a group, a joint or a list). ``gain``
    (``k``, 1/s), ``damping_ratio`` (``ζ``), ``name``, ``convergence`` and ``tolerance``
    (on ``‖e‖``, rad; default 0.02) are :class:`Controller`'s.
    """

    kind = "posture"
    default_tolerance = 2e-2  # rad (m for prismatic joints)

    def __init__(
        self,
        robot: RobotModel,
        target: ArrayLike | None = None,
        tau: str | Sequence[str] = "all",
        *,
        clip: bool = False,
        gain: float = 1.0,
        damping_ratio: float = 1.0,
        name: str | None = None,
        convergence: ConvergenceSettings | None = None,
        tolerance: float | None = None,
    ) -> None:
        super().__init__(robot, tau, gain=gain, damping_ratio=damping_ratio, name=name,
                         convergence=convergence, tolerance=tolerance)  # fmt: skip
        self._rows = selector(self.tau.v_indices)
        self._identity = tangent_selection(robot, self._rows)
        if self._identity is not None:  # τ's rows of I: zero outside τ already
            self._mask = None
        self._block = (
            base_block(robot) if self._identity is None and self.tau.size == robot.nv else None
        )
        self.clip = bool(clip)
        self.clipped: tuple[str, ...] = ()
        """The joints whose target was clipped into their limits (with ``clip``)."""
        self.target = robot.q0 if target is None else target

    @property
    def sigma(self) -> Sigma:
        return Sigma(joints=self.tau.joints)

    def _check_target(self, value: object) -> FloatArray:
        """The target as a full configuration within τ's joint limits (class docstring)."""
        q = self._configuration(value)
        name, joints = f"{self.name} target", self.tau.joints
        if self.clip:
            q, self.clipped = self.robot.clip_to_limits(q, name, joints=joints)
            return q
        return self.robot.check_limits(q, name, joints=joints)

    def _configuration(self, value: object) -> FloatArray:
        """τ's ``q`` coordinates (placed over ``q0``) or a configuration ``(nq,)``, as a
        full configuration; any other shape is a :class:`ShapeError` naming both."""
        robot, name = self.robot, f"{self.name} target"
        if is_ready(value, (robot.nq,)):
            return value.copy()
        try:
            arr = np.asarray(value, dtype=np.float64)
        except (TypeError, ValueError) as exc:
            raise InputError(
                f"{name} must be numeric array-like, got {type(value).__name__}"
            ) from exc
        q_idx = list(self.tau.q_indices)
        if arr.shape == (robot.nq,):
            return robot.check_q(arr, name).copy()
        if arr.shape == (len(q_idx),):
            q = robot.q0
            q[q_idx] = as_vector(arr, name, len(q_idx))
            return q
        part = f"({len(q_idx)},) (the q coordinates of {self.tau}) or "
        expected = f"{part if len(q_idx) != robot.nq else ''}({robot.nq},) (a configuration)"
        raise ShapeError(f"{name} must have shape {expected}, got {arr.shape}")

    def _error(self, state: ControlState) -> FloatArray:
        return state.kinematics.difference(self._required_target())[self._rows]

    def _jacobian(self, state: ControlState) -> FloatArray:
        if self._identity is not None:
            return self._identity
        return state.kinematics.difference_jacobian(self._required_target())[self._rows]

    def jacobian_is_identity(self) -> bool:
        return self._identity is not None and self.tau.size == self.robot.nv

    def jacobian_is_selection(self) -> bool:
        return self._identity is not None

    def jacobian_block(self) -> slice | None:
        return self._block


def base_block(robot: RobotModel) -> slice | None:
    """The velocity DOF of ``robot``'s one joint with several (a floating base), when all
    its other joints have one: there ``∂(q ⊖ q_ref)/∂q`` is the identity except on that
    joint's diagonal block (Pinocchio's ``dDifference`` is block-diagonal per joint).
    ``None`` for any other robot."""
    model = robot.model
    wide = [j for j in range(1, model.njoints) if model.nvs[j] > 1]
    if len(wide) != 1:
        return None
    start = model.idx_vs[wide[0]]
    return slice(start, start + model.nvs[wide[0]])


def tangent_selection(robot: RobotModel, rows: slice | np.ndarray) -> FloatArray | None:
    """``I[rows]`` (read-only) when ``∂(q ⊖ q_ref)/∂q = I`` for ``robot`` (only one-DOF
    joints), else ``None`` (the Jacobian depends on ``q``)."""
    if not robot.flat_tangent:
        return None
    rows_of_identity = np.eye(robot.nv)[rows]
    rows_of_identity.setflags(write=False)
    return rows_of_identity


class JointLimits(Controller):
    """Joint-limit potential: push τ's joints out of a margin near their position limits.

    For each τ coordinate with position limits ``[l, u]`` and margin ``m = margin·(u − l)``,
    ``e = max(0, q − (u − m)) − max(0, (l + m) − q)`` (rad or m): zero inside the safe band,
    the depth into the margin outside it. ``J`` has a 1 where ``e ≠ 0`` and zero rows
    elsewhere, so the level constrains only the joints in a margin and leaves every other
    direction free for the levels below. ``φ = ½‖e‖²`` is continuously differentiable.
    Joints without position limits (continuous, floating base) are not rows.

    ``robot``: the robot; ``tau``: the joints guarded; ``margin``: the fraction of each
    joint's range kept free at both ends (< 0.5). ``gain`` (``k``, 1/s),
    ``damping_ratio`` (``ζ``), ``name``, ``convergence`` and ``tolerance`` (how deep into
    the margins counts as out of them, rad; default 10⁻³) are :class:`Controller`'s.
    """

    kind = "joint_limits"
    default_tolerance = 1e-3  # rad: how deep into the margins counts as out of them

    def __init__(
        self,
        robot: RobotModel,
        tau: str | Sequence[str] = "all",
        *,
        margin: float = 0.1,
        gain: float = 1.0,
        damping_ratio: float = 1.0,
        name: str | None = None,
        convergence: ConvergenceSettings | None = None,
        tolerance: float | None = None,
    ) -> None:
        super().__init__(robot, tau, gain=gain, damping_ratio=damping_ratio, name=name,
                         convergence=convergence, tolerance=tolerance)  # fmt: skip
        margin = positive(margin, "margin")
        if margin >= 0.5:
            raise InputError(f"margin is a fraction of each joint's range < 0.5, got {margin}")
        q_idx, v_idx = robot.bounded_coordinates()
        own = self.tau.mask[v_idx] > 0.0
        self._q_idx, self._v_idx = q_idx[own], v_idx[own]
        lower, upper = robot.lower[self._q_idx], robot.upper[self._q_idx]
        width = margin * (upper - lower)
        self.safe_lower, self.safe_upper = lower + width, upper - width
        self._selector = np.zeros((self._v_idx.size, robot.nv))
        self._selector[np.arange(self._v_idx.size), self._v_idx] = 1.0

    @property
    def sigma(self) -> Sigma:
        return Sigma(joints=self.tau.joints)

    def _error(self, state: ControlState) -> FloatArray:
        q = state.q[self._q_idx]
        return np.maximum(q - self.safe_upper, 0.0) - np.maximum(self.safe_lower - q, 0.0)

    def _jacobian(self, state: ControlState) -> FloatArray:
        q = state.q[self._q_idx]
        outside = (q > self.safe_upper) | (q < self.safe_lower)
        return self._selector * outside[:, None]

"""Frame pose controllers on SE(3): a frame's whole placement (position and orientation in
one error), in the world or relative to another frame of the robot.

Notation: ``T(q) ∈ SE(3)`` the frame's placement, ``T*`` the target, ``E = T*⁻¹ T`` the
remaining displacement and ``e = log₆(E) = (ρ, θ) ∈ ℝ⁶`` its twist coordinates (m, rad:
``T = T* exp(ê)``, linear part first as in Pinocchio). With ``V = J_loc(q) v`` the frame's
body velocity (its spatial velocity in its own frame), ``Ė = E V̂`` gives

    ė = Jlog₆(E) V,    J = Jlog₆(E) J_loc(q),    J_loc = diag(Rᵀ, Rᵀ) J_wa(q)

(``J_wa`` the world-aligned frame Jacobian). Per-axis weights ``w ∈ ℝ⁶`` (≥ 0, position
axes first) scale the rows by ``√w``, so the level minimises ``Σ_a w_a (J_a v − b_a)²``
and an axis of weight 0 is left free for the levels below (Gauss–Newton on
``½ Σ w_a e_a²``). ``expressed_in="local"`` keeps ``e`` in the target's axes (the frame's
own at the goal); ``"world"`` rotates it to world axes, ``e_w = diag(R*, R*) e`` (``R*``
constant, so ``J_w = diag(R*, R*) J``), which is where world-axis weights (free yaw, a
height only …) are meant. ``‖e_w‖ = ‖e‖``.
"""

from __future__ import annotations

import math
from abc import abstractmethod
from collections.abc import Sequence

import numpy as np
import pinocchio as pin
from numpy.typing import ArrayLike

from cbopt.cb.controllers.base import TargetController
from cbopt.cb.convergence import ConvergenceSettings
from cbopt.cb.resources import Sigma
from cbopt.cb.state import ControlState
from cbopt.checks import FloatArray, as_array, number
from cbopt.errors import InputError
from cbopt.model import RobotModel
from cbopt.world import as_pose

_FRAMES = ("local", "world")


def _axis_weights(value: ArrayLike, name: str) -> FloatArray:
    """A weight ``≥ 0`` per axis: a scalar for all three, or ``(3,)``."""
    arr = np.full(3, number(value, name)) if np.ndim(value) == 0 else as_array(value, name, (3,))
    if not (np.isfinite(arr).all() and (arr >= 0).all()):
        raise InputError(f"{name} must be finite and ≥ 0 per axis, got {value!r}")
    return arr


def _blockdiag(R: FloatArray, M: FloatArray) -> FloatArray:
    """``diag(R, R) M`` for ``M`` of 6 rows (a 6-vector or a 6 × n matrix)."""
    out = np.empty_like(M)
    np.matmul(R, M[:3], out=out[:3])
    np.matmul(R, M[3:], out=out[3:])
    return out


class _PoseController(TargetController):
    """The weighting, the frame choice and the residual shared by the SE(3) pose kinds
    (module docstring); subclasses give the displacement ``E`` and ``J_loc`` of the
    pose they control."""

    default_tolerance = 1e-3  # ‖(ρ, θ)‖ of the kept axes (m and rad together)

    def __init__(
        self,
        robot: RobotModel,
        frames: tuple[str, ...],
        target: object,
        tau: str | Sequence[str],
        *,
        position_weight: ArrayLike,
        orientation_weight: ArrayLike,
        expressed_in: str,
        gain: float,
        damping_ratio: float,
        name: str | None,
        convergence: ConvergenceSettings | None,
        tolerance: float | None,
    ) -> None:
        for frame in frames:
            robot.frame_id(frame)  # unknown frame → UnknownNameError now
        self.frames = frames
        if expressed_in not in _FRAMES:
            raise InputError(
                f"expressed_in must be one of {', '.join(map(repr, _FRAMES))}, got {expressed_in!r}"
            )
        self.expressed_in = expressed_in
        position = _axis_weights(position_weight, "position_weight")
        orientation = _axis_weights(orientation_weight, "orientation_weight")
        weights = np.concatenate([position, orientation])
        if not (weights > 0).any():
            raise InputError("a pose controller needs at least one axis of weight > 0")
        self.weights = weights
        """The per-axis weights ``w`` ``(6,)``, position axes first."""
        self._kept = np.flatnonzero(weights > 0)
        self._scale = np.sqrt(weights[self._kept])
        self._unit = bool((weights == 1.0).all())  # every axis at weight 1: rows as they are
        self._target_inverse = pin.SE3.Identity()
        super().__init__(robot, tau, gain=gain, damping_ratio=damping_ratio, name=name,
                         convergence=convergence, tolerance=tolerance)  # fmt: skip
        self.target = target
        self._require_moves(frames)

    @property
    def sigma(self) -> Sigma:
        return Sigma(frames=self.frames)

    def _check_target(self, value: object) -> FloatArray:
        pose = as_pose(value, f"{self.name} target")
        self._target_inverse = pose.inverse()
        return pose.homogeneous  # a new array

    def target_pose(self) -> pin.SE3:
        """The target as a ``pinocchio.SE3``."""
        return pin.SE3(self._required_target())

    @abstractmethod
    def _placement(self, state: ControlState) -> pin.SE3:
        """``T(q)``: the pose that the target is compared with."""

    @abstractmethod
    def _local_jacobian(self, state: ControlState, placement: pin.SE3) -> FloatArray:
        """``J_loc``: body velocity of that pose per joint velocity, ``(6, nv)``."""

    def _twist(self, state: ControlState) -> tuple[FloatArray, FloatArray, FloatArray]:
        """``(e, Jlog₆(E), J_loc)`` over all six axes, in the chosen frame, once a tick."""
        self._required_target()
        T = self._placement(state)
        E = self._target_inverse * T
        e, Jlog = pin.log6(E).vector, pin.Jlog6(E)
        if self.expressed_in == "world":
            R = self._target_inverse.rotation.T
            e, Jlog = _blockdiag(R, e), _blockdiag(R, Jlog)
        return e, Jlog, self._local_jacobian(state, T)

    def _parts(self, state: ControlState) -> tuple[FloatArray, FloatArray, FloatArray]:
        return self._once(state, self._twist)

    def _error(self, state: ControlState) -> FloatArray:
        e = self._parts(state)[0]
        return e if self._unit else self._scale * e[self._kept]

    def _jacobian(self, state: ControlState) -> FloatArray:
        _, Jlog, J_loc = self._parts(state)
        if self._unit:
            return Jlog @ J_loc
        return self._scale[:, None] * (Jlog[self._kept] @ J_loc)

    def residual_of(self, error: FloatArray) -> float:
        """``‖e‖`` of the kept axes, unweighted (m and rad together)."""
        unweighted = error if self._unit else error / self._scale
        return math.sqrt(unweighted @ unweighted)

    def displacement(self, sensors: object) -> tuple[float, float]:
        """``(‖p − p*‖, ‖log₃(R*ᵀR)‖)`` — the distance (m) and angle (rad) from the target
        (all axes, whatever the weights)."""
        E = self._target_inverse * self._placement(self.state(sensors))
        return float(np.linalg.norm(E.translation)), float(np.linalg.norm(pin.log3(E.rotation)))


class FramePose(_PoseController):
    """Bring a frame to a world placement ``T*`` (``target``: a ``pinocchio.SE3``, a 4×4
    homogeneous matrix, or a position ``(3,)`` with the identity rotation): position and
    orientation in one error ``e = log₆(T*⁻¹ T(q))`` (module docstring), with
    ``J_loc = diag(Rᵀ, Rᵀ) J_wa`` and, at the acceleration level, the drift
    ``Jlog₆(E) A₀`` with ``A₀`` the frame's body acceleration at ``a = 0`` (the derivative
    of ``Jlog₆`` itself is neglected, as for :class:`FrameOrientation`).

    ``robot``: the robot; ``frame``: the frame's name; ``target``: as above (``None``:
    undefined until set); ``tau``: the joints that move it. ``position_weight`` and
    ``orientation_weight``: the weights ``w`` of the three position and the three rotation
    axes (a scalar or ``(3,)`` each, ≥ 0; 0 frees an axis); ``expressed_in``: ``"local"``
    (the target's axes) or ``"world"`` (the axes the weights refer to). ``gain`` (``k``,
    1/s), ``damping_ratio`` (``ζ``), ``name``, ``convergence`` and ``tolerance`` (on the
    unweighted ‖e‖ of the weighted axes, m and rad; default 10⁻³) are
    :class:`Controller`'s. :meth:`displacement` gives the distance and the angle apart.
    """

    kind = "pose"

    def __init__(
        self,
        robot: RobotModel,
        frame: str,
        target: pin.SE3 | ArrayLike | None = None,
        tau: str | Sequence[str] = "all",
        *,
        position_weight: ArrayLike = 1.0,
        orientation_weight: ArrayLike = 1.0,
        expressed_in: str = "local",
        gain: float = 1.0,
        damping_ratio: float = 1.0,
        name: str | None = None,
        convergence: ConvergenceSettings | None = None,
        tolerance: float | None = None,
    ) -> None:
        self.frame = frame
        super().__init__(robot, (frame,), target, tau, position_weight=position_weight,
                         orientation_weight=orientation_weight, expressed_in=expressed_in,
                         gain=gain, damping_ratio=damping_ratio, name=name,
                         convergence=convergence, tolerance=tolerance)  # fmt: skip

    def _placement(self, state: ControlState) -> pin.SE3:
        return state.kinematics.placement(self.frame)

    def _local_jacobian(self, state: ControlState, placement: pin.SE3) -> FloatArray:
        return state.kinematics.local_jacobian(self.frame)

    def _drift(self, state: ControlState) -> FloatArray:
        """``Jlog₆(E) A₀``: the classical world-aligned drift ``(a_c, α)`` of the frame
        turned into its body acceleration, ``A₀ = (Rᵀa_c − ω_l × v_l, Rᵀα)``."""
        _, Jlog, J_loc = self._parts(state)
        Rt = state.kinematics.placement(self.frame).rotation.T
        classical = state.kinematics.drift(self.frame)
        body = J_loc @ state.v
        linear = Rt @ classical[:3] - np.cross(body[3:], body[:3])
        return self._scale * (Jlog[self._kept] @ np.concatenate((linear, Rt @ classical[3:])))


class RelativeFramePose(_PoseController):
    """Hold ``frame``'s placement relative to ``reference_frame`` (both of the robot) at
    ``T*`` (``target``, as :class:`FramePose`'s but in the reference frame): the error of
    the module docstring with ``T = T_ref⁻¹ T_frame``, whose body velocity is
    ``V = J_loc,frame v − Ad(T⁻¹) J_loc,ref v`` — two hands keeping a box between them,
    a tool held in front of a camera. Velocity level only (its drift is not modelled, so
    the acceleration level raises :class:`~cbopt.errors.InputError`).

    ``robot``: the robot; ``frame``, ``reference_frame``: the two frames' names;
    ``target``: the pose of ``frame`` in ``reference_frame`` (``None``: undefined until
    set); ``tau``: the joints that may move either. ``position_weight``,
    ``orientation_weight``, ``expressed_in`` (``"world"`` here means the reference frame's
    axes rotated by ``R*``, as for :class:`FramePose` with the reference frame as the
    world), ``gain``, ``damping_ratio``, ``name``, ``convergence`` and ``tolerance`` are
    :class:`FramePose`'s.
    """

    kind = "relative_pose"

    def __init__(
        self,
        robot: RobotModel,
        frame: str,
        reference_frame: str,
        target: pin.SE3 | ArrayLike | None = None,
        tau: str | Sequence[str] = "all",
        *,
        position_weight: ArrayLike = 1.0,
        orientation_weight: ArrayLike = 1.0,
        expressed_in: str = "local",
        gain: float = 1.0,
        damping_ratio: float = 1.0,
        name: str | None = None,
        convergence: ConvergenceSettings | None = None,
        tolerance: float | None = None,
    ) -> None:
        if frame == reference_frame:
            raise InputError(f"a relative pose needs two frames, got {frame!r} twice")
        self.frame, self.reference_frame = frame, reference_frame
        super().__init__(robot, (frame, reference_frame), target, tau,
                         position_weight=position_weight,
                         orientation_weight=orientation_weight, expressed_in=expressed_in,
                         gain=gain, damping_ratio=damping_ratio, name=name,
                         convergence=convergence, tolerance=tolerance)  # fmt: skip

    def _placement(self, state: ControlState) -> pin.SE3:
        k = state.kinematics
        return k.placement(self.reference_frame).actInv(k.placement(self.frame))

    def _local_jacobian(self, state: ControlState, placement: pin.SE3) -> FloatArray:
        k = state.kinematics
        J_ref = k.local_jacobian(self.reference_frame)
        return k.local_jacobian(self.frame) - placement.inverse().action @ J_ref

    def _drift(self, state: ControlState) -> FloatArray:
        raise InputError(f"{self.name} is a velocity-level task (its drift is not modelled)")

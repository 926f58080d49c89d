"""Frame position and frame orientation controllers (σ = one frame's placement)."""

from __future__ import annotations

from collections.abc import Sequence

import pinocchio as pin
from numpy.typing import ArrayLike

from cbopt.cb.controllers.base import TargetController, axes_indices
from cbopt.cb.convergence import ConvergenceSettings
from cbopt.cb.resources import Sigma
from cbopt.cb.state import ControlState
from cbopt.checks import FloatArray, as_array, as_vector, rotation_defects
from cbopt.errors import InputError
from cbopt.model import RobotModel


class _FrameController(TargetController):
    """A controller of one frame's placement (σ = that frame)."""

    def __init__(
        self,
        robot: RobotModel,
        frame: str,
        target: object,
        tau: str | Sequence[str],
        *,
        gain: float = 1.0,
        damping_ratio: float = 1.0,
        name: str | None = None,
        convergence: ConvergenceSettings | None = None,
        tolerance: float | None = None,
    ) -> None:
        robot.frame_id(frame)  # unknown frame → UnknownNameError now, not at the first tick
        self.frame = frame
        super().__init__(robot, tau, gain=gain, damping_ratio=damping_ratio, name=name,
                         convergence=convergence, tolerance=tolerance)  # fmt: skip
        self.target = target
        self._require_moves((frame,))

    @property
    def sigma(self) -> Sigma:
        return Sigma(frames=(self.frame,))

    def _target_at(self, state: ControlState) -> FloatArray:
        """The target at this tick: the fixed one (a tracking controller reads its
        reference instead, :mod:`cbopt.cb.controllers.frame_tracking`)."""
        return self._required_target()


class FramePosition(_FrameController):
    """Bring a frame's origin to a world position (``target``, m, shape ``(3,)``).

    ``e = p(q)[axes] − p*[axes]`` (m), ``J = J_lin(q)[axes]`` (world-aligned linear rows
    of the frame Jacobian), drift ``J̇ v`` = the frame's classical linear acceleration at
    ``a = 0``. Without a target the controller is undefined (predicate ``−``).

    ``robot``: the robot; ``frame``: the frame's name; ``tau``: the joints that move it (a
    group, a joint or a list); ``axes``: the rows of ``e`` kept (a subset of ``"xyz"``).
    ``gain`` (``k``, 1/s), ``damping_ratio`` (``ζ``), ``name``, ``convergence`` and
    ``tolerance`` (on the residual ``‖e‖``, m; default 1 cm) are :class:`Controller`'s.
    """

    kind = "position"
    default_tolerance = 1e-2  # m

    def __init__(
        self,
        robot: RobotModel,
        frame: str,
        target: ArrayLike | None = None,
        tau: str | Sequence[str] = "all",
        *,
        axes: str = "xyz",
        gain: float = 1.0,
        damping_ratio: float = 1.0,
        name: str | None = None,
        convergence: ConvergenceSettings | None = None,
        tolerance: float | None = None,
    ) -> None:
        self._axes = axes_indices(axes)
        super().__init__(robot, frame, target, tau, gain=gain, damping_ratio=damping_ratio,
                         name=name, convergence=convergence, tolerance=tolerance)  # fmt: skip

    def _check_target(self, value: object) -> FloatArray:
        return as_vector(value, f"{self.name} target", 3).copy()  # type: ignore[arg-type]  # as_vector checks it

    def _error(self, state: ControlState) -> FloatArray:
        return (state.kinematics.position(self.frame) - self._target_at(state))[self._axes]

    def _jacobian(self, state: ControlState) -> FloatArray:
        return state.kinematics.jacobian(self.frame)[self._axes]

    def _drift(self, state: ControlState) -> FloatArray:
        return state.kinematics.drift(self.frame)[self._axes]


class FrameOrientation(_FrameController):
    """Bring a frame's orientation to a world rotation ``R*`` (``target``: a rotation
    matrix or a ``pinocchio.SE3``), or only some components of it (``axes``).

    In the target frame (``expressed_in="target"``, the default):
    ``e = log₃(E)``, ``E = R*ᵀ R(q)`` (rad, the rotation vector from target to frame, in
    the target frame), ``J = Jlog₃(E) Rᵀ J_ang(q)`` — from ``R ← exp(ω̂ dt) R`` with ``ω``
    world-aligned — and drift ``Jlog₃(E) Rᵀ (J̇ v)_ang`` (the time derivative of ``Jlog₃``
    itself is neglected: it is second order in the error rate and vanishes at the target).

    In the world frame (``expressed_in="world"``): ``R = R* exp(ê)`` gives
    ``R R*ᵀ = exp((R* e)^)``, so ``e_w = R* log₃(E) = log₃(R R*ᵀ)`` is the same rotation
    vector with world components; ``R*`` is constant, so ``J_w = R* Jlog₃(E) Rᵀ J_ang(q)``
    and the drift is ``R*`` times the one above. ``‖e_w‖ = ‖e‖``.

    ``axes`` keeps those rows of the chosen ``e`` (a subset of ``"xyz"``, as
    :class:`FramePosition`'s ``axes``): ``axes="y", expressed_in="world"`` holds only the
    rotation about the world y axis (e.g. a hand's turn about a grasp line along y) and
    leaves the other two rotations free for the levels below. The residual is the norm of
    the kept rows.

    ``robot``, ``frame``, ``tau``: as for :class:`FramePosition`. ``gain`` (``k``, 1/s),
    ``damping_ratio`` (``ζ``), ``name``, ``convergence`` and ``tolerance`` (rad, default
    0.02) are :class:`Controller`'s.
    """

    kind = "orientation"
    default_tolerance = 2e-2  # rad
    FRAMES = ("target", "world")

    def __init__(
        self,
        robot: RobotModel,
        frame: str,
        target: ArrayLike | pin.SE3 | None = None,
        tau: str | Sequence[str] = "all",
        *,
        axes: str = "xyz",
        expressed_in: str = "target",
        gain: float = 1.0,
        damping_ratio: float = 1.0,
        name: str | None = None,
        convergence: ConvergenceSettings | None = None,
        tolerance: float | None = None,
    ) -> None:
        self._axes = axes_indices(axes)
        if expressed_in not in self.FRAMES:
            raise InputError(
                f"expressed_in must be one of {', '.join(map(repr, self.FRAMES))}, "
                f"got {expressed_in!r}"
            )
        self.axes, self.expressed_in = axes, expressed_in
        super().__init__(robot, frame, target, tau, gain=gain, damping_ratio=damping_ratio,
                         name=name, convergence=convergence, tolerance=tolerance)  # fmt: skip

    def _check_target(self, value: object) -> FloatArray:
        R = value.rotation if isinstance(value, pin.SE3) else value
        R = as_array(R, f"{self.name} target", (3, 3))  # type: ignore[arg-type]  # as_array checks it
        diagonal, off, determinant = rotation_defects(R)  # np.allclose's bounds, on floats:
        if not (diagonal <= 1.1e-5 and off <= 1e-6 and determinant > 0):  # 1e-6 + 1e-5 |I_ij|
            raise InputError(f"{self.name} target must be a rotation matrix (RᵀR = I)")
        return R

    def _relative(self, state: ControlState) -> tuple[FloatArray, FloatArray]:
        """``(e, M)`` over all three axes: the error and the map ``M`` from the frame's
        world angular velocity to ``ė`` (``Jlog₃(E) Rᵀ``, times ``R*`` in the world
        frame), once per tick."""
        R = state.kinematics.rotation(self.frame)
        target = self._target_at(state)
        E = target.T @ R
        e, M = pin.log3(E), pin.Jlog3(E) @ R.T
        if self.expressed_in == "world":
            e, M = target @ e, target @ M
        return e, M

    def _error(self, state: ControlState) -> FloatArray:
        return self._once(state, self._relative)[0][self._axes]

    def _map(self, state: ControlState) -> FloatArray:
        return self._once(state, self._relative)[1][self._axes]

    def _jacobian(self, state: ControlState) -> FloatArray:
        return self._map(state) @ state.kinematics.jacobian(self.frame)[3:]

    def _drift(self, state: ControlState) -> FloatArray:
        return self._map(state) @ state.kinematics.drift(self.frame)[3:]

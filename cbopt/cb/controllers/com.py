"""Centre-of-mass controller (σ = the centre of mass)."""

from __future__ import annotations

from collections.abc import Sequence

from numpy.typing import ArrayLike

from cbopt.cb.controllers.base import TargetController, axes_indices
from cbopt.cb.convergence import ConvergenceSettings
from cbopt.cb.resources import Sigma
from cbopt.cb.state import ControlState
from cbopt.checks import FloatArray, as_vector
from cbopt.model import RobotModel


class CenterOfMass(TargetController):
    """Bring the whole robot's centre of mass to a world position (``target``, m, ``(3,)``).

    ``e = c(q)[axes] − c*[axes]`` (m), ``J = J_c(q)[axes]``, drift ``J̇_c v`` (the centre of
    mass acceleration at ``a = 0``). ``axes="xy"`` keeps it over a support point only.

    ``robot``: the robot; ``tau``: the joints that move it. ``gain`` (``k``, 1/s),
    ``damping_ratio`` (``ζ``), ``name``, ``convergence`` and ``tolerance`` (m, default 1 cm)
    are :class:`Controller`'s.
    """

    kind = "com"
    default_tolerance = 1e-2  # m

    def __init__(
        self,
        robot: RobotModel,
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
        super().__init__(robot, tau, gain=gain, damping_ratio=damping_ratio, name=name,
                         convergence=convergence, tolerance=tolerance)  # fmt: skip
        self.target = target
        self._require_moves(())

    @property
    def sigma(self) -> Sigma:
        return Sigma(com=True)

    def _default_name(self) -> str:
        return f"com({self.tau.name})"

    def _check_target(self, value: object) -> FloatArray:
        return as_vector(value, f"{self.name} target", 3).copy()  # type: ignore[arg-type]  # as_vector checks it

    def _error(self, state: ControlState) -> FloatArray:
        return (state.kinematics.com() - self._required_target())[self._axes]

    def _jacobian(self, state: ControlState) -> FloatArray:
        return state.kinematics.com_jacobian()[self._axes]

    def _drift(self, state: ControlState) -> FloatArray:
        return state.kinematics.com_drift()[self._axes]

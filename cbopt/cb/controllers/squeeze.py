"""Two-hand squeeze: drive the contact force between two hands to a target.

σ = both hands' placements and contact forces; τ = typically both arms.

Let ``d = (p_R − p_L)/‖p_R − p_L‖`` be the squeeze direction (left hand to right hand) and
``s = ½ (f_R·d − f_L·d)`` the measured squeeze force (N): an object held between the hands
pushes the right hand along ``+d`` and the left along ``−d``. The controller is an
admittance: it closes the hands along ``d`` in proportion to the force error,

    e = c (s − s*)   (m),     c = compliance (m/N),

and models the contact as a spring around the current state, ``s(q) ≈ s − (sep(q) − sep)/c``
with ``sep = ‖p_R − p_L‖``, so ``J = ∂e/∂q = −∂sep/∂q = −dᵀ(J_R − J_L)`` (linear rows):
too little force (``e < 0``) commands the hands together at ``k·|e|``, too much apart.
The other directions of the hands stay free for the levels below (lift, carry …).
Drift: ``−(ḋᵀΔṗ + dᵀ(J̇_R v − J̇_L v))`` with ``Δṗ = (J_R − J_L) v`` and
``ḋᵀΔṗ = (‖Δṗ‖² − (dᵀΔṗ)²)/sep``. Links missing from the contact forces read zero.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from cbopt.cb.controllers.base import Controller
from cbopt.cb.convergence import ConvergenceSettings
from cbopt.cb.resources import Sigma
from cbopt.cb.state import ControlState
from cbopt.checks import FloatArray, positive
from cbopt.errors import InputError
from cbopt.model import RobotModel


class Squeeze(Controller):
    """Contact force on both hands towards ``force`` newtons (see the module docstring).

    Parameters
    ----------
    force
        Target squeeze force ``s*`` (N, > 0).
    hands
        ``(left, right)`` frame names; their contact forces are read under the same names
        unless ``force_links`` says otherwise.
    compliance
        ``c``, metres of closing per newton of force error (the admittance of the law).
    robot, tau
        The robot, and the joints that close the hands.
    gain, damping_ratio, name, convergence, tolerance
        :class:`Controller`'s: ``k`` (1/s), ``ζ``, a name, the predicate's settings and
        the goal tolerance on the residual.

    The residual is the force error ``|s − s*|`` (N); the tolerance defaults to 10 % of
    ``force``.
    """

    kind = "squeeze"

    def __init__(
        self,
        robot: RobotModel,
        force: float,
        hands: tuple[str, str] = ("left_hand", "right_hand"),
        tau: str | Sequence[str] = "all",
        *,
        force_links: tuple[str, str] | None = None,
        compliance: float = 1e-3,
        gain: float = 1.0,
        damping_ratio: float = 1.0,
        name: str | None = None,
        convergence: ConvergenceSettings | None = None,
        tolerance: float | None = None,
    ) -> None:
        if len(hands) != 2 or hands[0] == hands[1]:
            raise InputError(f"hands must be two different frames, got {hands!r}")
        for frame in hands:
            robot.frame_id(frame)
        self.hands = tuple(hands)
        self.force_links = tuple(force_links or hands)
        if len(self.force_links) != 2:
            raise InputError(f"force_links must name two links, got {force_links!r}")
        self.force = positive(force, "force")
        self.compliance = positive(compliance, "compliance")
        tolerance = 0.1 * self.force if tolerance is None else tolerance
        super().__init__(robot, tau, gain=gain, damping_ratio=damping_ratio, name=name,
                         convergence=convergence, tolerance=tolerance)  # fmt: skip
        self._require_moves(self.hands)

    @property
    def sigma(self) -> Sigma:
        return Sigma(frames=self.hands, forces=self.force_links)

    def _geometry(self, state: ControlState) -> tuple[FloatArray, float]:
        """``(d, sep)``, once per tick."""
        return self._once(state, self._measure)

    def _measure(self, state: ControlState) -> tuple[FloatArray, float]:
        kin = state.kinematics
        gap = kin.position(self.hands[1]) - kin.position(self.hands[0])
        sep = float(np.linalg.norm(gap))
        if sep < 1e-9:
            raise InputError(f"{self.name}: the two hands coincide, no squeeze direction")
        return gap / sep, sep

    def squeeze_force(self, sensors: object) -> float:
        """The measured squeeze ``s = ½ (f_R − f_L)·d`` (N)."""
        state = self.state(sensors)
        return self._squeeze(state, self._geometry(state)[0])

    def _squeeze(self, state: ControlState, d: FloatArray) -> float:
        left, right = (state.force(link) for link in self.force_links)
        return 0.5 * float((right - left) @ d)

    def residual_of(self, error: FloatArray) -> float:
        """The force error ``|s − s*|`` (N) of ``e = c (s − s*)``."""
        return float(np.abs(error).max()) / self.compliance

    def _error(self, state: ControlState) -> FloatArray:
        d, _ = self._geometry(state)
        return np.array([self.compliance * (self._squeeze(state, d) - self.force)])

    def _relative_jacobian(self, state: ControlState) -> FloatArray:
        kin = state.kinematics
        return kin.jacobian(self.hands[1])[:3] - kin.jacobian(self.hands[0])[:3]

    def _jacobian(self, state: ControlState) -> FloatArray:
        d, _ = self._geometry(state)
        return -(d @ self._relative_jacobian(state))[None, :]

    def _drift(self, state: ControlState) -> FloatArray:
        d, sep = self._geometry(state)
        kin = state.kinematics
        rel_velocity = self._relative_jacobian(state) @ state.v
        along = float(d @ rel_velocity)
        turning = (float(rel_velocity @ rel_velocity) - along * along) / sep
        rel_drift = kin.drift(self.hands[1])[:3] - kin.drift(self.hands[0])[:3]
        return np.array([-(turning + float(d @ rel_drift))])

"""Frame pose tracking: a frame's position and orientation follow time-indexed references
(σ = one frame's placement and the reference; a Cartesian DMP's online run, say).

A reference is a callable of time: ``t ↦ (p*, v*, a*)`` for the position (m, m/s, m/s²,
world frame) and ``t ↦ (R*, ω*, ω̇*)`` for the orientation (a rotation matrix and the
world-frame angular velocity and acceleration). The errors are those of
:class:`~cbopt.cb.FramePosition` and :class:`~cbopt.cb.FrameOrientation` with the target
read from the reference at the tick's time, and the reference's own motion enters the law
as ``∂e/∂t`` (:mod:`cbopt.cb.controllers.base`), so the frame is led, not chased:

- position: ``e = p − p*``, ``∂e/∂t = −v*``, ``∂²e/∂t² = −a*``;
- orientation, in the target frame: ``E = R*ᵀ R``, ``e = log₃(E)``; with ``Ṙ* = ω̂* R*``,
  ``Ė = E (Rᵀ(ω − ω*))^`` so ``ė = Jlog₃(E) Rᵀ (ω − ω*) = M (ω − ω*)``:
  ``∂e/∂t = −M ω*`` and ``∂²e/∂t² = −M ω̇*`` (``Ṁ`` neglected, as the fixed target's
  drift neglects it); in the world frame ``e_w = R* e``, ``∂e_w/∂t = ω* × e_w − R* M ω*``.

Both converge (predicate 1) only once their reference has stopped (slower than
``settle_speed``, m/s or rad/s).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import TYPE_CHECKING, Any

import numpy as np

from cbopt.cb.controllers.frame import FrameOrientation, FramePosition
from cbopt.cb.convergence import ConvergenceSettings
from cbopt.cb.state import ControlState
from cbopt.checks import FloatArray, as_vector, positive
from cbopt.errors import InputError
from cbopt.model import RobotModel

PoseReference = Callable[[float], Sequence[Any]]
"""``t ↦ (p*, v*, a*)`` or ``t ↦ (R*, ω*, ω̇*)`` (module docstring)."""


class _Tracking:
    """What both trackers share: the reference callable, read once per tick."""

    follows_reference = True
    name: str
    _axes: slice | np.ndarray
    _pose_reference: PoseReference | None = None  # set before the base class checks τ
    _sample_memo: tuple[ControlState, tuple[FloatArray, ...]] | None = None

    if TYPE_CHECKING:  # provided by the controller class each tracker derives from

        def _restart(self) -> None: ...

        def _checked(self, sample: Sequence[Any]) -> tuple[FloatArray, ...]: ...

    def _init_reference(self, reference: PoseReference | None, settle_speed: float) -> None:
        self.settle_speed = positive(settle_speed, "settle_speed")
        self.reference = reference

    @property
    def reference(self) -> PoseReference | None:
        """The reference callable (``None``: undefined, predicate ``−``)."""
        return self._pose_reference

    @reference.setter
    def reference(self, value: PoseReference | None) -> None:
        if value is not None and not callable(value):
            raise InputError(f"{self.name}: a reference is a callable of time, got {value!r}")
        self._pose_reference = value
        self._sample_memo = None
        self._restart()

    def has_reference(self) -> bool:
        return self._pose_reference is not None

    def _sample(self, state: ControlState) -> tuple[FloatArray, ...]:
        """The reference at the state's time, read once per tick."""
        memo = self._sample_memo
        if memo is not None and memo[0] is state:
            return memo[1]
        if self._pose_reference is None:
            raise InputError(f"{self.name} has no reference: set its reference first")
        sample = tuple(self._pose_reference(state.t))
        if len(sample) != 3:
            raise InputError(f"{self.name}: the reference must return three values, got "
                             f"{len(sample)}")  # fmt: skip
        checked = self._checked(sample)
        self._sample_memo = (state, checked)
        return checked

    def _target_at(self, state: ControlState) -> FloatArray:
        return self._sample(state)[0]

    def _settled(self, state: ControlState) -> bool:
        return float(np.linalg.norm(self._sample(state)[1])) <= self.settle_speed


class FramePositionTracking(_Tracking, FramePosition):
    """A frame's origin follows ``reference`` ``t ↦ (p*, v*, a*)`` (module docstring).

    ``robot``, ``frame``, ``tau``, ``axes``, ``gain``, ``damping_ratio``, ``name``,
    ``convergence`` and ``tolerance`` as :class:`~cbopt.cb.FramePosition`'s;
    ``settle_speed`` (m/s): the reference speed below which it counts as stopped.
    """

    kind = "position tracking"

    def __init__(
        self,
        robot: RobotModel,
        frame: str,
        reference: PoseReference | None = None,
        tau: str | Sequence[str] = "all",
        *,
        axes: str = "xyz",
        settle_speed: float = 1e-6,
        gain: float = 1.0,
        damping_ratio: float = 1.0,
        name: str | None = None,
        convergence: ConvergenceSettings | None = None,
        tolerance: float | None = None,
    ) -> None:
        super().__init__(robot, frame, None, tau, axes=axes, gain=gain,
                         damping_ratio=damping_ratio, name=name, convergence=convergence,
                         tolerance=tolerance)  # fmt: skip
        self._init_reference(reference, settle_speed)

    def _checked(self, sample: Sequence[Any]) -> tuple[FloatArray, ...]:
        return tuple(as_vector(value, f"{self.name} reference {name}", 3)
                     for value, name in zip(sample, ("p", "v", "a"), strict=True))  # fmt: skip

    def _time_derivatives(self, state: ControlState) -> tuple[FloatArray, FloatArray]:
        _, v, a = self._sample(state)
        return -v[self._axes], -a[self._axes]


class FrameOrientationTracking(_Tracking, FrameOrientation):
    """A frame's orientation follows ``reference`` ``t ↦ (R*, ω*, ω̇*)`` (module
    docstring).

    ``robot``, ``frame``, ``tau``, ``axes``, ``expressed_in``, ``gain``,
    ``damping_ratio``, ``name``, ``convergence`` and ``tolerance`` as
    :class:`~cbopt.cb.FrameOrientation`'s; ``settle_speed`` (rad/s): the reference's
    angular speed below which it counts as stopped.
    """

    kind = "orientation tracking"

    def __init__(
        self,
        robot: RobotModel,
        frame: str,
        reference: PoseReference | None = None,
        tau: str | Sequence[str] = "all",
        *,
        axes: str = "xyz",
        expressed_in: str = "target",
        settle_speed: float = 1e-6,
        gain: float = 1.0,
        damping_ratio: float = 1.0,
        name: str | None = None,
        convergence: ConvergenceSettings | None = None,
        tolerance: float | None = None,
    ) -> None:
        super().__init__(robot, frame, None, tau, axes=axes, expressed_in=expressed_in,
                         gain=gain, damping_ratio=damping_ratio, name=name,
                         convergence=convergence, tolerance=tolerance)  # fmt: skip
        self._init_reference(reference, settle_speed)

    def _checked(self, sample: Sequence[Any]) -> tuple[FloatArray, ...]:
        return (self._check_target(sample[0]),
                as_vector(sample[1], f"{self.name} reference ω", 3),
                as_vector(sample[2], f"{self.name} reference ω̇", 3))  # fmt: skip

    def _time_derivatives(self, state: ControlState) -> tuple[FloatArray, FloatArray]:
        e, M = self._once(state, self._relative)
        _, omega, omega_dot = self._sample(state)
        rate = -M @ omega
        if self.expressed_in == "world":
            rate += np.cross(omega, e)
        return rate[self._axes], (-M @ omega_dot)[self._axes]

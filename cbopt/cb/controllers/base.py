"""The abstract Control Basis controller: a potential over σ, descended through τ.

Notation (per controller, at one tick): ``e(q, t) ∈ ℝᵐ`` is the error, the potential is
``φ = ½ ‖e‖²``, and ``J = ∂e/∂q ∈ ℝ^{m×nv}`` (tangent-space derivative, so
``ė = J v + ∂e/∂t``), with the columns outside τ set to zero: a controller never drives a
joint it does not own. Subclasses implement only ``e``, ``J`` and, where they are not
zero, the drift ``J̇ v`` and the reference's time derivatives; this base class turns them
into one level of the hierarchical QP (as pink's ``Task`` turns them into an objective):

- velocity level (unit of ``gain``: 1/s): ``J v = −k e − ∂e/∂t`` — first-order descent
  ``ė = −k e``, so ``φ`` decays as ``e^{−2kt}``;
- acceleration level: ``J a = −k² e − 2ζk (J v + ∂e/∂t) − J̇ v − ∂²e/∂t²`` — the
  critically damped (``ζ = 1``) second-order law ``ë = −k² e − 2ζk ė``.

The gradient of the potential is ``∂φ/∂q = Jᵀ e``; the velocity law is its Gauss–Newton
descent.

A controller is a description — its potential, error and Jacobian, its resources, its
gains — and holds no run state: the convergence predicate (:mod:`cbopt.cb.convergence`)
of a running controller belongs to the run that drives it (the
:class:`~cbopt.cb.HierarchicalQP`, which a program restarts at every step), so one
controller object can sit in several composites, or in several runs at once.
:meth:`Controller.convergence_sample` is what one tick tells such a predicate.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from collections.abc import Callable, Sequence
from typing import TYPE_CHECKING, Any, ClassVar, NamedTuple

import numpy as np

from cbopt.cb.convergence import ConvergenceSettings
from cbopt.cb.resources import Sigma, Tau
from cbopt.cb.state import ControlState
from cbopt.checks import FloatArray, positive
from cbopt.errors import InputError
from cbopt.fields import documented
from cbopt.model import RobotModel

if TYPE_CHECKING:
    from cbopt.cb.composite import Composite


@documented
class TaskRows(NamedTuple):
    """One controller's rows of an HQP level: ``A x = b``, and the error they came from."""

    A: FloatArray
    """``J`` with the columns outside τ zeroed, shape ``(m, nv)``."""
    b: FloatArray
    """Desired ``J v`` (velocity level) or ``J a`` (acceleration level), shape ``(m,)``."""
    error: FloatArray
    """``e`` at this tick, shape ``(m,)``."""
    error_rate_offset: FloatArray | None
    """``∂e/∂t`` (the reference's own motion; ``None`` for a fixed target)."""


_AXES = {"x": 0, "y": 1, "z": 2}


def selector(indices: object) -> slice | np.ndarray:
    """Row indices as a ``slice`` when they are consecutive (a view, no copy, when
    indexing), else as an index array."""
    idx = np.asarray(indices, dtype=int)
    if idx.size and np.array_equal(idx, np.arange(idx[0], idx[0] + idx.size)):
        return slice(int(idx[0]), int(idx[0]) + idx.size)
    return idx


def axes_indices(axes: str) -> slice | np.ndarray:
    """Selector of a subset of ``"xyz"`` (in that order, each at most once)."""
    if not axes or any(a not in _AXES for a in axes) or len(set(axes)) != len(axes):
        raise InputError(f"axes must be a non-empty subset of 'xyz', got {axes!r}")
    return selector(sorted(_AXES[a] for a in axes))


class Controller(ABC):
    """A primitive controller φ_σ^τ (see the module docstring for the math).

    Parameters
    ----------
    robot
        The robot whose sensors it reads and joints it drives.
    tau
        Output resources: a joint group of ``robot``, a joint, or a list of them.
    gain
        Convergence rate ``k`` in 1/s.
    damping_ratio
        ``ζ`` of the acceleration-level law (1 = critical damping).
    name
        Name in messages and in a composite's text; defaults to ``kind(frame…)``.
    convergence
        Settings of the convergence predicate a run keeps for it (:attr:`convergence`).
    tolerance
        Goal tolerance on the residual (:meth:`residual`, in the task's units: m, rad,
        N …); a controller is *reached* when its residual is within it. Convergence (the
        predicate's 1) says the controller stopped asking for motion — at its goal, or
        at the closest point the limits and the levels above let it come to; reached
        says it is at its goal. Defaults to the kind's :attr:`default_tolerance`.
    """

    kind: ClassVar[str]
    """Short name of the controller kind (``"position"``, ``"posture"`` …)."""
    follows_reference: ClassVar[bool] = False
    """Whether the error moves on its own (``∂e/∂t ≠ 0``: a time-indexed reference)."""
    default_tolerance: ClassVar[float] = 1e-2
    """The goal tolerance when none is given (the residual's units)."""

    def __init__(
        self,
        robot: RobotModel,
        tau: str | Sequence[str] | Tau = "all",
        *,
        gain: float = 1.0,
        damping_ratio: float = 1.0,
        name: str | None = None,
        convergence: ConvergenceSettings | None = None,
        tolerance: float | None = None,
    ) -> None:
        if not isinstance(robot, RobotModel):
            raise InputError(f"robot must be a RobotModel, got {type(robot).__name__}")
        self.robot = robot
        self.tau = Tau.of(robot, tau)
        self.gain = positive(gain, "gain")
        self.damping_ratio = positive(damping_ratio, "damping_ratio", allow_zero=True)
        self.name = name or self._default_name()
        if convergence is not None and not isinstance(convergence, ConvergenceSettings):
            raise InputError(
                f"convergence must be ConvergenceSettings, got {type(convergence).__name__}"
            )
        self.convergence = convergence or ConvergenceSettings()
        self.tolerance = positive(
            self.default_tolerance if tolerance is None else tolerance, f"{self.name} tolerance"
        )
        self._revision = 0
        self._mask = None if self.tau.size == robot.nv else self.tau.mask  # None: all joints
        self._memo: tuple[ControlState, object] | None = None

    # ------------------------------------------------------------------ subclass hooks
    @property
    @abstractmethod
    def sigma(self) -> Sigma:
        """Input resources σ."""

    @abstractmethod
    def _error(self, state: ControlState) -> FloatArray:
        """``e(q, t)``, shape ``(m,)``."""

    @abstractmethod
    def _jacobian(self, state: ControlState) -> FloatArray:
        """``∂e/∂q`` over all joints, shape ``(m, nv)`` (the base class masks it to τ)."""

    def _drift(self, state: ControlState) -> FloatArray | None:
        """``J̇(q, v) v``, shape ``(m,)`` (``None``: zero, as for joint-space errors)."""
        return None

    def _time_derivatives(self, state: ControlState) -> tuple[FloatArray, FloatArray] | None:
        """``(∂e/∂t, ∂²e/∂t²)`` of a moving reference (``None`` for a fixed target)."""
        return None

    def has_reference(self) -> bool:
        """Whether the controller has what it needs to act (a target, a reference)."""
        return True

    def jacobian_is_identity(self) -> bool:
        """Whether ``J`` is the ``nv × nv`` identity at every state (lets the HQP skip a
        factorisation)."""
        return False

    def jacobian_is_selection(self) -> bool:
        """Whether ``J`` is τ's rows of the ``nv × nv`` identity at every state (so on τ's
        own columns it is the identity: the HQP skips a factorisation when the stack
        moves τ's joints only)."""
        return False

    def jacobian_block(self) -> slice | None:
        """A slice ``s`` when ``J`` is ``nv × nv`` and equals the identity except on the
        diagonal block ``J[s, s]`` at every state (zero in ``J[s, ~s]`` and ``J[~s, s]``:
        a posture over a floating base, whose block is the base's log Jacobian), so the
        HQP can invert it block by block; ``None`` otherwise."""
        return None

    def _once(self, state: ControlState, compute: Callable[[ControlState], Any]) -> Any:
        """``compute(state)``, evaluated once per state: the hooks of one tick share
        intermediate results (a relative rotation, a reference sample …)."""
        memo = self._memo
        if memo is not None and memo[0] is state:
            return memo[1]
        value = compute(state)
        self._memo = (state, value)
        return value

    def _settled(self, state: ControlState) -> bool:
        """Whether the reference has stopped moving (a fixed target always has)."""
        return True

    def _default_name(self) -> str:
        frames = ", ".join(self.sigma.frames)
        return f"{self.kind}({frames})" if frames else f"{self.kind}({self.tau.name})"

    # ------------------------------------------------------------------ public interface
    def state(self, sensors: object) -> ControlState:
        """The :class:`~cbopt.cb.state.ControlState` of a sensor snapshot or a ``q``."""
        return ControlState.of(self.robot, sensors)

    def _require_reference(self) -> None:
        if not self.has_reference():
            raise InputError(f"{self.name} has no reference: set its target first")

    def error(self, sensors: object) -> FloatArray:
        """The error ``e`` (units of the kind: m, rad …)."""
        self._require_reference()
        return self._error(self.state(sensors))

    def jacobian(self, sensors: object) -> FloatArray:
        """``J = ∂e/∂q`` restricted to τ (other columns zero), shape ``(m, nv)``."""
        self._require_reference()
        J = self._jacobian(self.state(sensors))
        return J if self._mask is None else J * self._mask

    def potential(self, sensors: object) -> float:
        """``φ = ½ ‖e‖²``."""
        e = self.error(sensors)
        return 0.5 * float(e @ e)

    def residual_of(self, error: FloatArray) -> float:
        """The residual of an error ``e``: ``‖e‖`` in the task's units (a kind whose ``e``
        is scaled, as the squeeze's admittance, converts it back)."""
        return float(np.sqrt(error @ error))

    def residual(self, sensors: object) -> float:
        """How far the controller is from its goal (``‖e‖``, the task's units)."""
        return self.residual_of(self.error(sensors))

    def reached(self, sensors: object) -> bool:
        """Whether the residual is within :attr:`tolerance`."""
        return self.residual(sensors) <= self.tolerance

    def _require_moves(self, frames: tuple[str, ...]) -> None:
        """Raise :class:`InputError` when τ cannot move what σ reads: no joint of τ on the
        path from the root to one of ``frames``, or — at the robot's home posture — every
        row of the Jacobian block ``J[:, τ]`` zero (e.g. a planar arm asked to move out of
        its plane). When τ holds every joint that moves ``frames`` (a Jacobian of these
        frames only), the columns outside τ are zero already: no mask is applied."""
        robot, owned = self.robot, set(self.tau.joints)
        if frames and all(set(robot.frame_joints(f)) <= owned for f in frames):
            self._mask = None
        for frame in frames:
            movers = robot.frame_joints(frame)
            if not owned & set(movers):
                raise InputError(
                    f"{self.name}: no joint of τ = {self.tau.name} ({', '.join(self.tau.joints)})"
                    f" moves {frame!r}; the joints that do are {', '.join(movers) or 'none'}"
                )
        state = ControlState.of(robot, robot.q0)
        block = self._jacobian(state)[:, self.tau.v_indices] if self.has_reference() else None
        if block is not None and not np.any(np.abs(block) > 1e-12, axis=1).any():
            raise InputError(
                f"{self.name}: τ = {self.tau.name} cannot change its error at the home "
                f"posture (its Jacobian block is zero there)"
            )

    def rows(self, state: ControlState, *, acceleration: bool = False) -> TaskRows:
        """This controller's rows of a velocity-level (or acceleration-level) HQP level."""
        e = self._error(state)
        A = self._jacobian(state)
        if self._mask is not None:
            A = A * self._mask
        moving = self._time_derivatives(state) if self.follows_reference else None
        de_dt = None if moving is None else moving[0]
        k = self.gain
        if not acceleration:
            b = -k * e if de_dt is None else -k * e - de_dt
            return TaskRows(A, b, e, de_dt)
        rate = A @ state.v if de_dt is None else A @ state.v + de_dt
        b = -k * k * e - 2.0 * self.damping_ratio * k * rate
        drift = self._drift(state)
        if drift is not None:
            b -= drift
        if moving is not None:
            b -= moving[1]
        return TaskRows(A, b, e, de_dt)

    def velocity_task(self, sensors: object) -> TaskRows:
        """``(A, b, e)`` of the velocity level ``J v = −k e − ∂e/∂t``."""
        self._require_reference()
        return self.rows(self.state(sensors))

    def acceleration_task(self, sensors: object) -> TaskRows:
        """``(A, b, e)`` of the acceleration level (see the module docstring)."""
        self._require_reference()
        return self.rows(self.state(sensors), acceleration=True)

    # ------------------------------------------------------------------ convergence
    @property
    def revision(self) -> int:
        """Counts the changes of the controller's reference (a new target, a new reference
        function): a run's predicate of this controller starts over when it changes."""
        return self._revision

    def convergence_sample(
        self, state: ControlState, rows: TaskRows, velocity: FloatArray, dt: float
    ) -> tuple[float, float, bool]:
        """What one tick tells the convergence predicate: the potential ``φ = ½‖e‖²`` of
        ``rows``, the decrease ``Δt·(−φ̇_cmd)`` the commanded joint ``velocity`` predicts
        over ``dt`` (``φ̇ = eᵀ ė = eᵀ (J v + ∂e/∂t)``), and whether the reference has
        settled (a fixed target always has)."""
        e = rows.error
        rate = (rows.A @ velocity) @ e
        if rows.error_rate_offset is None:
            return 0.5 * float(e @ e), -dt * float(rate), True
        rate += rows.error_rate_offset @ e
        return 0.5 * float(e @ e), -dt * float(rate), self._settled(state)

    def _restart(self) -> None:
        """A new target or reference: cached values are stale and the predicate a run keeps
        for this controller starts over (running controllers come back 0)."""
        self._memo = None
        self._revision += 1

    # ------------------------------------------------------------------ composition
    def subject_to(self, other: Controller | Composite) -> Composite:
        """``self ◁ other``: this controller acts only in the null space of ``other``."""
        from cbopt.cb.composite import Composite

        return Composite.of(other).then(self)

    def __repr__(self) -> str:
        return f"{type(self).__name__}({self.name!r}, {self.tau}, gain={self.gain})"


class TargetController(Controller):
    """A controller whose reference is a settable :attr:`target`; ``None`` leaves it
    undefined (predicate ``−``, no rows in the HQP). Setting a target restarts the
    convergence predicate. Subclasses say how a target is checked."""

    _target: FloatArray | None = None

    @abstractmethod
    def _check_target(self, value: object) -> FloatArray:
        """``value`` as this kind's target array, else a named :class:`InputError`."""

    @property
    def target(self) -> FloatArray | None:
        """The target (a copy), or ``None``."""
        return None if self._target is None else self._target.copy()

    @target.setter
    def target(self, value: object) -> None:
        self._target = None if value is None else self._check_target(value)
        self._restart()

    def has_reference(self) -> bool:
        return self._target is not None

    def _required_target(self) -> FloatArray:
        """The target, for the subclasses' error and Jacobian (:meth:`rows` does not check
        that there is one: a named error then, not numpy's)."""
        if self._target is None:
            raise InputError(f"{self.name} has no reference: set its target first")
        return self._target

"""The robot's own limits: joint positions, velocities, accelerations and efforts.

Notation: ``q`` the configuration, ``v`` the velocity, ``dt`` the control period; ``l``,
``u`` the position limits of the one-DOF joints that have finite ones (continuous joints
and floating bases have none), ``v̄`` the speed limits, ``ā`` the acceleration bound,
``τ̄`` the effort limits.

- :class:`PositionLimit` — velocity level (``q⁺ = q ⊕ v dt``)::

      γ (l − q)/dt ≤ v ≤ γ (u − q)/dt

  with ``γ ∈ (0, 1]`` the fraction of the distance to a limit one step may cover (a
  limit is approached geometrically instead of landed on; Kanoun et al. 2011, as pink's
  ``ConfigurationLimit``). Acceleration level (semi-implicit Euler ``v⁺ = v + a dt``,
  ``q⁺ = q + v⁺ dt``): the next velocity must be one from which the joint can still stop
  before its limit braking at ``ā`` — the step itself plus the stopping distance fit in
  what is left, ``v⁺ dt + v⁺²/(2ā) ≤ u − q`` (Del Prete 2018, "Joint position and
  velocity bounds in discrete-time acceleration/torque control of robot manipulators")::

      v⁺_max = −ā dt + √((ā dt)² + 2ā (u − q)),      a ≤ (v⁺_max − v)/dt

  (and symmetrically below). A joint already beyond its limit is returned at
  ``γ (u − q)/dt`` — clipped by the limits before it (the speed and acceleration bounds),
  so the return never asks for more than they allow.
- :class:`VelocityLimit` — ``−v̄ ≤ v ≤ v̄``; acceleration level ``(−v̄ − v)/dt ≤ a ≤
  (v̄ − v)/dt``.
- :class:`AccelerationLimit` — acceleration level ``−ā ≤ a ≤ ā`` (no velocity-level
  constraint).
- :class:`VelocityRateLimit` — velocity level, the acceleration that the new command
  implies from the measured velocity, ``|v − v_meas| ≤ ā dt`` (opt-in: a kinematic
  controller whose sensed ``v`` is its last command changes it smoothly).
- :class:`EffortLimit` — acceleration level, the torques of the rigid-body dynamics
  within the effort limits, ``−τ̄ − h(q, v) ≤ M(q) a ≤ τ̄ − h(q, v)`` (:class:`Rows`: the
  least violation when gravity alone exceeds them), on the joints with a finite limit.

:func:`default_limits` is the hierarchical QP's default, in this order of precedence:
acceleration, velocity, position (boxes), then effort (rows). From a state that satisfied
the position bound, full braking satisfies it again, so the bounds never cross and a limit
is never passed.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import ArrayLike

from cbopt.cb.limits.base import Box, Limit, Rows
from cbopt.cb.state import ControlState
from cbopt.checks import FloatArray, as_array
from cbopt.errors import InputError
from cbopt.model import RobotModel

_UNBOUNDED = 1e10  # model limits at or beyond this (or ≤ 0 for speeds) mean "none given"


def _frozen(values: FloatArray) -> FloatArray:
    """``values``, made read-only (a constant box shared by every tick)."""
    values.setflags(write=False)
    return values


def _per_dof(value: ArrayLike, name: str, nv: int) -> FloatArray:
    """A finite, positive scalar or ``(nv,)`` vector as ``(nv,)``."""
    if type(value) is float or type(value) is int:  # the usual scalar, without NumPy's checks
        if not (math.isfinite(value) and value > 0):
            raise InputError(f"{name} must be finite and > 0, got {value!s}")
        return np.full(nv, float(value))
    arr = np.broadcast_to(np.asarray(value, dtype=np.float64), (nv,)) if np.ndim(value) == 0 \
        else as_array(value, name, (nv,))  # fmt: skip
    if not (np.isfinite(arr).all() and (arr > 0).all()):
        raise InputError(f"{name} must be finite and > 0, got {value!s}")
    return np.array(arr)


class VelocityLimit(Limit):
    """``|v| ≤ v̄`` (module docstring) on ``robot``'s joints. ``limit`` ``(nv,)`` defaults
    to the model's; entries that are 0 or ≥ 1e10 (in the model: "not given") or inf are
    unbounded."""

    name = "velocity limits"

    def __init__(self, robot: RobotModel, limit: ArrayLike | None = None) -> None:
        raw = robot.velocity_limit if limit is None else limit
        values = np.array(as_array(raw, "velocity_limit", (robot.nv,), finite=False))
        if np.isnan(values).any() or (values < 0).any():
            raise InputError(f"velocity_limit must be ≥ 0 (inf for none), got {raw}")
        values[(values <= 0) | (values >= _UNBOUNDED)] = np.inf
        values.setflags(write=False)
        self.limit = values
        """``v̄`` ``(nv,)`` (read-only: the velocity box is built once)."""
        self._box = Box(_frozen(-values), values)

    def velocity(self, state: ControlState, dt: float) -> Box:
        return self._box

    def acceleration(self, state: ControlState, dt: float) -> Box:
        v = state.v
        return Box((-self.limit - v) / dt, (self.limit - v) / dt)


class AccelerationLimit(Limit):
    """``|a| ≤ ā`` (module docstring) on ``robot``'s joints; ``limit``: a scalar or
    ``(nv,)`` (rad/s², m/s²)."""

    name = "acceleration limits"

    def __init__(self, robot: RobotModel, limit: ArrayLike = 20.0) -> None:
        self.limit = _per_dof(limit, "acceleration_limit", robot.nv)

    def acceleration(self, state: ControlState, dt: float) -> Box:
        return Box(-self.limit, self.limit)


class VelocityRateLimit(Limit):
    """``v_meas − ā dt ≤ v ≤ v_meas + ā dt`` (module docstring) on ``robot``'s joints;
    ``limit``: ``ā``, a scalar or ``(nv,)`` (rad/s², m/s²). With a bare ``q`` the measured
    velocity is zero, so each step's speed is at most ``ā dt``."""

    name = "velocity rate limits"

    def __init__(self, robot: RobotModel, limit: ArrayLike = 20.0) -> None:
        self.limit = _per_dof(limit, "velocity rate limit", robot.nv)

    def velocity(self, state: ControlState, dt: float) -> Box:
        step = self.limit * dt
        return Box(state.v - step, state.v + step)


class PositionLimit(Limit):
    """The position limits of ``robot``'s joints (module docstring): ``gain`` is ``γ``,
    ``braking`` the deceleration ``ā`` the acceleration-level bound assumes (scalar or
    ``(nv,)``)."""

    name = "position limits"

    def __init__(self, robot: RobotModel, gain: float = 0.5, braking: ArrayLike = 20.0) -> None:
        if not 0.0 < gain <= 1.0:
            raise InputError(f"position_gain must be in (0, 1], got {gain}")
        self.gain = float(gain)
        nv = robot.nv
        self._q_idx, self._v_idx = robot.bounded_coordinates()
        self._braking = _per_dof(braking, "braking", nv)[self._v_idx]
        self._lower, self._upper = robot.lower[self._q_idx], robot.upper[self._q_idx]
        # per velocity DOF: q read at q_of_v, limits ±inf where none
        self._q_of_v = np.zeros(nv, dtype=int)
        self._q_of_v[self._v_idx] = self._q_idx
        self._lower_v, self._upper_v = np.full(nv, -np.inf), np.full(nv, np.inf)
        self._lower_v[self._v_idx], self._upper_v[self._v_idx] = self._lower, self._upper
        self._nv = nv
        # q's coordinates of the velocity DOF: a slice (a view) where they are q[:nv]
        self._q_select: slice | np.ndarray = (
            slice(0, nv) if np.array_equal(self._q_of_v, np.arange(nv)) else self._q_of_v
        )
        self._scaled: tuple[float, FloatArray, FloatArray] = (0.0, self._lower_v, self._upper_v)

    def velocity(self, state: ControlState, dt: float) -> Box:
        # γ (l − q)/dt = γl/dt − (γ/dt) q, with γl/dt and γu/dt kept for the last dt
        g = self.gain / dt
        scaled = self._scaled
        if scaled[0] != g:
            scaled = self._scaled = (g, g * self._lower_v, g * self._upper_v)
        gq = g * state.q[self._q_select]
        return Box(scaled[1] - gq, scaled[2] - gq)

    def violation(self, state: ControlState) -> float:
        """``Σ max(0, q − u, l − q)`` over the bounded coordinates (rad, m)."""
        q = state.q[self._q_idx]
        beyond = np.maximum(np.maximum(q - self._upper, self._lower - q), 0.0)
        return float(beyond.sum())

    def _viable(self, distance: FloatArray, dt: float) -> FloatArray:
        """Largest next speed towards a limit ``distance`` away that can still stop in
        time; beyond the limit, the return speed ``γ · distance / dt``."""
        amax = self._braking
        step = amax * dt
        inside = -step + np.sqrt(step * step + 2.0 * amax * np.maximum(distance, 0.0))
        return np.where(distance >= 0.0, inside, self.gain * distance / dt)

    def acceleration(self, state: ControlState, dt: float) -> Box:
        q = state.q[self._q_idx]
        v = state.v
        lower, upper = np.full(self._nv, -np.inf), np.full(self._nv, np.inf)
        i = self._v_idx
        upper[i] = (self._viable(self._upper - q, dt) - v[i]) / dt
        lower[i] = (-self._viable(q - self._lower, dt) - v[i]) / dt
        return Box(lower, upper)


class EffortLimit(Limit):
    """``|M(q) a + h(q, v)| ≤ τ̄`` on the joints of ``robot`` with a finite effort limit
    (module docstring); ``limit`` ``(nv,)`` defaults to the model's (0 or ≥ 1e10: none)."""

    name = "torque limits"

    def __init__(self, robot: RobotModel, limit: ArrayLike | None = None) -> None:
        raw = robot.effort_limit if limit is None else limit
        effort = np.array(as_array(raw, "effort_limit", (robot.nv,), finite=False))
        if np.isnan(effort).any() or (effort < 0).any():
            raise InputError(f"effort_limit must be ≥ 0 (inf for none), got {raw}")
        self.robot = robot
        self._rows = np.flatnonzero((effort > 0) & (effort < _UNBOUNDED))
        self._effort = effort[self._rows]

    @property
    def joints(self) -> np.ndarray:
        """The velocity DOF with a finite effort limit."""
        return self._rows.copy()

    def acceleration(self, state: ControlState, dt: float) -> Rows | None:
        i = self._rows
        if not i.size:
            return None
        M = self.robot.mass_matrix(state.q)[i]
        h = self.robot.nonlinear_effects(state.q, state.v)[i]
        return Rows(M, -self._effort - h, self._effort - h)


def default_limits(
    robot: RobotModel,
    *,
    position_gain: float = 0.5,
    velocity_limit: ArrayLike | None = None,
    acceleration_limit: ArrayLike = 20.0,
    effort: bool = True,
) -> list[Limit]:
    """The hierarchical QP's default limits, in order of precedence (module docstring):
    acceleration (``acceleration_limit``), velocity (the model's, or ``velocity_limit``),
    position (gain ``position_gain``, braking at the acceleration limit) and, with
    ``effort``, the model's effort limits."""
    acceleration = AccelerationLimit(robot, acceleration_limit)
    limits: list[Limit] = [
        acceleration,
        VelocityLimit(robot, velocity_limit),
        PositionLimit(robot, position_gain, braking=acceleration_limit),  # checked above
    ]
    if effort:
        limits.append(EffortLimit(robot))
    return limits

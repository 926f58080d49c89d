"""Trajectory tracking: follow a time-indexed joint reference ``t ↦ (x*, v*[, a*])``.

σ = the joint encoders and the reference; τ = the joints it tracks. A reference is any
callable of time (a DMP stepping online, a :class:`SampledReference` of a recorded
motion …) returning, for τ's velocity DOF, the reference coordinates ``x*`` — the joint
angles/positions (``q ⊖ q_neutral`` restricted to τ, so a continuous wheel is an angle) —
or a full configuration ``(nq,)``, the reference velocity ``v*`` ``(n_τ,)`` and
optionally the acceleration ``a*`` ``(n_τ,)``. Replace it at any time with
``controller.reference = …``.

``e = (q ⊖ q*)[τ]``, ``J = ∂(q ⊖ q*)/∂q`` on τ's rows, ``∂e/∂t = −v*``, ``∂²e/∂t² = −a*``,
so the velocity level is the feed-forward-plus-feedback law ``v = v* − k e`` and the
acceleration level ``a = a* − 2ζk (v − v*) − k² e``.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Literal

import numpy as np
from numpy.typing import ArrayLike

from cbopt.cb.controllers.base import Controller, selector
from cbopt.cb.controllers.joint_space import tangent_selection
from cbopt.cb.convergence import ConvergenceSettings
from cbopt.cb.resources import Sigma, Tau
from cbopt.cb.state import ControlState
from cbopt.checks import FloatArray, as_array, positive, strictly_increasing
from cbopt.errors import InputError, ShapeError
from cbopt.model import RobotModel
from cbopt.trajectory import Trajectory

Reference = Callable[[float], Sequence[ArrayLike]]
"""``t ↦ (x*, v*)`` or ``t ↦ (x*, v*, a*)`` (see the module docstring)."""


class SampledReference:
    """A reference from samples: ``x*`` piecewise linear between strictly increasing times
    ``t`` (shape ``(n,)``), with ``v*`` and ``a*`` given or from second-order finite
    differences; at ``t[0]`` and ``t[-1]`` it gives those samples (a motion that starts
    with a velocity or an acceleration starts with it), before and after it holds the end
    point at rest.

    Arrays are ``(n_steps, n_τ)``.
    """

    def __init__(
        self,
        t: ArrayLike,
        x: ArrayLike,
        v: ArrayLike | None = None,
        a: ArrayLike | None = None,
    ) -> None:
        self.t = strictly_increasing(t, "t")
        n = self.t.size
        if n < 2:
            raise ShapeError(f"a sampled reference needs at least 2 samples, got {n}")
        self.x = as_array(x, "x", (n, None))
        dof = self.x.shape[1]
        edge: Literal[1, 2] = 2 if n >= 3 else 1
        self.v = (
            np.gradient(self.x, self.t, axis=0, edge_order=edge)
            if v is None
            else as_array(v, "v", (n, dof))
        )
        self.a = (
            np.gradient(self.v, self.t, axis=0, edge_order=edge)
            if a is None
            else as_array(a, "a", (n, dof))
        )

    @classmethod
    def from_trajectory(
        cls, trajectory: Trajectory, robot: RobotModel, tau: str | Sequence[str]
    ) -> SampledReference:
        """τ's part of a recorded robot :class:`~cbopt.trajectory.Trajectory` (full ``q``)."""
        rows = list(Tau.of(robot, tau).v_indices)
        neutral = robot.neutral()
        x = np.array([robot.difference(neutral, q)[rows] for q in trajectory.q])
        return cls(trajectory.t, x, trajectory.v[:, rows], trajectory.a[:, rows])

    @property
    def duration(self) -> float:
        """``t[-1] − t[0]`` (s)."""
        return float(self.t[-1] - self.t[0])

    def __call__(self, t: float) -> tuple[FloatArray, FloatArray, FloatArray]:
        ts = self.t
        if t < ts[0] or t > ts[-1]:
            end = 0 if t < ts[0] else -1
            zero = np.zeros(self.x.shape[1])
            return self.x[end].copy(), zero, zero.copy()
        i = min(int(np.searchsorted(ts, t, side="right")) - 1, ts.size - 2)
        w = (t - ts[i]) / (ts[i + 1] - ts[i])
        x = (1.0 - w) * self.x[i] + w * self.x[i + 1]
        v = (1.0 - w) * self.v[i] + w * self.v[i + 1]
        a = (1.0 - w) * self.a[i] + w * self.a[i + 1]
        return x, v, a


class TrajectoryTracking(Controller):
    """Track a time-indexed joint reference on τ (see the module docstring).

    ``robot``: the robot; ``tau``: the joints; ``reference``: a :class:`Reference` (or
    ``None``, undefined until one is set). ``settle_speed`` (rad/s or m/s): the predicate
    can reach 1 only once the reference moves slower than this (a tracker on a moving
    reference is never "converged"). ``gain`` (``k``, 1/s), ``damping_ratio`` (``ζ``),
    ``name``, ``convergence`` and ``tolerance`` (rad, default 0.01) are
    :class:`Controller`'s.
    """

    kind = "tracking"
    default_tolerance = 1e-2  # rad
    follows_reference = True

    def __init__(
        self,
        robot: RobotModel,
        tau: str | Sequence[str] = "all",
        reference: Reference | None = None,
        *,
        settle_speed: float = 1e-6,
        gain: float = 1.0,
        damping_ratio: float = 1.0,
        name: str | None = None,
        convergence: ConvergenceSettings | None = None,
        tolerance: float | None = None,
    ) -> None:
        super().__init__(robot, tau, gain=gain, damping_ratio=damping_ratio, name=name,
                         convergence=convergence, tolerance=tolerance)  # fmt: skip
        self._rows = selector(self.tau.v_indices)
        self._q_rows = selector(self.tau.q_indices)
        self._identity = tangent_selection(robot, self._rows)
        if self._identity is not None:  # τ's rows of I: zero outside τ already
            self._mask = None
        self._neutral = robot.neutral()
        self.settle_speed = positive(settle_speed, "settle_speed")
        self._reference: Reference | None = None
        self.reference = reference

    @property
    def sigma(self) -> Sigma:
        return Sigma(joints=self.tau.joints, reference=True)

    @property
    def reference(self) -> Reference | None:
        """The reference callable (``None``: undefined, predicate ``−``)."""
        return self._reference

    @reference.setter
    def reference(self, value: Reference | None) -> None:
        if value is not None and not callable(value):
            raise InputError(f"{self.name}: a reference is a callable of time, got {value!r}")
        self._reference = value
        self._restart()

    def has_reference(self) -> bool:
        return self._reference is not None

    def _sample(self, state: ControlState) -> tuple[FloatArray, FloatArray, FloatArray]:
        """``(q*, v*, a*)`` at the state's time, ``q*`` a full configuration (read once
        per tick, as every hook of the tick needs it)."""
        return self._once(state, self._read_reference)

    def _read_reference(self, state: ControlState) -> tuple[FloatArray, FloatArray, FloatArray]:
        if self._reference is None:  # rows() does not check that there is one
            raise InputError(f"{self.name} has no reference: set its reference first")
        sample = tuple(self._reference(state.t))
        if len(sample) not in (2, 3):
            raise InputError(f"{self.name}: the reference must return (x, v) or (x, v, a)")
        n, robot = self.tau.size, self.robot
        x = np.asarray(sample[0], dtype=np.float64)
        if x.shape == (robot.nq,):
            q_ref = state.q.copy()
            q_ref[self._q_rows] = x[self._q_rows]
        else:
            x = as_array(x, f"{self.name} reference x (τ coordinates, or (nq,))", (n,))
            dx = np.zeros(robot.nv)
            dx[self._rows] = x
            q_ref = state.q.copy()
            q_ref[self._q_rows] = robot.integrate(self._neutral, dx)[self._q_rows]
        v = as_array(sample[1], f"{self.name} reference v", (n,))
        a = (
            np.zeros(n)
            if len(sample) == 2
            else as_array(sample[2], f"{self.name} reference a", (n,))
        )
        return q_ref, v, a

    def _error(self, state: ControlState) -> FloatArray:
        return state.kinematics.difference(self._sample(state)[0])[self._rows]

    def _jacobian(self, state: ControlState) -> FloatArray:
        if self._identity is not None:
            return self._identity
        return state.kinematics.difference_jacobian(self._sample(state)[0])[self._rows]

    def jacobian_is_identity(self) -> bool:
        return self._identity is not None and self.tau.size == self.robot.nv

    def jacobian_is_selection(self) -> bool:
        return self._identity is not None

    def _time_derivatives(self, state: ControlState) -> tuple[FloatArray, FloatArray] | None:
        _, v, a = self._sample(state)
        return -v, -a

    def _settled(self, state: ControlState) -> bool:
        return float(np.max(np.abs(self._sample(state)[1]), initial=0.0)) <= self.settle_speed

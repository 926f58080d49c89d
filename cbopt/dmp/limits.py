"""Limits of a DMP's movement: position, velocity and acceleration bounds per DOF, the
violations of a rollout, and time scalings that keep a generalised movement within them.

A DMP learned from one demonstration can be run faster (``τ`` smaller) or towards a new
goal; nothing in its equations knows the robot. :class:`MotionLimits` holds the bounds —
``l ≤ x ≤ u``, ``|ẋ| ≤ v̄``, ``|ẍ| ≤ ā`` per DOF (``±inf`` where there is none), from a
robot's joints with :meth:`MotionLimits.of` — and :meth:`MotionLimits.violations` finds
every stretch of a trajectory that leaves them (:class:`LimitViolation`: DOF, kind, when,
the peak and the bound). Two ways to keep a rollout within the speed and acceleration
bounds (:meth:`cbopt.dmp.DMP.rollout`'s ``time_scaling``), both exact on the path — the
positions as a function of the movement's own clock are the unconstrained rollout's:

- ``"uniform"``: one slower time scale for the whole movement, ``τ' = c τ`` with
  ``c = max(1, max_j max_t |ẋ_j|/v̄_j, √(max_j max_t |ẍ_j|/ā_j))`` (a DMP is invariant under
  ``t → c t`` with ``τ → c τ``: velocities scale by ``1/c``, accelerations by ``1/c²``);
- ``"local"``: the phase slowed only where a bound binds — the movement clock ``t_m``
  advances at a rate ``ρ(t_m) ≤ 1`` of wall time with ``ρ ≤ v̄_j/|ẋ_j|`` and
  ``ρ² ≤ ā_j/|ẍ_j|`` for every DOF (a temporal coupling in the sense of Ijspeert et al.
  2013 §3.4: the time constant stretched as ``τ/ρ``), ``ρ`` limited in how fast it may
  change (``|dρ/dt_m| ≤ ρ_max'``) and the wall-time velocity ``ρ ẋ`` and acceleration
  ``ρ² ẍ + ρ ρ' ẋ`` recomputed; what still leaves a bound is reported.

Position bounds cannot be met by slowing down: they are only reported (and a goal or start
outside them is a :class:`~cbopt.errors.LimitError`).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np
from numpy.typing import ArrayLike

from cbopt.checks import FloatArray, as_array, as_vector
from cbopt.errors import InputError, LimitError
from cbopt.model import RobotModel
from cbopt.trajectory import Trajectory

TIME_SCALINGS = ("none", "uniform", "local")
_KINDS = ("position", "velocity", "acceleration")


class LimitViolation(NamedTuple):
    """One stretch of a trajectory beyond a bound: the DOF's name ``dof``, ``kind`` (position,
    velocity, acceleration), its ``start`` and ``end`` times (s), the ``peak`` value and
    when (``peak_time``), and the ``bound`` it passed (its sign: which side)."""

    dof: str
    kind: str
    start: float
    end: float
    peak_time: float
    peak: float
    bound: float


@dataclass(frozen=True, eq=False)
class MotionLimits:
    """Bounds on ``n_dof`` DOF (module docstring), each ``(n_dof,)``: ``lower``/``upper``
    positions, ``velocity`` ``v̄`` and ``acceleration`` ``ā`` magnitudes (``inf`` where
    none); ``names`` label the DOF in reports."""

    lower: FloatArray
    upper: FloatArray
    velocity: FloatArray
    acceleration: FloatArray
    names: tuple[str, ...] = ()

    def __post_init__(self) -> None:
        lower = as_array(self.lower, "lower", (None,), finite=False)
        n = lower.size
        arrays = {"lower": lower}
        for name in ("upper", "velocity", "acceleration"):
            arrays[name] = as_array(getattr(self, name), name, (n,), finite=False)
        if any(np.isnan(a).any() for a in arrays.values()):
            raise InputError("motion limits must not be NaN (inf for none)")
        if (arrays["lower"] > arrays["upper"]).any():
            raise InputError("a lower position limit exceeds its upper limit")
        for name in ("velocity", "acceleration"):
            if not (arrays[name] > 0).all():
                raise InputError(f"{name} limits must be > 0 (inf for none)")
        names = tuple(self.names) or tuple(f"dof {j}" for j in range(n))
        if len(names) != n:
            raise InputError(f"names must label the {n} DOF, got {len(names)}")
        for name, value in arrays.items():
            object.__setattr__(self, name, value)
        object.__setattr__(self, "names", names)

    @classmethod
    def of(
        cls,
        robot: RobotModel,
        joints: str | Sequence[str],
        *,
        acceleration: float | ArrayLike | None = None,
    ) -> MotionLimits:
        """The limits of ``joints`` (one-DOF joints, in order: the DOF of a DMP of them):
        the model's position and velocity limits (0 or ≥ 1e10 there: none) and
        ``acceleration`` (a scalar or one per joint; default none)."""
        names = robot.joints_of(joints)
        iq, iv = robot.q_indices(names), robot.v_indices(names)
        if iq.size != len(names) or iv.size != len(names):
            raise InputError(f"a DMP's DOF are one-DOF joints; {joints!r} has other joints")
        lower, upper = robot.lower[iq], robot.upper[iq]
        unbounded = (np.abs(lower) >= 1e10) | (np.abs(upper) >= 1e10)
        lower[unbounded], upper[unbounded] = -np.inf, np.inf
        speed = robot.velocity_limit[iv]
        speed[(speed <= 0) | (speed >= 1e10)] = np.inf
        acc = np.full(len(names), np.inf) if acceleration is None else np.broadcast_to(
            np.asarray(acceleration, dtype=float), (len(names),)
        ).copy()  # fmt: skip
        return cls(lower, upper, speed, acc, names)

    @property
    def n_dof(self) -> int:
        return int(self.lower.size)

    def check_positions(self, x: ArrayLike, name: str = "x", *, tolerance: float = 1e-9) -> None:
        """A :class:`~cbopt.errors.LimitError` naming every DOF of ``x`` ``(n_dof,)`` outside
        its position limits (and saying so when the values look like degrees)."""
        x = as_vector(x, name, self.n_dof)
        out = np.flatnonzero((x < self.lower - tolerance) | (x > self.upper + tolerance))
        if not out.size:
            return
        violations = tuple((self.names[j], float(x[j]), float(self.lower[j]),
                            float(self.upper[j])) for j in out)  # fmt: skip
        shown = "; ".join(f"{d} = {v:.6g} outside [{a:.6g}, {b:.6g}]" for d, v, a, b in violations)
        radians = np.deg2rad(x[out])
        hint = (" — these look like degrees (converted to radians they are within the "
                "limits); angles are in radians") if np.all(
            (radians >= self.lower[out]) & (radians <= self.upper[out])) else ""  # fmt: skip
        raise LimitError(f"{name}: {shown}{hint}", violations)

    def _bounds(self, kind: str) -> tuple[FloatArray, FloatArray]:
        if kind == "position":
            return self.lower, self.upper
        bound = self.velocity if kind == "velocity" else self.acceleration
        return -bound, bound

    def violations(self, trajectory: Trajectory, *, tolerance: float = 1e-9) -> tuple[
        LimitViolation, ...
    ]:  # fmt: skip
        """Every stretch of ``trajectory`` (``q ≡ x``, ``v``, ``a`` over these DOF) beyond a
        bound by more than ``tolerance`` (relative to it for velocity and acceleration),
        in time order."""
        if trajectory.q.shape[1] != self.n_dof or trajectory.n_dof != self.n_dof:
            raise InputError(f"the trajectory has {trajectory.n_dof} DOF, the limits {self.n_dof}")
        t, found = trajectory.t, []
        for kind, values in zip(_KINDS, (trajectory.q, trajectory.v, trajectory.a), strict=True):
            lo, hi = self._bounds(kind)
            slack = tolerance if kind == "position" else tolerance * np.where(
                np.isfinite(hi), np.abs(hi), 1.0)  # fmt: skip
            for side, bound, beyond in ((-1, lo, values < lo - slack),
                                        (1, hi, values > hi + slack)):  # fmt: skip
                for j in np.flatnonzero(beyond.any(axis=0)):
                    found += _stretches(t, values[:, j], beyond[:, j], self.names[j], kind,
                                        float(bound[j]), side)  # fmt: skip
        return tuple(sorted(found, key=lambda v: (v.start, v.dof, v.kind)))

    def uniform_scale(self, trajectory: Trajectory) -> float:
        """The smallest ``c ≥ 1`` such that ``trajectory`` slowed uniformly by ``c`` keeps its
        speeds and accelerations within the bounds (module docstring)."""
        speed = np.max(np.abs(trajectory.v) / self.velocity, initial=0.0)
        accel = np.max(np.abs(trajectory.a) / self.acceleration, initial=0.0)
        return float(max(1.0, speed, np.sqrt(accel)))

    def phase_rate(self, trajectory: Trajectory, max_change: float) -> FloatArray:
        """``ρ(t_m)`` at the samples of ``trajectory`` (its time the movement clock): the
        largest rate ``≤ 1`` within the speed and acceleration bounds, then lowered so that
        ``|dρ/dt_m| ≤ max_change`` (a forward and a backward pass: the slowing starts
        before a binding stretch and ends after it)."""
        with np.errstate(divide="ignore"):
            speed = self.velocity / np.abs(trajectory.v)
            accel = np.sqrt(self.acceleration / np.abs(trajectory.a))
        rate = np.minimum(1.0, np.minimum(speed.min(axis=1), accel.min(axis=1)))
        steps = np.diff(trajectory.t) * max_change
        for k in range(1, rate.size):  # forward: recover no faster than max_change
            rate[k] = min(rate[k], rate[k - 1] + steps[k - 1])
        for k in range(rate.size - 2, -1, -1):  # backward: slow down ahead of time
            rate[k] = min(rate[k], rate[k + 1] + steps[k])
        return rate


def _stretches(t, values, beyond, dof, kind, bound, side) -> list[LimitViolation]:
    """The contiguous stretches of ``beyond`` as violations."""
    edges = np.diff(np.r_[0, beyond.astype(np.int8), 0])
    out = []
    for a, b in zip(np.flatnonzero(edges == 1), np.flatnonzero(edges == -1), strict=True):
        segment = values[a:b]
        k = a + int(np.argmax(side * segment))
        out.append(LimitViolation(dof, kind, float(t[a]), float(t[b - 1]), float(t[k]),
                                  float(values[k]), bound))  # fmt: skip
    return out


def retime_locally(
    trajectory: Trajectory, rate: FloatArray, dt: float
) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray, FloatArray]:
    """The movement ``trajectory`` (time = the movement clock ``t_m``) played at phase rate
    ``rate`` ``ρ(t_m)`` (module docstring), sampled every ``dt`` s of wall time: ``(t, t_m,
    x, ẋ, ẍ)`` with ``ẋ = ρ x'`` and ``ẍ = ρ² x'' + ρ ρ' x'`` (``'`` = d/dt_m)."""
    tm = trajectory.t
    # wall time of each movement sample: dt = dt_m / ρ (trapezoid in 1/ρ)
    inverse = 1.0 / rate
    wall = np.concatenate([[0.0], np.cumsum(0.5 * (inverse[1:] + inverse[:-1]) * np.diff(tm))])
    t = np.arange(0.0, wall[-1] + 0.5 * dt, dt)
    t[-1] = min(t[-1], wall[-1])
    at = np.interp(t, wall, tm)
    rho = np.interp(at, tm, rate)
    drho = np.interp(at, tm, np.gradient(rate, tm))
    columns = range(trajectory.n_dof)
    x = np.column_stack([np.interp(at, tm, trajectory.q[:, j]) for j in columns])
    v_m = np.column_stack([np.interp(at, tm, trajectory.v[:, j]) for j in columns])
    a_m = np.column_stack([np.interp(at, tm, trajectory.a[:, j]) for j in columns])
    v = rho[:, None] * v_m
    a = (rho**2)[:, None] * a_m + (rho * drho)[:, None] * v_m
    return t, at, x, v, a

"""Joint limits as hard bounds of the hierarchical QP, above every controller.

Velocity level (command ``v`` held for one step ``dt``, ``q⁺ = q ⊕ v dt``)::

    max(−v̄, γ (l − q)/dt)  ≤  v  ≤  min(v̄, γ (u − q)/dt)

with ``γ ∈ (0, 1]`` the fraction of the distance to a position limit one step may cover
(``γ < 1`` approaches a limit geometrically instead of landing on it; Kanoun et al.
2011, as pink's ``ConfigurationLimit``).

Acceleration level (semi-implicit Euler, ``v⁺ = v + a dt``, ``q⁺ = q + v⁺ dt``): the next
velocity must be one from which the joint can still stop before its limit braking at
``ā`` — the step itself plus the stopping distance fit in what is left,
``v⁺ dt + v⁺²/(2ā) ≤ u − q`` — and stay below ``v̄``::

    v⁺_max = min(v̄, −ā dt + √((ā dt)² + 2ā (u − q))),    a ≤ (v⁺_max − v)/dt,   |a| ≤ ā

(and symmetrically below; after Del Prete 2018, "Joint position and velocity bounds in
discrete-time acceleration/torque control of robot manipulators"). From a state that
satisfied it, full braking ``a = −ā`` satisfies it again, so the bounds never cross and
the limit is never passed. Position limits apply to one-DOF joints with finite limits;
continuous joints and floating bases have none.

A joint already outside its range (after a collision, say) is driven back: where the two
sides cross, the bound that returns it to the range wins, at up to ``v̄`` (or ``ā``).
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike

from cbopt.checks import FloatArray, as_array
from cbopt.errors import InputError
from cbopt.model import RobotModel

_UNBOUNDED = 1e10  # model limits at or beyond this (or ≤ 0 for speeds) mean "none given"


def _speed_limits(values: FloatArray, name: str) -> FloatArray:
    limits = np.array(values, dtype=np.float64)
    if np.isnan(limits).any() or (limits < 0).any():
        raise InputError(f"{name} must be ≥ 0 (inf for none), got {values}")
    limits[(limits <= 0) | (limits >= _UNBOUNDED)] = np.inf
    return limits


class JointBounds:
    """The bounds of one robot (see the module docstring).

    Parameters
    ----------
    velocity_limit
        ``v̄`` per velocity DOF, ``(nv,)``; defaults to the model's (entries that are 0 or
        ≥ 1e10 in the model — "not given" in many URDFs — are unbounded).
    acceleration_limit
        ``ā``, a scalar or ``(nv,)``.
    position_gain
        ``γ``.
    """

    def __init__(
        self,
        robot: RobotModel,
        *,
        velocity_limit: ArrayLike | None = None,
        acceleration_limit: ArrayLike = 20.0,
        position_gain: float = 0.5,
    ) -> None:
        nv = robot.nv
        raw = robot.velocity_limit if velocity_limit is None else velocity_limit
        self.velocity_limit = _speed_limits(
            as_array(raw, "velocity_limit", (nv,), finite=False), "velocity_limit"
        )
        acc = np.broadcast_to(np.asarray(acceleration_limit, dtype=np.float64), (nv,))
        if not (np.isfinite(acc).all() and (acc > 0).all()):
            raise InputError(f"acceleration_limit must be finite and > 0, got {acceleration_limit}")
        self.acceleration_limit = acc.copy()
        if not 0.0 < position_gain <= 1.0:
            raise InputError(f"position_gain must be in (0, 1], got {position_gain}")
        self.position_gain = float(position_gain)
        self._q_idx, self._v_idx = robot.bounded_coordinates()
        self._lower = robot.lower[self._q_idx]
        self._upper = robot.upper[self._q_idx]
        # The velocity level per velocity DOF: q read at q_of_v, limits ±inf where none.
        self._q_of_v = np.zeros(nv, dtype=int)
        self._q_of_v[self._v_idx] = self._q_idx
        self._lower_v, self._upper_v = np.full(nv, -np.inf), np.full(nv, np.inf)
        self._lower_v[self._v_idx], self._upper_v[self._v_idx] = self._lower, self._upper

    def _distances(self, q: FloatArray) -> tuple[FloatArray, FloatArray]:
        qb = q[self._q_idx]
        return self._upper - qb, qb - self._lower

    @staticmethod
    def _uncross(lo: FloatArray, hi: FloatArray, cap: FloatArray) -> tuple[FloatArray, FloatArray]:
        """Where ``lo > hi`` (a joint out of range by more than a step), return it at the
        capped speed: ``hi ≥ −cap`` and ``lo ≤ cap`` make the interval non-empty."""
        return np.minimum(lo, cap), np.maximum(hi, -cap)

    def _viable(self, distance: FloatArray, amax: FloatArray, dt: float) -> FloatArray:
        """Largest next speed towards a limit ``distance`` away that can still stop in
        time (see the module docstring); beyond the limit, a return speed."""
        step = amax * dt
        inside = -step + np.sqrt(step * step + 2.0 * amax * np.maximum(distance, 0.0))
        return np.where(distance >= 0.0, inside, self.position_gain * distance / dt)

    def velocity(self, q: FloatArray, dt: float) -> tuple[FloatArray, FloatArray]:
        """``(lo, hi)`` on the joint velocity ``v``, each ``(nv,)``."""
        vmax = self.velocity_limit
        g = self.position_gain / dt
        qv = q[self._q_of_v]
        hi = np.minimum(vmax, g * (self._upper_v - qv))
        lo = np.maximum(-vmax, g * (self._lower_v - qv))
        return self._uncross(lo, hi, vmax)

    def acceleration(
        self, q: FloatArray, v: FloatArray, dt: float
    ) -> tuple[FloatArray, FloatArray]:
        """``(lo, hi)`` on the joint acceleration ``a``, each ``(nv,)``."""
        vmax, amax = self.velocity_limit, self.acceleration_limit
        v_hi, v_lo = vmax.copy(), -vmax.copy()
        up, down = self._distances(q)
        i = self._v_idx
        v_hi[i] = np.minimum(v_hi[i], self._viable(up, amax[i], dt))
        v_lo[i] = np.maximum(v_lo[i], -self._viable(down, amax[i], dt))
        v_lo, v_hi = self._uncross(v_lo, v_hi, vmax)
        hi = np.clip((v_hi - v) / dt, -amax, amax)
        lo = np.clip((v_lo - v) / dt, -amax, amax)
        return np.minimum(lo, hi), hi

"""Computed-torque joint tracking.

For a reference ``(q_r, v_r, a_r)`` the commanded acceleration and torque are

    a* = a_r + K_p (q_r ⊖ q) + K_d (v_r − v)
    τ  = M(q) a* + C(q, v) v + g(q)            (one RNEA call)

The tracker commands τ as the law gives it: the effort limits are the actuators' job, in
one place (:class:`~cbopt.sim.actuators.EffortSaturation`, applied by the simulator to
every torque it is given), which clips and reports every saturation
(``SimTrajectory.saturated``, ``"saturation"`` events). With ``joints`` only those joints
follow the reference; every other joint is held at its ``hold`` posture with the same law
(``v_r = a_r = 0``).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import NamedTuple

import numpy as np
import pinocchio as pin
from numpy.typing import ArrayLike

from cbopt.checks import FloatArray, as_vector, positive
from cbopt.errors import InputError
from cbopt.model import RobotModel

#: A time-varying reference: ``t -> (q_r, v_r, a_r)`` over the tracked joints.
ReferenceFunction = Callable[[float], tuple[ArrayLike, ArrayLike, ArrayLike]]


def selector(indices: np.ndarray) -> slice | np.ndarray:
    """``indices`` as a slice when they are one contiguous increasing run (a view and a
    cheaper copy than fancy indexing, the same entries), else the index array itself."""
    if indices.size and np.array_equal(indices, np.arange(indices[0], indices[0] + indices.size)):
        return slice(int(indices[0]), int(indices[0]) + indices.size)
    return indices


class TrackerInfo(NamedTuple):
    """The last command: the time ``t`` (s), the commanded torque ``tau`` ``(nv,)`` (before
    the actuators' limits) and the tracking error ``q_r ⊖ q`` over all joints ``(nv,)``."""

    t: float
    tau: FloatArray
    error: FloatArray


class JointTracker:
    """A controller ``(t, sensors) -> τ`` tracking a joint reference by computed torque
    (module docstring; the simulator's actuators limit the torque it commands).

    Parameters
    ----------
    robot
        The robot model (its own ``Data`` is used; gravity is the model's).
    kp, kd
        Gains (1/s², 1/s): scalars, or one per tracked DOF. Defaults give a critically
        damped error with natural frequency √kp = 30 rad/s.
    joints
        A group name, a joint name or a list of them; ``None`` tracks every joint.
    hold
        Posture ``(nq,)`` at which the other joints are held (default ``robot.q0``); it
        also fills the untracked coordinates of the reference.
    hold_kp, hold_kd
        Gains of the held joints (default: the largest ``kp`` and ``2√hold_kp``).
    reference
        A constant posture (over the tracked joints' ``q`` coordinates), a function
        ``t -> (q_r, v_r, a_r)``, or ``None`` to hold the current ``hold`` posture.
    """

    def __init__(
        self,
        robot: RobotModel,
        *,
        kp: float | ArrayLike = 900.0,
        kd: float | ArrayLike | None = None,
        joints: str | Sequence[str] | None = None,
        hold: ArrayLike | None = None,
        hold_kp: float | None = None,
        hold_kd: float | None = None,
        reference: ArrayLike | ReferenceFunction | None = None,
    ) -> None:
        self.robot = robot
        self._model, self._data = robot.model, robot.model.createData()
        resource = robot.joint_names if joints is None else joints
        self.joints = robot.joints_of(resource)
        self._iq, self._iv = robot.q_indices(self.joints), robot.v_indices(self.joints)
        self._q_of, self._v_of = selector(self._iq), selector(self._iv)
        self.hold = robot.q0 if hold is None else robot.check_q(hold, "hold").copy()
        n = self._iv.size
        self.kp = self._gain(kp, "kp", n)
        self.kd = 2.0 * np.sqrt(self.kp) if kd is None else self._gain(kd, "kd", n)
        self.hold_kp = float(self.kp.max()) if hold_kp is None else positive(hold_kp, "hold_kp")
        self.hold_kd = (
            2.0 * np.sqrt(self.hold_kp)
            if hold_kd is None
            else (positive(hold_kd, "hold_kd", allow_zero=True))
        )
        # full-length gains: the tracked DOF's, and the hold gains elsewhere (v_r = a_r = 0
        # there, so one law a* = a_r + K_p e + K_d (v_r − v) covers both)
        self._kp_full = np.full(robot.nv, self.hold_kp)
        self._kd_full = np.full(robot.nv, self.hold_kd)
        self._kp_full[self._iv], self._kd_full[self._iv] = self.kp, self.kd
        self._all = self._iv.size == robot.nv and self._iq.size == robot.nq
        self.last: TrackerInfo | None = None
        self._function: ReferenceFunction | None = None
        self.set_reference(self.hold[self._iq] if reference is None else reference)

    @staticmethod
    def _gain(value: float | ArrayLike, name: str, n: int) -> FloatArray:
        gain = (
            np.broadcast_to(np.asarray(value, dtype=float), (n,)).copy()
            if np.ndim(value) == 0
            else as_vector(value, name, n)
        )
        if (gain < 0).any() or not np.isfinite(gain).all():
            raise InputError(f"{name} must be finite and ≥ 0, got {gain}")
        return gain

    @property
    def n_dof(self) -> int:
        """Number of tracked velocity DOF."""
        return int(self._iv.size)

    def set_reference(
        self,
        q_ref: ArrayLike | ReferenceFunction,
        v_ref: ArrayLike | None = None,
        a_ref: ArrayLike | None = None,
    ) -> None:
        """Track a constant reference (``q_ref`` over the tracked joints' ``q`` coordinates,
        ``v_ref``/``a_ref`` over their DOF, default 0) or a function ``t -> (q, v, a)``."""
        if callable(q_ref):
            if v_ref is not None or a_ref is not None:
                raise InputError("give v_ref and a_ref through the reference function")
            self._function = q_ref
            return
        self._function = None
        self._q_ref, self._v_ref, self._a_ref = self._check_reference(q_ref, v_ref, a_ref)

    def _check_reference(
        self, q_ref: ArrayLike, v_ref: ArrayLike | None, a_ref: ArrayLike | None
    ) -> tuple[FloatArray, FloatArray, FloatArray]:
        nq, nv = self._iq.size, self._iv.size
        q_sub = as_vector(q_ref, "q_ref", nq)
        v_sub = np.zeros(nv) if v_ref is None else as_vector(v_ref, "v_ref", nv)
        a_sub = np.zeros(nv) if a_ref is None else as_vector(a_ref, "a_ref", nv)
        if self._all:
            return q_sub, v_sub, a_sub
        q_full = self.hold.copy()
        q_full[self._q_of] = q_sub
        v_full, a_full = np.zeros(self.robot.nv), np.zeros(self.robot.nv)
        v_full[self._v_of], a_full[self._v_of] = v_sub, a_sub
        return q_full, v_full, a_full

    def reference(self, t: float) -> tuple[FloatArray, FloatArray, FloatArray]:
        """The full reference ``(q_r (nq,), v_r (nv,), a_r (nv,))`` at time ``t``."""
        if self._function is None:
            return self._q_ref, self._v_ref, self._a_ref
        return self._check_reference(*self._function(t))

    def __call__(self, t: float, sensors: object) -> FloatArray:
        """τ for the state in ``sensors`` (anything with ``q`` and ``v``)."""
        q = self.robot.check_q(sensors.q, "sensors.q")  # type: ignore[attr-defined]  # duck-typed sensors
        v = self.robot.check_v(sensors.v, "sensors.v")  # type: ignore[attr-defined]  # duck-typed sensors
        q_r, v_r, a_r = self.reference(t)
        error = pin.difference(self._model, q, q_r)
        a_star = a_r + self._kp_full * error + self._kd_full * (v_r - v)
        tau = pin.rnea(self._model, self._data, q, v, a_star)
        self.last = TrackerInfo(float(t), tau, error)
        return tau

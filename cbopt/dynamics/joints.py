"""Which joints of a robot a trajectory drives, and how its coordinates fill ``q`` and ``v``.

A trajectory of ``n_dof`` coordinates ``x`` (with ``ẋ``, ``ẍ``) drives ``n_dof`` one-DOF
joints of a :class:`~cbopt.model.RobotModel`; every other joint holds its value in a
``posture`` at rest. A continuous joint's coordinate is its angle ``θ`` (stored in ``q`` as
``(cos θ, sin θ)``). The torques that matter are those of the *torque joints*: by default the
driven joints and the held joints that carry them, whose torques the motion changes
(:meth:`~cbopt.model.RobotModel.supporting_joints`), one-DOF joints only — a multi-DOF joint
(a free-flyer base) has no actuator; the torque of any other held joint is its constant
static load.

A :class:`~cbopt.dynamics.payload.Payload` held over part of a sampled trajectory
(:meth:`DrivenJoints.carrying`) makes the torques of those samples the loaded robot's
(:meth:`~cbopt.model.RobotModel.with_payload`).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass, replace

import numpy as np
from numpy.typing import ArrayLike, NDArray

from cbopt.checks import FloatArray, as_array
from cbopt.dynamics.payload import Payload
from cbopt.errors import InputError, ShapeError
from cbopt.model import RobotModel

IntArray = NDArray[np.intp]

#: Joint limits at or beyond this magnitude mean "unbounded" (Pinocchio's default is
#: ``±max(float)`` and URDF continuous joints are given ``±1e10`` or more by some tools).
UNBOUNDED = 1e10


@dataclass(frozen=True, eq=False)
class DrivenJoints:
    """The map from a trajectory's coordinates to the configurations of ``model``.

    Build with :meth:`of`. ``joints`` are the driven joints (one per coordinate, in the
    coordinates' order), ``posture`` (shape ``(nq,)``) the configuration of the held joints,
    ``torque_joints`` the joints whose torques :meth:`torques` returns (in model order).
    ``q_index``/``v_index`` give each coordinate's entry of ``q`` and ``v``, ``continuous``
    which coordinates are continuous joints, ``torque_index`` the torque joints' entries of
    ``τ``. ``loaded`` is the robot with the :attr:`payload` appended and ``held`` the samples
    of the trajectory it is held at (``None`` without a payload: :meth:`carrying`).
    """

    model: RobotModel
    joints: tuple[str, ...]
    posture: FloatArray
    torque_joints: tuple[str, ...]
    q_index: IntArray
    v_index: IntArray
    continuous: NDArray[np.bool_]
    torque_index: IntArray
    payload: Payload | None = None
    loaded: RobotModel | None = None
    held: NDArray[np.bool_] | None = None

    @classmethod
    def of(
        cls,
        model: RobotModel,
        joints: str | Sequence[str] | None = None,
        *,
        posture: ArrayLike | None = None,
        torque_joints: str | Sequence[str] | None = None,
    ) -> DrivenJoints:
        """Drive ``joints`` (a group, a joint, or a list of them; all joints by default)
        with the others at ``posture`` (default ``model.q0``). ``torque_joints`` (one-DOF
        joints) defaults to the one-DOF joints supporting the driven ones, the driven ones
        included."""
        if not isinstance(model, RobotModel):
            raise InputError(f"model must be a RobotModel, got {type(model).__name__}")
        names = model.joint_names if joints is None else model.joints_of(joints)
        if not names:
            raise InputError("joints names no joint to drive")
        _one_dof(model, names, "a trajectory coordinate drives a one-DOF joint")
        q_index = np.array([model.q_indices(n)[0] for n in names], dtype=np.intp)
        v_index = np.array([model.v_indices(n)[0] for n in names], dtype=np.intp)
        continuous = np.array([model.q_indices(n).size == 2 for n in names])
        posture = model.q0 if posture is None else model.check_q(posture, "posture").copy()
        if torque_joints is None:
            supports = model.supporting_joints(names)
            torques = tuple(n for n in supports if model.v_indices(n).size == 1)
        else:
            chosen = set(model.joints_of(torque_joints))
            torques = tuple(n for n in model.joint_names if n in chosen)
            _one_dof(model, torques, "a torque joint has one DOF")
        torque_index = model.v_indices(torques) if torques else np.zeros(0, dtype=np.intp)
        return cls(model, tuple(names), posture, torques, q_index, v_index, continuous,
                   torque_index)  # fmt: skip

    def carrying(self, payload: Payload, t: FloatArray, duration: float) -> DrivenJoints:
        """These joints on trajectories sampled at ``t`` (s) whose samples in the payload's
        interval (:meth:`~cbopt.dynamics.payload.Payload.held`, ``duration`` the
        movement's) carry ``payload``. An unknown frame raises
        :class:`~cbopt.errors.UnknownNameError`, an interval outside the movement
        :class:`~cbopt.errors.InputError`."""
        if not isinstance(payload, Payload):
            raise InputError(f"payload must be a Payload, got {type(payload).__name__}")
        loaded = self.model.with_payload(payload.frame, payload.mass, payload.com,
                                         payload.inertia)  # fmt: skip
        held = payload.held(np.asarray(t, dtype=np.float64), duration)
        return replace(self, payload=payload, loaded=loaded, held=held)

    def model_at(self, k: int) -> RobotModel:
        """The robot at sample ``k`` of the trajectory (the loaded one while it is held)."""
        return (
            self.loaded
            if self.loaded is not None and self.held is not None and self.held[k]
            else self.model
        )

    # ------------------------------------------------------------------ sizes and limits
    @property
    def n_dof(self) -> int:
        """Number of driven coordinates."""
        return len(self.joints)

    @property
    def n_tau(self) -> int:
        """Number of torque joints."""
        return len(self.torque_joints)

    @property
    def lower(self) -> FloatArray:
        """Lower position limits of the coordinates, shape ``(n_dof,)`` (``-inf`` where
        unbounded: continuous joints, or a limit beyond :data:`UNBOUNDED`)."""
        return self._bound(self.model.lower, -1.0)

    @property
    def upper(self) -> FloatArray:
        """Upper position limits of the coordinates, shape ``(n_dof,)`` (``inf`` where
        unbounded)."""
        return self._bound(self.model.upper, 1.0)

    def _bound(self, limits: FloatArray, sign: float) -> FloatArray:
        out = limits[self.q_index].copy()
        out[self.continuous | (np.abs(out) >= UNBOUNDED)] = sign * np.inf
        return out

    @property
    def velocity_limit(self) -> FloatArray:
        """Speed limits ``|ẋ|`` of the coordinates, shape ``(n_dof,)`` (``inf`` where the
        model gives none, i.e. a limit ≤ 0 or not finite)."""
        return _positive_or_inf(self.model.velocity_limit[self.v_index])

    @property
    def effort_limit(self) -> FloatArray:
        """Effort limits ``|τ|`` of the torque joints, shape ``(n_tau,)`` (``inf`` where the
        model gives none, i.e. a limit ≤ 0 or not finite)."""
        return _positive_or_inf(self.model.effort_limit[self.torque_index])

    # ------------------------------------------------------------------ the map
    def configurations(self, x: ArrayLike) -> FloatArray:
        """The configurations ``q``, shape ``(n_steps, nq)``, of coordinates ``x`` (shape
        ``(n_steps, n_dof)``), the held joints at the posture."""
        x = as_array(x, "x", (None, self.n_dof))
        q = np.tile(self.posture, (x.shape[0], 1))
        plain = ~self.continuous
        q[:, self.q_index[plain]] = x[:, plain]
        q[:, self.q_index[self.continuous]] = np.cos(x[:, self.continuous])
        q[:, self.q_index[self.continuous] + 1] = np.sin(x[:, self.continuous])
        return q

    def velocities(self, xd: ArrayLike, name: str = "xd") -> FloatArray:
        """Velocities (or accelerations) ``v``, shape ``(n_steps, nv)``, of coordinate rates
        ``xd`` (shape ``(n_steps, n_dof)``), the held joints at rest."""
        xd = as_array(xd, name, (None, self.n_dof))
        v = np.zeros((xd.shape[0], self.model.nv))
        v[:, self.v_index] = xd
        return v

    def torques(self, x: ArrayLike, xd: ArrayLike, xdd: ArrayLike) -> FloatArray:
        """The torque joints' torques ``τ``, shape ``(n_steps, n_tau)``, along the
        trajectory (RNEA, :meth:`~cbopt.model.RobotModel.inverse_dynamics`)."""
        tau = self._per_sample(RobotModel.inverse_dynamics, x, xd, xdd)
        return tau[0][:, self.torque_index]

    def torque_derivatives(
        self, x: ArrayLike, xd: ArrayLike, xdd: ArrayLike
    ) -> tuple[FloatArray, FloatArray, FloatArray]:
        """``(∂τ/∂x, ∂τ/∂ẋ, ∂τ/∂ẍ)`` of :meth:`torques` at every sample, each of shape
        ``(n_steps, n_tau, n_dof)`` (analytical, :meth:`~cbopt.model.RobotModel.
        inverse_dynamics_derivatives`; a continuous joint's column is the derivative with
        respect to its angle)."""
        return self.torques_and_derivatives(x, xd, xdd)[1]

    def torques_and_derivatives(
        self, x: ArrayLike, xd: ArrayLike, xdd: ArrayLike
    ) -> tuple[FloatArray, tuple[FloatArray, FloatArray, FloatArray]]:
        """:meth:`torques` and :meth:`torque_derivatives` in one Pinocchio pass over the
        samples (:meth:`~cbopt.model.RobotModel.inverse_dynamics_and_derivatives`)."""
        method = RobotModel.inverse_dynamics_and_derivatives
        tau, *derivatives = self._per_sample(method, x, xd, xdd)
        rows, cols = self.torque_index[:, None], self.v_index[None, :]
        dq, dv, da = (d[:, rows, cols] for d in derivatives)
        return tau[:, self.torque_index], (dq, dv, da)

    def _per_sample(
        self, method: Callable[..., object], x: ArrayLike, xd: ArrayLike, xdd: ArrayLike
    ) -> tuple[FloatArray, ...]:
        """``method`` of the robot (one array or a tuple of arrays, samples first) at the
        samples of ``x, ẋ, ẍ``, the held ones on the loaded robot."""
        q, v, a = self.configurations(x), self.velocities(xd), self.velocities(xdd, "xdd")

        def call(model: RobotModel, rows: slice | NDArray[np.bool_]) -> tuple[FloatArray, ...]:
            out = method(model, q[rows], v[rows], a[rows])
            return out if isinstance(out, tuple) else (out,)

        if self.loaded is None or self.held is None:
            return call(self.model, slice(None))
        if q.shape[0] != self.held.size:
            raise ShapeError(
                f"the payload is held on a grid of {self.held.size} samples; got {q.shape[0]}"
            )
        pairs = ((self.model, ~self.held), (self.loaded, self.held))
        parts = [(rows, call(m, rows)) for m, rows in pairs if rows.any()]
        first = parts[0][1]
        out = tuple(np.empty((q.shape[0], *p.shape[1:])) for p in first)
        for rows, values in parts:
            for target, value in zip(out, values, strict=True):
                target[rows] = value
        return out


def _one_dof(model: RobotModel, names: Sequence[str], expected: str) -> None:
    for name in names:
        nv = model.v_indices(name).size
        if nv != 1:
            raise InputError(f"joint {name!r} has {nv} velocity DOF; {expected}")


def _positive_or_inf(limits: FloatArray) -> FloatArray:
    out = np.asarray(limits, dtype=np.float64).copy()
    out[~(np.isfinite(out) & (out > 0))] = np.inf
    return out

r"""The Cartesian DMP: a frame's position and orientation (notation: :mod:`cbopt.dmp`,
coordinates: :mod:`cbopt.dmp.pose`).

The position is learned as a 3-DOF joint DMP; the orientation as a unit quaternion ``q``
through its logarithmic-map error to the goal, ``e = 2 log(g ∗ q̄)`` (Ude et al. 2014), on
which the same transformation system runs (Koutras & Doulgeri 2020)::

    τ² ë = K (u_e(s) − e) − D τ ė,    u_e(s) = e0 s + f_e(s)        (goal e = 0)
    q = exp(−e) ∗ g

Ude et al. drive ``q`` itself with the angular velocity ``η`` (``τ η̇ = K 2 log(g ∗ q̄) −
D η + f``, ``τ q̇ = ½ η ∗ q``); its ``f`` learned from a demonstration does not reproduce
it exactly, because ``d/dt 2 log(g ∗ q̄) ≠ −ω`` away from the goal. Koutras & Doulgeri
(2020) write the DMP for ``e`` instead, which the demonstration gives exactly, so the
orientation is learned, integrated (:mod:`cbopt.dmp.integrate`), generalised and run
backwards as any three DOF are, and ``q = exp(−e) ∗ g`` is a unit quaternion by
construction (to rounding, ~1e-16). A new goal orientation ``g'`` starts from
``e0' = 2 log(g' ∗ q̄0)`` and ends at ``q = g'`` exactly (``e → 0``); the forcing term
keeps its shape in ``e``.

The six coordinates ``z = (p, e)`` are one :class:`~cbopt.dmp.DMP` (:attr:`CartesianDMP.dmp`):
its fit (rollout or forcing term), affine map, couplings (the obstacle field on DOF 0–2),
limits and online runs serve the pose unchanged.

References
----------
A. Ude, B. Nemec, T. Petrič, J. Morimoto (2014). Orientation in Cartesian space dynamic
movement primitives. ICRA 2014, 2997–3004.

L. Koutras, Z. Doulgeri (2020). A correct formulation for the orientation dynamic movement
primitives for robot control in the Cartesian space. CoRL 2019, PMLR 100, 293–302.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any, NamedTuple

import numpy as np
from numpy.typing import ArrayLike

from cbopt.checks import FloatArray, as_array, as_vector, positive
from cbopt.dmp import quaternion as quat
from cbopt.dmp.basis import DEFAULT_ALPHA, DEFAULT_OVERLAP
from cbopt.dmp.cartesian_online import CartesianDMPRun
from cbopt.dmp.coupling import Coupling
from cbopt.dmp.dmp import (
    DEFAULT_FIT_METHOD,
    DEFAULT_K,
    DEFAULT_REPRODUCTION_TOL,
    DEFAULT_REST_TAIL,
    DMP,
    FitInfo,
)
from cbopt.dmp.history import DEFAULT_HISTORY_LENGTH
from cbopt.dmp.pose import PoseTrajectory, errors_of, orientation_of, pose_of
from cbopt.dmp.rollout_fit import RolloutFitSettings
from cbopt.errors import InputError

_FORMAT = "cbopt.dmp.CartesianDMP/1"


class _Request(NamedTuple):
    """Validated coordinates of a request: start, goal and initial rate of ``z``."""

    z0: FloatArray
    goal: FloatArray
    v0: FloatArray | None
    goal_orientation: FloatArray


class CartesianDMP:
    """A DMP of one frame's pose (module docstring): ``n_basis`` Gaussians per coordinate;
    the gains ``K`` (stiffness), ``D`` (damping, default ``2√K``), the phase decay
    ``alpha`` and the basis ``overlap`` are :class:`~cbopt.dmp.DMP`'s (same defaults).

    Learn with :meth:`fit` (times, positions ``(n, 3)``, orientations ``(n, 4)``
    quaternions ``(w, x, y, z)`` or ``(n, 3, 3)`` rotation matrices), generate with
    :meth:`rollout` (a :class:`~cbopt.dmp.pose.PoseTrajectory`) or :meth:`start` (an online
    :class:`~cbopt.dmp.cartesian_online.CartesianDMPRun`), save with :meth:`to_dict`.
    """

    def __init__(
        self,
        n_basis: int = 50,
        K: float = DEFAULT_K,
        D: float | None = None,
        alpha: float = DEFAULT_ALPHA,
        overlap: float = DEFAULT_OVERLAP,
    ) -> None:
        self._dmp = DMP(6, n_basis, K=K, D=D, alpha=alpha, overlap=overlap)
        self._goal_q: FloatArray | None = None

    # ----------------------------------------------------------------- parameters
    @property
    def dmp(self) -> DMP:
        """The DMP of the coordinates ``z = (p, e)`` (a copy)."""
        return self._dmp.copy()

    @property
    def n_basis(self) -> int:
        """Gaussians per coordinate."""
        return self._dmp.n_basis

    @property
    def weights(self) -> FloatArray:
        """Weights ``(6, n_basis)``: position rows, then orientation-error rows (a copy)."""
        return self._dmp.weights

    @property
    def tau(self) -> float | None:
        """Duration of the learned demonstration (s)."""
        return self._dmp.tau

    @property
    def dt(self) -> float | None:
        """Sampling step of the learned demonstration (s)."""
        return self._dmp.dt

    @property
    def fit_info(self) -> FitInfo | None:
        """How the fit of ``z`` went (DOF 3–5 are the orientation error, rad)."""
        return self._dmp.fit_info

    @property
    def is_fitted(self) -> bool:
        """Whether start, goal and ``τ`` are known."""
        return self._goal_q is not None and self._dmp.is_fitted

    def _fitted(self) -> tuple[FloatArray, FloatArray]:
        if self._goal_q is None or not self._dmp.is_fitted:
            raise InputError("this Cartesian DMP has not learned a demonstration: fit it first")
        x0 = self._dmp.x0
        assert x0 is not None
        return x0, self._goal_q

    @property
    def x0(self) -> FloatArray:
        """Start position of the demonstration (m)."""
        return self._fitted()[0][:3]

    @property
    def q0(self) -> FloatArray:
        """Start orientation of the demonstration (a unit quaternion)."""
        x0, goal = self._fitted()
        return orientation_of(goal, x0[3:])

    @property
    def goal(self) -> FloatArray:
        """Goal position of the demonstration (m)."""
        goal = self._dmp.goal
        if goal is None:
            raise InputError("this Cartesian DMP has not learned a demonstration: fit it first")
        return goal[:3]

    @property
    def goal_orientation(self) -> FloatArray:
        """Goal orientation of the demonstration (a unit quaternion, a copy)."""
        return self._fitted()[1].copy()

    # ----------------------------------------------------------------- learning
    def fit(
        self,
        t: ArrayLike | PoseTrajectory,
        positions: ArrayLike | None = None,
        orientations: ArrayLike | None = None,
        *,
        method: str = DEFAULT_FIT_METHOD,
        ridge: float = 0.0,
        rest_tail: float = DEFAULT_REST_TAIL,
        rollout: RolloutFitSettings | None = None,
        reproduction_tol: float = DEFAULT_REPRODUCTION_TOL,
    ) -> CartesianDMP:
        """Learn the demonstrated poses and return ``self``.

        ``t`` ``(n,)`` strictly increasing (not necessarily uniform), ``positions``
        ``(n, 3)`` and ``orientations`` ``(n, 4)`` unit quaternions ``(w, x, y, z)`` (their
        signs need not be consistent: the path is made continuous) or ``(n, 3, 3)``
        rotation matrices; a :class:`~cbopt.dmp.pose.PoseTrajectory` may be passed as
        ``t`` alone. The goal orientation is the last sample's; the coordinates
        ``z = (p, 2 log(g ∗ q̄))`` are learned by :meth:`cbopt.dmp.DMP.fit` (same options),
        so a relative rotation along the path must stay short of a full turn."""
        if isinstance(t, PoseTrajectory):
            if positions is not None or orientations is not None:
                raise InputError("give either a PoseTrajectory or the arrays, not both")
            positions, orientations, t = t.position, t.orientation, t.t
        if positions is None or orientations is None:
            raise InputError("fit needs positions (n, 3) and orientations (n, 4) or (n, 3, 3)")
        times = as_array(t, "t", (None,))
        n = times.size
        p = as_array(positions, "positions", (n, 3))
        q = quat.continuous(quat.as_quaternions(orientations, "orientations", n))
        goal_q = q[-1].copy()
        e = errors_of(goal_q, q)
        self._dmp.fit(times, np.hstack([p, e]), method=method, ridge=ridge,
                      rest_tail=rest_tail, rollout=rollout,
                      reproduction_tol=reproduction_tol)  # fmt: skip
        self._goal_q = goal_q
        return self

    # ----------------------------------------------------------------- generating
    def _request(
        self,
        x0: ArrayLike | None,
        q0: ArrayLike | None,
        goal: ArrayLike | None,
        goal_orientation: ArrayLike | None,
        v0: ArrayLike | None,
        omega0: ArrayLike | None,
        tau: float | None,
    ) -> _Request:
        """Coordinates of a request. A changed start or goal orientation starts from the
        error ``e0 = log(g' ∗ q̄0)`` of the sign nearest the demonstration's ``e0``; the
        initial angular velocity (default the demonstration's, scaled to ``tau``) is
        re-expressed at it."""
        z0_demo, goal_demo = self._fitted()
        v0_demo, tau_demo = self._dmp.v0, self._dmp.tau
        assert v0_demo is not None and tau_demo is not None
        v0_demo = v0_demo * (1.0 if tau is None else tau_demo / positive(tau, "tau"))
        p0 = z0_demo[:3] if x0 is None else as_vector(x0, "x0", 3)
        pg = self.goal if goal is None else as_vector(goal, "goal", 3)
        g = goal_demo if goal_orientation is None else quat.as_quaternions(
            goal_orientation, "goal_orientation")  # fmt: skip
        e0 = z0_demo[3:]
        if q0 is not None or goal_orientation is not None:
            start = self.q0 if q0 is None else quat.as_quaternions(q0, "q0")
            e0 = errors_of(g, start, near=e0)
        if v0 is None and omega0 is None and q0 is None and goal_orientation is None:
            rates = None  # the demonstration's, scaled to τ by the DMP
        else:
            linear = v0_demo[:3] if v0 is None else as_vector(v0, "v0", 3)
            omega = (quat.angular_velocity(-z0_demo[3:], -v0_demo[3:]) if omega0 is None
                     else as_vector(omega0, "omega0", 3))  # fmt: skip
            rates = np.concatenate([linear, -quat.rotation_vector_rate(-e0, omega)])
        return _Request(np.concatenate([p0, e0]), np.concatenate([pg, np.zeros(3)]), rates,
                        np.asarray(g, dtype=np.float64))  # fmt: skip

    def rollout(
        self,
        x0: ArrayLike | None = None,
        goal: ArrayLike | None = None,
        tau: float | None = None,
        dt: float | None = None,
        duration: float | None = None,
        *,
        q0: ArrayLike | None = None,
        goal_orientation: ArrayLike | None = None,
        v0: ArrayLike | None = None,
        omega0: ArrayLike | None = None,
        coupling: Coupling | Sequence[Coupling] | None = None,
    ) -> PoseTrajectory:
        """The whole movement from the pose ``(x0, q0)`` to ``(goal, goal_orientation)``
        with time scale ``tau``, on the grid ``0, dt, …`` up to ``duration`` (defaults
        from the demonstration, as :meth:`cbopt.dmp.DMP.rollout`); ``v0`` and ``omega0``
        are the initial linear and angular velocities (default the demonstration's,
        scaled to ``tau`` when the start and the goal are its own). Couplings act on
        ``z`` (:mod:`cbopt.dmp.coupling`)."""
        request = self._request(x0, q0, goal, goal_orientation, v0, omega0, tau)
        traj = self._dmp.rollout(request.z0, request.goal, tau, dt, duration,
                                 v0=request.v0, coupling=coupling)  # fmt: skip
        p, q, v, omega, a, omega_dot = pose_of(request.goal_orientation, traj.x, traj.v, traj.a)
        return PoseTrajectory(traj.t, np.hstack([p, q]), np.hstack([v, omega]),
                              np.hstack([a, omega_dot]), s=traj.s, z=traj.x)  # fmt: skip

    def start(
        self,
        x0: ArrayLike | None = None,
        goal: ArrayLike | None = None,
        tau: float | None = None,
        *,
        q0: ArrayLike | None = None,
        goal_orientation: ArrayLike | None = None,
        v0: ArrayLike | None = None,
        omega0: ArrayLike | None = None,
        history_length: int = DEFAULT_HISTORY_LENGTH,
        coupling: Coupling | Sequence[Coupling] | None = None,
    ) -> CartesianDMPRun:
        """A new online run (:class:`~cbopt.dmp.cartesian_online.CartesianDMPRun`) with the
        arguments of :meth:`rollout` and :meth:`cbopt.dmp.DMP.start`."""
        request = self._request(x0, q0, goal, goal_orientation, v0, omega0, tau)
        run = self._dmp.start(request.z0, request.goal, tau, v0=request.v0,
                              history_length=history_length, coupling=coupling)  # fmt: skip
        return CartesianDMPRun(run, request.goal_orientation)

    # ----------------------------------------------------------------- persistence
    def to_dict(self) -> dict[str, Any]:
        """A JSON-safe description from which :meth:`from_dict` rebuilds a Cartesian DMP
        whose rollouts are identical bit for bit."""
        goal = None if self._goal_q is None else self._goal_q.tolist()
        return {"format": _FORMAT, "dmp": self._dmp.to_dict(), "goal_orientation": goal}

    @classmethod
    def from_dict(cls, data: Mapping[str, Any]) -> CartesianDMP:
        """Rebuild a Cartesian DMP from :meth:`to_dict`'s output."""
        if not isinstance(data, Mapping) or data.get("format") != _FORMAT:
            got = data.get("format") if isinstance(data, Mapping) else type(data).__name__
            raise InputError(f"expected a mapping with format {_FORMAT!r}, got {got!r}")
        try:
            inner = DMP.from_dict(data["dmp"])
            goal = data["goal_orientation"]
        except KeyError as exc:
            raise InputError(f"Cartesian DMP description lacks the entry {exc.args[0]!r}") from exc
        if inner.n_dof != 6:
            raise InputError(f"a Cartesian DMP's coordinates have 6 DOF, got {inner.n_dof}")
        new = cls.__new__(cls)
        new._dmp = inner
        new._goal_q = None if goal is None else as_array(goal, "goal_orientation", (4,))
        return new

    def __repr__(self) -> str:
        fitted = f", tau={self.tau:g}" if self.is_fitted else ", not fitted"
        return f"CartesianDMP(n_basis={self.n_basis}{fitted})"

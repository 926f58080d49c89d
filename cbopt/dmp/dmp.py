"""The multi-DOF Dynamic Movement Primitive (notation and equations: :mod:`cbopt.dmp`)."""

from __future__ import annotations

import math
import warnings
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, replace
from typing import Any, NamedTuple

import numpy as np
from numpy.typing import ArrayLike

from cbopt import sizes
from cbopt.checks import (
    FloatArray,
    as_array,
    as_vector,
    count,
    positive,
    strictly_increasing,
)
from cbopt.dmp.affine import AffineRollout, accelerations, affine_map
from cbopt.dmp.basis import DEFAULT_ALPHA, DEFAULT_OVERLAP, Basis, phase
from cbopt.dmp.coupling import Coupling, couplings_of
from cbopt.dmp.fitting import (
    FiniteDifference,
    GDSettings,
    forcing_target,
    solve_gd,
    solve_lstsq,
)
from cbopt.dmp.history import DEFAULT_HISTORY_LENGTH
from cbopt.dmp.integrate import discretise, integrate
from cbopt.dmp.limits import TIME_SCALINGS, LimitViolation, MotionLimits, retime_locally
from cbopt.dmp.online import DMPRun
from cbopt.dmp.rollout_fit import RolloutFitSettings, solve_rollout, with_rest
from cbopt.errors import FitWarning, InputError, NumericalError, UnknownNameError
from cbopt.fields import documented
from cbopt.sampling import hermite, is_uniform, spline, uniform_times
from cbopt.trajectory import Trajectory

#: Default stiffness: ``K = α_z β_z = 25 · 25/4`` with the gains ``α_z = 25``,
#: ``β_z = α_z/4`` of Ijspeert et al. (2013), which Pastor et al.'s (2009) form recovers
#: with ``K = α_z β_z`` and ``D = α_z``.
DEFAULT_K = 156.25

#: Default fraction of ``τ`` of virtual rest at the goal appended to a demonstration for the
#: fit (see :meth:`DMP.fit`).
DEFAULT_REST_TAIL = 0.1
#: Default tolerance of a fit's reproduction check, a fraction of each DOF's span
#: (see :meth:`DMP.fit`).
DEFAULT_REPRODUCTION_TOL = 0.1
#: A DOF's span in that check is at least this fraction of the largest DOF's span.
SPAN_FLOOR = 0.1

FIT_METHODS = ("rollout", "lstsq", "gd")
#: The default fit: least squares on the rollout's positions (:mod:`cbopt.dmp.rollout_fit`),
#: which reproduced every demonstration measured more closely than the forcing-term fit
#: (:meth:`DMP.fit`, README "Fits that reproduce").
DEFAULT_FIT_METHOD = "rollout"
_FORMAT = "cbopt.dmp.DMP/1"


@dataclass(frozen=True, eq=False, kw_only=True)
class DMPTrajectory(Trajectory):
    """A DMP rollout: a :class:`~cbopt.trajectory.Trajectory` (``t``, ``q ≡ x``,
    ``v ≡ ẋ``, ``a ≡ ẍ``, ``events``) with the phase ``s`` at every sample, shape
    ``(n_steps,)``.

    A rollout given limits (:meth:`DMP.rollout`) also says how it was slowed —
    ``time_scale``, its duration over the unconstrained one's (1 for none) — and
    ``violations``, every stretch still beyond a bound
    (:class:`~cbopt.dmp.limits.LimitViolation`; empty without limits)."""

    s: FloatArray
    time_scale: float = 1.0
    violations: tuple[LimitViolation, ...] = ()

    def __post_init__(self) -> None:
        super().__post_init__()
        object.__setattr__(self, "s", as_array(self.s, "s", (self.t.size,)))
        object.__setattr__(self, "violations", tuple(self.violations))


@documented
@dataclass(frozen=True)
class FitInfo:
    """How a fit went: ``method``, the minimised ``cost`` ``J`` (``ridge`` term included),
    ``rms_residual``, the RMS residual of the forcing term over the demonstration's
    samples, ``n_samples`` and ``n_rest``, the numbers of demonstration and virtual rest
    samples, and the gradient-descent ``iterations`` (0 for least squares)."""

    method: str
    cost: float
    rms_residual: float
    n_samples: int
    n_rest: int
    iterations: int = 0
    ridge: float = 0.0
    resampled: bool = False
    """Whether the demonstration's uneven grid was resampled uniformly for the fit
    (:meth:`DMP.fit`); ``n_samples`` then counts the uniform samples."""
    reproduction_rmse: float = math.nan
    """RMS error (per sample and DOF, the demonstration's units) of the fit's own rollout
    (:meth:`DMP.rollout` with the defaults) against the demonstration's positions."""
    reproduction_max: float = math.nan
    """Its largest absolute error."""
    reproduction_error: float = math.nan
    """Its largest absolute error of each DOF over that DOF's span, the largest over the
    DOF. A DOF that hardly moves is measured against a tenth of the largest DOF's span
    instead (its span is floored there, and at 1e-12), so a still wrist is not judged by
    the rounding of its own millimetres."""
    reproduction_tol: float = math.nan
    """The tolerance on :attr:`reproduction_error` (``fit(reproduction_tol=…)``)."""

    @property
    def reproduces(self) -> bool:
        """Whether the rollout reproduces the demonstration within ``reproduction_tol`` of
        each DOF's span (:class:`~cbopt.errors.FitWarning` is issued when not)."""
        return bool(self.reproduction_error <= self.reproduction_tol)


def _resample(
    t: FloatArray, x: FloatArray, xd: FloatArray | None, xdd: FloatArray | None
) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray]:
    """``(t, x, ẋ, ẍ)`` on the uniform grid of the uneven ``t`` (:meth:`DMP.fit`): each
    given quantity through its own spline, a missing ``ẋ``/``ẍ`` the derivative of the
    spline below it."""
    grid = uniform_times(t)
    position = spline(t, x)
    velocity = position.derivative() if xd is None else spline(t, xd)
    acceleration = velocity.derivative() if xdd is None else spline(t, xdd)
    return grid, position(grid), velocity(grid), acceleration(grid)


class _Run(NamedTuple):
    """A validated rollout request."""

    x0: FloatArray
    goal: FloatArray
    tau: float
    v0: FloatArray


class DMP:
    """A Dynamic Movement Primitive for ``n_dof`` DOF (Pastor et al. 2009).

    Parameters (defaults and their sources):

    - ``n_basis = 50`` Gaussians per DOF (a smooth 1 s movement is then reproduced to
      ~1e-5 rad), centres evenly in time over the movement and widths from ``overlap``
      (:meth:`~cbopt.dmp.basis.Basis.evenly_in_time`, after Ijspeert et al. 2013);
    - ``K = 156.25`` (:data:`DEFAULT_K`) and ``D = 2√K`` (critically damped, as Pastor
      et al. 2009 prescribe, when ``None``);
    - ``alpha = ln 100`` (the phase falls to 1 % at ``t = τ``, :data:`DEFAULT_ALPHA`);
    - ``overlap = e⁻²`` (:data:`DEFAULT_OVERLAP`).

    Learn with :meth:`fit`, generate with :meth:`rollout` (whole motion) or
    :meth:`start` (an online :class:`~cbopt.dmp.online.DMPRun`), save with :meth:`to_dict`.
    """

    def __init__(
        self,
        n_dof: int,
        n_basis: int = 50,
        K: float = DEFAULT_K,
        D: float | None = None,
        alpha: float = DEFAULT_ALPHA,
        overlap: float = DEFAULT_OVERLAP,
    ) -> None:
        self._n_dof = count(n_dof, "n_dof", 1, "MAX_DOF")
        self._K = positive(K, "K")
        self._D = 2.0 * math.sqrt(self._K) if D is None else positive(D, "D")
        self._alpha = positive(alpha, "alpha")
        self._overlap = positive(overlap, "overlap")
        self._basis = Basis.evenly_in_time(n_basis, self._alpha, self._overlap)
        sizes.check_elements(self._n_dof * self._basis.n_basis, "the DMP's weights")
        self._weights = np.zeros((self._n_dof, self._basis.n_basis))
        self._x0: FloatArray | None = None
        self._goal: FloatArray | None = None
        self._tau: float | None = None
        self._v0: FloatArray | None = None
        self._dt: float | None = None
        self.fit_info: FitInfo | None = None

    # ----------------------------------------------------------------- parameters
    @property
    def n_dof(self) -> int:
        """Number of DOF."""
        return self._n_dof

    @property
    def n_basis(self) -> int:
        """Number of Gaussians per DOF."""
        return self._basis.n_basis

    @property
    def K(self) -> float:
        """Stiffness of the transformation system."""
        return self._K

    @property
    def D(self) -> float:
        """Damping of the transformation system."""
        return self._D

    @property
    def alpha(self) -> float:
        """Decay rate of the phase."""
        return self._alpha

    @property
    def overlap(self) -> float:
        """Value of a Gaussian at its neighbour's centre."""
        return self._overlap

    @property
    def basis(self) -> Basis:
        """Centres and widths of the Gaussians."""
        return self._basis

    @property
    def weights(self) -> FloatArray:
        """Weights ``w``, shape ``(n_dof, n_basis)`` (a copy; assign to change them)."""
        return self._weights.copy()

    @weights.setter
    def weights(self, value: ArrayLike) -> None:
        self._weights = as_array(value, "weights", (self._n_dof, self.n_basis)).copy()

    @property
    def x0(self) -> FloatArray | None:
        """Start of the learned demonstration (``None`` before :meth:`fit`)."""
        return None if self._x0 is None else self._x0.copy()

    @property
    def goal(self) -> FloatArray | None:
        """Goal of the learned demonstration."""
        return None if self._goal is None else self._goal.copy()

    @property
    def tau(self) -> float | None:
        """Duration of the learned demonstration (its ``τ``)."""
        return self._tau

    @property
    def v0(self) -> FloatArray | None:
        """Initial velocity ``ẋ(0)`` of the learned demonstration (rad/s)."""
        return None if self._v0 is None else self._v0.copy()

    @property
    def dt(self) -> float | None:
        """Sampling step (s): the learned demonstration's step (of its uniform resampling
        when it was uneven, :meth:`fit`), the default step of :meth:`rollout` at the
        demonstration's ``τ``."""
        return self._dt

    @property
    def is_fitted(self) -> bool:
        """Whether start, goal and ``τ`` are known (from :meth:`fit` or :meth:`from_dict`)."""
        return self._tau is not None

    # ----------------------------------------------------------------- learning
    def fit(
        self,
        t: ArrayLike | Trajectory,
        x: ArrayLike | None = None,
        *,
        xd: ArrayLike | None = None,
        xdd: ArrayLike | None = None,
        method: str = DEFAULT_FIT_METHOD,
        ridge: float = 0.0,
        rest_tail: float = DEFAULT_REST_TAIL,
        gd: GDSettings | None = None,
        rollout: RolloutFitSettings | None = None,
        reproduction_tol: float = DEFAULT_REPRODUCTION_TOL,
    ) -> DMP:
        """Learn the demonstration ``x(t)`` and return ``self``.

        ``t`` has shape ``(n,)``, finite and strictly increasing but not necessarily
        uniform; ``x`` has shape ``(n, n_dof)`` (or ``(n,)`` for one DOF), with
        ``n ≥ n_basis``. A :class:`~cbopt.trajectory.Trajectory` may be passed as ``t``
        alone; its ``q``, ``v``, ``a`` are then used. Velocities ``xd`` and accelerations
        ``xdd`` (same shape as ``x``) default to finite differences
        (:class:`~cbopt.dmp.fitting.FiniteDifference`; ``ẍ`` from ``ẋ``).

        Sets ``x0 = x[0]``, ``goal = x[-1]``, ``tau = t[-1] − t[0]``, the initial velocity
        and the sampling step, then minimises one of two costs over the demonstration's
        samples plus ``rest_tail · τ`` seconds of virtual samples at rest at the goal after
        ``τ``: a DMP ends at rest, and these samples make the forcing term keep it at the
        goal after the demonstration instead of extrapolating the last Gaussians
        (``rest_tail = 0`` fits the demonstration alone).

        - ``method="rollout"`` (the default, :data:`DEFAULT_FIT_METHOD`): the rollout's own
          error, ``J(w) = Σ_k ‖x_k(w) − x̂_k‖² (+ λ_v, λ_a terms on τ ẋ and τ² ẍ) +
          ridge · ‖w‖²``, exactly through the affine map ``x(w) = Sx w + ox``
          (:mod:`cbopt.dmp.rollout_fit`; ``rollout=RolloutFitSettings(…)`` sets the
          derivative weights, default 0). Errors in ``ẋ``, ``ẍ`` do not reach the positions.
        - ``method="lstsq"``: the forcing term's, ``J(w) = Σ_k (f_target(s_k) − f(s_k))² +
          ridge · ‖w‖²`` (:mod:`cbopt.dmp.fitting`; at rest ``f_target = (g − x0) s``),
          solved exactly; ``"gd"`` by gradient descent (:class:`GDSettings`) to the same
          minimiser. Faster (no integration of the features), and exact only as far as
          ``ẋ``, ``ẍ`` are the derivatives of ``x``.

        An uneven grid ``t`` (steps differing by more than 1e-6 of the mean) is first
        resampled uniformly (:func:`cbopt.sampling.uniform_times`: the median step, at
        most four times as many samples) through the C² cubic spline of each given
        quantity (:mod:`cbopt.sampling`); velocities and accelerations not given are the
        spline's own derivatives, consistent with the positions, and no Gaussian is left
        between sparse samples (``fit_info.resampled``). The virtual rest samples and the
        default rollout step (:attr:`dt`) are spaced by the (uniform) step; their number
        is checked against ``cbopt.sizes.MAX_SAMPLES``.

        A small residual of the forcing term does not guarantee that the integrated
        movement follows the demonstration (finite-difference accelerations on a very
        uneven grid need not integrate back to its positions), so the fit rolls itself out
        and compares: :attr:`fit_info` holds the reproduction error, and a fit whose
        rollout leaves the demonstration by more than ``reproduction_tol`` of a DOF's span
        (default 0.1) issues a :class:`~cbopt.errors.FitWarning` saying so
        (``fit_info.reproduces`` is then ``False``; ``warnings.simplefilter("error",
        FitWarning)`` makes it an exception).
        """
        if isinstance(t, Trajectory):
            if x is not None:
                raise InputError("give either a Trajectory or the arrays (t, x), not both")
            x, xd, xdd = t.q, t.v if xd is None else xd, t.a if xdd is None else xdd
            t = t.t
        if x is None:
            raise InputError("fit needs the positions x (shape (n, n_dof))")
        if method not in FIT_METHODS:
            raise UnknownNameError("fit method", str(method), FIT_METHODS)
        ridge = positive(ridge, "ridge", allow_zero=True)
        rest_tail = positive(rest_tail, "rest_tail", allow_zero=True)
        reproduction_tol = positive(reproduction_tol, "reproduction_tol")
        t = strictly_increasing(t, "t")
        n = t.size
        if n < max(self.n_basis, 3):
            raise InputError(
                f"the demonstration has {n} samples, fewer than the {self.n_basis} basis "
                f"functions (at least max(n_basis, 3) = {max(self.n_basis, 3)} are needed)"
            )
        x = self._samples(x, "x", n)
        xd = None if xd is None else self._samples(xd, "xd", n)
        xdd = None if xdd is None else self._samples(xdd, "xdd", n)
        t_demo, x_demo, resampled = t, x, not is_uniform(t)
        if resampled:
            t, x, xd, xdd = _resample(t, x, xd, xdd)
            n = t.size
        if xd is None or xdd is None:
            derivative = FiniteDifference(t)
        xd = derivative(x) if xd is None else xd
        xdd = derivative(xd) if xdd is None else xdd

        tau = float(t[-1] - t[0])
        x0, goal = x[0].copy(), x[-1].copy()
        dt = float(np.median(np.diff(t)))
        n_rest = round(rest_tail * tau / dt)
        sizes.check_count(n_rest, "MAX_SAMPLES", f"the fit's virtual rest samples (rest_tail "
                          f"{rest_tail:g} × τ {tau:g} s / step {dt:g} s)")  # fmt: skip
        sizes.check_elements((n + n_rest) * self.n_basis, "the fit's feature matrix")
        v0 = xd[0].copy()
        if rollout is not None and not isinstance(rollout, RolloutFitSettings):
            raise InputError(f"rollout must be RolloutFitSettings, got {rollout!r}")
        if rollout is not None and method != "rollout":
            raise InputError(f"rollout= sets the rollout fit's weights; method is {method!r}")
        iterations = 0
        if method == "rollout":
            grid = dt * np.arange(n + n_rest, dtype=np.float64)
            affine = affine_map(self._basis, K=self._K, D=self._D, alpha=self._alpha, x0=x0,
                                goal=goal, v0=v0, tau=tau, t=grid)  # fmt: skip
            zero = np.zeros(self._n_dof)
            w, cost, residual = solve_rollout(
                affine, with_rest(x, goal, n_rest), with_rest(xd, zero, n_rest),
                with_rest(xdd, zero, n_rest), tau=tau, ridge=ridge, settings=rollout,
            )  # fmt: skip
        else:
            s = phase(t - t[0], tau, self._alpha)
            targets = forcing_target(x, xd, xdd, s, x0=x0, goal=goal, tau=tau, K=self._K,
                                     D=self._D)  # fmt: skip
            if n_rest:
                s_rest = phase(tau + dt * np.arange(1, n_rest + 1), tau, self._alpha)
                s = np.concatenate([s, s_rest])
                targets = np.vstack([targets, np.multiply.outer(s_rest, goal - x0)])
            phi = self._basis.design(s)
            if method == "lstsq":
                w = solve_lstsq(phi, targets, ridge)
            else:
                w, iterations = solve_gd(phi, targets, ridge, gd)
            residual = phi @ w - targets
            cost = float((residual**2).sum() + ridge * (w**2).sum())
        self._weights = np.ascontiguousarray(w.T)
        self._x0, self._goal, self._tau, self._v0, self._dt = x0, goal, tau, v0, dt
        self.fit_info = FitInfo(
            method=method,
            cost=cost,
            rms_residual=float(np.sqrt((residual[:n] ** 2).mean())),
            n_samples=n,
            n_rest=n_rest,
            iterations=iterations,
            ridge=ridge,
            resampled=resampled,
        )
        self.fit_info = self._reproduction(t_demo, x_demo, self.fit_info, reproduction_tol)
        return self

    def _reproduction(self, t: FloatArray, x: FloatArray, info: FitInfo, tol: float) -> FitInfo:
        """``info`` with the reproduction error of the fit's own rollout, sampled at the
        demonstration's times ``t`` (cubic Hermite interpolation of the uniform rollout's
        positions and velocities, :func:`cbopt.sampling.hermite`); a
        :class:`~cbopt.errors.FitWarning` when it exceeds ``tol`` (:meth:`fit`)."""
        rollout = self.rollout()
        times = t - t[0]
        error = hermite(rollout.t, rollout.q, rollout.v, times) - x
        span = np.ptp(x, axis=0)
        span = np.maximum(span, max(SPAN_FLOOR * float(span.max()), 1e-12))
        relative = float((np.abs(error).max(axis=0) / span).max())
        info = replace(info, reproduction_rmse=float(np.sqrt((error**2).mean())),
                       reproduction_max=float(np.abs(error).max()),
                       reproduction_error=relative, reproduction_tol=tol)  # fmt: skip
        if not info.reproduces:
            worst = int(np.argmax(np.abs(error).max(axis=0) / span))
            k = int(np.argmax(np.abs(error[:, worst])))
            warnings.warn(
                FitWarning(
                    f"the fitted DMP does not reproduce its demonstration: its rollout is "
                    f"{abs(error[k, worst]):.4g} off DOF {worst} at t = {times[k]:.4g} s, "
                    f"{relative:.3g} of that DOF's span (tolerance {tol:g}; RMS error "
                    f"{info.reproduction_rmse:.3g}): the movement may change faster than "
                    f"{self.n_basis} Gaussians can follow (give more, or smooth the "
                    "demonstration), or the given xd/xdd are not the derivatives of x"
                ),
                stacklevel=3,
            )
        return info

    def _samples(self, value: ArrayLike, name: str, n: int) -> FloatArray:
        """``value`` as finite samples of shape ``(n, n_dof)`` (``(n,)`` for one DOF)."""
        if self._n_dof == 1 and np.ndim(value) == 1:
            value = np.reshape(value, (-1, 1))
        return as_array(value, name, (n, self._n_dof))

    # ----------------------------------------------------------------- generating
    def _request(
        self,
        x0: ArrayLike | None,
        goal: ArrayLike | None,
        tau: float | None,
        v0: ArrayLike | None,
    ) -> _Run:
        """Fill in and validate start, goal, ``τ`` and initial velocity. The default initial
        velocity is the demonstration's, scaled to the new ``τ`` (zero before a fit)."""
        missing = [n for n, v in (("x0", x0), ("goal", goal), ("tau", tau)) if v is None]
        if missing and not self.is_fitted:
            raise InputError(f"this DMP has not learned a demonstration: give {', '.join(missing)}")
        x0 = self._x0 if x0 is None else as_vector(x0, "x0", self._n_dof)
        goal = self._goal if goal is None else as_vector(goal, "goal", self._n_dof)
        tau = self._tau if tau is None else positive(tau, "tau")
        if x0 is None or goal is None or tau is None:  # a fitted DMP has all three
            raise InputError(f"this DMP has not learned a demonstration: give {', '.join(missing)}")
        if v0 is not None:
            v0 = as_vector(v0, "v0", self._n_dof)
        elif self._v0 is not None and self._tau is not None:
            v0 = self._v0 * (self._tau / tau)
        else:
            v0 = np.zeros(self._n_dof)
        return _Run(x0, goal, tau, v0)

    def _grid(
        self, tau: float, dt: float | None, duration: float | None
    ) -> tuple[FloatArray, float]:
        """Uniform times ``0, dt, …`` up to the first sample at or after ``duration``
        (default ``τ``), and ``dt``, which defaults to the demonstration's step scaled by
        ``τ``."""
        if dt is None:
            if self._dt is None or self._tau is None:
                raise InputError("this DMP has not learned a demonstration: give dt")
            dt = self._dt * (tau / self._tau)
        dt = positive(dt, "dt")
        duration = tau if duration is None else positive(duration, "duration")
        n_steps = max(1, math.ceil(duration / dt - 1e-9))
        what = f"the rollout's number of samples (duration/dt = {duration:g}/{dt:g}, plus 1)"
        sizes.check_count(n_steps + 1, "MAX_SAMPLES", what)
        sizes.check_elements((n_steps + 1) * max(self.n_basis, 3 * self._n_dof),
                             f"the rollout's {n_steps + 1:,} samples")  # fmt: skip
        return dt * np.arange(n_steps + 1, dtype=np.float64), dt

    def rollout(
        self,
        x0: ArrayLike | None = None,
        goal: ArrayLike | None = None,
        tau: float | None = None,
        dt: float | None = None,
        duration: float | None = None,
        *,
        v0: ArrayLike | None = None,
        limits: MotionLimits | None = None,
        time_scaling: str = "none",
        max_rate_change: float | None = None,
        coupling: Coupling | Sequence[Coupling] | None = None,
    ) -> DMPTrajectory:
        """The whole movement from ``x0`` to ``goal`` with time scale ``tau`` on the uniform
        grid ``t = 0, dt, …`` up to ``duration`` (default ``τ``; longer shows the DMP
        settling at the goal). Defaults come from the demonstration; ``dt`` defaults to
        the demonstration's step scaled to ``tau``. Integrated exactly
        (:mod:`cbopt.dmp.integrate`).

        With ``limits`` (:class:`~cbopt.dmp.limits.MotionLimits`, e.g.
        ``MotionLimits.of(robot, joints)``) the start and the goal must lie within the
        position limits (else :class:`~cbopt.errors.LimitError`), and the rollout reports
        every stretch beyond a bound (``violations``); ``time_scaling`` (module
        :mod:`cbopt.dmp.limits`) slows it to stay within the speed and acceleration
        bounds: ``"uniform"`` (``τ`` stretched; ``duration`` is then of the stretched
        movement, default its ``τ``), ``"local"`` (the phase slowed only where a bound
        binds, its rate changing by at most ``max_rate_change`` per second of the
        movement's clock; default ``min(4/τ, ½ min ā/v̄)``) or ``"none"``.

        With ``coupling`` (one or several :class:`~cbopt.dmp.coupling.Coupling` s) the
        movement is that of an online run (:meth:`start`) stepped over the grid, each step
        with the couplings' terms (:mod:`cbopt.dmp.coupling`); limits are then checked, not
        kept (``time_scaling="none"``)."""
        if time_scaling not in TIME_SCALINGS:
            raise UnknownNameError("time scaling", str(time_scaling), TIME_SCALINGS)
        run = self._request(x0, goal, tau, v0)
        couplings = couplings_of(coupling)
        if couplings and time_scaling != "none":
            raise InputError("a rollout with couplings checks limits but cannot keep them: "
                             "give time_scaling='none'")  # fmt: skip
        if limits is None:
            if time_scaling != "none":
                raise InputError(f"time_scaling={time_scaling!r} needs limits")
            return self._rollout(run, dt, duration, couplings)
        if not isinstance(limits, MotionLimits) or limits.n_dof != self._n_dof:
            raise InputError(f"limits must be MotionLimits of {self._n_dof} DOF, got {limits!r}")
        limits.check_positions(run.x0, "x0")
        limits.check_positions(run.goal, "goal")
        nominal = self._rollout(run, dt, duration, couplings)
        if time_scaling == "uniform":
            scale = 1.0
            for _ in range(3):  # the stretched grid samples the peaks elsewhere: re-check
                factor = limits.uniform_scale(nominal)
                if factor <= 1.0 + 1e-12:
                    break
                scale *= factor * (1.0 + 1e-6)
                stretched = run._replace(tau=run.tau * scale, v0=run.v0 / scale)
                nominal = self._rollout(stretched, dt, None if duration is None
                                        else duration * scale)  # fmt: skip
            traj = nominal
        elif time_scaling == "local":
            step = float(nominal.t[1] - nominal.t[0]) if nominal.n_steps > 1 else run.tau
            change = max_rate_change
            if change is None:
                with np.errstate(divide="ignore", invalid="ignore"):
                    ratio = np.nanmin(limits.acceleration / limits.velocity)
                change = min(4.0 / run.tau, 0.5 * float(ratio))
            change = positive(change, "max_rate_change")
            rate = limits.phase_rate(nominal, change) * (1.0 - 5e-3)  # margin for sampling
            rate[rate >= 1.0 - 5e-3] = 1.0  # where nothing binds, the movement's own pace
            if (rate == 1.0).all():
                traj, scale = nominal, 1.0
            else:
                t, t_m, x, v, a = retime_locally(nominal, rate, step)
                traj = DMPTrajectory(t, x, v, a, s=phase(t_m, run.tau, self._alpha))
                scale = float(t[-1] / nominal.t[-1]) if nominal.t[-1] > 0 else 1.0
        else:
            traj, scale = nominal, 1.0
        return replace(traj, time_scale=scale, violations=limits.violations(traj))

    def _rollout(
        self,
        run: _Run,
        dt: float | None,
        duration: float | None,
        couplings: tuple[Coupling, ...] = (),
    ) -> DMPTrajectory:
        """The rollout of one validated request (:meth:`rollout`)."""
        t, dt = self._grid(run.tau, dt, duration)
        if couplings:
            return self._stepped(run, t, dt, couplings)
        s = phase(t, run.tau, self._alpha)
        disc = discretise(self._K, self._D, run.tau, dt)
        with np.errstate(over="ignore", invalid="ignore"):
            u = self._basis.design(s) @ self._weights.T
            u += np.multiply.outer(s, run.x0 - run.goal)
            u += run.goal
            x, v = integrate(disc, run.x0, run.v0, u)
            a = accelerations(u, x, v, self._K, self._D, run.tau)
        if not (np.isfinite(x).all() and np.isfinite(v).all() and np.isfinite(a).all()):
            raise NumericalError(
                f"the rollout with τ = {run.tau:g} s and dt = {dt:g} s overflows (its "
                f"accelerations scale as K/τ² = {self._K / run.tau**2:g}, its positions with "
                "the weights and the span from x0 to the goal); expected a τ, a goal and "
                "weights of the demonstration's order of magnitude"
            )
        return DMPTrajectory(t, x, v, a, s=s)

    def _stepped(
        self, run: _Run, t: FloatArray, dt: float, couplings: tuple[Coupling, ...]
    ) -> DMPTrajectory:
        """The movement of an online run with ``couplings`` stepped over the grid ``t``."""
        online = DMPRun(self._basis, self._weights, K=self._K, D=self._D, alpha=self._alpha,
                        x0=run.x0, goal=run.goal, tau=run.tau, v0=run.v0, history_length=1,
                        coupling=couplings)  # fmt: skip
        x, v, a = (np.empty((t.size, self._n_dof)) for _ in range(3))
        s = np.empty(t.size)
        x[0], v[0], s[0] = run.x0, run.v0, 1.0
        f1 = self._basis.design(np.ones(1))[0] @ self._weights.T  # u(1) = x0 + f(1)
        a[0] = accelerations(run.x0 + f1, run.x0, run.v0, self._K, self._D, run.tau)
        for k in range(1, t.size):
            x[k], v[k], a[k] = online.step(dt)
            s[k] = online.s
        return DMPTrajectory(t, x, v, a, s=s)

    def affine_rollout(
        self,
        x0: ArrayLike | None = None,
        goal: ArrayLike | None = None,
        tau: float | None = None,
        dt: float | None = None,
        duration: float | None = None,
        *,
        v0: ArrayLike | None = None,
    ) -> AffineRollout:
        """The rollout of :meth:`rollout` (same arguments) as the affine map of the weights
        it is: ``x = Sx w + ox`` (:class:`AffineRollout`); ``evaluate(self.weights)``
        equals :meth:`rollout` to rounding."""
        run = self._request(x0, goal, tau, v0)
        t, _ = self._grid(run.tau, dt, duration)
        return affine_map(self._basis, K=self._K, D=self._D, alpha=self._alpha, x0=run.x0,
                          goal=run.goal, v0=run.v0, tau=run.tau, t=t)  # fmt: skip

    # ----------------------------------------------------------------- online
    def start(
        self,
        x0: ArrayLike | None = None,
        goal: ArrayLike | None = None,
        tau: float | None = None,
        *,
        v0: ArrayLike | None = None,
        history_length: int = DEFAULT_HISTORY_LENGTH,
        limits: MotionLimits | None = None,
        coupling: Coupling | Sequence[Coupling] | None = None,
    ) -> DMPRun:
        """A new online run (:class:`~cbopt.dmp.online.DMPRun`) from ``x0`` towards
        ``goal`` with time scale ``tau`` (defaults as in :meth:`rollout`), at phase
        ``s = 1`` and clock ``t = 0``.

        The run copies the current weights: any number of runs may be going at once, and
        none is affected by a later change of this DMP. It keeps the last
        ``history_length`` states (default 1000,
        :data:`~cbopt.dmp.history.DEFAULT_HISTORY_LENGTH`), the current one included, for
        :meth:`DMPRun.state_at` and :meth:`DMPRun.restore`. With ``limits`` the start and
        the goal must lie within the position limits, and every step's phase rate is capped
        to keep the speed and acceleration bounds (:class:`~cbopt.dmp.online.DMPRun`).
        ``coupling`` (one or several :class:`~cbopt.dmp.coupling.Coupling` s) adds their
        terms to every step (:mod:`cbopt.dmp.coupling`).
        """
        run = self._request(x0, goal, tau, v0)
        if limits is not None:
            if not isinstance(limits, MotionLimits) or limits.n_dof != self._n_dof:
                raise InputError(
                    f"limits must be MotionLimits of {self._n_dof} DOF, got {limits!r}"
                )
            limits.check_positions(run.x0, "x0")
            limits.check_positions(run.goal, "goal")
        return DMPRun(
            self._basis,
            self._weights,
            K=self._K,
            D=self._D,
            alpha=self._alpha,
            x0=run.x0,
            goal=run.goal,
            tau=run.tau,
            v0=run.v0,
            history_length=history_length,
            limits=limits,
            coupling=couplings_of(coupling),
        )

    # ----------------------------------------------------------------- copies and parts
    def copy(
        self,
        *,
        weights: ArrayLike | None = None,
        x0: ArrayLike | None = None,
        goal: ArrayLike | None = None,
        tau: float | None = None,
        v0: ArrayLike | None = None,
        dt: float | None = None,
    ) -> DMP:
        """An independent copy, with any of its learned quantities replaced: the weights
        ``(n_dof, n_basis)``, the movement's start ``x0``, ``goal``, ``tau``, initial
        velocity ``v0`` and sampling step ``dt`` (e.g. the optimised movement of
        :func:`~cbopt.dmp.optimize.optimize_energy`, or the step of its grid). A copy
        whose weights or movement changed no longer has the fit's :attr:`fit_info`."""
        new = DMP.__new__(DMP)
        new.__dict__.update(self.__dict__)
        for name in ("_weights", "_x0", "_goal", "_v0"):
            value = getattr(self, name)
            setattr(new, name, None if value is None else value.copy())
        if weights is not None:
            new.weights = weights
        if x0 is not None or goal is not None or tau is not None or v0 is not None:
            if not self.is_fitted and (x0 is None or goal is None or tau is None):
                raise InputError("a DMP that has not learned needs x0, goal and tau together")
            new._x0 = self._x0 if x0 is None else as_vector(x0, "x0", self._n_dof).copy()
            new._goal = self._goal if goal is None else as_vector(goal, "goal", self._n_dof).copy()
            new._tau = self._tau if tau is None else positive(tau, "tau")
            zero = np.zeros(self._n_dof)
            new._v0 = (self._v0 if self._v0 is not None else zero) if v0 is None else (
                as_vector(v0, "v0", self._n_dof).copy()
            )  # fmt: skip
        if dt is not None:
            new._dt = positive(dt, "dt")
        if weights is not None or x0 is not None or goal is not None or tau is not None:
            new.fit_info = None
        return new

    def _dof_index(self, index: ArrayLike) -> np.ndarray:
        idx = np.asarray(index)
        if idx.ndim != 1 or idx.size == 0 or not np.issubdtype(idx.dtype, np.integer):
            raise InputError(f"index must be a non-empty vector of DOF indices, got {index!r}")
        if idx.min() < 0 or idx.max() >= self._n_dof or np.unique(idx).size != idx.size:
            raise InputError(
                f"index {idx.tolist()} must hold distinct DOF indices in [0, {self._n_dof - 1}]"
            )
        return idx

    def select_dof(self, index: ArrayLike) -> DMP:
        """The DMP of some of this DMP's DOF (``index`` into ``0 … n_dof − 1``, in the
        order given). Each DOF of a DMP is learned on its own (the phase is shared), so this
        is the DMP those DOF would have learned alone."""
        idx = self._dof_index(index)
        part = self.copy()
        part._n_dof = int(idx.size)
        part._weights = self._weights[idx].copy()
        for name in ("_x0", "_goal", "_v0"):
            value = getattr(self, name)
            setattr(part, name, None if value is None else value[idx].copy())
        part.fit_info = None
        return part

    def replace_dof(self, index: ArrayLike, part: DMP) -> DMP:
        """A copy of this DMP whose DOF ``index`` take the weights of ``part`` (a DMP of
        ``len(index)`` DOF with the same basis, ``K``, ``D``, ``α`` and, when both are
        fitted, the same ``τ``): e.g. one arm's weights re-optimised, put back into the
        two-arm movement. Start, goal and the sampling step stay this DMP's."""
        idx = self._dof_index(index)
        if not isinstance(part, DMP) or part.n_dof != idx.size:
            raise InputError(f"part must be a DMP of {idx.size} DOF, got {part!r}")
        same = (
            part.n_basis == self.n_basis
            and np.array_equal(part.basis.centres, self._basis.centres)
            and np.array_equal(part.basis.widths, self._basis.widths)
            and (part.K, part.D, part.alpha) == (self._K, self._D, self._alpha)
        )
        if not same or (part.tau is not None and self._tau is not None and part.tau != self._tau):
            raise InputError(
                "part must share this DMP's basis, K, D, alpha and tau to replace its DOF"
            )
        merged = self.copy()
        merged._weights[idx] = part._weights
        merged.fit_info = None
        return merged

    # ----------------------------------------------------------------- persistence
    def to_dict(self) -> dict[str, Any]:
        """A JSON-safe description (plain lists and floats) from which :meth:`from_dict`
        rebuilds a DMP whose rollouts are identical bit for bit."""

        def arr(a: FloatArray | None) -> list | None:
            return None if a is None else a.tolist()

        return {
            "format": _FORMAT,
            "n_dof": self._n_dof,
            "n_basis": self.n_basis,
            "K": self._K,
            "D": self._D,
            "alpha": self._alpha,
            "overlap": self._overlap,
            "centres": arr(self._basis.centres),
            "widths": arr(self._basis.widths),
            "weights": arr(self._weights),
            "x0": arr(self._x0),
            "goal": arr(self._goal),
            "tau": self._tau,
            "v0": arr(self._v0),
            "dt": self._dt,
        }

    @classmethod
    def from_dict(cls, data: Mapping[str, Any]) -> DMP:
        """Rebuild a DMP from :meth:`to_dict`'s output."""
        if not isinstance(data, Mapping) or data.get("format") != _FORMAT:
            got = data.get("format") if isinstance(data, Mapping) else type(data).__name__
            raise InputError(f"expected a mapping with format {_FORMAT!r}, got {got!r}")
        try:
            dmp = cls(
                data["n_dof"],
                data["n_basis"],
                K=data["K"],
                D=data["D"],
                alpha=data["alpha"],
                overlap=data["overlap"],
            )
            basis = Basis(data["centres"], data["widths"])
            if basis.n_basis != dmp.n_basis:
                raise InputError(
                    f"DMP description: n_basis is {dmp.n_basis} but it has {basis.n_basis} "
                    "centres; expected as many centres (and widths) as n_basis"
                )
            dmp._basis = basis
            dmp.weights = data["weights"]
            if data["tau"] is not None:
                dmp._x0 = as_vector(data["x0"], "x0", dmp.n_dof)
                dmp._goal = as_vector(data["goal"], "goal", dmp.n_dof)
                dmp._tau = positive(data["tau"], "tau")
                dmp._v0 = as_vector(data["v0"], "v0", dmp.n_dof)
                dmp._dt = positive(data["dt"], "dt")
        except KeyError as exc:
            raise InputError(f"DMP description lacks the entry {exc.args[0]!r}") from exc
        return dmp

    def __repr__(self) -> str:
        fitted = f", tau={self._tau:g}" if self._tau is not None else ", not fitted"
        return (
            f"DMP(n_dof={self._n_dof}, n_basis={self.n_basis}, K={self._K:g}, "
            f"D={self._D:g}, alpha={self._alpha:g}{fitted})"
        )

r"""One DMP from several demonstrations (notation: :mod:`cbopt.dmp`).

Each demonstration ``k = 1 … N`` (its own duration ``τ_k``, start ``x0_k`` and goal
``g_k``) is learned on its own by :meth:`cbopt.dmp.DMP.fit` with the same basis and gains.
The weights are functions of the phase ``s``, which normalises every demonstration's time
to its own ``τ_k``: demonstrations of one movement played at different speeds give the
same weights, so the weights ``w_k`` ``(n_dof, n_basis)`` of different demonstrations are
comparable sample by sample. Two models of them:

- :class:`DMPDistribution`: their mean and spread (as in probabilistic movement
  primitives, Paraschos et al. 2013, here over DMP weights)::

      w̄ = (1/N) Σ_k w_k,    Σ_w = (1/(N − 1)) Σ_k (w_k − w̄)(w_k − w̄)ᵀ   (flattened w)

  the mean DMP (:meth:`DMPDistribution.dmp`) and DMPs drawn from ``N(w̄, Σ_w)``
  (:meth:`DMPDistribution.sample`);
- :class:`ConditionedDMP`: the weights, start, goal and duration as a linear regression
  on a task parameter ``c`` (default: the goal), in the spirit of Ude et al.'s (2010)
  generalisation of DMPs from example movements, with a ridge ``λ`` on the slopes::

      [w, x0, g, τ](c) = A [1; c],   A = argmin Σ_k ‖A [1; c_k] − [w_k, x0_k, g_k, τ_k]‖²
                                             + λ ‖A_slopes‖²

  so a new ``c`` gives the movement the demonstrations suggest (:meth:`ConditionedDMP.dmp`)
  rather than one demonstration's shape moved to a new goal.

References
----------
A. Paraschos, C. Daniel, J. Peters, G. Neumann (2013). Probabilistic movement primitives.
NeurIPS 2013.

A. Ude, A. Gams, T. Asfour, J. Morimoto (2010). Task-specific generalization of discrete
and periodic dynamic movement primitives. IEEE Transactions on Robotics 26(5), 800–815.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from cbopt.checks import FloatArray, as_array, positive, seed_of
from cbopt.dmp.basis import DEFAULT_ALPHA, DEFAULT_OVERLAP
from cbopt.dmp.dmp import DEFAULT_K, DMP
from cbopt.errors import InputError
from cbopt.trajectory import Trajectory

Demonstration = Trajectory | tuple[ArrayLike, ArrayLike]
"""A demonstration: a :class:`~cbopt.trajectory.Trajectory` or the arrays ``(t, x)``."""


class _Demonstrations:
    """What both models share: the template DMP and the per-demonstration fits."""

    FORMAT = ""

    def __init__(
        self,
        n_dof: int,
        n_basis: int = 50,
        K: float = DEFAULT_K,
        D: float | None = None,
        alpha: float = DEFAULT_ALPHA,
        overlap: float = DEFAULT_OVERLAP,
    ) -> None:
        self._template = DMP(n_dof, n_basis, K=K, D=D, alpha=alpha, overlap=overlap)
        self.dmps: tuple[DMP, ...] = ()
        """The DMP of each demonstration, fitted on its own."""

    @property
    def n_dof(self) -> int:
        """Number of DOF."""
        return self._template.n_dof

    @property
    def n_basis(self) -> int:
        """Gaussians per DOF."""
        return self._template.n_basis

    @property
    def n_demonstrations(self) -> int:
        """Number of demonstrations learned."""
        return len(self.dmps)

    def _fit_all(self, demonstrations: Sequence[Demonstration], minimum: int,
                 options: dict[str, Any]) -> None:  # fmt: skip
        if isinstance(demonstrations, Trajectory):
            raise InputError("demonstrations must be a sequence of Trajectory or (t, x) pairs")
        demos = list(demonstrations)
        if len(demos) < minimum:
            raise InputError(f"{type(self).__name__} needs at least {minimum} demonstrations, "
                             f"got {len(demos)}")  # fmt: skip
        fitted = []
        for k, demo in enumerate(demos):
            dmp = self._template.copy()
            if isinstance(demo, Trajectory):
                dmp.fit(demo, **options)
            elif isinstance(demo, tuple) and len(demo) == 2:
                dmp.fit(demo[0], demo[1], **options)
            else:
                raise InputError(f"demonstration {k} must be a Trajectory or a (t, x) pair, "
                                 f"got {type(demo).__name__}")  # fmt: skip
            fitted.append(dmp)
        self.dmps = tuple(fitted)

    def _stack(self) -> dict[str, FloatArray]:
        """The learned quantities of every demonstration, stacked along axis 0."""
        dmps = self.dmps

        def column(name: str) -> FloatArray:
            return np.array([getattr(d, name) for d in dmps], dtype=np.float64)

        tau = column("tau")
        return {"weights": np.array([d.weights for d in dmps]), "x0": column("x0"),
                "goal": column("goal"), "tau": tau, "v0_tau": column("v0") * tau[:, None],
                "dt_tau": column("dt") / tau}  # fmt: skip

    def _make(self, weights: FloatArray, x0: FloatArray, goal: FloatArray, tau: float,
              v0_tau: FloatArray, step: float) -> DMP:  # fmt: skip
        """A DMP of the template's basis with these weights and movement: its initial
        velocity ``v0_tau / τ`` and sampling step ``step · τ`` (the demonstrations' phase-
        normalised ones)."""
        tau = positive(tau, "tau")
        return self._template.copy(weights=weights, x0=x0, goal=goal, tau=tau, v0=v0_tau / tau,
                                   dt=step * tau)  # fmt: skip

    def _base_dict(self) -> dict[str, Any]:
        return {"format": self.FORMAT, "template": self._template.to_dict(),
                "dmps": [d.to_dict() for d in self.dmps]}  # fmt: skip

    @classmethod
    def _from_base(cls, data: Mapping[str, Any]) -> Any:
        if not isinstance(data, Mapping) or data.get("format") != cls.FORMAT:
            got = data.get("format") if isinstance(data, Mapping) else type(data).__name__
            raise InputError(f"expected a mapping with format {cls.FORMAT!r}, got {got!r}")
        new = cls.__new__(cls)
        try:
            new._template = DMP.from_dict(data["template"])
            new.dmps = tuple(DMP.from_dict(d) for d in data["dmps"])
        except KeyError as exc:
            raise InputError(f"description lacks the entry {exc.args[0]!r}") from exc
        return new


class DMPDistribution(_Demonstrations):
    """The mean and spread of the weights of ``N ≥ 2`` demonstrations (module docstring).

    ``n_dof``, ``n_basis``, ``K``, ``D``, ``alpha`` and ``overlap``: as for
    :class:`~cbopt.dmp.DMP` (the DOF, the Gaussians per DOF, the gains, the phase decay and
    the basis overlap; same defaults).
    """

    FORMAT = "cbopt.dmp.DMPDistribution/1"

    def fit(self, demonstrations: Sequence[Demonstration], **options: Any) -> DMPDistribution:
        """Learn each demonstration (``options`` as :meth:`cbopt.dmp.DMP.fit`'s) and their
        weights' mean and covariance; returns ``self``."""
        self._fit_all(demonstrations, 2, options)
        return self

    def _required(self) -> dict[str, FloatArray]:
        if not self.dmps:
            raise InputError("this DMPDistribution has not learned its demonstrations: fit it")
        return self._stack()

    @property
    def mean(self) -> FloatArray:
        """Mean weights ``w̄`` ``(n_dof, n_basis)``."""
        return self._required()["weights"].mean(axis=0)

    @property
    def covariance(self) -> FloatArray:
        """Covariance ``Σ_w`` of the flattened weights ``(n_dof·n_basis, n_dof·n_basis)``
        (row-major: DOF by DOF)."""
        w = self._required()["weights"].reshape(self.n_demonstrations, -1)
        return np.atleast_2d(np.cov(w, rowvar=False))

    @property
    def std(self) -> FloatArray:
        """Standard deviation of each weight ``(n_dof, n_basis)``."""
        return self._required()["weights"].std(axis=0, ddof=1)

    def dmp(
        self,
        weights: ArrayLike | None = None,
        *,
        x0: ArrayLike | None = None,
        goal: ArrayLike | None = None,
        tau: float | None = None,
    ) -> DMP:
        """A DMP with ``weights`` (default the mean), from ``x0`` to ``goal`` in ``tau``
        (defaults: the demonstrations' means)."""
        stack = self._required()
        w = stack["weights"].mean(axis=0) if weights is None else weights
        return self._make(
            as_array(w, "weights", (self.n_dof, self.n_basis)),
            stack["x0"].mean(axis=0) if x0 is None else as_array(x0, "x0", (self.n_dof,)),
            stack["goal"].mean(axis=0) if goal is None else as_array(goal, "goal", (self.n_dof,)),
            float(stack["tau"].mean()) if tau is None else tau,
            stack["v0_tau"].mean(axis=0),
            float(stack["dt_tau"].mean()),
        )

    def sample(self, n: int = 1, *, seed: int | None = None, **movement: Any) -> list[DMP]:
        """``n`` DMPs with weights drawn from ``N(w̄, Σ_w)`` (``seed``: a reproducible draw;
        ``movement``: ``x0``, ``goal``, ``tau`` as :meth:`dmp`)."""
        rng = np.random.default_rng(seed_of(seed))
        draws = rng.multivariate_normal(self.mean.ravel(), self.covariance, size=int(n),
                                        method="eigh")  # fmt: skip
        return [self.dmp(w.reshape(self.n_dof, self.n_basis), **movement) for w in draws]

    def to_dict(self) -> dict[str, Any]:
        """A JSON-safe description (:meth:`from_dict` rebuilds it exactly)."""
        return self._base_dict()

    @classmethod
    def from_dict(cls, data: Mapping[str, Any]) -> DMPDistribution:
        """Rebuild from :meth:`to_dict`'s output."""
        return cls._from_base(data)


class ConditionedDMP(_Demonstrations):
    """Weights, start, goal and duration as a linear regression on a task parameter
    (module docstring).

    ``n_dof``, ``n_basis``, ``K``, ``D``, ``alpha`` and ``overlap``: as for
    :class:`~cbopt.dmp.DMP` (the DOF, the Gaussians per DOF, the gains, the phase decay and
    the basis overlap; same defaults).
    """

    FORMAT = "cbopt.dmp.ConditionedDMP/1"

    def fit(
        self,
        demonstrations: Sequence[Demonstration],
        contexts: ArrayLike | None = None,
        *,
        context_ridge: float = 1e-9,
        **options: Any,
    ) -> ConditionedDMP:
        """Learn each demonstration (``options`` as :meth:`cbopt.dmp.DMP.fit`'s) and the
        regression on ``contexts`` ``(N, m)`` (default each demonstration's goal, ``m =
        n_dof``), ridge ``context_ridge`` on the slopes (scaled by the contexts'
        variance); returns ``self``."""
        self._fit_all(demonstrations, 2, options)
        stack = self._stack()
        c = stack["goal"] if contexts is None else contexts
        if np.ndim(c) == 1:
            c = np.reshape(c, (-1, 1))
        c = as_array(c, "contexts", (len(self.dmps), None))
        self._contexts = c
        self._ridge = positive(context_ridge, "context_ridge", allow_zero=True)
        self._solve()
        return self

    def _solve(self) -> None:
        stack, c = self._stack(), self._contexts
        n = c.shape[0]
        targets = np.hstack([stack["weights"].reshape(n, -1), stack["x0"], stack["goal"],
                             stack["tau"][:, None], stack["v0_tau"],
                             stack["dt_tau"][:, None]])  # fmt: skip
        mean, scale = c.mean(axis=0), c.std(axis=0)
        scale[scale == 0] = 1.0
        X = np.hstack([np.ones((n, 1)), (c - mean) / scale])
        penalty = np.diag(np.r_[0.0, np.full(c.shape[1], self._ridge * n)])
        self._center, self._scale = mean, scale
        self._coefficients = np.linalg.lstsq(X.T @ X + penalty, X.T @ targets, rcond=None)[0]

    @property
    def n_context(self) -> int:
        """Size of the task parameter."""
        return int(self._required_contexts().shape[1])

    def _required_contexts(self) -> FloatArray:
        if not self.dmps:
            raise InputError("this ConditionedDMP has not learned its demonstrations: fit it")
        return self._contexts

    def dmp(
        self,
        context: ArrayLike,
        *,
        x0: ArrayLike | None = None,
        goal: ArrayLike | None = None,
        tau: float | None = None,
    ) -> DMP:
        """The DMP the demonstrations suggest for the task parameter ``context`` ``(m,)``:
        its regressed weights, start, goal and duration, any of ``x0``, ``goal``, ``tau``
        replaced."""
        m = self.n_context
        c = as_array(np.atleast_1d(np.asarray(context, dtype=np.float64)), "context", (m,))
        row = np.r_[1.0, (c - self._center) / self._scale] @ self._coefficients
        k, d = self.n_dof * self.n_basis, self.n_dof
        weights = row[:k].reshape(self.n_dof, self.n_basis)
        start = row[k : k + d] if x0 is None else as_array(x0, "x0", (d,))
        end = row[k + d : k + 2 * d] if goal is None else as_array(goal, "goal", (d,))
        duration = float(row[k + 2 * d]) if tau is None else tau
        v0_tau = row[k + 2 * d + 1 : k + 3 * d + 1]
        return self._make(weights, start, end, duration, v0_tau, float(row[-1]))

    def to_dict(self) -> dict[str, Any]:
        """A JSON-safe description (:meth:`from_dict` rebuilds it exactly)."""
        return {**self._base_dict(), "contexts": self._required_contexts().tolist(),
                "context_ridge": self._ridge}  # fmt: skip

    @classmethod
    def from_dict(cls, data: Mapping[str, Any]) -> ConditionedDMP:
        """Rebuild from :meth:`to_dict`'s output."""
        new = cls._from_base(data)
        try:
            new._contexts = as_array(data["contexts"], "contexts", (len(new.dmps), None))
            new._ridge = positive(data["context_ridge"], "context_ridge", allow_zero=True)
        except KeyError as exc:
            raise InputError(f"description lacks the entry {exc.args[0]!r}") from exc
        new._solve()
        return new

r"""Coupling terms: what the world adds to a running DMP (notation: :mod:`cbopt.dmp`).

A coupling term changes a DMP while it runs, through two channels of the same interface
(:class:`Coupling`), evaluated at the state ``(t, s, x, ẋ)`` at the start of each step
(:class:`CouplingState`; ``ẋ`` on the movement's own clock)::

    τ² ẍ = K (u(s) − x) − D τ ẋ + τ² Σ_c a_c(t, s, x, ẋ)      an acceleration added to ẍ
    τ ṡ  = −α s · Π_c r_c(t, s, x, ẋ)                          a factor on the phase rate

The acceleration term is Hoffmann et al.'s (2009) coupling ``p(x, v)`` of the
transformation system ``τ v̇ = K (g − x) − D v − K (g − x0) s + K f(s) + p`` written for
``ẍ`` (``a = p/τ²``, in the units of ``x`` per s²). The rate term slows the canonical
system and, with it, the whole movement (the step's length ``h = ρ dt`` on the movement's
clock shrinks): Ijspeert et al.'s (2013) phase stopping ``τ ṡ = −α s / (1 + α_px ‖x̃ −
x‖²)`` is the factor ``r = 1/(1 + α_px ‖x̃ − x‖²)``. A factor of 0 holds the movement.

In an online run (:meth:`cbopt.dmp.DMP.start` with ``coupling=``) each term is held
over the step it was evaluated for (zero-order hold). A held acceleration ``a`` is the
attractor shifted by ``τ² a / K`` over the step, so the exact discretisation of
:mod:`cbopt.dmp.integrate` stays exact for it. A rollout with couplings
(:meth:`cbopt.dmp.DMP.rollout`) steps such a run over its grid.

Built in: :class:`PhaseStopping` (Ijspeert et al. 2013) and :class:`SphereObstacle`, a
repulsive potential field around a sphere (Khatib 1986). A user-written coupling
subclasses :class:`Coupling` and overrides :meth:`~Coupling.acceleration`,
:meth:`~Coupling.rate` or both (and :meth:`~Coupling.observe` if it reads the measured
state): it plugs in the same way.

References
----------
H. Hoffmann, P. Pastor, D.-H. Park, S. Schaal (2009). Biologically-inspired dynamical
systems for movement generation: automatic real-time goal adaptation and obstacle
avoidance. ICRA 2009, 2587–2592.

O. Khatib (1986). Real-time obstacle avoidance for manipulators and mobile robots. The
International Journal of Robotics Research 5(1), 90–98.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from typing import Any, NamedTuple

import numpy as np
from numpy.typing import ArrayLike

from cbopt.checks import FloatArray, as_array, as_vector, positive
from cbopt.errors import InputError, ShapeError


class CouplingState(NamedTuple):
    """The DMP's state a coupling term is evaluated at (the start of a step): the run's
    clock ``t`` (s), the phase ``s``, the position ``x`` and the velocity ``v = ẋ`` on the
    movement's clock, each ``(n_dof,)`` and read-only."""

    t: float
    s: float
    x: FloatArray
    v: FloatArray


class Coupling:
    """A coupling term (module docstring): by default neither channel does anything.

    Subclasses override :meth:`acceleration` (``(n_dof,)``, added to ``ẍ``, units of
    ``x``/s²), :meth:`rate` (a factor ≥ 0 on the phase rate) or both; a term that reads
    the measured state receives it through :meth:`observe` (the executor calls
    :meth:`cbopt.dmp.DMPRun.observe` every tick).
    """

    def acceleration(self, state: CouplingState) -> FloatArray | None:
        """The acceleration added to ``ẍ`` over the coming step (``None``: none)."""
        return None

    def rate(self, state: CouplingState) -> float:
        """The factor on the phase rate over the coming step (1: unchanged, 0: held)."""
        return 1.0

    def observe(self, measured: FloatArray) -> None:
        """The measured positions ``(n_dof,)`` of the DMP's DOF (ignored by default)."""


def couplings_of(coupling: Coupling | Sequence[Coupling] | None) -> tuple[Coupling, ...]:
    """``coupling`` (one, several or none) as a tuple of :class:`Coupling` s."""
    if coupling is None:
        return ()
    items = (coupling,) if isinstance(coupling, Coupling) else tuple(coupling)
    for item in items:
        if not isinstance(item, Coupling):
            raise InputError(
                f"a coupling must be a cbopt.dmp.Coupling (subclass it to write one), got "
                f"{type(item).__name__}"
            )
    return items


def _indices(dof: ArrayLike | None, name: str) -> np.ndarray | None:
    if dof is None:
        return None
    idx = np.asarray(dof)
    if idx.ndim != 1 or idx.size == 0 or not np.issubdtype(idx.dtype, np.integer) or (
        idx.min() < 0
    ) or np.unique(idx).size != idx.size:  # fmt: skip
        raise InputError(f"{name} must be distinct DOF indices ≥ 0, got {dof!r}")
    return idx.astype(np.intp)


class PhaseStopping(Coupling):
    """Phase stopping on the tracking error (Ijspeert et al. 2013)::

        r = 1 / (1 + α_px ‖x̃ − x‖²)

    with ``x̃`` the measured position (:meth:`observe`) and ``x`` the DMP's, over the DOF
    ``dof`` (default all). ``gain`` is ``α_px`` (1/unit²): an error ``e`` slows the
    movement ``1 + α_px e²`` times, so to bring the phase to 1 % of its pace within one
    tick of a hold at speed ``v`` and tick ``dt``, choose ``α_px ≥ 99 / (v dt)²``; an
    error of the tracking's own size ``e_0`` costs ``α_px e_0²`` of the pace. Until the
    first observation the rate is unchanged.
    """

    FORMAT = "cbopt.dmp.PhaseStopping/1"

    def __init__(self, gain: float, *, dof: ArrayLike | None = None) -> None:
        self.gain = positive(gain, "gain")
        self.dof = _indices(dof, "dof")
        self.measured: FloatArray | None = None

    def observe(self, measured: FloatArray) -> None:
        measured = as_array(measured, "measured positions", (None,))
        if self.dof is not None and self.dof.max() >= measured.size:
            raise ShapeError(
                f"phase stopping on DOF {self.dof.tolist()} needs at least "
                f"{self.dof.max() + 1} measured positions, got {measured.size}"
            )
        self.measured = measured.copy()

    def error(self, x: FloatArray) -> float:
        """``‖x̃ − x‖`` over :attr:`dof` (0 before the first observation)."""
        if self.measured is None:
            return 0.0
        if self.measured.size != x.size:
            raise ShapeError(
                f"the measured positions have {self.measured.size} DOF, the DMP {x.size}"
            )
        d = self.measured - x if self.dof is None else self.measured[self.dof] - x[self.dof]
        return math.sqrt(float(d @ d))

    def rate(self, state: CouplingState) -> float:
        e = self.error(state.x)
        return 1.0 / (1.0 + self.gain * e * e)

    def to_dict(self) -> dict[str, Any]:
        """A JSON-safe description (:func:`coupling_from_dict` rebuilds it)."""
        dof = None if self.dof is None else self.dof.tolist()
        return {"format": self.FORMAT, "gain": self.gain, "dof": dof}

    def __repr__(self) -> str:
        return f"PhaseStopping(gain={self.gain:g}, dof={self.dof})"


class SphereObstacle(Coupling):
    """A repulsive potential field around a sphere (Khatib 1986, FIRAS) on three
    position DOF ``dof`` (default the first three: a Cartesian DMP's position, or a
    3-DOF point DMP)::

        ρ = ‖x − o‖ − (r + c)                         distance to the clearance surface
        U = ½ η (1/ρ − 1/ρ0)²     for 0 < ρ < ρ0       (0 beyond the influence ρ0)
        a = −∇U = η (1/ρ − 1/ρ0) (1/ρ²) n,   n = (x − o)/‖x − o‖

    with centre ``o``, radius ``r``, ``clearance`` ``c`` (m) and ``influence`` ``ρ0``
    (m). ``gain`` is the repulsion (m/s²) halfway into the influence zone,
    ``a(ρ0/2) = 4 η / ρ0³``. The potential grows without bound at the clearance surface,
    so a movement that starts outside it stays outside (the tests measure it in steps of
    1 ms); within ``ρ0/1000`` of the surface (or past it) ``ρ`` is floored there. Being a
    gradient, the field has no preferred side: a movement aimed exactly at the centre is
    held in front of the sphere (a local minimum), one that passes beside the centre is
    pushed around the sphere and on to its goal, where the field is zero.
    """

    FORMAT = "cbopt.dmp.SphereObstacle/1"

    def __init__(
        self,
        centre: ArrayLike,
        radius: float,
        *,
        clearance: float = 0.0,
        influence: float = 0.05,
        gain: float = 10.0,
        dof: ArrayLike = (0, 1, 2),
    ) -> None:
        self.centre = as_vector(centre, "centre", 3).copy()
        self.radius = positive(radius, "radius")
        self.clearance = positive(clearance, "clearance", allow_zero=True)
        self.influence = positive(influence, "influence")
        self.gain = positive(gain, "gain")
        idx = _indices(dof, "dof")
        if idx is None or idx.size != 3:
            raise InputError(f"a sphere obstacle acts on three position DOF, got dof={dof!r}")
        self.dof = idx
        self._eta = self.gain * self.influence**3 / 4.0

    def distance(self, x: FloatArray) -> float:
        """``‖x − o‖ − r``: the distance of the point ``x[dof]`` to the sphere's surface."""
        return float(np.linalg.norm(x[self.dof] - self.centre)) - self.radius

    def acceleration(self, state: CouplingState) -> FloatArray | None:
        x = state.x
        if self.dof.max() >= x.size:
            raise ShapeError(
                f"the sphere obstacle acts on DOF {self.dof.tolist()}, the DMP has {x.size}"
            )
        offset = x[self.dof] - self.centre
        norm = float(np.linalg.norm(offset))
        rho = norm - self.radius - self.clearance
        if rho >= self.influence:
            return None
        rho = max(rho, 1e-3 * self.influence)
        magnitude = self._eta * (1.0 / rho - 1.0 / self.influence) / (rho * rho)
        direction = offset / norm if norm > 0 else np.array([0.0, 0.0, 1.0])
        out = np.zeros(x.size)
        out[self.dof] = magnitude * direction
        return out

    def to_dict(self) -> dict[str, Any]:
        """A JSON-safe description (:func:`coupling_from_dict` rebuilds it)."""
        return {"format": self.FORMAT, "centre": self.centre.tolist(), "radius": self.radius,
                "clearance": self.clearance, "influence": self.influence, "gain": self.gain,
                "dof": self.dof.tolist()}  # fmt: skip

    def __repr__(self) -> str:
        return (
            f"SphereObstacle(centre={self.centre.tolist()}, radius={self.radius:g}, "
            f"clearance={self.clearance:g}, influence={self.influence:g}, gain={self.gain:g})"
        )


def coupling_from_dict(data: Mapping[str, Any]) -> Coupling:
    """Rebuild a built-in coupling from its ``to_dict()``."""
    kinds: dict[str, type] = {PhaseStopping.FORMAT: PhaseStopping,
                              SphereObstacle.FORMAT: SphereObstacle}  # fmt: skip
    kind = data.get("format") if isinstance(data, Mapping) else None
    if kind not in kinds:
        got = kind if isinstance(data, Mapping) else type(data).__name__
        raise InputError(f"expected a coupling description with format one of "
                         f"{sorted(kinds)}, got {got!r}")  # fmt: skip
    options = {k: v for k, v in data.items() if k != "format"}
    try:
        if kind == PhaseStopping.FORMAT:
            return PhaseStopping(options.pop("gain"), **options)
        return SphereObstacle(options.pop("centre"), options.pop("radius"), **options)
    except (KeyError, TypeError) as exc:
        raise InputError(f"coupling description {kind!r} is incomplete or has unknown "
                         f"entries: {exc}") from exc  # fmt: skip

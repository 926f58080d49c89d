"""Subgoals: joint positions a movement must pass at given times, and what must hold there.

A :class:`Subgoal` says that the DMP's DOF must be within ``tol`` of ``q`` at ``time``
seconds after the start of the movement (the phase ``s = e^{−α time/τ}``), and carries the
predicate that tells at run time whether it was achieved (:meth:`Subgoal.holds`: by default
the measured DOF inside the tolerance box; a grasp asks for contact forces instead).
:func:`cbopt.dmp.optimize.optimize_energy` keeps every subgoal's box while it changes the
weights; :mod:`cbopt.dmp.detection` finds subgoals in a recorded demonstration and
:mod:`cbopt.dmp.enforce` holds the phase at each one until its predicate holds.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, NamedTuple, cast

import numpy as np
from numpy.typing import ArrayLike

from cbopt.checks import FloatArray, as_array, positive
from cbopt.errors import InputError, ShapeError

if TYPE_CHECKING:
    from cbopt.dmp.dmp import DMP


class SubgoalCheck(NamedTuple):
    """What a subgoal's predicate reads at run time: the wall time ``t`` (s), the measured
    positions ``x`` of the DMP's DOF ``(n_dof,)`` (rad; the reference itself in a run
    without a robot), the ``reference`` the DMP commands ``(n_dof,)`` and the robot's
    ``sensors`` (e.g. :class:`cbopt.sim.Sensors`: contact forces, box pose), or ``None``."""

    t: float
    x: FloatArray
    reference: FloatArray
    sensors: Any = None


#: A run-time predicate: ``check -> bool``.
Predicate = Callable[[SubgoalCheck], bool]


@dataclass(frozen=True, eq=False)
class Subgoal:
    """Pass ``q`` (shape ``(n_dof,)``, rad) within ``tol`` at ``time`` (s after the start).

    ``tol`` (rad, ≥ 0) is one tolerance for every DOF or one per DOF (shape ``(n_dof,)``);
    the subgoal holds at ``x`` when ``|x_j − q_j| ≤ tol_j`` for every DOF ``j`` (a box,
    so the constraint it makes is linear). ``name`` labels it in results (``""``: the
    consumer numbers it). The arguments are validated and stored as float64 arrays
    (``tol`` broadcast to ``q``'s shape). ``predicate`` (a callable of a
    :class:`SubgoalCheck`) decides at run time whether the subgoal was achieved; ``None``
    means the measured positions lie in the box (:meth:`holds`).
    """

    time: float
    q: FloatArray
    tol: float | FloatArray
    name: str = ""
    predicate: Predicate | None = None

    def __post_init__(self) -> None:
        try:
            time = float(self.time)
        except (TypeError, ValueError) as exc:
            raise InputError(f"subgoal time must be a number, got {self.time!r}") from exc
        if not math.isfinite(time) or time < 0:
            raise InputError(f"subgoal time must be finite and ≥ 0 s, got {self.time!r}")
        q = as_array(self.q, "subgoal q", (None,))
        if q.size == 0:
            raise ShapeError("subgoal q must hold at least one joint position, got shape (0,)")
        tol = np.asarray(as_array(self.tol, "subgoal tol", np.shape(self.tol)))
        if tol.shape not in ((), q.shape):
            raise ShapeError(
                f"subgoal tol must be a number or have shape {q.shape}, got {tol.shape}"
            )
        if (tol < 0).any():
            raise InputError(f"subgoal tol must be ≥ 0 rad, got {self.tol!r}")
        if not isinstance(self.name, str):
            raise InputError(f"subgoal name must be a string, got {type(self.name).__name__}")
        if self.predicate is not None and not callable(self.predicate):
            raise InputError(f"subgoal predicate must be callable, got {self.predicate!r}")
        object.__setattr__(self, "time", time)
        object.__setattr__(self, "q", q)
        object.__setattr__(self, "tol", np.broadcast_to(tol, q.shape).copy())

    @property
    def n_dof(self) -> int:
        """Number of DOF of ``q``."""
        return int(self.q.size)

    def violation(self, x: ArrayLike) -> float:
        """How far positions ``x`` (shape ``(n_dof,)``) lie outside the tolerance box:
        ``max_j max(|x_j − q_j| − tol_j, 0)`` in rad (``0`` when the subgoal holds)."""
        x = as_array(x, "x", (self.n_dof,))
        return float(max(np.max(np.abs(x - self.q) - self.tol), 0.0))

    def holds(self, check: SubgoalCheck) -> bool:
        """Whether the subgoal is achieved in ``check``: its predicate, or by default
        ``violation(check.x) == 0``."""
        if self.predicate is None:
            return self.violation(check.x) == 0.0
        return bool(self.predicate(check))

    def select(self, index: ArrayLike) -> Subgoal:
        """The same subgoal on a subset of the DOF (``index`` into ``q``), e.g. one arm of
        a two-arm movement."""
        index = np.asarray(index)
        if index.ndim != 1 or index.size == 0 or not np.issubdtype(index.dtype, np.integer):
            raise InputError(f"index must be a non-empty vector of DOF indices, got {index!r}")
        if index.min() < -self.n_dof or index.max() >= self.n_dof:
            raise InputError(f"index {index.tolist()} is out of range for {self.n_dof} DOF")
        tol = cast(FloatArray, self.tol)  # (n_dof,) once built (__post_init__)
        return Subgoal(self.time, self.q[index], tol[index], self.name, self.predicate)

    def __repr__(self) -> str:
        label = f", name={self.name!r}" if self.name else ""
        tol = cast(FloatArray, self.tol)  # (n_dof,) once built (__post_init__)
        return f"Subgoal(time={self.time:g}, q={self.q.tolist()}, tol={tol.tolist()}{label})"


def tube(dmp: DMP, spacing: float, tol: float, *, name: str = "tube") -> tuple[Subgoal, ...]:
    """Subgoals ``tube 1``, ``tube 2`` … every ``spacing`` s of ``dmp``'s own movement
    (its default rollout), each within ``tol`` rad of it: a tube that keeps a changed
    movement (re-optimised weights, say) within ``tol`` of the learned one at those
    moments. The start and the last ``spacing / 2`` before ``τ`` get none (the start and
    the goal are the DMP's own); an infinite ``tol`` gives no subgoals."""
    if dmp.tau is None:
        raise InputError("tube() needs a DMP that has learned a movement")
    spacing = positive(spacing, "tube spacing")
    if tol == math.inf:
        return ()
    tol = positive(tol, "tube tol", allow_zero=True)
    own = dmp.rollout()
    times = np.arange(spacing, dmp.tau - spacing / 2, spacing)
    x = np.column_stack([np.interp(times, own.t, own.x[:, j]) for j in range(dmp.n_dof)])
    return tuple(Subgoal(t, x[k], tol, f"{name} {k + 1}") for k, t in enumerate(times))

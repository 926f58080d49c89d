"""Subgoals: joint positions a movement must pass at given times.

A :class:`Subgoal` says that the DMP's DOF must be within ``tol`` of ``q`` at ``time``
seconds after the start of the movement. :func:`cbopt.dmp.optimize.optimize_energy` keeps
every subgoal while it changes the weights.

This module is also where subgoals will be *found* and *enforced*: detecting them from a
recorded Control Basis demonstration (controller convergence and contact events: pre-grasp,
grasp, lift, place, release) and holding the phase at a subgoal until it is reached while
the DMP runs. Both build on the same record.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike

from cbopt.checks import FloatArray, as_array
from cbopt.errors import InputError, ShapeError


@dataclass(frozen=True, eq=False)
class Subgoal:
    """Pass ``q`` (shape ``(n_dof,)``, rad) within ``tol`` at ``time`` (s after the start).

    ``tol`` (rad, ≥ 0) is one tolerance for every DOF or one per DOF (shape ``(n_dof,)``);
    the subgoal holds at ``x`` when ``|x_j − q_j| ≤ tol_j`` for every DOF ``j`` (a box,
    so the constraint it makes is linear). ``name`` labels it in results (``""``: the
    consumer numbers it). The arguments are validated and stored as float64 arrays
    (``tol`` broadcast to ``q``'s shape).
    """

    time: float
    q: FloatArray
    tol: float | FloatArray
    name: str = ""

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

    def __repr__(self) -> str:
        label = f", name={self.name!r}" if self.name else ""
        return f"Subgoal(time={self.time:g}, q={self.q.tolist()}, tol={self.tol.tolist()}{label})"

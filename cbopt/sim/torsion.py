"""Soft-finger contacts: torsional friction about the normal of a ball contact.

A point contact (:mod:`cbopt.sim.contacts`) transmits a force only: a ball touching a face
lets the face spin freely about the contact normal, so a box squeezed between two ball
hands pivots about the line through the two contacts. A real ball (a rubber-covered hand,
a fingertip) pressed onto a face flattens into a small patch whose friction resists that
spin. The soft-finger model (Salisbury 1982; Kao and Cutkosky 1992; MuJoCo's ``condim``
4) adds to the Coulomb cone a torque ``τ_n`` about the normal ``n``, bounded by the normal
force ``f_n``::

    |τ_n| ≤ γ f_n                                                           (1)

``γ`` (m) is the torsional friction coefficient; for a circular patch of radius ``a``
under uniform pressure and Coulomb friction μ, ``γ = (2/3) μ a``.

One step, after the Coulomb impulses ``λ`` (normal impulses ``λ_n,k``) have given ``v⁺``:
row ``k`` of ``T`` maps the velocity to the spin of contact ``k``'s second body relative to
its first about ``n_k``, ``T_k = n_kᵀ (J_ω,2 − J_ω,1)`` (world-aligned angular joint
Jacobians); with the spin ``w = T v⁺`` and ``G = T M⁻¹ Tᵀ`` the torsional impulses are::

    x = argmin_x ½ xᵀ G x + wᵀ x   subject to   |x_k| ≤ γ λ_n,k              (2)

whose KKT conditions are the stick/slip law: the spin after the step, ``σ = w + G x``, is
zero where ``|x_k| < γ λ_n,k`` (stick) and ``x_k σ_k ≤ 0`` where ``|x_k| = γ λ_n,k``
(slip: the torque opposes the spin, maximal dissipation). Then ``v⁺ ← v⁺ + M⁻¹ Tᵀ x``;
``x_k / dt`` is the torque the first body exerts on the second about ``n_k``. (2) is a
box-constrained QP with a positive semi-definite ``G`` (definite but for the cases of
:class:`TorsionSolverSettings`), solved by DAQP (dual active set: the solution is exact to
round-off, no iteration tolerance).

The torsion is a second projection alternated with the Coulomb one (staggered projections:
Kaufman, Sueda, James and Pai 2008), ``torsion_passes`` times: Coulomb (the torsional
impulses of the last pass applied), then torsion (bounded by the last normal impulses). A
torque about an axis through the contact point does not move either body's point there,
so the Coulomb step's contact velocities change only through the bodies' coupling (a torque
on a hand moves the arm's joints). Measured on the scripted uBot carry
(``box_task_script``), the normal velocity left at the pressing contacts after the step
(0 for the exact joint solution; median / 99th percentile / largest, m/s): one pass 6e-5 /
6e-3 / 2e-2, two passes (the default) 7e-6 / 1e-3 / 1e-2, three 3e-7 / 7e-4 / 3e-3 — at
most µm over a step, which the next step's Coulomb projection corrects; each pass costs
one more warm-started ADMM solve while a ball presses on something.

With ``torsion_warm_start`` a step whose contact set persists starts from the last
step's torsional impulses: its first Coulomb projection already sees them (the
alternation carried on across steps, where ``x`` changes little from one step to the
next), and they stand for its first pass, so it makes ``torsion_passes − 1`` passes (at
least one); a step where a contact set begins makes all of them, cold. Measured on the
same carry over every pressing contact (λ_n > 1e-9 N·s) of the steps with ball contacts
(median / 99th percentile / largest, m/s): two passes 1.3e-5 / 1.3e-3 / 9.8e-3, one pass
6.8e-5 / 5.4e-3 / 1.6e-2; with the warm start, two passes (one while the contacts
persist) 4.7e-7 / 7.2e-4 / 1.6e-2, three (two while they persist) 3.7e-8 / 2.5e-4 /
9.8e-3. It changes the trajectory — the box of the whole scripted task stays within
0.33 mm of the two cold passes' and is lifted 162.46 mm instead of 162.33 mm —, so it is
off by default; with two passes it saves the second ADMM and DAQP solve of every step
that keeps its ball contacts (a held box's step 11–18 % shorter, the whole scripted
task's 12 %, against the default in the same process: ``benchmarks/sim_speed.py``).
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import daqp
import numpy as np
import pinocchio as pin

from cbopt.checks import FloatArray, positive
from cbopt.errors import InputError, SimulationError


@dataclass(frozen=True)
class TorsionSolverSettings:
    """DAQP settings of the torsion QP (2) (names as in DAQP): primal and dual feasibility
    tolerances, the active-set iteration cap, and the proximal weight (relative to the
    largest diagonal entry of ``G``, by which the QP is scaled) and its stopping step.

    ``G`` is only semi-definite when a spin is out of reach of every joint (a planar arm
    on a ball: ``T_k = 0``) or two spins are the same motion; DAQP's proximal-point
    iterations handle that (and leave such a ``x_k`` at 0). An active-set method ends on an
    exact vertex: stick is exact to round-off and slip sits on the bound."""

    primal_tol: float = 1e-12
    dual_tol: float = 1e-12
    iter_limit: int = 100
    eps_prox: float = 1e-6
    eta_prox: float = 1e-12

    def __post_init__(self) -> None:
        for name in ("primal_tol", "dual_tol", "eta_prox"):
            positive(getattr(self, name), f"TorsionSolverSettings.{name}")
        positive(self.eps_prox, "TorsionSolverSettings.eps_prox", allow_zero=True)
        if not isinstance(self.iter_limit, int) or self.iter_limit < 1:
            raise InputError(
                f"TorsionSolverSettings.iter_limit must be a positive integer, "
                f"got {self.iter_limit!r}"
            )


class TorsionalFriction:
    """Soft-finger torsional friction (module docstring, (1)–(2)) at the ball contacts of
    one contact step.

    Parameters
    ----------
    coefficient
        γ of (1), m (> 0).
    settings
        :class:`TorsionSolverSettings`.
    """

    def __init__(self, coefficient: float, settings: TorsionSolverSettings | None = None) -> None:
        self.coefficient = positive(coefficient, "coefficient")
        self.settings = TorsionSolverSettings() if settings is None else settings
        if not isinstance(self.settings, TorsionSolverSettings):
            raise InputError(
                f"settings must be TorsionSolverSettings, got {type(self.settings).__name__}"
            )
        self._options = asdict(self.settings)  # DAQP's keyword names
        self._empty: dict[int, tuple[np.ndarray, np.ndarray]] = {}
        self._signs_model: pin.Model | None = None
        self._signs: dict[tuple[tuple[int, int], ...], FloatArray] = {}

    def rows(
        self, model: pin.Model, data: pin.Data, joints: list[tuple[int, int]], normals: FloatArray
    ) -> FloatArray:
        """``T`` (m × nv): the spin of each contact's second joint relative to its first
        about its normal (``joints``: (first, second) joint ids, 0 = the world; ``normals``
        (m, 3), world frame), from the joint Jacobians in ``data.J`` (after ``crba``):
        ``T_k = n_kᵀ J_ω (s₂ − s₁)`` column by column, where ``s_j`` is 1 on the columns
        of joint ``j``'s support (its chain to the root) and 0 elsewhere."""
        if model is not self._signs_model:
            self._signs_model, self._signs = model, {}
        key = tuple(joints)
        signs = self._signs.get(key)
        if signs is None:  # (s₂ − s₁) of each contact, once per set of contacts
            signs = self._signs[key] = np.array(
                [_support(model, second) - _support(model, first) for first, second in joints]
            ).reshape(len(joints), model.nv)
        # world-aligned angular rows (a joint's Jacobian is their support's columns), in
        # the row-major layout of pinocchio.getJointJacobian's copy: the same products
        omega = np.ascontiguousarray(data.J[3:])
        T = np.empty((len(joints), model.nv))
        for k in range(len(joints)):
            np.matmul(normals[k], omega, out=T[k])
        T *= signs
        return T

    def impulses(self, G: FloatArray, spin: FloatArray, normal_impulses: FloatArray) -> FloatArray:
        """The torsional impulses ``x`` of (2) (N·m·s) for the Delassus block ``G``, the
        spins ``w`` (rad/s) and the normal impulses ``λ_n`` (N·s, ≥ 0)."""
        return self.solve(self.scaled(G), spin, normal_impulses)

    @staticmethod
    def scaled(G: FloatArray) -> tuple[FloatArray, float]:
        """``(G / s, s)`` with ``s`` the largest diagonal entry of ``G`` (0 when no joint
        can spin any contact): what :meth:`solve` takes, made once for several spins."""
        scale = max(G.diagonal().tolist()) if G.size else 0.0
        return (G / scale if scale > 0.0 else G), scale  # G / s: a new contiguous array

    def solve(
        self, scaled: tuple[FloatArray, float], spin: FloatArray, normal_impulses: FloatArray
    ) -> FloatArray:
        """:meth:`impulses` for ``scaled = scaled(G)``."""
        H, scale = scaled
        bound = self.coefficient * np.maximum(normal_impulses, 0.0)
        m = bound.size
        if scale <= 0.0:  # no joint can spin any of the contacts
            return np.zeros(m)
        empty = self._empty.get(m)
        if empty is None:  # the constraint-free rows and senses of DAQP, per size
            empty = self._empty[m] = (np.zeros((0, m)), np.zeros(m, dtype=np.intc))
        x, _, flag, _ = daqp.solve(
            H, spin / scale, empty[0], bound, -bound, empty[1],
            **self._options,
        )  # fmt: skip
        if flag <= 0:
            raise SimulationError(f"the torsional-friction QP was not solved (DAQP flag {flag})")
        return np.asarray(x, dtype=np.float64)


def _support(model: pin.Model, joint: int) -> FloatArray:
    """1.0 on the velocity columns of ``joint``'s chain to the root (none for the world)."""
    mask = np.zeros(model.nv)
    while joint > 0:
        start = model.idx_vs[joint]
        mask[start : start + model.nvs[joint]] = 1.0
        joint = model.parents[joint]
    return mask

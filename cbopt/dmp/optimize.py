r"""Energy-optimal DMP weights under subgoal, goal, joint and torque constraints (CasADi).

:func:`optimize_energy` changes the weights of a learned DMP so that the movement costs
less effort while it still passes every :class:`~cbopt.dmp.subgoals.Subgoal`, arrives at
the goal at rest and respects the joint, velocity and torque limits of the robot. The
problem (objective, constraints, grid) is stated in :mod:`cbopt.dmp.energy_problem`; in
short::

    minimise   E(w) / E(w₀) + λ ‖w − w₀‖² / (n_dof n_basis)
    E(w) = ∫ ‖τ(t)‖² dt   (or ∫ Σ_j |τ_j q̇_j| dt, smoothed: settings.objective = "power")

with ``τ`` from Pinocchio's inverse dynamics along the rollout — the torques of the DMP's
joints and of the held joints that carry them (an arm's torso), whose effort the movement
changes — and the rollout exactly affine in the weights on a fixed grid
(:meth:`~cbopt.dmp.DMP.affine_rollout`): the subgoal, goal and limit constraints are
linear and only the torques are nonlinear. A trust region keeps every driven joint within
``settings.max_deviation`` of the learned path (the movement keeps its shape), and a known
held load (:class:`~cbopt.dynamics.Payload`) is in the torques over its interval. The NLP
is solved by a Gauss–Newton SQP built once per problem (:mod:`cbopt.dmp.energy_gn`: the
Hessian from Pinocchio's analytical RNEA derivatives, dense least-distance QPs solved by
DAQP over the rows near their bounds, warm-started from the last active set, a stop at
``settings.relative_tolerance``, and on a grid finer than the default step a start from
the optimum on a coarser one): 0.01 s on a two-link arm, 0.05–0.1 s on a 4-DOF uBot arm,
0.4–0.55 s on a 7-DOF Panda with two subgoals (10 ms grid), 0.19–0.23 s on
``energy_optimal``'s two-link arm on its 5 ms grid (a 6.7 s movement; 0.41–0.62 s before
the coarse start and the one-pass dynamics, 0.28 s without the coarse start) — wall-clock
medians on a shared 2-core machine; CasADi's ``sqpmethod`` before: 0.08 s, 0.7–1.4 s,
20–25 s on the 10 ms grids — over a thousand times faster than CMA-ES
(``benchmarks/energy_vs_cmaes.py``).

An impossible request is a result, not an exception: ``status == "infeasible"`` and the
message names each conflict — found before solving (a subgoal, the start or the goal
outside the joint limits; a torque limit below the static load at the goal or of a held
joint; a subgoal at the start or the end that misses it), by an elastic LP of the linear
constraints (which of them cannot hold together), or by a restoration NLP for the torque
limits (by how much the best weights still exceed each).

**Execute the result on the same grid.** The constraints hold at the samples of the grid
``t = 0, dt, …`` of the optimisation, for the DMP's exact integrator with that step. The
optimised DMP carries the start, goal, ``τ`` and ``dt`` of the optimisation, so its default
:meth:`~cbopt.dmp.DMP.rollout` (and :meth:`EnergyResult.rollout`) reproduces exactly the
optimised movement, and online :meth:`~cbopt.dmp.DMP.step` calls with that ``dt`` do too.
Another step changes the motion by the integrator's O(dt²) interpolation error: on the
tests' two-link swing optimised at 10 ms and run at 1 ms, by up to 1.3e-3 rad, and an
active velocity limit is exceeded by 1.2 % between the samples; optimised on the default
5 ms grid, by 3.4e-4 rad and 0.15 %.
"""

from __future__ import annotations

import math
import time as _time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from enum import StrEnum
from types import MappingProxyType
from typing import NamedTuple

import numpy as np
from numpy.typing import ArrayLike

from cbopt.checks import FloatArray, flags, positive
from cbopt.dmp.dmp import DMP, DMPTrajectory
from cbopt.dmp.energy_gn import solve_gauss_newton
from cbopt.dmp.energy_nlp import NlpOutcome, restore_torque_limits, solve
from cbopt.dmp.energy_problem import (
    OBJECTIVES,
    EnergyProblem,
    build_problem,
    default_step,
    numpy_ops,
)
from cbopt.dmp.subgoals import Subgoal
from cbopt.dynamics import DrivenJoints
from cbopt.dynamics.payload import Payload
from cbopt.errors import InputError, UnknownNameError
from cbopt.interrupts import kept_interrupts
from cbopt.model import RobotModel
from cbopt.threads import blas_threads, check_thread_count

DYNAMICS = ("pinocchio", "symbolic")
SOLVERS = ("auto", "sqp", "ipopt")
QP_SOLVERS = ("daqp", "qpoases")
#: The coarse grid of ``EnergySettings.coarse_start`` has this many times the default
#: step's samples per Gaussian: at the default step itself (×1) ``energy_optimal``'s
#: two-link arm with a 0.5 rad trust region ended in another local optimum (−44.7 %
#: energy instead of −47.1 %); with ×2 each point of its Pareto curve is the cold start's
#: within 0.1 % of the energy.
COARSE_RESOLUTION = 2
#: The default trust region ``δ`` (rad): every driven joint stays this close to the learned
#: movement at every grid sample (:data:`~cbopt.dmp.energy_problem.DEVIATION_GROUP`).
DEFAULT_DEVIATION = 0.3


@dataclass(frozen=True)
class EnergySettings:
    """Settings of :func:`optimize_energy` (defaults measured on the two-link arm and the
    uBot arm of ``tests/dmp/test_optimize.py`` and ``benchmarks/energy_vs_cmaes.py``).

    - ``objective``: ``"torque"`` (``∫ ‖τ‖² dt``) or ``"power"`` (``∫ Σ_j |τ_j q̇_j| dt``
      with ``|p|`` smoothed to ``√(p² + ε²) − ε``).
    - ``trust_weight`` ``λ`` of the trust term ``λ ‖w − w₀‖² / (n_dof n_basis)`` (rad⁻²,
      against an energy of 1 for the unoptimised DMP): larger keeps the movement closer to
      the learned one; ``1e-4`` trades a weight change of 0.1 rad RMS for 1e-6 of the
      energy. A regulariser: the shape is kept by the trust region.
    - ``max_deviation`` ``δ`` (rad) of the trust region on the joint-space path: every
      driven joint stays within ``δ`` of the learned movement at every grid sample
      (``inf``: none). The default :data:`DEFAULT_DEVIATION` = 0.3 rad keeps the movement
      qualitatively the learned one without per-problem tuning (the tests' two-link swing:
      −12 % energy within it, −17 % free at up to 0.76 rad away; the uBot arm −36 % within
      it); ``energy_optimal`` plots the trade-off (``energy_pareto.png``).
    - ``power_smoothing``: ``ε`` as a fraction of the unoptimised DMP's mean ``|τ_j q̇_j|``.
    - ``dynamics``: ``"pinocchio"`` (a ``casadi.Callback`` over Pinocchio's RNEA, analytical
      Jacobian, Gauss–Newton Hessian; any one-DOF joint) or ``"symbolic"`` (the RNEA in
      CasADi SX, exact Hessian; revolute, continuous and prismatic joints; slower — the
      cross-check).
    - ``solver``: ``"sqp"``, ``"ipopt"``, or ``"auto"``: ``sqp`` for the torque objective
      with ``dynamics="pinocchio"``, the Gauss–Newton SQP of :mod:`cbopt.dmp.energy_gn`
      (each iteration one convex QP; 2, 5 and 11 iterations on the benchmark's two-link,
      uBot and Panda arms; 11 on the 15 ms grid + 5 on ``energy_optimal``'s two-link 5 ms
      grid, see ``coarse_start``), IPOPT
      otherwise, where the Hessian is indefinite. ``"sqp"`` with another objective or the
      symbolic dynamics is CasADi's ``sqpmethod`` (with the symbolic RNEA's exact Hessian
      it must convexify it and then needs ~80
      iterations; the power objective has the bilinear ``τ q̇``). ``qp_solver`` is
      ``sqpmethod``'s QP solver (the restoration's and the general NLP's; the Gauss–Newton
      SQP calls DAQP itself): ``"daqp"`` (dual active set, 15× faster per QP than qpOASES
      here) or ``"qpoases"``.
    - ``max_iterations``; ``tolerance`` on stationarity of the general NLP
      (``sqpmethod``'s ``tol_du``, IPOPT's ``tol``); ``relative_tolerance`` ``ε_r`` of the
      Gauss–Newton SQP: it ends ``optimal`` when every row holds and the decrease its QP
      model predicts, ``−(gᵀd + ½ dᵀHd)`` (zero only at a KKT point; the Gauss–Newton
      estimate of how far the cost is above the local optimum), is at most ``ε_r J``
      (the result's ``message`` names the criterion that stopped it). With the default
      ``1e-5`` the energies of ``benchmarks/energy_vs_cmaes.py``'s three arms are within
      1.1e-5 of those CasADi's ``sqpmethod`` reached at ``tol_du = 1e-6`` (the solver
      before); on ``energy_optimal``'s two-link arm (5 ms grid) the cost ends 4.7e-5 above
      the optimum found at ``1e-10``. ``feasibility_tolerance``: the largest constraint
      violation (rad, rad/s, rad/s², N·m) accepted in a solution.
    - ``samples_per_basis``: the default grid (``dt=None``) has this many samples per
      Gaussian of the movement, ``dt = τ / (samples_per_basis · n_basis)`` (5 ms for a
      1 s movement with 50 Gaussians), or the DMP's own step if coarser. The NLP grows
      with the samples (on the uBot arm: 1 s at 10 ms, 3 s at 5 ms, 15 s at 1 ms).
    - ``screening``: each QP of the Gauss–Newton SQP holds the equalities, the last
      working set and, of the rows within this fraction of their bound width of a bound,
      those nearer to it than their neighbouring samples' rows; the rows its step breaks
      join and it is solved again, so its step is that of the QP with every row
      (:mod:`cbopt.dmp.energy_gn`); ``1`` keeps every row.
    - ``coarse_start``: on a grid finer than half the default step by a factor ``c ≥ 2``
      (an explicit ``dt``), the Gauss–Newton SQP first solves the same request on the grid
      ``c dt`` (:data:`COARSE_RESOLUTION`) and starts from its optimum (when that solve
      succeeds; the result's ``iterations`` count both). Its iterations are ``c`` times
      cheaper, and on the fine grid few are left: ``energy_optimal``'s two-link arm (a
      6.7 s movement, 5 ms grid) took 15 iterations from the learned weights, and 11 on
      the 15 ms grid + 5 from there, to the same optimum (J within 1e-5). A nonconvex
      problem can end in another local optimum from another start; ``False``: always
      start from the learned weights.
    - ``blas_threads``: the BLAS/OpenMP threads of the solve
      (:func:`cbopt.threads.blas_threads`; ``None``: the process's own setting). Default
      1: the solver's products are too small to gain from threads — on a 2-core machine
      ``energy_optimal``'s two-link solve took 0.6 s on OpenBLAS's two threads and 0.2 s
      on one — and one thread makes a result independent of the machine's core count.
    - ``progress`` shows a tqdm bar of the iterations when a solve lasts over 0.5 s;
      ``verbose`` prints the solver's own log.
    """

    objective: str = "torque"
    trust_weight: float = 1e-4
    max_deviation: float = DEFAULT_DEVIATION
    power_smoothing: float = 0.1
    dynamics: str = "pinocchio"
    solver: str = "auto"
    qp_solver: str = "daqp"
    max_iterations: int = 100
    tolerance: float = 1e-6
    relative_tolerance: float = 1e-5
    feasibility_tolerance: float = 1e-7
    samples_per_basis: int = 4
    screening: float = 0.25
    coarse_start: bool = True
    blas_threads: int | None = 1
    progress: bool = True
    verbose: bool = False

    @property
    def nlp_solver(self) -> str:
        """``solver`` with ``"auto"`` resolved (see above)."""
        if self.solver != "auto":
            return self.solver
        return "sqp" if (self.dynamics, self.objective) == ("pinocchio", "torque") else "ipopt"

    def __post_init__(self) -> None:
        for name, known in (
            ("objective", OBJECTIVES),
            ("dynamics", DYNAMICS),
            ("solver", SOLVERS),
            ("qp_solver", QP_SOLVERS),
        ):
            if getattr(self, name) not in known:
                raise UnknownNameError(f"EnergySettings.{name}", str(getattr(self, name)), known)
        positive(self.trust_weight, "EnergySettings.trust_weight", allow_zero=True)
        if not (isinstance(self.max_deviation, int | float) and self.max_deviation > 0):
            raise InputError(
                "EnergySettings.max_deviation must be a number > 0 rad (inf: no trust "
                f"region), got {self.max_deviation!r}"
            )
        positive(self.power_smoothing, "EnergySettings.power_smoothing")
        positive(self.tolerance, "EnergySettings.tolerance")
        positive(self.relative_tolerance, "EnergySettings.relative_tolerance")
        positive(self.feasibility_tolerance, "EnergySettings.feasibility_tolerance")
        if not (isinstance(self.screening, int | float) and 0.0 < self.screening <= 1.0):
            raise InputError(
                f"EnergySettings.screening must be a fraction in (0, 1], got {self.screening!r}"
            )
        check_thread_count(self.blas_threads, "EnergySettings.blas_threads")
        flags(self, ("coarse_start", "progress", "verbose"), "EnergySettings.")
        for name in ("max_iterations", "samples_per_basis"):
            value = getattr(self, name)
            if not isinstance(value, int) or value < 1:
                raise InputError(f"EnergySettings.{name} must be an integer ≥ 1, got {value!r}")


class EnergyStatus(StrEnum):
    """How an optimisation ended (equal to its plain string: ``status == "optimal"``)."""

    #: Converged, and every constraint holds within ``feasibility_tolerance``.
    OPTIMAL = "optimal"
    #: Every constraint holds but the solver stopped before it could confirm optimality
    #: (``max_iterations``, or no further progress); the energy may fall further.
    STOPPED = "stopped"
    #: No weights meeting the constraints: found before solving (each obvious conflict by
    #: name), by the elastic LP of the linear constraints (the groups that conflict), or by
    #: the torque-limit restoration (how much the best weights still exceed each limit).
    INFEASIBLE = "infeasible"
    #: The solver broke down: an error, non-finite values, or it stopped outside
    #: constraints that can hold.
    FAILED = "failed"


@dataclass(frozen=True, eq=False)
class EnergyResult:
    """What :func:`optimize_energy` found.

    ``dmp`` is a new DMP with the optimised weights, whose learned start, goal, ``τ``,
    initial velocity and step are those of the optimisation (so ``dmp.rollout()`` is the
    optimised movement; the input DMP is untouched). Unless :attr:`success` it holds the
    solver's last weights (the learned ones if nothing was solved), for inspection.

    ``energy_before``/``energy_after`` are ``E`` of the learned and optimised movements on
    the grid (N²·m²·s for ``objective="torque"``, J for ``"power"``); ``violations`` maps
    each constraint group — every subgoal by name, ``goal position``, ``goal velocity``,
    ``goal acceleration``, ``joint limits``, ``velocity limits``, ``torque limits`` — to
    its largest violation in its unit (0 where it holds); ``message`` explains the status
    (for an infeasible request, every obvious conflict by name). ``trajectory`` and
    ``torques`` (shape ``(n, n_tau)``, columns ``joints.torque_joints``) are the optimised
    movement on the grid, ``trajectory_before``/``torques_before`` the learned one.
    ``solve_time`` is the wall time of the whole call (s), ``iterations`` the solver's,
    ``dt`` the grid's step (s), ``joints`` the joints driven (and which carry torques) and
    ``settings`` the :class:`EnergySettings` used.
    """

    dmp: DMP
    status: EnergyStatus
    message: str
    energy_before: float
    energy_after: float
    violations: Mapping[str, float]
    iterations: int
    solve_time: float
    dt: float
    joints: DrivenJoints
    trajectory: DMPTrajectory
    torques: FloatArray
    trajectory_before: DMPTrajectory
    torques_before: FloatArray
    settings: EnergySettings = field(repr=False)

    @property
    def success(self) -> bool:
        """Whether the optimised DMP meets every constraint (``optimal`` or ``stopped``)."""
        return self.status in (EnergyStatus.OPTIMAL, EnergyStatus.STOPPED)

    @property
    def reduction(self) -> float:
        """``1 − energy_after / energy_before``: the fraction of the energy saved."""
        return 1.0 - self.energy_after / self.energy_before if self.energy_before else 0.0

    def rollout(self, duration: float | None = None) -> DMPTrajectory:
        """The optimised movement on the optimisation's grid (same start, goal, ``τ`` and
        ``dt``), optionally continued to ``duration`` seconds."""
        return self.dmp.rollout(dt=self.dt, duration=duration)

    def configurations(self, trajectory: DMPTrajectory | None = None) -> FloatArray:
        """The robot's configurations ``q`` (shape ``(n, nq)``) along ``trajectory``
        (default: the optimised one), the held joints at their posture."""
        return self.joints.configurations((trajectory or self.trajectory).x)


def optimize_energy(
    dmp: DMP,
    model: RobotModel,
    subgoals: Sequence[Subgoal] = (),
    *,
    joints: str | Sequence[str] | None = None,
    posture: ArrayLike | None = None,
    torque_limits: Mapping[str, float] | ArrayLike | None = None,
    x0: ArrayLike | None = None,
    goal: ArrayLike | None = None,
    tau: float | None = None,
    dt: float | None = None,
    settings: EnergySettings | None = None,
    payload: Payload | None = None,
) -> EnergyResult:
    """Optimise the weights of ``dmp`` for energy on ``model`` (module docstring).

    Parameters
    ----------
    dmp
        A fitted DMP; its DOF drive ``joints`` of ``model`` in order.
    subgoals
        :class:`~cbopt.dmp.subgoals.Subgoal` records (``q`` of shape ``(n_dof,)``, times in
        ``[0, τ]``); unnamed ones are called ``"subgoal 1"``, ``"subgoal 2"`` …
    joints
        The model joints the DMP's DOF drive (a group, a joint or a list; default every
        joint of the model), one-DOF joints only. The other joints hold ``posture``
        (shape ``(nq,)``, default ``model.q0``) at rest.
    torque_limits
        ``|τ|`` limits: a mapping joint name → N·m overriding the model's, or a vector of
        shape ``(nv,)`` (``inf``: no limit). Default: the model's effort limits, where a
        limit ≤ 0 or not finite (URDFs that omit it) means none. Velocity limits come from
        the model likewise.
    x0, goal, tau
        The movement to optimise (default the learned one), as for
        :meth:`~cbopt.dmp.DMP.rollout`.
    dt
        The grid step (s); default ``settings.samples_per_basis`` samples per Gaussian, or
        the DMP's own step if coarser (:func:`~cbopt.dmp.energy_problem.default_step`).
        Execute the result with the same ``dt`` (module docstring; the result's DMP has it
        as its step).
    settings
        :class:`EnergySettings` (objective, trust region, solver …).
    payload
        A known load held over part of the movement
        (:class:`~cbopt.dynamics.payload.Payload`): its weight and inertia are in the
        torques minimised and limited over its interval (the body appended to a copy of
        the Pinocchio model). An unknown frame raises
        :class:`~cbopt.errors.UnknownNameError`, an interval outside the movement
        :class:`~cbopt.errors.InputError`; ``dynamics="symbolic"`` does not model one.

    Returns an :class:`EnergyResult`. An infeasible request — a subgoal, the start or the
    goal outside the joint limits, limits below the static load at the goal or of a held
    joint, a subgoal at the start or end that misses it — is reported as
    ``status == "infeasible"`` with each conflict named in ``message``, without a solve;
    one the solver finds infeasible likewise. Bad arguments (wrong shapes, unknown joints,
    a subgoal outside the movement, a negative tolerance …) raise
    :class:`~cbopt.errors.CBOptError` subclasses. A Ctrl-C raises ``KeyboardInterrupt``
    wherever it lands, IPOPT's iterations and CasADi's callbacks included (which would
    swallow it: :mod:`cbopt.interrupts`).
    """
    start = _time.perf_counter()
    settings = EnergySettings() if settings is None else settings
    if not isinstance(settings, EnergySettings):
        raise InputError(f"settings must be EnergySettings, got {type(settings).__name__}")
    if not isinstance(model, RobotModel):
        raise InputError(f"model must be a RobotModel, got {type(model).__name__}")
    driven = DrivenJoints.of(model, joints, posture=posture)
    if payload is not None and settings.dynamics != "pinocchio":
        raise InputError(
            f"a payload needs dynamics='pinocchio'; the {settings.dynamics} RNEA does not model one"
        )

    def build(step: float | None) -> EnergyProblem:
        return build_problem(
            dmp,
            driven,
            subgoals,
            x0=x0,
            goal=goal,
            tau=tau,
            dt=step,
            torque_limits=torque_limits,
            objective=settings.objective,
            smoothing=settings.power_smoothing,
            trust_weight=settings.trust_weight,
            samples_per_basis=settings.samples_per_basis,
            max_deviation=settings.max_deviation,
            payload=payload,
        )

    # CasADi swallows a Ctrl-C raised inside it (cbopt.interrupts): raised again here
    with kept_interrupts(), blas_threads(settings.blas_threads):
        problem = build(dt)
        if problem.problems:
            message = "infeasible before solving: " + "; ".join(problem.problems)
            verdict = _Verdict(EnergyStatus.INFEASIBLE, message, 0)
            return _result(problem, problem.weights, verdict, settings, start)
        try:
            weights, verdict = _solve(problem, settings, _coarse_problem(build, problem, settings))
        except RuntimeError as exc:  # CasADi reports a breakdown of a plug-in this way
            weights = problem.weights
            verdict = _Verdict(EnergyStatus.FAILED, f"solver error: {exc}", 0)
        return _result(problem, weights, verdict, settings, start)


class _Verdict(NamedTuple):
    status: EnergyStatus
    message: str
    iterations: int


def _violated(problem: EnergyProblem, weights: FloatArray, tolerance: float) -> dict[str, float]:
    signals = problem.signals(weights, numpy_ops(problem.joints))
    return {k: v for k, v in problem.violations(signals).items() if v > tolerance}


def _gauss_newton(settings: EnergySettings) -> bool:
    """Whether ``settings`` solve by the structured Gauss–Newton SQP: the torque objective
    with Pinocchio's dynamics and ``sqp`` (:mod:`cbopt.dmp.energy_gn`)."""
    return (settings.nlp_solver, settings.dynamics, settings.objective) == (
        "sqp",
        "pinocchio",
        "torque",
    )


def _solve_nlp(
    problem: EnergyProblem, settings: EnergySettings, start: FloatArray | None = None
) -> NlpOutcome:
    """The structured Gauss–Newton SQP (:func:`_gauss_newton`), the general NLP otherwise."""
    if _gauss_newton(settings):
        return solve_gauss_newton(problem, settings, start)
    return solve(problem, settings, start)


def _coarse_problem(
    build: Callable[[float], EnergyProblem], problem: EnergyProblem, settings: EnergySettings
) -> EnergyProblem | None:
    """The same request on the grid ``c dt`` whose solution starts the Gauss–Newton SQP
    (``settings.coarse_start``): ``c`` the largest integer with ``c dt`` at most half the
    default step (:func:`~cbopt.dmp.energy_problem.default_step`: twice
    ``samples_per_basis`` samples per Gaussian); ``None`` when ``c < 2``, for the general
    NLP, or when the coarse request is obviously infeasible."""
    if not (settings.coarse_start and _gauss_newton(settings)):
        return None
    resolution = COARSE_RESOLUTION * settings.samples_per_basis
    coarsest = default_step(problem.dmp, problem.tau, resolution)
    factor = math.floor(coarsest / problem.dt * (1.0 + 1e-9))
    if factor < 2:
        return None
    coarse = build(factor * problem.dt)
    return None if coarse.problems else coarse


def _solve(
    problem: EnergyProblem, settings: EnergySettings, coarse: EnergyProblem | None = None
) -> tuple[FloatArray, _Verdict]:
    """Solve — from the optimum on the ``coarse`` grid when there is one and its solve
    succeeds (:func:`_coarse_problem`), else from the learned weights — and when the
    solution breaks a constraint, find out why:

    1. the elastic LP of the linear groups names the ones that conflict (infeasible);
    2. otherwise the torque limits are to blame: the restoration NLP finds the least
       excess over them; if it is positive the request is infeasible by that much, else
       the energy NLP is solved again from the restored weights.
    """
    tol = settings.feasibility_tolerance
    start, iterations, origin = None, 0, ""
    if coarse is not None:
        first = _solve_nlp(coarse, settings)
        iterations = first.iterations
        grid = f"the {coarse.dt:g} s grid"
        if first.success:
            start = first.weights
            origin = f", from the optimum on {grid} ({first.iterations} there)"
        else:
            origin = f", from the learned weights ({grid}'s solve ended: {first.status})"
    outcome = _solve_nlp(problem, settings, start)
    iterations += outcome.iterations
    if not np.isfinite(outcome.weights).all():
        return problem.weights, _Verdict(
            EnergyStatus.FAILED, f"solver: {outcome.status}, non-finite weights", iterations
        )
    violated = _violated(problem, outcome.weights, tol)
    conflicts = problem.linear_conflicts(tol) if violated else []
    if violated and not conflicts and problem.nonlinear_constraints:
        restored = restore_torque_limits(problem, settings)
        iterations += restored.outcome.iterations
        over = {j: e for j, e in restored.excess.items() if e > tol}
        if over:
            excess = ", ".join(f"{j} by {e:.3g} N·m" for j, e in over.items())
            message = f"the torque limits cannot be met: the best weights still exceed {excess}"
            if not restored.outcome.success:
                message += f" (the restoration stopped: {restored.outcome.status})"
            return restored.outcome.weights, _Verdict(EnergyStatus.INFEASIBLE, message, iterations)
        outcome = _solve_nlp(problem, settings, start=restored.outcome.weights)
        iterations += outcome.iterations
        violated = _violated(problem, outcome.weights, tol)
    summary = f"solver: {outcome.status} after {iterations} iterations{origin}"
    if not violated:
        status = EnergyStatus.OPTIMAL if outcome.success else EnergyStatus.STOPPED
        return outcome.weights, _Verdict(status, summary, iterations)
    if conflicts:
        message = "the linear constraints cannot all hold: " + "; ".join(conflicts)
        return outcome.weights, _Verdict(
            EnergyStatus.INFEASIBLE, f"{message}; {summary}", iterations
        )
    worst = ", ".join(f"{k} by {v:.3g}" for k, v in violated.items())
    message = f"the solver stopped with {worst} violated, though these constraints can hold"
    return outcome.weights, _Verdict(EnergyStatus.FAILED, f"{message}; {summary}", iterations)


def _optimised_dmp(problem: EnergyProblem, weights: FloatArray) -> DMP:
    """A copy of the problem's DMP with ``weights`` (``(n_basis, n_dof)``) whose learned
    movement is the optimised one (start, goal, ``τ``, initial velocity, step)."""
    return problem.dmp.copy(weights=weights.T, x0=problem.x0, goal=problem.goal,
                            tau=problem.tau, v0=problem.v0, dt=problem.dt)  # fmt: skip


def _result(
    problem: EnergyProblem,
    weights: FloatArray,
    verdict: _Verdict,
    settings: EnergySettings,
    start: float,
) -> EnergyResult:
    ops = numpy_ops(problem.joints)
    before = problem.signals(problem.weights, ops)
    after = problem.signals(weights, ops)
    dmp = _optimised_dmp(problem, weights)
    original = _optimised_dmp(problem, problem.weights)
    return EnergyResult(
        dmp=dmp,
        status=verdict.status,
        message=verdict.message,
        energy_before=float(problem.energy(before, ops)),
        energy_after=float(problem.energy(after, ops)),
        violations=MappingProxyType(problem.violations(after)),
        iterations=verdict.iterations,
        solve_time=_time.perf_counter() - start,
        dt=problem.dt,
        joints=problem.joints,
        trajectory=dmp.rollout(),
        torques=after.tau,
        trajectory_before=original.rollout(),
        torques_before=before.tau,
        settings=settings,
    )

"""cbopt's energy optimiser against CMA-ES (dmpbbo's black-box anchor) on the same problem.

Four cases: the two-link arm swinging up past two subgoals, the uBot's right arm (4 DOF,
the other joints held) reaching past a pre-grasp subgoal, and the Panda's 7-DOF arm past
two subgoals (cbopt only: CMA-ES in 350 dimensions does not come near in its budget); 50
Gaussians per DOF, a 10 ms grid, the default trust region (every joint within 0.3 rad of
the learned movement) — and ``energy_optimal``'s own two-link case, its DMP learned from
the CB demonstration (a 6.7 s movement) on that problem's 5 ms grid, the solve that
problem times (cbopt only). Both optimisers minimise the same cost,
``E(w)/E(w₀) + λ ‖w − w₀‖²/n_w`` with ``E`` the torque energy from Pinocchio's RNEA
(:mod:`cbopt.dmp.energy_problem`), under the same constraints:

- cbopt: :func:`cbopt.dmp.optimize.optimize_energy` (the Gauss–Newton SQP over DAQP,
  rows screened, warm-started, stopped at ``relative_tolerance``: :mod:`cbopt.dmp.energy_gn`);
  its optimum ``J*`` is the reference. Beside it the same SQP with every row in every QP
  (``screening=1``), from the learned weights (``coarse_start=False``: where the grid is
  finer than the default step, the default starts from the coarser grid's optimum) and
  with ``relative_tolerance=1e-10`` (how far above the optimum the
  default tolerance stops), and, on the two smaller arms, IPOPT on CasADi's general NLP of
  the same problem (the Pinocchio callback, its Gauss–Newton Hessian; run once; too slow on
  the Panda; CasADi's ``sqpmethod`` with its eigenvalue convexification reports
  ``QP_Solver_Failed`` at its first QP on that NLP for the uBot arm and the Panda): the
  gaps printed, and times.
- CMA-ES (``cma``): the goal equalities (position, velocity, acceleration at the end) are
  removed by searching in the null space of their linear constraints, ``w = w_p + N z``;
  the subgoal boxes and the joint, velocity and torque limits are quadratic penalties
  ``ρ Σ excess²``. Started at the learned weights projected onto the equalities.

For each optimiser: time and rollouts (cost evaluations along the whole trajectory; for
cbopt, its SQP iterations, each one rollout with derivatives) until the cost is within
10 %, 5 % and 1 % of ``J*`` at a point whose constraint violations are all below
``FEASIBLE`` (1e-3, in rad, rad/s or N·m — cbopt's solution meets them to 1e-7; cbopt's
row is its whole solve: the full-solve time is its time to 1 %). Times are medians of 5
solves, cbopt's variants interleaved. CMA-ES gets a budget of rollouts; when it runs out
before 1 %, the speed-up printed is a lower bound. Aims: ≤ 0.2 s on the two-link arm (both
grids), ≤ 1 s on the uBot arm, ≤ 5 s and ``optimal`` on the Panda, ≥ 30× faster than CMA-ES.
Run: ``python benchmarks/energy_vs_cmaes.py``.
"""

from __future__ import annotations

import dataclasses
import statistics
import time
from typing import NamedTuple

import cma
import numpy as np
from scipy.linalg import null_space

import robots
from cbopt.dmp import DMP
from cbopt.dmp.energy_nlp import solve
from cbopt.dmp.energy_problem import (
    GOAL_GROUPS,
    EnergyProblem,
    Signals,
    build_problem,
    numpy_ops,
)
from cbopt.dmp.optimize import EnergySettings, optimize_energy
from cbopt.dmp.subgoals import Subgoal
from cbopt.dynamics import DrivenJoints
from cbopt.model import RobotModel
from problems import energy_optimal
from problems.energy_optimal import two_link_demonstration

DT = 0.01
FEASIBLE = 1e-3
WITHIN = 0.01
MILESTONES = (0.10, 0.05, WITHIN)  # gaps to J* reported on the way
SETTINGS = EnergySettings(progress=False)
UNSCREENED = dataclasses.replace(SETTINGS, screening=1.0)
COLD = dataclasses.replace(SETTINGS, coarse_start=False)
REPEAT = 5
PENALTY = 1e4  # ρ: a violation of 0.01 costs 1 (the learned movement's energy)
SIGMA0 = 0.3  # CMA-ES initial step in the null-space coordinates (rad, like the weights)


class Case(NamedTuple):
    name: str
    robot: RobotModel
    dmp: DMP
    subgoals: tuple[Subgoal, ...]
    joints: str | None
    budget: int
    reference: bool = True
    dt: float = DT


def _reach(x0: np.ndarray, goal: np.ndarray, detour: np.ndarray, duration: float):
    """A minimum-jerk reach plus a smooth detour, at rest at both ends, at 1 kHz."""
    t = np.linspace(0.0, duration, round(duration * 1000) + 1)
    r = t / duration
    path = np.outer(10 * r**3 - 15 * r**4 + 6 * r**5, goal - x0)
    return t, x0 + path + np.outer((16 * r**2 * (1 - r) ** 2) ** 2, detour)


def cases() -> list[Case]:
    arm = robots.load("two_link_arm")
    t, x = _reach(arm.q0, np.array([0.4, 1.4]), np.array([0.3, -0.4]), 1.0)
    arm_subgoals = tuple(
        Subgoal(s, x[round(s * 1000)], 0.02, name=n) for n, s in (("via", 0.3), ("pre-grasp", 0.7))
    )
    ubot = robots.load("ubot")
    start = ubot.q0[ubot.q_indices("right_arm")]
    tu, xu = _reach(start, np.array([-0.6, 0.35, 0.3, 1.3]), np.array([0.2, -0.15, 0.2, 0.3]), 1.5)
    panda = robots.load("panda")
    q0 = panda.q0[panda.q_indices("arm")]
    goal = q0 + np.array([0.6, 0.4, -0.3, 0.5, 0.3, -0.4, 0.5])
    tp, xp = _reach(q0, goal, np.array([0.2, -0.2, 0.2, 0.3, -0.2, 0.2, 0.1]), 2.0)
    panda_subgoals = tuple(
        Subgoal(s, xp[round(s * 1000)], 0.02, name=n) for n, s in (("via", 0.6), ("pre-grasp", 1.4))
    )
    arm_settings = energy_optimal.Settings()  # energy_optimal's own two-link case
    arm_demo = two_link_demonstration(arm_settings)
    return [
        Case("two-link arm", arm, DMP(2).fit(t, x), arm_subgoals, None, 50_000),
        Case(
            "uBot right arm",
            ubot,
            DMP(4).fit(tu, xu),
            (Subgoal(0.6, xu[600], 0.03, name="pre-grasp"),),
            "right_arm",
            30_000,
        ),
        Case("Panda arm", panda, DMP(7).fit(tp, xp), panda_subgoals, "arm", 0, reference=False),
        Case("two-link 5 ms", *arm_demo, None, 0, reference=False, dt=arm_settings.arm_dt),
    ]


class Reference(NamedTuple):
    """IPOPT on the general NLP: seconds, iterations, cost and its status."""

    seconds: float
    iterations: int
    optimum: float
    status: str


class Ours(NamedTuple):
    """cbopt's median seconds, iterations, status and optimal cost ``J*``, the same for the
    unscreened SQP and the cold start (``coarse_start=False``), the tightly converged cost
    and IPOPT's run (``None``: not run)."""

    seconds: float
    iterations: int
    status: str
    optimum: float
    unscreened_seconds: float
    unscreened_optimum: float
    cold_seconds: float
    cold_iterations: int
    cold_optimum: float
    tight_optimum: float
    reference: Reference | None


def ours(case: Case) -> Ours:
    """cbopt (default, unscreened and cold-started, interleaved, ``REPEAT`` times each):
    medians."""
    problem = _problem(case)
    ops = numpy_ops(problem.joints)
    times: dict[EnergySettings, list[float]] = {SETTINGS: [], UNSCREENED: [], COLD: []}
    last = {}
    for _ in range(REPEAT):
        for settings in times:
            start = time.perf_counter()
            result = optimize_energy(case.dmp, case.robot, case.subgoals, joints=case.joints,
                                     dt=case.dt, settings=settings)  # fmt: skip
            times[settings].append(time.perf_counter() - start)
            assert result.success, result.message
            last[settings] = result

    def cost(settings: EnergySettings) -> float:
        W = last[settings].dmp.weights.T
        return float(problem.cost(W, problem.signals(W, ops), ops))

    tight = optimize_energy(case.dmp, case.robot, case.subgoals, joints=case.joints, dt=case.dt,
                            settings=dataclasses.replace(SETTINGS, relative_tolerance=1e-10,
                                                         max_iterations=500))  # fmt: skip
    W = tight.dmp.weights.T
    tight_cost = float(problem.cost(W, problem.signals(W, ops), ops))
    reference = None
    if case.reference:
        start = time.perf_counter()
        ipopt = solve(problem, dataclasses.replace(SETTINGS, solver="ipopt", max_iterations=300))
        seconds = time.perf_counter() - start
        W = ipopt.weights
        ipopt_cost = float(problem.cost(W, problem.signals(W, ops), ops))
        reference = Reference(seconds, ipopt.iterations, ipopt_cost, ipopt.status)
    result = last[SETTINGS]
    return Ours(statistics.median(times[SETTINGS]), result.iterations, str(result.status),
                cost(SETTINGS), statistics.median(times[UNSCREENED]), cost(UNSCREENED),
                statistics.median(times[COLD]), last[COLD].iterations, cost(COLD),
                tight_cost, reference)  # fmt: skip


def _problem(case: Case) -> EnergyProblem:
    driven = DrivenJoints.of(case.robot, case.joints)
    return build_problem(
        case.dmp,
        driven,
        case.subgoals,
        x0=None,
        goal=None,
        tau=None,
        dt=case.dt,
        torque_limits=None,
        objective="torque",
        smoothing=SETTINGS.power_smoothing,
        trust_weight=SETTINGS.trust_weight,
        samples_per_basis=SETTINGS.samples_per_basis,
        max_deviation=SETTINGS.max_deviation,
    )


class BlackBox:
    """Cost and constraint excess of weights ``w_p + N z``, a whole CMA-ES population at
    a time (one rollout per candidate; the RNEA of all their samples in one sweep)."""

    def __init__(self, problem: EnergyProblem) -> None:
        self.problem, self.ops = problem, numpy_ops(problem.joints)
        rows = problem.linear_rows
        eq = np.isin(rows.names, GOAL_GROUPS)
        A, target = rows.A[eq], rows.lower[eq] - rows.b[eq]
        w0 = problem.weights.T.ravel()
        self.w_p = w0 - np.linalg.pinv(A) @ (A @ w0 - target)
        self.N = null_space(A)
        self.groups = [g for g in problem.constraints if g.name not in GOAL_GROUPS]
        self.rollouts = 0

    def __call__(self, Z: np.ndarray) -> list[tuple[float, float, float]]:
        """``(penalised cost, cost, largest violation)`` of each row of ``Z``."""
        problem, amap = self.problem, self.problem.amap
        n_basis, n_dof = problem.weights.shape
        Ws = (self.w_p + Z @ self.N.T).reshape(len(Z), n_dof, n_basis).transpose(0, 2, 1)
        x, xd, xdd = (
            np.einsum("kb,lbj->lkj", S, Ws) + o
            for S, o in ((amap.Sx, amap.ox), (amap.Sv, amap.ov), (amap.Sa, amap.oa))
        )
        n = amap.t.size
        tau = problem.joints.torques(*(a.reshape(-1, n_dof) for a in (x, xd, xdd)))
        tau = tau.reshape(len(Z), n, -1)
        self.rollouts += len(Z)
        out = []
        for i, W in enumerate(Ws):
            signals = Signals(x[i], xd[i], xdd[i], tau[i])
            cost = float(problem.cost(W, signals, self.ops))
            over = np.concatenate([g.excess(signals) for g in self.groups])
            out.append((cost + PENALTY * float(over @ over), cost, float(over.max(initial=0.0))))
        return out


class Run(NamedTuple):
    """A CMA-ES run: seconds and rollouts when the best feasible cost first came within
    each of ``MILESTONES`` of ``J*`` (``None``: not within the budget), the best feasible
    cost, and the totals."""

    reached: dict[float, tuple[float, int] | None]
    best: float
    seconds: float
    rollouts: int


def cmaes(case: Case, target: float) -> Run:
    """CMA-ES (seeded) until a feasible cost within 1 % of ``target`` or the budget."""
    box = BlackBox(_problem(case))
    options = {"seed": 1, "verbose": -9, "maxfevals": case.budget, "tolfun": 0, "tolx": 0}
    es = cma.CMAEvolutionStrategy(np.zeros(box.N.shape[1]), SIGMA0, options)
    reached: dict[float, tuple[float, int] | None] = dict.fromkeys(MILESTONES)
    best = np.inf
    start = time.perf_counter()
    while not es.stop() and reached[WITHIN] is None:
        candidates = es.ask()
        scores = box(np.asarray(candidates))
        es.tell(candidates, [s[0] for s in scores])
        best = min([best, *(c for _, c, v in scores if v <= FEASIBLE)])
        for gap in MILESTONES:
            if reached[gap] is None and best <= target * (1 + gap):
                reached[gap] = (time.perf_counter() - start, box.rollouts)
    return Run(reached, best, time.perf_counter() - start, box.rollouts)


def main() -> None:
    print(
        f"{'case':<15} {'optimiser':<10} {'J':>8}  "
        + "  ".join(f"{f'within {g:.0%}':>17}" for g in MILESTONES)
        + "  speed-up at 1 %"
    )
    for case in cases():
        mine = ours(case)
        ours_cell = f"{mine.seconds:7.3f}s {mine.iterations:7d}"
        print(
            f"{case.name:<15} {'cbopt':<10} {mine.optimum:8.5f}  "
            + "  ".join(f"{ours_cell:>17}" for _ in MILESTONES)
            + f"  ({mine.status})"
        )
        gap = mine.unscreened_optimum / mine.optimum - 1
        print(
            f"{'':<15} {'unscreened':<10} {mine.unscreened_optimum:8.5f}  "
            + f"{mine.unscreened_seconds:7.3f}s full solve, J gap {gap:+.1e}, "
            + f"screening {mine.unscreened_seconds / mine.seconds:.1f}× faster"
        )
        if mine.cold_iterations != mine.iterations or mine.cold_optimum != mine.optimum:
            gap = mine.cold_optimum / mine.optimum - 1
            slower = mine.cold_seconds / mine.seconds
            print(f"{'':<15} {'cold':<10} {mine.cold_optimum:8.5f}  {mine.cold_seconds:7.3f}s "
                  f"{mine.cold_iterations} iterations from the learned weights (no coarse "
                  f"start), J gap {gap:+.1e}, {slower:.1f}× slower")  # fmt: skip
        print(f"{'':<15} {'tight':<10} {mine.tight_optimum:8.5f}  relative_tolerance 1e-10: "
              f"the default stops {mine.optimum / mine.tight_optimum - 1:+.1e} above")  # fmt: skip
        ref = mine.reference
        if ref is not None:
            gap, slower = mine.optimum / ref.optimum - 1, ref.seconds / mine.seconds
            print(f"{'':<15} {'IPOPT':<10} {ref.optimum:8.5f}  {ref.seconds:7.3f}s "
                  f"{ref.iterations} iterations (once, {ref.status}), J* gap {gap:+.1e}, "
                  f"{slower:.0f}× slower")  # fmt: skip
        if not case.budget:
            print(f"{'':<15} {'CMA-ES':<10} not run ({case.dmp.weights.size} weights)")
            continue
        run = cmaes(case, mine.optimum)
        cells = [
            f"{r[0]:7.2f}s {r[1]:7d}" if r else f"> {run.rollouts} (budget)"
            for r in run.reached.values()
        ]
        done = run.reached[WITHIN]
        t_peer, n_peer, bound = (*done, "") if done else (run.seconds, run.rollouts, "≥ ")
        speed = (
            f"{bound}{t_peer / mine.seconds:.0f}× time, "
            f"{bound}{n_peer / mine.iterations:.0f}× rollouts"
        )
        print(
            f"{'':<15} {'CMA-ES':<10} {run.best:8.5f}  "
            + "  ".join(f"{c:>17}" for c in cells)
            + f"  {speed}"
        )


if __name__ == "__main__":
    main()

"""Every HQP back-end on the problem sets of the robustness issue, against an independent
reference; the fall-back between back-ends; the issue's reproducers.

Problem sets (generated once per session, shared by every back-end):

- 1000 random configurations within the limits of each of the Panda and the uBot, at the
  velocity level and at the acceleration level (random joint velocities, effort limits
  as an inequality level above the tasks), far targets at high gains so that bounds bind;
- 300 random rank-deficient multi-level problems with a binding box.

Each back-end solves them *alone* (``fallback=()``), and where it fails, again with its
default fall-backs. The reference is SciPy's bounded least squares (``lsq_linear``) level
by level under the equality constraints of the levels above, checked by a KKT
certificate (non-negative least squares).
"""

from __future__ import annotations

import numpy as np
import pytest
from scipy.optimize import lsq_linear, nnls

from cbopt import cb
from cbopt.cb.hqp import (
    Equality,
    Inequality,
    LevelStatus,
    LexicographicSettings,
    backends,
    solve_lexicographic,
)
from cbopt.cb.hqp.backends.base import LevelQP
from cbopt.cb.hqp.backends.daqp_backend import DaqpBackend, DaqpSettings
from cbopt.errors import ArgumentTypeError, InputError

BACKENDS = [b for b in backends.available() if backends.make(b).handles_constraints]
EXACT = LexicographicSettings()  # no singularity damping: the reference knows none
CASES = ["panda velocity", "panda acceleration", "ubot velocity", "ubot acceleration", "random"]
CONFIGURATIONS, RANDOM_PROBLEMS = 1000, 300  # per robot case; the random case
# Failures of a back-end *alone* (no fall-back), measured with the settings' defaults on
# these sets; the fall-back solves every one of them. OSQP's are degenerate levels whose
# optimum is a vertex of many active rows with a flat objective, where ADMM does not reach
# 1e-9 in 2 × 4000 iterations; ProxQP's one reports a feasible level primal infeasible.
ALONE = {
    "osqp": {"panda velocity": 26, "panda acceleration": 77, "ubot velocity": 1, "random": 6},
    "proxsuite": {"random": 1},
}
# The reference is computed on every problem of the random set and on every 25th robot
# problem (its BVLS solves take ~20 ms a problem); the leak (K − 1 more solves of a
# problem) on every 2nd problem of the random set and every 5th robot problem.
REFERENCE_EVERY = {"random": 1}
LEAK_EVERY = {"random": 2}


# ---------------------------------------------------------------------- reference
def _bounded_lsq(M, rhs, lb, ub):
    """``argmin ‖M y − rhs‖²`` over ``lb ≤ y ≤ ub`` by SciPy's ``lsq_linear``: BVLS, or
    the trust-region reflective method where BVLS breaks down (SciPy 1.17's BVLS frees a
    variable with a round-off gradient and divides 0/0 when its step is zero). Variables
    with ``lb = ub`` are fixed first (``lsq_linear`` wants ``lb < ub``)."""
    fixed = lb >= ub
    y = np.where(fixed, lb, 0.0)
    free = ~fixed
    A, b = M[:, free], rhs - M[:, fixed] @ lb[fixed]
    result = lsq_linear(A, b, bounds=(lb[free], ub[free]), method="bvls", tol=1e-15)
    if result.status <= 0 or not np.isfinite(result.x).all():
        result = lsq_linear(A, b, bounds=(lb[free], ub[free]), method="trf", tol=1e-15,
                            lsq_solver="exact")  # fmt: skip
    y[free] = result.x
    return y


def _constrained_lsq(F, f, E, t, lb, ub, y):
    """``argmin ‖F y − f‖²`` over ``lb ≤ y ≤ ub`` and ``E y = t`` (``E = None``: no
    equalities), from the feasible ``y``, by the proximal method of multipliers
    (Rockafellar 1976): ``y ← argmin_box ‖F y − f‖² + w²‖E y − t + u‖² + δ²‖y − y_prev‖²``,
    ``u ← u + E y − t``, until ``E y = t`` and the objective stops falling. Each step is
    one bounded least squares (SciPy's BVLS, an active-set method); the proximal rows give
    it full column rank (BVLS returns non-optimal points on rank-deficient problems), and
    ``w`` grows tenfold whenever ``‖E y − t‖`` falls by less than 4 (Bertsekas 1982)."""
    k = F.shape[1]
    top = max(1.0, np.linalg.norm(F, 2))
    ratio = 0.0 if E is None else top / max(1e-12, np.linalg.norm(E, 2))
    w, delta = 1e3 * ratio, 1e-6 * top
    u = np.zeros(0 if E is None else E.shape[0])
    goal = 1e-13 * max(1.0, float(np.abs(y).max(initial=0.0)))
    last = cost = np.inf
    for _ in range(200):
        blocks, rhs = [F, delta * np.eye(k)], [f, delta * y]
        if E is not None:
            blocks.append(w * E)
            rhs.append(w * (t - u))
        y = _bounded_lsq(np.vstack(blocks), np.concatenate(rhs), lb, ub)
        r = np.zeros(0) if E is None else E @ y - t
        u += r
        size = float(np.abs(r).max(initial=0.0))
        cost, fell = float(np.sum((F @ y - f) ** 2)), cost - float(np.sum((F @ y - f) ** 2))
        if size <= goal and fell <= 1e-15 * max(1.0, cost):
            return y
        if size > 0.25 * last and w < 1e8 * ratio:
            w, u = 10.0 * w, 0.01 * u  # the multiplier w²u stays
        last = size
    raise AssertionError(f"the reference did not converge: ‖E y − t‖ = {size:.1e}")


def _terms(levels, lower, upper):
    """The lexicographic problem as least-squares terms on boxed variables
    ``y = (x, s_1, …, s_J)`` (see :func:`lexicographic_reference`): ``([(F_k, f_k)], lb, ub)``."""
    n = len(lower)
    slacks = [level for level in levels if isinstance(level, Inequality)]
    p = sum(level.C.shape[0] for level in slacks)
    lb = np.concatenate([lower, *(level.lower for level in slacks)])
    ub = np.concatenate([upper, *(level.upper for level in slacks)])
    terms, offset = [], n
    for level in levels:
        if isinstance(level, Inequality):
            rows = level.C.shape[0]
            F = np.zeros((rows, n + p))
            F[:, :n], F[:, offset : offset + rows] = level.C, -np.eye(rows)
            terms.append((F, np.zeros(rows)))
            offset += rows
        else:
            terms.append((np.hstack([level.A, np.zeros((level.A.shape[0], p))]), level.b))
    terms.append((np.eye(n, n + p), np.zeros(n)))
    return terms, lb, ub


def lexicographic_reference(levels, lower, upper):
    """``(x, optimal residual of each level, certified)`` of a lexicographic problem, by an
    algorithm that shares nothing with the null-space cascade under test.

    The variables are ``y = (x, s_1, …, s_J)``, one slack vector per inequality level,
    boxed by ``lower ≤ x ≤ upper`` and ``lower_j ≤ s_j ≤ upper_j``. Each level is a least
    squares ``‖F_k y − f_k‖²``: an equality ``[A_k 0] y − b_k``, an inequality
    ``[C_j … −I …] y`` (its least value is the squared least violation), and finally
    ``[I 0] y`` for ``min ‖x‖²``. Level k is solved over the box with the equality
    constraints ``F_i y = F_i y_{k−1}`` of every level i above (the optimal residual of
    a least-squares level is unique), by :func:`_constrained_lsq` in the full space.
    ``certified`` says whether the answer passes :func:`_certified` (SciPy's BVLS stops
    early on some degenerate problems; the comparison uses certified answers only)."""
    n = len(lower)
    terms, lb, ub = _terms(levels, lower, upper)
    y = np.clip(np.zeros(lb.size), lb, ub)
    above, residuals = [], []
    for F, f in terms:
        E = np.vstack(above) if above else None
        y = _constrained_lsq(F, f, E, None if E is None else E @ y, lb, ub, y)
        residuals.append(float(np.linalg.norm(F @ y - f)))
        above.append(F)
    return y[:n], residuals[:-1], _certified(terms, lb, ub, y)


def _certified(terms, lb, ub, y, tol=1e-8):
    """Whether ``y`` is the lexicographic optimum, level by level: the relative residual of
    ``∇f_k(y) + Eᵀμ − λ_lo + λ_hi = 0`` with ``μ`` free (``E`` the rows of the levels
    above), ``λ ≥ 0`` on the bounds active at ``y``, at most ``tol`` — each by SciPy's
    non-negative least squares (Lawson–Hanson), ``μ = μ⁺ − μ⁻``."""
    at_lo, at_hi = np.flatnonzero(y <= lb + 1e-9), np.flatnonzero(y >= ub - 1e-9)
    eye = np.eye(lb.size)
    for k, (F, f) in enumerate(terms):
        g = F.T @ (F @ y - f)
        E = np.vstack([F_i for F_i, _ in terms[:k]]) if k else np.zeros((0, lb.size))
        M = np.hstack([E.T, -E.T, -eye[:, at_lo], eye[:, at_hi]])
        # (SciPy 1.17's nnls crashes the interpreter on a matrix without columns)
        fit = nnls(M, -g, maxiter=50 * M.shape[1])[0] if M.shape[1] else np.zeros(0)
        residual = np.linalg.norm(M @ fit + g)
        if residual > tol * max(1.0, float(np.linalg.norm(g))):
            return False
    return True


# ---------------------------------------------------------------------- problem sets
def _configurations(robot, rng, count, margin=0.002):
    """``count`` configurations drawn at once, uniform within the position limits shrunk
    by ``margin`` (continuous joints uniform in [−π, π)), as ``robot.random_configuration``
    draws one."""
    q_idx, v_idx = robot.bounded_coordinates()
    start = robot.neutral()
    steps = rng.uniform(-np.pi, np.pi, (count, robot.nv))
    lower, upper = robot.lower[q_idx] + margin, robot.upper[q_idx] - margin
    steps[:, v_idx] = rng.uniform(lower, upper, (count, q_idx.size)) - start[q_idx]
    return [robot.integrate(start, step) for step in steps]


def _robot_problems(robot, acceleration, count, seed):
    """Random configurations within the limits (and velocities within them at the
    acceleration level) with far targets at high gains, as lexicographic problems
    ``(levels, lower, upper)``: the levels and box the QP builds at that state."""
    rng = np.random.default_rng(seed)
    if robot.name == "panda":
        home = robot.frame_placement(robot.q0, "panda_hand")
        pos = cb.FramePosition(robot, "panda_hand", home.translation, gain=20)
        ori = cb.FrameOrientation(robot, "panda_hand", home.rotation, gain=20)
        movers = [(pos, home.translation, 0.3)]
        composite = cb.stack(pos, ori, cb.Posture(robot, gain=5))
    else:
        movers, hands = [], []
        for side in ("left", "right"):
            start = robot.frame_position(robot.q0, f"{side}_hand")
            hand = cb.FramePosition(robot, f"{side}_hand", start, tau=f"{side}_arm", gain=20)
            hands.append(hand)
            movers.append((hand, start, 0.2))
        head = cb.FrameOrientation(robot, "head", np.eye(3), "head", gain=20)
        composite = cb.stack(tuple(hands), head, cb.Posture(robot, gain=5))
    hqp = cb.HierarchicalQP(robot, cb.HQPSettings(solver=EXACT))
    offsets = rng.normal(size=(count, len(movers), 3))
    speeds = rng.uniform(-1.0, 1.0, (count, robot.nv)) * robot.velocity_limit
    problems = []
    for k, q in enumerate(_configurations(robot, rng, count)):
        for (controller, center, spread), offset in zip(movers, offsets[k], strict=True):
            controller.target = center + spread * offset
        state = cb.SensorSnapshot(0.0, q, speeds[k] if acceleration else np.zeros(robot.nv))
        problems.append(hqp.problem(state, composite, 0.01, acceleration=acceleration))
    return problems


def _random_problems(count, seed):
    """Random rank-deficient stacks of 2–4 levels on 3–9 variables with a binding box."""
    rng = np.random.default_rng(seed)
    problems = []
    for _ in range(count):
        n, depth = int(rng.integers(3, 10)), int(rng.integers(2, 5))
        levels = []
        for k in range(depth):
            m = int(rng.integers(1, n))
            rank = int(rng.integers(1, m + 1))
            A = rng.normal(size=(m, rank)) @ rng.normal(size=(rank, n))
            levels.append(Equality(A, 2.0 * rng.normal(size=m), name=f"level {k}"))
        problems.append((levels, -rng.uniform(0.1, 1.0, n), rng.uniform(0.1, 1.0, n)))
    return problems


@pytest.fixture(scope="session")
def problem_sets(panda, ubot):
    sets = {"random": _random_problems(RANDOM_PROBLEMS, seed=300)}
    for seed, case in enumerate(CASES[:4]):
        name, level = case.split()
        robot = panda if name == "panda" else ubot
        acceleration = level == "acceleration"
        sets[case] = _robot_problems(robot, acceleration, CONFIGURATIONS, seed=1000 + seed)
    return sets


@pytest.fixture(scope="session")
def references(problem_sets):
    """Per case, ``{index: (x, residuals, certified)}`` of the independent reference."""
    out = {}
    for case, problems in problem_sets.items():
        stride = REFERENCE_EVERY.get(case, 25)
        out[case] = {
            k: lexicographic_reference(*problems[k]) for k in range(0, len(problems), stride)
        }
    return out


def test_the_reference_is_exact_on_a_problem_solved_by_hand():
    """x0 + x1 = 1 first, then x = (2, 0, 3) within x ≤ 1.5: (1.5, −0.5, 1.5)."""
    levels = [Equality(np.array([[1.0, 1.0, 0.0]]), [1.0]), Equality(np.eye(3), [2.0, 0.0, 3.0])]
    x, residuals, certified = lexicographic_reference(levels, np.full(3, -np.inf), np.full(3, 1.5))
    assert np.allclose(x, [1.5, -0.5, 1.5], atol=1e-10) and certified
    assert residuals[0] <= 1e-10
    ineq = Inequality(np.array([[1.0, 0.0], [-1.0, 0.0]]), upper=[-1.0, -1.0])
    x, residuals, certified = lexicographic_reference(
        [ineq, Equality(np.eye(2), [5.0, 2.0])], np.full(2, -np.inf), np.full(2, np.inf)
    )
    assert np.allclose(x, [0.0, 2.0], atol=1e-9) and certified
    assert residuals[0] == pytest.approx(np.sqrt(2.0), abs=1e-9)


# ---------------------------------------------------------------------- every back-end
def _leak(backend, levels, lower, upper, full):
    """How much worse any level k gets when the levels below it are added: the largest
    ``residual_k(full stack) − residual_k(levels ≤ k)``, each solve on a fresh back-end."""
    worst = 0.0
    for k in range(len(levels) - 1):
        part = solve_lexicographic(
            levels[: k + 1], lower, upper, backend=backend, fallback=(), settings=EXACT
        )
        worst = max(worst, full.residuals[k] - part.residuals[k])
    return worst


@pytest.mark.parametrize("case", CASES)
@pytest.mark.parametrize("backend", BACKENDS)
def test_every_backend_on_every_problem(backend, case, problem_sets, references, record_property):
    """Each back-end alone (``fallback=()``) on every problem of the set: at most the
    measured number of failures (:data:`ALONE`; none for DAQP), each one a ``FAILED``
    status that names the back-end and the residuals, never a silent ``x``; with the
    default fall-backs every one of them is solved, and the solution says by whom. No
    level is worse for the levels below it (leak ≤ 1e-9, on every ``LEAK_EVERY``-th
    problem), the bounds hold, and ``x`` (alone, or with the fall-back where it failed
    alone) equals the certified reference within 1e-6."""
    failures = compared = 0
    leak = deviation = violation = 0.0
    for k, (levels, lower, upper) in enumerate(problem_sets[case]):
        sol = solve_lexicographic(levels, lower, upper, backend=backend, fallback=(),
                                  settings=EXACT)  # fmt: skip
        if sol.ok:
            if k % LEAK_EVERY.get(case, 5) == 0:
                leak = max(leak, _leak(backend, levels, lower, upper, sol))
        else:
            failures += 1
            assert str(sol).startswith(f"failed ({backend}; level") and "residuals" in str(sol)
            sol = solve_lexicographic(levels, lower, upper, backend=backend, settings=EXACT)
            assert sol.ok and any(sol.fallback), str(sol)
            for j, fell_back in enumerate(sol.fallback):
                if fell_back:
                    assert sol.attempts[j][0].backend == backend
                    assert f"solved by {sol.backend_used[j]} after {backend}" in str(sol)
        violation = max(violation, sol.bound_violation)
        reference = references[case].get(k)
        if reference is not None and reference[2]:
            compared += 1
            deviation = max(deviation, float(np.abs(sol.x - reference[0]).max()))
    for name, value in [("failures", failures), ("leak", leak), ("deviation", deviation)]:
        record_property(name, value)
    print(f"{backend} alone on {case}: {failures} failures (all solved by a fall-back), "
          f"leak {leak:.1e}, |Δx| to the reference {deviation:.1e} on {compared}, "
          f"bound violation {violation:.1e}")  # fmt: skip
    assert failures <= ALONE.get(backend, {}).get(case, 0)
    assert leak <= 1e-9
    assert deviation <= 1e-6 and compared >= 0.8 * len(references[case])
    assert violation <= LexicographicSettings().answer_tolerance


# ---------------------------------------------------------------------- reproducers
@pytest.mark.parametrize("backend", BACKENDS)
def test_a_target_far_beyond_the_bounds_gives_the_bound(backend):
    """The issue's reproducer: a target 1e15 away returned x = 0, status failed (fine up
    to 1e14). Equilibrated (:mod:`cbopt.cb.hqp.scaling`), every back-end gives the bound."""
    for target in (1e14, 1e15, 1e20, 1e300):
        sol = solve_lexicographic([(np.eye(4), np.full(4, target))], upper=np.ones(4),
                                  backend=backend, fallback=())  # fmt: skip
        assert sol.ok, str(sol)
        assert np.allclose(sol.x, 1.0, atol=1e-6)


@pytest.mark.filterwarnings("ignore:overflow encountered")
def test_a_target_that_overflows_is_a_named_failure_not_a_silent_x():
    """``(2·1e308)`` overflows float64 in the level's gradient: the solve says so."""
    sol = solve_lexicographic([(2.0 * np.eye(2), np.full(2, 1e308))], upper=np.ones(2))
    assert not sol.ok and sol.level_status[0] is LevelStatus.FAILED
    assert "overflows" in str(sol) and "residuals" in str(sol)


def test_daqp_solves_the_strictly_convex_posture_level_it_called_infeasible(ubot):
    """The issue's DAQP reproducer: problem 70 of the uBot acceleration-level stacks of
    seed 11, found by a seeded search with the former code (seeds 3–16; 2 in 1000 uBot
    acceleration-level posture levels failed so), where DAQP called the posture level
    (``H = I``: strictly convex; feasible, OSQP solved it) infeasible. Equilibrated, with
    its primal tolerances tried in turn, DAQP alone solves it, and equals the reference."""
    levels, lower, upper = _robot_problems(ubot, True, 71, seed=11)[70]
    posture = levels[-1]
    assert isinstance(posture, Equality) and posture.identity
    sol = solve_lexicographic(levels, lower, upper, backend="daqp", fallback=(), settings=EXACT)
    assert sol.ok and sol.backend_used[-2] == "daqp", str(sol)  # its QP was needed
    reference, _, certified = lexicographic_reference(levels, lower, upper)
    assert certified and np.abs(sol.x - reference).max() <= 1e-6


def test_a_failing_backend_hands_the_level_to_the_next():
    """A DAQP limited to one iteration cannot solve a level that needs a QP: ProxQP takes
    it, and the solution records it in backend_used, fallback, repr and str."""
    hobbled = DaqpBackend(DaqpSettings(iter_limit=1, eps_prox=(1e-3,), primal_tol=(1e-10,)))
    A, b = np.array([[1.0, 1.0, 0.0], [0.0, 1.0, 1.0]]), np.array([3.0, -2.0])
    sol = solve_lexicographic([(A, b)], upper=np.ones(3), backend=hobbled,
                              fallback=("proxsuite",))  # fmt: skip
    assert sol.ok and sol.fallback[0] and sol.backend_used[0] == "proxsuite"
    assert [a.backend for a in sol.attempts[0]] == ["daqp", "proxsuite"]
    assert "fallback=(True" in repr(sol) and "backend_used=('proxsuite'" in repr(sol)
    assert "level 0 solved by proxsuite after daqp: iteration limit" in str(sol)
    alone = solve_lexicographic([(A, b)], upper=np.ones(3), backend=hobbled, fallback=())
    assert not alone.ok and str(alone).startswith("failed (daqp; level 0 unsolved after daqp")
    reference, _, certified = lexicographic_reference(
        [Equality(A, b)], np.full(3, -np.inf), np.ones(3)
    )
    assert certified and np.allclose(sol.x, reference, atol=1e-6)


def test_the_hqp_records_its_backends_and_fallbacks(ubot):
    hqp = cb.HierarchicalQP(ubot, cb.HQPSettings(backend="osqp"))
    assert [b.name for b in hqp.backends] == ["osqp", "daqp", "proxsuite"]
    hqp.solve(ubot.q0, cb.Posture(ubot), 0.01)
    assert "backend_used=" in repr(hqp.last) and str(hqp.last.solution).startswith("optimal")
    alone = cb.HierarchicalQP(ubot, cb.HQPSettings(backend="osqp", fallback=()))
    assert [b.name for b in alone.backends] == ["osqp"]


# ---------------------------------------------------------------------- bounds and input
def test_scalar_bounds_are_broadcast():
    sol = solve_lexicographic([(np.eye(3), [2.0, -2.0, 0.5])], lower=-1.0, upper=1.0)
    assert np.allclose(sol.x, [1.0, -1.0, 0.5])
    assert np.allclose(sol.lower, -1.0) and sol.lower.shape == (3,)


@pytest.mark.parametrize(
    ("kwargs", "error", "words"),
    [
        ({"levels": [], "upper": 1.0}, InputError, "vector bound"),
        ({"levels": [(np.eye(2), [0, 0])], "upper": "1"}, ArgumentTypeError, "real number"),
        ({"levels": [(np.eye(2), [0, 0])], "lower": None, "upper": [1.0]}, InputError,
         "shape"),
        ({"levels": [(np.eye(2), [0, 0])], "fallback": "osqp"}, InputError, "sequence"),
    ],
)  # fmt: skip
def test_bad_bounds_and_fallbacks_are_named(kwargs, error, words):
    with pytest.raises(error, match=words):
        solve_lexicographic(**kwargs)


def test_equilibration_keeps_the_minimiser():
    """Unit rows and a gradient of at most 1, the same minimiser (module scaling)."""
    from cbopt.cb.hqp.scaling import equilibrate

    rng = np.random.default_rng(3)
    G = rng.normal(size=(5, 3)) * np.array([[1e-3], [1.0], [10.0], [1e-17], [2.0]])
    qp = LevelQP(4.0 * np.eye(3), np.array([40.0, -8.0, 2.0]), G, -np.ones(5), np.ones(5))
    scaled = equilibrate(qp, EXACT.row_floor)
    assert scaled.G.shape == (4, 3)  # the 1e-17 row is round-off: dropped
    assert np.allclose(np.linalg.norm(scaled.G, axis=1), 1.0)
    assert np.abs(scaled.g).max() == pytest.approx(1.0) and scaled.H.max() <= 1.0
    z = DaqpBackend().solve(qp).z
    assert np.allclose(DaqpBackend().solve(scaled).z, z, atol=1e-9)

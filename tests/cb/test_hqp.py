"""The strict lexicographic solver on plain matrices, once per installed back-end (each
alone: ``fallback=()``; the fall-backs and the issue's problem sets are in
``test_hqp_backends.py``)."""

from __future__ import annotations

import numpy as np
import pytest

from cbopt.cb.hqp import (
    Equality,
    Inequality,
    LevelStatus,
    LexicographicSettings,
    backends,
    solve_lexicographic,
)
from cbopt.errors import InputError, NonFiniteError, ShapeError, UnknownNameError

QP_BACKENDS = [b for b in backends.available() if backends.make(b).handles_constraints]
# How many of the 200 random stacks each back-end gets (the slow ones fewer, for time).
SAMPLE = {"daqp": 200, "osqp": 30, "proxsuite": 30}
# Measured distance to the reference of the iterative back-ends, their answers polished
# (cbopt.cb.hqp.polish), with the settings' defaults: osqp 3e-9, proxsuite 3e-9.
ACCURACY = 1e-6


def test_all_four_backends_are_registered():
    assert set(backends.available()) >= {"daqp", "proxsuite", "osqp", "numpy"}


@pytest.mark.parametrize("backend", QP_BACKENDS)
def test_lower_levels_never_change_a_higher_residual(backend, stacks, record_property):
    """Strictness: on random rank-deficient stacks with binding boxes, solving with the
    levels below k added changes no residual of a level ≤ k by more than 1e-9. (A fresh
    back-end per solve: a warm start would make repeated solves differ by the solver's
    tolerance, which is not a leak.)"""
    leak = 0.0
    for levels, lo, hi in stacks[: SAMPLE.get(backend, 30)]:
        full = solve_lexicographic(levels, lo, hi, backend=backend, fallback=())
        for k in range(1, len(levels)):
            part = solve_lexicographic(levels[:k], lo, hi, backend=backend, fallback=())
            leak = max(
                leak, *(abs(a - b) for a, b in zip(part.residuals, full.residuals[:k], strict=True))
            )
    record_property("leak", leak)
    print(f"{backend}: largest leak into a higher level {leak:.1e}")
    assert leak <= 1e-9


def test_daqp_has_no_failure_and_matches_an_independent_reference(stacks, lexicographic_reference):
    """The default back-end on all 200 stacks: never fails, never leaves the box, and
    equals SLSQP's level-by-level full-space solve within 1e-6."""
    worst = 0.0
    for levels, lo, hi in stacks:
        sol = solve_lexicographic(levels, lo, hi)
        assert sol.ok, sol.level_status
        assert sol.bound_violation <= 1e-9
        worst = max(worst, float(np.abs(sol.x - lexicographic_reference(levels, lo, hi)).max()))
    print(f"daqp vs SLSQP reference: largest |Δx| {worst:.1e}")
    assert worst <= 1e-6


@pytest.mark.parametrize("backend", [b for b in QP_BACKENDS if b != "daqp"])
def test_other_backends_match_the_reference_where_they_solve(
    backend, stacks, lexicographic_reference, record_property
):
    failures, worst = 0, 0.0
    for levels, lo, hi in stacks[: SAMPLE.get(backend, 30)]:
        sol = solve_lexicographic(levels, lo, hi, backend=backend, fallback=())
        if not sol.ok:
            failures += 1
            continue
        worst = max(worst, float(np.abs(sol.x - lexicographic_reference(levels, lo, hi)).max()))
    record_property("failures", failures)
    print(f"{backend}: {failures} failed stacks, largest |Δx| to the reference {worst:.1e}")
    assert worst <= ACCURACY
    assert failures == 0


def _projector_reference(levels, n):
    """Textbook recursive projection with projector matrices and ``numpy.linalg.pinv``."""
    x, P = np.zeros(n), np.eye(n)
    for A, b in levels:
        AP = A @ P
        top = np.linalg.norm(AP, 2)
        if top <= 1e-10:  # nothing left for this level (same rank rule as the cascade)
            continue
        pinv = np.linalg.pinv(AP, rcond=1e-10 * max(1.0, top) / top)
        x = x + pinv @ (b - A @ x)
        P = P - pinv @ AP
    return x


@pytest.mark.parametrize("backend", backends.available())
def test_unbounded_stacks_equal_recursive_projection(backend, stacks):
    for levels, lo, _ in stacks[:50]:
        sol = solve_lexicographic(levels, backend=backend, fallback=())
        assert np.allclose(sol.x, _projector_reference(levels, lo.size), atol=1e-9)


def test_ranks_and_nullity_describe_the_stack():
    A1 = np.array([[1.0, 0, 0, 0], [2.0, 0, 0, 0]])  # rank 1
    A2 = np.array([[1.0, 1, 0, 0], [0, 0, 1, 0]])  # adds rank 2 below A1
    sol = solve_lexicographic([(A1, [1.0, 2.0]), (A2, [0.0, 1.0])])
    assert sol.ranks == (1, 2) and sol.nullity == 1
    assert np.allclose(sol.x, [1.0, -1.0, 1.0, 0.0])  # minimum norm in the last direction


def test_a_conflicting_lower_level_takes_what_is_left():
    """x0 + x1 = 1 first; then x = (2, 0, 3) at best, inside x ≤ 1.5."""
    A1, A2 = np.array([[1.0, 1.0, 0.0]]), np.eye(3)
    sol = solve_lexicographic([(A1, [1.0]), (A2, [2.0, 0.0, 3.0])], upper=np.full(3, 1.5))
    assert np.allclose(sol.x, [1.5, -0.5, 1.5])
    assert sol.residuals[0] <= 1e-12 and str(sol.status) == "optimal"


# ---------------------------------------------------------------------- inequality levels
@pytest.mark.parametrize("backend", QP_BACKENDS)
def test_infeasible_inequality_level_gets_its_least_violation(backend):
    """x0 ≤ −1 and x0 ≥ 1 cannot both hold: least violation is x0 = 0 (1 on each row),
    and a lower level asking for x0 = 5 cannot move it."""
    ineq = Inequality(np.array([[1.0, 0.0], [-1.0, 0.0]]), upper=[-1.0, -1.0])
    sol = solve_lexicographic([ineq, (np.eye(2), [5.0, 2.0])], backend=backend, fallback=())
    assert sol.level_status[0] is LevelStatus.RELAXED
    assert str(sol.status) == "relaxed" and sol.ok
    assert np.allclose(sol.x, [0.0, 2.0], atol=1e-6)
    assert sol.residuals[0] == pytest.approx(np.sqrt(2.0), abs=1e-6)


@pytest.mark.parametrize("backend", QP_BACKENDS)
def test_inequality_against_the_box_takes_the_box_first(backend):
    sol = solve_lexicographic(
        [(np.eye(2), [0.0, 0.3])],
        lower=[-1.0, -1.0],
        upper=[1.0, 1.0],
        inequalities=Inequality(np.array([[1.0, 0.0]]), lower=[2.0]),
        backend=backend,
        fallback=(),
    )
    assert np.allclose(sol.x, [1.0, 0.3], atol=1e-6)
    assert sol.residuals[0] == pytest.approx(1.0, abs=1e-6)
    assert sol.level_status[0] is LevelStatus.RELAXED


@pytest.mark.parametrize("backend", QP_BACKENDS)
def test_feasible_inequality_binds_the_levels_below(backend):
    ineq = Inequality(np.array([[1.0, 1.0]]), upper=[1.0], lower=[-1.0])
    sol = solve_lexicographic([ineq, (np.eye(2), [2.0, 1.0])], backend=backend, fallback=())
    assert np.allclose(sol.x, [1.0, 0.0], atol=1e-6)
    assert sol.residuals[0] <= 1e-8 and str(sol.status) == "optimal"


def test_random_inequality_levels_match_the_reference(stacks, lexicographic_reference):
    """A feasible inequality level above random stacks equals SLSQP with the inequality as
    a hard constraint of every level."""
    rng = np.random.default_rng(7)
    for levels, lo, hi in stacks[:40]:
        C = rng.normal(size=(2, lo.size))
        d = np.abs(rng.normal(size=2)) * 0.1  # x = 0 is feasible, so the level is too
        sol = solve_lexicographic(levels, lo, hi, inequalities=Inequality(C, upper=d))
        assert sol.residuals[0] <= 1e-9
        assert (C @ sol.x <= d + 1e-9).all()
        reference = lexicographic_reference(levels, lo, hi, hard_inequality=(C, d))
        assert np.allclose(sol.x, reference, atol=1e-5)


# ---------------------------------------------------------------------- settings and input
def test_minimum_norm_can_be_turned_off():
    A = np.array([[1.0, 1.0]])
    on = solve_lexicographic([(A, [2.0])])
    off = solve_lexicographic([(A, [2.0])], settings=LexicographicSettings(minimum_norm=False))
    assert np.allclose(on.x, [1.0, 1.0])
    assert np.allclose(off.x, [1.0, 1.0])  # the least-squares step is already minimum norm
    shifted = solve_lexicographic([(A, [2.0]), (np.array([[1.0, 0.0]]), [3.0])])
    assert np.allclose(shifted.x, [3.0, -1.0])


def test_level_records_are_accepted_like_pairs():
    A, b = np.eye(2), np.array([1.0, 2.0])
    assert np.allclose(solve_lexicographic([Equality(A, b, name="goal")]).x, b)


@pytest.mark.parametrize(
    ("kwargs", "error", "words"),
    [
        ({"levels": [(np.eye(2), [1.0])]}, ShapeError, "shape (2,)"),
        ({"levels": [(np.eye(2), [1.0, np.nan])]}, NonFiniteError, "finite"),
        ({"levels": [(np.eye(2), [0, 0]), (np.eye(3), [0, 0, 0])]}, ShapeError, "columns"),
        ({"levels": [(np.eye(2), [0, 0])], "lower": [1, 1], "upper": [0, 2]}, InputError, "empty"),
        ({"levels": [np.eye(2)]}, InputError, "pair (A, b)"),
        ({"levels": []}, InputError, "size of x"),
        ({"levels": [(np.eye(2), [0, 0])], "backend": "cplex"}, UnknownNameError, "daqp"),
        ({"levels": [(np.eye(2), [0, 0])], "upper": [1, 1], "backend": "numpy"}, InputError,
         "without bounds"),
    ],
)  # fmt: skip
def test_bad_input_is_named(kwargs, error, words):
    with pytest.raises(error, match=words.replace("(", r"\(").replace(")", r"\)")):
        solve_lexicographic(**kwargs)


def test_inequality_with_crossed_bounds_is_refused():
    with pytest.raises(InputError, match="exceeds"):
        Inequality(np.eye(1), upper=[0.0], lower=[1.0])


# ---------------------------------------------------------------------- squeezed levels
@pytest.mark.parametrize("n", [3, 4])  # the squeezed level's restriction square, then wide
def test_a_level_squeezed_by_the_levels_above_is_damped(n):
    """A single row ``x0 + x1 + ε x2 (+ ε x3)`` below a level that fixes ``x0`` and ``x1``:
    restricted to the null space above it is ``ε`` long (an algorithmic singularity), so
    the damping treats it as one (conditioning ``ε/‖a‖``, not its own lone singular
    value's 1): the step stays small instead of ``1/ε``, the level above keeps its
    residual, and an unsqueezed row (``ε = 1``) stays exact."""
    damped = LexicographicSettings(damping=0.1, damping_threshold=0.05)
    top = Equality(np.eye(n)[:2], np.zeros(2))
    for eps, squeezed in ((1e-4, True), (1.0, False)):
        row = Equality(np.array([[1.0, 1.0] + [eps] * (n - 2)]), np.array([1.0]))
        exact = solve_lexicographic([top, row])
        sol = solve_lexicographic([top, row], settings=damped)
        assert sol.residuals[0] <= 1e-15  # the level above is untouched
        assert exact.x[2:] @ np.full(n - 2, eps) == pytest.approx(1.0)  # exact: 1/ε steps
        if squeezed:
            assert np.abs(sol.x).max() <= 1e-2 < np.abs(exact.x).max()
        else:
            np.testing.assert_allclose(sol.x, exact.x, atol=1e-15)


def test_the_closed_form_without_svd_is_the_cascades_answer():
    """Wide levels over a posture, inside the box: the Cholesky projector recursion
    (:mod:`cbopt.cb.hqp.projected`) certifies and takes them, and its answer equals the
    SVD cascade's (forced by an inequality level that always holds: the closed form is for
    equality stacks only) to round-off, damping on or off; an ill-conditioned level is
    left to the cascade."""
    from cbopt.cb.hqp.projected import closed_form

    rng = np.random.default_rng(3)
    n, worst, compared = 7, 0.0, 0
    for case in range(100):
        levels = [Equality(rng.normal(size=(m, n)), rng.normal(size=m)) for m in (3, 2)]
        levels.append(Equality(np.eye(n), rng.normal(size=n), identity=True))
        if case % 2:
            levels.pop()  # no posture: the minimum norm spends the freedom left
        settings = LexicographicSettings(damping=0.1 * (case % 3 == 0), damping_threshold=0.05)
        box = np.full(n, 1e3)
        taken = closed_form(levels, [False] * len(levels), -box, box, columns=None,
                            floor=0.05, rank_tolerance=1e-10, feasibility_tolerance=1e-9,
                            minimum_norm=True)  # fmt: skip
        if taken is None:
            continue
        fast = solve_lexicographic(levels, -box, box, settings=settings)
        holds = Inequality(np.zeros((1, n)), upper=np.ones(1))
        svd = solve_lexicographic(levels, -box, box, inequalities=holds, settings=settings)
        np.testing.assert_array_equal(fast.x, taken[0])
        assert fast.ranks == svd.ranks[1:] and fast.nullity == svd.nullity
        worst = max(worst, float(np.abs(fast.x - svd.x).max() / max(1.0, np.abs(svd.x).max())))
        compared += 1
    print(f"largest relative difference {worst:.1e} on {compared} stacks")
    assert worst <= 1e-12 and compared >= 50
    squeezed = [Equality(np.eye(3)[:2], np.zeros(2)), Equality(np.array([[1.0, 1.0, 1e-4]]), [1.0])]
    assert closed_form(squeezed, [False, False], np.full(3, -9.0), np.full(3, 9.0), columns=None,
                       floor=0.05, rank_tolerance=1e-10, feasibility_tolerance=1e-9,
                       minimum_norm=True) is None  # fmt: skip


def test_the_block_identity_closed_form_is_the_cascades_answer():
    """Wide levels over a square last level that is the identity outside a diagonal
    block (a posture over a floating base): the closed form
    (:func:`~cbopt.cb.hqp.projected.block_identity_level`) takes it where the block is
    well conditioned and equals the SVD cascade's answer to round-off, damping on or off;
    a near-singular block is left to the cascade."""
    from cbopt.cb.hqp.projected import closed_form

    rng = np.random.default_rng(5)
    n, block, worst, compared = 12, slice(0, 6), 0.0, 0
    for case in range(100):
        levels = [Equality(rng.normal(size=(m, n)), rng.normal(size=m)) for m in (4, 2)]
        D = np.eye(n)
        D[block, block] += 0.3 * rng.normal(size=(6, 6))
        levels = levels[: case % 3] + [Equality(D, rng.normal(size=n))]  # 0–2 levels above
        settings = LexicographicSettings(damping=0.1 * (case % 2 == 0), damping_threshold=0.05)
        box = np.full(n, 1e3)
        taken = closed_form(levels, [False] * len(levels), -box, box, columns=None,
                            floor=0.05, rank_tolerance=1e-10, feasibility_tolerance=1e-9,
                            minimum_norm=True, block=block)  # fmt: skip
        if taken is None:
            continue
        holds = Inequality(np.zeros((1, n)), upper=np.ones(1))  # forces the SVD cascade
        svd = solve_lexicographic(levels, -box, box, inequalities=holds, settings=settings)
        assert taken[1] == list(svd.ranks[1:]) and taken[2] == svd.nullity == 0
        worst = max(worst, float(np.abs(taken[0] - svd.x).max() / max(1.0, np.abs(svd.x).max())))
        compared += 1
    print(f"largest relative difference {worst:.1e} on {compared} stacks")
    assert worst <= 1e-12 and compared >= 50
    singular = np.eye(n)
    singular[0, 0] = 1e-4
    box = np.full(n, 9.0)
    assert closed_form([Equality(singular, np.ones(n))], [False], -box, box, columns=None,
                       floor=0.05, rank_tolerance=1e-10, feasibility_tolerance=1e-9,
                       minimum_norm=True, block=block) is None  # fmt: skip


def test_with_constrained_damping_the_closed_form_needs_every_step_in_the_box():
    """``x₁ + x₂ = 4`` ◁ posture at (3, 1), ``x₂ ≤ 1.5``: the answer (3, 1) is in the box
    but the first level's step (2, 2) is not. Without constrained damping that is the
    cascade's answer too; with it the cascade damps that step's QP, so the closed form
    must stand aside (``steps_in_box``) and the solve is the cascade's."""
    from cbopt.cb.hqp.projected import closed_form

    levels = [Equality(np.array([[1.0, 1.0]]), [4.0]),
              Equality(np.eye(2), [3.0, 1.0], identity=True)]  # fmt: skip
    lower, upper = np.array([-5.0, -5.0]), np.array([5.0, 1.5])
    options = dict(columns=None, floor=0.0, rank_tolerance=1e-10, feasibility_tolerance=1e-9,
                   minimum_norm=True)  # fmt: skip
    taken = closed_form(levels, [False, False], lower, upper, **options)
    assert taken is not None
    np.testing.assert_allclose(taken[0], [3.0, 1.0], atol=1e-12)
    assert closed_form(levels, [False, False], lower, upper, steps_in_box=True, **options) is None
    damped = LexicographicSettings(constrained_damping=0.5)
    holds = Inequality(np.zeros((1, 2)), upper=np.ones(1))  # forces the cascade
    fast = solve_lexicographic(levels, lower, upper, settings=damped)
    cascade = solve_lexicographic(levels, lower, upper, inequalities=holds, settings=damped)
    np.testing.assert_allclose(fast.x, cascade.x, atol=1e-12)
    assert np.abs(fast.x - taken[0]).max() > 1e-3  # the damped step moved it


def test_a_damped_level_in_closed_form_is_the_cascades_damped_level():
    """Levels of conditioning between 1e-3 and the damping threshold: the closed form takes
    them damped, ``λ² = (damping σ_ref)² (1 − (c/ε)²)`` through the Gram matrix's
    eigenvectors, and equals the SVD cascade's damped answer to round-off; without damping
    the same stacks are exact least squares in both."""
    from cbopt.cb.hqp.projected import closed_form

    rng = np.random.default_rng(9)
    n, worst, compared = 8, 0.0, 0
    for case in range(60):
        U, _ = np.linalg.qr(rng.normal(size=(3, 3)))
        V, _ = np.linalg.qr(rng.normal(size=(n, 3)))
        sigma = np.array([1.0, 0.5, rng.uniform(0.002, 0.04)])  # c in (1e-3, 0.05)
        levels = [
            Equality((U * sigma) @ V.T, rng.normal(size=3) * 0.01),
            Equality(rng.normal(size=(2, n)), rng.normal(size=2) * 0.01),
        ]
        if case % 2:
            levels.append(Equality(np.eye(n), rng.normal(size=n) * 0.01, identity=True))
        damping = 0.1 * (case % 3 != 0)
        settings = LexicographicSettings(damping=damping, damping_threshold=0.05)
        box = np.full(n, 1e3)
        taken = closed_form(levels, [False] * len(levels), -box, box, columns=None,
                            floor=0.05 if damping else 0.0, rank_tolerance=1e-10,
                            feasibility_tolerance=1e-9, minimum_norm=True,
                            damping=damping)  # fmt: skip
        assert taken is not None
        holds = Inequality(np.zeros((1, n)), upper=np.ones(1))  # forces the SVD cascade
        svd = solve_lexicographic(levels, -box, box, inequalities=holds, settings=settings)
        worst = max(worst, float(np.abs(taken[0] - svd.x).max() / max(1.0, np.abs(svd.x).max())))
        compared += 1
    print(f"largest relative difference {worst:.1e} on {compared} stacks")
    assert worst <= 1e-10

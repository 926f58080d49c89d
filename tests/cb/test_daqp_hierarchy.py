"""DAQP's native hierarchical mode: what it solves, and where it equals the cascade."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

from cbopt import cb
from cbopt.cb.hqp import Equality, LevelStatus, solve_daqp_hierarchy, solve_lexicographic
from cbopt.errors import InputError


def _normalised(levels):
    """Each row divided by its norm (what DAQP's hierarchy weighs within a level)."""
    out = []
    for A, b in levels:
        norms = np.linalg.norm(A, axis=1)
        out.append((A / norms[:, None], b / norms))
    return out


def test_it_solves_the_row_normalised_hierarchy(stacks):
    """On the random bounded rank-deficient stacks, the DAQP hierarchy's residuals equal
    the cascade's on the row-normalised levels (its own problem), level by level."""
    worst = 0.0
    for levels, lower, upper in stacks[:100]:
        scaled = _normalised(levels)
        cascade = solve_lexicographic(scaled, lower, upper)
        eq = [Equality(A, b) for A, b in scaled]
        native = solve_daqp_hierarchy(eq, lower, upper)
        assert native.ok and native.bound_violation == 0.0  # projected onto the box
        assert native.ranks is None and native.nullity is None
        for a, b in zip(native.residuals, cascade.residuals, strict=True):
            worst = max(worst, abs(a - b) / max(1.0, b))
    print(f"largest relative residual difference: {worst:.1e}")
    assert worst <= 1e-4  # DAQP softens levels with a fixed weight (rho_soft)


def test_a_conflicting_level_of_unequal_rows_differs_from_least_squares():
    """Two rows of different norms that cannot both hold: least squares weighs them by
    their norms, DAQP's hierarchy as unit rows — two different points, as documented."""
    A, b = np.array([[1.0, 0.0], [10.0, 0.0]]), np.array([1.0, 0.0])
    lsq = solve_lexicographic([(A, b)])
    native = solve_daqp_hierarchy([Equality(A, b)], np.full(2, -np.inf), np.full(2, np.inf))
    assert lsq.x[0] == pytest.approx(1.0 / 101.0)  # (1·1 + 10·0)/(1 + 100)
    assert native.x[0] == pytest.approx(0.5, abs=1e-5)  # (1 + 0)/2 on unit rows


def test_the_panda_step_equals_the_cascade(panda):
    """Pose ◁ posture with a moving target: each level attained or of unit rows, so the
    DAQP hierarchy gives the cascade's command."""
    exact = cb.HierarchicalQP(panda, cb.HQPSettings(solver=cb.hqp.LexicographicSettings()))
    native = cb.HierarchicalQP(panda, cb.HQPSettings(hierarchy="daqp"))
    start = panda.frame_placement(panda.q0, "panda_hand")
    pose = cb.FramePose(panda, "panda_hand", start, "arm", gain=5.0)
    composite = cb.stack(pose, cb.Posture(panda, tau="arm"))
    q, worst = panda.q0, 0.0
    for k in range(200):
        phase = 2 * np.pi * k * 0.01
        pose.target = pin.SE3(start.rotation, start.translation + 0.1 * np.array(
            [np.cos(phase) - 1.0, np.sin(phase), 0.0]))  # fmt: skip
        v = exact.solve(q, composite, 0.01)
        worst = max(worst, float(np.abs(native.solve(q, composite, 0.01) - v).max()))
        assert native.last.solution.backend == "daqp_hierarchy"
        q = panda.integrate(q, v * 0.01)
    assert worst <= 1e-6


def test_a_failed_call_returns_a_point_of_the_box():
    A = np.ones((1, 2))
    bad = solve_daqp_hierarchy([Equality(A, np.array([1.0]))], np.zeros(2), np.ones(2),
                               cb.hqp.DaqpHierarchySettings(iter_limit=0))  # fmt: skip
    assert not bad.ok  # an iteration limit of 0 stops DAQP before any step
    assert all(s is LevelStatus.FAILED for s in bad.level_status)
    assert np.all(bad.x >= 0.0) and np.all(bad.x <= 1.0) and "exitflag" in str(bad)


def test_an_unknown_hierarchy_is_named(panda):
    with pytest.raises(InputError, match="hierarchy"):
        cb.HierarchicalQP(panda, cb.HQPSettings(hierarchy="qp"))

"""The shared argument checks and the Trajectory record."""

from __future__ import annotations

import numpy as np
import pytest

from cbopt.checks import as_array, as_vector, positive, rotation_defects, strictly_increasing
from cbopt.errors import CBOptError, InputError, NonFiniteError, ShapeError
from cbopt.trajectory import Event, Trajectory


def test_as_array_shapes_and_values():
    assert as_array([[1, 2]], "x", (None, 2)).dtype == np.float64
    with pytest.raises(ShapeError, match=r"x must have shape \(n, 3\), got \(1, 2\)"):
        as_array([[1, 2]], "x", (None, 3))
    with pytest.raises(NonFiniteError, match=r"index \(1,\)"):
        as_array([1.0, np.nan], "x", (2,))
    with pytest.raises(InputError, match="numeric"):
        as_array(object(), "x", (1,))
    assert np.isnan(as_array([np.nan], "x", (1,), finite=False)).all()


def test_as_vector_fast_path_still_checks():
    v = np.array([1.0, 2.0])
    assert as_vector(v, "v", 2) is v
    with pytest.raises(NonFiniteError):
        as_vector(np.array([1.0, np.inf]), "v", 2)
    big = np.array([1e308, 1e308])  # the sum overflows but the values are finite
    assert as_vector(big, "v", 2) is not None


def test_positive_and_increasing():
    assert positive(2, "dt") == 2.0
    for bad in (0, -1, np.nan, np.inf, "x"):
        with pytest.raises(InputError, match="dt"):
            positive(bad, "dt")
    assert positive(0, "eps", allow_zero=True) == 0.0
    with pytest.raises(InputError, match=r"t\[2\] = 1.0 follows t\[1\] = 1.0"):
        strictly_increasing([0.0, 1.0, 1.0])


def test_rotation_defects_match_numpy():
    """The Gram-matrix defects and the determinant on floats agree with NumPy's, and a
    non-finite entry satisfies no bound."""
    rng = np.random.default_rng(0)
    for _ in range(20):
        R = rng.standard_normal((3, 3))
        diagonal, off, det = rotation_defects(R)
        gram = R.T @ R - np.eye(3)
        assert diagonal == pytest.approx(np.abs(np.diag(gram)).max(), rel=1e-12)
        assert off == pytest.approx(np.abs(gram[~np.eye(3, dtype=bool)]).max(), rel=1e-12)
        assert det == pytest.approx(np.linalg.det(R), rel=1e-9)
    assert rotation_defects(np.eye(3)) == (0.0, 0.0, 1.0)
    for bad in (np.nan, np.inf):
        R = np.eye(3)
        R[1, 2] = bad
        diagonal, off, det = rotation_defects(R)
        assert not (max(diagonal, off) <= 1.0 and det > 0)


def test_trajectory_from_positions_differentiates_exactly_for_quadratics():
    t = np.sort(np.random.default_rng(0).uniform(0, 1, 50))  # non-uniform grid
    q = np.stack([t**2, 3 * t], axis=1)
    traj = Trajectory.from_positions(t, q, events=[Event(0.5, "start", "test")])
    assert np.allclose(traj.v[:, 0], 2 * t) and np.allclose(traj.v[:, 1], 3)
    assert np.allclose(traj.a[:, 0], 2, atol=1e-6)
    assert traj.x is traj.q and traj.n_steps == 50 and traj.n_dof == 2
    assert traj.duration == pytest.approx(t[-1] - t[0])
    assert traj.events_of("start")[0].source == "test"


def test_trajectory_rejects_bad_records():
    t = np.linspace(0, 1, 5)
    with pytest.raises(ShapeError):
        Trajectory(t, np.zeros((4, 2)), np.zeros((5, 2)), np.zeros((5, 2)))
    with pytest.raises(ShapeError, match="fewer"):
        Trajectory(t, np.zeros((5, 1)), np.zeros((5, 2)), np.zeros((5, 2)))
    with pytest.raises(CBOptError, match="increasing"):
        Trajectory(t[::-1], np.zeros((5, 2)), np.zeros((5, 2)), np.zeros((5, 2)))
    with pytest.raises(ShapeError, match="at least 3"):
        Trajectory.from_positions([0.0, 1.0], np.zeros((2, 1)))

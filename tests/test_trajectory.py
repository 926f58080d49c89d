"""Trajectory records: smoothness (integrated squared jerk) and settling time."""

from __future__ import annotations

import numpy as np
import pytest

from cbopt.errors import InputError, ShapeError
from cbopt.trajectory import Trajectory


def test_integrated_squared_jerk_of_a_cubic():
    # q = c t³ has the constant jerk 6c: ∫₀ᵀ (6c)² dt = 36 c² T per coordinate
    t = np.linspace(0.0, 2.0, 2001)
    c = np.array([0.5, -1.5])
    traj = Trajectory(t, np.outer(t**3, c), np.outer(3 * t**2, c), np.outer(6 * t, c))
    assert traj.integrated_squared_jerk() == pytest.approx(36 * (c @ c) * 2.0, rel=1e-9)
    # a minimum-jerk profile is smoother than a cubic-then-stop of the same span
    s = t / 2.0
    min_jerk = Trajectory.from_positions(t, (10 * s**3 - 15 * s**4 + 6 * s**5)[:, None])
    abrupt = Trajectory.from_positions(t, np.minimum(2 * s, 1.0)[:, None] ** 2)
    assert min_jerk.integrated_squared_jerk() < abrupt.integrated_squared_jerk()


def test_settling_time():
    t = np.linspace(0.0, 3.0, 301)
    q = np.exp(-2.0 * t)[:, None] * np.array([1.0, -0.5])
    traj = Trajectory.from_positions(t, q)
    # |q_0| = e^{−2t} ≤ 0.01 from t = ln(100)/2 on
    assert traj.settling_time(np.zeros(2), 0.01) == pytest.approx(np.log(100) / 2, abs=0.01)
    assert traj.settling_time(np.zeros(2), 2.0) == 0.0
    assert traj.settling_time(np.ones(2), 0.01) is None  # never there
    with pytest.raises(ShapeError):
        traj.settling_time(np.zeros(3), 0.01)
    with pytest.raises(InputError, match="tolerance"):
        traj.settling_time(np.zeros(2), 0.0)

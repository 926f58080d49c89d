"""Demonstrations shared by the DMP tests."""

from __future__ import annotations

import numpy as np
import pytest

from cbopt.dmp import DMP

#: Start and goal of the 7-DOF demonstration (rad).
X0 = np.array([0.1, -0.6, 0.4, -1.2, 0.0, 0.8, -0.3])
GOAL = np.array([1.1, 0.2, -0.5, -0.3, 0.9, -0.2, 0.6])


def smooth_demo(n: int = 1000, duration: float = 1.0, t: np.ndarray | None = None):
    """A smooth 7-DOF reach from X0 to GOAL with a different detour on every joint; it
    starts and ends at rest (zero velocity and acceleration). Returns ``(t, x, xd, xdd)``
    with exact derivatives."""
    t = np.linspace(0.0, duration, n) if t is None else t
    r = t / duration
    mj = 10 * r**3 - 15 * r**4 + 6 * r**5  # minimum jerk, and its derivatives in r
    mj1 = 30 * r**2 - 60 * r**3 + 30 * r**4
    mj2 = 60 * r - 180 * r**2 + 120 * r**3
    b = 16 * r**2 * (1 - r) ** 2  # bump; detour = amp · b³ · sin(k π r + p)
    b1 = 32 * r * (1 - r) * (1 - 2 * r)
    b2 = 32 * (1 - 6 * r + 6 * r**2)
    amp = np.array([0.3, -0.25, 0.2, 0.35, -0.3, 0.25, -0.2])
    k = np.array([1.0, 2.0, 1.5, 1.0, 2.5, 2.0, 3.0])
    p = np.array([0.0, 0.5, 1.0, 1.5, 2.0, 2.5, 3.0])
    arg = np.pi * np.outer(r, k) + p
    sn, cs = np.sin(arg), np.cos(arg)
    e, e1, e2 = b[:, None] ** 3, 3 * (b**2 * b1)[:, None], (6 * b * b1**2 + 3 * b**2 * b2)[:, None]
    w = np.pi * k
    x = X0 + np.outer(mj, GOAL - X0) + amp * e * sn
    xd = np.outer(mj1, GOAL - X0) + amp * (e1 * sn + e * w * cs)
    xdd = np.outer(mj2, GOAL - X0) + amp * (e2 * sn + 2 * e1 * w * cs - e * w**2 * sn)
    return t, x, xd / duration, xdd / duration**2


@pytest.fixture(scope="module")
def demo():
    return smooth_demo()


@pytest.fixture(scope="module")
def fitted(demo):
    t, x, _, _ = demo
    return DMP(7).fit(t, x)

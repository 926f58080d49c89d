"""The movements the energy-optimisation tests share: smooth reaching demonstrations of the
two-link arm and of the uBot's right arm, their fitted DMPs and subgoals on the way."""

from __future__ import annotations

from functools import cache
from typing import NamedTuple

import numpy as np

import robots
from cbopt.dmp import DMP
from cbopt.dmp.subgoals import Subgoal
from cbopt.model import RobotModel

#: Optimisation grid step of the tests (s).
DT = 0.01


class Case(NamedTuple):
    robot: RobotModel
    dmp: DMP
    subgoals: tuple[Subgoal, ...]
    joints: str | None


def reach(x0: np.ndarray, goal: np.ndarray, detour: np.ndarray, duration: float):
    """A minimum-jerk reach from ``x0`` to ``goal`` plus a smooth detour that starts and
    ends at rest, sampled at 1 kHz: ``(t, x)``."""
    t = np.linspace(0.0, duration, round(duration * 1000) + 1)
    r = t / duration
    mj = 10 * r**3 - 15 * r**4 + 6 * r**5
    bump = (16 * r**2 * (1 - r) ** 2) ** 2
    return t, x0 + np.outer(mj, goal - x0) + np.outer(bump, detour)


def _subgoals(t: np.ndarray, x: np.ndarray, times: dict[str, float], tol: float):
    return tuple(Subgoal(s, x[np.searchsorted(t, s)], tol, name=n) for n, s in times.items())


@cache
def two_link() -> Case:
    """The two-link arm swinging up from its home posture past two subgoals."""
    arm = robots.load("two_link_arm")
    t, x = reach(arm.q0, np.array([0.4, 1.4]), np.array([0.3, -0.4]), 1.0)
    dmp = DMP(2).fit(t, x)
    return Case(arm, dmp, _subgoals(t, x, {"via": 0.3, "pre-grasp": 0.7}, 0.02), None)


@cache
def ubot_arm() -> Case:
    """The uBot's right arm (4 DOF) reaching forward past a pre-grasp posture; the other
    joints hold the home posture."""
    ubot = robots.load("ubot")
    idx = ubot.q_indices("right_arm")
    t, x = reach(ubot.q0[idx], np.array([-0.6, 0.35, 0.3, 1.3]),
                 np.array([0.2, -0.15, 0.2, 0.3]), 1.5)  # fmt: skip
    dmp = DMP(4).fit(t, x)
    return Case(ubot, dmp, _subgoals(t, x, {"pre-grasp": 0.6}, 0.03), "right_arm")


@cache
def panda_arm() -> Case:
    """The Panda's 7-DOF arm on a 2 s reach past two subgoals (``benchmarks/energy_vs_cmaes.py``
    has the same); the fingers hold the home posture."""
    panda = robots.load("panda")
    q0 = panda.q0[panda.q_indices("arm")]
    goal = q0 + np.array([0.6, 0.4, -0.3, 0.5, 0.3, -0.4, 0.5])
    t, x = reach(q0, goal, np.array([0.2, -0.2, 0.2, 0.3, -0.2, 0.2, 0.1]), 2.0)
    dmp = DMP(7).fit(t, x)
    return Case(panda, dmp, _subgoals(t, x, {"via": 0.6, "pre-grasp": 1.4}, 0.02), "arm")

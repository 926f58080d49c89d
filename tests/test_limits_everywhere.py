"""Positions are checked against the joint limits wherever they enter: a posture target,
the simulator's initial state, a DMP's goal with a robot's limits, the subgoals of an
enforced run. Out of range is a LimitError naming joint, value and limits; degrees say so;
clipping happens only when asked for, and is reported."""

from __future__ import annotations

import numpy as np
import pytest

import robots
from cbopt import cb
from cbopt.dmp import DMP, MotionLimits, Subgoal, SubgoalEnforcer
from cbopt.errors import InputError, LimitError
from cbopt.execution import run_enforced
from cbopt.sim import Simulator


def test_a_posture_target_out_of_range(panda):
    q = panda.q0.copy()
    q[3] = 0.5  # panda_joint4's range is [-3.0718, -0.0698]
    with pytest.raises(LimitError, match=r"panda_joint4 = 0\.5 outside \[-3\.0718, -0\.0698\]"):
        cb.Posture(panda, q, tau="arm")
    cb.Posture(panda, q, tau="gripper")  # only τ's joints matter
    degrees = np.rad2deg(panda.select("arm", panda.q0))
    with pytest.raises(LimitError, match="look like degrees") as err:
        cb.Posture(panda, degrees, tau="arm")
    assert {v[0] for v in err.value.violations} >= {"panda_joint2", "panda_joint4"}
    clipped = cb.Posture(panda, q, tau="arm", clip=True)
    assert clipped.clipped == ("panda_joint4",)
    assert clipped.target[3] == pytest.approx(panda.upper[3])
    posture = cb.Posture(panda, tau="arm")
    with pytest.raises(LimitError, match="panda_joint4"):
        posture.target = q  # a new target is checked as well
    assert isinstance(LimitError("x"), InputError)


def test_limits_changed_on_the_model_are_the_ones_checked():
    """The checks read the model's limits as they are at the time, not as they were."""
    panda = robots.load("panda")
    posture = cb.Posture(panda, tau="arm")
    q = panda.q0.copy()
    posture.target = q
    panda.model.upperPositionLimit[0] = q[0] - 0.1
    with pytest.raises(LimitError, match="panda_joint1"):
        posture.target = q
    panda.model.upperPositionLimit[0] = panda.model.lowerPositionLimit[0] = 1e20  # none
    posture.target = q


def test_the_simulators_initial_state(arm):
    with pytest.raises(LimitError, match=r"q0: elbow = 2\.9 outside \[-2\.6, 2\.6\]"):
        Simulator(arm, q0=[0.0, 2.9])
    with pytest.raises(LimitError, match="look like degrees"):
        Simulator(arm, q0=[-60.0, 30.0])
    sim = Simulator(arm)
    with pytest.raises(LimitError, match=r"shoulder = -3\.5"):
        sim.set_state([-3.5, 0.0])
    with pytest.raises(LimitError, match="elbow"):
        sim.reset(q0=[0.0, -2.7])


def test_a_dmp_goal_with_the_robots_limits(arm):
    t = np.linspace(0.0, 1.0, 101)
    dmp = DMP(2, n_basis=10).fit(t, arm.q0 + np.outer(t, [0.5, 0.5]))
    limits = MotionLimits.of(arm, "arm")
    with pytest.raises(LimitError, match=r"goal: elbow = 2\.7"):
        dmp.rollout(goal=[0.0, 2.7], limits=limits)
    with pytest.raises(LimitError, match="goal: shoulder"):
        dmp.start(goal=[3.2, 0.0], limits=limits)
    assert dmp.rollout(limits=limits).violations == ()


def test_the_subgoals_of_an_enforced_run(arm):
    t = np.linspace(0.0, 1.0, 101)
    dmp = DMP(2, n_basis=10).fit(t, arm.q0 + np.outer(t, [0.5, 0.5]))
    beyond = Subgoal(0.5, [0.0, 2.8], 0.01, name="too far")
    with pytest.raises(LimitError, match=r"subgoal 'too far': elbow = 2\.8 outside"):
        run_enforced(SubgoalEnforcer(dmp, [beyond]), Simulator(arm), joints="arm")

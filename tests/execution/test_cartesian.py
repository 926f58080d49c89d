"""A Cartesian DMP on a robot: the Panda's hand follows the DMP's pose through the
hierarchical QP in the simulator."""

from __future__ import annotations

import numpy as np
import pytest

from cbopt.dmp import CartesianDMP
from cbopt.dmp import quaternion as quat
from cbopt.errors import InputError
from cbopt.execution import PoseReference, run_pose
from cbopt.sim import Simulator

FRAME = "panda_hand"


@pytest.fixture(scope="module")
def hand_dmp(panda):
    """A 2 s reach of the hand from its home pose: 21 cm away (a 5 cm rise on the way)
    while it turns 60° about the world z axis and back and forth about x."""
    home = panda.frame_placement(panda.q0, FRAME)
    t = np.linspace(0.0, 2.0, 2001)
    r = t / 2.0
    mj = 10 * r**3 - 15 * r**4 + 6 * r**5
    bump = np.sin(np.pi * r) ** 2
    p = home.translation + np.outer(mj, [0.10, 0.15, -0.10]) + np.outer(bump, [0, 0, 0.05])
    turn = np.outer(mj, [0.0, 0.0, np.deg2rad(60)]) + np.outer(bump, [0.2, 0.0, 0.0])
    q = quat.multiply(quat.exp(turn), quat.from_matrix(home.rotation))
    return CartesianDMP().fit(t, p, q)


def test_the_hand_follows_the_dmp_through_the_hqp(panda, hand_dmp):
    """Within 5 mm and 0.02 rad of the DMP's pose at every control tick (measured 0.5 mm
    and 2.5 mrad), to its goal."""
    run = run_pose(Simulator(panda), hand_dmp.start(), FRAME, joints="arm")
    assert run.demonstration.completed, run.demonstration.failure
    assert run.t[-1] >= hand_dmp.tau
    assert run.position_error.max() <= 5e-3
    assert run.orientation_error.max() <= 0.02
    np.testing.assert_allclose(run.positions[-1], hand_dmp.goal, atol=1e-3)
    assert quat.angle(run.frame_orientations[-1], hand_dmp.goal_orientation) <= 0.02
    moved = np.linalg.norm(run.frame_positions[-1] - run.frame_positions[0])
    assert moved > 0.15


def test_a_pose_reference_reads_one_sample_per_tick(hand_dmp):
    reference = PoseReference(hand_dmp.start())
    p0, _, _ = reference.position(0.0)
    np.testing.assert_allclose(p0, hand_dmp.x0)
    R1, w1, _ = reference.orientation(0.01)
    p1, _, _ = reference.position(0.01)  # the same tick: no second step
    assert len(reference.log) == 2 and not reference.finished
    np.testing.assert_allclose(quat.to_matrix(reference.log[1][2]), R1)
    assert np.linalg.norm(p1 - p0) > 0 and np.linalg.norm(w1) > 0
    with pytest.raises(InputError, match="CartesianDMPRun"):
        PoseReference(hand_dmp)

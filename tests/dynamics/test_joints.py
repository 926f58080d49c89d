"""DrivenJoints: the coordinates fill q and v, limits and torque joints, bad input."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

from cbopt.dynamics import DrivenJoints
from cbopt.errors import InputError, ShapeError, UnknownNameError
from cbopt.model import RobotModel


def test_configurations_and_velocities(ubot):
    driven = DrivenJoints.of(ubot, ["left_wheel_joint", "right_elbow"])
    x = np.array([[0.3, 1.1], [-2.0, 0.4]])
    q = driven.configurations(x)
    assert q.shape == (2, ubot.nq)
    np.testing.assert_allclose(q[:, ubot.q_indices("left_wheel_joint")],
                               np.c_[np.cos(x[:, 0]), np.sin(x[:, 0])])  # fmt: skip
    np.testing.assert_array_equal(q[:, ubot.q_indices("right_elbow")[0]], x[:, 1])
    others = np.setdiff1d(np.arange(ubot.nq), ubot.q_indices(driven.joints))
    np.testing.assert_array_equal(q[:, others], np.tile(ubot.q0[others], (2, 1)))
    v = driven.velocities(x)
    np.testing.assert_array_equal(v[:, ubot.v_indices(driven.joints)], x)
    assert np.count_nonzero(v) == np.count_nonzero(x)
    assert driven.torque_joints == ("left_wheel_joint", "torso_yaw", *ubot.groups["right_arm"])


def test_limits(ubot):
    driven = DrivenJoints.of(ubot, ["left_wheel_joint", "right_elbow"])
    assert driven.lower[0] == -np.inf and driven.upper[0] == np.inf  # continuous
    (iq,) = ubot.q_indices("right_elbow")
    assert (driven.lower[1], driven.upper[1]) == (ubot.lower[iq], ubot.upper[iq])
    np.testing.assert_array_equal(driven.velocity_limit, ubot.velocity_limit[[0, 12]])
    model = ubot.model.copy()
    model.effortLimit[:] = 0.0  # a URDF without effort limits
    unlimited = DrivenJoints.of(RobotModel(model), ["right_elbow"])
    assert np.isinf(unlimited.effort_limit).all()


def test_bad_input(ubot):
    with pytest.raises(UnknownNameError, match="'nose'"):
        DrivenJoints.of(ubot, ["right_elbow", "nose"])
    with pytest.raises(InputError, match="no joint"):
        DrivenJoints.of(ubot, [])
    with pytest.raises(ShapeError, match=r"posture must have shape \(15,\)"):
        DrivenJoints.of(ubot, "right_arm", posture=np.zeros(13))
    with pytest.raises(InputError, match="RobotModel"):
        DrivenJoints.of(ubot.model, "right_arm")
    with pytest.raises(ShapeError, match=r"\(n, 4\)"):
        DrivenJoints.of(ubot, "right_arm").configurations(np.zeros((3, 2)))
    model = pin.Model()
    ball = model.addJoint(0, pin.JointModelSpherical(), pin.SE3.Identity(), "ball")
    model.appendBodyToJoint(ball, pin.Inertia.FromSphere(1.0, 0.1), pin.SE3.Identity())
    with pytest.raises(InputError, match="'ball' has 3 velocity DOF"):
        DrivenJoints.of(RobotModel(model))


def test_a_free_flyer_base_is_held_but_has_no_actuator():
    model = pin.Model()
    base = model.addJoint(0, pin.JointModelFreeFlyer(), pin.SE3.Identity(), "root_joint")
    model.appendBodyToJoint(base, pin.Inertia.FromBox(5.0, 0.3, 0.3, 0.1), pin.SE3.Identity())
    arm = model.addJoint(base, pin.JointModelRY(), pin.SE3(np.eye(3), np.array([0.2, 0, 0])), "arm")
    model.appendBodyToJoint(arm, pin.Inertia.FromCylinder(1.0, 0.03, 0.4), pin.SE3.Identity())
    robot = RobotModel(model, name="floating")
    driven = DrivenJoints.of(robot, ["arm"])
    assert driven.torque_joints == ("arm",) and driven.n_tau == 1
    x = np.array([[0.3], [0.5]])
    tau = driven.torques(x, np.ones((2, 1)), np.zeros((2, 1)))
    q = driven.configurations(x)
    v = driven.velocities(np.ones((2, 1)))
    want = [pin.rnea(model, model.createData(), q[k], v[k], np.zeros(7))[6] for k in range(2)]
    np.testing.assert_allclose(tau[:, 0], want, atol=1e-12)
    with pytest.raises(InputError, match="'root_joint' has 6 velocity DOF; a torque joint"):
        DrivenJoints.of(robot, ["arm"], torque_joints=["root_joint", "arm"])

"""RobotModel's RNEA derivatives equal finite differences of its RNEA; the support sets and
the kinematic tree describe the Pinocchio model."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

from cbopt.errors import InputError, ModelError, ShapeError
from cbopt.model import RobotModel


@pytest.fixture(params=["arm", "ubot", "panda"])
def robot(request):
    return request.getfixturevalue(request.param)


def test_rnea_derivatives_equal_finite_differences(robot, rng):
    q = robot.random_configuration(rng)
    v, a = rng.normal(size=robot.nv), rng.normal(size=robot.nv)
    dq, dv, da = robot.inverse_dynamics_derivatives(q, v, a)
    h = 1e-6
    for k in range(robot.nv):
        e = np.zeros(robot.nv)
        e[k] = h
        fd_q = (robot.inverse_dynamics(robot.integrate(q, e), v, a)
                - robot.inverse_dynamics(robot.integrate(q, -e), v, a)) / (2 * h)  # fmt: skip
        fd_v = (robot.inverse_dynamics(q, v + e, a) - robot.inverse_dynamics(q, v - e, a)) / (2 * h)
        np.testing.assert_allclose(dq[:, k], fd_q, atol=1e-6)
        np.testing.assert_allclose(dv[:, k], fd_v, atol=1e-6)
    np.testing.assert_allclose(da, robot.mass_matrix(q), atol=1e-12)  # both triangles filled


def test_rnea_derivatives_of_a_trajectory(ubot, rng):
    q = np.array([ubot.random_configuration(rng) for _ in range(4)])
    v, a = rng.normal(size=(2, 4, ubot.nv))
    blocks = ubot.inverse_dynamics_derivatives(q, v, a)
    assert [b.shape for b in blocks] == [(4, ubot.nv, ubot.nv)] * 3
    for i in range(4):
        for got, want in zip(blocks, ubot.inverse_dynamics_derivatives(q[i], v[i], a[i]),
                             strict=True):  # fmt: skip
            np.testing.assert_array_equal(got[i], want)
    with pytest.raises(ShapeError, match=r"\(4, 13\)"):
        ubot.inverse_dynamics_derivatives(q, v[:3], a)


def test_supporting_joints(ubot, arm):
    assert ubot.supporting_joints("right_arm") == ("torso_yaw", *ubot.groups["right_arm"])
    assert ubot.supporting_joints("head_tilt") == ("torso_yaw", "head_pan", "head_tilt")
    assert ubot.supporting_joints("left_wheel_joint") == ("left_wheel_joint",)
    assert arm.supporting_joints("elbow") == ("shoulder", "elbow")


def test_kinematic_tree(ubot):
    tree = ubot.kinematic_tree()
    assert [j.name for j in tree] == list(ubot.joint_names)
    kinds = {j.name: j.kind for j in tree}
    assert kinds["left_wheel_joint"] == "continuous" and kinds["right_elbow"] == "revolute"
    for j in tree:
        assert np.isclose(np.linalg.norm(j.axis), 1.0)
        assert j.parent < tree.index(j)
        assert (j.iq, j.iv) == (ubot.q_indices(j.name)[0], ubot.v_indices(j.name)[0])
    assert np.isclose(sum(j.mass for j in tree), ubot.total_mass - ubot.model.inertias[0].mass)
    np.testing.assert_array_equal(ubot.gravity_acceleration, [0.0, 0.0, -9.81])


def test_kinematic_tree_rejects_other_joints():
    model = pin.Model()
    joint = model.addJoint(0, pin.JointModelSpherical(), pin.SE3.Identity(), "ball")
    model.appendBodyToJoint(joint, pin.Inertia.FromSphere(1.0, 0.1), pin.SE3.Identity())
    with pytest.raises(ModelError, match="'ball' is a JointModelSpherical"):
        RobotModel(model, name="ball").kinematic_tree()


@pytest.mark.parametrize("trajectory", [False, True])
def test_one_pass_torques_and_derivatives(ubot, rng, trajectory):
    """``inverse_dynamics_and_derivatives`` is ``inverse_dynamics`` and its derivatives."""
    q = np.array([ubot.random_configuration(rng) for _ in range(3)])
    v, a = rng.normal(size=(2, 3, ubot.nv))
    if not trajectory:
        q, v, a = q[0], v[0], a[0]
    tau, *blocks = ubot.inverse_dynamics_and_derivatives(q, v, a)
    np.testing.assert_allclose(tau, ubot.inverse_dynamics(q, v, a), atol=1e-12)
    for got, want in zip(blocks, ubot.inverse_dynamics_derivatives(q, v, a), strict=True):
        np.testing.assert_array_equal(got, want)


def test_an_unnormalised_sample_of_a_trajectory_is_named(ubot, rng):
    q = np.array([ubot.random_configuration(rng) for _ in range(4)])
    wheel = ubot.q_indices("left_wheel_joint")
    q[2, wheel] *= 1.5  # (cos θ, sin θ) of norm 1.5
    v, a = np.zeros((2, 4, ubot.nv))
    for call in (ubot.inverse_dynamics, ubot.inverse_dynamics_and_derivatives):
        with pytest.raises(InputError, match=r"q\[2\]: joint 'left_wheel_joint'"):
            call(q, v, a)

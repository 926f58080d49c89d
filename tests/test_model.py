"""RobotModel: every quantity equals the direct Pinocchio call; Jacobians equal finite
differences; bad input raises a CBOptError subclass with a message."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

from cbopt.errors import CBOptError, InputError, NonFiniteError, ShapeError, UnknownNameError

WA = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED


@pytest.fixture(params=["arm", "ubot", "panda"])
def robot(request):
    return request.getfixturevalue(request.param)


def _state(robot, rng):
    q = robot.random_configuration(rng)
    v = rng.normal(size=robot.nv)
    a = rng.normal(size=robot.nv)
    return q, v, a


def test_sizes_and_limits(robot):
    m = robot.model
    assert (robot.nq, robot.nv) == (m.nq, m.nv)
    assert robot.lower.shape == robot.upper.shape == (m.nq,)
    assert robot.velocity_limit.shape == robot.effort_limit.shape == (m.nv,)
    assert np.array_equal(robot.neutral(), pin.neutral(m))
    assert sum(m.joints[m.getJointId(j)].nv for j in robot.joint_names) == robot.nv
    assert robot.groups["all"] == robot.joint_names


def test_kinematics_equal_pinocchio(robot, rng):
    m, d = robot.model, robot.model.createData()
    for _ in range(5):
        q, v, _ = _state(robot, rng)
        pin.framesForwardKinematics(m, d, q)
        for frame in robot.frames:
            fid = m.getFrameId(frame)
            assert np.allclose(robot.frame_position(q, frame), d.oMf[fid].translation)
            assert robot.frame_placement(q, frame).isApprox(d.oMf[fid])
            J = pin.computeFrameJacobian(m, d, q, fid, WA)
            assert np.allclose(robot.frame_jacobian(q, frame), J)
            assert np.allclose(robot.frame_velocity(q, v, frame), J @ v)
        assert np.allclose(robot.com(q), pin.centerOfMass(m, d, q))
        assert np.allclose(robot.com_jacobian(q), pin.jacobianCenterOfMass(m, d, q))


def test_dynamics_equal_pinocchio(robot, rng):
    m, d = robot.model, robot.model.createData()
    for _ in range(5):
        q, v, a = _state(robot, rng)
        M = robot.mass_matrix(q)
        assert np.allclose(M, M.T)
        assert np.all(np.linalg.eigvalsh(M) > 0)
        tau = robot.inverse_dynamics(q, v, a)
        assert np.allclose(tau, pin.rnea(m, d, q, v, a))
        assert np.allclose(M @ a + robot.nonlinear_effects(q, v), tau)
        assert np.allclose(robot.gravity(q), pin.computeGeneralizedGravity(m, d, q))
        assert np.allclose(robot.forward_dynamics(q, v, tau), a, atol=1e-8)


def test_inverse_dynamics_of_a_trajectory(robot, rng):
    states = [_state(robot, rng) for _ in range(6)]
    q, v, a = (np.array(x) for x in zip(*states, strict=True))
    tau = robot.inverse_dynamics(q, v, a)
    assert tau.shape == (6, robot.nv)
    for i in range(6):
        assert np.allclose(tau[i], robot.inverse_dynamics(q[i], v[i], a[i]))


def test_results_are_copies(robot, rng):
    q, v, a = _state(robot, rng)
    tau = robot.inverse_dynamics(q, v, a)
    p = robot.frame_position(q, robot.frames[-1])
    robot.inverse_dynamics(robot.q0, np.zeros(robot.nv), np.zeros(robot.nv))
    robot.frame_position(robot.q0, robot.frames[-1])
    assert np.allclose(tau, robot.inverse_dynamics(q, v, a))
    assert np.allclose(p, robot.frame_position(q, robot.frames[-1]))


def test_frame_jacobian_equals_finite_differences(robot, rng):
    eps = 1e-6
    for _ in range(3):
        q = robot.random_configuration(rng)
        for frame in robot.frames:
            J = robot.frame_jacobian(q, frame)[:3]
            fd = np.empty_like(J)
            for i in range(robot.nv):
                e = np.zeros(robot.nv)
                e[i] = eps
                plus = robot.frame_position(robot.integrate(q, e), frame)
                minus = robot.frame_position(robot.integrate(q, -e), frame)
                fd[:, i] = (plus - minus) / (2 * eps)
            assert np.allclose(J, fd, atol=1e-7), frame


def test_angular_jacobian_equals_finite_differences(ubot, rng):
    q = ubot.random_configuration(rng)
    eps = 1e-6
    R0 = ubot.frame_placement(q, "left_hand").rotation
    J = ubot.frame_jacobian(q, "left_hand")[3:]
    for i in range(ubot.nv):
        e = np.zeros(ubot.nv)
        e[i] = eps
        R = ubot.frame_placement(ubot.integrate(q, e), "left_hand").rotation
        omega = pin.log3(R @ R0.T) / eps  # world-aligned angular velocity
        assert np.allclose(J[:, i], omega, atol=1e-5)


def test_acceleration_drift(ubot, rng):
    q = ubot.random_configuration(rng)
    v = rng.normal(size=ubot.nv)
    dt = 1e-6
    # d/dt (J v) at constant v equals J̇ v: compare with finite differences along q ⊕ v dt.
    J0 = ubot.frame_jacobian(q, "right_hand")
    J1 = ubot.frame_jacobian(ubot.integrate(q, v * dt), "right_hand")
    drift = ubot.frame_acceleration_drift(q, v, "right_hand")
    lin_fd = (J1 - J0)[:3] @ v / dt
    # classical acceleration adds ω × ṗ to the spatial linear term; compare the linear part
    assert np.allclose(drift[:3], lin_fd, atol=1e-4)


def test_integrate_and_difference(ubot, rng):
    q = ubot.random_configuration(rng)
    dq = rng.normal(size=ubot.nv) * 0.1
    assert np.allclose(ubot.difference(q, ubot.integrate(q, dq)), dq)
    assert ubot.q0.shape == (ubot.nq,)


def test_random_configuration_within_limits(ubot, rng):
    for _ in range(50):
        q = ubot.random_configuration(rng, margin=0.05)
        bounded = ubot.upper < 1e10
        bounded[ubot.q_indices("wheels")] = False
        assert np.all(q[bounded] >= ubot.lower[bounded] + 0.05 - 1e-12)
        assert np.all(q[bounded] <= ubot.upper[bounded] - 0.05 + 1e-12)
    q = ubot.random_configuration(rng, resource="left_arm")
    others = np.setdiff1d(np.arange(ubot.nq), ubot.q_indices("left_arm"))
    assert np.allclose(q[others], ubot.q0[others])


def test_resources(ubot):
    assert ubot.joints_of("left_arm") == ubot.groups["left_arm"]
    assert ubot.joints_of("torso_yaw") == ("torso_yaw",)
    assert ubot.joints_of(["torso", "left_elbow", "torso_yaw"]) == ("torso_yaw", "left_elbow")
    idx = ubot.v_indices("wheels")
    assert idx.tolist() == [0, 1]
    assert ubot.q_indices("wheels").tolist() == [0, 1, 2, 3]  # cos/sin pairs


def test_expand_places_a_part_over_q0_and_select_takes_it_back(panda, rng):
    arm = rng.uniform(-0.5, 0.5, 7)
    q = panda.expand("arm", arm)
    assert q.shape == (9,) and q.dtype == np.float64
    assert np.array_equal(q[:7], arm) and np.array_equal(q[7:], panda.q0[7:])  # fingers at q0
    assert np.array_equal(panda.select("arm", q), arm)
    assert np.allclose(  # the same hand pose as writing the arm joints into q0 by hand
        panda.frame_position(q, "panda_hand"),
        panda.frame_position(np.r_[arm, panda.q0[7:]], "panda_hand"),
    )
    base = panda.random_configuration(rng)
    assert np.array_equal(panda.expand("gripper", [0.01, 0.02], base=base)[:7], base[:7])
    assert np.array_equal(panda.expand("panda_joint4", [0.3], base=base)[3], 0.3)


def test_expand_and_select_trajectories(panda, rng):
    arm = rng.uniform(-0.5, 0.5, (5, 7))
    q = panda.expand("arm", arm)
    assert q.shape == (5, 9)
    assert np.array_equal(q[:, :7], arm) and np.all(q[:, 7:] == panda.q0[7:])
    bases = np.array([panda.random_configuration(rng) for _ in range(5)])
    q = panda.expand("arm", arm, base=bases)  # each sample over its own row
    assert np.array_equal(q[:, 7:], bases[:, 7:]) and np.array_equal(q[:, :7], arm)
    assert np.array_equal(panda.select("arm", q), arm)
    assert panda.select("gripper", q).shape == (5, 2)


def test_expand_and_select_are_inverse_with_continuous_joints(ubot, rng):
    for group in ("wheels", "left_arm", ["head", "torso_yaw"], "all"):
        q = ubot.random_configuration(rng)
        part = ubot.select(group, q)
        assert part.shape == (ubot.q_indices(group).size,)
        assert np.array_equal(ubot.expand(group, part, base=q), q)
        assert np.array_equal(ubot.select(group, ubot.expand(group, part)), part)
    assert ubot.select("wheels", ubot.q0).shape == (4,)  # (cos θ, sin θ) per wheel
    assert ubot.select(["torso_yaw", "head_pan"], ubot.q0).tolist() == [
        ubot.q0[ubot.q_indices("torso_yaw")[0]],
        ubot.q0[ubot.q_indices("head_pan")[0]],
    ]  # in the order asked for


def test_expand_v_fills_the_other_dof_at_rest(ubot, rng):
    v_arm = rng.normal(size=4)
    v = ubot.expand_v("right_arm", v_arm)
    assert v.shape == (ubot.nv,)
    assert np.array_equal(v[ubot.v_indices("right_arm")], v_arm)
    others = np.setdiff1d(np.arange(ubot.nv), ubot.v_indices("right_arm"))
    assert np.all(v[others] == 0.0)
    assert np.array_equal(ubot.select_v("right_arm", v), v_arm)
    wheels = ubot.expand_v("wheels", [[1.0, 2.0]] * 3, base=np.ones(ubot.nv))
    assert wheels.shape == (3, ubot.nv) and np.all(wheels[:, :2] == [1.0, 2.0])
    assert np.all(wheels[:, 2:] == 1.0)


@pytest.mark.parametrize(
    ("call", "error", "words"),
    [
        (lambda r: r.expand("arm", np.zeros(9)), ShapeError, "shape (7,) or (n_steps, 7)"),
        (
            lambda r: r.expand("arm", np.zeros(9)),
            ShapeError,
            "got (9,): that is already the whole robot (nq = 9)",
        ),
        (lambda r: r.expand("arm", np.zeros(8)), ShapeError, "got (8,)"),
        (lambda r: r.expand("arm", np.zeros((2, 3, 7))), ShapeError, "got (2, 3, 7)"),
        (lambda r: r.expand("arm", np.zeros(7), base=np.zeros(7)), ShapeError, "base"),
        (lambda r: r.expand("arm", np.zeros((4, 7)), base=np.zeros((3, 9))), ShapeError, "(4, 9)"),
        (lambda r: r.expand("arm", [0.0] * 6 + [np.nan]), NonFiniteError, "q_part"),
        (lambda r: r.expand("arm", "abc"), InputError, "numeric"),
        (lambda r: r.expand_v("gripper", np.zeros(3)), ShapeError, "v coordinates of panda's"),
        (lambda r: r.select("arm", np.zeros(7)), ShapeError, "shape (9,) or (n_steps, 9)"),
        (lambda r: r.select_v("arm", np.zeros((2, 8))), ShapeError, "got (2, 8)"),
        (lambda r: r.expand("arms", np.zeros(7)), UnknownNameError, "did you mean 'arm'?"),
    ],
)
def test_expand_and_select_reject_wrong_shapes(panda, call, error, words):
    with pytest.raises(error) as info:
        call(panda)
    assert words in str(info.value)


@pytest.mark.parametrize(
    ("call", "error", "words"),
    [
        (lambda r: r.frame_position(np.zeros(3), "left_hand"), ShapeError, "shape (15,)"),
        (lambda r: r.frame_position([[0.0] * 15], "left_hand"), ShapeError, "shape (15,)"),
        (lambda r: r.com(np.full(15, np.nan)), NonFiniteError, "finite"),
        (lambda r: r.mass_matrix("abc"), CBOptError, "q"),
        (lambda r: r.frame_jacobian(r.q0, "left_foot"), UnknownNameError, "left_hand"),
        (lambda r: r.joints_of("legs"), UnknownNameError, "left_arm"),
        (lambda r: r.v_indices(["left_arm", "tail"]), UnknownNameError, "tail"),
        (lambda r: r.inverse_dynamics(r.q0, np.zeros(12), np.zeros(13)), ShapeError, "(13,)"),
        (
            lambda r: r.inverse_dynamics(np.zeros((3, 15)), np.zeros((3, 13)), np.zeros((2, 13))),
            ShapeError,
            "(3, 13)",
        ),
        (lambda r: r.inverse_dynamics(np.zeros((1, 1, 15)), 0, 0), ShapeError, "n_steps"),
        (
            lambda r: r.forward_dynamics(r.q0, np.zeros(13), np.r_[np.inf, np.zeros(12)]),
            NonFiniteError,
            "tau",
        ),
    ],
)
def test_bad_input(ubot, call, error, words):
    with pytest.raises(error) as info:
        call(ubot)
    assert isinstance(info.value, CBOptError)
    assert words in str(info.value)


def test_unknown_name_error_is_readable(ubot):
    with pytest.raises(UnknownNameError) as info:
        ubot.frame_position(ubot.q0, "nose")
    message = str(info.value)
    assert message.startswith("unknown frame of ubot 'nose'")
    assert isinstance(info.value, LookupError)


def test_random_configuration_rejects_a_margin_wider_than_a_joint(panda, rng):
    with pytest.raises(InputError, match="more than half the range of panda_finger_joint1"):
        panda.random_configuration(rng, margin=0.1)
    with pytest.raises(InputError, match="margin"):
        panda.random_configuration(rng, margin=-0.1)

"""Controller kinds: Jacobians and drifts against finite differences, semantics, bad input."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

from cbopt import cb
from cbopt.errors import InputError, NonFiniteError, ShapeError, UnknownNameError

H = 1e-6  # central-difference step (rad or m along one tangent direction)


def fd_jacobian(robot, error, q):
    """``∂e/∂q`` column by column: ``(e(q ⊕ h eᵢ) − e(q ⊖ h eᵢ)) / 2h``."""
    columns = []
    for i in range(robot.nv):
        step = np.zeros(robot.nv)
        step[i] = H
        columns.append(
            (error(robot.integrate(q, step)) - error(robot.integrate(q, -step))) / (2 * H)
        )
    return np.stack(columns, axis=1)


def assert_jacobian_matches(controller, q, atol=1e-6):
    robot = controller.robot
    J = controller.jacobian(q)
    fd = fd_jacobian(robot, controller.error, q) * controller.tau.mask
    assert J.shape == fd.shape
    assert np.allclose(J, fd, atol=atol), np.abs(J - fd).max()


def configurations(robot, n, seed):
    rng = np.random.default_rng(seed)
    return [robot.random_configuration(rng, margin=0.01) for _ in range(n)]


def frame_kinds(robot, frame, tau):
    q0 = robot.q0
    place = robot.frame_placement(q0, frame)
    rotated = place.rotation @ pin.exp3(np.array([0.3, -0.2, 0.4]))
    return [
        cb.FramePosition(robot, frame, place.translation + [0.1, -0.05, 0.08], tau),
        cb.FramePosition(robot, frame, place.translation, tau, axes="xz"),
        cb.FrameOrientation(robot, frame, rotated, tau),
        cb.FrameOrientation(robot, frame, rotated, tau, expressed_in="world"),
        cb.FrameOrientation(robot, frame, rotated, tau, axes="xz"),
        cb.FrameOrientation(robot, frame, rotated, tau, axes="y", expressed_in="world"),
        cb.CenterOfMass(robot, robot.com(q0) + 0.05, tau),
        cb.Posture(robot, robot.random_configuration(np.random.default_rng(1)), tau),
    ]


@pytest.mark.parametrize(
    ("name", "frame", "tau"),
    [("ubot", "right_hand", "all"), ("ubot", "left_hand", "left_arm"),
     ("panda", "panda_hand", "all"), ("talos", "arm_left_7_link", "all")],
)  # fmt: skip
def test_frame_com_posture_jacobians_equal_finite_differences(name, frame, tau, request):
    robot = request.getfixturevalue(name)
    for controller in frame_kinds(robot, frame, tau):
        for q in configurations(robot, 3, seed=len(name) + len(frame)):
            assert_jacobian_matches(controller, q)


def test_joint_limit_jacobian_equals_finite_differences(ubot):
    limits = cb.JointLimits(ubot, margin=0.2)
    q_idx, _ = ubot.bounded_coordinates()
    rng = np.random.default_rng(3)
    for _ in range(5):
        q = ubot.random_configuration(rng, margin=0.01)
        near = rng.choice(q_idx, 4, replace=False)  # push a few joints into their margin
        q[near] = np.where(rng.random(4) < 0.5, ubot.lower[near] + 0.05, ubot.upper[near] - 0.05)
        e = limits.error(q)
        assert (e != 0).sum() >= 4  # those joints are inside the margin
        assert_jacobian_matches(limits, q)


def test_joint_limit_potential_is_zero_inside_the_safe_band(arm):
    limits = cb.JointLimits(arm, margin=0.1)
    assert limits.potential(np.zeros(2)) == 0.0
    assert np.all(limits.jacobian(np.zeros(2)) == 0.0)
    q = arm.upper - 0.01  # inside the upper margins
    e = limits.error(q)
    assert np.all(e > 0) and np.allclose(e, q - limits.safe_upper)


def test_squeeze_jacobian_is_minus_the_separation_gradient(ubot):
    """Under the linear contact model the squeeze error moves as −sep(q)."""
    squeeze = cb.Squeeze(ubot, 15.0, tau="arms")

    def separation(q):
        gap = ubot.frame_position(q, "right_hand") - ubot.frame_position(q, "left_hand")
        return np.array([np.linalg.norm(gap)])

    for q in configurations(ubot, 4, seed=5):
        fd = -fd_jacobian(ubot, separation, q) * squeeze.tau.mask
        assert np.allclose(squeeze.jacobian(q), fd, atol=1e-6)


def test_squeeze_reads_force_along_the_hands(ubot):
    q = ubot.q0
    squeeze = cb.Squeeze(ubot, 10.0)
    gap = ubot.frame_position(q, "right_hand") - ubot.frame_position(q, "left_hand")
    d = gap / np.linalg.norm(gap)
    held = cb.SensorSnapshot.at(ubot, q, contact_forces={"left_hand": -4 * d, "right_hand": 4 * d})
    assert squeeze.squeeze_force(held) == pytest.approx(4.0)
    assert squeeze.error(held)[0] == pytest.approx(squeeze.compliance * (4.0 - 10.0))
    free = cb.SensorSnapshot.at(ubot, q)  # no contact listed: zero force, hands close
    assert squeeze.error(free)[0] == pytest.approx(-10.0 * squeeze.compliance)
    A, b, _, _ = squeeze.velocity_task(free)
    v = np.linalg.pinv(A) @ b
    assert (
        float(
            d
            @ ((ubot.frame_jacobian(q, "right_hand") - ubot.frame_jacobian(q, "left_hand"))[:3] @ v)
        )
        < 0
    )


def test_tracking_jacobian_and_feedforward(ubot):
    """A τ-coordinate reference (wheel angles included) and a full-configuration one."""
    rng = np.random.default_rng(8)
    tau = ["left_wheel_joint", "torso_yaw", "right_arm"]
    x_ref, v_ref = rng.normal(size=6), rng.normal(size=6)
    tracker = cb.TrajectoryTracking(ubot, tau, lambda t: (x_ref, v_ref))
    for q in configurations(ubot, 3, seed=9):
        state = cb.SensorSnapshot.at(ubot, q, t=0.5)
        J = tracker.jacobian(state)
        fd = fd_jacobian(ubot, lambda qq: tracker.error(cb.SensorSnapshot.at(ubot, qq, t=0.5)), q)
        assert np.allclose(J, fd * tracker.tau.mask, atol=1e-6)
        _, b, e, _ = tracker.velocity_task(state)
        assert np.allclose(b, v_ref - tracker.gain * e)
    wheel = ubot.q_indices("left_wheel_joint")
    q = ubot.q0.copy()
    q[wheel] = [np.cos(0.2), np.sin(0.2)]
    wrapped = cb.TrajectoryTracking(ubot, "wheels", lambda t: ([0.2 + 2 * np.pi, 0.0], [0, 0]))
    assert np.allclose(wrapped.error(q), [0.0, 0.0], atol=1e-12)  # angles, modulo 2π
    full = cb.TrajectoryTracking(ubot, "right_arm", lambda t: (ubot.q0, np.zeros(4)))
    assert np.allclose(full.error(ubot.q0), 0.0)


def test_drifts_equal_second_derivatives_along_a_coasting_motion(ubot):
    """Acceleration-level rows: ``J a = b`` with ``b + k²e + 2ζk J v = −J̇ v``, and ``J̇ v`` is
    ë along ``q(t) = q ⊕ v t`` (zero acceleration)."""
    rng = np.random.default_rng(11)
    q = ubot.random_configuration(rng, margin=0.1)
    v = rng.normal(size=ubot.nv)
    place = ubot.frame_position(q, "left_hand")
    kinds = [
        cb.FramePosition(ubot, "left_hand", place + 0.1),
        cb.CenterOfMass(ubot, ubot.com(q) + 0.02),
        cb.Squeeze(ubot, 5.0),
        cb.Posture(ubot),
    ]
    h = 1e-4
    for c in kinds:
        state = cb.SensorSnapshot.at(ubot, q, v)
        A, b, e, _ = c.acceleration_task(state)
        k, zeta = c.gain, c.damping_ratio
        drift = -(b + k * k * e + 2 * zeta * k * (A @ v))

        def err(t, c=c):
            return c._error(c.state(ubot.integrate(q, v * t)))

        if isinstance(c, cb.Squeeze):  # the modelled error moves as −sep: compare that

            def err(t):  # the squeeze's own model of e(q(t))
                qt = ubot.integrate(q, v * t)
                gap = ubot.frame_position(qt, "right_hand") - ubot.frame_position(qt, "left_hand")
                return -np.array([np.linalg.norm(gap)])

        second = (err(h) - 2 * err(0.0) + err(-h)) / h**2
        assert np.allclose(drift, second, atol=2e-4), (c.name, drift, second)


def test_orientation_error_is_the_rotation_vector_to_the_target(panda):
    q = panda.q0
    R = panda.frame_placement(q, "panda_hand").rotation
    offset = np.array([0.0, 0.0, 0.3])
    c = cb.FrameOrientation(panda, "panda_hand", R @ pin.exp3(-offset))
    assert np.allclose(c.error(q), offset, atol=1e-12)
    assert c.potential(q) == pytest.approx(0.5 * 0.09)


def test_orientation_in_the_world_frame_and_on_some_axes(panda):
    """``expressed_in="world"``: ``e = R* log₃(R*ᵀR) = log₃(R R*ᵀ)``, the same rotation with
    world components; ``axes`` keeps rows of it."""
    q = panda.q0
    R = panda.frame_placement(q, "panda_hand").rotation
    world_offset = np.array([0.1, -0.2, 0.3])
    target = pin.exp3(-world_offset) @ R  # R = exp(offset^) R*: the offset is world-frame
    local = cb.FrameOrientation(panda, "panda_hand", target)
    world = cb.FrameOrientation(panda, "panda_hand", target, expressed_in="world")
    assert np.allclose(world.error(q), world_offset, atol=1e-12)
    assert np.allclose(local.error(q), target.T @ world_offset, atol=1e-12)
    assert world.residual(q) == pytest.approx(local.residual(q))
    about_y = cb.FrameOrientation(panda, "panda_hand", target, axes="y", expressed_in="world")
    assert np.allclose(about_y.error(q), [-0.2], atol=1e-12)
    assert about_y.jacobian(q).shape == (1, panda.nv)
    assert np.allclose(about_y.jacobian(q), world.jacobian(q)[1:2])
    assert about_y.residual(q) == pytest.approx(0.2)
    with pytest.raises(InputError, match="expressed_in must be one of 'target', 'world'"):
        cb.FrameOrientation(panda, "panda_hand", target, expressed_in="local")
    with pytest.raises(InputError, match="axes must be a non-empty subset"):
        cb.FrameOrientation(panda, "panda_hand", target, axes="w")


def test_posture_on_a_group_takes_the_groups_vector(panda):
    arm = np.array([0.3, -0.4, 0.2, -2.0, 0.1, 1.8, 0.6])
    part = cb.Posture(panda, arm, tau="arm", gain=5.0)
    full = cb.Posture(panda, np.r_[arm, 0.03, 0.02], tau="arm")  # the fingers do not matter
    assert np.array_equal(part.target, panda.expand("arm", arm))  # read back as (nq,)
    q = panda.q0
    assert np.allclose(part.error(q), q[:7] - arm) and np.allclose(full.error(q), q[:7] - arm)
    part.target = arm + 0.1  # the setter takes the group's vector too
    assert np.allclose(part.error(q), q[:7] - arm - 0.1)
    hqp = cb.HierarchicalQP(panda)  # the arm converges to the 7 angles, the fingers stay
    for _ in range(300):
        q = panda.integrate(q, hqp.solve(q, part, dt=0.02) * 0.02)
    assert np.allclose(panda.select("arm", q), arm + 0.1, atol=1e-4)
    assert np.allclose(panda.select("gripper", q), panda.select("gripper", panda.q0))


def test_posture_target_lengths(panda, ubot):
    with pytest.raises(ShapeError) as info:
        cb.Posture(panda, np.zeros(8), tau="arm")
    message = str(info.value)
    assert "shape (7,) (the q coordinates of τ=arm) or (9,) (a configuration)" in message
    assert message.endswith("got (8,)")
    with pytest.raises(ShapeError, match=r"got \(2, 7\)"):
        cb.Posture(panda, np.zeros((2, 7)), tau="arm")
    with pytest.raises(NonFiniteError):
        cb.Posture(panda, [0.0] * 6 + [np.inf], tau="arm")
    with pytest.raises(InputError, match="numeric"):
        cb.Posture(panda, "home", tau="arm")
    with pytest.raises(ShapeError) as info:  # τ = everything: one length, one meaning
        cb.Posture(panda, np.zeros(7))
    assert "must have shape (9,) (a configuration), got (7,)" in str(info.value)
    # continuous wheels: the group's q coordinates are (cos θ, sin θ) pairs, 4 for 2 wheels
    wheels = cb.Posture(ubot, [0.0, 1.0, 1.0, 0.0], tau="wheels")  # +90° and 0°
    q = ubot.q0
    assert np.allclose(wheels.error(q), ubot.difference(wheels.target, q)[:2])
    with pytest.raises(ShapeError, match=r"\(4,\) \(the q coordinates of τ=wheels\) or \(15,\)"):
        cb.Posture(ubot, [0.5, 0.5], tau="wheels")


def test_resources_describe_what_a_controller_reads_and_drives(ubot):
    reach = cb.FramePosition(ubot, "left_hand", [0.3, 0.2, 0.7], "left_arm")
    assert reach.sigma.frames == ("left_hand",)
    assert reach.tau.joints == ubot.groups["left_arm"]
    assert str(reach.tau) == "τ=left_arm" and "left_hand" in str(reach.sigma)
    assert np.all(reach.jacobian(ubot.q0)[:, reach.tau.mask == 0] == 0.0)
    squeeze = cb.Squeeze(ubot, 5.0, tau="arms")
    assert squeeze.sigma.forces == ("left_hand", "right_hand")
    assert cb.TrajectoryTracking(ubot, "head").sigma.reference


def test_sampled_reference_interpolates_and_holds_its_ends():
    t = np.linspace(0.0, 1.0, 11)
    x = np.stack([t**2, 1 - t], axis=1)
    ref = cb.SampledReference(t, x)
    xs, vs, _ = ref(0.55)
    assert np.allclose(xs, [0.5 * (0.25 + 0.36), 0.45])
    assert np.allclose(vs, [1.1, -1.0], atol=1e-9)
    before, after = ref(-1.0), ref(5.0)
    assert np.allclose(before[0], x[0]) and np.allclose(before[1], 0.0)
    assert np.allclose(after[0], x[-1]) and np.allclose(after[1], 0.0)
    assert ref.duration == 1.0


def test_sampled_reference_gives_its_end_samples():
    # a motion that starts moving (a DMP rollout: ẍ(0) ≠ 0) starts with that acceleration
    t = np.linspace(0.0, 1.0, 11)
    x, v, a = np.c_[t**3 + t], np.c_[3 * t**2 + 1], np.c_[6 * t]
    ref = cb.SampledReference(t, x, v, a)
    for k in (0, -1):
        sample = ref(float(t[k]))
        assert np.allclose(sample[0], x[k]) and np.allclose(sample[1], v[k])
        assert np.allclose(sample[2], a[k])
    assert np.allclose(ref(1.0 + 1e-9)[1], 0.0) and np.allclose(ref(-1e-9)[1], 0.0)


def test_sampled_reference_from_a_recorded_trajectory(ubot):
    from cbopt.trajectory import Trajectory

    t = np.linspace(0, 1, 21)
    qs = np.array([ubot.integrate(ubot.q0, np.full(ubot.nv, 0.2 * s)) for s in t])
    ref = cb.SampledReference.from_trajectory(Trajectory.from_positions(t, qs), ubot, "right_arm")
    x, v, _ = ref(0.5)
    rows = list(cb.Tau.of(ubot, "right_arm").v_indices)
    assert np.allclose(x, ubot.difference(ubot.neutral(), qs[10])[rows])
    assert np.allclose(v, 0.2, atol=1e-6)


# ---------------------------------------------------------------------- bad input
def test_bad_input_is_named(ubot):
    with pytest.raises(UnknownNameError, match="frame"):
        cb.FramePosition(ubot, "left_foot", [0, 0, 0])
    with pytest.raises(UnknownNameError, match="group or joint"):
        cb.Posture(ubot, tau="tail")
    with pytest.raises(ShapeError, match=r"shape \(3,\)"):
        cb.FramePosition(ubot, "left_hand", [0, 0])
    with pytest.raises(NonFiniteError):
        cb.CenterOfMass(ubot, [0, np.nan, 0])
    with pytest.raises(InputError, match="axes"):
        cb.FramePosition(ubot, "left_hand", [0, 0, 0], axes="xw")
    for not_a_rotation in (np.ones((3, 3)), np.diag([1.0, 1.0, -1.0]), 1.001 * np.eye(3)):
        with pytest.raises(InputError, match="rotation"):
            cb.FrameOrientation(ubot, "head", not_a_rotation)
    nearly = cb.FrameOrientation(ubot, "head", np.eye(3) + np.diag([4e-6, 0.0, 0.0]))
    assert np.array_equal(nearly.target, np.eye(3) + np.diag([4e-6, 0.0, 0.0]))  # RᵀR 8e-6 off
    with pytest.raises(InputError, match="gain"):
        cb.Posture(ubot, gain=0.0)
    with pytest.raises(InputError, match="two different"):
        cb.Squeeze(ubot, 5.0, hands=("left_hand", "left_hand"))
    with pytest.raises(InputError, match="force"):
        cb.Squeeze(ubot, -1.0)
    with pytest.raises(InputError, match="margin"):
        cb.JointLimits(ubot, margin=0.6)
    with pytest.raises(InputError, match="no reference"):
        cb.FramePosition(ubot, "left_hand").error(ubot.q0)
    with pytest.raises(ShapeError, match=r"shape \(15,\)"):
        cb.Posture(ubot).error(np.zeros(3))
    bad = cb.TrajectoryTracking(ubot, "head", lambda t: (np.zeros(5), np.zeros(2)))
    with pytest.raises(ShapeError, match="reference x"):
        bad.error(ubot.q0)
    with pytest.raises(InputError, match="callable"):
        cb.TrajectoryTracking(ubot, "head", reference=[1, 2])
    with pytest.raises(InputError, match="RobotModel"):
        cb.Posture("ubot")


# ---------------------------------------------------------------------- SE(3) pose kinds
def _pose(robot, q, frame):
    return robot.frame_placement(q, frame)


@pytest.mark.parametrize("expressed_in", ["local", "world"])
def test_frame_pose_jacobian_on_se3_equals_finite_differences(panda, talos, expressed_in):
    """``J = Jlog₆(E) J_loc`` against central differences of ``log₆(T*⁻¹T(q ⊕ h eᵢ))`` on
    the Panda and on Talos (whose floating base makes the tangent space SE(3) × ℝⁿ), with
    unequal per-axis weights, and for a pose relative to another frame."""
    rng = np.random.default_rng(3)
    for robot, frame, other in ((panda, "panda_hand", "panda_link3"),
                                (talos, "gripper_left_base_link", "torso_2_link")):  # fmt: skip
        q = robot.random_configuration(rng, margin=0.01)
        target = _pose(robot, robot.random_configuration(rng, margin=0.01), frame)
        weights = {"position_weight": [1.0, 4.0, 0.0], "orientation_weight": 0.25}
        kinds = [
            cb.FramePose(robot, frame, target, expressed_in=expressed_in),
            cb.FramePose(robot, frame, target, expressed_in=expressed_in, **weights),
            cb.RelativeFramePose(robot, frame, other, target, expressed_in=expressed_in),
        ]
        for c in kinds:
            assert_jacobian_matches(c, q, atol=2e-6)


def test_frame_pose_error_is_the_se3_log_and_its_weights_scale_rows(panda):
    rng = np.random.default_rng(4)
    q = panda.random_configuration(rng, margin=0.01)
    T = _pose(panda, q, "panda_hand")
    target = T * pin.exp6(np.array([0.01, -0.02, 0.03, 0.1, 0.0, -0.05]))
    plain = cb.FramePose(panda, "panda_hand", target)
    assert np.allclose(plain.error(q), pin.log6(target.inverse() * T).vector)
    world = cb.FramePose(panda, "panda_hand", target, expressed_in="world")
    R = target.rotation
    e = plain.error(q)
    assert np.allclose(world.error(q), np.concatenate([R @ e[:3], R @ e[3:]]))
    assert world.residual(q) == pytest.approx(plain.residual(q))
    weighted = cb.FramePose(panda, "panda_hand", target, position_weight=[4.0, 0.0, 1.0])
    assert np.allclose(weighted.error(q), [2.0 * e[0], e[2], *e[3:]])  # √w, axis y dropped
    assert np.allclose(weighted.jacobian(q)[0], 2.0 * plain.jacobian(q)[0])
    assert weighted.residual(q) == pytest.approx(np.linalg.norm([e[0], e[2], *e[3:]]))
    distance, angle = plain.displacement(q)
    assert distance == pytest.approx(np.linalg.norm(T.translation - target.translation))
    assert angle == pytest.approx(np.linalg.norm(pin.log3(target.rotation.T @ T.rotation)))
    at_goal = cb.FramePose(panda, "panda_hand", T)
    assert at_goal.residual(q) < 1e-12 and at_goal.reached(q)


def test_relative_pose_is_the_pose_in_the_reference_frame(panda):
    rng = np.random.default_rng(5)
    q = panda.random_configuration(rng, margin=0.01)
    relative = _pose(panda, q, "panda_link3").actInv(_pose(panda, q, "panda_hand"))
    c = cb.RelativeFramePose(panda, "panda_hand", "panda_link3", relative)
    assert c.residual(q) < 1e-12
    moved = panda.integrate(q, np.r_[1.0, np.zeros(panda.nv - 1)])  # joint 1 moves both alike
    assert c.residual(moved) < 1e-9


def test_pose_bad_input_is_named(panda):
    T = pin.SE3.Identity()
    with pytest.raises(InputError, match="position_weight"):
        cb.FramePose(panda, "panda_hand", T, position_weight=-1.0)
    with pytest.raises(ShapeError, match="orientation_weight"):
        cb.FramePose(panda, "panda_hand", T, orientation_weight=[1.0, 2.0])
    with pytest.raises(InputError, match="at least one axis"):
        cb.FramePose(panda, "panda_hand", T, position_weight=0.0, orientation_weight=0.0)
    with pytest.raises(InputError, match="expressed_in"):
        cb.FramePose(panda, "panda_hand", T, expressed_in="target")
    with pytest.raises(InputError, match="orthonormal"):
        cb.FramePose(panda, "panda_hand", 2.0 * np.eye(4) - np.diag([0, 0, 0, 1.0]))
    pose = cb.FramePose(panda, "panda_hand", T)
    for bad, words in ((pin.SE3(2.0 * np.eye(3), np.zeros(3)), "orthonormal"),
                       (pin.SE3(np.diag([1.0, 1.0, -1.0]), np.zeros(3)), "reflection"),
                       (pin.SE3(np.eye(3), np.array([np.nan, 0.0, 0.0])), "finite")):  # fmt: skip
        with pytest.raises(InputError, match=words):
            pose.target = bad
    with pytest.raises(UnknownNameError):
        cb.FramePose(panda, "no_such_frame", T)
    with pytest.raises(InputError, match="two frames"):
        cb.RelativeFramePose(panda, "panda_hand", "panda_hand", T)
    relative = cb.RelativeFramePose(panda, "panda_hand", "panda_link3", T)
    with pytest.raises(InputError, match="velocity-level"):
        relative.acceleration_task(cb.SensorSnapshot.at(panda, panda.q0, np.zeros(panda.nv)))
    with pytest.raises(InputError, match="no reference"):
        cb.FramePose(panda, "panda_hand").error(panda.q0)

"""Robot descriptions: every project URDF loads with the documented DOF, groups and frames,
physically valid inertias, and the stated dimensions; stock robots load by name."""

from __future__ import annotations

import json
import re

import numpy as np
import pinocchio as pin
import pytest

import robots
from cbopt.errors import InputError, ModelError, ModelWarning, UnknownNameError
from cbopt.model import RobotModel
from cbopt.sim import JointTracker, Simulator
from cbopt.world import World
from robots import generate


@pytest.mark.parametrize("name", robots.PROJECT_ROBOTS)
def test_committed_files_are_what_the_generator_writes(name):
    urdf, meta = generate.render(name)
    assert (robots.HERE / f"{name}.urdf").read_text() == urdf
    assert (robots.HERE / f"{name}.json").read_text() == meta
    json.loads(meta)


@pytest.mark.parametrize("name", robots.PROJECT_ROBOTS)
def test_inertias_are_physical(name):
    robot = robots.load(name)
    for j, inertia in enumerate(robot.model.inertias):
        if j == 0 and inertia.mass == 0:
            continue
        assert inertia.mass > 0
        eig = np.linalg.eigvalsh(inertia.inertia)
        assert np.all(eig > 0), robot.model.names[j]
        a, b, c = eig
        # principal moments satisfy the triangle inequality
        assert a + b >= c - 1e-12 and a + c >= b - 1e-12 and b + c >= a - 1e-12


def test_ubot_structure(ubot):
    assert ubot.nv == 13 and ubot.nq == 15  # two continuous wheels are cos/sin pairs
    assert set(ubot.groups) >= {"left_arm", "right_arm", "torso", "head", "wheels"}
    for side in ("left", "right"):
        assert ubot.groups[f"{side}_arm"] == tuple(
            f"{side}_{j}" for j in ("shoulder_pitch", "shoulder_roll", "upper_arm_yaw", "elbow")
        )
        assert f"{side}_hand" in ubot.frames
    assert ubot.groups["wheels"] == ("left_wheel_joint", "right_wheel_joint")
    assert ubot.groups["head"] == ("head_pan", "head_tilt")
    assert ubot.groups["torso"] == ("torso_yaw",)
    kinds = {ubot.model.joints[ubot.model.getJointId(j)].shortname() for j in ubot.groups["wheels"]}
    assert kinds == {"JointModelRUBY"}


def test_ubot_dimensions_match_the_estimates(ubot):
    est = robots.metadata("ubot")["estimates"]
    assert ubot.total_mass == pytest.approx(est["total_mass"], rel=0.10)
    lo, hi = ubot.geometry_bounds(ubot.neutral())
    assert lo[2] == pytest.approx(0.0, abs=1e-9)  # wheels touch the ground
    assert hi[2] - lo[2] == pytest.approx(est["height"], rel=0.10)
    q = ubot.neutral()
    shoulders = [ubot.frame_position(q, f"{s}_shoulder") for s in ("left", "right")]
    assert np.linalg.norm(shoulders[0] - shoulders[1]) == pytest.approx(est["shoulder_width"])
    elbow = ubot.model.jointPlacements[ubot.model.getJointId("left_elbow")].translation
    assert np.linalg.norm(elbow) == pytest.approx(est["upper_arm"])
    hand = ubot.frame_position(q, "left_hand")
    assert shoulders[0][2] - hand[2] == pytest.approx(est["upper_arm"] + est["forearm_and_hand"])
    limits = dict(zip(ubot.joint_names, ubot.effort_limit, strict=True))
    assert limits["left_shoulder_pitch"] == pytest.approx(est["shoulder_torque"])
    speeds = dict(zip(ubot.joint_names, ubot.velocity_limit, strict=True))
    assert speeds["right_elbow"] == pytest.approx(est["joint_speed"])


def test_ubot_arms_are_mirror_symmetric(ubot, rng):
    for _ in range(5):
        q = ubot.q0
        angles = rng.uniform(-0.4, 0.4, 4) + np.array([0.5, 0.3, 0.0, 0.8])
        q[ubot.q_indices("left_arm")] = angles
        q[ubot.q_indices("right_arm")] = angles
        left, right = ubot.frame_position(q, "left_hand"), ubot.frame_position(q, "right_hand")
        assert np.allclose(left * [1, -1, 1], right)


def test_ubot_joint_conventions(ubot):
    q = ubot.neutral()

    def moved(joint: str, frame: str, angle: float = 0.3) -> np.ndarray:
        qq = q.copy()
        qq[ubot.q_indices(joint)] = angle
        return ubot.frame_position(qq, frame) - ubot.frame_position(q, frame)

    assert moved("left_shoulder_pitch", "left_hand")[0] > 0.05  # raises the arm forward
    assert moved("left_shoulder_roll", "left_hand")[1] > 0.05  # abducts outwards (+y)
    assert moved("right_shoulder_roll", "right_hand")[1] < -0.05  # abducts outwards (−y)
    q[ubot.q_indices("left_shoulder_pitch")] = np.pi / 2  # arm horizontal, forward
    assert moved("left_elbow", "left_hand")[2] > 0.05  # bends the forearm up


def test_two_link_arm_forward_kinematics_closed_form(arm, rng):
    l1, l2 = robots.metadata("two_link_arm")["link_lengths"]
    h = robots.metadata("two_link_arm")["shoulder_height"]
    assert arm.nq == arm.nv == 2
    assert arm.groups["arm"] == ("shoulder", "elbow")
    assert arm.total_mass - 4.0 == pytest.approx(3.5)  # 2.0 + 1.5 kg links on a 4 kg pedestal
    for _ in range(20):
        q = arm.random_configuration(rng)
        x = l1 * np.cos(q[0]) + l2 * np.cos(q[0] + q[1])
        z = h + l1 * np.sin(q[0]) + l2 * np.sin(q[0] + q[1])
        assert np.allclose(arm.frame_position(q, "tip"), [x, 0.0, z])
    assert np.all(arm.effort_limit > 0) and np.all(arm.velocity_limit > 0)
    assert np.all(arm.lower < arm.upper)


def test_two_link_arm_feels_gravity(arm):
    q = np.zeros(2)  # arm horizontal
    m1, m2 = 2.0, 1.5
    l1, l2 = 0.6, 0.5
    g = 9.81
    shoulder = g * (m1 * l1 / 2 + m2 * (l1 + l2 / 2))
    elbow = g * m2 * l2 / 2
    assert np.allclose(arm.gravity(q), [shoulder, elbow], rtol=1e-3)


@pytest.mark.parametrize("name", ["panda", "ur5"])
def test_stock_robots_load(name):
    robot = robots.load(name)
    assert robot.nv > 0 and robot.frames
    assert robot.q0.shape == (robot.nq,)
    chains = [g for g in robot.groups if g.startswith("chain_")]
    assert chains
    q = robot.q0
    for frame in robot.frames[:3]:
        assert robot.frame_jacobian(q, frame).shape == (6, robot.nv)


def test_a_published_home_posture_outside_the_limits_is_moved_inside_and_said():
    """example-robot-data's kinova has joint 3 at −π/2, below its own limit 0.33 rad: the
    robot loads, the warning names the joint, its value and limits, and q0 has that joint
    at the limit and every other coordinate as published."""
    import example_robot_data

    published = example_robot_data.load("kinova").q0
    with pytest.warns(ModelWarning, match=r"j2s6s200_joint_3 = -1\.5707 outside \[0\.33"):
        kinova = robots.load("kinova")
    kinova.check_limits(kinova.q0)  # the home posture is a valid state now
    moved = np.flatnonzero(kinova.q0 != published)
    (i,) = kinova.q_indices("j2s6s200_joint_3")
    assert moved.tolist() == [i] and kinova.q0[i] == kinova.lower[i]


def test_collision_objects_of_links_a_reduced_model_lacks_are_left_out_and_said():
    """example-robot-data's talos_legs is the legs' reduced model with the whole robot's
    52 collision objects, 39 of them hanging from joints it does not have (the simulator
    failed with an IndexError): they are left out with a warning, the 13 of its own links
    stay, and the robot simulates."""
    with pytest.warns(ModelWarning, match=r"talos_legs: .* collision model has 39 object"):
        legs = robots.load("talos_legs")
    own = legs.collision_model.geometryObjects
    assert len(own) == 13 and all(g.parentJoint < legs.model.njoints for g in own)
    with pytest.raises(InputError, match="raise its floating base") as info:
        Simulator(legs, World())
    sim = Simulator(legs, World(), q0=_raised(legs, info.value))
    sim.run(JointTracker(legs), 0.02)


def test_a_geometry_model_of_another_model_is_refused(panda):
    """A user's RobotModel with the collision model of a bigger robot: a ModelError that
    says so, not an IndexError later."""
    talos = robots.load("talos")
    with pytest.raises(ModelError, match=r"collision geometry object\(s\) hang from joints"):
        RobotModel(panda.model, talos.collision_model, name="mixed")


def test_round_off_inertias_of_point_mass_bodies_are_accepted():
    """iCub's URDF has near-massless bodies whose principal moments are round-off
    (−5.4e-20 kg·m², a triangle inequality off by 4e-18): it loads, and it still refuses
    a real violation (tests/test_hardening.py)."""
    icub = robots.load("icub_reduced")
    assert icub.nv > 0 and np.isfinite(icub.mass_matrix(icub.q0)).all()


def test_panda_arm_chain(panda):
    assert panda.groups["chain_panda_joint7"] == tuple(f"panda_joint{i}" for i in range(1, 8))


def test_panda_readable_groups(panda):
    assert panda.groups["arm"] == tuple(f"panda_joint{i}" for i in range(1, 8))
    assert panda.groups["gripper"] == ("panda_finger_joint1", "panda_finger_joint2")
    assert panda.q_indices("arm").tolist() == list(range(7))
    assert set(panda.groups["arm"]) | set(panda.groups["gripper"]) == set(panda.joint_names)


def test_ur5_readable_groups():
    ur5 = robots.load("ur5")
    assert ur5.groups["arm"] == (
        "shoulder_pan_joint", "shoulder_lift_joint", "elbow_joint",
        "wrist_1_joint", "wrist_2_joint", "wrist_3_joint",
    )  # fmt: skip
    assert ur5.groups["arm"] == ur5.groups["chain_wrist_3_joint"] == ur5.joint_names
    assert [g for g in ur5.groups if not g.startswith("chain_")] == ["all", "arm"]


def test_talos_readable_groups(talos):
    limbs = {
        "left_leg": [f"leg_left_{i}_joint" for i in range(1, 7)],
        "right_leg": [f"leg_right_{i}_joint" for i in range(1, 7)],
        "torso": ["torso_1_joint", "torso_2_joint"],
        "left_arm": [f"arm_left_{i}_joint" for i in range(1, 8)],
        "left_gripper": ["gripper_left_joint"],
        "right_arm": [f"arm_right_{i}_joint" for i in range(1, 8)],
        "right_gripper": ["gripper_right_joint"],
        "head": ["head_1_joint", "head_2_joint"],
    }
    readable = {g: list(j) for g, j in talos.groups.items() if g != "all" and "chain_" not in g}
    assert readable == limbs
    assert list(readable) == list(limbs)  # in the documented order
    # the limbs share no joint and cover every joint but the floating base
    every = [j for joints in limbs.values() for j in joints]
    assert len(every) == len(set(every))
    assert set(talos.joint_names) - set(every) == {"root_joint"}
    assert talos.model.joints[talos.model.getJointId("root_joint")].shortname() == (
        "JointModelFreeFlyer"
    )
    assert talos.groups["chain_leg_left_6_joint"] == talos.groups["left_leg"]  # chains kept


def test_readable_groups_exist_only_where_their_joints_do():
    with pytest.warns(ModelWarning, match="left out"):  # its collision model: see above
        legs = robots.load("talos_legs")  # a floating base and two legs, nothing above
    assert {g for g in legs.groups if "chain_" not in g} == {"all", "left_leg", "right_leg"}
    assert legs.groups["right_leg"] == tuple(f"leg_right_{i}_joint" for i in range(1, 7))
    one_arm = robots.load("talos_arm")  # not in the table: only ``all`` and the chains
    assert all(g == "all" or g.startswith("chain_") for g in one_arm.groups)


def test_available_and_unknown():
    names = robots.available()
    assert names[:2] == ["two_link_arm", "ubot"]
    assert "panda" in names and "talos" in names
    with pytest.raises(UnknownNameError, match="ubot"):
        robots.load("ubot6")
    with pytest.raises(UnknownNameError):
        robots.metadata("panda")


def test_urdf_parses_with_pinocchio_directly():
    for name in robots.PROJECT_ROBOTS:
        model = pin.buildModelFromUrdf(str(robots.HERE / f"{name}.urdf"))
        assert model.nv == robots.load(name).nv


def _raised(robot, refusal: Exception) -> np.ndarray:
    """The home posture with the floating base raised as the simulator's refusal says."""
    q0 = robot.q0.copy()
    q0[2] += float(re.search(r"q0\[2\] \+= ([\d.]+)", str(refusal)).group(1))
    return q0


def test_a_legged_robot_standing_in_the_floor_is_told_how_far_to_raise_it():
    """go1's published posture stands its feet 13.8 mm in the floor: the simulator refuses
    it, saying how far to raise the floating base; raised so, it starts and stands."""
    go1 = robots.load("go1")
    with pytest.raises(InputError, match=r"raise its floating base by 13\.9 mm") as info:
        Simulator(go1, World())
    q0 = _raised(go1, info.value)
    sim = Simulator(go1, World(), q0=q0)
    sim.run(JointTracker(go1), 0.2)
    feet = {c.first if "foot" in c.first else c.second for c in sim.contacts()
            if "foot" in c.first + c.second}  # fmt: skip
    assert len(feet) == 4 and abs(sim.q[2] - q0[2]) < 0.03


def test_a_mesh_whose_triangulated_hull_coal_cannot_store_keeps_polygon_facets():
    """centauro's pelvis mesh (2 484 vertices): coal refuses its triangulated hull (a
    vertex with more than 255 neighbours) — the simulator was a RuntimeError from coal —;
    its hull with polygon facets is the same convex set, and the robot then simulates."""
    centauro = robots.load("centauro")
    with pytest.raises(InputError, match="raise its floating base") as info:
        Simulator(centauro, World())  # built its hulls, then found the wheels in the floor
    sim = Simulator(centauro, World(), q0=_raised(centauro, info.value))
    # unactuated: under the joint tracker some of its torques saturate at every step
    # (measured), a run that would say nothing more about the hulls
    sim.run(lambda t, sensors: np.zeros(centauro.nv), 0.05)
    assert sim.contacts() and np.isfinite(sim.q).all()  # the wheels on the floor


def test_a_joint_that_moves_no_inertia_is_refused_with_its_remedy():
    """example-robot-data's Bravo 7 gripper fingers are massless bodies: M(q) is singular
    and the first step was NaN ("the state diverged"). The simulator names the joints and
    the remedy; with an armature on them it simulates."""
    bravo = robots.load("bravo7_gripper")
    fingers = ("bravo_finger1_joint", "bravo_finger2_joint")
    with pytest.raises(ModelError, match=", ".join(fingers) + r" move\(s\) no mass or inertia"):
        Simulator(bravo, World())
    for joint in fingers:
        bravo.model.armature[bravo.v_indices(joint)] = 1e-4
    sim = Simulator(bravo, World())
    sim.run(JointTracker(bravo), 0.05)
    assert np.isfinite(sim.q).all()

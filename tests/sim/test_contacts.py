"""Frictional contacts: a box resting on the table, an arm driven into an obstacle, obstacles
that appear and are removed, and the contact-force sensors."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

import robots
from cbopt.errors import InputError, SimulationError, UnknownNameError
from cbopt.sim import ContactSettings, JointTracker, Simulator
from cbopt.sim.scripted import WaypointReference
from cbopt.world import Box, Obstacle, Table, World

#: Goal of the two-link arm in the obstacle tests: swinging up from its home posture to
#: horizontal sweeps the lower link through the sphere of ``World.two_link_arm_obstacle``.
ARM_GOAL = np.array([0.0, 0.0])


def _point_jacobian(arm, q, frame, point):
    """World-aligned translational Jacobian (3, nv) of a point fixed on a frame."""
    J = arm.frame_jacobian(q, frame)
    r = point - arm.frame_position(q, frame)
    return J[:3] - np.cross(r, J[3:].T).T


def test_box_rests_on_the_table(ubot):
    world = World.ubot_box_task()
    sim = Simulator(ubot, world)
    z0 = world.box.pose.translation[2]
    traj = sim.run(lambda t, s: ubot.gravity(s.q), 1.0)
    assert np.abs(traj.box_pose[:, 2] - z0).max() < 1e-5  # no measurable sinking
    assert np.abs(traj.box_pose[:, :2] - world.box.pose.translation[:2]).max() < 1e-6
    points = sim.contacts()
    assert len(points) == 4 and {(p.first, p.second) for p in points} == {("table", "box")}
    weight = world.box.mass * 9.81
    assert sum(p.force[2] for p in points) == pytest.approx(weight, rel=1e-3)
    assert all(abs(p.gap) < 1e-5 for p in points)
    assert sim.solver_stats()["converged"]


def test_box_dropped_on_the_table_comes_to_rest(ubot):
    table = Table()
    box = Box(pose=[0.36, 0.0, table.height + 0.08 + 0.03], mass=1.5)
    sim = Simulator(ubot, World(table=table, box=box))
    traj = sim.run(lambda t, s: ubot.gravity(s.q), 0.6)
    z_rest = table.height + 0.08
    assert traj.box_pose[:, 2].min() > z_rest - 1e-3  # it does not go through
    assert traj.box_pose[-1, 2] == pytest.approx(z_rest, abs=1e-5)
    assert np.abs(traj.box_velocity[-1]).max() < 1e-4


def _blocked_arm(arm, world, duration, kp=60.0):
    sim = Simulator(arm, world)
    tracker = JointTracker(arm, kp=kp, reference=ARM_GOAL)
    return sim, sim.run(tracker, duration)


def test_arm_stops_at_the_obstacle_and_the_force_balances_the_torques(arm):
    world = World.two_link_arm_obstacle()
    sim, traj = _blocked_arm(arm, world, 2.0)
    sphere = world.obstacles[0]
    centre, radius = sphere.pose.translation, sphere.dims[0]
    assert np.abs(traj.q[-1] - ARM_GOAL).max() > 0.3  # blocked well short of the goal
    assert np.abs(traj.v[-1]).max() < 1e-3  # and at rest
    (point,) = sim.contacts()
    assert (point.first, point.second) == ("sphere", "lower_link")
    assert point.gap > -5e-3  # penetration < 5 mm
    assert np.linalg.norm(point.position - centre) == pytest.approx(radius, abs=5e-3)
    force = point.force  # what the sphere (first) exerts on the lower link (second)
    assert np.allclose(sim.link_force("lower_link"), force)
    assert force @ point.normal > 0  # it pushes the link away from the sphere
    assert np.linalg.norm(force) > 5.0
    # statics: M a + g(q) = τ + Jᵀ f with a = 0, so τ − g(q) = −Jᵀ f within 5 %
    q = traj.q[-1]
    J = _point_jacobian(arm, q, "lower_link", point.position)
    net = traj.tau[-1] - arm.gravity(q)
    assert np.linalg.norm(net + J.T @ force) <= 0.05 * np.linalg.norm(net)
    # the recorded sensor matches, and nothing touches the upper link
    assert np.allclose(traj.contact_forces["lower_link"][-1], force)
    assert np.array_equal(traj.contact_forces["upper_link"][-1], np.zeros(3))
    # penetration stayed below 5 mm during the whole run
    tip_distance = [_distance_to_link(arm, q, centre) for q in traj.q]
    assert min(tip_distance) > radius - 5e-3


def _distance_to_link(arm, q, point):
    """Distance from ``point`` to the lower link's axis segment (its rod is 6 cm thick)."""
    a = arm.frame_position(q, "lower_link")
    b = arm.frame_position(q, "tip")
    s = np.clip((point - a) @ (b - a) / ((b - a) @ (b - a)), 0.0, 1.0)
    return np.linalg.norm(point - (a + s * (b - a))) - 0.03


def test_removing_the_obstacle_mid_run_lets_the_motion_finish(arm):
    world = World.two_link_arm_obstacle(remove_at=1.0)
    sim, traj = _blocked_arm(arm, world, 3.0)
    k = round(0.99 / sim.dt)
    assert np.abs(traj.q[k] - ARM_GOAL).max() > 0.3  # blocked until the removal
    assert np.abs(traj.q[-1] - ARM_GOAL).max() < 1e-3  # then it gets there
    (removed,) = traj.events_of("obstacle_removed")
    assert removed.t == pytest.approx(1.0) and removed.source == "sphere"
    assert removed.data == {"by": "schedule"}
    present = traj.obstacles_present["sphere"]
    assert present[:k].all() and not present[k + 20 :].any()
    assert np.array_equal(traj.contact_forces["lower_link"][-1], np.zeros(3))


def test_removing_and_adding_obstacles_by_call(arm):
    world = World.two_link_arm_obstacle(appear_at=5.0)
    sim = Simulator(arm, world)
    sim.add_obstacle("sphere")  # now, instead of at t = 5 s
    tracker = JointTracker(arm, kp=60.0, reference=ARM_GOAL)
    sim.run(tracker, 1.0)
    assert np.linalg.norm(sim.link_force("lower_link")) > 1.0
    sim.remove_obstacle("sphere")
    assert sim.obstacles_present == ()
    assert [(e.t, e.kind, e.data["by"]) for e in sim.events if e.source == "sphere"] == [
        (0.0, "obstacle_appeared", "call"), (pytest.approx(1.0), "obstacle_removed", "call"),
    ]  # fmt: skip
    traj = sim.run(tracker, 2.0)
    assert np.abs(sim.q - ARM_GOAL).max() < 1e-3
    assert not traj.obstacles_present["sphere"].any()  # the t = 5 s appearance was cancelled
    # a new obstacle, and the old one back by name (both clear of the raised arm)
    sim.add_obstacle(Obstacle.sphere("far", 0.05, [0.0, 1.0, 0.2]))
    sim.add_obstacle("sphere")
    assert set(sim.obstacles_present) == {"far", "sphere"}
    sim.set_state(arm.q0)  # from home again, the arm meets the sphere again
    sim.run(tracker, 1.0)
    assert np.linalg.norm(sim.link_force("lower_link")) > 1.0
    with pytest.raises(UnknownNameError):
        sim.remove_obstacle("nothing")
    with pytest.raises(InputError, match="already"):
        sim.add_obstacle(Obstacle.sphere("far", 0.05, [0.0, 1.0, 0.2]))


def test_an_obstacle_appearing_inside_the_robot_is_an_error(arm):
    # the sphere appears at t = 0.5 s where the lower link then is
    sim = Simulator(arm, World(floor=None))
    sim.run(lambda t, s: arm.gravity(s.q), 0.5)
    tip = arm.frame_position(sim.q, "tip")
    with pytest.raises(SimulationError, match="inside"):
        sim.add_obstacle(Obstacle.sphere("ball", 0.05, tip))
    assert "ball" not in sim.obstacles_present
    scheduled = World(obstacles=(Obstacle.sphere("ball", 0.05, tip, appear_at=0.3),), floor=None)
    sim = Simulator(arm, scheduled)
    with pytest.raises(SimulationError, match=r"t = 0\.3"):
        sim.run(lambda t, s: arm.gravity(s.q), 1.0)


def test_an_obstacle_appearing_on_schedule_blocks_the_arm(arm):
    world = World.two_link_arm_obstacle(appear_at=0.02)  # appears before the arm gets there
    _, traj = _blocked_arm(arm, world, 1.5)
    (appeared,) = traj.events_of("obstacle_appeared")
    assert appeared.t == pytest.approx(0.02)
    assert not traj.obstacles_present["sphere"][0] and traj.obstacles_present["sphere"][-1]
    assert np.abs(traj.q[-1] - ARM_GOAL).max() > 0.3


def test_contact_settings_are_validated():
    with pytest.raises(InputError, match="baumgarte"):
        ContactSettings(baumgarte=0.0)
    with pytest.raises(InputError, match="max_patch_points"):
        ContactSettings(max_patch_points=0)
    with pytest.raises(InputError, match="margin"):
        ContactSettings(margin=-1.0)


@pytest.mark.parametrize(("mu", "slides"), [(0.4, False), (0.2, True)])
def test_box_on_a_ramp_sticks_or_slides_as_coulomb_says(arm, mu, slides):
    """On a ramp of angle θ a box sticks when μ > tan θ, else slides down with
    a = g (sin θ − μ cos θ)."""
    theta = 0.3  # tan θ = 0.309
    R = pin.utils.rotate("y", -theta)
    ramp_pose = pin.SE3(R, np.array([-1.0, 1.0, 0.5]))
    ramp = Obstacle.box("ramp", (1.0, 0.5, 0.1), ramp_pose, friction=mu)
    box_pose = pin.SE3(R, ramp_pose.translation + R[:, 2] * 0.1)  # resting on the ramp
    box = Box(size=(0.1, 0.1, 0.1), mass=1.0, pose=box_pose, friction=mu)
    sim = Simulator(arm, World(box=box, obstacles=(ramp,), floor=None))
    traj = sim.run(lambda t, s: arm.gravity(s.q), 1.0)
    speed = np.linalg.norm(traj.box_velocity[:, :3], axis=1)
    if slides:
        acceleration = (speed[-1] - speed[499]) / (traj.t[-1] - traj.t[499])
        expected = 9.81 * (np.sin(theta) - mu * np.cos(theta))
        assert acceleration == pytest.approx(expected, rel=0.03)
        down = traj.box_pose[-1, :3] - traj.box_pose[0, :3]
        assert down[2] < -0.1 and down @ R[:, 2] == pytest.approx(0.0, abs=1e-3)  # on the ramp
        assert not sim.solver_stats()["box_asleep"]
    else:
        assert np.abs(traj.box_pose[-1, :3] - traj.box_pose[0, :3]).max() < 1e-4
        assert sim.solver_stats()["box_asleep"]  # at rest: put to sleep
        weight = sum(p.force for p in sim.contacts())  # still reported while asleep
        assert np.allclose(weight, [0.0, 0.0, 9.81], atol=1e-3)


def test_a_sleeping_box_wakes_when_disturbed(ubot):
    world = World.ubot_box_task()
    sim = Simulator(ubot, world)
    sim.run(lambda t, s: ubot.gravity(s.q), 0.3)
    assert sim.solver_stats()["box_asleep"]
    sim.set_state(sim.q, box_velocity=[0.0, 0.0, 0.0, 0.0, 0.0, 0.5])  # a spin wakes it
    assert not sim.solver_stats()["box_asleep"]
    sim.run(lambda t, s: ubot.gravity(s.q), 0.5)  # friction stops it, it sleeps again
    assert sim.solver_stats()["box_asleep"]
    never = Simulator(ubot, world, contact=ContactSettings(sleep=False))
    never.run(lambda t, s: ubot.gravity(s.q), 0.3)
    assert not never.solver_stats()["box_asleep"]


def test_a_mesh_robot_pressing_on_a_sphere(panda):
    """The Panda's links are meshes (coal BVH): its hand comes to rest on a ball, pressing
    on it, and the contact forces balance the torques (τ − g(q) = −Σ Jᵀ f)."""
    target = panda.q0.copy()
    target[1] += 0.9  # lean forward and down, onto the ball
    target[3] += 0.3
    world = World(obstacles=(Obstacle.sphere("ball", 0.08, [0.52, 0.0, 0.26]),))
    sim = Simulator(panda, world)
    reference = WaypointReference(panda, [0.0, 1.0], [panda.q0, target])
    traj = sim.run(JointTracker(panda, kp=400.0, reference=reference), 1.5)
    assert np.abs(traj.v[-1]).max() < 1e-3 and np.abs(traj.q[-1] - target).max() > 0.05
    points = sim.contacts()
    pressing = [p for p in points if np.linalg.norm(p.force) > 0.1]
    assert pressing and all(p.first == "ball" for p in pressing)
    assert min(p.gap for p in points) > -2e-3
    for p in pressing:  # the ball pushes each link away from itself
        assert p.force @ p.normal > 0
        assert p.force @ (p.position - world.obstacles[0].pose.translation) > 0
    q = traj.q[-1]
    generalised = sum(_point_jacobian(panda, q, p.second, p.position).T @ p.force for p in pressing)
    net = traj.tau[-1] - panda.gravity(q)
    assert np.linalg.norm(net + generalised) <= 0.05 * np.linalg.norm(net)


def test_a_fast_box_does_not_tunnel_through_the_table(ubot):
    """Thrown down at 40 m/s (4 cm per step, the table top is 3 cm thick) the box is caught:
    the speculative margin widens with the speed bound."""
    table = Table(height=0.2, position=(0.36, 0.0))
    box = Box(pose=[0.36, 0.0, table.height + 0.08 + 0.1055])  # lands between two steps
    sim = Simulator(ubot, World(table=table, box=box))
    sim.set_state(ubot.q0, box_velocity=[0.0, 0.0, -40.0, 0.0, 0.0, 0.0])
    traj = sim.run(lambda t, s: ubot.gravity(s.q), 0.3)
    z_rest = table.height + 0.08
    assert traj.box_pose[:, 2].min() > z_rest - 0.01
    assert traj.box_pose[-1, 2] == pytest.approx(z_rest, abs=1e-4)
    assert sim._dyn.scene.margin == ContactSettings().margin  # back to normal once still


def test_a_limp_quadruped_falls_without_gaining_energy():
    """Solo-12 (mesh links, floating base) dropped limp: it collapses on the floor; contact
    never adds energy (passive), nothing diverges."""
    solo = robots.load("solo12")
    q0 = solo.q0.copy()
    q0[2] = 0.4
    sim = Simulator(solo, World(), q0=q0)
    traj = sim.run(lambda t, s: np.zeros(solo.nv), 0.6)
    m, d = solo.model, solo.model.createData()
    energy = [pin.computeKineticEnergy(m, d, q, v) + pin.computePotentialEnergy(m, d, q)
              for q, v in zip(traj.q, traj.v, strict=True)]  # fmt: skip
    assert max(energy) <= energy[0] * (1 + 1e-6)
    assert traj.q[-1, 2] < 0.1 and min(p.gap for p in sim.contacts()) > -5e-3
    touching = {p.second for p in sim.contacts() if p.first == "floor" and p.force[2] > 0.1}
    assert touching  # it lies on the floor


def test_small_boxes_resting_on_a_table_give_finite_contacts(arm):
    """A box resting exactly on a face (zero penetration): coal's GJK, started from the
    guess cached at the previous call, gives a NaN contact on every other call (6 of 72 of
    such worlds failed within 0.3 s); the simulator recomputes those contacts afresh and
    every box rests, at its height."""
    gravity = arm.inverse_dynamics(arm.q0, np.zeros(arm.nv), np.zeros(arm.nv))
    for size, mu, x in ((0.04, 0.3, 0.45), (0.05, 0.5, 0.5), (0.06, 1.0, 0.55), (0.08, 0.5, 0.5)):
        table = Table(height=0.15, size=(0.4, 0.6), position=(0.55, 0.0), friction=mu)
        box = Box.on(table, (x, 0.0), size=(size,) * 3, mass=0.2, friction=mu)
        sim = Simulator(arm, World(table=table, box=box))
        for _ in range(300):
            sim.step(gravity)
        assert abs(sim.box_pose.translation[2] - (0.15 + size / 2)) < 1e-4
        assert all(np.isfinite(c.position).all() for c in sim.contacts())


def test_a_stock_robot_with_a_box_in_the_world(panda):
    """appendModel orders the combined model's frames by joint (the Panda's TCP frame moves
    before its fingers): the links are named from the combined model's frames."""
    table = Table(height=0.15, size=(0.4, 0.6), position=(0.55, 0.0))
    box = Box.on(table, (0.5, 0.0), size=(0.05,) * 3, mass=0.2)
    sim = Simulator(panda, World(table=table, box=box))
    assert {"panda_leftfinger", "panda_rightfinger", "panda_hand"} <= set(sim.link_names)
    assert "panda_hand_tcp" not in sim.link_names

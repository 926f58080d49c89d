"""The uBot box task by scripted joint references: squeeze a 1.5 kg box, lift it 0.15 m, put
it back and let go — and with too little squeeze force the box slips and stays down."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

from cbopt.errors import InputError
from cbopt.sim import Simulator
from cbopt.sim.scripted import box_task_script
from cbopt.world import World

HANDS = (("left_hand", 1.0), ("right_hand", -1.0))  # and the side (±y face) each presses on


def _slip(ubot, traj, k0, k1, radius=0.04):
    """Sliding distance (m) at each hand's contact over samples k0..k1: the integral of
    the tangential velocity of the box relative to the hand at the contact point."""
    out = {}
    dt = traj.t[1] - traj.t[0]
    for hand, side in HANDS:
        total = 0.0
        for k in range(k0, k1):
            q, v = traj.q[k], traj.v[k]
            centre = ubot.frame_position(q, hand)
            twist = ubot.frame_velocity(q, v, hand)
            box = pin.XYZQUATToSE3(traj.box_pose[k])
            normal = side * box.rotation[:, 1]
            point = centre - radius * normal
            v_hand = twist[:3] + np.cross(twist[3:], point - centre)
            v_box = traj.box_velocity[k, :3] + np.cross(traj.box_velocity[k, 3:],
                                                        point - box.translation)  # fmt: skip
            relative = v_box - v_hand
            total += np.linalg.norm(relative - normal * (relative @ normal)) * dt
        out[hand] = total
    return out


@pytest.fixture(scope="module")
def world():
    return World.ubot_box_task()


def _run(ubot, world, squeeze_force):
    script = box_task_script(ubot, world, squeeze_force=squeeze_force)
    sim = Simulator(ubot, world)
    tracker = script.tracker(ubot)
    asleep = []

    def controller(t, sensors):
        asleep.append(sim.solver_stats()["box_asleep"])
        return tracker(t, sensors)

    traj = sim.run(controller, script.reference.duration + 0.3)
    return script, sim, traj, np.array(asleep)


def test_the_layout_is_reachable_and_clear(ubot, world):
    script = box_task_script(ubot, world)
    box = world.box.pose.translation
    for name in ("pregrasp", "contact"):
        q = script.postures[name]
        for hand, side in HANDS:
            p = ubot.frame_position(q, hand)
            gap = 0.03 if name == "pregrasp" else 0.0
            grip = box + [0.0, side * (0.08 + 0.04 + gap), 0.0]  # through the centre
            assert np.allclose(p, grip, atol=1e-5)
        assert np.all(q >= ubot.lower) and np.all(q <= ubot.upper)
    # every waypoint posture is free of the table (the simulator checks on placing)
    sim = Simulator(ubot, world)
    for name in ("pregrasp", "contact"):
        sim.set_state(script.postures[name])
    raised = script.postures["lift"]
    assert ubot.frame_position(raised, "left_hand")[2] > box[2] + 0.14
    with pytest.raises(InputError, match="box"):
        box_task_script(ubot, World())


def test_squeeze_lift_put_back_release(ubot, world):
    script, sim, traj, asleep = _run(ubot, world, 25.0)
    phases, dt = script.phases, sim.dt
    k_squeeze, k_lift, k_place = (round(phases[p] / dt) for p in ("squeeze", "lift", "place"))
    # the box slept on the table until the hands came near, and sleeps again at the end
    assert asleep[: round(0.3 / dt)].any() and not asleep[k_squeeze:k_place].any()
    assert asleep[-1]
    z0 = world.box.pose.translation[2]
    # squeezing: both hands press ≈ 25 N on the box's faces
    for hand, side in HANDS:
        f = traj.contact_forces[hand][k_squeeze]
        assert f[1] * side == pytest.approx(25.0, rel=0.2)
    # lifted: the box rose with the hands, by about 0.15 m, without slipping
    rise_box = traj.box_pose[k_lift, 2] - traj.box_pose[k_squeeze, 2]
    hand_z = [[ubot.frame_position(traj.q[k], h)[2] for h, _ in HANDS] for k in (k_squeeze, k_lift)]
    rise_hands = np.mean(np.subtract(hand_z[1], hand_z[0]))
    assert rise_box > 0.13 and abs(rise_box - rise_hands) < 0.02
    slip = _slip(ubot, traj, k_squeeze, k_place)
    assert max(slip.values()) < 0.01, slip
    # held up: the hands carry the weight
    lift_force = sum(traj.contact_forces[h][k_lift, 2] for h, _ in HANDS)
    assert -lift_force == pytest.approx(world.box.mass * 9.81, rel=0.05)
    # the soft-finger grip turns the box with the hands (tests/sim/test_torsion.py): it
    # tilts while carried and is put back flat
    tilt = [np.linalg.norm(pin.log3(pin.XYZQUATToSE3(p).rotation)) for p in traj.box_pose]
    assert max(tilt) < np.radians(45) and tilt[-1] < np.radians(0.5)
    # put back, released: it rests on the table again, nothing touches it
    assert traj.box_pose[-1, 2] == pytest.approx(z0, abs=1e-4)
    assert np.abs(traj.box_velocity[-1]).max() < 1e-3
    assert np.linalg.norm(traj.box_pose[-1, :2] - world.box.pose.translation[:2]) < 0.02
    for hand, _ in HANDS:
        assert np.array_equal(traj.contact_forces[hand][-1], np.zeros(3))
    box_points = [p for p in sim.contacts() if "box" in (p.first, p.second)]
    assert {(p.first, p.second) for p in box_points} == {("table", "box")}


def test_too_little_squeeze_and_the_box_slips_and_stays_down(ubot, world):
    # the hold needs 2 μ f ≥ m g: f ≥ 1.5 · 9.81 / 1.6 ≈ 9.2 N per hand
    script, sim, traj, _ = _run(ubot, world, 3.0)
    phases, dt = script.phases, sim.dt
    k_squeeze, k_lift = (round(phases[p] / dt) for p in ("squeeze", "lift"))
    z0 = world.box.pose.translation[2]
    assert np.abs(traj.box_pose[:, 2] - z0).max() < 0.01  # it never left the table
    hands_rise = ubot.frame_position(traj.q[k_lift], "left_hand")[2] - z0
    assert hands_rise > 0.12  # while the hands went up
    assert min(_slip(ubot, traj, k_squeeze, k_lift).values()) > 0.1


def test_the_post_blocks_the_left_arm_only(ubot):
    world = World.ubot_box_task(obstacle=True)
    script = box_task_script(ubot, world)
    sim = Simulator(ubot, world)
    traj = sim.run(script.tracker(ubot), script.phases["pregrasp"] + 0.2)
    wanted = script.postures["pregrasp"]
    left = ubot.frame_position(traj.q[-1], "left_hand")
    right = ubot.frame_position(traj.q[-1], "right_hand")
    assert np.linalg.norm(right - ubot.frame_position(wanted, "right_hand")) < 2e-3
    assert np.linalg.norm(left - ubot.frame_position(wanted, "left_hand")) > 0.02  # held off
    push = traj.contact_forces["left_hand"][-1]
    assert push[1] > 5.0  # the post pushes the hand back out (+y)
    assert {(p.first, p.second) for p in sim.contacts()} >= {("left_post", "left_hand")}
    assert np.allclose(sim.box_pose.translation, world.box.pose.translation, atol=1e-6)

"""Simulator.run(..., until=…) ends a run early, recording exactly the steps taken."""

from __future__ import annotations

import numpy as np

from cbopt.sim import JointTracker, Simulator


def test_run_stops_after_the_first_step_at_which_until_holds(arm):
    sim = Simulator(arm, dt=1e-3)
    tracker = JointTracker(arm)
    calls = []

    def until() -> bool:
        calls.append(sim.t)
        return sim.t >= 0.0505

    trajectory = sim.run(tracker, 1.0, until=until)
    assert trajectory.n_steps == 51  # the step that reached t = 0.051 s is the last one
    assert np.isclose(sim.t, 0.051)
    assert len(calls) == 51
    assert np.isclose(trajectory.t[-1], 0.050)


def test_run_without_until_takes_the_whole_duration(arm):
    sim = Simulator(arm, dt=1e-3)
    assert sim.run(JointTracker(arm), 0.02).n_steps == 20


def test_snapshot_and_restore_come_back_to_a_situation(ubot):
    from cbopt.sim import JointTracker, Simulator
    from cbopt.world import World

    world = World.ubot_box_task(obstacle=True, obstacle_remove_at=0.05)
    sim = Simulator(ubot, world, dt=1e-3)
    tracker = JointTracker(ubot, joints="arms")
    q_ref = ubot.q0
    q_ref[ubot.q_indices("left_shoulder_pitch")] += 0.3
    tracker.set_reference(q_ref[ubot.q_indices("arms")])
    sim.run(tracker, 0.02)
    snap = sim.snapshot()
    first = sim.run(tracker, 0.06)
    assert "left_post" not in sim.obstacles_present  # removed by the schedule at 0.05 s
    sim.restore(snap)
    assert np.isclose(sim.t, 0.02) and "left_post" in sim.obstacles_present
    again = sim.run(tracker, 0.06)
    assert np.allclose(again.t, first.t)
    assert np.allclose(again.q, first.q, atol=1e-9)  # free motion: no contact warm start
    assert np.allclose(again.box_pose, first.box_pose, atol=1e-6)
    import pytest

    from cbopt.errors import InputError

    with pytest.raises(InputError, match="snapshot"):
        Simulator(ubot).restore(snap)


def test_a_restored_snapshot_reads_the_contact_forces_it_was_taken_with(arm):
    """A controller resumed from a snapshot must see the situation it was saved in: the
    arm pressed against the sphere reads the same contact force after restore() as before
    (not the zeros of a cleared contact set), and the first step goes on from there."""
    from cbopt.world import World

    sim = Simulator(arm, World.two_link_arm_obstacle(), dt=1e-3)
    tracker = JointTracker(arm)
    tracker.set_reference(np.array([-0.6, 0.6]))  # the lower link is blocked by the sphere
    sim.run(tracker, 0.8)
    pressed = np.array(sim.sensors().contact_forces["lower_link"])
    assert np.linalg.norm(pressed) > 10.0
    snap = sim.snapshot()
    sim.run(tracker, 0.05)
    sim.restore(snap)
    assert np.array_equal(sim.sensors().contact_forces["lower_link"], pressed)
    sim.run(tracker, 0.01)
    assert np.linalg.norm(sim.sensors().contact_forces["lower_link"]) > 10.0
    fresh = Simulator(arm, World.two_link_arm_obstacle(), dt=1e-3)
    fresh.restore(fresh.snapshot())
    assert not np.any(fresh.sensors().contact_forces["lower_link"])

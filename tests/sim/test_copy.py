"""Simulator.copy(): an independent simulator in the same state that shares the model and
collision geometry, for many short runs from one situation."""

from __future__ import annotations

import numpy as np

from cbopt.sim import JointTracker, Simulator
from cbopt.sim.scripted import box_task_script
from cbopt.world import World


def test_a_copy_goes_on_as_the_original_restored_and_is_independent(ubot):
    world = World.ubot_box_task(obstacle=True, obstacle_remove_at=0.7)
    script = box_task_script(ubot, world, move_time=0.3, squeeze_time=0.2, hold_time=0.05)
    sim = Simulator(ubot, world)
    sim.run(script.tracker(ubot), script.phases["squeeze"])  # the hands press on the box
    assert len(sim.contacts()) >= 2
    snap = sim.snapshot()
    twin = sim.copy()
    assert twin.full_model is sim.full_model  # shared, not rebuilt
    assert twin.t == sim.t and np.array_equal(twin.q, sim.q)
    assert twin.obstacles_present == sim.obstacles_present == ("left_post",)
    assert twin.events == []
    copied = twin.run(script.tracker(ubot), 0.2)  # past the scheduled removal
    assert twin.obstacles_present == ()
    # the original did not move
    assert np.array_equal(sim.q, snap.q[: ubot.nq]) and sim.obstacles_present == ("left_post",)
    # two copies of one state run alike, bit for bit (each with fresh solver and collision
    # caches); the original restored goes on alike to the solvers' tolerances (its coal
    # GJK and ADMM workspaces keep their last guesses)
    again = sim.copy().run(script.tracker(ubot), 0.2)
    sim.restore(snap)
    original = sim.run(script.tracker(ubot), 0.2)
    for name in ("q", "v", "tau", "box_pose"):
        np.testing.assert_array_equal(getattr(copied, name), getattr(again, name))
    np.testing.assert_allclose(copied.q, original.q, atol=1e-5)
    np.testing.assert_allclose(copied.box_pose, original.box_pose, atol=1e-5)
    for link in sim.link_names:
        np.testing.assert_array_equal(copied.contact_force(link), again.contact_force(link))
    assert copied.events == again.events
    assert "obstacle_removed" in [e.kind for e in copied.events]
    assert "obstacle_removed" in [e.kind for e in original.events]


def test_a_copy_keeps_the_settings_and_the_noise_stream(ubot):
    from cbopt.sim import ContactSettings, SensorNoise

    point = ContactSettings(torsional_friction=0.0)
    sim = Simulator(ubot, World.ubot_box_task(), seed=3, noise=SensorNoise(q_std=1e-3),
                    contact=point, effort_limits=False)  # fmt: skip
    sim.run(JointTracker(ubot), 0.01)
    twin = sim.copy()
    assert twin.contact_settings is sim.contact_settings and twin.noise is sim.noise
    np.testing.assert_array_equal(twin.sensors().q, sim.sensors().q)  # same generator state
    twin.step(np.full(ubot.nv, 1e3))  # no effort limits: nothing saturates
    assert twin.events == [] and not hasattr(twin, "last_run")

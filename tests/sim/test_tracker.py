"""JointTracker: computed-torque tracking, saturation reported, subsets of joints, waypoint
references."""

from __future__ import annotations

import numpy as np
import pytest

from cbopt.errors import InputError, ShapeError, SolverError, UnknownNameError
from cbopt.sim import JointTracker, Sensors, Simulator
from cbopt.sim.scripted import WaypointReference, solve_positions
from cbopt.world import World


def test_tracks_a_minimum_jerk_reference(arm):
    reference = WaypointReference(arm, [0.0, 0.8, 1.2], [arm.q0, [0.4, -0.3], [0.4, -0.3]])
    tracker = JointTracker(arm, reference=reference)
    traj = Simulator(arm, World(floor=None)).run(tracker, 1.2)
    wanted = np.array([reference(t)[0] for t in traj.t])
    error = np.abs(traj.q - wanted).max()
    assert error < 2e-3  # the model is exact: only the discretisation error remains
    assert np.abs(traj.q[-1] - [0.4, -0.3]).max() < 1e-3
    assert not traj.saturated.any() and traj.events == ()


def test_waypoint_reference_is_smooth_and_rests_at_the_waypoints(arm):
    reference = WaypointReference(arm, [0.0, 1.0, 3.0], [[0.0, 0.0], [1.0, -1.0], [0.5, 0.5]])
    for t, q in (
        (-1.0, [0, 0]),
        (0.0, [0, 0]),
        (1.0, [1, -1]),
        (3.0, [0.5, 0.5]),
        (9.0, [0.5, 0.5]),
    ):
        q_r, v_r, _ = reference(t)
        assert np.allclose(q_r, q) and np.allclose(v_r, 0.0)
    t = np.linspace(0.0, 3.0, 3001)
    q = np.array([reference(x)[0] for x in t])
    v = np.array([reference(x)[1] for x in t])
    a = np.array([reference(x)[2] for x in t])
    # away from the waypoints (where the jerk jumps and np.gradient's differences smear it)
    inner = np.min(np.abs(t[:, None] - reference.times[None, :]), axis=1) > 2e-3
    assert np.allclose(np.gradient(q, t, axis=0)[inner], v[inner], atol=1e-5)
    assert np.allclose(np.gradient(v, t, axis=0)[inner], a[inner], atol=1e-3)
    assert np.abs(v[1500]).max() > 0  # moving between the waypoints
    with pytest.raises(InputError, match="two waypoints"):
        WaypointReference(arm, [0.0], [[0.0, 0.0]])
    with pytest.raises(InputError, match="increasing"):
        WaypointReference(arm, [0.0, 0.0], [[0.0, 0.0]] * 2)
    with pytest.raises(ShapeError):
        WaypointReference(arm, [0.0, 1.0], [[0.0, 0.0, 0.0]] * 2)


def test_saturation_is_reported_and_respected(arm):
    """The tracker commands the law's torque; the simulator's actuators clip it — the one
    place torques are limited — and the record says where: ``saturated`` is true exactly
    where the applied torque is at its limit, and the events mark each start and end."""
    tracker = JointTracker(arm, kp=400.0, reference=[1.0, -1.0])
    traj = Simulator(arm, World(floor=None)).run(tracker, 1.5)
    limit = arm.effort_limit
    assert np.all(np.abs(traj.tau) <= limit + 1e-12)
    at_limit = np.isclose(np.abs(traj.tau), limit, rtol=0, atol=1e-12)
    np.testing.assert_array_equal(traj.saturated, at_limit)
    assert traj.saturated[0].all() and not traj.saturated[-1].any()
    kinds = [(e.kind, e.source) for e in traj.events]
    assert ("saturation", "actuators") in kinds and ("saturation_end", "actuators") in kinds
    first = traj.events_of("saturation")[0]
    assert first.t == 0.0 and first.data["joints"] == ["elbow", "shoulder"]
    assert np.abs(traj.q[-1] - [1.0, -1.0]).max() < 1e-3  # still gets there, more slowly
    info = tracker.last
    assert np.abs(info.tau).max() < limit.max() and info.t == traj.t[-1]
    # without limits the same law commands more than the actuators could give
    free = Simulator(arm, World(floor=None), effort_limits=False).run(
        JointTracker(arm, kp=400.0, reference=[1.0, -1.0]), 0.01
    )
    assert (np.abs(free.tau[0]) > limit).all() and not free.saturated.any() and not free.events


def test_simulator_actuators_saturate_too(arm):
    """The simulator clips torques beyond the effort limits and says so."""
    sim = Simulator(arm, World(floor=None))
    traj = sim.run(lambda t, s: np.array([100.0, 0.0]), 0.01)
    assert np.allclose(traj.tau[:, 0], arm.effort_limit[0])
    assert traj.saturated[:, 0].all() and not traj.saturated[:, 1].any()
    (event,) = traj.events
    assert (event.kind, event.source, event.data) == ("saturation", "actuators",
                                                      {"joints": ["shoulder"]})  # fmt: skip


def test_subset_of_joints_others_held(ubot):
    hold = ubot.q0
    goal = np.array([0.3, 0.25, 0.45])
    target = solve_positions(ubot, {"left_hand": goal}, hold, joints="left_arm")
    reference = WaypointReference(ubot, [0.0, 0.8], [hold, target], joints="left_arm")
    tracker = JointTracker(ubot, joints="left_arm", reference=reference)
    assert tracker.n_dof == 4
    traj = Simulator(ubot).run(tracker, 1.0)
    left = ubot.q_indices("left_arm")
    others = np.setdiff1d(np.arange(ubot.nq), left)
    assert np.abs(traj.q[-1, left] - target[left]).max() < 1e-4
    assert np.abs(traj.q[:, others] - hold[others]).max() < 1e-4  # held, despite the coupling
    assert np.linalg.norm(ubot.frame_position(traj.q[-1], "left_hand") - goal) < 1e-4


def test_reference_setters_and_bad_input(arm):
    tracker = JointTracker(arm, kp=[100.0, 50.0])
    assert np.allclose(tracker.kd, 2 * np.sqrt([100.0, 50.0]))
    sensors = Sensors(0.0, arm.q0, np.zeros(2), {}, None, None)
    tau = tracker(0.0, sensors)  # holding the home posture: gravity compensation
    assert np.allclose(tau, arm.gravity(arm.q0))
    tracker.set_reference([0.1, 0.2], v_ref=[1.0, 0.0], a_ref=[0.0, 2.0])
    q_r, v_r, a_r = tracker.reference(0.0)
    assert np.allclose(q_r, [0.1, 0.2]) and np.allclose(v_r, [1, 0]) and np.allclose(a_r, [0, 2])
    tracker.set_reference(lambda t: ([t, 0.0], [1.0, 0.0], [0.0, 0.0]))
    assert np.allclose(tracker.reference(0.5)[0], [0.5, 0.0])
    with pytest.raises(ShapeError):
        tracker.set_reference([0.1, 0.2, 0.3])
    with pytest.raises(InputError, match="reference function"):
        tracker.set_reference(lambda t: None, v_ref=[0.0, 0.0])
    with pytest.raises(InputError, match="kp"):
        JointTracker(arm, kp=-1.0)
    with pytest.raises(ShapeError):
        JointTracker(arm, kp=[1.0, 2.0, 3.0])
    with pytest.raises(UnknownNameError):
        JointTracker(arm, joints="wrist")
    with pytest.raises(ShapeError):
        tracker(0.0, Sensors(0.0, np.zeros(3), np.zeros(2), {}, None, None))


def test_solve_positions_reports_unreachable_targets(ubot):
    with pytest.raises(SolverError, match="out of reach"):
        solve_positions(ubot, {"left_hand": [1.5, 0.0, 0.5]}, ubot.q0, joints="left_arm",
                        max_iterations=50)  # fmt: skip

"""Frame pose tracking: the error's rate ``J v + ∂e/∂t`` is the rate of the error along a
moving robot and a moving reference; a tracker with the reference's velocity fed forward
follows it; bad references are named."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

from cbopt import cb
from cbopt.errors import InputError

FRAME = "panda_hand"
OMEGA = np.array([0.4, -0.3, 0.9])  # rad/s, the reference's turn
VELOCITY = np.array([0.05, -0.1, 0.08])  # m/s


def references(panda):
    place = panda.frame_placement(panda.q0, FRAME)
    R0 = place.rotation @ pin.exp3(np.array([0.2, 0.1, -0.3]))

    def position(t):
        return place.translation + VELOCITY * t, VELOCITY, np.zeros(3)

    def orientation(t):
        return pin.exp3(OMEGA * t) @ R0, OMEGA, np.zeros(3)

    return position, orientation


@pytest.mark.parametrize("kind", ["position", "orientation", "world", "axes"])
def test_the_error_rate_includes_the_references_motion(panda, kind):
    position, orientation = references(panda)
    tracker = {
        "position": lambda: cb.FramePositionTracking(panda, FRAME, position, "arm"),
        "orientation": lambda: cb.FrameOrientationTracking(panda, FRAME, orientation, "arm"),
        "world": lambda: cb.FrameOrientationTracking(panda, FRAME, orientation, "arm",
                                                     expressed_in="world"),
        "axes": lambda: cb.FrameOrientationTracking(panda, FRAME, orientation, "arm", axes="xz",
                                                    expressed_in="world"),
    }[kind]()  # fmt: skip
    rng = np.random.default_rng(3)
    q = panda.random_configuration(rng, margin=0.01)
    v = rng.normal(size=panda.nv) * panda.v_indices("arm").size ** -0.5
    v[panda.v_indices("gripper")] = 0.0
    t0, h = 0.7, 1e-6

    def error(t):
        return tracker.error(cb.SensorSnapshot.at(panda, panda.integrate(q, v * (t - t0)), t=t))

    rows = tracker.velocity_task(cb.SensorSnapshot.at(panda, q, v, t=t0))
    predicted = rows.A @ v + rows.error_rate_offset
    np.testing.assert_allclose(predicted, (error(t0 + h) - error(t0 - h)) / (2 * h), atol=1e-6)


def test_a_tracker_follows_a_moving_pose(panda):
    """Velocity-level HQP steps at 2 ms: the hand follows the turning, moving target
    with a lag that settles far below a fixed target's."""
    position, orientation = references(panda)
    tracking = (
        cb.FramePositionTracking(panda, FRAME, position, "arm", gain=20.0),
        cb.FrameOrientationTracking(panda, FRAME, orientation, "arm", gain=20.0),
    )
    program = cb.stack(tracking, cb.Posture(panda, tau="arm"))
    hqp = cb.HierarchicalQP(panda)
    dt, q = 2e-3, panda.q0.copy()
    start = panda.frame_placement(q, FRAME)
    p_ref, R_ref = position(0.0)[0], orientation(0.0)[0]
    q = panda.integrate(q, np.zeros(panda.nv))
    errors = []
    for k in range(400):
        state = cb.SensorSnapshot.at(panda, q, t=k * dt)
        v = hqp.solve(state, program, dt)
        q = panda.integrate(q, v * dt)
        here = panda.frame_placement(q, FRAME)
        p_ref, R_ref = position((k + 1) * dt)[0], orientation((k + 1) * dt)[0]
        errors.append((np.linalg.norm(here.translation - p_ref),
                       np.linalg.norm(pin.log3(R_ref.T @ here.rotation))))  # fmt: skip
    errors = np.array(errors)
    assert start.translation[0] != pytest.approx(p_ref[0], abs=1e-2)  # it moved
    assert errors[-100:, 0].max() < 1e-4 and errors[-100:, 1].max() < 1e-3
    assert hqp.status(tracking[0]).name != "CONVERGED"  # a moving reference never is


def test_bad_references_are_named(panda):
    with pytest.raises(InputError, match="callable of time"):
        cb.FramePositionTracking(panda, FRAME, [0.3, 0.0, 0.5], "arm")
    tracker = cb.FramePositionTracking(panda, FRAME, None, "arm")
    assert not tracker.has_reference()
    with pytest.raises(InputError, match="no reference"):
        tracker.error(panda.q0)
    tracker.reference = lambda t: (np.zeros(3), np.zeros(3))
    with pytest.raises(InputError, match="three values"):
        tracker.error(panda.q0)
    tracker.reference = lambda t: (np.zeros(2), np.zeros(3), np.zeros(3))
    with pytest.raises(InputError, match="reference p"):
        tracker.error(panda.q0)
    turner = cb.FrameOrientationTracking(panda, FRAME, lambda t: (2 * np.eye(3), OMEGA, OMEGA),
                                         "arm")  # fmt: skip
    with pytest.raises(InputError, match="rotation matrix"):
        turner.error(panda.q0)

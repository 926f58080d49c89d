"""Phase stopping in the simulator: the DMP reference reads the measured joints every tick
and its phase waits for an arm that cannot follow."""

from __future__ import annotations

import numpy as np
import pytest

from cbopt.dmp import DMP, PhaseStopping
from cbopt.errors import InputError
from cbopt.execution import DMPReference, follow
from cbopt.sim import Simulator

#: α_px (1/rad²): the tracker's own lag (one tick, ≤ 1.9e-3 rad here) slows the phase by
#: 1.4 %; an error of 0.1 rad by 100×.
GAIN = 1e4


@pytest.fixture(scope="module")
def swing(arm):
    t = np.linspace(0.0, 1.0, 601)
    return DMP(2).fit(t, arm.q0 + np.outer(10 * t**3 - 15 * t**4 + 6 * t**5, [0.8, -0.6]))


def test_a_followed_movement_is_barely_slowed(arm, swing):
    reference = DMPReference(swing.start(coupling=PhaseStopping(GAIN)), 1e-3,
                             measured=lambda sensors: sensors.q)  # fmt: skip
    run = follow(Simulator(arm), reference, joints="arm", max_duration=3.0)
    assert run.finished and run.trajectory.duration <= 1.05 * swing.tau


def test_the_phase_waits_for_a_held_arm(arm, swing):
    """The arm's measurement frozen at 0.4 s (held there): over the next 1.6 s the movement
    advances less than 0.06 s of its own clock, and never reaches its end."""
    held: dict[str, np.ndarray] = {}

    def measured(sensors):
        if sensors.t < 0.4:
            return sensors.q
        return held.setdefault("q", sensors.q.copy())

    reference = DMPReference(swing.start(coupling=PhaseStopping(GAIN)), 1e-3, measured=measured)
    run = follow(Simulator(arm), reference, joints="arm", max_duration=2.0)
    assert not run.finished
    assert 0.4 <= reference.run.movement_time < 0.46


def test_measured_must_be_callable(swing):
    with pytest.raises(InputError, match="callable of the sensors"):
        DMPReference(swing.start(), 1e-3, measured=[0.0, 0.0])

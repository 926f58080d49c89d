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

"""A monitored DMP in the simulator: the two-link arm swings up through the sphere of
``World.two_link_arm_obstacle``; the monitor sees it blocked, the phase reversal backs it
off and the retries run out."""

from __future__ import annotations

import numpy as np
import pytest

from cbopt.dmp import DMP, ErrorMonitor, ForceBound, PhaseReversal, Supervisor
from cbopt.errors import InputError
from cbopt.execution import run_supervised
from cbopt.sim import Simulator
from cbopt.world import World

K, EPS, HOLD, RETRIES, DT = 50, 0.02, 0.4, 2, 1e-3


@pytest.fixture(scope="module")
def swing(arm):
    """A DMP of a minimum-jerk swing from the home posture to horizontal (1.5 s)."""
    t = np.linspace(0.0, 1.5, 301)
    r = t / 1.5
    x = arm.q0 + np.outer(10 * r**3 - 15 * r**4 + 6 * r**5, -arm.q0)
    return DMP(2, n_basis=20).fit(t, x)


def supervised(arm, dmp, world):
    sim = Simulator(arm, world)
    sup = Supervisor(dmp, ErrorMonitor(K, EPS), PhaseReversal(RETRIES, HOLD), dt=sim.dt)
    return run_supervised(sup, sim, joints="arm")


@pytest.fixture(scope="module")
def runs(arm, swing):
    return {
        "free": supervised(arm, swing, World()),
        "blocked": supervised(arm, swing, World.two_link_arm_obstacle()),
    }


def test_the_free_swing_completes_without_a_detection(runs, swing):
    run = runs["free"]
    assert run.outcome == "completed" and run.detections == 0
    np.testing.assert_allclose(run.measured[-1], swing.goal, atol=5e-3)
    assert [e.kind for e in run.events_of("detected", "completed")] == ["completed"]


def test_the_blocked_swing_is_detected_within_k_plus_2_steps(runs):
    run = runs["blocked"]
    force = np.linalg.norm(run.trajectory.contact_forces["lower_link"], axis=1)
    t_b = run.trajectory.t[np.argmax(force > 0.0)]  # the first contact
    first = run.events_of("detected")[0]
    assert 0.0 <= first.t - t_b <= (K + 2) * DT + 1e-9


def test_each_reversal_returns_to_the_state_k_steps_back_and_lets_go(runs):
    run = runs["blocked"]
    traj = run.trajectory
    force = np.linalg.norm(traj.contact_forces["lower_link"], axis=1)
    ends = run.events_of("reversal_end", "retreat_end")
    assert len(ends) == RETRIES + 1  # the last, the retreat, backs off before the run stops
    for end in ends:
        i = np.searchsorted(traj.t, end.t + HOLD) - 1  # the last tick of the hold
        assert np.abs(run.measured[i] - end.data["x"]).max() < 1e-3
        assert force[i] == 0.0
    # x_{t−k}: the DMP state compared k ticks before the detection, restored bit for bit
    for detected, end in zip(run.events_of("detected"), ends, strict=True):
        j = round(detected.t / DT) - K
        assert np.array_equal(run.compared[j], end.data["x"])


def test_the_retries_are_bounded_and_the_outcome_is_blocked(runs):
    run = runs["blocked"]
    assert run.outcome == "blocked" and run.reversals == RETRIES
    assert run.detections == RETRIES + 1
    kinds = [e.kind for e in run.events_of("detected", "reversal_start", "reversal_end",
                                           "resumed", "blocked", "retreat_start",
                                           "retreat_end")]  # fmt: skip
    cycle = ["detected", "reversal_start", "reversal_end", "resumed"]
    assert kinds == cycle * RETRIES + ["detected", "blocked", "retreat_start", "retreat_end"]
    assert run.retreats == 1 and len(run.events_of("reversal_end")) == run.reversals
    assert run.samples_in("reversing").size == RETRIES * K
    assert run.samples_in("retreating").size == K


def test_bad_execution_inputs(arm, swing):
    sim = Simulator(arm, World(), dt=2e-3)
    sup = Supervisor(swing, ErrorMonitor(K, EPS), None, dt=1e-3)
    with pytest.raises(InputError, match="ticks every"):
        run_supervised(sup, sim, joints="arm")
    with pytest.raises(InputError, match="2 DOF"):
        run_supervised(Supervisor(swing, ErrorMonitor(K, EPS), None, dt=2e-3), sim,
                       joints="shoulder")  # fmt: skip
    with pytest.raises(InputError, match="unknown mode"):
        supervised(arm, swing, World()).samples_in("backwards")


def test_the_tracker_stiffness_may_be_given_per_joint(arm, swing):
    """Per-DOF gains reach the tracker (light fingers need a stiffer one than the arm): a
    soft elbow lags its reference more than a stiff one."""
    lags = []
    for kp in ([900.0, 900.0], [900.0, 100.0]):
        sim = Simulator(arm)
        sup = Supervisor(swing, ErrorMonitor(K, 10.0), None, dt=sim.dt)
        run = run_supervised(sup, sim, joints="arm", kp=np.array(kp))
        assert run.outcome == "completed"
        lags.append(np.abs(run.measured[:, 1] - run.reference[:, 1]).max())
    assert lags[1] > 2 * lags[0]


def test_a_force_bound_stops_the_pressing_at_its_bound(arm):
    """A fast swing into the sphere with a lax error test: without a force bound the arm
    presses on (its sustained force reported, over 100 N); with a 50 N bound on its links
    it backs off within the bound plus the growth of the window's ticks and one more."""
    t = np.linspace(0.0, 0.8, 301)
    r = t / 0.8
    dmp = DMP(2, n_basis=20).fit(t, arm.q0 + np.outer(10 * r**3 - 15 * r**4 + 6 * r**5, -arm.q0))
    window, limit = 3, 50.0

    def run(bound):
        sim = Simulator(arm, World.two_link_arm_obstacle())
        sup = Supervisor(dmp, ErrorMonitor(500, 0.5), PhaseReversal(2, HOLD), dt=sim.dt,
                         force_bound=bound)  # fmt: skip
        done = run_supervised(sup, sim, joints="arm")
        force = np.linalg.norm(done.trajectory.contact_forces["lower_link"], axis=1)
        held = np.lib.stride_tricks.sliding_window_view(force, window).min(axis=1)
        return done, force, held  # held: the force sustained over the window (no impact)

    _, force, held = run(None)
    assert held.max() > 2 * limit  # pressing on, unbounded, until the error test fires
    pressing = (force > 0.5 * limit) & (force < 2 * limit)
    growth = np.diff(force)[pressing[1:]].max()  # N per tick, quasi-static
    bounded, _, held_b = run(ForceBound(limit, ["lower_link", "upper_link"], window=window))
    assert {e.data["cause"] for e in bounded.events_of("detected")} == {"force"}
    assert held_b.max() <= limit + (window + 1) * growth
    assert bounded.events_of("detected")[0].data["link"] == "lower_link"
    with pytest.raises(InputError, match="needs the links"):
        ForceBound(10.0)
    with pytest.raises(InputError, match="window"):
        ForceBound(10.0, ["lower_link"], window=0)

"""The one reference follower: every execution path limits torques in the simulator's
actuators only and records every saturation; the DMP paths follow the same reference."""

from __future__ import annotations

import numpy as np
import pytest

from cbopt.dmp import DMP, ErrorMonitor, SubgoalEnforcer, Supervisor
from cbopt.errors import InputError
from cbopt.execution import (
    DMPReference,
    ReferenceTracking,
    TimedReference,
    execute_trajectory,
    follow,
    run_enforced,
    run_supervised,
)
from cbopt.sim import Simulator
from cbopt.trajectory import Trajectory


@pytest.fixture(scope="module")
def fast_swing(arm):
    """A DMP of a 0.5 s minimum-jerk swing of 1.2 rad on both joints: the shoulder needs
    more than its 40 N·m in the first quarter."""
    t = np.linspace(0.0, 0.5, 301)
    r = t / 0.5
    x = arm.q0 + np.outer(10 * r**3 - 15 * r**4 + 6 * r**5, [1.2, 1.2])
    return DMP(2, n_basis=30).fit(t, x)


def _saturation_record(traj):
    return [(e.kind, tuple(e.data["joints"])) for e in traj.events if e.kind.startswith("satur")]


def _check_record(traj, limit):
    """``saturated`` is true exactly where the applied torque is at its limit, and the
    events mark exactly the starts and ends of those stretches, per joint."""
    at_limit = np.isclose(np.abs(traj.tau), limit, rtol=0, atol=1e-12)
    np.testing.assert_array_equal(traj.saturated, at_limit)
    assert (np.abs(traj.tau) <= limit + 1e-12).all()
    changes = np.diff(np.r_[False, traj.saturated.any(axis=1)].astype(int))
    for kind, k in (("saturation", np.flatnonzero(changes == 1)),
                    ("saturation_end", np.flatnonzero(changes == -1))):  # fmt: skip
        assert [e.t for e in traj.events if e.kind == kind] == pytest.approx(traj.t[k].tolist())


def test_every_path_records_its_saturation(arm, fast_swing):
    dmp, limit = fast_swing, arm.effort_limit
    rollout = dmp.rollout(dt=1e-3)
    runs = {
        "CB driver": execute_trajectory(Simulator(arm), rollout, "arm").trajectory,
        "DMP execution": follow(Simulator(arm), DMPReference(dmp.start(), 1e-3), joints="arm",
                                settle=0.3, max_duration=2.0).trajectory,
        "supervised": run_supervised(Supervisor(dmp, ErrorMonitor(50, 1e3), None, dt=1e-3),
                                     Simulator(arm), joints="arm", settle=0.3).trajectory,
        "enforced": run_enforced(SubgoalEnforcer(dmp, []), Simulator(arm), joints="arm",
                                 settle=0.3).trajectory,
    }  # fmt: skip
    for name, traj in runs.items():
        assert traj.saturated[:, 0].any() and not traj.saturated[:, 1].any(), name
        assert {e.source for e in traj.events if e.kind.startswith("satur")} == {"actuators"}
        _check_record(traj, limit)
    # the three DMP paths follow the same reference: the same torques, the same events
    plain = runs["DMP execution"]
    for name in ("supervised", "enforced"):
        n = min(plain.n_steps, runs[name].n_steps)
        np.testing.assert_array_equal(runs[name].tau[:n], plain.tau[:n])
        assert _saturation_record(runs[name]) == _saturation_record(plain)
    # the CB driver follows the rollout through tracking ◁ joint limits (a shaped reference)
    assert _saturation_record(runs["CB driver"])[0] == ("saturation", ("shoulder",))


def test_timed_reference_plays_a_trajectory_and_finishes(arm):
    t = np.linspace(0.0, 1.0, 101)
    q = arm.q0 + np.outer(t, [0.3, -0.2])
    run = follow(Simulator(arm), TimedReference(Trajectory.from_positions(t, q)), max_duration=5.0)
    assert run.finished and run.failure is None
    assert run.trajectory.duration == pytest.approx(1.0, abs=1.5e-3)  # ends when it finished
    np.testing.assert_allclose(run.reference[-1], q[-1], atol=1e-12)
    assert np.abs(run.trajectory.q[-1] - q[-1]).max() < 5e-3
    forever = TimedReference(lambda t: (arm.q0, np.zeros(2), np.zeros(2)))
    run = follow(Simulator(arm), forever, max_duration=0.1)
    assert not run.finished and run.trajectory.n_steps == 100


def test_bad_sources_and_references(arm, fast_swing):
    with pytest.raises(InputError, match="reference source"):
        ReferenceTracking(arm, lambda t, s: (arm.q0, 0, 0))  # no finished / failure / events
    with pytest.raises(InputError, match="Trajectory or a callable"):
        TimedReference(np.zeros((3, 2)))
    with pytest.raises(InputError, match="DMPRun"):
        DMPReference(fast_swing, 1e-3)
    with pytest.raises(InputError, match="dt must be finite"):
        DMPReference(fast_swing.start(), 0.0)

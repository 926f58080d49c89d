"""The supervisor's logic on a kinematic plant: a reference that is followed exactly,
except that DOF 0 cannot pass a wall (a blocked joint)."""

from __future__ import annotations

import numpy as np
import pytest

from cbopt.dmp.monitor import ErrorMonitor
from cbopt.dmp.recovery import PhaseReversal
from cbopt.dmp.supervisor import NominalOffset, Supervisor
from cbopt.errors import InputError, ShapeError

DT = 1e-3


def drive(sup: Supervisor, wall: float | None, n: int = 4000):
    """Tick ``sup`` with the plant; returns the references and measured states."""
    x = sup.run.state.x.copy()
    refs, measured = [], []
    for _ in range(n):
        measured.append(x.copy())
        ref = sup.tick(x)
        refs.append(ref.x.copy())
        x = ref.x.copy()
        if wall is not None:
            x[0] = min(x[0], wall)
        if sup.finished:
            break
    return np.array(refs), np.array(measured)


def wall_of(fitted) -> float:
    """A wall DOF 0 meets a third of the way into the movement (it rises there)."""
    roll = fitted.rollout(dt=DT)
    return float(roll.x[roll.n_steps // 3, 0])


def test_an_unblocked_run_completes_without_detection(fitted):
    sup = Supervisor(fitted, ErrorMonitor(20, 0.01), PhaseReversal(), dt=DT)
    refs, _ = drive(sup, wall=None)
    assert sup.outcome == "completed" and sup.detections == 0
    assert [e.kind for e in sup.pop_events()] == ["completed"]
    np.testing.assert_allclose(refs[-1], fitted.goal, atol=0.02)


def test_a_reversal_retraces_the_path_and_restores_the_logged_state(fitted):
    k = 20
    sup = Supervisor(fitted, ErrorMonitor(k, 0.01), PhaseReversal(max_retries=1, hold=0.05),
                     dt=DT)  # fmt: skip
    x = sup.run.state.x.copy()
    wall, logged = wall_of(fitted), []
    while sup.mode == "nominal":
        logged.append(sup.run.state)
        ref = sup.tick(x)
        x = ref.x.copy()
        x[0] = min(x[0], wall)
    target = logged[-1 - k]  # the DMP state at t − k, t = the detection tick
    # the detection tick made the first step back; k − 1 more follow
    back = [ref.x.copy()] + [sup.tick(x).x.copy() for _ in range(k - 1)]
    # the phase runs backwards: the reference returns along the path it came by
    forward = np.array([s.x for s in logged[-k - 1 : -1]])[::-1]
    np.testing.assert_allclose(back, forward, atol=1e-9)
    assert sup.mode == "reversing"
    sup.tick(x)  # the restore
    assert sup.mode == "holding"
    state = sup.run.state
    assert state.s == target.s and np.array_equal(state.x, target.x)  # bit for bit
    assert np.array_equal(state.v, target.v)
    kinds = [e.kind for e in sup.pop_events()]
    assert kinds == ["detected", "reversal_start", "reversal_end"]


def test_retries_are_bounded_and_the_outcome_says_blocked(fitted):
    sup = Supervisor(fitted, ErrorMonitor(20, 0.01), PhaseReversal(max_retries=2, hold=0.02),
                     dt=DT)  # fmt: skip
    refs, _ = drive(sup, wall=wall_of(fitted), n=20000)
    assert sup.finished and sup.outcome == "blocked"
    assert sup.reversals == 2 and sup.detections == 3
    kinds = [e.kind for e in sup.pop_events()]
    assert kinds.count("reversal_start") == kinds.count("reversal_end") == sup.reversals == 2
    # it backs off once more before it stops: named, and counted apart from the retries
    assert kinds[-3:] == ["blocked", "retreat_start", "retreat_end"] and sup.retreats == 1
    assert sup.mode == "blocked"
    assert refs[-1][0] < wall_of(fitted)  # not pressing on the wall


def test_without_a_policy_detections_are_only_logged(fitted):
    sup = Supervisor(fitted, ErrorMonitor(20, 0.01), None, dt=DT)
    drive(sup, wall=wall_of(fitted))
    assert sup.detections >= 1 and sup.reversals == 0 and sup.outcome == "completed"


def test_the_nominal_offset_shifts_the_desired_state(fitted):
    t = np.arange(0.0, 2.0, 0.01)
    offset = NominalOffset(t, np.tile(np.arange(7.0), (t.size, 1)))
    sup = Supervisor(fitted, ErrorMonitor(5, 0.1), None, dt=DT, nominal=offset)
    np.testing.assert_allclose(sup.desired(np.zeros(7)), np.arange(7.0))
    assert offset.at(-1.0) is offset.at(0.0) and offset.at(99.0) is offset.at(t[-1])


def test_bad_supervisor_inputs(fitted):
    with pytest.raises(ShapeError, match="7"):
        Supervisor(fitted, ErrorMonitor(5, 0.1, n_dof=3), None, dt=DT)
    with pytest.raises(InputError, match="recovery must be"):
        Supervisor(fitted, ErrorMonitor(5, 0.1), "reverse", dt=DT)
    with pytest.raises(InputError, match="dt"):
        Supervisor(fitted, ErrorMonitor(5, 0.1), None, dt=0.0)
    with pytest.raises(InputError, match="max_retries"):
        PhaseReversal(max_retries=-1)
    with pytest.raises(InputError, match="uniform"):
        NominalOffset([0.0, 0.1, 0.3], np.zeros((3, 7)))


def test_past_the_retries_a_reversal_escalates_to_a_deflection(ubot):
    """A kinematic uBot plant: the left shoulder roll cannot pass a wall, and the left hand
    feels a push back while it presses (the deflection reads it)."""
    from cbopt.dmp import DMP, Deflection

    iq = ubot.q_indices("arms")
    t = np.linspace(0.0, 1.0, 101)
    start = ubot.q0[iq]
    x = start + np.outer(t, np.full(8, -0.3))  # every arm joint by −0.3 rad
    dmp = DMP(8, n_basis=10).fit(t, x)
    policy = PhaseReversal(max_retries=1, hold=0.02, then=Deflection(ubot, "arms"))
    sup = Supervisor(dmp, ErrorMonitor(20, 0.003), policy, dt=DT)  # 0.3 rad/s: 6 mrad in k
    wall = start[1] - 0.1
    q, state = ubot.q0.copy(), start.copy()
    for _ in range(3000):
        blocked = state[1] <= wall
        forces = {"left_hand": np.array([0.0, 6.0, 0.0]) if blocked else np.zeros(3),
                  "right_hand": np.zeros(3)}  # fmt: skip
        q[iq] = state
        ref = sup.tick(state, q, forces)
        state = ref.x.copy()
        state[1] = max(state[1], wall)
        if sup.mode == "deflecting" or sup.finished:
            break
    kinds = [e.kind for e in sup.pop_events()]
    assert kinds[:4] == ["detected", "reversal_start", "reversal_end", "resumed"]
    assert kinds[4:6] == ["detected", "deflection_start"]
    assert sup.reversals == 1 and sup.deflections == 1 and sup.mode == "deflecting"
    assert sup.contacts[0].link == "left_hand" and sup.contacts[0].normal[1] == 1.0

"""Online runs (DMP.start → DMPRun): stepping equals the rollout, the phase is controllable,
the history restores, runs are independent of each other and of their DMP."""

from __future__ import annotations

import numpy as np
import pytest

from cbopt.dmp import DMP, DMPState
from cbopt.dmp.history import DEFAULT_HISTORY_LENGTH
from cbopt.errors import InputError


def run_online(dmp: DMP, n: int, dt: float, rate: float = 1.0, **start):
    run = dmp.start(**start)
    first = run.state
    out = [run.step(dt, rate) for _ in range(n)]
    x = np.vstack([first.x] + [o.x for o in out])
    v = np.vstack([rate * first.v] + [o.v for o in out])
    a = np.vstack([o.a for o in out])
    return x, v, a, run


def test_stepping_online_equals_the_rollout(fitted):
    roll = fitted.rollout(goal=fitted.goal + 0.05, tau=1.3)
    dt = roll.t[1]
    x, v, a, run = run_online(fitted, roll.n_steps - 1, dt, goal=fitted.goal + 0.05, tau=1.3)
    np.testing.assert_allclose(x, roll.x, rtol=0, atol=1e-10)
    np.testing.assert_allclose(v, roll.v, rtol=0, atol=1e-9)
    np.testing.assert_allclose(a, roll.a[1:], rtol=0, atol=1e-7)
    assert run.s == pytest.approx(roll.s[-1], rel=1e-12)
    assert run.state.t == pytest.approx(roll.t[-1], rel=1e-12)
    assert run.movement_time == pytest.approx(roll.t[-1], rel=1e-9)
    assert run.tau == 1.3 and np.array_equal(run.goal, fitted.goal + 0.05)


def test_backwards_then_forwards_returns_to_the_same_state(fitted):
    roll = fitted.rollout()
    dt, n, k = roll.t[1], 600, 150
    run = fitted.start()
    for _ in range(n):
        run.step(dt)
    here = run.state
    back = [run.step(dt, rate=-1.0) for _ in range(k)]
    # running the phase backwards retraces the path: after j steps back we are at n − j
    np.testing.assert_allclose(
        np.array([b.x for b in back]), roll.x[n - 1 : n - k - 1 : -1], atol=1e-9
    )
    np.testing.assert_allclose(back[0].v, -roll.v[n - 1], atol=1e-8)  # moving back along it
    assert run.s == pytest.approx(roll.s[n - k], rel=1e-12) and run.s > here.s
    for _ in range(k):
        run.step(dt)
    again = run.state
    assert again.s == pytest.approx(here.s, rel=1e-13)
    np.testing.assert_allclose(again.x, here.x, rtol=0, atol=1e-12)
    np.testing.assert_allclose(again.v, here.v, rtol=0, atol=1e-11)


def test_phase_rate_slows_and_holds_the_movement(fitted):
    """Rate ρ runs the movement as a DMP with time scale τ/ρ would; ρ = 0 holds it."""
    slow = fitted.rollout(tau=2 * fitted.tau)
    x, v, _, run = run_online(fitted, slow.n_steps - 1, slow.t[1], rate=0.5)
    np.testing.assert_allclose(x, slow.x, atol=1e-10)
    np.testing.assert_allclose(v, slow.v, atol=1e-9)
    held = run.state
    out = run.step(0.01, rate=0.0)
    np.testing.assert_array_equal(out.x, held.x)
    np.testing.assert_array_equal(out.v, 0.0)
    assert run.s == held.s and run.state.t == pytest.approx(held.t + 0.01)


def test_restore_returns_exactly_and_continues_identically(fitted):
    dt = 1e-3
    run = fitted.start(history_length=50)
    assert run.history_length == 50
    for _ in range(200):
        run.step(dt)
    past = run.state_at(10)
    for _ in range(5):
        run.step(dt)
    original = run.states[-15:]  # the 15 states after `past`
    restored = run.restore(15)
    assert restored.t == past.t and restored.s == past.s
    np.testing.assert_array_equal(restored.x, past.x)
    np.testing.assert_array_equal(restored.v, past.v)
    assert run.state.s == past.s and len(run.states) == 50 - 15
    # stepping on from the restored state repeats the original steps bit for bit
    for orig in original:
        out = run.step(dt)
        np.testing.assert_array_equal(out.x, orig.x)
        np.testing.assert_array_equal(run.state.v, orig.v)
        assert run.s == orig.s


def test_history_is_bounded_and_ordered(fitted):
    run = fitted.start(history_length=8)
    assert len(run.states) == 1 and run.states[0].t == 0.0 and run.states[0].s == 1.0
    for _ in range(20):
        run.step(0.002)
    hist = run.states
    assert len(hist) == 8 and isinstance(hist[0], DMPState)
    assert [h.t for h in hist] == pytest.approx([0.002 * i for i in range(13, 21)])
    assert hist[-1].s == run.s and run.state_at(7).t == pytest.approx(0.026)
    with pytest.raises(InputError, match=r"k must be an integer in \[0, 7\].*holds 8 of at most 8"):
        run.state_at(8)
    with pytest.raises(InputError, match="k must be"):
        run.restore(-1)
    with pytest.raises(ValueError, match="read-only"):
        hist[-1].x[0] = 1.0  # states are shared with the history, so they are read-only
    assert DMP(2).start(np.zeros(2), np.ones(2), 1.0).n_dof == 2
    assert DEFAULT_HISTORY_LENGTH == 1000


def test_setting_the_phase(fitted):
    run = fitted.start()
    for _ in range(300):
        run.step(1e-3)
    x_here, s_here = run.state.x, run.s
    run.s = 0.9  # jump back in phase: the state stays, the forcing term restarts from 0.9
    assert run.s == 0.9 and run.state.s == 0.9
    np.testing.assert_array_equal(run.state.x, x_here)
    assert run.state_at(1).s == s_here  # the change is one history entry
    run.restore(1)
    assert run.s == s_here
    for bad in (0.0, -0.5, float("nan"), float("inf")):
        with pytest.raises(InputError, match=r"phase s must lie in \(0, 1e\+06\]"):
            run.s = bad


def test_online_errors():
    dmp = DMP(3)
    with pytest.raises(InputError, match=r"not learned a demonstration: give x0, goal, tau"):
        dmp.start()
    run = dmp.start(np.zeros(3), np.ones(3), 1.0)
    for bad in (0.0, -1e-3, float("nan"), float("inf")):
        with pytest.raises(InputError, match="dt must be finite and > 0"):
            run.step(bad)
    with pytest.raises(InputError, match="rate must be finite"):
        run.step(1e-3, rate=float("nan"))
    with pytest.raises(InputError, match="rate must be finite"):
        run.rate = float("inf")
    with pytest.raises(InputError, match="tau must be finite and > 0"):
        dmp.start(np.zeros(3), np.ones(3), 0.0)
    with pytest.raises(InputError, match="history_length"):
        dmp.start(np.zeros(3), np.ones(3), 1.0, history_length=0)


def test_runs_are_independent_of_each_other_and_of_their_dmp(fitted):
    """Two runs of one DMP go at once without disturbing each other; a run keeps the
    weights it started with when the DMP changes afterwards."""
    dmp = fitted.copy()
    first, second = dmp.start(), dmp.start(goal=dmp.goal + 0.1)
    for _ in range(100):
        first.step(1e-3)
    alone = dmp.start()
    for _ in range(100):
        alone.step(1e-3)
    np.testing.assert_array_equal(first.state.x, alone.state.x)
    assert second.state.t == 0.0 and second.s == 1.0  # untouched by the other run
    dmp.weights = np.zeros_like(dmp.weights)  # a later change of the DMP …
    for _ in range(100):
        first.step(1e-3)
        alone.step(1e-3)
    np.testing.assert_array_equal(first.state.x, alone.state.x)  # … does not reach its runs
    changed = dmp.start()
    for _ in range(200):
        changed.step(1e-3)
    assert np.abs(changed.state.x - first.state.x).max() > 1e-3


def test_default_rate_is_the_runs_own(fitted):
    """``run.rate`` is the rate of a step given none: 0.5 plays as τ doubled would."""
    slow = fitted.rollout(tau=2 * fitted.tau)
    run = fitted.start()
    run.rate = 0.5
    for _ in range(slow.n_steps - 1):
        out = run.step(slow.t[1])
    np.testing.assert_allclose(out.x, slow.x[-1], atol=1e-10)
    assert run.rate == 0.5 and "rate=0.5" in repr(run)


def test_copy_select_and_replace_dof(fitted):
    """A copy is independent; the DMP of some DOF rolls out those DOF of the whole DMP's
    rollout; putting its weights back gives the whole DMP again."""
    copy = fitted.copy()
    copy.weights = copy.weights * 0.0
    assert np.abs(fitted.weights).max() > 0  # the original kept its weights
    index = np.array([4, 1])
    part = fitted.select_dof(index)
    assert part.n_dof == 2 and part.tau == fitted.tau
    whole, alone = fitted.rollout(), part.rollout()
    np.testing.assert_array_equal(alone.x, whole.x[:, index])
    zeroed = fitted.select_dof(index)
    zeroed.weights = np.zeros_like(zeroed.weights)
    merged = fitted.replace_dof(index, zeroed)
    np.testing.assert_array_equal(merged.weights[index], 0.0)
    np.testing.assert_array_equal(merged.weights[[0, 2, 3, 5, 6]], fitted.weights[[0, 2, 3, 5, 6]])
    back = merged.replace_dof(index, part)
    np.testing.assert_array_equal(back.rollout().x, whole.x)
    stepped = fitted.copy(dt=0.01)
    assert stepped.rollout().t[1] == pytest.approx(0.01) and fitted.dt != 0.01
    assert stepped.fit_info == fitted.fit_info  # same movement, same fit
    moved = fitted.copy(goal=fitted.goal + 0.2, tau=2.0)
    same = fitted.rollout(goal=fitted.goal + 0.2, tau=2.0, dt=fitted.dt, v0=fitted.v0)
    np.testing.assert_array_equal(moved.rollout().x, same.x)  # its movement is the new one
    assert moved.fit_info is None and fitted.tau != 2.0
    with pytest.raises(InputError, match="dt must be finite and > 0"):
        fitted.copy(dt=-1.0)
    with pytest.raises(InputError, match="needs x0, goal and tau"):
        DMP(2).copy(goal=[1.0, 2.0])
    for bad in ([], [7], [1, 1], [0.5]):
        with pytest.raises(InputError, match="index"):
            fitted.select_dof(bad)
    with pytest.raises(InputError, match="DMP of 2 DOF"):
        fitted.replace_dof(index, fitted)
    with pytest.raises(InputError, match="share this DMP's basis"):
        fitted.replace_dof(index, DMP(2, n_basis=10).fit(*_two_dof(fitted)))


def _two_dof(dmp: DMP) -> tuple[np.ndarray, np.ndarray]:
    roll = dmp.rollout()
    return roll.t, roll.x[:, :2]

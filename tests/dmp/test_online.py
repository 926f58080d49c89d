"""Online use: reset/step equals the rollout, the phase is controllable, the history restores."""

from __future__ import annotations

import numpy as np
import pytest

from cbopt.dmp import DMP, DMPState
from cbopt.dmp.history import DEFAULT_HISTORY_LENGTH
from cbopt.errors import InputError


def run_online(dmp: DMP, n: int, dt: float, rate: float = 1.0, **reset):
    start = dmp.reset(**reset)
    out = [dmp.step(dt, rate) for _ in range(n)]
    x = np.vstack([start.x] + [o.x for o in out])
    v = np.vstack([rate * start.v] + [o.v for o in out])
    a = np.vstack([o.a for o in out])
    return x, v, a


def test_stepping_online_equals_the_rollout(fitted):
    roll = fitted.rollout(goal=fitted.goal + 0.05, tau=1.3)
    dt = roll.t[1]
    x, v, a = run_online(fitted, roll.n_steps - 1, dt, goal=fitted.goal + 0.05, tau=1.3)
    np.testing.assert_allclose(x, roll.x, rtol=0, atol=1e-10)
    np.testing.assert_allclose(v, roll.v, rtol=0, atol=1e-9)
    np.testing.assert_allclose(a, roll.a[1:], rtol=0, atol=1e-7)
    assert fitted.s == pytest.approx(roll.s[-1], rel=1e-12)
    assert fitted.state.t == pytest.approx(roll.t[-1], rel=1e-12)


def test_backwards_then_forwards_returns_to_the_same_state(fitted):
    roll = fitted.rollout()
    dt, n, k = roll.t[1], 600, 150
    fitted.reset()
    for _ in range(n):
        fitted.step(dt)
    here = fitted.state
    back = [fitted.step(dt, rate=-1.0) for _ in range(k)]
    # running the phase backwards retraces the path: after j steps back we are at n − j
    np.testing.assert_allclose(
        np.array([b.x for b in back]), roll.x[n - 1 : n - k - 1 : -1], atol=1e-9
    )
    np.testing.assert_allclose(back[0].v, -roll.v[n - 1], atol=1e-8)  # moving back along it
    assert fitted.s == pytest.approx(roll.s[n - k], rel=1e-12) and fitted.s > here.s
    for _ in range(k):
        fitted.step(dt)
    again = fitted.state
    assert again.s == pytest.approx(here.s, rel=1e-13)
    np.testing.assert_allclose(again.x, here.x, rtol=0, atol=1e-12)
    np.testing.assert_allclose(again.v, here.v, rtol=0, atol=1e-11)


def test_phase_rate_slows_and_holds_the_movement(fitted):
    """Rate ρ runs the movement as a DMP with time scale τ/ρ would; ρ = 0 holds it."""
    slow = fitted.rollout(tau=2 * fitted.tau)
    x, v, _ = run_online(fitted, slow.n_steps - 1, slow.t[1], rate=0.5)
    np.testing.assert_allclose(x, slow.x, atol=1e-10)
    np.testing.assert_allclose(v, slow.v, atol=1e-9)
    held = fitted.state
    out = fitted.step(0.01, rate=0.0)
    np.testing.assert_array_equal(out.x, held.x)
    np.testing.assert_array_equal(out.v, 0.0)
    assert fitted.s == held.s and fitted.state.t == pytest.approx(held.t + 0.01)


def test_restore_returns_exactly_and_continues_identically(fitted):
    dt = 1e-3
    fitted.reset(history_length=50)
    assert fitted.history_length == 50
    for _ in range(200):
        fitted.step(dt)
    past = fitted.state_at(10)
    for _ in range(5):
        fitted.step(dt)
    original = fitted.history[-15:]  # the 15 states after `past`
    restored = fitted.restore(15)
    assert restored.t == past.t and restored.s == past.s
    np.testing.assert_array_equal(restored.x, past.x)
    np.testing.assert_array_equal(restored.v, past.v)
    assert fitted.state.s == past.s and len(fitted.history) == 50 - 15
    # stepping on from the restored state repeats the original steps bit for bit
    for orig in original:
        out = fitted.step(dt)
        np.testing.assert_array_equal(out.x, orig.x)
        np.testing.assert_array_equal(fitted.state.v, orig.v)
        assert fitted.s == orig.s


def test_history_is_bounded_and_ordered(fitted):
    fitted.reset(history_length=8)
    assert len(fitted.history) == 1 and fitted.history[0].t == 0.0 and fitted.history[0].s == 1.0
    for _ in range(20):
        fitted.step(0.002)
    hist = fitted.history
    assert len(hist) == 8 and isinstance(hist[0], DMPState)
    assert [h.t for h in hist] == pytest.approx([0.002 * i for i in range(13, 21)])
    assert hist[-1].s == fitted.s and fitted.state_at(7).t == pytest.approx(0.026)
    with pytest.raises(InputError, match=r"k must be an integer in \[0, 7\].*holds 8 of at most 8"):
        fitted.state_at(8)
    with pytest.raises(InputError, match="k must be"):
        fitted.restore(-1)
    with pytest.raises(ValueError, match="read-only"):
        hist[-1].x[0] = 1.0  # states are shared with the history, so they are read-only
    assert DMP(2).reset(np.zeros(2), np.ones(2), 1.0) is not None
    assert DEFAULT_HISTORY_LENGTH == 1000


def test_setting_the_phase(fitted):
    fitted.reset()
    for _ in range(300):
        fitted.step(1e-3)
    x_here, s_here = fitted.state.x, fitted.s
    fitted.s = 0.9  # jump back in phase: the state stays, the forcing term restarts from 0.9
    assert fitted.s == 0.9 and fitted.state.s == 0.9
    np.testing.assert_array_equal(fitted.state.x, x_here)
    assert fitted.state_at(1).s == s_here  # the change is one history entry
    fitted.restore(1)
    assert fitted.s == s_here
    for bad in (0.0, -0.5, float("nan"), float("inf")):
        with pytest.raises(InputError, match="phase s must be finite and > 0"):
            fitted.s = bad


def test_online_errors():
    dmp = DMP(3)
    with pytest.raises(InputError, match=r"no online run: call reset"):
        dmp.step(0.01)
    with pytest.raises(InputError, match=r"not learned a demonstration: give x0, goal, tau"):
        dmp.reset()
    dmp.reset(np.zeros(3), np.ones(3), 1.0)
    for bad in (0.0, -1e-3, float("nan"), float("inf")):
        with pytest.raises(InputError, match="dt must be finite and > 0"):
            dmp.step(bad)
    with pytest.raises(InputError, match="rate must be finite"):
        dmp.step(1e-3, rate=float("nan"))
    with pytest.raises(InputError, match="tau must be finite and > 0"):
        dmp.reset(np.zeros(3), np.ones(3), 0.0)
    with pytest.raises(InputError, match="history_length"):
        dmp.reset(np.zeros(3), np.ones(3), 1.0, history_length=0)

"""Trimming the pauses of a Control-Basis-like demonstration before fitting."""

from __future__ import annotations

import numpy as np
import pytest

from cbopt.dmp import DMP, trim_quiescent
from cbopt.errors import InputError

DT = 2e-3


def paused_demo():
    """Two DOF: rest 0.2 s, reach (0.5 s), pause 0.4 s, reach (0.5 s), rest 0.3 s; the pauses
    creep by 1e-4 rad/s as a converging controller would."""
    waypoints = np.array([[0.0, 0.0], [0.8, -0.4], [0.2, 0.5]])
    pieces, t0 = [], 0.0

    def add(duration, f):
        nonlocal t0
        t = t0 + np.arange(0, duration, DT)
        pieces.append((t, f((t - t0) / duration)))
        t0 += duration

    def reach(a, b):
        return lambda r: a + np.outer(10 * r**3 - 15 * r**4 + 6 * r**5, b - a)

    def pause(a, duration):
        return lambda r: a + 1e-4 * duration * np.outer(r, [1.0, -1.0])

    add(0.2, pause(waypoints[0], 0.2))
    add(0.5, reach(waypoints[0] + [2e-5, -2e-5], waypoints[1]))
    add(0.4, pause(waypoints[1], 0.4))
    add(0.5, reach(waypoints[1] + [4e-5, -4e-5], waypoints[2]))
    add(0.3 + DT, pause(waypoints[2], 0.3))
    return np.concatenate([p[0] for p in pieces]), np.vstack([p[1] for p in pieces])


def test_pauses_are_cut_and_the_motion_stays_continuous():
    t, x = paused_demo()
    cut = trim_quiescent(t, x, speed_tol=1e-3, min_duration=0.05)
    assert len(cut.removed) == 3  # leading, middle and trailing pause
    np.testing.assert_array_equal(cut.x, x[cut.index])
    steps = np.diff(cut.t)
    assert (steps > 0).all() and steps.max() <= 1.01 * DT
    assert cut.t[-1] - cut.t[0] == pytest.approx(1.0, abs=0.05)  # the two reaches remain
    assert np.abs(np.diff(cut.x, axis=0)).max() <= 0.01  # no jump across a cut
    speed = np.abs(np.gradient(cut.x, cut.t, axis=0)).max(axis=1)
    quiet = speed < 1e-3
    longest = max(
        (len(r) for r in np.split(quiet, np.flatnonzero(np.diff(quiet)) + 1) if r[0]), default=0
    )
    assert longest * DT < 0.05
    # events of the original demonstration move to the trimmed clock
    second_reach = 0.2 + 0.5 + 0.4
    mapped = cut.map_time(second_reach)
    i = np.searchsorted(cut.t, mapped)
    np.testing.assert_allclose(cut.x[i], x[np.searchsorted(t, second_reach)], atol=1e-3)


def test_the_trimmed_demonstration_fits_well():
    t, x = paused_demo()
    cut = trim_quiescent(t, x)
    dmp = DMP(2).fit(cut.t, cut.x)
    roll = dmp.rollout()
    rmse = np.sqrt(np.mean((roll.x[: cut.x.shape[0]] - cut.x[: roll.n_steps]) ** 2))
    assert rmse <= 1e-3


def test_keep_retains_part_of_each_pause_and_velocities_can_be_given():
    t, x = paused_demo()
    v = np.gradient(x, t, axis=0)
    short = trim_quiescent(t, x, v=v)
    kept = trim_quiescent(t, x, v=v, keep=0.1)

    def duration(cut):
        return cut.t[-1] - cut.t[0]

    assert duration(kept) - duration(short) == pytest.approx(3 * 0.1, abs=4 * DT)
    assert kept.t[0] == pytest.approx(0.1)  # the trimmed clock starts at the first kept sample
    untouched = trim_quiescent(t, x, min_duration=10.0)
    np.testing.assert_array_equal(untouched.t, t)
    assert untouched.removed == ()


def test_bad_arguments():
    t, x = paused_demo()
    with pytest.raises(InputError, match="the whole demonstration is quiescent"):
        trim_quiescent(t, np.zeros_like(x))
    with pytest.raises(InputError, match="speed_tol must be finite and > 0"):
        trim_quiescent(t, x, speed_tol=0.0)
    with pytest.raises(InputError, match="keep must be finite and ≥ 0"):
        trim_quiescent(t, x, keep=-1.0)
    with pytest.raises(InputError, match="at least 3 samples"):
        trim_quiescent(t[:2], x[:2])
    with pytest.raises(InputError, match="strictly increasing"):
        trim_quiescent(t[::-1], x)


def test_compress_slow_keeps_the_path_and_speeds_up_slow_stretches():
    from cbopt.dmp.trim import compress_slow

    t = np.linspace(0.0, 4.0, 4001)
    # a fast move, then a slow exponential approach (a CB convergence tail)
    x = np.where(t < 1.0, t, 1.0 + 0.2 * (1.0 - np.exp(-(t - 1.0))))[:, None]
    out = compress_slow(t, x, speed_floor=0.5, max_speedup=4.0)
    assert np.array_equal(out.x, x) and np.array_equal(out.index, np.arange(t.size))
    assert np.all(np.diff(out.t) > 0) and out.t[0] == t[0]
    # every interval is played between 1× and 4× faster
    shrink = np.diff(out.t) / np.diff(t)
    assert np.all(shrink >= 0.25 - 1e-12) and np.all(shrink <= 1.0 + 1e-12)
    # on the slow tail the speed is lifted to the floor where the cap allows it
    speed_old = np.abs(np.diff(x[:, 0]) / np.diff(t))
    speed_new = np.abs(np.diff(out.x[:, 0]) / np.diff(out.t))
    tail = (t[:-1] > 1.01) & (4.0 * speed_old > 0.5)
    assert np.allclose(speed_new[tail], 0.5, rtol=1e-2)
    assert np.isclose(out.map_time(1.0), 1.0, atol=2e-3)  # the fast part keeps its time
    assert out.t[-1] < t[-1]


def test_compress_slow_bad_input():
    from cbopt.dmp.trim import compress_slow

    t = np.linspace(0, 1, 10)
    with pytest.raises(InputError, match="max_speedup"):
        compress_slow(t, t[:, None], speed_floor=1.0, max_speedup=0.5)
    with pytest.raises(InputError, match="speed_floor"):
        compress_slow(t, t[:, None], speed_floor=0.0)

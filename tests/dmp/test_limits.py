"""Limit-aware generalisation: a DMP run faster than its limits allow is reported, or slowed
(uniformly or only where a bound binds) so that it stays within them on the same path."""

from __future__ import annotations

import numpy as np
import pytest

from cbopt.dmp import DMP
from cbopt.dmp.limits import LimitViolation, MotionLimits
from cbopt.errors import InputError, LimitError, UnknownNameError


@pytest.fixture(scope="module")
def swing(arm):
    """A DMP of a 1.2 s swing of the two-link arm (peak speed ≈ 2.2 rad/s, limit 4)."""
    t = np.linspace(0.0, 1.2, 601)
    r = t / 1.2
    span = np.array([1.4, -1.1])
    x = arm.q0 + np.outer(10 * r**3 - 15 * r**4 + 6 * r**5, span)
    return DMP(2, n_basis=40).fit(t, x)


@pytest.mark.parametrize("scale", [0.5, 0.25])
def test_without_scaling_the_violations_are_reported(arm, swing, scale):
    limits = MotionLimits.of(arm, "arm")
    fast = swing.rollout(tau=scale * swing.tau, dt=1e-3, limits=limits)
    assert fast.time_scale == 1.0
    peak = np.abs(fast.v).max(axis=0)
    assert (peak > limits.velocity).any()  # too fast for the arm …
    speeding = [v for v in fast.violations if v.kind == "velocity"]
    assert speeding and isinstance(speeding[0], LimitViolation)  # … and said so
    for v in speeding:
        j = limits.names.index(v.dof)
        assert (
            abs(v.peak) == pytest.approx(np.abs(fast.v[:, j]).max(), rel=1e-9)
            or abs(v.peak) > limits.velocity[j]
        )
        assert abs(v.bound) == limits.velocity[j] and v.start <= v.peak_time <= v.end


@pytest.mark.parametrize("scale", [0.5, 0.25])
def test_uniform_scaling_keeps_the_path_and_the_speed_limit(arm, swing, scale):
    limits = MotionLimits.of(arm, "arm")
    free = swing.rollout(tau=scale * swing.tau, dt=1e-3)
    kept = swing.rollout(tau=scale * swing.tau, dt=1e-3, limits=limits, time_scaling="uniform")
    assert kept.violations == () and kept.time_scale > 1.0
    assert (np.abs(kept.v).max(axis=0) <= limits.velocity * 1.01).all()
    # time-normalised, the stretched movement is the unconstrained one
    u = np.linspace(0.0, 1.0, 500)
    for j in range(2):
        a = np.interp(u, free.t / free.t[-1], free.x[:, j])
        b = np.interp(u, kept.t / kept.t[-1], kept.x[:, j])
        assert np.abs(a - b).max() < 1e-2
    assert kept.duration == pytest.approx(free.duration * kept.time_scale, abs=2e-3)


@pytest.mark.parametrize("scale", [0.5, 0.25])
def test_local_slowing_binds_only_where_needed(arm, swing, scale):
    limits = MotionLimits.of(arm, "arm")
    free = swing.rollout(tau=scale * swing.tau, dt=1e-3)
    kept = swing.rollout(tau=scale * swing.tau, dt=1e-3, limits=limits, time_scaling="local")
    assert [v for v in kept.violations if v.kind == "velocity"] == []
    assert (np.abs(kept.v).max(axis=0) <= limits.velocity * 1.01).all()
    uniform = swing.rollout(tau=scale * swing.tau, dt=1e-3, limits=limits,
                            time_scaling="uniform")  # fmt: skip
    assert 1.0 < kept.time_scale < uniform.time_scale  # slower, but less than uniformly
    # the same path: at every phase, the positions of the unconstrained rollout
    for j in range(2):
        at_phase = np.interp(-kept.s, -free.s, free.x[:, j])
        assert np.abs(kept.x[:, j] - at_phase).max() < 1e-3
    # where nothing binds (the first and last samples), it plays at the movement's own pace
    np.testing.assert_allclose(kept.x[:20], free.x[:20], atol=1e-9)


def test_limits_check_positions_and_their_inputs(arm, ubot, swing):
    limits = MotionLimits.of(arm, "arm")
    with pytest.raises(LimitError, match=r"goal: elbow = 2\.9 outside \[-2\.6, 2\.6\]"):
        swing.rollout(goal=[0.0, 2.9], limits=limits)
    with pytest.raises(LimitError, match="look like degrees"):
        swing.rollout(goal=[-20.0, 45.0], limits=limits)
    with pytest.raises(InputError, match="needs limits"):
        swing.rollout(time_scaling="uniform")
    with pytest.raises(UnknownNameError, match="did you mean 'local'"):
        swing.rollout(limits=limits, time_scaling="lokal")
    with pytest.raises(InputError, match="MotionLimits of 2 DOF"):
        swing.rollout(limits=MotionLimits.of(ubot, "left_arm"))
    with pytest.raises(InputError, match="one-DOF joints"):
        MotionLimits.of(ubot, "wheels")
    wheel_free = MotionLimits.of(ubot, "arms", acceleration=30.0)
    assert wheel_free.n_dof == 8 and (wheel_free.acceleration == 30.0).all()
    with pytest.raises(InputError, match="lower position limit exceeds"):
        MotionLimits([1.0], [0.0], [1.0], [1.0])
    with pytest.raises(InputError, match="velocity limits must be > 0"):
        MotionLimits([0.0], [1.0], [0.0], [1.0])


def test_an_online_run_with_limits_slows_its_phase(arm, swing):
    limits = MotionLimits.of(arm, "arm")
    run = swing.start(tau=0.25 * swing.tau, limits=limits)
    free = swing.start(tau=0.25 * swing.tau)
    speeds, steps = [], 0
    while run.movement_time < run.tau and steps < 20000:
        speeds.append(np.abs(run.step(1e-3).v) / limits.velocity)
        steps += 1
    assert max(np.max(s) for s in speeds) <= 1.0 + 1e-2  # within the speed limit
    assert steps * 1e-3 > 1.2 * run.tau  # it took longer than the unconstrained τ
    fast = max(np.max(np.abs(free.step(1e-3).v) / limits.velocity) for _ in range(300))
    assert fast > 1.5  # the same run without limits is too fast
    with pytest.raises(LimitError, match="goal"):
        swing.start(goal=[0.0, 3.0], limits=limits)

"""DMPs in sequence: each starts from the state the previous one ended in, without a
velocity jump, offline and online."""

from __future__ import annotations

import json

import numpy as np
import pytest

from cbopt.dmp import DMP, DMPSequence
from cbopt.errors import InputError


def reach(x0, goal, duration):
    t = np.linspace(0.0, duration, 600)
    r = t / duration
    mj = 10 * r**3 - 15 * r**4 + 6 * r**5
    bump = np.sin(np.pi * r) ** 2
    x = np.asarray(x0) + np.outer(mj, np.subtract(goal, x0)) + 0.1 * np.outer(bump, [1.0, -1.0])
    return DMP(2).fit(t, x)


@pytest.fixture(scope="module")
def legs():
    return [reach([0, 0], [0.5, 0.2], 0.8), reach([0.5, 0.2], [0.1, 0.7], 1.2),
            reach([0.1, 0.7], [0.0, 0.0], 0.6)]  # fmt: skip


@pytest.mark.parametrize("switch", [1.0, 0.8])
def test_one_dmps_end_state_starts_the_next_without_a_velocity_jump(legs, switch):
    seq = DMPSequence(legs, switch=switch)
    roll = seq.rollout(dt=1e-3)
    starts = [e.t for e in roll.events if e.kind == "segment"]
    assert len(starts) == 3 and starts[0] == 0.0
    dv = np.abs(np.diff(roll.v, axis=0)).max(axis=1)
    bound = np.abs(roll.a).max() * 1e-3 * 1.01  # no step larger than the largest ẍ·dt
    assert dv.max() <= bound
    for t_switch in starts[1:]:  # at each junction in particular
        k = int(np.searchsorted(roll.t, t_switch))
        assert np.abs(roll.v[k + 1] - roll.v[k]).max() <= bound
    np.testing.assert_allclose(roll.x[-1], legs[-1].goal, atol=1e-2)
    assert np.all(np.diff(roll.t) > 0)
    if switch == 1.0:  # each leg passes its own goal at its end
        for t_switch, dmp in zip(starts[1:], legs[:-1], strict=True):
            k = int(np.searchsorted(roll.t, t_switch))
            np.testing.assert_allclose(roll.x[k], dmp.goal, atol=1e-2)


def test_online_the_same_sequence(legs):
    seq = DMPSequence(legs)
    roll = seq.rollout(dt=1e-3)
    run = seq.start()
    online = [run.step(1e-3).x.copy() for _ in range(roll.n_steps - 1)]
    assert run.segment == 2
    np.testing.assert_allclose(np.array(online), roll.x[1:], atol=2e-3)
    velocities = []
    run = seq.start()
    while not run.finished:
        velocities.append(run.step(1e-3).v.copy())
    assert np.abs(np.diff(np.array(velocities), axis=0)).max() <= np.abs(roll.a).max() * 1.1e-3


def test_round_trip_and_bad_input(legs):
    seq = DMPSequence(legs, switch=0.9)
    back = DMPSequence.from_dict(json.loads(json.dumps(seq.to_dict())))
    assert np.array_equal(back.rollout().x, seq.rollout().x) and back.switch == 0.9
    with pytest.raises(InputError, match="fitted DMPs"):
        DMPSequence([])
    with pytest.raises(InputError, match="fitted DMPs"):
        DMPSequence([legs[0], DMP(2)])
    with pytest.raises(InputError, match="one n_dof"):
        DMPSequence([legs[0], DMP(3).fit(np.linspace(0, 1, 100), np.zeros((100, 3)))])
    with pytest.raises(InputError, match="switch"):
        DMPSequence(legs, switch=0.0)
    with pytest.raises(InputError, match="format"):
        DMPSequence.from_dict({"format": "x"})

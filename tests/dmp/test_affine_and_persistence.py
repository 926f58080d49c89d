"""The rollout is exactly affine in the weights; to_dict/from_dict round-trips bit for bit."""

from __future__ import annotations

import json

import numpy as np
import pytest

from cbopt.dmp import DMP, AffineRollout
from cbopt.errors import InputError, ShapeError


@pytest.mark.parametrize(
    "kwargs",
    [{}, {"goal_shift": 0.1, "tau": 1.7, "duration": 2.5}, {"x0_shift": -0.2, "dt": 4e-3}],
)
def test_affine_map_equals_the_rollout(fitted, kwargs):
    kw = dict(kwargs)
    if "goal_shift" in kw:
        kw["goal"] = fitted.goal + kw.pop("goal_shift")
    if "x0_shift" in kw:
        kw["x0"] = fitted.x0 + kw.pop("x0_shift")
    roll = fitted.rollout(**kw)
    amap = fitted.affine_rollout(**kw)
    assert isinstance(amap, AffineRollout)
    assert amap.Sx.shape == (roll.n_steps, fitted.n_basis) and amap.ox.shape == roll.x.shape
    np.testing.assert_array_equal(amap.t, roll.t)
    np.testing.assert_array_equal(amap.s, roll.s)
    x, v, a = amap.evaluate(fitted.weights)
    np.testing.assert_allclose(x, roll.x, rtol=0, atol=1e-11)
    np.testing.assert_allclose(v, roll.v, rtol=0, atol=1e-10)
    np.testing.assert_allclose(a, roll.a, rtol=0, atol=1e-8)


def test_the_map_holds_for_any_weights(fitted, rng):
    amap = fitted.affine_rollout()
    other = DMP.from_dict(fitted.to_dict())
    for _ in range(2):
        w = rng.normal(scale=5.0, size=(7, fitted.n_basis))
        other.weights = w
        np.testing.assert_allclose(amap.evaluate(w)[0], other.rollout().x, rtol=0, atol=1e-10)
    # affine, not merely close: x(w1 + w2) − x(w2) = x(w1) − x(0)
    w1, w2 = rng.normal(size=(2, 7, fitted.n_basis))
    lhs = amap.evaluate(w1 + w2)[0] - amap.evaluate(w2)[0]
    np.testing.assert_allclose(lhs, amap.evaluate(w1)[0] - amap.ox, atol=1e-12)
    with pytest.raises(ShapeError, match=r"weights must have shape \(7, 50\)"):
        amap.evaluate(np.zeros((7, 3)))


def test_round_trip_through_json_is_bit_for_bit(fitted):
    text = json.dumps(fitted.to_dict())
    back = DMP.from_dict(json.loads(text))
    assert repr(back) == repr(fitted)
    a, b = (
        fitted.rollout(goal=fitted.goal + 0.1, tau=1.5),
        back.rollout(goal=fitted.goal + 0.1, tau=1.5),
    )
    for name in ("t", "x", "v", "a", "s"):
        np.testing.assert_array_equal(getattr(a, name), getattr(b, name))
    mine, theirs = fitted.start(), back.start()
    for _ in range(10):
        np.testing.assert_array_equal(mine.step(1e-3).x, theirs.step(1e-3).x)


def test_unfitted_dmps_round_trip_and_run_from_explicit_arguments():
    dmp = DMP(2, n_basis=5, K=100.0, D=15.0)
    back = DMP.from_dict(json.loads(json.dumps(dmp.to_dict())))
    assert not back.is_fitted and back.D == 15.0 and back.x0 is None
    roll = back.rollout(np.zeros(2), np.ones(2), tau=1.0, dt=1e-2, duration=3.0)
    np.testing.assert_allclose(roll.x[-1], 1.0, atol=1e-3)  # the bare spring reaches the goal


def test_bad_descriptions_are_rejected(fitted):
    with pytest.raises(InputError, match=r"format 'cbopt\.dmp\.DMP/1'"):
        DMP.from_dict({"format": "other"})
    with pytest.raises(InputError, match="format"):
        DMP.from_dict([1, 2])
    data = fitted.to_dict()
    del data["weights"]
    with pytest.raises(InputError, match="lacks the entry 'weights'"):
        DMP.from_dict(data)
    data = fitted.to_dict()
    data["weights"] = data["weights"][:3]
    with pytest.raises(ShapeError, match="weights"):
        DMP.from_dict(data)

"""Bad input gets a CBOptError that says what was wrong and what was expected."""

from __future__ import annotations

import numpy as np
import pytest

from cbopt.dmp import DMP
from cbopt.errors import CBOptError, InputError, NonFiniteError, ShapeError, UnknownNameError


@pytest.fixture
def data(demo):
    t, x, _, _ = demo
    return t.copy(), x.copy()


@pytest.mark.parametrize("bad", [np.nan, np.inf, -np.inf])
def test_non_finite_samples(data, bad):
    t, x = data[0], data[1].copy()
    x[10, 3] = bad
    with pytest.raises(NonFiniteError, match=r"x must be finite, got .* at index \(10, 3\)"):
        DMP(7).fit(t, x)
    t2 = t.copy()
    t2[5] = bad
    with pytest.raises(NonFiniteError, match="t must be finite"):
        DMP(7).fit(t2, x)
    xd = np.zeros_like(x)
    xd[0, 0] = bad
    with pytest.raises(NonFiniteError, match="xd must be finite"):
        DMP(7).fit(t, data[1], xd=xd)


def test_fewer_samples_than_basis_functions(data):
    t, x = data
    with pytest.raises(InputError, match="has 30 samples, fewer than the 50 basis functions"):
        DMP(7).fit(t[:30], x[:30])
    DMP(7, n_basis=20).fit(t[::40], x[::40])  # 25 samples suffice for 20 Gaussians


def test_non_monotonic_time(data):
    t, x = data
    t[500] = t[499]
    with pytest.raises(InputError, match=r"t must be strictly increasing; t\[500\]"):
        DMP(7).fit(t, x)
    with pytest.raises(InputError, match="strictly increasing"):
        DMP(7).fit(t[::-1], x)


def test_shape_mismatches(data):
    t, x = data
    with pytest.raises(ShapeError, match=r"x must have shape \(1000, 7\), got \(1000, 6\)"):
        DMP(7).fit(t, x[:, :6])
    with pytest.raises(ShapeError, match=r"x must have shape \(999, 7\)"):
        DMP(7).fit(t[:-1], x)
    with pytest.raises(ShapeError, match=r"xdd must have shape \(1000, 7\)"):
        DMP(7).fit(t, x, xd=np.zeros_like(x), xdd=np.zeros((1000, 2)))
    with pytest.raises(ShapeError, match=r"t must have shape \(n,\)"):
        DMP(7).fit(np.zeros((3, 3)), x)
    dmp = DMP(7).fit(t, x)
    with pytest.raises(ShapeError, match=r"goal must have shape \(7,\), got \(3,\)"):
        dmp.rollout(goal=np.zeros(3))
    with pytest.raises(ShapeError, match="x0 must have shape"):
        dmp.start(x0=np.zeros(8))
    with pytest.raises(ShapeError, match=r"weights must have shape \(7, 50\)"):
        dmp.weights = np.zeros((50, 7))


@pytest.mark.parametrize("tau", [0.0, -1.0, np.nan, np.inf])
def test_non_positive_time_scale(data, tau):
    dmp = DMP(7).fit(*data)
    with pytest.raises(InputError, match="tau must be finite and > 0"):
        dmp.rollout(tau=tau)
    with pytest.raises(InputError, match="tau must be finite and > 0"):
        dmp.affine_rollout(tau=tau)
    with pytest.raises(InputError, match="tau must be finite and > 0"):
        dmp.start(tau=tau)


def test_other_arguments(data):
    t, x = data
    for kwargs, pattern in (
        (
            {"method": "sgd"},
            r"unknown fit method 'sgd'; did you mean 'gd'\? expected one of: rollout, lstsq, gd",
        ),
        ({"ridge": -1.0}, "ridge must be finite and ≥ 0"),
        ({"rest_tail": -0.1}, "rest_tail must be finite and ≥ 0"),
    ):
        with pytest.raises(CBOptError, match=pattern):
            DMP(7).fit(t, x, **kwargs)
    with pytest.raises(UnknownNameError):
        DMP(7).fit(t, x, method="sgd")
    with pytest.raises(InputError, match="either a Trajectory or the arrays"):
        from cbopt.trajectory import Trajectory

        DMP(7).fit(Trajectory.from_positions(t, x), x)
    with pytest.raises(InputError, match="needs the positions x"):
        DMP(7).fit(t)
    for kwargs, pattern in (
        ({"n_dof": 0}, "n_dof must be an integer ≥ 1"),
        ({"n_dof": 2, "K": -1.0}, "K must be finite and > 0"),
        ({"n_dof": 2, "D": 0.0}, "D must be finite and > 0"),
        ({"n_dof": 2, "alpha": np.nan}, "alpha must be finite and > 0"),
        ({"n_dof": 2, "n_basis": 1}, "n_basis must be an integer ≥ 2"),
    ):
        with pytest.raises(InputError, match=pattern):
            DMP(**kwargs)
    dmp = DMP(7).fit(t, x)
    for kwargs, pattern in (
        ({"dt": 0.0}, "dt must be finite and > 0"),
        ({"duration": -1.0}, "duration must be finite and > 0"),
        ({"dt": 1e-9, "duration": 100.0}, r"samples .* is 100,000,000,001, more than"),
    ):
        with pytest.raises(InputError, match=pattern):
            dmp.rollout(**kwargs)
    with pytest.raises(InputError, match="give dt"):
        DMP(2).rollout(np.zeros(2), np.ones(2), tau=1.0)

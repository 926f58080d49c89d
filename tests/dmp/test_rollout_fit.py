"""The rollout fit (the default): least squares on the movement itself through the affine map,
exact, one factorisation for every DOF, reproducing on uneven grids and through given
derivatives that are not the positions'."""

from __future__ import annotations

import numpy as np
import pytest

from cbopt.dmp import DMP, RolloutFitSettings
from cbopt.dmp.affine import affine_map
from cbopt.dmp.dmp import DEFAULT_FIT_METHOD
from cbopt.errors import CBOptError, InputError

from .conftest import smooth_demo


def fit_grid(dmp: DMP, n: int) -> np.ndarray:
    """The grid the rollout fit minimises on: the demonstration's and its rest tail."""
    n_rest = dmp.fit_info.n_rest
    return dmp.dt * np.arange(n + n_rest)


def test_the_rollout_fit_is_the_default_and_minimises_the_rollouts_error(demo):
    t, x, _, _ = demo
    assert DEFAULT_FIT_METHOD == "rollout"
    dmp = DMP(7).fit(t, x)
    assert dmp.fit_info.method == "rollout"
    grid = fit_grid(dmp, t.size)
    amap = affine_map(dmp.basis, K=dmp.K, D=dmp.D, alpha=dmp.alpha, x0=dmp.x0, goal=dmp.goal,
                      v0=dmp.v0, tau=dmp.tau, t=grid)  # fmt: skip
    target = np.vstack([x, np.tile(dmp.goal, (grid.size - t.size, 1))])
    reference = np.linalg.lstsq(amap.Sx, target - amap.ox, rcond=None)[0].T
    scale = np.abs(reference).max()
    np.testing.assert_allclose(dmp.weights, reference, rtol=0, atol=1e-6 * scale)
    residual = amap.evaluate(dmp.weights)[0] - target
    assert dmp.fit_info.cost == pytest.approx((residual**2).sum(), rel=1e-9)
    assert np.abs(amap.Sx.T @ residual).max() <= 1e-8 * np.abs(amap.Sx.T @ target).max()
    # the rollout is the fitted movement: the same positions as the affine map
    np.testing.assert_allclose(dmp.rollout().x, amap.evaluate(dmp.weights)[0][: t.size],
                               atol=1e-12)  # fmt: skip


def test_the_rollout_fit_reproduces_better_than_the_forcing_fit(demo):
    """On the smooth 7-DOF reach: 4× lower RMSE with 50 Gaussians, 20× with 100
    (measured 1.7e-6 vs 7.3e-6 rad, 1.7e-7 vs 4.0e-6 rad)."""
    t, x, _, _ = demo
    for n_basis, factor in ((50, 3.0), (100, 10.0)):
        rollout = DMP(7, n_basis).fit(t, x).fit_info
        forcing = DMP(7, n_basis).fit(t, x, method="lstsq").fit_info
        assert rollout.reproduction_rmse * factor < forcing.reproduction_rmse
        assert rollout.reproduction_max < forcing.reproduction_max


def test_given_derivatives_that_are_not_the_positions_do_not_reach_the_rollout(demo):
    """Velocities and accelerations off by a smooth drift (as a recorded motor command's
    can be): the forcing-term fit follows them away from the positions, the rollout fit
    uses the positions (and the initial velocity) alone."""
    t, x, xd, xdd = demo
    bend = np.sin(2 * np.pi * t)[:, None] * np.linspace(0.5, 1.5, 7)
    forcing = DMP(7).fit(t, x, xd=xd, xdd=xdd + 5 * bend, method="lstsq", reproduction_tol=1.0)
    rollout = DMP(7).fit(t, x, xd=xd, xdd=xdd + 5 * bend)
    assert forcing.fit_info.reproduction_rmse > 1e-2
    assert rollout.fit_info.reproduction_rmse < 1e-5


def test_non_uniform_grids_fit_as_well_as_the_uniform_one():
    """Random spacings of 0.2–2 ms over a smooth known movement: the fit through the spline
    resampling reproduces it with the RMSE of the fit on a uniform grid of as many samples
    (within 10 %), measured at the rollout's own samples against the known movement."""
    for seed in range(3):
        rng = np.random.default_rng(seed)
        t = np.concatenate([[0.0], np.cumsum(rng.uniform(2e-4, 2e-3, 2000))])
        t = t[t <= 1.0]
        duration = float(t[-1])
        uniform = np.linspace(0.0, duration, t.size)

        def rmse(dmp: DMP, duration: float = duration) -> float:
            roll = dmp.rollout()
            truth = smooth_demo(t=np.minimum(roll.t, duration), duration=duration)[1]
            return float(np.sqrt(np.mean((roll.x - truth) ** 2)))

        for method in ("rollout", "lstsq"):
            even = DMP(7).fit(uniform, smooth_demo(t=uniform, duration=duration)[1],
                              method=method)  # fmt: skip
            uneven = DMP(7).fit(t, smooth_demo(t=t, duration=duration)[1], method=method)
            assert uneven.fit_info.resampled and not even.fit_info.resampled
            if method == "rollout":
                assert rmse(uneven) == pytest.approx(rmse(even), rel=0.1)
            else:  # the spline's derivatives are better than the uniform grid's differences
                assert rmse(uneven) <= 1.1 * rmse(even)
            assert uneven.fit_info.reproduction_rmse == pytest.approx(rmse(uneven), rel=0.1)


def test_derivative_weights_trade_positions_for_derivatives(demo):
    t, x, xd, xdd = demo
    plain = DMP(7).fit(t, x, xd=xd, xdd=xdd)
    weights = RolloutFitSettings(velocity_weight=1e-2, acceleration_weight=1e-4)
    smooth = DMP(7).fit(t, x, xd=xd, xdd=xdd, rollout=weights)

    def acc_error(dmp: DMP) -> float:
        return float(np.sqrt(np.mean((dmp.rollout().a - xdd) ** 2)))

    assert acc_error(smooth) < acc_error(plain)
    assert smooth.fit_info.reproduction_rmse > plain.fit_info.reproduction_rmse
    assert smooth.fit_info.cost > plain.fit_info.cost  # it includes the derivative terms
    ridged = DMP(7).fit(t, x, ridge=1e-3)
    assert np.abs(ridged.weights).sum() < np.abs(plain.weights).sum()


def test_bad_rollout_settings_are_named(demo):
    t, x, _, _ = demo
    for bad in ({"velocity_weight": -1.0}, {"acceleration_weight": float("nan")},
                {"velocity_weight": "1"}):  # fmt: skip
        with pytest.raises(InputError, match="must be"):
            RolloutFitSettings(**bad)
    with pytest.raises(CBOptError, match="rollout must be RolloutFitSettings"):
        DMP(7).fit(t, x, rollout={"velocity_weight": 1.0})
    with pytest.raises(InputError, match="method is 'lstsq'"):
        DMP(7).fit(t, x, method="lstsq", rollout=RolloutFitSettings(velocity_weight=1.0))

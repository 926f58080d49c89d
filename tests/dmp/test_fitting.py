"""The forcing-term fit: least squares solves J exactly, gradient descent reaches the same
weights."""

from __future__ import annotations

import numpy as np
import pytest

from cbopt.dmp import DMP, GDSettings
from cbopt.dmp.basis import phase
from cbopt.dmp.fitting import FiniteDifference, forcing_target, solve_gd, solve_lstsq
from cbopt.errors import FitWarning, InputError, SolverError


def raw_problem(dmp: DMP, t, x):
    """The report's J over the demonstration alone: features Φ and targets F."""
    tau = t[-1] - t[0]
    s = phase(t - t[0], tau, dmp.alpha)
    xd = np.gradient(x, t, axis=0, edge_order=2)
    xdd = np.gradient(xd, t, axis=0, edge_order=2)
    v, vdot = tau * xd, tau * xdd  # the report's scaled velocity and its derivative
    target = (tau * vdot + dmp.D * v) / dmp.K - (x[-1] - x) + np.outer(s, x[-1] - x[0])
    return dmp.basis.design(s), target


def test_lstsq_solves_the_reports_objective_exactly(demo):
    t, x, _, _ = demo
    dmp = DMP(7).fit(t, x, method="lstsq", rest_tail=0.0)
    phi, target = raw_problem(dmp, t, x)
    reference = np.linalg.lstsq(phi, target, rcond=None)[0].T
    np.testing.assert_allclose(
        dmp.weights, reference, rtol=1e-8, atol=1e-8 * np.abs(reference).max()
    )
    residual = phi @ dmp.weights.T - target
    assert dmp.fit_info.cost == pytest.approx((residual**2).sum(), rel=1e-9)
    gradient = phi.T @ residual
    assert np.abs(gradient).max() <= 1e-9 * np.abs(phi.T @ target).max()


def test_gradient_descent_reaches_the_same_weights(demo):
    t, x, _, _ = demo
    for ridge in (0.0, 1e-3):
        ls = DMP(7).fit(t, x, method="lstsq", ridge=ridge)
        gd = DMP(7).fit(t, x, method="gd", ridge=ridge)
        assert gd.fit_info.method == "gd" and gd.fit_info.iterations > 1
        scale = np.abs(ls.weights).max()
        np.testing.assert_allclose(gd.weights, ls.weights, rtol=0, atol=1e-8 * scale)
        np.testing.assert_allclose(gd.rollout().x, ls.rollout().x, rtol=0, atol=1e-9)
        assert gd.fit_info.cost == pytest.approx(ls.fit_info.cost, rel=1e-9)


def test_gradient_descent_reports_non_convergence(demo):
    t, x, _, _ = demo
    with pytest.raises(SolverError, match=r"did not reach tol=1e-12 in 3 iterations.*lstsq"):
        DMP(7).fit(t, x, method="gd", gd=GDSettings(max_iter=3))
    for bad in ({"max_iter": 0}, {"tol": 0.0}, {"tol": float("nan")}):
        with pytest.raises(InputError):
            GDSettings(**bad)


def test_ridge_trades_fit_for_smaller_weights(demo):
    t, x, _, _ = demo
    plain, ridged = DMP(7).fit(t, x, method="lstsq"), DMP(7).fit(t, x, method="lstsq", ridge=0.1)
    assert np.abs(ridged.weights).sum() < np.abs(plain.weights).sum()
    assert ridged.fit_info.rms_residual > plain.fit_info.rms_residual
    assert ridged.fit_info.ridge == 0.1
    # a ridge so strong that the movement leaves its demonstration is said so
    with pytest.warns(FitWarning, match="does not reproduce its demonstration"):
        strong = DMP(7).fit(t, x, method="lstsq", ridge=1.0)
    assert not strong.fit_info.reproduces and strong.fit_info.reproduction_error > 0.1


def test_singular_problems_get_the_minimum_norm_solution():
    rng = np.random.default_rng(3)
    phi = rng.normal(size=(40, 6))
    phi[:, 5] = phi[:, 4]  # two identical features
    target = rng.normal(size=(40, 2))
    w = solve_lstsq(phi, target)
    np.testing.assert_allclose(w, np.linalg.lstsq(phi, target, rcond=None)[0], atol=1e-10)
    w_gd, _ = solve_gd(phi, target, settings=GDSettings(max_iter=100_000, tol=1e-10))
    np.testing.assert_allclose(phi @ w_gd, phi @ w, atol=1e-8)  # same fit, any minimiser


def test_finite_differences_match_numpy_gradient_on_a_jittered_grid():
    rng = np.random.default_rng(0)
    t = np.cumsum(rng.uniform(0.5, 1.5, 60)) * 1e-2
    y = np.stack([np.sin(3 * t), t**2, np.exp(t)], axis=1)
    np.testing.assert_allclose(
        FiniteDifference(t)(y), np.gradient(y, t, axis=0, edge_order=2), atol=1e-12
    )
    quadratic = 2 * t**2 - t
    np.testing.assert_allclose(FiniteDifference(t)(quadratic[:, None])[:, 0], 4 * t - 1, atol=1e-10)


def test_forcing_target_is_the_reports_formula():
    rng = np.random.default_rng(1)
    x, xd, xdd = rng.normal(size=(3, 5, 2))
    s, x0, g, tau, K, D = rng.uniform(0.1, 1, 5), x[0], x[-1], 1.7, 100.0, 20.0
    got = forcing_target(x, xd, xdd, s, x0=x0, goal=g, tau=tau, K=K, D=D)
    v, vdot = tau * xd, tau * xdd
    np.testing.assert_allclose(got, (tau * vdot + D * v) / K - (g - x) + np.outer(s, g - x0))

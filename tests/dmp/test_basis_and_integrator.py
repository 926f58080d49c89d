"""Canonical system, Gaussian basis and the exact spring–damper discretisation."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from cbopt.dmp import DMP
from cbopt.dmp.basis import DEFAULT_ALPHA, DEFAULT_OVERLAP, Basis, phase
from cbopt.dmp.integrate import discretise, integrate
from cbopt.errors import InputError


def test_phase_solves_the_canonical_system():
    t = np.linspace(0, 2, 2001)
    s = phase(t, 1.3, 4.0)
    assert s[0] == 1.0
    np.testing.assert_allclose(1.3 * np.gradient(s, t, edge_order=2), -4.0 * s, atol=2e-5)
    assert phase(1.3, 1.3, DEFAULT_ALPHA) == pytest.approx(0.01)


def test_centres_evenly_in_time_and_widths_from_the_overlap():
    basis = Basis.evenly_in_time(10, alpha=3.0, overlap=0.3)
    times = -np.log(basis.centres) / 3.0
    np.testing.assert_allclose(np.diff(times), 1 / 9)
    c, h = basis.centres, basis.widths
    np.testing.assert_allclose(np.exp(-h[:-1] * (c[1:] - c[:-1]) ** 2), 0.3)
    assert h[-1] == h[-2] and pytest.approx(math.exp(-2)) == DEFAULT_OVERLAP


def test_features_are_normalised_and_finite_far_outside_the_centres():
    basis = Basis.evenly_in_time(200)  # narrow Gaussians: every ψ underflows far away
    s = np.array([3.0, 1.0, 0.5, 0.01, 1e-3, 1e-8, 1e-30])
    phi = basis.design(s)
    assert np.isfinite(phi).all()
    np.testing.assert_allclose(phi.sum(axis=1), s, rtol=1e-12)  # Σ_i φ_i(s) = s
    direct = np.exp(-basis.widths * (s[2:4, None] - basis.centres) ** 2)
    np.testing.assert_allclose(
        phi[2:4], direct / direct.sum(1, keepdims=True) * s[2:4, None], atol=1e-12
    )
    out = np.empty(basis.n_basis)
    for k, sk in enumerate(s):
        basis.features_into(float(sk), out)
        np.testing.assert_allclose(out, phi[k], rtol=1e-10, atol=1e-40)  # design floors at e^-100
    # long rollouts keep converging instead of producing NaN
    roll = DMP(1, n_basis=200).rollout([0.0], [1.0], tau=1.0, dt=1e-2, duration=20.0)
    assert np.isfinite(roll.x).all() and abs(roll.x[-1, 0] - 1.0) < 1e-9


def test_basis_validation():
    with pytest.raises(InputError, match="n_basis must be an integer ≥ 2"):
        Basis.evenly_in_time(1)
    with pytest.raises(InputError, match=r"overlap must lie in \(0, 1\)"):
        Basis.evenly_in_time(5, overlap=1.0)
    with pytest.raises(InputError, match="strictly decreasing"):
        Basis([0.5, 1.0], [1.0, 1.0])
    with pytest.raises(InputError, match="widths must be > 0"):
        Basis([1.0, 0.5], [1.0, 0.0])
    with pytest.raises(InputError, match="do not overlap"):
        Basis([1.0, 0.5], [1e4, 1e4])


def test_first_order_hold_step_is_exact_for_a_linear_attractor():
    """For u linear in time the discretisation has no error at all: compare with a tight
    adaptive integration of the ODE."""
    K, D, tau, h = 156.25, 25.0, 0.8, 0.05
    u0, u1 = 0.3, -0.4
    rhs = lambda t, z: [z[1], (K * (u0 + (u1 - u0) * t / h - z[0]) - D * tau * z[1]) / tau**2]  # noqa: E731
    ref = solve_ivp(rhs, (0, h), [0.1, 2.0], rtol=1e-12, atol=1e-13).y[:, -1]
    disc = discretise(K, D, tau, h)
    got = disc.transition @ [0.1, 2.0] + disc.b0 * u0 + disc.b1 * u1
    np.testing.assert_allclose(got, ref, rtol=0, atol=1e-10)
    acc = disc.step_matrix @ [0.1, 2.0, u0, u1]
    np.testing.assert_allclose(acc[:2], got, atol=1e-14)
    assert acc[2] == pytest.approx((K * (u1 - got[0]) - D * tau * got[1]) / tau**2)
    swapped = disc.step_matrix_swapped @ [0.1, 2.0, u1, u0]
    np.testing.assert_allclose(swapped, acc, atol=1e-14)


def test_a_step_back_inverts_a_step_forward():
    fwd, back = discretise(100.0, 20.0, 1.0, 1e-3), discretise(100.0, 20.0, 1.0, -1e-3)
    np.testing.assert_allclose(back.transition @ fwd.transition, np.eye(2), atol=1e-14)
    z1 = fwd.transition @ [0.2, -1.0] + fwd.b0 * 0.5 + fwd.b1 * 0.7
    z0 = back.transition @ z1 + back.b0 * 0.7 + back.b1 * 0.5
    np.testing.assert_allclose(z0, [0.2, -1.0], atol=1e-14)


def test_vectorised_integration_equals_the_step_by_step_recursion(rng):
    disc = discretise(156.25, 25.0, 1.3, 1e-3)
    u = np.cumsum(rng.normal(size=(500, 3)), axis=0) * 0.01
    x0, v0 = rng.normal(size=(2, 3))
    x, v = integrate(disc, x0, v0, u)
    z = np.vstack([x0, v0])
    for k in range(499):
        z = disc.transition @ z + np.outer(disc.b0, u[k]) + np.outer(disc.b1, u[k + 1])
        np.testing.assert_allclose(x[k + 1], z[0], atol=1e-11)
        np.testing.assert_allclose(v[k + 1], z[1], atol=1e-10)
    for n in (1, 2, 3):
        xs, vs = integrate(disc, x0, v0, u[:n])
        np.testing.assert_allclose(xs, x[:n], atol=1e-15)
        np.testing.assert_allclose(vs, v[:n], atol=1e-15)


def test_rollout_error_is_the_basis_not_the_integrator(demo):
    """Against a tight adaptive integration of the continuous DMP (forcing term evaluated
    at the exact phase) the rollout's only error is the linear interpolation of the
    attractor within a step: second order in dt, and at 1 kHz a tenth of the reproduction
    error of the forcing-term fit, which is the basis's. (The rollout fit, the default,
    fits the discrete rollout itself and absorbs this error on its own grid.)"""
    t, x = demo[0], demo[1]
    dmp = DMP(7).fit(t, x, method="lstsq")
    w, x0, g, tau, K, D = dmp.weights, dmp.x0, dmp.goal, dmp.tau, dmp.K, dmp.D

    def rhs(time, z):
        s = math.exp(-dmp.alpha * time / tau)
        u = g + (x0 - g) * s + dmp.basis.design(np.array([s]))[0] @ w.T
        pos, vel = z[:7], z[7:]
        return np.concatenate([vel, (K * (u - pos) - D * tau * vel) / tau**2])

    def integrator_error(dt):
        roll = dmp.rollout(dt=dt, duration=0.5)
        z0 = np.concatenate([x0, dmp.v0])
        exact = solve_ivp(rhs, (0, roll.t[-1]), z0, t_eval=roll.t, rtol=1e-11, atol=1e-12)
        return float(np.sqrt(np.mean((roll.x - exact.y[:7].T) ** 2)))

    coarse, fine = integrator_error(2e-3), integrator_error(1e-3)
    assert 3.5 < coarse / fine < 4.5  # O(dt²)
    basis_error = np.sqrt(np.mean((dmp.rollout().x - x) ** 2))
    assert fine < basis_error / 5

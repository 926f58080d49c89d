"""Property tests of the fit on uneven time grids: a fitted DMP either reproduces its
demonstration within the fit's tolerance or says it does not (``fit_info.reproduces`` and
a :class:`~cbopt.errors.FitWarning`) — never a silent wrong movement."""

from __future__ import annotations

import warnings

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from cbopt.dmp import DMP
from cbopt.errors import FitWarning

TOLERANCE = 0.1  # the fit's default: a fraction of each DOF's span


def uneven_grid(rng: np.random.Generator, n: int, ratio: float, duration: float) -> np.ndarray:
    """``n`` strictly increasing times over ``duration`` whose steps span ``ratio``×: random
    log-uniform steps, or (one in three) a grid crowded geometrically at its start."""
    if rng.random() < 1 / 3:
        steps = np.geomspace(1.0, ratio, n - 1)
    else:
        steps = np.exp(rng.uniform(0.0, np.log(ratio), n - 1))
        steps[rng.integers(n - 1)], steps[rng.integers(n - 1)] = 1.0, ratio
    return np.concatenate([[0.0], np.cumsum(steps)]) * (duration / steps.sum())


def smooth_movement(rng: np.random.Generator, t: np.ndarray, n_dof: int) -> np.ndarray:
    """A smooth movement from rest: a minimum-jerk reach plus two slow sinusoids per DOF."""
    u = (t - t[0]) / (t[-1] - t[0])
    reach = 10 * u**3 - 15 * u**4 + 6 * u**5
    x = np.empty((t.size, n_dof))
    for j in range(n_dof):
        a, b = rng.uniform(-0.3, 0.3, 2)
        f1, f2 = rng.uniform(0.5, 2.0, 2)
        x[:, j] = rng.uniform(-1.5, 1.5) * reach + a * np.sin(np.pi * f1 * u) ** 2
        x[:, j] += b * np.sin(np.pi * f2 * u) ** 2 * u
    return x


def independent_error(dmp: DMP, t: np.ndarray, x: np.ndarray) -> float:
    """The largest error of the DMP's rollout at the demonstration's times over each DOF's
    span — computed here on a 4× finer grid than the fit's own check uses."""
    rollout = dmp.rollout(dt=dmp.dt / 4)
    times = t - t[0]
    span = np.ptp(x, axis=0)
    span = np.maximum(span, 0.1 * span.max())
    errors = [np.abs(np.interp(times, rollout.t, rollout.q[:, j]) - x[:, j]).max() / span[j]
              for j in range(x.shape[1])]  # fmt: skip
    return float(max(errors))


def check_fit(t: np.ndarray, x: np.ndarray, n_basis: int) -> bool:
    """Fit; the flag and the warning agree with an independent measurement (± a margin for
    the two grids' interpolation); return whether the fit reproduces."""
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always", FitWarning)
        dmp = DMP(x.shape[1], n_basis=n_basis).fit(t, x)
    info = dmp.fit_info
    warned = any(issubclass(w.category, FitWarning) for w in caught)
    error = independent_error(dmp, t, x)
    assert warned == (not info.reproduces)
    assert info.reproduction_error == pytest.approx(error, rel=0.05, abs=5e-3)
    if info.reproduces:
        assert error <= TOLERANCE + 5e-3  # never a silent wrong movement
    return info.reproduces


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(
    seed=st.integers(0, 2**32 - 1),
    n=st.integers(60, 400),
    ratio=st.floats(1.0, 1000.0),
    duration=st.floats(0.2, 5.0),
    n_dof=st.integers(1, 3),
)
def test_a_fit_reproduces_or_says_it_does_not(seed, n, ratio, duration, n_dof):
    rng = np.random.default_rng(seed)
    t = uneven_grid(rng, n, ratio, duration) + rng.uniform(-1.0, 1.0)
    check_fit(t, smooth_movement(rng, t, n_dof), n_basis=min(50, n))


def test_smooth_movements_on_uneven_grids_are_reproduced():
    """500 seeded smooth demonstrations, steps up to 1000× apart: every one reproduced
    (the issue's audit: 32 of 500 off by more than 10 % with steps up to 30× apart)."""
    rng = np.random.default_rng(2026)
    failures = 0
    for _ in range(500):
        n = int(rng.integers(60, 300))
        t = uneven_grid(rng, n, float(np.exp(rng.uniform(0, np.log(1000)))), 1.0)
        failures += not check_fit(t, smooth_movement(rng, t, 2), n_basis=30)
    assert failures == 0


def test_the_audits_reproducer_ends_at_its_goal():
    t = np.geomspace(1e-3, 1, 200) - 1e-3
    dmp = DMP(1).fit(t, np.sin(np.pi * t / 2))
    assert dmp.fit_info.resampled and dmp.fit_info.reproduces
    assert dmp.rollout(dt=1e-3).q[-1, 0] == pytest.approx(1.0, abs=1e-3)  # was −142.4


def test_a_demonstration_the_basis_cannot_follow_is_flagged():
    """A jump within 0.1 % of the movement, 20 Gaussians: the rollout cannot follow it."""
    t = np.linspace(0.0, 1.0, 400)
    x = np.where(t < 0.5, 0.0, 1.0) + 0.5 * (t > 0.501)
    with pytest.warns(FitWarning, match="does not reproduce its demonstration"):
        dmp = DMP(1, n_basis=20).fit(t, x)
    assert not dmp.fit_info.reproduces and dmp.fit_info.reproduction_error > TOLERANCE

"""The error monitor: exactly the report's test (§4.1), its boundary, and its bad inputs."""

from __future__ import annotations

import numpy as np
import pytest

from cbopt.dmp.monitor import ErrorMonitor
from cbopt.errors import CBOptError, InputError, NonFiniteError, ShapeError


def feed(monitor: ErrorMonitor, errors, n_dof: int = 3) -> list[bool]:
    """Feed scalar error magnitudes as states: x − x' = e · (1, 0, 0 …)."""
    out = []
    for e in errors:
        x = np.zeros(n_dof)
        x[0] = e
        out.append(monitor.update(x, np.zeros(n_dof)))
    return out


def blocked_errors(n_free: int, n_blocked: int, speed: float, noise: float, seed: int = 0):
    """A tracking error that jitters around zero while free, then grows by ``speed`` per
    step once the movement is blocked (the reference runs on, the state stays)."""
    rng = np.random.default_rng(seed)
    free = np.abs(noise * rng.standard_normal(n_free))
    return np.concatenate([free, free[-1] + speed * np.arange(1, n_blocked + 1)])


@pytest.mark.parametrize("k", [1, 5, 40])
def test_a_blocked_movement_is_detected_within_k_plus_2_steps(k):
    n_free, speed = 300, 0.01
    eps = 0.5 * speed * k  # the blocked error passes ε within k steps
    monitor = ErrorMonitor(k, eps)
    hits = feed(monitor, blocked_errors(n_free, 200, speed, noise=5e-4))
    first = hits.index(True)
    assert not any(hits[:n_free])  # no false alarm on the jittering free part
    assert first - (n_free - 1) <= k + 2  # t_b = the last free step
    # the detection is the inequality: at it the window rose by more than ε, monotonically
    window = monitor.errors
    assert window.size == k + 1 and (np.diff(window) >= 0).all()


def test_the_boundary_of_the_inequality():
    k, eps, rise = 10, 0.2, 1e-9
    ramp = np.linspace(0.0, 1.0, k + 1)
    below = feed(ErrorMonitor(k, eps), 0.3 + (eps - rise) * ramp)
    above = feed(ErrorMonitor(k, eps), 0.3 + (eps + rise) * ramp)
    exact = feed(ErrorMonitor(k, eps), [0.0] * k + [eps])  # a rise of exactly ε is not > ε
    assert below == [False] * (k + 1)
    assert above == [False] * k + [True]
    assert exact[-1] is False


def test_the_error_must_not_decrease_inside_the_window():
    k, eps = 8, 0.1
    rising = list(np.linspace(0.0, 1.0, k + 1))
    dip = rising.copy()
    dip[4] = dip[3] - 1e-6  # one fall inside the window
    assert feed(ErrorMonitor(k, eps), rising)[-1] is True
    assert feed(ErrorMonitor(k, eps), dip)[-1] is False
    flat_then_up = [0.5] * k + [0.7]  # equal errors count as non-decreasing
    assert feed(ErrorMonitor(k, eps), flat_then_up)[-1] is True


def test_norm_mode_uses_the_euclidean_norm():
    monitor = ErrorMonitor(2, 0.0)
    for step in range(3):
        monitor.update(np.array([3.0, 4.0]) * step, np.zeros(2))
    np.testing.assert_allclose(monitor.errors, [0.0, 5.0, 10.0])
    assert monitor.increase == pytest.approx(10.0) and monitor.detected


def test_per_dof_mode_sees_one_joint_the_norm_dilutes():
    """One DOF rises steadily while a larger one wobbles down: the norm falls, so only
    the per-DOF test fires, and it names the DOF."""
    k, eps = 5, 0.01
    per_dof, norm = ErrorMonitor(k, eps, mode="per_dof"), ErrorMonitor(k, eps)
    hits = []
    for i in range(k + 1):
        d = np.array([0.003 * i, 1.0 - 0.01 * i, 0.0])
        hits.append((per_dof.update(d, np.zeros(3)), norm.update(d, np.zeros(3))))
    assert hits[-1] == (True, False)
    assert per_dof.triggered.tolist() == [True, False, False]
    assert per_dof.errors.shape == (k + 1, 3)


def test_the_history_holds_the_last_k_plus_1_errors_and_reset_clears_it():
    monitor = ErrorMonitor(3, 1.0)
    feed(monitor, [1.0, 2.0, 3.0, 4.0, 5.0, 6.0])
    np.testing.assert_allclose(monitor.errors, [3.0, 4.0, 5.0, 6.0])
    monitor.reset()
    assert monitor.errors.shape == (0,) and np.isnan(monitor.increase)
    assert feed(monitor, [0.0, 10.0, 20.0]) == [False] * 3  # k + 1 errors needed again


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"k": 0, "epsilon": 0.1}, "k must be an integer ≥ 1"),
        ({"k": 2.5, "epsilon": 0.1}, "k must be an integer ≥ 1"),
        ({"k": True, "epsilon": 0.1}, "k must be an integer ≥ 1"),
        ({"k": 3, "epsilon": -1e-3}, "epsilon must be finite and ≥ 0"),
        ({"k": 3, "epsilon": float("nan")}, "epsilon must be finite"),
        ({"k": 3, "epsilon": 0.1, "mode": "max"}, "mode must be one of"),
        ({"k": 3, "epsilon": 0.1, "n_dof": 0}, "n_dof must be an integer ≥ 1"),
    ],
)
def test_bad_settings_raise_clear_errors(kwargs, match):
    with pytest.raises(InputError, match=match):
        ErrorMonitor(**kwargs)


@pytest.mark.parametrize("mode", ["norm", "per_dof"])
def test_bad_states_raise_clear_errors(mode):
    monitor = ErrorMonitor(3, 0.1, mode=mode)
    with pytest.raises(ShapeError, match="same shape"):
        monitor.update(np.zeros(3), np.zeros(4))
    with pytest.raises(ShapeError, match=r"shape \(n,\)"):
        monitor.update(np.zeros((2, 3)), np.zeros((2, 3)))
    monitor.update(np.zeros(3), np.zeros(3))
    with pytest.raises(ShapeError, match=r"must have shape \(3,\)"):
        monitor.update(np.zeros(2), np.zeros(2))
    for bad in (np.nan, np.inf):
        with pytest.raises(NonFiniteError, match="finite"):
            monitor.update(np.array([0.0, bad, 0.0]), np.zeros(3))
    with pytest.raises(InputError, match="numeric"):
        monitor.update("abc", np.zeros(3))
    assert issubclass(NonFiniteError, CBOptError)
    with pytest.raises(ShapeError, match=r"must have shape \(4,\)"):
        ErrorMonitor(3, 0.1, mode=mode, n_dof=4).update(np.zeros(3), np.zeros(3))


def test_update_norm_is_the_norm_test_on_a_measured_error():
    rng = np.random.default_rng(3)
    e = np.concatenate([np.full(6, 0.1), np.linspace(0.1, 0.3, 10), [0.2, 0.25, 0.3]])
    u = rng.normal(size=(e.size, 3))
    d = e[:, None] * u / np.linalg.norm(u, axis=1, keepdims=True)  # any direction, norm e
    by_state, by_error = ErrorMonitor(5, 0.05), ErrorMonitor(5, 0.05)
    hits = [by_state.update(x, np.zeros(3)) for x in d]
    assert hits == [by_error.update_norm(float(np.linalg.norm(x))) for x in d]
    assert any(hits) and not all(hits)
    assert np.allclose(by_state.errors, by_error.errors)
    with pytest.raises(NonFiniteError):
        by_error.update_norm(float("nan"))
    with pytest.raises(InputError, match="per_dof"):
        ErrorMonitor(5, 0.05, mode="per_dof").update_norm(0.1)

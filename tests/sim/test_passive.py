"""Passive joint forces from the robot description: the energy viscous damping removes is
the continuous ∫ q̇ᵀ B q̇ dt and it stays stable at any damping; dry friction holds a joint
below its bound and lets it slide with the bound taken off above it; both can be left
out."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

import robots
from cbopt.errors import ModelError
from cbopt.sim import Simulator
from cbopt.world import World


def _damped_arm(b):
    arm = robots.load("two_link_arm")  # a fresh model: its damping is changed here
    arm.model.damping[:] = b
    return arm


def _energies(arm, traj):
    m, d = arm.model, arm.model.createData()
    pairs = zip(traj.q, traj.v, strict=True)
    kinetic = np.array([pin.computeKineticEnergy(m, d, q, v) for q, v in pairs])
    return kinetic + np.array([pin.computePotentialEnergy(m, d, q) for q in traj.q])


def _swing(arm, duration=3.0, **options):
    sim = Simulator(arm, World(floor=None), q0=np.array([-0.5, 0.0]), effort_limits=False,
                    **options)  # fmt: skip
    return sim.run(lambda t, s: np.zeros(2), duration)


def test_the_energy_lost_is_what_the_damping_dissipates():
    """E(0) − E(t) = ∫ q̇ᵀ B q̇ dt to 2 % (the scheme is first order in the damping), and
    the swing loses most of its energy over 3 s (b = 0.3, 0.2 N·m·s/rad)."""
    b = np.array([0.3, 0.2])
    arm = _damped_arm(b)
    traj = _swing(arm)
    energy = _energies(arm, traj)
    dissipated = np.concatenate([[0.0], np.cumsum((traj.v[:-1] ** 2 @ b) * np.diff(traj.t))])
    lost = energy[0] - energy
    assert lost[-1] > 1.0  # J: a real loss, not round-off
    assert np.abs(lost - dissipated).max() <= 0.02 * lost[-1]
    assert np.all(np.diff(energy) <= 1e-9)  # passive: the energy never rises


def test_stiff_damping_stays_stable_and_slows_the_arm_to_a_crawl():
    """b = 1000 N·m·s/rad (Tiago's values): an explicit −h b v would diverge at h = 1 ms;
    the implicit step lets the arm sink slowly, its energy falling monotonically."""
    arm = _damped_arm(1000.0)
    traj = _swing(arm, duration=1.0)
    assert np.isfinite(traj.v).all() and np.abs(traj.v).max() < 0.1
    assert np.all(np.diff(_energies(arm, traj)) <= 1e-9)


def test_damping_can_be_left_out():
    arm = _damped_arm(0.3)
    free = _swing(arm, duration=2.0, joint_dynamics=False)
    energy = _energies(arm, free)
    assert np.abs(energy - energy[0]).max() <= 0.1  # J: conserved (test_dynamics' bound)
    damped = _swing(arm, duration=2.0)
    assert _energies(arm, damped)[-1] < energy[-1] - 0.5


def test_a_model_without_passive_forces_steps_as_before(ubot):
    """The uBot has no damping or friction: its step is unchanged (the stored reference run of
    tests/sim/test_reference_run.py checks it bit for bit)."""
    assert not np.any(ubot.model.damping) and not np.any(ubot.model.friction)
    sim = Simulator(ubot)
    assert not sim._damping.active and not sim._friction.active


def test_negative_damping_is_refused():
    with pytest.raises(ModelError, match="damping must be finite and ≥ 0"):
        Simulator(_damped_arm([0.1, -0.2]), World(floor=None))


def _rubbing_arm(friction):
    arm = robots.load("two_link_arm")
    arm.model.friction[:] = friction
    return arm


def _pushed(arm, push, duration=0.2):
    """The arm from rest at q = (0.3, 0.4), its gravity compensated, plus ``push`` (N·m)."""
    sim = Simulator(arm, World(floor=None), q0=np.array([0.3, 0.4]), effort_limits=False)
    return sim.run(lambda t, s: arm.gravity(s.q) + push, duration)


def test_dry_friction_holds_a_joint_pushed_below_its_bound():
    arm = _rubbing_arm([5.0, 5.0])
    held = _pushed(arm, np.array([3.0, -2.0]))
    assert np.abs(held.v).max() < 1e-9 and np.abs(held.q - held.q[0]).max() < 1e-9
    free = _pushed(robots.load("two_link_arm"), np.array([3.0, -2.0]))
    assert np.abs(free.q[-1] - free.q[0]).max() > 0.05  # without friction it moves


def test_above_its_bound_a_joint_slides_with_the_bound_taken_off():
    """Shoulder f = 5 N·m pushed with 8 N·m, the elbow held by f = 1000: a one-joint body
    of inertia M₀₀ driven by 8 − 5 = 3 N·m, the shoulder's speed 3 t / M₀₀ (to 1 %)."""
    arm = _rubbing_arm([5.0, 1000.0])
    slid = _pushed(arm, np.array([8.0, 0.0]), duration=0.1)
    inertia = arm.mass_matrix(slid.q[0])[0, 0]
    assert np.abs(slid.v[:, 1]).max() < 1e-9  # the elbow stays put
    expected = 3.0 / inertia * slid.t
    assert np.abs(slid.v[:, 0] - expected).max() <= 0.01 * expected[-1]


def test_friction_can_be_left_out_and_a_bad_coefficient_is_refused():
    arm = _rubbing_arm([5.0, 5.0])
    sim = Simulator(arm, World(floor=None), q0=np.array([0.3, 0.4]), joint_dynamics=False)
    moved = sim.run(lambda t, s: arm.gravity(s.q) + np.array([3.0, -2.0]), 0.2)
    assert np.abs(moved.q[-1] - moved.q[0]).max() > 0.05
    with pytest.raises(ModelError, match="friction must be finite and ≥ 0"):
        Simulator(_rubbing_arm([np.nan, 0.0]), World(floor=None))

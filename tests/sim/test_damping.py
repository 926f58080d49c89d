"""Viscous joint damping from the robot description: the energy it removes is the
continuous ∫ q̇ᵀ B q̇ dt, it stays stable at any damping, it can be turned off, and the
dry friction that is not simulated is said."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

import robots
from cbopt.errors import ModelError, ModelWarning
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
    free = _swing(arm, duration=2.0, joint_damping=False)
    energy = _energies(arm, free)
    assert np.abs(energy - energy[0]).max() <= 0.1  # J: conserved (test_dynamics' bound)
    damped = _swing(arm, duration=2.0)
    assert _energies(arm, damped)[-1] < energy[-1] - 0.5


def test_an_undamped_model_steps_as_before(ubot):
    """The uBot has no damping: its step is unchanged (the stored reference run of
    tests/sim/test_reference_run.py checks it bit for bit)."""
    assert not np.any(ubot.model.damping)
    assert not Simulator(ubot)._damping.active


def test_negative_damping_is_refused():
    with pytest.raises(ModelError, match="damping must be finite and ≥ 0"):
        Simulator(_damped_arm([0.1, -0.2]), World(floor=None))


def test_dry_friction_that_is_not_simulated_is_named():
    arm = robots.load("two_link_arm")
    arm.model.friction[:] = [0.0, 0.5]
    with pytest.warns(ModelWarning, match="dry friction.*not simulated: elbow"):
        Simulator(arm, World(floor=None))

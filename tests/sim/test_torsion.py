"""Soft-finger contacts: the torsional-friction projection obeys its bound and the
stick/slip law, and in the simulator a box squeezed between the uBot's ball hands turns
with them (stick) or lags them at the bounded torque (slip)."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

from cbopt.errors import InputError
from cbopt.sim import ContactSettings, Simulator
from cbopt.sim.scripted import box_task_script
from cbopt.sim.torsion import TorsionalFriction, TorsionSolverSettings
from cbopt.world import World

HANDS = ("left_hand", "right_hand")


def _problem(rng, m=2):
    """A Delassus block ``G = T M⁻¹ Tᵀ`` of two spins coupled through one body."""
    A = rng.normal(size=(m, 6))
    return A @ A.T + 0.1 * np.eye(m), rng.normal(size=m)


def test_stick_stops_the_spin_within_the_bound(rng):
    G, w = _problem(rng)
    x = TorsionalFriction(0.01).impulses(G, w, np.full(2, 1e3))
    assert np.allclose(w + G @ x, 0.0, atol=1e-9)  # stick: no spin after the step
    assert np.all(np.abs(x) < 0.01 * 1e3)


def test_slip_saturates_the_bound_and_opposes_the_spin(rng):
    friction = TorsionalFriction(0.01)
    for _ in range(20):
        G, w = _problem(rng)
        normal = rng.uniform(0.0, 2.0, size=2)
        x = friction.impulses(G, w, normal)
        spin = w + G @ x
        bound = 0.01 * normal
        assert np.all(np.abs(x) <= bound * (1 + 1e-12))  # on the bound to round-off
        for k in range(2):
            if abs(x[k]) < bound[k] - 1e-9:
                assert abs(spin[k]) < 1e-8  # sticking contact
            else:
                assert x[k] * spin[k] <= 1e-12  # slipping: the torque opposes the spin
    # one strongly driven contact with a weak grip must slip
    x = friction.impulses(np.eye(1), np.array([5.0]), np.array([1.0]))
    assert x == pytest.approx([-0.01])


def test_no_normal_impulse_no_torque(rng):
    G, w = _problem(rng)
    assert np.allclose(TorsionalFriction(0.01).impulses(G, w, np.zeros(2)), 0.0, atol=1e-15)


def test_a_spin_no_joint_can_make_gets_no_torque():
    """A planar arm on a ball cannot spin about the normal (``T_k = 0``): ``G`` is only
    semi-definite, the other contact still sticks."""
    G = np.array([[0.0, 0.0], [0.0, 2.0]])
    x = TorsionalFriction(0.01).impulses(G, np.array([0.0, 1.0]), np.array([1.0, 100.0]))
    assert x == pytest.approx([0.0, -0.5], abs=1e-12)
    assert np.array_equal(TorsionalFriction(0.01).impulses(np.zeros((1, 1)), np.zeros(1),
                                                           np.ones(1)), [0.0])  # fmt: skip


def test_torsional_friction_is_validated():
    with pytest.raises(InputError, match="torsional_friction"):
        ContactSettings(torsional_friction=-1e-3)
    with pytest.raises(InputError, match="torsion_passes"):
        ContactSettings(torsion_passes=0)
    with pytest.raises(InputError, match="torsion_warm_start"):
        ContactSettings(torsion_warm_start=1)  # type: ignore[arg-type]
    with pytest.raises(InputError, match="coefficient"):
        TorsionalFriction(0.0)
    with pytest.raises(InputError, match="iter_limit"):
        TorsionSolverSettings(iter_limit=0)
    with pytest.raises(InputError, match="primal_tol"):
        TorsionSolverSettings(primal_tol=-1.0)
    with pytest.raises(InputError, match="TorsionSolverSettings"):
        TorsionalFriction(0.01, {"iter_limit": 10})


def _carry(ubot, gamma, grasp_height, **settings):
    """The scripted squeeze–lift–put-back with soft fingers of coefficient ``gamma``,
    the hands ``grasp_height`` (m) above the box's centre of mass (and other contact
    ``settings``): per step the hands' and the box's rotation about the squeeze axis
    (world y, rad) and the hand contacts' (normal force, torsional torque)."""
    world = World.ubot_box_task()
    script = box_task_script(ubot, world, grasp_height=grasp_height)
    contact = ContactSettings(torsional_friction=gamma, **settings)
    sim = Simulator(ubot, world, contact=contact)
    tracker = script.tracker(ubot)
    record = []

    def controller(t, sensors):
        hands = [p for p in sim.contacts() if p.second in HANDS or p.first in HANDS]
        record.append([(abs(p.force @ p.normal), p.torque) for p in hands if p.gap < 1e-3])
        return tracker(t, sensors)

    traj = sim.run(controller, script.phases["release"])

    def pitch(R):
        return np.arctan2(-R[2, 0], R[0, 0])

    box = np.array([pitch(pin.XYZQUATToSE3(p).rotation) for p in traj.box_pose])
    hand = np.array([pitch(ubot.frame_placement(q, "right_hand").rotation) for q in traj.q])
    k = [round(script.phases[p] / sim.dt) for p in ("squeeze", "lift", "place")]
    return box, hand - hand[k[0]], record, k


@pytest.mark.parametrize(
    ("grasp_height", "settings"),
    [(0.0, {}), (0.03, {}), (0.03, {"torsion_warm_start": True})],
)
def test_soft_fingers_turn_the_box_with_the_hands(ubot, grasp_height, settings):
    """γ = 8 mm (the default): the grip sticks, the box turns with the hands about the
    squeeze axis while they lift it (a point contact would let it pivot freely), and the
    torque stays inside |τ| ≤ γ f_n at every step — gripped through the centre of mass or
    3 cm above it (then the grip also holds the weight's torque); also when the torsion
    starts from the last step's torsional impulses (``torsion_warm_start``)."""
    box, hand, record, (k_squeeze, k_lift, k_place) = _carry(ubot, 8e-3, grasp_height,
                                                             **settings)  # fmt: skip
    turned = box[k_squeeze:k_place] - box[k_squeeze]
    assert np.abs(hand[k_lift]) > np.radians(20)  # the hands turn as they lift
    assert np.abs(turned - hand[k_squeeze:k_place]).max() < np.radians(1.0)
    for points in record:
        for normal, torque in points:
            assert abs(torque) <= 8e-3 * normal + 1e-9
    assert abs(box[-1]) < np.radians(0.5)  # put back flat


def test_a_weak_soft_finger_slips_at_its_bound(ubot):
    """γ = 0.5 mm, gripped 3 cm above the centre of mass: the box's weight turns it back
    against the grip, so it lags the hands, and the slipping contacts press the whole
    bound γ f_n."""
    box, hand, record, (k_squeeze, k_lift, _) = _carry(ubot, 5e-4, 0.03)
    lag = (box[k_lift] - box[k_squeeze]) - hand[k_lift]
    assert abs(lag) > np.radians(5)
    saturated = [abs(abs(t) - 5e-4 * f) < 1e-9 for points in record[k_squeeze:k_lift]
                 for f, t in points if f > 1.0]  # fmt: skip
    assert np.mean(saturated) > 0.5

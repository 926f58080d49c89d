"""A held payload in the energy optimisation: the optimiser's energy is the loaded robot's
(recomputed by Pinocchio's RNEA on a model with the load appended by hand), the load
changes what is optimal, and bad payload requests are refused by name."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

from cbopt.dmp.optimize import EnergySettings, EnergyStatus, optimize_energy
from cbopt.dynamics import DrivenJoints, Payload
from cbopt.errors import CBOptError, InputError, UnknownNameError
from tests.dmp.energy_cases import DT, two_link

QUIET = EnergySettings(progress=False)
LOAD = Payload.point("tip", 1.0, start=0.2, end=0.8)


def _optimise(payload, **kwargs):
    case = two_link()
    kwargs = {"settings": QUIET, "dt": DT, **kwargs}
    return optimize_energy(case.dmp, case.robot, case.subgoals, payload=payload, **kwargs)


@pytest.fixture(scope="module")
def loaded():
    return _optimise(LOAD)


def _energy_by_hand(traj, mass: float, start: float, end: float) -> float:
    """``Σ c_k ‖τ_k‖²`` with ``τ_k`` from ``pin.rnea`` on the arm's model, a point mass
    appended at the tip while ``start ≤ t ≤ end``."""
    robot = two_link().robot
    model = pin.Model(robot.model)
    tip = model.frames[model.getFrameId("tip")]
    model.appendBodyToJoint(tip.parentJoint, pin.Inertia(mass, np.zeros(3), np.zeros((3, 3))),
                            tip.placement)  # fmt: skip
    plain, heavy = robot.model.createData(), model.createData()
    c = np.full(traj.n_steps, DT)
    c[[0, -1]] = DT / 2
    total = 0.0
    for k in range(traj.n_steps):
        held = start - 1e-9 <= traj.t[k] <= end + 1e-9
        m, d = (model, heavy) if held else (robot.model, plain)
        tau = pin.rnea(m, d, traj.x[k], traj.v[k], traj.a[k])
        total += c[k] * float(tau @ tau)
    return total


def test_the_optimised_energy_is_the_loaded_robots(loaded):
    assert loaded.status is EnergyStatus.OPTIMAL
    assert max(loaded.violations.values()) <= 1e-6
    by_hand = _energy_by_hand(loaded.trajectory, 1.0, 0.2, 0.8)
    assert loaded.energy_after == pytest.approx(by_hand, rel=1e-2)
    before = _energy_by_hand(loaded.trajectory_before, 1.0, 0.2, 0.8)
    assert loaded.energy_before == pytest.approx(before, rel=1e-2)
    assert loaded.energy_after < loaded.energy_before
    # the load is really there: the same movement costs more with it
    assert by_hand > 1.2 * _energy_by_hand(loaded.trajectory, 1e-12, 0.2, 0.8)


def test_the_load_changes_the_optimum(loaded):
    free = _optimise(None)
    assert free.success
    assert np.abs(loaded.trajectory.x - free.trajectory.x).max() > 1e-3
    # the free optimum carries the load worse than the loaded one does
    assert _energy_by_hand(free.trajectory, 1.0, 0.2, 0.8) > loaded.energy_after


def test_torques_outside_the_interval_are_the_free_robots(loaded):
    joints = DrivenJoints.of(two_link().robot)
    traj = loaded.trajectory
    free = joints.torques(traj.x, traj.v, traj.a)
    outside = (traj.t < 0.2 - 1e-9) | (traj.t > 0.8 + 1e-9)
    np.testing.assert_allclose(loaded.torques[outside], free[outside], atol=1e-9)
    assert np.abs(loaded.torques[~outside] - free[~outside]).min() > 1e-3


@pytest.mark.parametrize(
    ("make", "error", "words"),
    [
        (lambda: Payload.point("tip", -1.0), InputError, "mass must be a finite number > 0"),
        (lambda: Payload.point("tip", float("nan")), InputError, "mass"),
        (lambda: Payload.point("tip", 1.0, start=-0.1), InputError, "start must be a time ≥ 0"),
        (lambda: Payload.point("tip", 1.0, start=0.5, end=0.4), InputError, "end must be"),
        (lambda: Payload("tip", 1.0, inertia=-np.eye(3)), InputError, "positive semi-definite"),
        (lambda: Payload("tip", 1.0, com=[0, 0]), InputError, "com"),
    ],
)
def test_bad_payloads(make, error, words):
    with pytest.raises(error, match=words):
        make()


@pytest.mark.parametrize(
    ("payload", "kwargs", "error", "words"),
    [
        (Payload.point("hand", 1.0), {}, UnknownNameError, "hand"),
        (Payload.point("tip", 1.0, start=0.5, end=2.0), {}, InputError, "outside the movement"),
        (Payload.point("tip", 1.0, start=1.5), {}, InputError, "outside the movement"),
        (LOAD, {"settings": EnergySettings(progress=False, dynamics="symbolic")}, InputError,
         "dynamics='pinocchio'"),
        ("1 kg at the tip", {}, InputError, "payload must be a Payload"),
    ],
)  # fmt: skip
def test_bad_payload_requests(payload, kwargs, error, words):
    with pytest.raises(error, match=words) as caught:
        _optimise(payload, **kwargs)
    assert isinstance(caught.value, CBOptError)

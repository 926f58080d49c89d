"""Inputs that used to fail silently, hang or allocate the machine away: each is a clear
:class:`~cbopt.errors.CBOptError` now (size limits, non-finite results, invalid models,
wrong types)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

import robots
from cbopt import sizes
from cbopt.dmp import DMP
from cbopt.errors import (
    ArgumentTypeError,
    InputError,
    LimitError,
    ModelError,
    NumericalError,
    SizeLimitError,
)
from cbopt.model import RobotModel
from cbopt.sim import ContactSettings, Simulator
from cbopt.world import World

URDF = Path(robots.__file__).parent / "two_link_arm.urdf"


@pytest.fixture(scope="module")
def dmp() -> DMP:
    t = np.linspace(0.0, 1.0, 101)
    return DMP(2, n_basis=10).fit(t, np.column_stack([t, np.sin(t)]))


@pytest.fixture(scope="module")
def ubot() -> RobotModel:
    return robots.load("ubot")


# ------------------------------------------------------------------ size limits
@pytest.mark.parametrize(
    ("entry", "value", "limit"),
    [("n_basis", 10**9, "MAX_BASIS"), ("n_dof", 10**9, "MAX_DOF")],
)
def test_a_description_too_large_is_refused_before_allocating(dmp, entry, value, limit):
    with pytest.raises(
        SizeLimitError, match=rf"{entry} is 1,000,000,000, more than cbopt\.sizes\.{limit}"
    ):
        DMP.from_dict({**dmp.to_dict(), entry: value})


def test_a_description_whose_sizes_disagree_is_refused(dmp):
    with pytest.raises(InputError, match="n_basis is 12 but it has 10 centres"):
        DMP.from_dict({**dmp.to_dict(), "n_basis": 12})


def test_the_rest_tail_and_the_rollout_are_sized_against_the_limits(dmp):
    t = np.linspace(0.0, 1.0, 50)
    with pytest.raises(SizeLimitError, match=r"virtual rest samples .*MAX_SAMPLES"):
        DMP(1).fit(t, t, rest_tail=1e9)
    with pytest.raises(SizeLimitError, match="rollout's number of samples"):
        dmp.rollout(dt=1e-7)
    with pytest.raises(SizeLimitError, match="rollout's 1,000,001 samples needs"):
        long = np.linspace(0.0, 1.0, 400)
        DMP(2, n_basis=200).fit(long, np.column_stack([long, long**2])).rollout(dt=1e-6)


def test_a_limit_can_be_raised(monkeypatch, dmp):
    monkeypatch.setattr(sizes, "MAX_SAMPLES", 100)
    with pytest.raises(SizeLimitError, match="MAX_SAMPLES = 100;"):
        dmp.rollout(dt=1e-3)
    monkeypatch.setattr(sizes, "MAX_SAMPLES", 10**7)
    assert dmp.rollout(dt=1e-3).n_steps == 1001


def test_a_long_simulation_is_refused_before_its_record_is_allocated(ubot):
    sim = Simulator(ubot, World.ubot_box_task())
    with pytest.raises(SizeLimitError, match=r"run's number of steps .* is 100,000,000"):
        sim.run(lambda t, s: np.zeros(ubot.nv), 1e5)


# ------------------------------------------------------------------ non-finite results
def test_dynamics_that_overflow_raise(ubot):
    zero = np.zeros(ubot.nv)
    with pytest.raises(NumericalError, match="forward dynamics a is not finite"):
        ubot.forward_dynamics(ubot.q0, zero, np.full(ubot.nv, 1e308))
    with pytest.raises(NumericalError, match="inverse dynamics τ is not finite"):
        ubot.inverse_dynamics(ubot.q0, np.full(ubot.nv, 1e200), zero)
    with pytest.raises(NumericalError, match="inverse dynamics"):
        ubot.inverse_dynamics(np.tile(ubot.q0, (2, 1)), np.full((2, ubot.nv), 1e200),
                              np.zeros((2, ubot.nv)))  # fmt: skip


@pytest.mark.parametrize("tau", [1e-300, 1e-150])
def test_a_vanishing_time_scale_raises(dmp, tau):
    with pytest.raises(NumericalError, match="τ"):
        dmp.rollout(tau=tau)


def test_an_online_run_cannot_run_its_phase_to_infinity(dmp):
    run = dmp.start()
    with pytest.raises(NumericalError, match="beyond 1e\\+06"):
        for _ in range(200_000):  # 200 s backwards: the phase would overflow
            run.step(1e-3, rate=-1.0)
    state = run.state
    assert np.isfinite(state.x).all() and 1.0 < run.s <= 1e6  # left where it was
    with pytest.raises(NumericalError, match="rate -1e\\+06"):
        run.step(1e-3, rate=-1e6)
    with pytest.raises(InputError, match="phase s must lie in"):
        run.s = 1e300
    forwards = dmp.start()
    forwards.step(1.0, rate=1e6)  # the phase decays to its floor, the run stays finite
    assert forwards.s > 0 and np.isfinite(forwards.state.x).all()
    assert np.isfinite(forwards.movement_time)


# ------------------------------------------------------------------ invalid models
def test_a_continuous_joint_needs_a_unit_cos_sin_pair(ubot):
    wheel = ubot.q_indices("left_wheel_joint")
    for pair in ((3.0, 4.0), (0.0, 0.0)):
        q = ubot.q0
        q[wheel] = pair
        with pytest.raises(InputError, match=r"left_wheel_joint.*norm .*expected a unit vector"):
            ubot.frame_position(q, "left_hand")
        with pytest.raises(InputError, match="left_wheel_joint"):
            Simulator(ubot, q0=q)
    q = ubot.q0
    q[wheel] = (np.cos(0.3), np.sin(0.3))
    assert np.isfinite(ubot.frame_position(q, "left_hand")).all()


def test_complex_configurations_are_refused(ubot):
    with pytest.raises(ArgumentTypeError, match="q must be real"):
        ubot.frame_position(ubot.q0 + 0j, "left_hand")


def _urdf(tmp_path: Path, old: str, new: str) -> Path:
    text = URDF.read_text()
    assert old in text
    path = tmp_path / "arm.urdf"
    path.write_text(text.replace(old, new, 1))
    return path


@pytest.mark.parametrize("mass", ["nan", "inf", "-1", "0", "heavy"])
def test_a_urdf_mass_must_be_finite_and_positive(tmp_path, mass):
    path = _urdf(tmp_path, '<mass value="2"/>', f'<mass value="{mass}"/>')
    with pytest.raises(ModelError, match=r"link 'upper_link'.*mass"):
        RobotModel.from_urdf(path)


def test_a_urdf_inertia_must_be_physical(tmp_path):
    nan = _urdf(tmp_path, 'ixx="0.0012"', 'ixx="nan"')
    with pytest.raises(ModelError, match="inertia ixx is 'nan'"):
        RobotModel.from_urdf(nan)
    # moments 0.0012, 0.0606, 0.2: no rigid body has I1 + I2 < I3
    impossible = _urdf(
        tmp_path, 'iyy="0.0606" izz="0.0606" ixy="0"', 'iyy="0.0606" izz="0.2" ixy="0"'
    )
    with pytest.raises(ModelError, match="rotational inertia that no rigid body has"):
        RobotModel.from_urdf(impossible)


def test_a_home_posture_outside_the_limits_is_refused():
    arm = robots.load("two_link_arm")
    with pytest.raises(LimitError, match="home posture"):
        RobotModel(arm.model, name="arm", q0=arm.upper + 1.0)


# ------------------------------------------------------------------ wrong types
@pytest.mark.parametrize(
    ("call", "message"),
    [
        (lambda r: r.frame_position(r.q0, ["left_hand"]), "frame must be a name"),
        (lambda r: r.q_indices(None), "joint resource must be a group or joint name"),
        (lambda r: r.q_indices(["left_arm", 3]), "joint or group must be a name"),
        (lambda r: Simulator(r, seed="3"), "seed must be None or an integer"),
        (lambda r: Simulator(r, dt="0.001"), "dt must be a real number"),
        (lambda r: Simulator(r, contact={"mu": 0.5}), "contact must be ContactSettings"),
        (lambda r: Simulator(r, world="table"), "world must be World"),
        (lambda r: DMP(2.0), "n_dof must be an integer"),
        (lambda r: DMP(2, n_basis="50"), "n_basis must be an integer"),
    ],
)
def test_wrong_types_name_the_parameter(ubot, call, message):
    with pytest.raises(ArgumentTypeError, match=message) as caught:
        call(ubot)
    assert isinstance(caught.value, TypeError)


def test_settings_are_still_accepted(ubot):
    assert Simulator(ubot, contact=ContactSettings(), seed=np.int64(3)).dt == 1e-3

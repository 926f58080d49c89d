"""Free dynamics of the simulator: energy of a free swing, gravity compensation, determinism,
sensor noise, and bad input."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

from cbopt.errors import (
    InputError,
    NonFiniteError,
    ShapeError,
    SimulationError,
    UnknownNameError,
)
from cbopt.sim import SensorNoise, Sensors, SimTrajectory, Simulator
from cbopt.world import Table, World


def _energy_error(arm, dt: float, duration: float = 5.0, q0=(-0.5, 0.0)):
    """Energy error |E(t) − E(0)| of a free, unactuated swing and its peak kinetic energy."""
    sim = Simulator(arm, World(floor=None), dt=dt, q0=np.array(q0), effort_limits=False)
    traj = sim.run(lambda t, s: np.zeros(2), duration)
    m, d = arm.model, arm.model.createData()
    kinetic = np.array(
        [pin.computeKineticEnergy(m, d, q, v) for q, v in zip(traj.q, traj.v, strict=True)]
    )
    potential = np.array([pin.computePotentialEnergy(m, d, q) for q in traj.q])
    energy = kinetic + potential
    return np.abs(energy - energy[0]), kinetic.max()


def test_free_swing_conserves_energy(arm):
    error, peak = _energy_error(arm, 1e-3)
    assert peak > 5.0  # a real swing (J)
    assert error.max() <= 0.02 * peak
    # no secular drift: the last second's error is no larger than the first second's
    # (to 50 %: the bounded error oscillates with the motion)
    assert error[-1000:].max() <= 1.5 * error[:1000].max()


def test_energy_error_shrinks_with_the_integrators_order(arm):
    errors = [_energy_error(arm, dt, duration=2.0)[0].max() for dt in (1e-3, 2e-3, 4e-3)]
    orders = np.log2(np.array(errors[1:]) / np.array(errors[:-1]))
    assert np.all((orders > 1.6) & (orders < 2.5)), orders  # second order


def test_gravity_compensated_ubot_holds_its_posture(ubot):
    sim = Simulator(ubot)
    traj = sim.run(lambda t, s: ubot.gravity(s.q), 2.0)
    assert np.abs(traj.q - traj.q[0]).max() < 1e-6
    assert isinstance(traj, SimTrajectory) and traj.n_steps == 2000
    uncompensated = Simulator(ubot).run(lambda t, s: np.zeros(ubot.nv), 0.2)
    assert np.abs(uncompensated.q[-1] - uncompensated.q[0]).max() > 1e-2  # it would fall


def test_trajectory_records_the_run(arm):
    sim = Simulator(arm, World(floor=None), dt=2e-3)
    traj = sim.run(lambda t, s: 0.5 * arm.gravity(s.q), 0.1)
    assert traj.n_steps == 50 and np.allclose(np.diff(traj.t), 2e-3) and traj.t[0] == 0.0
    assert sim.t == pytest.approx(0.1)
    # a[k] is the mean acceleration over step k: v[k+1] = v[k] + dt a[k]
    assert np.allclose(traj.v[1:], traj.v[:-1] + 2e-3 * traj.a[:-1])
    assert np.allclose(traj.tau, [0.5 * arm.gravity(q) for q in traj.q])
    assert traj.box_pose is None and traj.obstacles_present == {}
    assert set(traj.contact_forces) == {"base", "upper_link", "lower_link"}
    assert not traj.saturated.any()


def test_sensors_record(ubot):
    world = World.ubot_box_task()
    sim = Simulator(ubot, world)
    s = sim.sensors()
    assert isinstance(s, Sensors) and s.t == 0.0
    assert np.array_equal(s.q, ubot.q0) and s.q is not sim._q
    assert {"left_hand", "right_hand"} <= set(s.contact_forces)
    assert "left_hand" in s.contact_forces and "nose" not in s.contact_forces
    assert s.contact_forces.get("nose") is None and s.contact_forces.get("left_hand") is not None
    with pytest.raises(UnknownNameError, match="nose"):
        s.contact_forces["nose"]
    with pytest.raises(ValueError):
        s.contact_forces["left_hand"][0] = 1.0  # read-only
    assert all(np.array_equal(f, np.zeros(3)) for f in s.contact_forces.values())
    assert np.allclose(s.box_pose.translation, world.box.pose.translation)
    assert np.array_equal(s.box_velocity, np.zeros(6))
    s.q[0] = 99.0  # a copy: the simulator's state does not change
    assert sim.q[0] != 99.0


def test_same_seed_same_trajectory(ubot):
    def run(seed):
        sim = Simulator(ubot, World.ubot_box_task(), seed=seed,
                        noise=SensorNoise(q_std=1e-3, v_std=1e-2))  # fmt: skip
        return sim.run(lambda t, s: ubot.gravity(s.q), 0.2)

    a, b, c = run(3), run(3), run(4)
    for name in ("q", "v", "a", "tau", "box_pose"):
        assert np.array_equal(getattr(a, name), getattr(b, name)), name
    assert not np.array_equal(a.tau, c.tau)
    # noise enters through the sensors: the commanded torques scatter around g(q)
    assert np.std(a.tau - [ubot.gravity(q) for q in a.q]) > 1e-4


def test_reset_and_set_state(arm):
    sim = Simulator(arm, World(floor=None), seed=1)
    first = sim.run(lambda t, s: np.zeros(2), 0.05)
    sim.reset()
    assert sim.t == 0.0 and np.array_equal(sim.q, arm.q0)
    again = sim.run(lambda t, s: np.zeros(2), 0.05)
    assert np.array_equal(first.q, again.q)
    sim.set_state([0.1, 0.2], [1.0, -1.0])
    assert np.array_equal(sim.q, [0.1, 0.2]) and np.array_equal(sim.v, [1.0, -1.0])
    with pytest.raises(InputError, match="no box"):
        sim.set_state([0.1, 0.2], box_pose=[0, 0, 1])


def test_bad_torques_are_rejected(arm):
    sim = Simulator(arm, World(floor=None))
    q, v = sim.q, sim.v
    with pytest.raises(NonFiniteError):
        sim.step([np.nan, 0.0])
    with pytest.raises(ShapeError):
        sim.step(np.zeros(3))
    with pytest.raises(NonFiniteError):
        sim.run(lambda t, s: np.array([0.0, np.inf]), 0.01)
    assert np.array_equal(sim.q, q) and np.array_equal(sim.v, v) and sim.t == 0.0


def test_a_state_that_blows_up_is_an_error_not_nan(arm):
    sim = Simulator(arm, World(floor=None), effort_limits=False)
    with pytest.raises(SimulationError, match="diverged"):
        sim.step(np.array([1e308, 1e308]))
    assert np.isfinite(sim.q).all() and np.isfinite(sim.v).all() and sim.t == 0.0


@pytest.mark.parametrize("dt", [0.0, -1e-3, np.nan, "fast"])
def test_bad_time_step(arm, dt):
    with pytest.raises(InputError, match="dt"):
        Simulator(arm, dt=dt)


def test_bad_arguments(arm, ubot):
    with pytest.raises(InputError, match="RobotModel"):
        Simulator(arm.model)
    with pytest.raises(InputError, match="World"):
        Simulator(arm, world="table")
    with pytest.raises(ShapeError):
        Simulator(arm, q0=np.zeros(3))
    sim = Simulator(arm)
    with pytest.raises(InputError, match="callable"):
        sim.run("not a controller", 1.0)
    with pytest.raises(InputError, match="duration"):
        sim.run(lambda t, s: np.zeros(2), 0.0)
    with pytest.raises(InputError, match="q_std"):
        SensorNoise(q_std=-1.0)


def test_robot_starting_inside_the_table_is_an_error(ubot):
    table = Table(height=0.30, position=(0.36, 0.0))  # the home posture's hands are at 0.29 m
    with pytest.raises(InputError, match="inside table"):
        Simulator(ubot, World(table=table))


def test_passing_a_joint_limit_is_reported(arm):
    sim = Simulator(arm, World(floor=None), q0=[0.0, 2.55], v0=[0.0, 1.0], effort_limits=False)
    traj = sim.run(lambda t, s: arm.gravity(s.q), 0.3)  # the elbow swings past 2.6 rad
    kinds = [(e.kind, e.data["joints"]) for e in traj.events]
    assert kinds[0] == ("joint_limit", ["elbow"])
    first = traj.events[0].t
    k = round(first / sim.dt)
    assert traj.q[k - 1, 1] <= 2.6 < traj.q[k, 1]  # logged at the first step beyond it

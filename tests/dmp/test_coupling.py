"""Coupling terms: the interface (an acceleration and a phase-rate factor, held over a step),
the built-in obstacle field and phase stopping, a user-written term, and their descriptions."""

from __future__ import annotations

import json

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from cbopt.dmp import DMP, Coupling, CouplingState, PhaseStopping, SphereObstacle
from cbopt.dmp.coupling import coupling_from_dict
from cbopt.errors import CBOptError, InputError, ShapeError

#: A 3-D reach along x that passes through a sphere of radius 5 cm, 2.5 cm beside its
#: centre (the straight line from the start to the goal cuts it).
START, GOAL = np.zeros(3), np.array([0.6, 0.05, 0.0])
SPHERE = {"centre": [0.3, 0.0, 0.0], "radius": 0.05}


@pytest.fixture(scope="module")
def reach() -> DMP:
    t = np.linspace(0.0, 1.0, 1001)
    mj = 10 * t**3 - 15 * t**4 + 6 * t**5
    return DMP(3).fit(t, START + np.outer(mj, GOAL - START))


class Constant(Coupling):
    """A user-written coupling: a constant acceleration."""

    def __init__(self, a: np.ndarray) -> None:
        self.a = a

    def acceleration(self, state: CouplingState) -> np.ndarray:
        return self.a


def test_a_neutral_coupling_leaves_the_rollout_as_it_is(reach):
    plain, coupled = reach.rollout(), reach.rollout(coupling=Coupling())
    np.testing.assert_allclose(coupled.x, plain.x, atol=1e-12)
    np.testing.assert_allclose(coupled.v, plain.v, atol=1e-11)
    np.testing.assert_allclose(coupled.s, plain.s, rtol=1e-13)


def test_a_user_written_acceleration_is_integrated_as_the_continuous_system(reach):
    """A constant acceleration held over each step is exact; against a tight adaptive
    integration only the attractor's linear interpolation within a step is left."""
    a = np.array([0.3, -0.2, 0.5])
    roll = reach.rollout(coupling=Constant(a), dt=1e-3)
    w, x0, g, tau, K, D = reach.weights, reach.x0, reach.goal, reach.tau, reach.K, reach.D

    def rhs(time, z):
        s = np.exp(-reach.alpha * time / tau)
        u = g + (x0 - g) * s + reach.basis.design(np.array([s]))[0] @ w.T
        return np.concatenate([z[3:], (K * (u - z[:3]) - D * tau * z[3:]) / tau**2 + a])

    exact = solve_ivp(rhs, (0, roll.t[-1]), np.concatenate([x0, reach.v0]), t_eval=roll.t,
                      rtol=1e-11, atol=1e-12)  # fmt: skip
    assert np.abs(roll.x - exact.y[:3].T).max() < 1e-6
    assert np.abs(roll.x - reach.rollout(dt=1e-3).x).max() > 1e-3  # it did push


def test_a_reach_past_a_sphere_keeps_its_clearance_and_ends_at_the_goal(reach):
    free = reach.rollout(duration=3.0)
    inside = np.linalg.norm(free.x - SPHERE["centre"], axis=1).min()
    assert inside < SPHERE["radius"]  # unobstructed, the reach cuts the sphere
    for clearance in (0.0, 0.02):
        obstacle = SphereObstacle(**SPHERE, clearance=clearance, influence=0.05, gain=10.0)
        roll = reach.rollout(duration=3.0, coupling=obstacle)
        gaps = np.array([obstacle.distance(x) for x in roll.x])
        assert gaps.min() >= clearance
        np.testing.assert_allclose(roll.x[-1], GOAL, atol=1e-6)
        # online, the same movement
        run = reach.start(coupling=obstacle)
        online = np.array([run.step(reach.dt).x for _ in range(roll.n_steps - 1)])
        np.testing.assert_allclose(online, roll.x[1:], atol=1e-12)


def test_the_obstacle_acts_on_the_position_dof_of_a_larger_dmp():
    obstacle = SphereObstacle([0.0, 0.0, 0.0], 0.1, dof=(2, 3, 4))
    far = obstacle.acceleration(CouplingState(0.0, 1.0, np.full(6, 0.5), np.zeros(6)))
    assert far is None
    near = obstacle.acceleration(CouplingState(0.0, 1.0, np.array([9, 9, 0.12, 0, 0, 9.0]),
                                              np.zeros(6)))  # fmt: skip
    assert near is not None and near[2] > 0 and np.count_nonzero(near) == 1


def test_phase_stopping_holds_the_phase_within_one_tick_of_a_held_arm(reach):
    """Tracked perfectly the run is the free one; held, the phase advances at most 1 % of
    its pace from the second tick on (the gain from the hold's speed and the tick,
    ``α_px = 99/(v dt)²``); released, it goes on to the goal."""
    dt = reach.dt
    free = reach.start()
    hold_at = 300
    for _ in range(hold_at):
        free.step(dt)
    speed = float(np.linalg.norm(free.state.v))
    stop = PhaseStopping(99.0 / (speed * dt) ** 2)
    run = reach.start(coupling=stop)
    for _ in range(hold_at):
        run.observe(run.state.x)  # the arm follows the DMP
        run.step(dt)
    assert run.s == free.s  # exactly: a zero error does not slow it
    held = run.state.x.copy()
    phases = [run.s]
    for _ in range(200):
        run.observe(held)  # held: the measurement stays
        run.step(dt)
        phases.append(run.s)
    free_step = phases[0] * (1 - np.exp(-reach.alpha * dt / reach.tau))
    decrements = -np.diff(phases)
    assert decrements[0] == pytest.approx(free_step, rel=1e-9)  # the tick the hold began
    assert (decrements[1:] <= 0.01 * free_step).all()  # stopped from the next tick on
    assert np.linalg.norm(run.state.x - held) < 2 * speed * dt
    for _ in range(3 * round(reach.tau / dt)):
        run.observe(run.state.x)  # released
        run.step(dt)
    np.testing.assert_allclose(run.state.x, GOAL, atol=1e-4)


def test_runs_with_couplings_restore_bit_for_bit(reach):
    run = reach.start(coupling=[SphereObstacle(**SPHERE, clearance=0.01), Coupling()])
    for _ in range(400):
        run.step(reach.dt)
    before = [run.step(reach.dt).x.copy() for _ in range(50)]
    run.restore(50)
    again = [run.step(reach.dt).x.copy() for _ in range(50)]
    assert all(np.array_equal(a, b) for a, b in zip(before, again, strict=True))
    run.couplings = None
    assert run.couplings == ()


def test_built_in_couplings_round_trip_exactly():
    for coupling in (SphereObstacle([0.1, 0.2, 0.3], 0.05, clearance=0.01, influence=0.03,
                                    gain=7.5, dof=(3, 4, 5)),
                     PhaseStopping(1e6, dof=[0, 2]), PhaseStopping(2.5)):  # fmt: skip
        data = json.loads(json.dumps(coupling.to_dict()))
        back = coupling_from_dict(data)
        assert type(back) is type(coupling) and back.to_dict() == coupling.to_dict()


def test_bad_couplings_are_named(reach):
    with pytest.raises(InputError, match=r"must be a cbopt\.dmp\.Coupling"):
        reach.start(coupling=[lambda state: 1.0])

    class Bad(Coupling):
        def __init__(self, rate=1.0, acceleration=None) -> None:
            self._rate, self._acc = rate, acceleration

        def rate(self, state):
            return self._rate

        def acceleration(self, state):
            return self._acc

    for bad, pattern in ((Bad(rate=-1.0), "rate"), (Bad(rate=float("nan")), "rate"),
                         (Bad(rate="fast"), "rate"), (Bad(acceleration=np.ones(2)), "3 finite"),
                         (Bad(acceleration=np.full(3, np.inf)), "3 finite")):  # fmt: skip
        with pytest.raises(InputError, match=pattern):
            reach.start(coupling=bad).step(reach.dt)
    with pytest.raises(InputError, match="couplings checks limits but cannot keep them"):
        reach.rollout(coupling=Coupling(), time_scaling="uniform")
    for bad in (
        {"radius": -1.0},
        {"radius": 0.1, "dof": (0, 1)},
        {"radius": 0.1, "dof": (0, 0, 1)},
    ):
        with pytest.raises(CBOptError):
            SphereObstacle([0, 0, 0], **bad)
    with pytest.raises(ShapeError, match="acts on DOF"):
        SphereObstacle([0, 0, 0], 0.1, dof=(3, 4, 5)).acceleration(
            CouplingState(0.0, 1.0, np.zeros(3), np.zeros(3)))  # fmt: skip
    stop = PhaseStopping(1.0, dof=[4])
    with pytest.raises(ShapeError, match="needs at least 5"):
        stop.observe(np.zeros(3))
    with pytest.raises(InputError, match="gain"):
        PhaseStopping(0.0)
    with pytest.raises(InputError, match="format"):
        coupling_from_dict({"format": "nope"})
    with pytest.raises(InputError, match="incomplete"):
        coupling_from_dict({"format": SphereObstacle.FORMAT, "centre": [0, 0, 0]})

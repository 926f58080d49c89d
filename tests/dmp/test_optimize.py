"""optimize_energy on the two-link arm and the uBot arm: the energy falls while every
subgoal, the goal and all limits hold on the grid (1e-6) and when the optimised DMP is
rolled out again (1e-3 rad); the numbers it reports are the ones it says."""

from __future__ import annotations

import numpy as np
import pytest

from cbopt.dmp import DMP, energy_nlp
from cbopt.dmp.energy_problem import (
    DEVIATION_GROUP,
    GOAL_GROUPS,
    LIMIT_GROUPS,
    build_problem,
    default_step,
    numpy_ops,
)
from cbopt.dmp.optimize import (
    DEFAULT_DEVIATION,
    EnergyResult,
    EnergySettings,
    EnergyStatus,
    optimize_energy,
)
from cbopt.dmp.subgoals import Subgoal
from cbopt.dynamics import DrivenJoints
from cbopt.errors import InputError
from tests.dmp.energy_cases import DT, panda_arm, reach, two_link, ubot_arm

QUIET = EnergySettings(progress=False)


def _optimise(case, **kwargs) -> EnergyResult:
    kwargs = {"settings": QUIET, "joints": case.joints, "dt": DT, **kwargs}
    return optimize_energy(case.dmp, case.robot, kwargs.pop("subgoals", case.subgoals), **kwargs)


@pytest.fixture(scope="module")
def arm_result() -> EnergyResult:
    return _optimise(two_link())


def _torque_energy(robot, driven, traj) -> float:
    """``∫ ‖τ‖² dt`` (trapezoid) of a rollout, by RobotModel directly."""
    tau = robot.inverse_dynamics(driven.configurations(traj.x), driven.velocities(traj.v),
                                 driven.velocities(traj.a))[:, driven.torque_index]  # fmt: skip
    c = np.full(traj.n_steps, DT)
    c[[0, -1]] = DT / 2
    return float(c @ (tau**2).sum(axis=1))


def _check_constraints(case, result, traj, atol, rate_tol=None):
    """Subgoals, goal at rest, joint/velocity/torque limits of ``traj``, checked from its
    samples alone: positions within ``atol`` (rad); the final velocity within ``rate_tol``
    (rad/s, default ``atol``), velocities and torques within ``rate_tol`` of their limits,
    relatively."""
    driven, robot = result.joints, case.robot
    rate_tol = atol if rate_tol is None else rate_tol
    for sg in case.subgoals:
        x = np.array([np.interp(sg.time, traj.t, traj.x[:, j]) for j in range(driven.n_dof)])
        assert sg.violation(x) <= atol, sg.name
    np.testing.assert_allclose(traj.x[-1], case.dmp.goal, atol=atol)
    np.testing.assert_allclose(traj.v[-1], 0.0, atol=rate_tol)
    assert (traj.x[1:] >= driven.lower - atol).all() and (traj.x[1:] <= driven.upper + atol).all()
    assert (np.abs(traj.v[1:]) <= driven.velocity_limit * (1 + rate_tol)).all()
    tau = robot.inverse_dynamics(driven.configurations(traj.x), driven.velocities(traj.v),
                                 driven.velocities(traj.a))  # fmt: skip
    limit = robot.effort_limit
    assert (np.abs(tau) <= limit * (1 + rate_tol)).all()


def test_energy_falls_by_a_tenth_and_every_constraint_holds_on_the_grid(arm_result):
    case = two_link()
    assert arm_result.status is EnergyStatus.OPTIMAL and arm_result.success
    assert arm_result.reduction >= 0.10
    assert arm_result.energy_after < 0.9 * arm_result.energy_before
    assert set(arm_result.violations) == {"via", "pre-grasp", "goal position", "goal velocity",
                                          "goal acceleration", "joint limits", "velocity limits",
                                          "torque limits", DEVIATION_GROUP}  # fmt: skip
    assert max(arm_result.violations.values()) <= 1e-6
    with pytest.raises(TypeError):
        arm_result.violations["via"] = 0.0  # read-only, like the rest of the result
    _check_constraints(case, arm_result, arm_result.trajectory, atol=1e-6)
    np.testing.assert_allclose(arm_result.trajectory.a[-1], 0.0, atol=1e-6)
    assert arm_result.iterations > 0 and arm_result.solve_time > 0
    assert arm_result.dt == pytest.approx(DT)


def test_reported_energies_and_torques_are_recomputable(arm_result):
    case = two_link()
    robot, driven = case.robot, arm_result.joints
    assert arm_result.energy_before == pytest.approx(
        _torque_energy(robot, driven, case.dmp.rollout(dt=DT)), rel=1e-9
    )
    assert arm_result.energy_after == pytest.approx(
        _torque_energy(robot, driven, arm_result.trajectory), rel=1e-9
    )
    traj = arm_result.trajectory
    tau = robot.inverse_dynamics(driven.configurations(traj.x), driven.velocities(traj.v),
                                 driven.velocities(traj.a))  # fmt: skip
    np.testing.assert_allclose(arm_result.torques, tau[:, driven.torque_index], atol=1e-9)
    np.testing.assert_allclose(arm_result.trajectory_before.x, case.dmp.rollout(dt=DT).x,
                               atol=1e-12)  # fmt: skip


def test_rolling_the_optimised_dmp_out_again_keeps_every_constraint(arm_result):
    case = two_link()
    dmp = arm_result.dmp
    # its own default rollout, a copy rebuilt from JSON, and online steps repeat the grid
    again = DMP.from_dict(dmp.to_dict()).rollout()
    np.testing.assert_allclose(again.x, arm_result.trajectory.x, rtol=0, atol=1e-12)
    np.testing.assert_allclose(arm_result.rollout().x, again.x, rtol=0, atol=1e-12)
    run = dmp.start()
    online = np.array([run.step(DT).x for _ in range(again.n_steps - 1)])
    np.testing.assert_allclose(online, again.x[1:], rtol=0, atol=1e-9)
    _check_constraints(case, arm_result, again, atol=1e-6)
    # another step changes the motion by the integrator's interpolation error only
    fine = dmp.rollout(dt=1e-3)
    _check_constraints(case, arm_result, fine, atol=1e-3, rate_tol=2e-2)


def test_the_input_dmp_is_untouched_and_the_result_carries_the_movement(arm_result):
    case = two_link()
    before = case.dmp.to_dict()
    result = _optimise(case)
    assert case.dmp.to_dict() == before
    out = result.dmp
    assert out is not case.dmp and out.n_basis == case.dmp.n_basis and out.K == case.dmp.K
    assert not np.allclose(out.weights, case.dmp.weights)
    np.testing.assert_array_equal(out.goal, case.dmp.goal)
    assert (out.tau, out.dt) == (case.dmp.tau, pytest.approx(DT))
    q = result.configurations()
    assert q.shape == (result.trajectory.n_steps, case.robot.nq)


def test_exact_hessian_cross_check(arm_result):
    """The symbolic RNEA with its exact Hessian (IPOPT) reaches the optimum of the
    Gauss–Newton SQP over Pinocchio."""
    exact = _optimise(two_link(), settings=EnergySettings(progress=False, dynamics="symbolic"))
    assert exact.status is EnergyStatus.OPTIMAL
    assert exact.energy_after == pytest.approx(arm_result.energy_after, rel=1e-4)
    np.testing.assert_allclose(exact.trajectory.x, arm_result.trajectory.x, atol=2e-3)


def test_trust_weight_keeps_the_movement_closer(arm_result):
    case = two_link()
    tight = _optimise(case, settings=EnergySettings(progress=False, trust_weight=1e-1))
    assert tight.success
    assert 0 < tight.reduction < arm_result.reduction
    moved = [np.abs(r.dmp.weights - case.dmp.weights).mean() for r in (tight, arm_result)]
    assert moved[0] < moved[1]


def test_power_objective():
    case = two_link()
    result = _optimise(case, settings=EnergySettings(progress=False, objective="power"))
    assert result.status is EnergyStatus.OPTIMAL
    assert result.reduction >= 0.05
    assert max(result.violations.values()) <= 1e-6
    traj = result.trajectory
    power = np.abs(result.torques * traj.v)  # the arm's two joints are its torque joints
    mean_power = np.abs(result.torques_before * result.trajectory_before.v).mean()
    eps = result.settings.power_smoothing * mean_power
    smooth = np.sqrt(power**2 + eps**2) - eps
    c = np.full(traj.n_steps, DT)
    c[[0, -1]] = DT / 2
    assert result.energy_after == pytest.approx(float(c @ smooth.sum(axis=1)), rel=1e-9)


def test_a_new_goal_and_time_scale():
    case = two_link()
    goal = case.dmp.goal + np.array([0.1, -0.15])
    result = _optimise(case, subgoals=(), goal=goal, tau=1.2)
    assert result.success and result.reduction > 0
    assert tuple(result.violations) == (*GOAL_GROUPS, *LIMIT_GROUPS, DEVIATION_GROUP)
    np.testing.assert_allclose(result.dmp.rollout().x[-1], goal, atol=1e-9)
    assert result.dmp.tau == 1.2 and result.trajectory.t[-1] == pytest.approx(1.2)


def test_ubot_arm_improves_with_the_other_joints_held():
    case = ubot_arm()
    result = _optimise(case)
    assert result.status is EnergyStatus.OPTIMAL
    assert result.reduction >= 0.10
    assert result.joints.joints == case.robot.groups["right_arm"]
    assert result.joints.torque_joints == ("torso_yaw", *case.robot.groups["right_arm"])
    assert max(result.violations.values()) <= 1e-6
    _check_constraints(case, result, result.dmp.rollout(), atol=1e-6)
    _check_constraints(case, result, result.dmp.rollout(dt=1e-3), atol=1e-3, rate_tol=2e-2)
    q = result.configurations()
    held = np.setdiff1d(np.arange(case.robot.nq), case.robot.q_indices("right_arm"))
    np.testing.assert_array_equal(q[:, held], np.tile(case.robot.q0[held], (len(q), 1)))


def test_the_default_grid_resolves_the_gaussians():
    case = two_link()
    assert default_step(case.dmp, case.dmp.tau, 4) == pytest.approx(1.0 / 200)  # 4 per Gaussian
    assert default_step(case.dmp, 2.0, 4) == pytest.approx(2.0 / 200)
    t, x = reach(case.robot.q0, np.array([0.4, 1.4]), np.array([0.3, -0.4]), 1.0)
    coarse = DMP(2).fit(t[::20], x[::20])  # a 50 Hz demonstration keeps its own step
    assert default_step(coarse, 1.0, 4) == pytest.approx(0.02)


def test_the_default_trust_region_keeps_the_shape_and_still_saves_a_tenth(arm_result):
    """Default settings: every joint within ``max_deviation`` of the learned movement at
    every grid sample, and at least 10 % less energy."""
    bound = arm_result.settings.max_deviation
    assert bound == DEFAULT_DEVIATION
    deviation = np.abs(arm_result.trajectory.x - arm_result.trajectory_before.x)
    assert deviation.max() <= bound + 1e-6
    assert arm_result.reduction >= 0.10
    # without the trust region the same problem moves farther and saves more
    free = _optimise(two_link(), settings=EnergySettings(progress=False, max_deviation=np.inf))
    assert free.success and free.violations.keys() == arm_result.violations.keys() - {
        DEVIATION_GROUP
    }
    assert np.abs(free.trajectory.x - free.trajectory_before.x).max() > bound
    assert free.reduction > arm_result.reduction


@pytest.mark.parametrize("bad", [0.0, -0.1, float("nan"), "0.3"])
def test_a_bad_trust_region(bad):
    with pytest.raises(InputError, match="max_deviation"):
        EnergySettings(max_deviation=bad)


def test_screening_reaches_the_unscreened_optimum(arm_result):
    """The screened Gauss–Newton SQP (the default) ends where the SQP with every row does,
    and every row holds there, the ones it left out of its QPs too."""
    case = ubot_arm()
    screened = _optimise(case)
    full = _optimise(case, settings=EnergySettings(progress=False, screening=1.0))
    assert screened.status is EnergyStatus.OPTIMAL and full.status is EnergyStatus.OPTIMAL
    assert screened.energy_after == pytest.approx(full.energy_after, rel=1e-4)
    assert max(screened.violations.values()) <= 1e-6


@pytest.mark.parametrize("bad", [0.0, 1.5, float("nan")])
def test_a_bad_screening_fraction(bad):
    with pytest.raises(InputError, match="screening"):
        EnergySettings(screening=bad)


def test_the_gauss_newton_sqp_reaches_casadis_optimum(arm_result):
    """The structured Gauss–Newton SQP (the default) ends where CasADi's ``sqpmethod`` on
    the general NLP of the same problem does (the solver it replaced), and where IPOPT does."""
    case = two_link()
    for solver in ("sqp", "ipopt"):
        problem = build_problem(case.dmp, DrivenJoints.of(case.robot), case.subgoals, x0=None,
                                goal=None, tau=None, dt=DT, torque_limits=None,
                                objective="torque", smoothing=QUIET.power_smoothing,
                                trust_weight=QUIET.trust_weight, samples_per_basis=4,
                                max_deviation=QUIET.max_deviation)  # fmt: skip
        settings = EnergySettings(progress=False, solver=solver)
        reference = energy_nlp.solve(problem, settings)
        assert reference.success, reference.status
        ops = numpy_ops(problem.joints)
        signals = problem.signals(reference.weights, ops)
        assert arm_result.energy_after == pytest.approx(
            float(problem.energy(signals, ops)), rel=1e-4
        )


def test_the_relative_tolerance_decides_when_it_is_optimal():
    """``optimal`` only once the predicted decrease is within ``relative_tolerance`` of the
    cost: stopped early it says so and is ``stopped``; a tighter tolerance costs iterations
    and lands no higher; the message names the criterion."""
    case = ubot_arm()
    loose = _optimise(case, settings=EnergySettings(progress=False, relative_tolerance=1e-3))
    tight = _optimise(case, settings=EnergySettings(progress=False, relative_tolerance=1e-8))
    early = _optimise(case, settings=EnergySettings(progress=False, max_iterations=1))
    assert loose.status is EnergyStatus.OPTIMAL and tight.status is EnergyStatus.OPTIMAL
    assert "predicted decrease" in loose.message and "1e-08" in tight.message
    assert tight.iterations > loose.iterations
    assert tight.energy_after <= loose.energy_after * (1 + 1e-9)
    assert loose.energy_after == pytest.approx(tight.energy_after, rel=1e-2)
    assert early.status is EnergyStatus.STOPPED and "max_iterations" in early.message
    assert max(early.violations.values()) <= 1e-6


def test_a_7_dof_panda_past_two_subgoals_reaches_optimal():
    """The 7-DOF Panda arm with two subgoals: ``optimal`` (the SQP before cycled to its
    iteration limit here), every constraint on the grid, less energy."""
    case = panda_arm()
    result = _optimise(case)
    assert result.status is EnergyStatus.OPTIMAL, result.message
    assert result.iterations < QUIET.max_iterations
    assert max(result.violations.values()) <= 1e-6
    assert result.reduction > 0.05


def test_a_fine_grid_starts_from_the_coarse_grids_optimum(arm_result):
    """On a grid 3× finer than half the default step the SQP first solves the same request
    on that grid (``coarse_start``) and ends where the cold start does, every constraint
    holding; the message names the coarse grid. On the default grid there is no coarser
    one."""
    case = two_link()
    slower = tuple(Subgoal(3.0 * sg.time, sg.q, sg.tol, name=sg.name) for sg in case.subgoals)
    fine = {"tau": 3.0, "dt": 0.0025, "subgoals": slower}  # default step 3 s / 200 = 15 ms
    warm = _optimise(case, **fine)
    cold = _optimise(case, settings=EnergySettings(progress=False, coarse_start=False), **fine)
    assert warm.status is EnergyStatus.OPTIMAL and cold.status is EnergyStatus.OPTIMAL
    assert "0.0075 s grid" in warm.message and "grid" not in cold.message
    assert warm.energy_after == pytest.approx(cold.energy_after, rel=1e-4)
    assert max(warm.violations.values()) <= 1e-6
    assert warm.dt == cold.dt == pytest.approx(0.0025)
    assert "grid" not in _optimise(case, tau=3.0, dt=None, subgoals=slower).message

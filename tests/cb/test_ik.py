"""One-call IK, weights inside a level, joint limits from outside, collision avoidance."""

from __future__ import annotations

import itertools

import numpy as np
import pinocchio as pin
import pytest

import robots
from cbopt import cb
from cbopt.errors import InputError, UnknownNameError
from cbopt.world import Obstacle

DT = 0.01


def _near_home(robot, rng, spread):
    """A configuration around the home posture, within the limits."""
    q = robot.q0.copy()
    arm = robot.q_indices("arm")
    q[arm] += rng.uniform(-spread, spread, arm.size)
    return robot.clip_to_limits(q, "start")[0]


# ---------------------------------------------------------------------- inverse_kinematics
def test_a_reachable_pose_is_reached_from_twenty_random_starts(panda):
    """Checked on Pinocchio's own placement, not on the controller's residual."""
    rng = np.random.default_rng(7)
    target = panda.frame_placement(_near_home(panda, rng, 0.5), "panda_hand")
    pose = cb.FramePose(panda, "panda_hand", target, "arm", tolerance=1e-7)
    posture = cb.Posture(panda, tau="arm")
    for _ in range(20):
        result = cb.inverse_kinematics(panda, _near_home(panda, rng, 0.7), [pose, posture])
        assert result.status is cb.IKStatus.REACHED and result.success, result
        assert result.goals == (True, False) and result.reached[0]
        reached = panda.frame_placement(result.q, "panda_hand")
        assert np.linalg.norm(reached.translation - target.translation) <= 1e-6
        assert np.linalg.norm(pin.log3(target.rotation.T @ reached.rotation)) <= 1e-6
        assert panda.check_limits(result.q, "IK solution") is not None
        assert result.residuals[0] == pytest.approx(pose.residual(result.q))


def test_the_damping_fades_with_the_error_near_a_singularity(panda, monkeypatch):
    """A reachable target whose solve passes an ill-conditioned hand Jacobian: with the
    damping fading with the residual (Sugihara 2011) it is reached in a few tens of
    steps; with the damping fixed at 0.1 it crept at a few percent a step and ran out of
    iterations at 8e-6. A QP passed in keeps its own settings."""
    rng = np.random.default_rng(3)
    for _ in range(6):  # the sixth configuration of this stream is the case
        q = rng.uniform(np.maximum(panda.lower, -np.pi), np.minimum(panda.upper, np.pi))
    target = panda.frame_placement(q, "panda_hand")

    def tasks():
        pose = cb.FramePose(panda, "panda_hand", target, "arm", tolerance=1e-6)
        return [pose, cb.Posture(panda, tau="arm")]

    qp = cb.HierarchicalQP(panda, cb.ik._IK_SETTINGS)
    settings = qp.settings
    result = cb.inverse_kinematics(panda, panda.q0, tasks(), qp=qp)
    assert result.success and result.iterations < 50, result
    assert qp.settings is settings
    monkeypatch.setattr(cb.ik, "_DAMPING_SCALE", 1e-300)  # the damping fixed: the premise
    fixed = cb.inverse_kinematics(panda, panda.q0, tasks())
    assert fixed.status is cb.IKStatus.MAX_ITERATIONS and fixed.residuals[0] > 1e-6


def test_a_step_spoilt_by_the_posture_is_retried_for_the_goals_alone(monkeypatch):
    """Talos's arm near a singular configuration (σ_min/σ_max = 5e-4), 6e-5 from a
    reachable target: the posture's motion along the hand's null space spoils the hand at
    second order faster than the step corrects it, so no halving helps; the step is then
    computed for the hand alone and the target is reached (it stalled there before)."""
    arm = robots.load("talos_arm")
    rng = np.random.default_rng(0)
    for _ in range(3):  # the third configuration of this stream is the case
        q = rng.uniform(arm.lower, arm.upper)
    frame = "gripper_left_motor_double_link"
    target = arm.frame_placement(q, frame)

    def solve():
        pose = cb.FramePose(arm, frame, target, tolerance=1e-6)
        return cb.inverse_kinematics(arm, arm.q0, [pose, cb.Posture(arm)])

    result = solve()
    assert result.success, result
    monkeypatch.setattr(cb.ik, "_next_retry", lambda *args: cb.ik._AS_SET)  # the premise
    monkeypatch.setattr(cb.ik, "_goal_ratio", lambda *args: None)
    unretried = solve()
    assert unretried.status is cb.IKStatus.STALLED and unretried.residuals[0] > 1e-6


#: Panda configurations whose hand poses, from the home posture at k·dt = 2, ended
#: "stalled" 2.6e-5, 4.2e-6, 4.9e-6 and 1.5e-5 from the target (the line search counted
#: cost changes below 1e-12 as round-off: the last stretch to a tolerance of 1e-6).
TWICE_GAUSS_NEWTON = (
    (0.7249, 1.4004, 1.5975, -2.3401, -1.158, 2.6184, -2.8668, 0.0328, 0.0319),
    (2.4795, 0.1845, -1.8511, -0.4095, 0.8204, 1.7016, -0.7169, 0.0164, 0.0096),
    (2.6659, 1.2481, -2.6035, -2.0077, -1.0546, 0.3226, 0.7337, 0.0319, 0.0125),
    (0.9112, -1.4064, -0.692, -2.6082, 0.9413, 2.4887, -0.7136, 0.0149, 0.0216),
)


@pytest.mark.parametrize("configuration", TWICE_GAUSS_NEWTON)
def test_steps_of_twice_gauss_newton_still_reach_a_tight_tolerance(panda, configuration):
    """With k·dt = 2 every full step flips the error at an unchanged cost; near a cost of
    1e-12 such a step must still count as no better (and be halved into Gauss–Newton's)."""
    target = panda.frame_placement(np.array(configuration), "panda_hand")
    pose = cb.FramePose(panda, "panda_hand", target, gain=2.0, tolerance=1e-6)
    result = cb.inverse_kinematics(panda, panda.q0, [pose, cb.Posture(panda, gain=2.0)])
    assert result.status is cb.IKStatus.REACHED, result
    reached = panda.frame_placement(result.q, "panda_hand")
    assert np.linalg.norm(pin.log6(target.actInv(reached)).vector) <= 1e-6


#: Panda configurations whose hand poses, from the home posture under a posture of gain
#: 0.1, took 41, 45, 47 and 47 steps: the posture's motion along the hand's null space
#: (10 % of what is left of it a step) spoilt the hand at second order, and the hand then
#: closed at 0.9² a step, only as fast as that motion died away.
SLOW_POSTURE = (
    (-2.2668, 1.759, -1.6326, -1.532, 1.965, 1.9179, -1.1819, 0.0255, 0.021),
    (-0.3614, 1.5225, 2.4964, -0.9075, -1.2499, 2.3156, 0.8111, 0.0142, 0.0275),
    (2.3814, -0.0617, -1.6467, -0.2191, 2.4345, 0.449, 2.2081, 0.0256, 0.0173),
    (1.0688, -0.4118, 1.4473, -1.9651, -1.1928, 0.7162, 0.4896, 0.0098, 0.0061),
)


@pytest.mark.parametrize("configuration", SLOW_POSTURE)
def test_a_posture_still_moving_does_not_hold_the_goal_back(panda, configuration, monkeypatch):
    """Near the target a step that leaves more than a tenth of the hand's error (where
    Gauss–Newton would square it) is followed by steps for the hand alone: Gauss–Newton's
    again, a few steps."""
    target = panda.frame_placement(np.array(configuration), "panda_hand")

    def solve():
        pose = cb.FramePose(panda, "panda_hand", target, tolerance=1e-6)
        return cb.inverse_kinematics(panda, panda.q0, [pose, cb.Posture(panda, gain=0.1)])

    result = solve()
    assert result.status is cb.IKStatus.REACHED and result.iterations <= 12, result
    reached = panda.frame_placement(result.q, "panda_hand")
    assert np.linalg.norm(pin.log6(target.actInv(reached)).vector) <= 1e-6
    monkeypatch.setattr(cb.ik, "_goal_ratio", lambda *args: None)  # the premise
    assert solve().iterations >= 30  # 41, 45, 47 and 47 measured


#: A Panda configuration whose hand pose, from the home posture, is approached through a
#: near-singular stretch (σ_min/σ_max ≈ 3e-4 … 1e-3) where the posture's steps along the
#: hand's null space, ~1 rad each, spoil the hand: 121 steps when the damped steps of the
#: hand alone were given up as soon as they lagged, though they kept a 64th of the hand's
#: cost where the set's step had kept half.
NEAR_SINGULAR_APPROACH = (2.6451, 0.3125, 0.9115, -0.4941, -0.3502, 2.9014, -0.5885, 0.0326, 0.0274)


def test_damped_steps_of_the_goals_alone_are_kept_while_they_outpace_the_set(panda, monkeypatch):
    """The goals' levels alone go on computing the steps while, damped near a singular
    configuration, they lag the Gauss–Newton rate but still keep less of the goals' cost
    than the whole set's step that started them."""
    target = panda.frame_placement(np.array(NEAR_SINGULAR_APPROACH), "panda_hand")

    def solve():
        pose = cb.FramePose(panda, "panda_hand", target, tolerance=1e-6)
        return cb.inverse_kinematics(panda, panda.q0, [pose, cb.Posture(panda)])

    result = solve()
    assert result.status is cb.IKStatus.REACHED and result.iterations <= 75, result
    reached = panda.frame_placement(result.q, "panda_hand")
    assert np.linalg.norm(pin.log6(target.actInv(reached)).vector) <= 1e-6
    after = cb.ik._Lagging.after

    def give_up_at_any_lag(self, *args):
        self._set_ratio = 0.0  # the premise: every lagging step of the goals alone ends them
        return after(self, *args)

    monkeypatch.setattr(cb.ik._Lagging, "after", give_up_at_any_lag)
    assert solve().iterations >= 100  # 121 measured


def test_an_unreachable_pose_ends_stalled_with_its_residual(panda):
    far = cb.FramePose(panda, "panda_hand", pin.SE3(np.eye(3), np.array([2.0, 0.0, 0.5])), "arm")
    result = cb.inverse_kinematics(panda, panda.q0, [far, cb.Posture(panda, tau="arm")])
    assert result.status is cb.IKStatus.STALLED and not result.success
    assert not result.reached[0]
    assert result.residuals[0] == pytest.approx(far.residual(result.q))
    # about as close as the stretched-out arm gets: 2 m away, it reaches under 1 m
    assert 1.0 < result.residuals[0] < 2.1
    assert result.iterations < 200


def test_a_target_out_of_reach_stalls_while_the_posture_still_moves():
    """The UR5's tool 3 m out: from step ≈ 40 on its residual is constant to 8 digits
    while the posture level keeps moving the arm (no vanishing step): the solve must say
    stalled then, not run its whole budget into ``max_iterations``."""
    ur5 = robots.load("ur5")
    start = ur5.frame_placement(ur5.q0, "tool0")
    far = cb.FramePose(ur5, "tool0", pin.SE3(start.rotation, start.translation + [3.0, 0, 0]))
    result = cb.inverse_kinematics(ur5, ur5.q0, [far, cb.Posture(ur5)])
    assert result.status is cb.IKStatus.STALLED and result.iterations < 100, result
    resumed = cb.inverse_kinematics(ur5, result.q, [far, cb.Posture(ur5)])  # gains nothing
    assert resumed.status is cb.IKStatus.STALLED
    assert resumed.residuals[0] == pytest.approx(result.residuals[0], rel=1e-6)
    assert 2.0 < result.residuals[0] < 3.1


class Refusing(cb.hqp.backends.Backend):
    """A back-end that solves no level QP."""

    name = "refusing"

    def solve(self, qp):
        return cb.hqp.backends.base.LevelResult(None, False, "refused")


@pytest.fixture
def refusing():
    cb.hqp.backends.register(Refusing)
    yield "refusing"
    cb.hqp.backends._REGISTRY.pop("refusing")


def test_a_failing_goal_level_ends_the_solve_failed(panda, refusing):
    # a target 40 cm away at a gain of 100/s: the velocity limits bind, so the goal's
    # level needs its QP (no closed form), which no back-end solves
    start = panda.frame_placement(panda.q0, "panda_hand")
    goal = pin.SE3(start.rotation, start.translation + [0.0, 0.4, 0.0])
    pose = cb.FramePose(panda, "panda_hand", goal, "arm", gain=100.0)
    qp = cb.HierarchicalQP(panda, cb.HQPSettings(backend=refusing, fallback=()))
    result = cb.inverse_kinematics(panda, panda.q0, [pose, cb.Posture(panda, tau="arm")],
                                   dt=0.01, qp=qp)  # fmt: skip
    assert result.status is cb.IKStatus.FAILED and not result.success
    assert result.iterations == 1 and np.array_equal(result.q, panda.q0)


def test_a_failing_posture_level_below_the_goal_does_not_end_the_solve():
    """Baxter's left finger tip sent to a pose of a random configuration: on the way, an
    elbow at its lower bound and the finger at its upper bound leave the posture level a
    thin wedge that no back-end solves (DAQP says infeasible, ProxQP and OSQP run out of
    iterations). That step keeps the goal's solution and the solve goes on, to a
    constrained stationary point it then reports as stalled — the gradient of ½‖e‖² zero
    on the free joints and pointing out of the box at the bounded ones (KKT)."""
    baxter = robots.load("baxter")
    rng = np.random.default_rng(0)
    low, high = baxter.lower, baxter.upper
    rng.uniform(low, high)  # the second configuration of this stream is the case
    frame = "l_gripper_l_finger_tip"
    target = baxter.frame_placement(rng.uniform(low, high), frame)
    pose = cb.FramePose(baxter, frame, target, tolerance=1e-6)
    qp = cb.HierarchicalQP(baxter, cb.ik._IK_SETTINGS)
    failures = 0
    solve = qp.solve

    def counting(*args, **kwargs):
        nonlocal failures
        v = solve(*args, **kwargs)
        failures += qp.last.solution.level_status[-1] is cb.hqp.LevelStatus.FAILED
        return v

    qp.solve = counting  # type: ignore[method-assign]
    result = cb.inverse_kinematics(baxter, baxter.q0, [pose, cb.Posture(baxter)], qp=qp)
    assert failures, "the case no longer exercises a failing posture level"
    assert result.status is cb.IKStatus.STALLED, result
    rows = pose.velocity_task(result.q)
    gradient = rows.A.T @ rows.error
    at_low, at_high = result.q <= low + 1e-6, result.q >= high - 1e-6
    assert np.abs(gradient[~(at_low | at_high)]).max() < 1e-5
    assert (gradient[at_low] >= -1e-9).all() and (gradient[at_high] <= 1e-9).all()


@pytest.mark.parametrize("tolerance", [None, 1e-8])
def test_a_humanoid_shifts_its_centre_of_mass_over_its_held_feet(talos, tolerance):
    """Talos's feet are held where they stand (level 1: reached at the start, exactly) while
    the CoM moves 2, 1, −3 cm: a linear step keeps the feet only to first order, which
    a strict line search refused step after step (200 steps, still 1.4 cm off); the
    watchdog judges the step with the next one, which corrects the drift."""
    kw = {} if tolerance is None else {"tolerance": tolerance}
    q0 = talos.q0
    soles = ("left_sole_link", "right_sole_link")
    feet = tuple(cb.FramePose(talos, s, talos.frame_placement(q0, s), **kw) for s in soles)
    target = talos.com(q0) + np.array([0.02, 0.01, -0.03])
    com = cb.CenterOfMass(talos, target, **kw)
    result = cb.inverse_kinematics(talos, q0, [feet, com, cb.Posture(talos)])
    assert result.status is cb.IKStatus.REACHED and result.iterations <= 10, result
    for foot in feet:
        drift = pin.log6(foot.target_pose().actInv(talos.frame_placement(result.q, foot.frame)))
        assert np.linalg.norm(drift.vector) <= foot.tolerance
    assert np.linalg.norm(talos.com(result.q) - target) <= com.tolerance


def test_random_centre_of_mass_shifts_over_held_feet_are_all_reached(talos):
    """Twenty CoM offsets of up to 3 cm per axis, feet held, tolerances 1e-6: every one
    reached in a few steps (pink's Gauss–Newton loop reaches the same twenty; cbopt had
    17, 3 of them stuck at a millimetre when a knee closes on its limit and the feet
    drift only linearly back), the feet and CoM checked by Pinocchio."""
    q0 = talos.q0
    soles = {s: talos.frame_placement(q0, s) for s in ("left_sole_link", "right_sole_link")}
    rng = np.random.default_rng(0)
    steps = []
    for _ in range(20):
        goal = talos.com(q0) + rng.uniform(-0.03, 0.03, 3)
        feet = tuple(cb.FramePose(talos, s, T, tolerance=1e-6) for s, T in soles.items())
        com = cb.CenterOfMass(talos, goal, tolerance=1e-6)
        result = cb.inverse_kinematics(talos, q0, [feet, com, cb.Posture(talos)])
        assert result.success, result
        for sole, T in soles.items():
            drift = pin.log6(T.actInv(talos.frame_placement(result.q, sole))).vector
            assert np.linalg.norm(drift) <= 1e-6
        assert np.linalg.norm(talos.com(result.q) - goal) <= 1e-6
        steps.append(result.iterations)
    assert np.median(steps) <= 5 and max(steps) <= 20, steps


def test_feet_knocked_off_by_a_hand_step_are_restored_by_the_feet_alone(talos):
    """Talos's left hand sent to a pose of the arm at (−0.135, 1.8732, …), the feet held:
    the first step (2 rad) knocks the feet 8 cm off, and the next steps of the whole set,
    the hand still pulling, keep them off; the solve crept by halved steps and stalled at
    its start, 2.7 from the target. Steps for the feet alone restore them and keep the
    hand's gain: reached, the feet and the hand checked by Pinocchio."""
    q0, hand = talos.q0, "gripper_left_base_link"
    q = q0.copy()
    q[talos.q_indices("left_arm")] = (-0.135, 1.8732, 0.9209, -1.4398, -1.8469, 0.6185, 0.0354)
    target = talos.frame_placement(q, hand)
    soles = {s: talos.frame_placement(q0, s) for s in ("left_sole_link", "right_sole_link")}
    feet = tuple(cb.FramePose(talos, s, T, tolerance=1e-6) for s, T in soles.items())
    reach = cb.FramePose(talos, hand, target, tolerance=1e-6)
    result = cb.inverse_kinematics(talos, q0, [feet, reach, cb.Posture(talos)])
    assert result.status is cb.IKStatus.REACHED and result.iterations <= 40, result
    for frame, T in [*soles.items(), (hand, target)]:
        assert (
            np.linalg.norm(pin.log6(T.actInv(talos.frame_placement(result.q, frame))).vector)
            <= 1e-6
        )


def test_goals_held_below_their_tolerances_are_no_progress(talos, monkeypatch):
    """Talos's feet and centre of mass held, both hands sent where their arms cannot take
    them together with that centre of mass: the hands sit 0.05 and 0.14 off while the feet
    and the CoM go on shrinking from 1e-13 to 1e-14 — no progress that counts, so the solve
    says stalled (it ran its 200 steps, told "max_iterations")."""
    q0 = talos.q0
    q = q0.copy()
    q[talos.q_indices("left_arm")] = (0.4367, 0.9137, -0.4785, -2.354, -0.404, 0.367, 0.6073)
    q[talos.q_indices("right_arm")] = (1.4109, -1.9371, 2.389, -1.914, 1.6361, -0.9571, -0.1325)
    soles = {s: talos.frame_placement(q0, s) for s in ("left_sole_link", "right_sole_link")}

    def solve():
        feet = tuple(cb.FramePose(talos, s, T, tolerance=1e-6) for s, T in soles.items())
        com = cb.CenterOfMass(talos, talos.com(q0) + np.array([-0.0171, 0.0143, 0.0132]),
                              tolerance=1e-6)  # fmt: skip
        hands = tuple(cb.FramePose(talos, f, talos.frame_placement(q, f), tolerance=1e-6)
                      for f in ("gripper_left_base_link", "gripper_right_base_link"))  # fmt: skip
        return cb.inverse_kinematics(talos, q0, [feet, com, hands, cb.Posture(talos)])

    result = solve()
    assert result.status is cb.IKStatus.STALLED and result.iterations < 100, result
    assert max(result.residuals[:3]) <= 1e-7 and min(result.residuals[3:5]) > 0.01
    counted = cb.ik._no_progress  # every level counted, held or not:
    monkeypatch.setattr(cb.ik, "_no_progress", lambda h, floors: counted(h, [-1.0] * len(floors)))
    assert solve().status is cb.IKStatus.MAX_ITERATIONS  # the premise


def test_feet_and_com_spoilt_by_the_hands_for_steps_on_end_are_restored_alone(talos, monkeypatch):
    """Talos's feet and centre of mass held, both hands sent where the arms cannot take
    them: each step the hands take knocks the feet and the CoM off a little, and they
    then closed at 0.9–1.0 of their cost a step — 200 steps, ending 2.6e-5 and 5.3e-5 off
    their tolerances of 1e-6. Once a level above the last goals lags five steps in a row,
    the steps are computed for the levels up to it alone until it is held: the solve
    stalls with the feet and the CoM held."""
    q0 = talos.q0
    q = q0.copy()
    q[talos.q_indices("left_arm")] = (-0.5382, 1.9487, -2.1463, -1.0471, -1.1568, 1.0602, -0.6085)
    q[talos.q_indices("right_arm")] = (0.8989, -0.3741, -1.3326, -0.2463, 1.8839, -1.3446, 0.2897)
    soles = {s: talos.frame_placement(q0, s) for s in ("left_sole_link", "right_sole_link")}
    hands = ("gripper_left_base_link", "gripper_right_base_link")

    def solve():
        feet = tuple(cb.FramePose(talos, s, T, tolerance=1e-6) for s, T in soles.items())
        com = cb.CenterOfMass(talos, talos.com(q0) + np.array([-0.02, 0.0001, -0.0025]),
                              tolerance=1e-6)  # fmt: skip
        reach = tuple(cb.FramePose(talos, f, talos.frame_placement(q, f), tolerance=1e-6)
                      for f in hands)  # fmt: skip
        return cb.inverse_kinematics(talos, q0, [feet, com, reach, cb.Posture(talos)])

    result = solve()
    assert result.status is cb.IKStatus.STALLED and result.iterations < 200, result
    for sole, T in soles.items():
        drift = pin.log6(T.actInv(talos.frame_placement(result.q, sole))).vector
        assert np.linalg.norm(drift) <= 1e-6
    assert max(result.residuals[:3]) <= 1e-6 and min(result.residuals[3:5]) > 1e-3
    monkeypatch.setattr(cb.ik, "_SUSTAINED", 10**9)  # the premise: no level above lags
    crept = solve()
    assert crept.status is cb.IKStatus.MAX_ITERATIONS and max(crept.residuals[:3]) > 1e-5


def test_solve_ik_is_one_step_of_the_hierarchical_qp(panda):
    lift = pin.SE3(np.eye(3), np.array([0, 0, 0.05]))
    target = panda.frame_placement(panda.q0, "panda_hand") * lift
    pose, posture = cb.FramePose(panda, "panda_hand", target, "arm"), cb.Posture(panda)
    v = cb.solve_ik(panda, panda.q0, [pose, posture], DT)
    expected = cb.HierarchicalQP(panda).solve(panda.q0, cb.stack(pose, posture), DT)
    assert np.allclose(v, expected, atol=1e-12)


def test_ik_bad_input_is_named(panda, ubot):
    pose = cb.FramePose(panda, "panda_hand", pin.SE3.Identity())
    with pytest.raises(InputError, match="drive 'panda'"):
        cb.inverse_kinematics(ubot, ubot.q0, [pose])
    with pytest.raises(InputError, match="max_iterations"):
        cb.inverse_kinematics(panda, panda.q0, [pose], max_iterations=2.5)
    with pytest.raises(InputError, match="goals"):
        cb.inverse_kinematics(panda, panda.q0, [pose], goals=[cb.Posture(panda)])
    with pytest.raises(InputError, match="dt"):
        cb.solve_ik(panda, panda.q0, [pose], 0.0)
    with pytest.raises(InputError, match="HierarchicalQP of 'panda'"):
        cb.solve_ik(panda, panda.q0, [pose], DT, qp=cb.HierarchicalQP(ubot))
    unset = cb.FramePose(panda, "panda_link4", None, name="elbow")
    with pytest.raises(InputError, match="goal elbow has no reference"):  # never reachable
        cb.inverse_kinematics(panda, panda.q0, [pose, unset, cb.Posture(panda)])
    # a controller without a reference that is not a goal adds no rows, as in solve_ik
    result = cb.inverse_kinematics(panda, panda.q0, [pose, unset], goals=[pose])
    assert result.residuals[1] is None and not result.reached[1]


# ---------------------------------------------------------------------- weights in a level
def test_a_weighted_level_is_the_weighted_least_squares_optimum(panda):
    """Two conflicting targets of one frame share a level under a strict height task:
    the level's optimum is the closed-form weighted least squares in the null space of
    the level above, and that level keeps its own residual (no leak)."""
    q = panda.q0
    hand = panda.frame_position(q, "panda_hand")
    height = cb.FramePosition(panda, "panda_hand", hand + [0, 0, 0.01], "arm", axes="z")
    left = cb.FramePosition(panda, "panda_hand", hand + [0.0, 0.02, 0.0], "arm")
    right = cb.FramePosition(panda, "panda_hand", hand + [0.01, -0.02, 0.0], "arm")
    w_left, w_right = 1.0, 9.0
    exact = cb.HQPSettings(solver=cb.hqp.LexicographicSettings())
    hqp = cb.HierarchicalQP(panda, exact)
    level = (cb.Weighted(left, w_left), cb.Weighted(right, w_right))
    v = hqp.solve(q, cb.stack(height, level), DT)

    A1, b1 = height.velocity_task(q)[:2]
    rows = [(np.sqrt(w) * c.velocity_task(q).A, np.sqrt(w) * c.velocity_task(q).b)
            for c, w in ((left, w_left), (right, w_right))]  # fmt: skip
    A2, b2 = np.vstack([r[0] for r in rows]), np.concatenate([r[1] for r in rows])
    x1 = np.linalg.pinv(A1) @ b1
    _, s, Vt = np.linalg.svd(A1)
    N = Vt[int(np.sum(s > 1e-10)) :].T
    z = np.linalg.pinv(A2 @ N, rcond=1e-10) @ (b2 - A2 @ x1)
    assert np.allclose(v, x1 + N @ z, atol=1e-9)
    alone = cb.HierarchicalQP(panda, exact).solve(q, height, DT)
    assert abs(np.linalg.norm(A1 @ v - b1) - np.linalg.norm(A1 @ alone - b1)) <= 1e-9
    unweighted = cb.HierarchicalQP(panda, exact).solve(q, cb.stack(height, (left, right)), DT)
    assert np.abs(v - unweighted).max() > 1e-3  # the weights matter
    assert "9·position(panda_hand)" in str(cb.stack(height, level))


def test_weighted_bad_input_is_named(panda):
    with pytest.raises(InputError, match="weight"):
        cb.Weighted(cb.Posture(panda), 0.0)
    with pytest.raises(InputError, match="controller"):
        cb.Weighted("posture", 1.0)


# ---------------------------------------------------------------------- joint limits
def test_a_start_outside_the_joint_limits_is_pushed_back_inside(panda):
    """Joint 4 starts 0.2 rad beyond its upper limit: every step moves it back (never an
    infeasible QP), at most at the speed limit, until it is inside; then it stays."""
    q = panda.q0.copy()
    (i,) = panda.q_indices("panda_joint4")
    upper = panda.upper[i]
    q[i] = upper + 0.2
    target = panda.frame_placement(panda.q0, "panda_hand")
    hqp = cb.HierarchicalQP(panda)
    composite = cb.stack(cb.FramePose(panda, "panda_hand", target, "arm"), cb.Posture(panda))
    outside = []
    for _ in range(60):
        v = cb.solve_ik(panda, q, composite, DT, qp=hqp)
        assert hqp.last.solution.ok, hqp.last.solution
        q = panda.integrate(q, v * DT)
        outside.append(q[i] - upper)
    beyond = [d for d in outside if d > 0]
    assert all(b < a for a, b in zip([0.2, *beyond], beyond, strict=False))
    assert outside[-1] <= 0.0 and all(d <= 1e-12 for d in outside[len(beyond) :])
    assert panda.check_limits(q, "after the return") is not None


# ---------------------------------------------------------------------- collision avoidance
@pytest.fixture(scope="module")
def ball_scene():
    panda = robots.load("panda")
    hand = panda.frame_position(panda.q0, "panda_hand")
    ball = Obstacle.sphere("ball", 0.06, hand + [0.15, 0.0, -0.05])
    return panda, ball


def _exact_barrier_qp(robot, barrier):
    settings = cb.HQPSettings(solver=cb.hqp.LexicographicSettings(constrained_damping=0.2))
    hqp = cb.HierarchicalQP(robot, settings)
    hqp.add_limit(barrier)
    return hqp


def test_the_panda_never_comes_closer_than_the_safety_distance(ball_scene):
    """The hand aims at the centre of a sphere: sampled every step, no pair gets more than
    1 mm inside the safety distance, and the arm comes to rest against the sphere (the
    closest reachable pose: the hand as near the centre as the safety distance allows)."""
    panda, ball = ball_scene
    d_s = 0.02
    barrier = cb.limits.CollisionAvoidance(panda, [ball], safety_distance=d_s,
                                           influence_distance=0.08)  # fmt: skip
    hqp = _exact_barrier_qp(panda, barrier)
    reach = cb.FramePosition(panda, "panda_hand", ball.pose.translation, "arm", gain=2.0)
    composite = cb.stack(reach, cb.Posture(panda, tau="arm"))
    q, closest, speeds = panda.q0, np.inf, []
    for _ in range(500):
        v = cb.solve_ik(panda, q, composite, DT, qp=hqp)
        assert hqp.last.solution.ok
        q = panda.integrate(q, v * DT)
        closest = min(closest, *barrier.distances(q).values())
        speeds.append(float(np.linalg.norm(v)))
    assert closest >= d_s - 1e-3
    assert max(speeds[-20:]) < 0.05  # at rest
    report = hqp.report(reach)
    assert not report.reached and report.residual > ball.dims[0]
    assert min(barrier.distances(q).values()) == pytest.approx(d_s, abs=2e-3)  # against it


def test_levels_below_an_active_barrier_leave_it_alone(ball_scene):
    """While the dampers bind, the barrier rows hold and the pose level keeps the residual
    it has without the posture below it (≤ 1e-9): strictness is kept."""
    panda, ball = ball_scene
    barrier = cb.limits.CollisionAvoidance(panda, [ball], safety_distance=0.02,
                                           influence_distance=0.08)  # fmt: skip
    hqp, alone = _exact_barrier_qp(panda, barrier), _exact_barrier_qp(panda, barrier)
    reach = cb.FramePosition(panda, "panda_hand", ball.pose.translation, "arm", gain=2.0)
    posture = cb.Posture(panda, tau="arm", gain=5.0)
    q, active = panda.q0, 0
    for _ in range(150):
        v = hqp.solve(q, cb.stack(reach, posture), DT)
        solution = hqp.last.solution
        rows = [lv for lv in solution.levels if isinstance(lv, cb.hqp.Inequality)]
        if rows:
            C, lower = rows[0].C, rows[0].lower
            assert np.all(C @ v >= lower - 1e-9)  # the barrier holds
            active += bool(np.any(np.isclose(C @ v, lower, atol=1e-9)))
            alone.solve(q, reach, DT)
            assert abs(solution.residuals[1] - alone.last.solution.residuals[1]) <= 1e-9
        q = panda.integrate(q, v * DT)
    assert active >= 20  # the barrier really bound


def test_the_damper_row_is_the_distance_rate(ball_scene):
    """``C v`` equals ``ḋ`` by central differences of coal's distances along ``v``."""
    panda, ball = ball_scene
    barrier = cb.limits.CollisionAvoidance(panda, [ball], influence_distance=0.1)
    rng = np.random.default_rng(0)
    q = panda.integrate(panda.q0, rng.normal(size=panda.nv) * 0.1)
    rows = barrier.velocity(cb.ControlState(panda, q), DT)
    assert rows is not None and rows.C.shape[0] >= 3
    near = [pair for pair, d in barrier.last_distances.items() if d < 0.1]
    v, h = rng.normal(size=panda.nv), 1e-6
    ahead, behind = (
        barrier.distances(panda.integrate(q, v * h)),
        barrier.distances(panda.integrate(q, -v * h)),
    )
    rate = np.array([(ahead[p] - behind[p]) / (2 * h) for p in near])
    assert np.allclose(rows.C @ v, rate, atol=1e-5)


def test_a_link_starting_inside_an_obstacle_is_pushed_out():
    """A sphere placed across the Panda's forearm at the start (2.3 cm deep): coal's
    witness points of overlapping pieces are the deepest points, so the normal runs
    against them; every step then increases the distance (it went 4 cm deeper when the
    normal was taken along them) until the safety distance is kept."""
    panda = robots.load("panda")
    hand = panda.frame_position(panda.q0, "panda_hand")
    ball = Obstacle.sphere("ball", 0.06, hand + [0.0, 0.0, -0.15])
    barrier = cb.limits.CollisionAvoidance(panda, [ball], safety_distance=0.02,
                                           influence_distance=0.08)  # fmt: skip
    hqp = cb.HierarchicalQP(panda)
    hqp.add_limit(barrier)
    reach = cb.FramePosition(panda, "panda_hand", ball.pose.translation, "arm", gain=2.0)
    q = panda.q0
    closest = [min(barrier.distances(q).values())]
    assert closest[0] < -0.02
    for _ in range(100):
        v = cb.solve_ik(panda, q, [reach, cb.Posture(panda, tau="arm")], DT, qp=hqp)
        q = panda.integrate(q, v * DT)
        closest.append(min(barrier.distances(q).values()))
    inside = [d for d in closest if d < 0.02 - 1e-3]
    assert all(b > a for a, b in itertools.pairwise(inside))
    assert min(closest[len(inside) :]) >= 0.02 - 1e-3


@pytest.mark.parametrize(
    "offset", [[0.15, 0.0, -0.05], [0.0, 0.0, -0.15]], ids=["outside", "inside"]
)
def test_inverse_kinematics_keeps_the_safety_distance(offset):
    """The hand aimed at the centre of a sphere with inverse_kinematics (steps of 1 s):
    the dampers' linearisation overshot such a step (the hand ended 1.4 cm inside the
    sphere, said "stalled"); with the limits' violation first in the line search the solve
    ends at the safety distance — also from a start with the forearm inside the sphere —,
    and says that it holds."""
    panda = robots.load("panda")
    ball = Obstacle.sphere("ball", 0.06, panda.frame_position(panda.q0, "panda_hand") + offset)
    barrier = cb.limits.CollisionAvoidance(panda, [ball], safety_distance=0.02,
                                           influence_distance=0.08)  # fmt: skip
    qp = cb.HierarchicalQP(panda, cb.ik._IK_SETTINGS)
    qp.add_limit(barrier)
    reach = cb.FramePosition(panda, "panda_hand", ball.pose.translation, "arm")
    result = cb.inverse_kinematics(panda, panda.q0, [reach, cb.Posture(panda, tau="arm")], qp=qp)
    assert result.status is cb.IKStatus.STALLED and not result.reached[0]
    assert min(barrier.distances(result.q).values()) >= 0.02 - 1e-9
    assert result.limit_violation <= 1e-9


def test_a_goal_met_outside_the_joint_limits_is_not_reached_there(panda):
    """The hand's pose at a configuration with joint 4 0.2 rad beyond its limit, from that
    configuration: reached at once, but not within the limits — the solve first brings the
    joint back, and whatever it ends with holds the limits."""
    q = panda.q0.copy()
    (i,) = panda.q_indices("panda_joint4")
    q[i] = panda.upper[i] + 0.2
    pose = cb.FramePose(panda, "panda_hand", panda.frame_placement(q, "panda_hand"), "arm")
    result = cb.inverse_kinematics(panda, q, [pose, cb.Posture(panda, tau="arm")])
    assert result.iterations > 0 and result.limit_violation <= 1e-9
    assert result.q[i] <= panda.upper[i] + 1e-9
    assert result.success == (result.residuals[0] <= pose.tolerance)


def test_a_humanoid_arm_crossing_its_torso_stays_apart():
    """Talos's left arm is driven through its torso (the hand's target is on the far
    side): with the self-collision pair (arm, torso) the distance stays above d_s."""
    talos = robots.load("talos")
    d_s = 0.02
    links = ("arm_left_5_link", "torso_2_link")
    barrier = cb.limits.CollisionAvoidance(talos, self_pairs=[links], safety_distance=d_s,
                                           influence_distance=0.06)  # fmt: skip
    hqp = _exact_barrier_qp(talos, barrier)
    torso = talos.frame_position(talos.q0, "torso_2_link")
    reach = cb.FramePosition(talos, "arm_left_5_link", torso + [0.0, -0.1, 0.0], "left_arm")
    q, closest = talos.q0, np.inf
    for _ in range(300):
        v = cb.solve_ik(talos, q, [reach, cb.Posture(talos, tau="left_arm")], DT, qp=hqp)
        assert hqp.last.solution.ok
        q = talos.integrate(q, v * DT)
        closest = min(closest, *barrier.distances(q).values())
    assert closest >= d_s - 1e-3
    assert min(barrier.distances(q).values()) < 0.06  # it did press against the torso


def test_collision_bad_input_is_named(ball_scene, arm):
    panda, ball = ball_scene
    with pytest.raises(InputError, match="influence_distance"):
        cb.limits.CollisionAvoidance(panda, [ball], safety_distance=0.1, influence_distance=0.05)
    with pytest.raises(UnknownNameError):
        cb.limits.CollisionAvoidance(panda, [ball], links=["no_link"])
    with pytest.raises(InputError, match="two different links"):
        cb.limits.CollisionAvoidance(panda, self_pairs=[("panda_link1", "panda_link1")])
    with pytest.raises(InputError, match="'model'"):
        cb.limits.CollisionAvoidance(panda, self_pairs="all")
    with pytest.raises(InputError, match="gain"):
        cb.limits.CollisionAvoidance(panda, [ball], gain=2.0)


def test_a_velocity_rate_limit_bounds_the_change_of_the_command(panda):
    """Fed its last command as the measured velocity, a far target's command ramps up by
    at most ā dt per step instead of jumping to the speed limits."""
    hqp = cb.HierarchicalQP(panda)
    rate = 5.0  # rad/s²
    hqp.add_limit(cb.limits.VelocityRateLimit(panda, rate))
    far = cb.FramePosition(panda, "panda_hand", [0.3, 0.5, 0.3], "arm", gain=20.0)
    q, v = panda.q0, np.zeros(panda.nv)
    for k in range(30):
        command = hqp.solve(cb.SensorSnapshot(k * DT, q, v), far, DT)
        assert np.all(np.abs(command - v) <= rate * DT + 1e-9)
        q, v = panda.integrate(q, command * DT), command
    assert np.abs(v).max() > 10 * rate * DT  # it did speed up, step by step


def test_the_barrier_refuses_the_acceleration_level(ball_scene):
    panda, ball = ball_scene
    hqp = _exact_barrier_qp(panda, cb.limits.CollisionAvoidance(panda, [ball]))
    with pytest.raises(InputError, match="velocity-level limit"):
        hqp.solve_acceleration(panda.q0, cb.Posture(panda), DT)

"""HierarchicalQP on robots: strict priorities under joint bounds, closed-loop behaviour."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

import robots
from cbopt import cb
from cbopt.cb.hqp import LevelStatus, LexicographicSettings
from cbopt.errors import InputError

EXACT = cb.HQPSettings(solver=LexicographicSettings())  # no singularity damping


def run(robot, composite, q, steps, dt, hqp=None):
    hqp = hqp or cb.HierarchicalQP(robot)
    for _ in range(steps):
        q = robot.integrate(q, hqp.solve(q, composite, dt) * dt)
    return q


# ---------------------------------------------------------------------- 200 configurations
def _stack_for(robot, rng):
    """A demanding stack: far targets at a high gain, so joint bounds bind."""
    q0 = robot.q0
    if robot.name == "two_link_arm":
        tip = cb.FramePosition(robot, "tip", [rng.uniform(-1, 1), 0, rng.uniform(0.5, 2)],
                               axes="xz", gain=20)  # fmt: skip
        return [tip, cb.Posture(robot, gain=5)]
    if robot.name == "panda":
        place = robot.frame_placement(q0, "panda_hand")
        pos = cb.FramePosition(robot, "panda_hand", place.translation + rng.normal(0, 0.3, 3),
                               gain=20)  # fmt: skip
        ori = cb.FrameOrientation(robot, "panda_hand", place.rotation, gain=20)
        return [pos, ori, cb.Posture(robot, gain=5)]
    hands = [cb.FramePosition(robot, f"{s}_hand",
                              robot.frame_position(q0, f"{s}_hand") + rng.normal(0, 0.2, 3),
                              tau=f"{s}_arm", gain=20)
             for s in ("left", "right")]  # fmt: skip
    return [tuple(hands), cb.FrameOrientation(robot, "head", np.eye(3), "head", gain=20),
            cb.Posture(robot, gain=5)]  # fmt: skip


@pytest.mark.parametrize("name", ["two_link_arm", "panda", "ubot"])
def test_two_hundred_configurations_with_active_bounds(
    name, lexicographic_reference, lexicographic_certificate
):
    """No failure, bounds hold, lower levels leave higher residuals alone (≤ 1e-9), and on
    every 4th case the solution is certified lexicographically optimal (KKT at every
    level, by bounded least squares) and equals SLSQP's independent solve wherever
    SLSQP's own answer passes that certificate to 1e-9 (SLSQP fails silently on many uBot
    stacks: many active bounds under equality constraints; and on an ill-conditioned
    stack an answer certified only to 1e-6 was 1.1e-5 away, depending on BLAS's thread
    count, so the reference must be certified tighter than the comparison)."""
    robot = robots.load(name)
    rng = np.random.default_rng(404)
    hqp, partial = cb.HierarchicalQP(robot, EXACT), cb.HierarchicalQP(robot, EXACT)
    vmax = robot.velocity_limit
    active = compared = 0
    leak = deviation = certificate = 0.0
    for case in range(200):
        q = robot.random_configuration(rng, margin=0.002)
        levels = _stack_for(robot, rng)
        v = hqp.solve(q, cb.stack(*levels), dt=0.01)
        sol = hqp.last.solution
        assert sol.ok, (case, sol.level_status)
        assert sol.bound_violation <= 1e-9
        lower, upper = hqp.command_bounds(q, 0.01)
        active += bool(np.any(np.isclose(v, lower, atol=1e-9) | np.isclose(v, upper, atol=1e-9)))
        assert np.all(np.abs(v) <= vmax + 1e-9)
        for k in range(1, len(levels)):
            partial.solve(q, cb.stack(*levels[:k]), dt=0.01)
            higher = partial.last.solution.residuals
            leak = max(leak, *(abs(a - b) for a, b in zip(higher, sol.residuals, strict=False)))
        if case % 4 == 0:
            pairs = [(level.A, level.b) for level in sol.levels]
            certificate = max(
                certificate, *lexicographic_certificate(pairs, sol.lower, sol.upper, v)
            )
            reference = lexicographic_reference(pairs, sol.lower, sol.upper)
            if max(lexicographic_certificate(pairs, sol.lower, sol.upper, reference)) < 1e-9:
                compared += 1
                deviation = max(deviation, float(np.abs(v - reference).max()))
    print(f"{name}: bounds active in {active}/200, leak {leak:.1e}, KKT residual "
          f"{certificate:.1e}, Δ(SLSQP) {deviation:.1e} on {compared} stacks")  # fmt: skip
    assert active >= 100  # the bounds really bind
    assert leak <= 1e-9
    assert certificate <= 1e-6
    assert deviation <= 1e-6 and compared >= 5


# ---------------------------------------------------------------------- uBot behaviour
@pytest.fixture
def ubot_reach(ubot):
    targets = {s: ubot.frame_position(ubot.q0, f"{s}_hand") + np.array([0.08, 0.0, 0.06])
               for s in ("left", "right")}  # fmt: skip
    hands = tuple(cb.FramePosition(ubot, f"{s}_hand", targets[s], tau=f"{s}_arm", gain=3)
                  for s in ("left", "right"))  # fmt: skip
    return hands, targets


def test_ubot_both_hands_reach_subject_to_posture_and_posture_cannot_disturb_them(ubot, ubot_reach):
    hands, targets = ubot_reach
    posture = cb.Posture(ubot, gain=1)
    full, alone = cb.stack(hands, posture), cb.stack(hands)
    hqp, ref = cb.HierarchicalQP(ubot), cb.HierarchicalQP(ubot)
    q = ubot.q0.copy()
    disturbance = 0.0
    trace = []
    for _ in range(400):
        v, v_hands = hqp.solve(q, full, 0.02), ref.solve(q, alone, 0.02)
        for s in ("left", "right"):
            J = ubot.frame_jacobian(q, f"{s}_hand")[:3]
            disturbance = max(disturbance, float(np.abs(J @ (v - v_hands)).max()))
        trace.append(str(hqp.status(hands[0])))
        q = ubot.integrate(q, v * 0.02)
    for s in ("left", "right"):
        assert np.linalg.norm(ubot.frame_position(q, f"{s}_hand") - targets[s]) < 1e-4
    assert disturbance <= 1e-9  # the posture moved nothing the hands can see
    assert [str(hqp.status(h)) for h in hands] == ["1", "1"]
    assert "".join(trace).count("01") == 1 and "10" not in "".join(trace)
    assert posture.potential(q) > 0.0  # the posture did what it could in the null space


def test_a_controller_moves_only_its_own_joints(ubot, ubot_reach):
    hands, _ = ubot_reach
    hqp = cb.HierarchicalQP(ubot)
    right = hands[1]
    v = hqp.solve(ubot.q0, right, 0.02)
    others = right.tau.mask == 0
    assert np.abs(v[others]).max() <= 1e-12 and np.abs(v[~others]).max() > 1e-3
    head = cb.FrameOrientation(ubot, "head", np.eye(3) @ np.diag([1, -1, -1]), "head")
    v = hqp.solve(ubot.q0, cb.stack(right, head), 0.02)
    own = (right.tau.mask + head.tau.mask) > 0
    assert np.abs(v[~own]).max() <= 1e-12


def test_continuous_wheels_turn_the_short_way_and_stay_on_the_circle(ubot):
    target = ubot.q0.copy()
    wheel = ubot.q_indices("left_wheel_joint")
    target[wheel] = [np.cos(2 * np.pi - 0.3), np.sin(2 * np.pi - 0.3)]  # −0.3 rad, mod 2π
    wheels = cb.Posture(ubot, target, tau="wheels", gain=5)
    hqp = cb.HierarchicalQP(ubot)
    v = hqp.solve(ubot.q0, wheels, 0.01)
    assert v[ubot.v_indices("left_wheel_joint")[0]] < 0  # backwards, not 5.98 rad forwards
    q = run(ubot, wheels, ubot.q0, 300, 0.01, hqp)
    assert np.isclose(np.hypot(*q[wheel]), 1.0, atol=1e-12)
    assert np.allclose(q[wheel], target[wheel], atol=1e-6)
    assert q.shape == (15,)


def test_floating_base_talos_keeps_its_feet_while_lowering_its_com():
    talos = robots.load("talos")
    q0 = talos.q0
    feet = []
    for sole in ("left_sole_link", "right_sole_link"):
        place = talos.frame_placement(q0, sole)
        feet += [cb.FramePosition(talos, sole, place.translation, gain=10),
                 cb.FrameOrientation(talos, sole, place.rotation, gain=10)]  # fmt: skip
    target = talos.com(q0) - [0.0, 0.0, 0.05]
    com = cb.CenterOfMass(talos, target, gain=5)
    q = run(talos, cb.stack(tuple(feet), com, cb.Posture(talos)), q0, 200, 0.02)
    assert np.linalg.norm(talos.com(q) - target) < 1e-4
    for c in feet:
        assert np.abs(c.error(q)).max() < 1e-8
    base = talos.q_indices("root_joint")
    assert np.isclose(np.linalg.norm(q[base][3:]), 1.0)  # the quaternion stays unit
    assert abs(q[base][2] - q0[base][2]) > 0.03  # the base came down


def test_a_floating_base_posture_is_the_identity_outside_the_base_block(panda):
    """``Posture.jacobian_block``: on Talos (a free flyer, then one-DOF joints) the
    posture's Jacobian is the identity outside the free flyer's 6 × 6 diagonal block, at
    random configurations and targets; no block on a fixed base or a posture on part of
    the robot."""
    talos = robots.load("talos")
    rng = np.random.default_rng(11)
    posture = cb.Posture(talos)
    block = posture.jacobian_block()
    assert block == slice(0, 6)
    outside = np.ones((talos.nv, talos.nv), dtype=bool)
    outside[block, block] = False
    for _ in range(5):
        posture.target = talos.random_configuration(rng, margin=0.01)
        J = posture.jacobian(talos.random_configuration(rng, margin=0.01))
        assert np.array_equal(J[outside], np.eye(talos.nv)[outside])
    assert cb.Posture(panda).jacobian_block() is None
    assert cb.Posture(talos, tau="left_arm").jacobian_block() is None


@pytest.mark.parametrize("with_com", [True, False])
def test_talos_ticks_with_the_block_closed_form_equal_the_general_cascade(with_com):
    """Talos, feet ◁ CoM ◁ posture with a moving CoM target (or feet ◁ posture with a
    moving left foot, a feet level conditioned below the damping threshold: damped) in
    closed loop:
    each tick's command equals the general solve of the same problem (``hqp.problem``, no
    block structure: the SVD cascade) to 1e-9, on ticks where the block closed form
    (:func:`~cbopt.cb.hqp.projected.block_identity_level`) is taken — certified, in the
    box — as on those it is not."""
    from cbopt.cb.hqp.projected import closed_form

    talos = robots.load("talos")
    feet = [cb.FramePose(talos, sole, talos.frame_placement(talos.q0, sole), gain=5.0)
            for sole in ("left_sole_link", "right_sole_link")]  # fmt: skip
    start = talos.com(talos.q0)
    com = cb.CenterOfMass(talos, start, gain=5.0)
    posture = cb.Posture(talos, gain=5.0)
    composite = cb.stack(tuple(feet), com, posture) if with_com else cb.stack(tuple(feet), posture)
    hqp, q = cb.HierarchicalQP(talos), talos.q0
    s, worst, taken = hqp.settings.solver, 0.0, 0
    for k in range(80):
        offset = 0.03 * np.array([np.cos(k / 10) - 1.0, np.sin(k / 10), -0.5])
        com.target = start + offset
        if not with_com:  # the left foot moves instead
            foot = talos.frame_placement(talos.q0, "left_sole_link")
            feet[0].target = pin.SE3(foot.rotation, foot.translation + offset)
        levels, lower, upper = hqp.problem(q, composite, 0.01)
        taken += closed_form(levels, [False] * len(levels), lower, upper, columns=None,
                             floor=s.damping_threshold, rank_tolerance=s.rank_tolerance,
                             feasibility_tolerance=s.feasibility_tolerance, minimum_norm=True,
                             block=posture.jacobian_block(),
                             damping=s.damping) is not None  # fmt: skip
        v = hqp.solve(q, composite, 0.01)
        general = cb.hqp.solve_lexicographic(levels, lower, upper, settings=s)
        worst = max(worst, float(np.abs(v - general.x).max()))
        q = talos.integrate(q, v * 0.01)
    print(f"largest difference {worst:.1e}; block closed form on {taken}/80 ticks")
    assert worst <= 1e-9 and taken >= 20


# ---------------------------------------------------------------------- convergence in loop
def test_convergence_predicate_in_closed_loop(arm):
    target = arm.frame_position(np.array([-0.9, 0.9]), "tip")
    reach = cb.FramePosition(arm, "tip", target, axes="xz", gain=4)
    hqp = cb.HierarchicalQP(arm)
    q, trace = arm.q0.copy(), []
    for _ in range(300):
        q = arm.integrate(q, hqp.solve(q, reach, 0.01) * 0.01)
        trace.append(str(hqp.status(reach)))
    text = "".join(trace)
    assert text.startswith("0") and text.endswith("1")
    assert text.count("01") == 1 and "10" not in text  # 0 → 1 exactly once
    blocked = cb.FramePosition(arm, "tip", target, axes="xz", gain=4)
    stuck = arm.q0.copy()  # an obstacle holds the arm: commands are not executed
    trace = []
    for _ in range(300):
        hqp.solve(stuck, blocked, 0.01)
        trace.append(str(hqp.status(blocked)))
    assert set(trace) == {"0"} and hqp.blocked(blocked)
    assert blocked.potential(stuck) > 1e-3  # high and flat


def test_near_the_stretched_singularity_velocities_stay_bounded_and_smooth(arm):
    vmax = arm.velocity_limit
    for q0, target in [([0.0, 1e-4], [1.5, 0, 1.2]), ([0.0, 0.0], [1.5, 0, 1.2]),
                       ([0.3, 1e-3], [1.0, 0, 1.8])]:  # fmt: skip
        reach = cb.FramePosition(arm, "tip", target, axes="xz", gain=10)
        hqp = cb.HierarchicalQP(arm)
        q, vs = np.array(q0), []
        for _ in range(300):
            v = hqp.solve(q, reach, 0.01)
            vs.append(v)
            q = arm.integrate(q, v * 0.01)
        vs = np.array(vs)
        assert np.isfinite(vs).all() and np.all(np.abs(vs) <= vmax + 1e-12)
        assert np.abs(np.diff(vs, axis=0)).max() < 0.5  # no bang-bang between the limits
        assert str(hqp.status(reach)) == "1" and not hqp.blocked(reach)
        stretched = np.linalg.norm(arm.frame_position(q, "tip") - [0, 0, 1.2])
        assert stretched == pytest.approx(1.1, abs=1e-3)  # reaches as far as it can


def test_exact_least_squares_chatters_at_the_singularity_without_damping(arm):
    """Why the HQP damps near singularities by default (and solve_lexicographic does not)."""
    reach = cb.FramePosition(arm, "tip", [1.5, 0, 1.2], axes="xz", gain=10)
    hqp = cb.HierarchicalQP(arm, EXACT)
    q, vs = np.array([0.0, 1e-4]), []
    for _ in range(50):
        vs.append(hqp.solve(q, reach, 0.01))
        q = arm.integrate(q, vs[-1] * 0.01)
    assert np.abs(np.diff(vs, axis=0)).max() > 5.0


# ---------------------------------------------------------------------- limits
def _beyond(robot, q_target):
    """A controller pulling every joint to ``q_target``, which may lie beyond the limits (a
    posture target there is refused: a tracked reference may leave them)."""
    zero = np.zeros(robot.nv)
    return cb.TrajectoryTracking(robot, "all", lambda t: (q_target, zero), gain=20)


def test_position_limits_hold_against_a_reference_beyond_them(panda):
    posture = _beyond(panda, panda.upper + 0.5)
    hqp = cb.HierarchicalQP(panda)
    q = panda.q0.copy()
    for _ in range(200):
        q = panda.integrate(q, hqp.solve(q, posture, 0.01) * 0.01)
        assert np.all(q <= panda.upper + 1e-12) and np.all(q >= panda.lower - 1e-12)
    assert np.allclose(q, panda.upper, atol=1e-3)  # pressed against the limits


def test_joint_limit_potential_keeps_joints_out_of_the_margin(panda):
    limits = cb.JointLimits(panda, margin=0.1, gain=10)
    push = cb.Posture(panda, panda.upper, gain=10)
    q = run(panda, cb.stack(limits, push), panda.q0, 300, 0.01)
    arm_joints = slice(0, 7)
    assert np.all(q[arm_joints] <= limits.safe_upper[arm_joints] + 1e-3)


def test_a_joint_outside_its_range_is_driven_back(arm):
    hqp = cb.HierarchicalQP(arm)
    q = arm.upper + np.array([0.2, 0.0])
    v = hqp.solve(q, _beyond(arm, arm.upper + 1.0), 0.01)
    assert v[0] == pytest.approx(-arm.velocity_limit[0])


# ---------------------------------------------------------------------- acceleration level
def test_torque_control_through_forward_dynamics(ubot, ubot_reach):
    hands, targets = ubot_reach
    composite = cb.stack(hands, cb.Posture(ubot, gain=1))
    hqp = cb.HierarchicalQP(ubot)
    q, v, dt = ubot.q0.copy(), np.zeros(ubot.nv), 0.005
    q_idx, _ = ubot.bounded_coordinates()
    for k in range(1200):
        sensors = cb.SensorSnapshot.at(ubot, q, v, t=k * dt)
        tau = hqp.solve_torque(sensors, composite, dt)
        a = hqp.last.command
        assert np.allclose(tau, ubot.inverse_dynamics(q, v, a))
        assert np.all(np.abs(tau) <= ubot.effort_limit + 1e-6)
        v = v + ubot.forward_dynamics(q, v, tau) * dt
        q = ubot.integrate(q, v * dt)
        assert np.all(np.abs(v) <= ubot.velocity_limit + 1e-9)
        assert np.all(q[q_idx] <= ubot.upper[q_idx] + 1e-9)
        assert np.all(q[q_idx] >= ubot.lower[q_idx] - 1e-9)
    for s in ("left", "right"):
        assert np.linalg.norm(ubot.frame_position(q, f"{s}_hand") - targets[s]) < 1e-3
    assert [str(hqp.status(h)) for h in hands] == ["1", "1"]


def test_acceleration_bounds_brake_before_a_limit(arm):
    hqp = cb.HierarchicalQP(arm, acceleration_limit=10.0)
    q = arm.upper - np.array([0.05, 1.0])
    v = np.array([3.0, 0.0])  # 3 rad/s towards a limit 5 cm away: must brake now
    lo, hi = hqp.command_bounds(cb.SensorSnapshot(0.0, q, v), 0.01, acceleration=True)
    assert hi[0] == pytest.approx(-10.0) and lo[0] == pytest.approx(-10.0)
    assert lo[1] < 0 < hi[1]


# ---------------------------------------------------------------------- squeeze, tracking
def test_squeeze_settles_on_the_target_force_against_a_spring_box(ubot):
    """A virtual box between the hands: force = k·(width − separation)⁺ on each hand."""
    q = ubot.q0.copy()
    gap = ubot.frame_position(q, "right_hand") - ubot.frame_position(q, "left_hand")
    width, k = np.linalg.norm(gap) - 0.005, 5000.0
    squeeze = cb.Squeeze(ubot, 20.0, tau="arms", gain=5)
    composite = cb.stack(squeeze, cb.Posture(ubot))
    hqp = cb.HierarchicalQP(ubot)
    for i in range(300):
        gap = ubot.frame_position(q, "right_hand") - ubot.frame_position(q, "left_hand")
        sep = np.linalg.norm(gap)
        f = k * max(0.0, width - sep) * gap / sep
        forces = {"left_hand": -f, "right_hand": f}
        sensors = cb.SensorSnapshot.at(ubot, q, t=0.01 * i, contact_forces=forces)
        q = ubot.integrate(q, hqp.solve(sensors, composite, 0.01) * 0.01)
    assert squeeze.squeeze_force(sensors) == pytest.approx(20.0, abs=0.01)
    assert str(hqp.status(squeeze)) == "1"


def test_tracking_follows_a_sampled_reference_then_converges(arm):
    t = np.linspace(0.0, 2.0, 201)
    x = np.stack([-1.2 + 0.5 * np.sin(np.pi * t / 2), 0.6 + 0.3 * t], axis=1)
    tracker = cb.TrajectoryTracking(arm, "arm", cb.SampledReference(t, x), gain=10)
    hqp = cb.HierarchicalQP(arm)
    q, errors, trace = x[0].copy(), [], []
    for i in range(300):
        sensors = cb.SensorSnapshot.at(arm, q, t=0.01 * i)
        q = arm.integrate(q, hqp.solve(sensors, tracker, 0.01) * 0.01)
        errors.append(np.abs(q - tracker.reference(0.01 * (i + 1))[0]).max())
        trace.append(str(hqp.status(tracker)))
    assert max(errors) < 0.01 and errors[-1] < 1e-6
    assert "1" not in "".join(trace[:200])  # never "converged" while the reference moves
    assert trace[-1] == "1"
    tracker.reference = None
    hqp.solve(arm.q0, tracker, 0.01)
    assert str(hqp.status(tracker)) == "−"


# ---------------------------------------------------------------------- bad input
def test_bad_input_is_named(ubot, panda):
    hqp = cb.HierarchicalQP(ubot)
    posture = cb.Posture(ubot)
    with pytest.raises(InputError, match="dt"):
        hqp.solve(ubot.q0, posture, 0.0)
    with pytest.raises(InputError, match="panda"):
        hqp.solve(ubot.q0, cb.Posture(panda), 0.01)
    with pytest.raises(InputError, match="bounds"):
        cb.HierarchicalQP(ubot, cb.HQPSettings(backend="numpy"))
    with pytest.raises(InputError, match="sensor snapshot"):

        class Partial:
            t, q = 0.0, ubot.q0

        hqp.solve(Partial(), posture, 0.01)
    with pytest.raises(InputError, match="position_gain"):
        cb.HierarchicalQP(ubot, cb.HQPSettings(position_gain=0.0))


@pytest.mark.parametrize(
    ("settings", "named"),
    [
        (lambda: cb.HQPSettings(backend=3), "HQPSettings.backend"),
        (lambda: cb.HQPSettings(hierarchy=None), "HQPSettings.hierarchy"),
        (lambda: cb.HQPSettings(position_gain="0.5"), "HQPSettings.position_gain"),
        (lambda: cb.HQPSettings(acceleration_limit=[1.0]), "HQPSettings.acceleration_limit"),
        (lambda: cb.HQPSettings(torque_limits="no"), "HQPSettings.torque_limits"),
        (lambda: cb.HQPSettings(solver=None), "HQPSettings.solver"),
        (lambda: cb.HQPSettings(hierarchy_settings={}), "HQPSettings.hierarchy_settings"),
        (lambda: LexicographicSettings(damping=-0.1), "LexicographicSettings.damping"),
        (lambda: LexicographicSettings(damping_threshold=float("nan")), "damping_threshold"),
        (lambda: LexicographicSettings(rank_tolerance=0.0), "LexicographicSettings.rank_tol"),
        (lambda: LexicographicSettings(minimum_norm="yes"), "LexicographicSettings.minimum_n"),
        (lambda: cb.hqp.DaqpHierarchySettings(primal_tol=-1.0), "DaqpHierarchySettings.primal"),
        (lambda: cb.hqp.DaqpHierarchySettings(iter_limit=2.5), "DaqpHierarchySettings.iter_l"),
    ],
)
def test_bad_settings_are_named_when_built(settings, named):
    """A wrong type or value in the QP's settings is refused where it is written, naming
    the field (a truthy string for a flag or a negative damping was taken silently)."""
    with pytest.raises(InputError, match=named):
        settings()


def test_failed_levels_are_reported_not_raised(ubot):
    """Every level status is in the step record; a healthy stack reports all optimal."""
    hqp = cb.HierarchicalQP(ubot)
    hqp.solve(ubot.q0, cb.Posture(ubot), 0.01)
    assert all(s is LevelStatus.OPTIMAL for s in hqp.last.solution.level_status)
    assert hqp.last.levels == (("posture(all)",),)


# ---------------------------------------------------------------------- the tick's shortcuts
def test_solving_on_the_driven_joints_gives_the_whole_problems_solution(panda):
    """The arm's stacks leave the fingers to no controller: the tick solves on the arm's
    columns (the posture on them the identity), and its command equals the cascade's on
    the whole problem (``hqp.problem``, every column) — to round-off where every level has
    its closed form, to the level QPs' accuracy where bounds bind (measured 2e-10 rad/s) —
    with the fingers at 0 and the freedom they leave counted in the nullity."""
    rng = np.random.default_rng(7)
    hqp = cb.HierarchicalQP(panda)
    start = panda.frame_placement(panda.q0, "panda_hand")
    pose = cb.FramePose(panda, "panda_hand", start, "arm", gain=20.0)
    position = cb.FramePosition(panda, "panda_hand", start.translation, "arm", gain=20.0)
    orientation = cb.FrameOrientation(panda, "panda_hand", start.rotation, "arm", gain=20.0)
    posture = cb.Posture(panda, tau="arm", gain=0.2)
    fingers = [i for i in range(panda.nv) if i not in set(posture.tau.v_indices)]
    bound, worst = 0, {True: 0.0, False: 0.0}  # by: some level needed a QP
    closed_form = 0
    for case in range(60):
        q = panda.random_configuration(rng, margin=0.01)
        near = panda.frame_placement(q, "panda_hand")  # a step away: the closed form
        goal = pin.SE3(start.rotation, start.translation + rng.normal(0, 0.3, 3)) if case % 3 else (
            pin.SE3(near.rotation, near.translation + rng.normal(0, 0.003, 3)))  # fmt: skip
        pose.target = goal
        position.target, orientation.target = goal.translation, goal.rotation
        composite = (
            cb.stack(pose, posture) if case % 2 else cb.stack(position, orientation, posture)
        )
        v = hqp.solve(q, composite, 0.01)
        whole = cb.hqp.solve_lexicographic(*hqp.problem(q, composite, 0.01),
                                           settings=hqp.settings.solver)  # fmt: skip
        qp = whole.qp_solves > 0
        closed_form += not qp
        worst[qp] = max(worst[qp], float(np.abs(v - whole.x).max()))
        assert hqp.last.solution.nullity == whole.nullity
        assert np.all(v[fingers] == 0.0)
        lower, upper = hqp.command_bounds(q, 0.01)
        bound += bool(np.any(np.isclose(v, lower) | np.isclose(v, upper)))
    print(f"largest difference {worst}; bounds active in {bound}/60, closed form {closed_form}")
    assert worst[False] <= 1e-12 and worst[True] <= 1e-9 and bound >= 10 and closed_form >= 10


def test_a_failed_daqp_hierarchy_tick_is_counted_and_solved_by_the_cascade(panda):
    """DAQP stopped before its first step (iteration limit 0) fails every tick: each is
    solved by the cascade, counted in ``hierarchy_fallbacks`` and flagged on the step."""
    stopped = cb.hqp.DaqpHierarchySettings(iter_limit=0)
    settings = cb.HQPSettings(hierarchy="daqp", hierarchy_settings=stopped)
    hqp, cascade = cb.HierarchicalQP(panda, settings), cb.HierarchicalQP(panda)
    target = panda.frame_position(panda.q0, "panda_hand") + np.array([0.05, 0.0, 0.0])
    composite = cb.stack(cb.FramePosition(panda, "panda_hand", target), cb.Posture(panda))
    for k in range(3):
        v = hqp.solve(panda.q0, composite, 0.01)
        assert hqp.hierarchy_fallbacks == k + 1 and hqp.last.hierarchy_fallback
        assert hqp.last.solution.backend == cb.hqp.DEFAULT_BACKEND
        np.testing.assert_array_equal(v, cascade.solve(panda.q0, composite, 0.01))
    working = cb.HierarchicalQP(panda, cb.HQPSettings(hierarchy="daqp"))
    working.solve(panda.q0, composite, 0.01)
    assert working.hierarchy_fallbacks == 0 and not working.last.hierarchy_fallback


def test_a_refused_closed_form_is_skipped_for_a_while_with_the_same_commands(panda):
    """A far pose target at a high gain: the velocity bounds bind, so the closed form is
    refused (its answer outside the box) and the HQP goes straight to the cascade for the
    next 1, 2, 4 … ticks (``HQPSolution.closed_form`` ``None``); the commands equal the
    general solve of the same problems throughout, and once the hand is near the target
    the closed form is taken again."""
    start = panda.frame_placement(panda.q0, "panda_hand")
    goal = pin.SE3(start.rotation, start.translation + np.array([0.3, 0.2, -0.3]))
    pose = cb.FramePose(panda, "panda_hand", goal, "arm", gain=40.0)
    composite = cb.stack(pose, cb.Posture(panda, tau="arm", gain=1.0))
    hqp, q, flags, worst = cb.HierarchicalQP(panda), panda.q0, [], 0.0
    for _ in range(300):
        problem = hqp.problem(q, composite, 0.01)
        v = hqp.solve(q, composite, 0.01)
        general = cb.hqp.solve_lexicographic(*problem, settings=hqp.settings.solver)
        worst = max(worst, float(np.abs(v - general.x).max()))
        flags.append(hqp.last.solution.closed_form)
        q = panda.integrate(q, v * 0.01)
    print(f"largest difference {worst:.1e}; flags {flags[:12]}")
    assert flags[:7] == [False, None, False, None, None, False, None]
    assert worst <= 1e-9 and flags[-1] is True

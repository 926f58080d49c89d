"""Limits as objects of the hierarchical QP: the defaults, a user's own (a minimum height
of a frame), their precedence, and strict priorities below them."""

from __future__ import annotations

import numpy as np
import pytest

from cbopt import cb
from cbopt.cb.limits import Box, Limit, Rows, merge_boxes
from cbopt.errors import InputError, UnknownNameError


class MinimumHeight(Limit):
    """A frame stays at or above ``z_min`` (m). Velocity level, with ``γ`` as the position
    limit's: ``J_z(q) v ≥ γ (z_min − z(q)) / dt`` — the height closes at most the fraction
    ``γ`` of its distance to ``z_min`` per step."""

    name = "minimum height"

    def __init__(self, robot, frame, z_min, gain=0.5):
        self.robot, self.frame, self.z_min, self.gain = robot, frame, z_min, gain

    def velocity(self, state, dt):
        kin = state.kinematics
        z, Jz = kin.position(self.frame)[2], kin.jacobian(self.frame)[2:3]
        return Rows(Jz, np.array([self.gain * (self.z_min - z) / dt]), np.array([np.inf]))


def test_a_users_limit_holds_and_the_levels_below_stay_strict(ubot):
    """The right hand reaches for a point 15 cm below a floor of its own 5 cm under its
    start: the limit keeps it at the floor (to solver tolerance) at every step, the reach
    converges at the closest point it may, and the posture below the reach never changes
    the reach's optimum (the same reach residual with and without it)."""
    start = ubot.frame_position(ubot.q0, "right_hand")
    z_min = start[2] - 0.05
    target = np.array([start[0] + 0.1, start[1], z_min - 0.15])
    reach = cb.FramePosition(ubot, "right_hand", target, tau="right_arm", gain=2.0)
    posture = cb.Posture(ubot, tau="arms", gain=1.0)
    with_posture, alone = cb.HierarchicalQP(ubot), cb.HierarchicalQP(ubot)
    for hqp in (with_posture, alone):
        hqp.add_limit(MinimumHeight(ubot, "right_hand", z_min))
    q, lowest, leak, dt = ubot.q0.copy(), np.inf, 0.0, 0.02
    active = 0
    for _ in range(300):
        v = with_posture.solve(q, cb.stack(reach, posture), dt)
        alone.solve(q, reach, dt)
        top = with_posture.last.solution.residuals
        leak = max(leak, abs(top[1] - alone.last.solution.residuals[1]))
        q = ubot.integrate(q, v * dt)
        z = ubot.frame_position(q, "right_hand")[2]
        lowest = min(lowest, z)
        active += abs(z - z_min) < 1e-3
    assert lowest >= z_min - 1e-6  # the limit held at every step
    assert active > 100  # ... while pressing on it
    assert leak <= 1e-9  # the posture cannot change the reach's optimum
    hand = ubot.frame_position(q, "right_hand")
    assert hand[2] == pytest.approx(z_min, abs=1e-4)  # as low as allowed
    assert str(with_posture.status(reach)) == "1"  # converged, at a constrained minimum:
    assert np.linalg.norm(hand - target) == pytest.approx(_closest(ubot, q, target, z_min),
                                                          abs=2e-3)  # fmt: skip
    names = [level.name for level in with_posture.last.solution.levels]
    assert names[0] == "minimum height"


def _closest(robot, q, target, z_min):
    """The least distance of the right hand to ``target`` at heights ≥ ``z_min``, over the
    right arm's joints within their limits (SciPy's SLSQP, from ``q``)."""
    from scipy.optimize import minimize

    iq = robot.q_indices("right_arm")

    def hand(x):
        full = q.copy()
        full[iq] = x
        return robot.frame_position(full, "right_hand")

    above = {"type": "ineq", "fun": lambda x: hand(x)[2] - z_min}
    best = minimize(lambda x: np.sum((hand(x) - target) ** 2), q[iq], method="SLSQP",
                    bounds=list(zip(robot.lower[iq], robot.upper[iq], strict=True)),
                    constraints=[above])  # fmt: skip
    return float(np.sqrt(best.fun))


def test_limits_are_objects_of_the_qp(ubot):
    hqp = cb.HierarchicalQP(ubot)
    assert [limit.name for limit in hqp.limits] == [
        "acceleration limits", "velocity limits", "position limits", "torque limits"
    ]  # fmt: skip
    removed = hqp.remove_limit("position limits")
    assert isinstance(removed, cb.limits.PositionLimit) and len(hqp.limits) == 3
    q = ubot.q0.copy()
    q[ubot.q_indices("right_elbow")] = ubot.upper[ubot.q_indices("right_elbow")] - 1e-3
    at_limit = q.copy()
    at_limit[ubot.q_indices("right_elbow")] = ubot.upper[ubot.q_indices("right_elbow")]
    far = cb.Posture(ubot, at_limit, tau="right_arm", gain=200.0)  # asks 0.2 rad/s
    _, upper = hqp.command_bounds(q, 0.01)
    assert np.allclose(upper, ubot.velocity_limit)  # no position bound any more
    elbow = ubot.v_indices("right_elbow")
    assert hqp.solve(q, far, 0.01)[elbow] == pytest.approx(0.2)
    hqp.add_limit(removed)
    assert hqp.solve(q, far, 0.01)[elbow] == pytest.approx(0.05)  # γ = 0.5 of 1 mm per step
    with pytest.raises(InputError, match="already a limit"):
        hqp.add_limit(removed)
    with pytest.raises(UnknownNameError, match="did you mean 'velocity limits'"):
        hqp.remove_limit("velocity limit")
    with pytest.raises(InputError, match=r"must be a cbopt\.cb\.limits\.Limit"):
        hqp.add_limit("position")
    with pytest.raises(InputError, match="either limits or the overrides"):
        cb.HierarchicalQP(ubot, limits=[], velocity_limit=np.ones(ubot.nv))

    class Broken(Limit):
        def velocity(self, state, dt):
            return np.zeros(3)

    hqp.add_limit(Broken())
    with pytest.raises(InputError, match="not Box, Rows or None"):
        hqp.solve(q, far, 0.01)


def test_boxes_merge_in_order_the_earlier_holds():
    first = Box(np.array([-1.0, -1.0]), np.array([1.0, 1.0]))
    later = Box(np.array([0.5, -5.0]), np.array([3.0, -2.0]))  # partly beyond the first
    lower, upper = merge_boxes([first, later], 2)
    np.testing.assert_array_equal(lower, [0.5, -1.0])
    np.testing.assert_array_equal(upper, [1.0, -1.0])  # the conflict goes to the first
    lower, upper = merge_boxes([], 2)
    assert np.isinf(lower).all() and np.isinf(upper).all()


def test_one_controller_in_two_composites_is_two_fresh_controllers(arm):
    """A posture shared by two program steps (and by two QPs at once) gives the same run
    as a fresh posture in each: its predicate belongs to the run, not to the controller."""
    from cbopt.cb.program import ControlProgram
    from cbopt.execution import run_program
    from cbopt.sim import Simulator

    conv = cb.ConvergenceSettings(window=20, tolerance=1e-5, floor=1e-4)

    def reach(xz, name):
        return cb.FramePosition(arm, "tip", [xz[0], 0.0, xz[1]], tau="arm", axes="xz",
                                gain=3.0, convergence=conv, name=name)  # fmt: skip

    def program(first_posture, second_posture):
        return ControlProgram(arm, [
            cb.program.ProgramStep("first", cb.stack(a := reach((0.6, 0.6), "a"), first_posture),
                                   3.0, until=(a,)),
            cb.program.ProgramStep("second", cb.stack(b := reach((0.3, 1.5), "b"), second_posture),
                                   3.0, until=(b,)),
        ])  # fmt: skip

    def posture():
        return cb.Posture(arm, gain=0.3, convergence=conv, name="posture")

    shared = posture()
    runs = [run_program(program(shared, shared), Simulator(arm)),
            run_program(program(posture(), posture()), Simulator(arm))]  # fmt: skip
    assert runs[0].completed and runs[1].completed
    np.testing.assert_array_equal(runs[0].trajectory.q, runs[1].trajectory.q)
    assert [e.t for e in runs[0].controller_events()] == [e.t for e in runs[1].controller_events()]
    # two QPs drive the same controller at once, each with its own predicate
    one, two = cb.HierarchicalQP(arm), cb.HierarchicalQP(arm)
    q_one, q_two = arm.q0.copy(), arm.q0.copy()
    target = reach((0.6, 0.6), "shared")
    for k in range(600):
        q_one = arm.integrate(q_one, one.solve(q_one, target, 0.01) * 0.01)
        if k < 5:
            q_two = arm.integrate(q_two, two.solve(q_two, target, 0.01) * 0.01)
    assert str(one.status(target)) == "1" and str(two.status(target)) == "0"

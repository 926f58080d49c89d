"""Reached is not converged: a controller's residual and goal tolerance, a program that
converges away from its goal ends "stalled", a blocked one "timeout" with the blocked
controller named, and a controller whose actuators cannot move its sensor is refused."""

from __future__ import annotations

import numpy as np
import pytest

from cbopt import cb
from cbopt.cb.program import ControlProgram, ProgramStalledError, ProgramStep
from cbopt.errors import InputError
from cbopt.execution import run_program
from cbopt.sim import Simulator
from cbopt.world import World

CONV = cb.ConvergenceSettings(window=20, tolerance=1e-5, floor=1e-4)
SHOULDER = np.array([0.0, 0.0, 1.2])  # the two-link arm's shoulder (links 0.6 + 0.5 m)


def _reach_program(arm, target):
    reach = cb.FramePosition(arm, "tip", target, tau="arm", axes="xz", gain=3.0,
                             convergence=CONV, name="reach")  # fmt: skip
    return reach, ControlProgram(arm, [ProgramStep("reach", reach, 4.0, until=(reach,))])


@pytest.mark.parametrize("case", ["reachable", "unreachable", "blocked"])
def test_reached_converged_and_blocked_are_told_apart(arm, case):
    # unreachable: 25 cm from the shoulder, inside the disc the elbow's 2.6 rad limit keeps
    # the tip out of (radius √(0.6² + 0.5² + 2·0.6·0.5 cos 2.6) = 0.310 m)
    target = {"reachable": [0.6, 0.0, 0.6], "unreachable": [0.25, 0.0, 1.2],
              "blocked": [1.0, 0.0, 1.2]}[case]  # fmt: skip
    world = World.two_link_arm_obstacle(position=(0.75, 0.95), radius=0.1) if case == "blocked" \
        else World(floor=None)  # fmt: skip
    reach, program = _reach_program(arm, target)
    demo = run_program(program, Simulator(arm, world), raise_on_failure=False)
    (report,) = demo.reports["reach"]
    assert demo.report("reach", "reach") is report
    tip = arm.frame_position(demo.trajectory.q[-1], "tip")
    if case == "reachable":
        assert demo.outcome == "completed" and demo.completed and demo.failure is None
        assert report.reached and report.residual <= reach.tolerance and not report.blocked
    elif case == "unreachable":
        # converged at the closest reachable point: the elbow at its limit, the tip on the
        # line from the shoulder through the target
        inner = np.sqrt(0.6**2 + 0.5**2 + 2 * 0.6 * 0.5 * np.cos(arm.upper[1]))
        closest = inner - np.linalg.norm(np.array(target) - SHOULDER)
        assert demo.outcome == "stalled" and not demo.completed
        assert report.stalled and report.residual == pytest.approx(closest, abs=2e-3)
        assert np.linalg.norm(tip - SHOULDER) == pytest.approx(inner, abs=2e-3)
        assert "converged away from its goal" in demo.failure and "reach residual" in demo.failure
        (stalled,) = demo.trajectory.events_of("stalled")
        assert stalled.data["away"] == ["reach"]
        assert stalled.data["residuals"]["reach"] == pytest.approx(report.residual)
        with pytest.raises(ProgramStalledError, match="converged away from its goal"):
            run_program(program, Simulator(arm, world))
    else:
        assert demo.outcome == "timeout" and not demo.completed
        assert report.blocked and not report.reached and not report.converged
        assert demo.trajectory.events_of("timeout")[0].data["blocked"] == ["reach"]


def test_residual_and_tolerance_in_the_tasks_units(arm, ubot):
    reach = cb.FramePosition(arm, "tip", [0.6, 0.0, 0.6], tau="arm", axes="xz")
    e = reach.error(arm.q0)
    assert reach.residual(arm.q0) == pytest.approx(np.linalg.norm(e))
    assert reach.tolerance == 1e-2 and not reach.reached(arm.q0)
    assert cb.FramePosition(arm, "tip", [0.6, 0.0, 0.6], tau="arm", tolerance=5.0).reached(arm.q0)
    squeeze = cb.Squeeze(ubot, 20.0, tau="arms")
    assert squeeze.tolerance == pytest.approx(2.0)  # 10 % of the force, in N
    free = cb.SensorSnapshot(0.0, ubot.q0, np.zeros(ubot.nv))
    assert squeeze.residual(free) == pytest.approx(20.0)  # no contact: all 20 N missing
    with pytest.raises(InputError, match="tolerance"):
        cb.Posture(ubot, tolerance=-1.0)


def test_a_controller_whose_actuators_cannot_move_its_sensor_is_refused(ubot, arm):
    with pytest.raises(InputError, match=r"no joint of τ = right_arm .* moves 'left_hand'"):
        cb.FramePosition(ubot, "left_hand", [0.3, 0.2, 0.7], tau="right_arm")
    with pytest.raises(InputError, match=r"no joint of τ = head .* moves 'right_hand'"):
        cb.FrameOrientation(ubot, "right_hand", np.eye(3), tau="head")
    with pytest.raises(InputError, match="moves 'left_hand'"):
        cb.Squeeze(ubot, 10.0, tau="right_arm")
    with pytest.raises(InputError, match="Jacobian block is zero"):
        cb.FramePosition(arm, "tip", [0.5, 0.3, 1.0], tau="arm", axes="y")  # out of its plane
    cb.FramePosition(ubot, "left_hand", [0.3, 0.2, 0.7], tau="left_arm")  # fine

"""ControlProgram: steps run in order until their predicates converge, in the simulator;
the demonstration records the trajectory, the controller events and the producing step."""

from __future__ import annotations

import numpy as np
import pytest

from cbopt import cb
from cbopt.cb.program import (
    AFTER_PROGRAM,
    ControlProgram,
    DriverSettings,
    ProgramStep,
    ProgramTimeoutError,
)
from cbopt.errors import InputError, UnknownNameError
from cbopt.execution import run_program
from cbopt.sim import Simulator
from cbopt.world import World

CONV = cb.ConvergenceSettings(window=20, tolerance=1e-5, floor=1e-4)


def _reach(arm, xz, name):
    target = np.array([xz[0], 0.0, xz[1]])
    return cb.FramePosition(arm, "tip", target, tau="arm", axes="xz", gain=4.0,
                            convergence=CONV, name=name)  # fmt: skip


def test_two_steps_run_in_order_and_are_recorded(arm):
    first, second = _reach(arm, (0.6, 0.6), "first"), _reach(arm, (0.3, 1.5), "second")
    program = ControlProgram(arm, [("first", first, 3.0), ("second", second, 3.0)],
                             settings=DriverSettings(settle=0.1))  # fmt: skip
    sim = Simulator(arm, dt=1e-3)
    demo = run_program(program, sim)
    assert demo.completed and demo.failure is None
    kinds = [(e.kind, e.source) for e in demo.controller_events()]
    assert kinds == [("start", "first"), ("converged", "first"), ("start", "second"),
                     ("converged", "second"), ("completed", "program")]  # fmt: skip
    traj = demo.trajectory
    # every sample is attributed to the step that produced it, in order
    assert demo.step_index[0] == 0 and demo.step_index[-1] == AFTER_PROGRAM
    changes = np.flatnonzero(np.diff(demo.step_index))
    assert demo.step_index[changes + 1].tolist() == [1, AFTER_PROGRAM]
    spans = demo.step_spans()
    converged = {e.source: e.t for e in demo.controller_events() if e.kind == "converged"}
    assert spans["first"][1] < converged["first"] <= spans["second"][0] + 1e-9
    # the run ends `settle` s after the last convergence, and the tip is on the target
    assert traj.t[-1] == pytest.approx(converged["second"] + 0.1, abs=2e-3)
    tip = arm.frame_position(traj.q[-1], "tip")
    assert np.allclose(tip[[0, 2]], [0.3, 1.5], atol=5e-3)
    at_first = arm.frame_position(traj.q[demo.samples_of("first")[-1]], "tip")
    assert np.allclose(at_first[[0, 2]], [0.6, 0.6], atol=5e-3)


def test_a_blocked_step_times_out(arm):
    world = World.two_link_arm_obstacle(position=(0.75, 0.95), radius=0.1)
    sim = Simulator(arm, world, dt=1e-3)
    goal = _reach(arm, (1.0, 1.2), "through the sphere")
    program = ControlProgram(arm, [("blocked", goal, 1.5)])
    with pytest.raises(ProgramTimeoutError, match=r"'blocked' did not converge within 1\.5 s"):
        run_program(program, sim)
    sim.reset()
    demo = run_program(program, sim, raise_on_failure=False)
    assert not demo.completed and "blocked" in demo.failure
    assert [e.kind for e in demo.controller_events()] == ["start", "timeout"]
    assert demo.trajectory.duration == pytest.approx(1.5, abs=0.02)
    (timeout,) = demo.trajectory.events_of("timeout")
    assert timeout.data["blocked"] == [goal.name]  # flat potential, still commanding motion


def test_until_names_the_goal_controllers(arm):
    reach = _reach(arm, (0.6, 0.6), "reach")
    posture = cb.Posture(arm, tau="arm", gain=0.5)
    step = ProgramStep("reach", posture.subject_to(reach), 3.0, until=(reach,))
    assert step.until == (reach,)
    assert ProgramStep("all", posture.subject_to(reach)).until == (reach, posture)
    other = _reach(arm, (0.1, 0.1), "other")
    with pytest.raises(InputError, match="waits for other"):
        ProgramStep("reach", posture.subject_to(reach), until=(other,))


def test_bad_programs(arm, ubot):
    reach = _reach(arm, (0.6, 0.6), "reach")
    with pytest.raises(InputError, match="at least one step"):
        ControlProgram(arm, [])
    with pytest.raises(InputError, match="unique"):
        ControlProgram(arm, [("a", reach), ("a", _reach(arm, (0.5, 0.5), "b"))])
    with pytest.raises(InputError, match="drives 'two_link_arm'"):
        ControlProgram(ubot, [("a", reach)])
    with pytest.raises(InputError, match="timeout"):
        ProgramStep("a", reach, timeout=0.0)
    with pytest.raises(InputError, match="control_period"):
        DriverSettings(control_period=0)
    with pytest.raises(InputError, match="settle"):
        DriverSettings(settle=-0.1)
    program = ControlProgram(arm, [("a", reach)])
    with pytest.raises(InputError, match="simulator's robot"):
        run_program(program, Simulator(ubot))


def test_reference_is_recorded_and_can_be_continued(arm):
    reach = _reach(arm, (0.6, 0.6), "reach")
    program = ControlProgram(arm, [("reach", reach, 3.0)], settings=DriverSettings(settle=0.05))
    sim = Simulator(arm, dt=1e-3)
    demo = run_program(program, sim)
    ref, q = demo.reference, demo.trajectory.q
    assert ref.shape == q.shape
    # free motion: the tracker lags at most ~ v_max / ω_n (ω_n = √kp = 30 rad/s), and
    # catches up once the reference stops
    lag_bound = arm.velocity_limit.max() / np.sqrt(program.settings.kp)
    assert np.abs(ref - q).max() < lag_bound
    assert np.abs(ref[-1] - q[-1]).max() < 1e-3
    assert np.allclose(demo.final_reference, ref[-1])
    # a second program starts from the held reference: no jump in the command
    back = _reach(arm, (0.3, 1.5), "back")
    second = run_program(
        ControlProgram(arm, [("back", back, 3.0)]), sim, q_ref=demo.final_reference
    )
    assert np.allclose(second.reference[0], demo.final_reference, atol=1e-6)


def test_reference_feedback_shapes_the_reference_exactly(arm):
    reach = _reach(arm, (0.6, 0.6), "reach")
    settings = DriverSettings(feedback="reference", settle=0.05)
    demo = run_program(
        ControlProgram(arm, [("reach", reach, 3.0)], settings=settings), Simulator(arm)
    )
    tip = arm.frame_position(demo.final_reference, "tip")
    assert np.allclose(tip[[0, 2]], [0.6, 0.6], atol=3e-3)  # the reference itself converged
    with pytest.raises(InputError, match="feedback"):
        DriverSettings(feedback="both")


def test_tracker_saturation_is_reported(arm):
    # a fast reach asks the elbow for more torque than its 20 N·m at the start: the
    # simulator's actuators clip it, and the demonstration says so (events and mask)
    reach = cb.FramePosition(arm, "tip", [0.55, 0.0, 1.65], tau="arm", axes="xz", gain=3.0,
                             convergence=CONV)  # fmt: skip
    demo = run_program(ControlProgram(arm, [("reach", reach, 4.0)]), Simulator(arm, dt=1e-3))
    traj = demo.trajectory
    saturation = traj.events_of("saturation")
    assert saturation and saturation[0].source == "actuators" and saturation[0].t < 0.1
    assert traj.events_of("saturation_end")
    np.testing.assert_array_equal(traj.saturated, np.isclose(np.abs(traj.tau), arm.effort_limit,
                                                             rtol=0, atol=1e-12))  # fmt: skip
    assert traj.saturated.any()


def test_a_deferred_step_binds_its_targets_when_it_starts(arm):
    from cbopt.cb.program import DeferredStep

    made_at = []

    def reach_from_here(sensors):
        made_at.append(sensors.t)
        tip = arm.frame_position(sensors.q, "tip")
        goal = _reach(arm, (tip[0] - 0.1, tip[2] + 0.1), "relative")
        return ProgramStep("ignored", goal, 3.0)

    first = _reach(arm, (0.6, 0.6), "first")
    program = ControlProgram(
        arm, [("first", first, 3.0), DeferredStep("relative", reach_from_here, 2.0)],
        settings=DriverSettings(settle=0.05),
    )  # fmt: skip
    demo = run_program(program, Simulator(arm, dt=1e-3))
    assert demo.completed and demo.steps == ("first", "relative")
    converged = {e.source: e.t for e in demo.controller_events() if e.kind == "converged"}
    assert made_at == [pytest.approx(converged["first"])]  # bound once, when it started
    tip = arm.frame_position(demo.trajectory.q[-1], "tip")
    assert np.allclose(tip[[0, 2]], [0.5, 0.7], atol=5e-3)


def test_driver_gains_per_joint(arm):
    settings = DriverSettings(kp=900.0, joint_kp={"elbow": 100.0})
    np.testing.assert_array_equal(settings.gains(arm), [900.0, 100.0])
    np.testing.assert_array_equal(DriverSettings().gains(arm), [900.0, 900.0])
    with pytest.raises(InputError, match=r"joint_kp\['elbow'\]"):
        DriverSettings(joint_kp={"elbow": -1.0})
    with pytest.raises(UnknownNameError, match="did you mean 'elbow'"):
        DriverSettings(joint_kp={"elbw": 10.0}).gains(arm)
    # a softer elbow lags its reference more: the gains reach the tracker
    reach = cb.FramePosition(arm, "tip", [0.55, 0.0, 1.65], tau="arm", axes="xz", gain=1.5,
                             convergence=CONV)  # fmt: skip
    lags = []
    for settings in (DriverSettings(), DriverSettings(joint_kp={"elbow": 100.0})):
        demo = run_program(ControlProgram(arm, [("reach", reach, 4.0)], settings=settings),
                           Simulator(arm, dt=1e-3))  # fmt: skip
        lags.append(np.abs(demo.reference[:, 1] - demo.trajectory.q[:, 1]).max())
    assert lags[1] > 3 * lags[0]

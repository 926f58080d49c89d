"""The Control Basis → DMP join: subgoals of a demonstration, re-timing it for a DMP."""

from __future__ import annotations

import numpy as np
import pytest

from cbopt import cb
from cbopt.cb.program import ControlProgram, DriverSettings
from cbopt.errors import InputError
from cbopt.execution import RetimeSettings, demonstration_subgoals, retime, run_program
from cbopt.sim import Simulator

CONV = cb.ConvergenceSettings(window=20, tolerance=1e-5, floor=1e-4)


def _reach(arm, xz, name):
    target = np.array([xz[0], 0.0, xz[1]])
    return cb.FramePosition(arm, "tip", target, tau="arm", axes="xz", gain=4.0,
                            convergence=CONV, name=name)  # fmt: skip


@pytest.fixture(scope="module")
def two_reaches(arm):
    first, second = _reach(arm, (0.6, 0.6), "first"), _reach(arm, (0.3, 1.5), "second")
    program = ControlProgram(arm, [("first", first, 3.0), ("second", second, 3.0)],
                             settings=DriverSettings(settle=0.3))  # fmt: skip
    return run_program(program, Simulator(arm, dt=1e-3))


def test_a_demonstration_names_its_subgoals(arm, ubot, two_reaches):
    demo = two_reaches
    converged = {e.source: e.t for e in demo.controller_events() if e.kind == "converged"}
    subgoals = demonstration_subgoals(demo, arm, "arm")
    # each step's convergence, at its time and at the motor command then
    assert [sg.name for sg in subgoals] == ["first converged", "second converged"]
    t, columns = demo.trajectory.t, arm.q_indices("arm")
    for sg, step in zip(subgoals, ("first", "second"), strict=True):
        assert sg.time == pytest.approx(converged[step] - t[0], abs=2e-3)
        k = int(np.searchsorted(t, converged[step]))
        assert np.allclose(sg.q, demo.reference[k, columns], atol=1e-3)
    with pytest.raises(InputError, match="one-DOF"):
        demonstration_subgoals(demo, ubot, "all")  # the wheels are continuous: two q per joint


def test_retiming_cuts_the_pauses_and_maps_the_clock(arm, two_reaches):
    """The CB waits at each convergence: the re-timed movement is shorter, its clock maps
    the demonstration's times onto it monotonically, and at mapped times it passes the
    demonstrated motor command."""
    demo = two_reaches
    shown = retime(demo, arm, "arm")
    traj = shown.trajectory
    assert traj.t[0] == 0.0 and shown.saved > 0.3
    assert shown.saved == pytest.approx(demo.trajectory.duration - traj.duration)
    t = demo.trajectory.t
    mapped = shown.clock(t)
    assert np.all(np.diff(mapped) >= 0) and mapped[-1] == pytest.approx(traj.t[-1], abs=1e-9)
    columns = arm.q_indices("arm")
    moving = np.linalg.norm(demo.trajectory.v, axis=1) > 0.1
    for k in np.flatnonzero(moving)[::50]:
        here = [np.interp(mapped[k], traj.t, traj.q[:, j]) for j in range(traj.n_dof)]
        np.testing.assert_allclose(here, demo.reference[k, columns], atol=5e-3)
    plain = retime(demo, arm, "arm", RetimeSettings(speed_floor=0.0))
    assert plain.trajectory.duration >= traj.duration  # no tail compressed
    with pytest.raises(InputError, match="max_speedup"):
        RetimeSettings(max_speedup=0.5)
    with pytest.raises(InputError, match="Demonstration"):
        retime(demo.trajectory, arm, "arm")

"""The uBot box task's subgoals: found in the CB demonstration, enforced in the simulator.

The join of the Control Basis demonstration (:class:`cbopt.cb.program.Demonstration`)
and the DMP's subgoal tools (:mod:`cbopt.dmp.detection`, :mod:`cbopt.dmp.enforce`) for
the box task of :mod:`problems._box_task`: the detection thresholds are the task's own
(a hand touches above ``FREE_FORCE``, grips above ``GRIP`` of the squeeze force, the box
is lifted ``LIFTED`` up and down within ``RESTING``), the positions are the arm joints'
motor command the DMP learns and the times are on its clock
(:func:`problems.ubot_box_pickup.retime`).
"""

from __future__ import annotations

from dataclasses import replace
from typing import NamedTuple

import numpy as np
from numpy.typing import ArrayLike

from cbopt.cb.program import Demonstration
from cbopt.dmp import DMP, Subgoal
from cbopt.dmp.detection import ContactRecord, DetectionSettings, detect_subgoals
from cbopt.dmp.enforce import (
    EnforcementReport,
    EnforcementSettings,
    SubgoalEnforcer,
    SubgoalTracking,
)
from cbopt.model import RobotModel
from cbopt.sim import SimTrajectory, Simulator
from cbopt.world import World
from problems._box_task import DRIVER, FREE_FORCE, LIFTED, RESTING, SQUEEZE_FORCE
from problems.ubot_box_pickup import retime

HANDS = ("left_hand", "right_hand")
GRIP = 0.8  # of SQUEEZE_FORCE: the hands grip the box
DETECTION = DetectionSettings(contact_force=FREE_FORCE, grasp_force=GRIP * SQUEEZE_FORCE,
                              lift=LIFTED, resting=RESTING)  # fmt: skip
#: ... and a subgoal every 0.05 s of the DMP's clock while the hands hold the box.
HOLDING = replace(DETECTION, hold_spacing=0.05, tol=0.005)


def demonstration_subgoals(
    robot: RobotModel,
    demo: Demonstration,
    settings: DetectionSettings = DETECTION,
    *,
    dmp: DMP | None = None,
) -> tuple[Subgoal, ...]:
    """The subgoals of a box-task demonstration over both arms (8 DOF, the order of the
    ``arms`` group) on the clock of the DMP learned from it (:data:`DETECTION`; with
    :data:`HOLDING` also the grip's whole course). Their positions are the demonstrated
    motor command's, or with ``dmp`` the learned DMP's own at the same moments (the
    reproduction that completes the task, which differs from the demonstration by its
    fitting error: both arms' grip stays the one the DMP executes)."""
    _, clock = retime(robot, demo)
    x = None
    if dmp is not None:
        own = dmp.rollout()
        on_clock = clock(demo.trajectory.t)
        x = np.column_stack([np.interp(on_clock, own.t, own.x[:, j]) for j in range(dmp.n_dof)])
    return demo.subgoals(robot, "arms", hands=HANDS, time_map=clock, settings=settings,
                         positions=x)  # fmt: skip


def run_subgoals(run: SimTrajectory, settings: DetectionSettings = DETECTION) -> set[str]:
    """Which contact subgoals (grasp, lifted, placed, released) a simulated run achieved,
    judged by the same detector as the demonstration."""
    found = detect_subgoals(run.t, np.zeros((run.n_steps, 1)),
                            contacts=ContactRecord.of(run, HANDS), settings=settings)  # fmt: skip
    return {sg.name for sg in found}


class EnforcedRun(NamedTuple):
    """A DMP executed with its subgoals enforced: the simulated run and the report."""

    trajectory: SimTrajectory
    report: EnforcementReport


def execute_enforced(
    robot: RobotModel,
    world: World,
    dmp: DMP,
    subgoals: tuple[Subgoal, ...],
    *,
    goal: ArrayLike | None = None,
    settings: EnforcementSettings | None = None,
) -> EnforcedRun:
    """Run ``dmp`` (both arms) from the home posture in a fresh simulator of ``world``,
    holding its phase at each subgoal until the subgoal's predicate holds (no subgoals:
    the DMP's own run)."""
    sim = Simulator(robot, world)
    enforcer = SubgoalEnforcer(dmp, subgoals, settings, goal=goal)
    controller = SubgoalTracking(robot, "arms", enforcer, sim.dt, kp=DRIVER.kp)
    longest = dmp.tau + enforcer.settings.max_wait * len(subgoals) + 2.0
    run = sim.run(controller, longest, until=lambda: controller.finished)
    return EnforcedRun(run, enforcer.report())

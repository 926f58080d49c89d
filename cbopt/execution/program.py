"""Control Basis programs in the simulator: :func:`run_program` records a demonstration.

The program's :class:`~cbopt.cb.program.ProgramReference` (the HQP every control period,
its command integrated into a joint reference) is followed by the computed-torque tracker
of :mod:`cbopt.execution.tracking`, every joint at once, with the program's own tracker
stiffness and settling time (:class:`~cbopt.cb.program.DriverSettings`).
:func:`execute_trajectory` runs the one-step program of
:func:`~cbopt.cb.program.tracking_step`: a recorded joint trajectory (a DMP's rollout, say)
followed under the joint-limit level.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from numpy.typing import ArrayLike

from cbopt.cb.convergence import ConvergenceSettings
from cbopt.cb.program import (
    REFERENCE_DRIVER,
    ControlProgram,
    Demonstration,
    DriverSettings,
    ProgramReference,
    ProgramStalledError,
    ProgramTimeoutError,
    tracking_step,
)
from cbopt.errors import InputError
from cbopt.execution.tracking import follow
from cbopt.sim import Simulator
from cbopt.trajectory import Trajectory


def run_program(
    program: ControlProgram,
    sim: Simulator,
    *,
    q_ref: ArrayLike | None = None,
    raise_on_failure: bool = True,
    progress: bool = False,
) -> Demonstration:
    """Run ``program`` on ``sim`` from its current state and record the demonstration.

    The joint reference starts at ``q_ref`` (default: the measured posture ``sim.q``); to
    continue a run that holds something, pass the previous run's
    :attr:`~cbopt.cb.program.Demonstration.final_reference`. A step that times out, or
    converges with a goal controller away from its goal, raises
    :class:`~cbopt.cb.program.ProgramTimeoutError` or
    :class:`~cbopt.cb.program.ProgramStalledError` (with ``raise_on_failure``), or ends
    the run with ``Demonstration.outcome`` ``"timeout"`` / ``"stalled"`` and the reason in
    ``failure``.
    """
    if not isinstance(program, ControlProgram):
        raise InputError(f"program must be a ControlProgram, got {type(program).__name__}")
    if not isinstance(sim, Simulator):
        raise InputError(f"sim must be a Simulator, got {type(sim).__name__}")
    if sim.robot is not program.robot:
        raise InputError(
            f"the simulator's robot is {sim.robot.name!r}, the program's {program.robot.name!r}"
        )
    source = ProgramReference(program, sim.dt, sim.q if q_ref is None else q_ref)
    settings = program.settings
    kp = settings.kp if not settings.joint_kp else settings.gains(program.robot)
    run = follow(sim, source, kp=kp, settle=settings.settle,
                 max_duration=program.max_duration(), progress=progress)  # fmt: skip
    n = run.trajectory.n_steps
    demo = Demonstration(
        trajectory=run.trajectory,
        steps=program.names,
        step_index=np.asarray(source.step_log[:n]),
        reference=np.array(source.reference_log[:n]),
        outcome=source.outcome if source.outcome != "running" else "timeout",
        failure=source.failure or source.stall or (
            None if source.finished else f"the run ended after {run.trajectory.duration:g} s, "
            "before the program did"
        ),
        reports=dict(source.reports),
    )  # fmt: skip
    if raise_on_failure and demo.outcome == "timeout":
        raise ProgramTimeoutError(demo.failure)
    if raise_on_failure and demo.outcome == "stalled":
        raise ProgramStalledError(demo.failure)
    return demo


def execute_trajectory(
    sim: Simulator,
    reference: Trajectory,
    joints: str | Sequence[str],
    *,
    convergence: ConvergenceSettings | None = None,
    driver: DriverSettings = REFERENCE_DRIVER,
    name: str = "tracking",
    **options: float,
) -> Demonstration:
    """Follow ``reference`` (the angles of ``joints``, time from 0) on ``sim`` from now, by
    the one-step program ``tracking ◁ joint limits`` of
    :func:`~cbopt.cb.program.tracking_step` (``options``: its gains, margin, settling
    speed and slack) run with ``driver`` (default :data:`~cbopt.cb.program.REFERENCE_DRIVER`:
    the tracking composite shapes a safe joint reference that the tracker follows). A step
    that does not converge ends the run with ``outcome`` ``"timeout"``, not an error."""
    step = tracking_step(sim.robot, joints, reference, t0=sim.t, convergence=convergence,
                         name=name, **options)  # fmt: skip
    program = ControlProgram(sim.robot, [step], settings=driver)
    return run_program(program, sim, raise_on_failure=False)

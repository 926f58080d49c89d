"""Reaching: a frame's position to a target under the joint-limit level, as a program step.

``reach ◁ joint limits``: a :class:`~cbopt.cb.FramePosition` (on some ``axes`` of the
frame's position) subject to the :class:`~cbopt.cb.JointLimits` potential, which keeps the
joints out of a margin near their limits at a higher priority than the reach. The step
converges when the reach's predicate is 1. :func:`reach_program` chains such steps through
via points to a final target: the Control Basis demonstration of a reach (report
Figure 1).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

from numpy.typing import ArrayLike

from cbopt.cb.controllers import FramePosition, JointLimits
from cbopt.cb.controllers.base import axes_indices
from cbopt.cb.convergence import ConvergenceSettings
from cbopt.cb.program import ControlProgram, DriverSettings, ProgramStep
from cbopt.checks import positive
from cbopt.errors import InputError
from cbopt.model import RobotModel


@dataclass(frozen=True)
class ReachSettings:
    """How a reach runs: the rate ``gain`` (1/s; the error decays as ``e^{−gain·t}``), the
    fraction ``limit_margin`` of every joint range the joint-limit level keeps free, the
    reach's ``convergence`` predicate (``None``: the default), the ``timeout`` (s) and the
    ``axes`` of the frame's position that are reached."""

    gain: float = 1.0
    limit_margin: float = 0.05
    convergence: ConvergenceSettings | None = None
    timeout: float = 10.0
    axes: str = "xyz"

    def __post_init__(self) -> None:
        positive(self.gain, "ReachSettings.gain")
        positive(self.timeout, "ReachSettings.timeout")
        if not 0.0 < self.limit_margin < 0.5:
            raise InputError(f"ReachSettings.limit_margin must be in (0, 0.5), got "
                             f"{self.limit_margin!r}")  # fmt: skip
        if self.convergence is not None and not isinstance(self.convergence, ConvergenceSettings):
            raise InputError("ReachSettings.convergence must be ConvergenceSettings or None")
        axes_indices(self.axes)  # a named error for anything but a subset of "xyz"


def reach_step(
    robot: RobotModel,
    frame: str,
    target: ArrayLike,
    *,
    tau: str | Sequence[str] = "all",
    settings: ReachSettings | None = None,
    name: str = "reach",
) -> ProgramStep:
    """The program step ``reach ◁ joint limits``: ``frame``'s origin to the world position
    ``target`` ``(3,)`` (m) by the joints ``tau`` (:class:`ReachSettings`)."""
    s = ReachSettings() if settings is None else settings
    reach = FramePosition(robot, frame, target, tau=tau, axes=s.axes, gain=s.gain,
                          convergence=s.convergence, name=name)  # fmt: skip
    limits = JointLimits(robot, tau=tau, margin=s.limit_margin)
    return ProgramStep(name, reach.subject_to(limits), s.timeout, until=(reach,))


def reach_program(
    robot: RobotModel,
    frame: str,
    target: ArrayLike,
    *,
    via: Sequence[ArrayLike] = (),
    tau: str | Sequence[str] = "all",
    settings: ReachSettings | None = None,
    driver: DriverSettings | None = None,
) -> ControlProgram:
    """A program reaching ``target`` with ``frame``, first through the positions ``via``
    (steps ``via 1``, ``via 2`` … each run to convergence, then ``reach``), driven with
    ``driver``."""
    steps = [reach_step(robot, frame, p, tau=tau, settings=settings, name=f"via {i + 1}")
             for i, p in enumerate(via)]  # fmt: skip
    steps.append(reach_step(robot, frame, target, tau=tau, settings=settings))
    return ControlProgram(robot, steps, settings=driver)

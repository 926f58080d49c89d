"""Simulation of a robot in a world of table, free box and obstacles, on Pinocchio.

- :class:`Simulator`: forward dynamics (ABA) of the robot and the free-floating box in one
  Pinocchio model, with frictional contacts detected by coal and resolved by Pinocchio's
  ``ADMMConstraintSolver`` (true Coulomb friction); obstacles appear and disappear on a
  schedule or by a call; :meth:`Simulator.run` records a :class:`SimTrajectory`;
  :meth:`Simulator.snapshot` / :meth:`Simulator.restore` come back to a situation, and
  :meth:`Simulator.copy` makes an independent simulator in the same state that shares the
  model and collision geometry (for many short runs).
- :class:`Sensors`: what a controller ``(t, sensors) -> τ`` reads.
- :class:`JointTracker`: computed-torque joint tracking (the simulator's actuators limit
  its torques, :class:`EffortSaturation`: the one place torques are limited).
- :class:`ContactSettings`: the contact model's and the solver's settings.

Modelling notes: every contact (robot–table, robot–box, robot–obstacle, robot–floor,
box–table, box–obstacle, box–floor) goes through Pinocchio's frictional contact
machinery; no case needs a fallback model. Ball contacts (the uBot's hands) are soft
fingers: torsional friction about the normal, bounded by ``γ f_n``
(:mod:`cbopt.sim.torsion`). Robot self-collision is not modelled. See
:mod:`cbopt.sim.contacts` for the contact step and :mod:`cbopt.sim.simulator` for the
integrator.
"""

from cbopt.sim.actuators import EffortSaturation
from cbopt.sim.contacts import ContactPoint, ContactSettings
from cbopt.sim.recording import SimTrajectory
from cbopt.sim.simulator import Controller, SensorNoise, Sensors, SimSnapshot, Simulator
from cbopt.sim.tracker import JointTracker, TrackerInfo

__all__ = [
    "ContactPoint",
    "ContactSettings",
    "Controller",
    "EffortSaturation",
    "JointTracker",
    "SensorNoise",
    "Sensors",
    "SimSnapshot",
    "SimTrajectory",
    "Simulator",
    "TrackerInfo",
]

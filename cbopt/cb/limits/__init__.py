"""Limits of the hierarchical QP: objects added to it, kept above every level.

:mod:`~cbopt.cb.limits.base` defines the protocol (:class:`Limit`: per tick a
:class:`Box` on the command or :class:`Rows` of inequalities, at the velocity and/or the
acceleration level) and how boxes are merged; :mod:`~cbopt.cb.limits.joints` the robot's
own: :class:`PositionLimit`, :class:`VelocityLimit`, :class:`AccelerationLimit`,
:class:`EffortLimit`, :class:`VelocityRateLimit` and :func:`default_limits`;
:mod:`~cbopt.cb.limits.collision` the velocity dampers of :class:`CollisionAvoidance`
(obstacles and self-collision). A user's limit (a minimum height of a frame, a keep-out
plane …) subclasses :class:`Limit` and is added with
:meth:`cbopt.cb.HierarchicalQP.add_limit`.
"""

from cbopt.cb.limits.base import Box, Limit, Rows, merge_boxes
from cbopt.cb.limits.collision import CollisionAvoidance
from cbopt.cb.limits.joints import (
    AccelerationLimit,
    EffortLimit,
    PositionLimit,
    VelocityLimit,
    VelocityRateLimit,
    default_limits,
)

__all__ = [
    "AccelerationLimit",
    "Box",
    "CollisionAvoidance",
    "EffortLimit",
    "Limit",
    "PositionLimit",
    "Rows",
    "VelocityLimit",
    "VelocityRateLimit",
    "default_limits",
    "merge_boxes",
]

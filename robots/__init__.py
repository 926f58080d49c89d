"""Robot descriptions: the project's own robots and every robot of example-robot-data.

>>> import robots
>>> arm = robots.load("two_link_arm")
>>> arm.nq, arm.groups["arm"]
(2, ('shoulder', 'elbow'))

Project robots (URDF + metadata JSON in this package, written by ``robots/generate.py``):

- ``two_link_arm``: planar 2R arm in the vertical x–z plane (0.6 m / 2.0 kg, 0.5 m / 1.5 kg).
- ``ubot``: a uBot-5-like mobile manipulator, 13 DOF (2 wheels, torso yaw, two 4-DOF arms
  ending in ball hands ``left_hand``/``right_hand``, head pan/tilt), fixed base.

Any other name is looked up in example-robot-data (``panda``, ``ur5``, ``talos`` …); such a
robot gets the frames of all its bodies, the group ``all``, one group ``chain_<last joint>``
per unbranched chain segment, and — for the families below, whose joint names say which
limb a joint belongs to — readable groups (joints in model order):

- ``panda``, ``panda_collision``: ``arm`` (``panda_joint1`` … ``panda_joint7``) and
  ``gripper`` (``panda_finger_joint1``, ``panda_finger_joint2``).
- ``ur3``, ``ur5``, ``ur10`` and their ``_limited`` / ``_gripper`` variants: ``arm``
  (``shoulder_pan_joint``, ``shoulder_lift_joint``, ``elbow_joint``, ``wrist_1_joint`` …
  ``wrist_3_joint``).
- ``talos``, ``talos_box``, ``talos_full``, ``talos_full_box``: ``left_leg`` / ``right_leg``
  (``leg_<side>_1_joint`` … ``_6_joint``), ``torso`` (``torso_1_joint``, ``torso_2_joint``),
  ``left_arm`` / ``right_arm`` (``arm_<side>_1_joint`` … ``_7_joint``), ``left_gripper`` /
  ``right_gripper`` (``gripper_<side>_joint``; in the ``_full`` models also the finger
  joints ``gripper_<side>_…_joint``) and ``head`` (``head_1_joint``, ``head_2_joint``);
  ``talos_legs`` has the two leg groups only. The floating base ``root_joint`` is in
  ``all`` and in no other group.

Every other robot (``talos_arm``, ``baxter``, the quadrupeds …) keeps ``all`` and the chain
groups: a readable name is given only where the table is sure of it.

A stock robot's home posture ``q0`` is example-robot-data's (its neutral configuration
where it has none). Some of those break the robot's own joint limits (``kinova``,
``laikago``, ``panda_collision``, ``simple_humanoid``, the Allegro and Psyonic hands in
the version pinned here): such a robot loads with a
:class:`~cbopt.errors.ModelWarning` naming each coordinate, its value and its limits, and
its ``q0`` has those coordinates at the nearest limit (the others as published).
"""

from __future__ import annotations

import json
import re
import warnings
from collections.abc import Sequence
from functools import cache
from pathlib import Path

import numpy as np
import pinocchio as pin

from cbopt.errors import LimitError, ModelError, ModelWarning, UnknownNameError
from cbopt.model import RobotModel, foreign_geometry

HERE = Path(__file__).resolve().parent
PROJECT_ROBOTS = ("two_link_arm", "ubot")


#: Readable groups of example-robot-data robots (see the module docstring): per family, the
#: robots it covers and, per group, a regular expression that each of the group's joint
#: names matches in full. A group gets the matching joints in model order and exists only
#: when at least one joint matches.
_STOCK_GROUPS: tuple[tuple[tuple[str, ...], dict[str, str]], ...] = (
    (
        ("panda", "panda_collision"),
        {"arm": r"panda_joint[1-7]", "gripper": r"panda_finger_joint[12]"},
    ),
    (
        tuple(f"ur{n}{v}" for n in (3, 5, 10) for v in ("", "_limited", "_gripper")),
        {"arm": r"(shoulder_pan|shoulder_lift|elbow|wrist_[123])_joint"},
    ),
    (
        ("talos", "talos_box", "talos_full", "talos_full_box", "talos_legs"),
        {
            "left_leg": r"leg_left_[1-6]_joint",
            "right_leg": r"leg_right_[1-6]_joint",
            "torso": r"torso_[12]_joint",
            "left_arm": r"arm_left_[1-7]_joint",
            "left_gripper": r"gripper_left(_\w+)?_joint",
            "right_arm": r"arm_right_[1-7]_joint",
            "right_gripper": r"gripper_right(_\w+)?_joint",
            "head": r"head_[12]_joint",
        },
    ),
)


@cache
def _stock_robots() -> tuple[str, ...]:
    from example_robot_data.robots_loader import ROBOTS

    return tuple(sorted(ROBOTS))


def available() -> list[str]:
    """Names accepted by :func:`load`: the project robots first, then example-robot-data's."""
    return [*PROJECT_ROBOTS, *(n for n in _stock_robots() if n not in PROJECT_ROBOTS)]


def metadata(name: str) -> dict:
    """The metadata of a project robot (groups, frames, home posture, dimensions)."""
    if name not in PROJECT_ROBOTS:
        raise UnknownNameError("project robot", name, PROJECT_ROBOTS)
    return json.loads((HERE / f"{name}.json").read_text())


def load(name: str) -> RobotModel:
    """A new :class:`~cbopt.model.RobotModel` of the named robot (see :func:`available`)."""
    if name in PROJECT_ROBOTS:
        return _load_project(name)
    if name in _stock_robots():
        return _load_stock(name)
    raise UnknownNameError("robot", name, available())


def _load_project(name: str) -> RobotModel:
    meta = metadata(name)
    model = RobotModel.from_urdf(
        HERE / f"{name}.urdf", name=name, groups=meta["groups"], frames=meta["frames"]
    )
    q0 = model.neutral()
    for joint, value in meta["q0"].items():
        (i,) = model.q_indices(joint)
        q0[i] = value
    return RobotModel(
        model.model,
        model.collision_model,
        model.visual_model,
        name=name,
        groups=meta["groups"],
        frames=meta["frames"],
        q0=q0,
    )


def _load_stock(name: str) -> RobotModel:
    import example_robot_data

    try:
        wrapper = example_robot_data.load(name)
    except Exception as exc:  # the loaders raise plain exceptions of many kinds
        raise ModelError(f"example-robot-data could not load {name!r}: {exc}") from exc
    model = wrapper.model
    q0 = getattr(wrapper, "q0", None)
    q0 = pin.neutral(model) if q0 is None or np.shape(q0) != (model.nq,) else np.array(q0)
    joints = [model.names[j] for j in range(1, model.njoints) if model.joints[j].nv > 0]
    groups = {**_readable_groups(name, joints), **_chain_segments(model)}
    models = (
        model,
        *(
            _without_foreign(name, model, geometry, kind)
            for kind, geometry in (
                ("collision", wrapper.collision_model),
                ("visual", wrapper.visual_model),
            )
        ),
    )
    try:
        return RobotModel(*models, name=name, groups=groups, q0=q0)
    except LimitError as exc:  # example-robot-data's own home posture breaks its limits
        inside = np.clip(q0, model.lowerPositionLimit, model.upperPositionLimit)
        warnings.warn(
            f"{exc} (example-robot-data's own data): the robot's q0 moves those "
            "coordinates to the nearest limit",
            ModelWarning,
            stacklevel=3,
        )
        return RobotModel(*models, name=name, groups=groups, q0=inside)


def _without_foreign(
    name: str, model: pin.Model, geometry: pin.GeometryModel | None, kind: str
) -> pin.GeometryModel | None:
    """``geometry`` without the objects of joints and frames ``model`` does not have, said
    with a :class:`~cbopt.errors.ModelWarning` (example-robot-data's ``talos_legs`` reduces
    the model to the legs but keeps the whole robot's 52 collision objects: 39 hang from
    joints that are gone)."""
    foreign = foreign_geometry(model, geometry)
    if not foreign or geometry is None:
        return geometry
    warnings.warn(
        f"{name}: example-robot-data's {kind} model has {len(foreign)} object(s) of links "
        f"that its model does not have ({', '.join(foreign[:3])} …): left out",
        ModelWarning,
        stacklevel=5,  # robots.load's caller
    )
    kept = geometry.copy()
    for obj in foreign:
        kept.removeGeometryObject(obj)
    return kept


def _readable_groups(name: str, joints: Sequence[str]) -> dict[str, list[str]]:
    """The readable groups of the stock robot ``name`` whose joints (with a velocity DOF,
    in model order) are ``joints``, from :data:`_STOCK_GROUPS` (names matched in full,
    empty groups left out); ``{}`` for a robot of no family."""
    for robots, patterns in _STOCK_GROUPS:
        if name in robots:
            groups = {g: [j for j in joints if re.fullmatch(p, j)] for g, p in patterns.items()}
            return {g: members for g, members in groups.items() if members}
    return {}


def _chain_segments(model) -> dict[str, list[str]]:
    """One group per unbranched chain segment of actuated joints, named after its last joint
    (``chain_<joint>``): a segment starts at the root or after a branching joint and ends at
    a leaf or at a joint with several children. A floating base joint belongs to none."""
    children: dict[int, list[int]] = {j: [] for j in range(model.njoints)}
    for j in range(1, model.njoints):
        children[model.parents[j]].append(j)

    def actuated(j: int) -> bool:
        return model.joints[j].nv > 0 and model.joints[j].shortname() != "JointModelFreeFlyer"

    groups: dict[str, list[str]] = {}
    starts = [j for j in range(1, model.njoints) if len(children[model.parents[j]]) != 1
              or model.parents[j] == 0 or not actuated(model.parents[j])]  # fmt: skip
    for start in starts:
        segment, j = [], start
        while True:
            if actuated(j):
                segment.append(model.names[j])
            if len(children[j]) != 1:
                break
            j = children[j][0]
        if segment:
            groups[f"chain_{segment[-1]}"] = segment
    return groups

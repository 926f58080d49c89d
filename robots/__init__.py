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
robot gets the group ``all`` plus one group ``chain_<last joint>`` per unbranched chain
segment, and
the frames of all its bodies.
"""

from __future__ import annotations

import json
from functools import cache
from pathlib import Path

import numpy as np

from cbopt.errors import ModelError, UnknownNameError
from cbopt.model import RobotModel

HERE = Path(__file__).resolve().parent
PROJECT_ROBOTS = ("two_link_arm", "ubot")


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
    if q0 is None or np.shape(q0) != (model.nq,):
        q0 = None
    return RobotModel(
        model,
        wrapper.collision_model,
        wrapper.visual_model,
        name=name,
        groups=_chain_segments(model),
        q0=q0,
    )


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

"""The uBot box scene in MuJoCo, for :mod:`sim_speed` (MuJoCo is a ``bench`` extra, never a
dependency of cbopt): the project's URDF through MuJoCo's URDF compiler, and the world's
table, floor and free box written into the MJCF from the same :class:`~cbopt.world.World`
(same sizes, poses, mass, μ, gravity and dt).

Matching the cbopt simulator's contact model: μ = 0.8 everywhere (MuJoCo takes the larger
μ of a pair, cbopt √(μ₁μ₂): the same for equal values), elliptic Coulomb cones, the robot's
spheres (the ball hands) soft fingers (``condim`` 4) with the torsional coefficient of
:class:`~cbopt.sim.ContactSettings` (γ = 8 mm in both), no robot self-collision, no wheel–
floor contact, no joint stops (cbopt reports joint limits, it does not enforce them). The
torques are the same law: the same :class:`~cbopt.sim.JointTracker` (Pinocchio's RNEA)
reads MuJoCo's state and its torque, clipped at the effort limits as cbopt's actuators
do, is applied as ``qfrc_applied``. MuJoCo keeps its own solver (Newton) and its soft
contacts (default ``solref``/``solimp``); the integrator is its default (semi-implicit
Euler).
"""

from __future__ import annotations

import tempfile
import time
import xml.etree.ElementTree as ET
from pathlib import Path
from typing import NamedTuple

import coal
import mujoco
import numpy as np

import robots
from cbopt.model import RobotModel
from cbopt.sim import ContactSettings
from cbopt.world import World

URDF = Path(robots.__file__).resolve().parent / "ubot.urdf"


class MujocoState(NamedTuple):
    """What the tracker reads (``q`` in Pinocchio's coordinates, ``v``)."""

    q: np.ndarray
    v: np.ndarray


def _mjcf(world: World, dt: float, contact: ContactSettings) -> str:
    """The scene's MJCF: the URDF compiled by MuJoCo, saved, and the world added."""
    text = URDF.read_text()
    head = text.index(">", text.index("<robot")) + 1
    text = (text[:head] + '<mujoco><compiler discardvisual="true" fusestatic="false"/></mujoco>'
            + text[head:])  # fmt: skip
    robot = mujoco.MjModel.from_xml_string(text)
    with tempfile.TemporaryDirectory() as folder:
        path = Path(folder) / "ubot.xml"
        mujoco.mj_saveLastXML(str(path), robot)
        root = ET.parse(path).getroot()
    ET.SubElement(root, "option", timestep=repr(dt), cone="elliptic",
                  gravity=" ".join(map(repr, world.gravity)))  # fmt: skip
    worldbody = root.find("worldbody")
    assert worldbody is not None
    mu, gamma = contact.robot_friction, contact.torsional_friction
    for geom in worldbody.iter("geom"):  # the robot's: no self-collision
        geom.set("contype", "1")
        geom.set("conaffinity", "0")
        geom.set("friction", f"{mu!r} 0 0")
        if geom.get("type", "sphere") == "sphere":  # soft fingers, as cbopt's ball contacts
            geom.set("condim", "4")
            geom.set("friction", f"{mu!r} {gamma!r} 0")
    for joint in worldbody.iter("joint"):
        joint.set("limited", "false")
    for obj in world.fixed_objects():
        shape = obj.geometry()
        p, quat = obj.pose.translation, _wxyz(obj.pose.rotation)
        common = {"name": obj.name, "friction": f"{obj.friction!r} 0 0", "condim": "3",
                  "contype": "1", "conaffinity": "1"}  # fmt: skip
        if isinstance(shape, coal.Halfspace):
            ET.SubElement(worldbody, "geom", type="plane", size="0 0 1", **common)
        elif isinstance(shape, coal.Box):
            ET.SubElement(worldbody, "geom", type="box", size=_vec(shape.halfSide),
                          pos=_vec(p), quat=_vec(quat), **common)  # fmt: skip
        else:
            raise NotImplementedError(f"no MJCF for {type(shape).__name__} ({obj.name})")
    box = world.box
    assert box is not None
    body = ET.SubElement(worldbody, "body", name=box.name, pos=_vec(box.pose.translation),
                         quat=_vec(_wxyz(box.pose.rotation)))  # fmt: skip
    ET.SubElement(body, "freejoint", name=box.name)
    ET.SubElement(body, "geom", type="box", size=_vec(np.asarray(box.size) / 2),
                  mass=repr(box.mass), friction=f"{box.friction!r} 0 0", condim="3",
                  contype="1", conaffinity="1")  # fmt: skip
    exclude = ET.SubElement(root, "contact")
    for wheel in ("left_wheel", "right_wheel"):  # cbopt: the resting wheels skip the floor
        ET.SubElement(exclude, "exclude", body1="world", body2=wheel)
    return ET.tostring(root, encoding="unicode")


def _wxyz(rotation: np.ndarray) -> np.ndarray:
    quat = np.zeros(4)
    mujoco.mju_mat2Quat(quat, np.ascontiguousarray(rotation).reshape(9))
    return quat


def _vec(values) -> str:
    return " ".join(repr(float(x)) for x in values)


class MujocoScene:
    """The uBot box scene in MuJoCo, driven by a cbopt controller ``(t, state) -> τ``.

    Parameters
    ----------
    robot, world
        The uBot and its box world.
    dt
        Time step (s).
    contact
        The cbopt contact settings whose μ and γ the scene copies.
    """

    def __init__(self, robot: RobotModel, world: World, dt: float = 1e-3,
                 contact: ContactSettings | None = None) -> None:  # fmt: skip
        self.robot, self.world, self.dt = robot, world, dt
        self.model = mujoco.MjModel.from_xml_string(_mjcf(world, dt, contact or ContactSettings()))
        self.data = mujoco.MjData(self.model)
        m = self.model
        angle_q, angle_j, cos_q, sin_q, cont_j, pin_v, mj_v = [], [], [], [], [], [], []
        for name in robot.joint_names:
            joint = m.joint(name)
            iq, iv = robot.q_indices(name), robot.v_indices(name)
            if iq.size == 2:  # continuous: (cos θ, sin θ) in Pinocchio, θ in MuJoCo
                cos_q.append(iq[0]), sin_q.append(iq[1]), cont_j.append(joint.qposadr[0])
            else:
                angle_q.append(iq[0]), angle_j.append(joint.qposadr[0])
            pin_v.append(iv[0]), mj_v.append(joint.dofadr[0])
        self._angle = (np.array(angle_q), np.array(angle_j))
        self._cont = (np.array(cos_q), np.array(sin_q), np.array(cont_j))
        self._v = (np.array(pin_v), np.array(mj_v))
        box = m.joint(world.box.name)
        self._box_q = box.qposadr[0]
        limit = robot.effort_limit
        self._limit = np.where(np.isfinite(limit) & (limit > 0), limit, np.inf)
        self.reset()

    def reset(self) -> None:
        """The robot at its home posture, at rest, and the box on the table."""
        mujoco.mj_resetData(self.model, self.data)
        self.set_robot(self.robot.q0, np.zeros(self.robot.nv))

    def set_robot(self, q: np.ndarray, v: np.ndarray) -> None:
        """Place the robot (Pinocchio coordinates)."""
        d = self.data
        (aq, aj), (cq, sq, cj), (pv, mv) = self._angle, self._cont, self._v
        d.qpos[aj] = q[aq]
        d.qpos[cj] = np.arctan2(q[sq], q[cq])
        d.qvel[mv] = v[pv]
        mujoco.mj_forward(self.model, d)

    def snapshot(self) -> tuple[np.ndarray, np.ndarray]:
        """MuJoCo's whole state ``(qpos, qvel)`` (copies), robot and box."""
        return self.data.qpos.copy(), self.data.qvel.copy()

    def restore(self, snapshot: tuple[np.ndarray, np.ndarray]) -> None:
        """Back to a :meth:`snapshot` (at t = 0)."""
        mujoco.mj_resetData(self.model, self.data)
        self.data.qpos[:], self.data.qvel[:] = snapshot
        mujoco.mj_forward(self.model, self.data)

    def state(self) -> MujocoState:
        """The robot's ``q`` (Pinocchio coordinates) and ``v`` now."""
        d, robot = self.data, self.robot
        (aq, aj), (cq, sq, cj), (pv, mv) = self._angle, self._cont, self._v
        q, v = np.empty(robot.nq), np.empty(robot.nv)
        q[aq] = d.qpos[aj]
        angle = d.qpos[cj]
        q[cq], q[sq] = np.cos(angle), np.sin(angle)
        v[pv] = d.qvel[mv]
        return MujocoState(q, v)

    @property
    def box_height(self) -> float:
        """Height of the box centre (m)."""
        return float(self.data.qpos[self._box_q + 2])

    def run(self, controller, duration: float) -> tuple[np.ndarray, float]:
        """Run ``controller`` for ``duration`` s: the box height after each step ``(n,)``
        and the wall time (s) spent in ``mj_step`` alone."""
        m, d = self.model, self.data
        n = round(duration / self.dt)
        z = np.empty(n)
        pv, mv = self._v
        limit, box_z = self._limit, self._box_q + 2
        clock, stepping = time.perf_counter, 0.0
        for k in range(n):
            tau = controller(d.time, self.state())
            d.qfrc_applied[mv] = np.clip(tau, -limit, limit)[pv]
            start = clock()
            mujoco.mj_step(m, d)
            stepping += clock() - start
            z[k] = d.qpos[box_z]
        return z, stepping

"""Scripted joint references: hand-position inverse kinematics, minimum-jerk waypoints, and
the uBot box-task script (squeeze, lift, put back, release) used by tests and benchmarks.

- :func:`solve_positions`: damped least squares on frame positions,
  ``Δq = Jᵀ (J Jᵀ + λ² I)⁻¹ e`` iterated and clipped to the joint limits.
- :class:`WaypointReference`: rest-to-rest minimum-jerk motion through timed postures,
  ``q(t) = q_i ⊕ s(τ) (q_{i+1} ⊖ q_i)`` with ``s(τ) = 10τ³ − 15τ⁴ + 6τ⁵``,
  ``τ = (t − t_i)/(t_{i+1} − t_i)`` (Flash & Hogan 1985); a ``JointTracker`` reference.
- :func:`box_task_script`: the waypoints of the uBot box task in a
  :meth:`~cbopt.world.World.ubot_box_task` world.
"""

from __future__ import annotations

from bisect import bisect_right
from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np
import pinocchio as pin
from numpy.typing import ArrayLike

from cbopt.checks import FloatArray, as_array, positive, strictly_increasing
from cbopt.errors import InputError, SolverError
from cbopt.model import RobotModel
from cbopt.sim.tracker import JointTracker, selector
from cbopt.world import World


def solve_positions(
    robot: RobotModel,
    targets: Mapping[str, ArrayLike],
    q_start: ArrayLike,
    *,
    joints: str | Sequence[str] = "all",
    tolerance: float = 1e-6,
    max_iterations: int = 300,
    damping: float = 1e-3,
) -> FloatArray:
    """A posture ``(nq,)`` that puts each frame of ``targets`` at its world position (m),
    moving only ``joints`` from ``q_start``, inside the joint limits.

    Raises :class:`~cbopt.errors.SolverError` when the residual stays above
    ``tolerance`` (m) after ``max_iterations`` (the target is out of reach).
    """
    q = robot.check_q(q_start, "q_start").copy()
    goal = {f: as_array(x, f"target of {f}", (3,)) for f, x in targets.items()}
    iv = robot.v_indices(joints)
    lo, hi = robot.lower, robot.upper
    error = np.inf
    for _ in range(max_iterations):
        e = np.concatenate([goal[f] - robot.frame_position(q, f) for f in goal])
        error = float(np.abs(e).max())
        if error < tolerance:
            return q
        J = np.vstack([robot.frame_jacobian(q, f)[:3, iv] for f in goal])
        step = np.zeros(robot.nv)
        step[iv] = J.T @ np.linalg.solve(J @ J.T + damping**2 * np.eye(e.size), e)
        q = np.clip(robot.integrate(q, step), lo, hi)
    raise SolverError(
        f"cannot place {list(goal)} at {[g.round(4).tolist() for g in goal.values()]}: "
        f"residual {error:.2e} m after {max_iterations} iterations (out of reach?)"
    )


class WaypointReference:
    """Rest-to-rest minimum-jerk joint motion through ``postures`` at ``times``.

    Parameters
    ----------
    robot
        The robot (the interpolation runs on its configuration space).
    times
        Strictly increasing waypoint times ``(n,)``, s; before the first and after the
        last the reference rests at the first / last posture.
    postures
        Full postures ``(n, nq)``.
    joints
        The tracked joints whose coordinates :meth:`__call__` returns (default all),
        matching a ``JointTracker(robot, joints=...)``.
    """

    def __init__(
        self,
        robot: RobotModel,
        times: ArrayLike,
        postures: ArrayLike,
        *,
        joints: str | Sequence[str] = "all",
    ) -> None:
        self.robot = robot
        self.times = strictly_increasing(times, "times")
        self.postures = as_array(postures, "postures", (self.times.size, robot.nq))
        if self.times.size < 2:
            raise InputError(f"need at least two waypoints, got {self.times.size}")
        self._iq, self._iv = robot.q_indices(joints), robot.v_indices(joints)
        self._q_of = selector(self._iq)
        self._steps = [
            robot.difference(a, b)
            for a, b in zip(self.postures[:-1], self.postures[1:], strict=True)
        ]
        self._steps_v = [step[self._iv] for step in self._steps]  # over the tracked DOF
        self._times = self.times.tolist()  # plain floats: scalar arithmetic without numpy

    def __call__(self, t: float) -> tuple[FloatArray, FloatArray, FloatArray]:
        """``(q_r, v_r, a_r)`` over the tracked joints at time ``t``."""
        times = self._times
        i = bisect_right(times, t) - 1
        if i < 0 or i >= len(times) - 1:
            q = self.postures[0 if i < 0 else -1]
            zero = np.zeros(self._iv.size)
            return q[self._iq].copy(), zero, zero.copy()
        T = times[i + 1] - times[i]
        tau = (t - times[i]) / T
        rest = 1 - tau
        s = tau**3 * (10 - 15 * tau + 6 * (tau * tau))
        ds = 30 * (tau * tau) * (rest * rest) / T
        dds = 60 * tau * rest * (1 - 2 * tau) / (T * T)
        q = pin.integrate(self.robot.model, self.postures[i], s * self._steps[i])
        step = self._steps_v[i]
        return q[self._q_of], ds * step, dds * step

    @property
    def duration(self) -> float:
        """Time of the last waypoint, s."""
        return float(self.times[-1])


@dataclass(frozen=True)
class BoxTaskScript:
    """The uBot box-task waypoints, their reference and the tracker that follows them.

    ``postures`` maps each phase (``home``, ``pregrasp``, ``contact``, ``squeeze``,
    ``lift``) to a full posture; ``reference`` passes through home → pregrasp → squeeze →
    lift → squeeze (put back) → pregrasp (release) → home, and ``phases`` gives the time
    at which each of those waypoints is reached (``place`` is the put-back squeeze,
    ``release`` the pregrasp after it, ``retreat`` home).
    """

    postures: Mapping[str, FloatArray]
    reference: WaypointReference
    phases: Mapping[str, float]
    squeeze_force: float
    lift: float
    kp: float

    def tracker(self, robot: RobotModel) -> JointTracker:
        """A :class:`~cbopt.sim.tracker.JointTracker` of the arms following the script
        with the gain the squeeze postures were computed for."""
        return JointTracker(robot, kp=self.kp, joints="arms", reference=self.reference)


def box_task_script(
    robot: RobotModel,
    world: World,
    *,
    squeeze_force: float = 25.0,
    lift: float = 0.15,
    grasp_height: float = 0.0,
    kp: float = 900.0,
    clearance: float = 0.03,
    move_time: float = 0.8,
    squeeze_time: float = 0.4,
    hold_time: float = 0.3,
) -> BoxTaskScript:
    """Waypoints of the uBot box task in a :meth:`~cbopt.world.World.ubot_box_task` world.

    From the home posture the ball hands go to ``clearance`` (m) outside the box's ±y
    faces, ``grasp_height`` (m) above its centre, squeeze, lift the box by ``lift`` (m),
    put it back, open and return home. The ball hands are soft fingers
    (:mod:`cbopt.sim.torsion`): while the grip sticks, the box turns with the hands about
    the line through the two contacts; gripped through its centre of mass (the default)
    gravity has no torque about that line to make the grip slip. The squeeze is made by
    the tracking error: a computed-torque tracker with gain ``kp`` is, at rest, a
    joint-space spring ``τ = kp M(q) (q_r − q)``, so the reference
    ``q_r = q_c + (kp M)⁻¹ Σ_h J_hᵀ f_h`` (``q_c``: hands just touching the faces,
    ``J_h``: hand position Jacobians) makes each hand press on the box with
    ``f_h`` = ``squeeze_force`` N inwards, plus half the box weight upwards while it is
    lifted and put back. Each move takes ``move_time`` (squeezing and releasing
    ``squeeze_time``) and the hands rest ``hold_time`` at each waypoint (s).
    """
    if world.box is None:
        raise InputError("the box task needs a world with a box")
    for name, value in (
        ("lift", lift),
        ("kp", kp),
        ("clearance", clearance),
        ("move_time", move_time),
        ("squeeze_time", squeeze_time),
    ):
        positive(value, name)
    positive(squeeze_force, "squeeze_force", allow_zero=True)
    positive(hold_time, "hold_time", allow_zero=True)
    box = world.box
    centre = box.pose.translation
    half_width = box.size[1] / 2
    radius = _hand_radius(robot)
    weight = box.mass * float(np.linalg.norm(world.gravity))

    def hands(offset_y: float, dz: float) -> dict[str, FloatArray]:
        y = half_width + radius + offset_y
        return {
            "left_hand": centre + np.array([0.0, y, grasp_height + dz]),
            "right_hand": centre + np.array([0.0, -y, grasp_height + dz]),
        }

    def pressing(q_contact: FloatArray, carry: float) -> FloatArray:
        torque = np.zeros(robot.nv)
        for frame, side in (("left_hand", -1.0), ("right_hand", 1.0)):
            force = np.array([0.0, side * squeeze_force, carry / 2])
            torque += robot.frame_jacobian(q_contact, frame)[:3].T @ force
        offset = np.linalg.solve(kp * robot.mass_matrix(q_contact), torque)
        step = np.zeros(robot.nv)
        arms = robot.v_indices("arms")
        step[arms] = offset[arms]
        return robot.integrate(q_contact, step)

    home = robot.q0
    pregrasp = solve_positions(robot, hands(clearance, 0.0), home, joints="arms")
    contact = solve_positions(robot, hands(0.0, 0.0), pregrasp, joints="arms")
    raised = solve_positions(robot, hands(0.0, lift), contact, joints="arms")
    squeeze, lifted = pressing(contact, 0.0), pressing(raised, weight)
    placed = pressing(contact, weight)
    sequence = [
        ("home", home, 0.0),
        ("pregrasp", pregrasp, move_time),
        ("squeeze", squeeze, squeeze_time),
        ("lift", lifted, move_time),
        ("place", placed, move_time),
        ("release", pregrasp, squeeze_time),
        ("retreat", home, move_time),
    ]
    times: list[float] = []
    postures: list[FloatArray] = []
    phases: dict[str, float] = {}
    t = 0.0
    for name, posture, duration in sequence:
        if times:
            t += duration
        times.append(t)
        postures.append(posture)
        phases[name] = t
        if hold_time > 0:
            t += hold_time
            times.append(t)
            postures.append(posture)
    reference = WaypointReference(robot, times, np.array(postures), joints="arms")
    named = {
        "home": home,
        "pregrasp": pregrasp,
        "contact": contact,
        "squeeze": squeeze,
        "lift": lifted,
    }
    return BoxTaskScript(named, reference, phases, float(squeeze_force), float(lift), float(kp))


def _hand_radius(robot: RobotModel) -> float:
    """Radius of the uBot's ball hands, from the collision geometry of ``left_hand``."""
    geom = robot.collision_model
    for obj in geom.geometryObjects if geom is not None else []:
        if robot.model.frames[obj.parentFrame].name == "left_hand":
            return float(obj.geometry.radius)
    raise InputError(f"{robot.name} has no ball hand 'left_hand' (the box task needs a uBot)")

"""Collision avoidance as velocity dampers: robot links against world obstacles, and link
pairs of the robot against each other (self-collision).

For a pair of convex pieces at distance ``d`` (coal's, through Pinocchio's geometry
model) with witness points ``p₁`` on the first and ``p₂`` on the second and the unit
normal ``n`` from the first to the second (``p₂ − p₁ = d n``), the distance changes at
``ḋ = nᵀ (J_{p₂} − J_{p₁}) v``, with ``J_p`` the Jacobian of the point ``p`` fixed to its
link (``J_p = J_lin − [p − o_j]_× J_ang`` from the world-aligned joint Jacobian at the
joint origin ``o_j``; zero for an obstacle). Within the influence distance ``d < d_i``
each pair adds the velocity damper (Faverjon & Tournassoud 1987; Kanoun, Lamiraux &
Wieber 2011)::

    ḋ ≥ −ξ (d − d_s)/(d_i − d_s)

which lets ``d`` approach the safety distance ``d_s`` no faster than exponentially, and
pushes the pair apart when it is closer than ``d_s``. Held for one step ``dt`` of the
discrete controller, the damper's rate is capped at the fraction ``γ`` of the remaining
gap per step, ``ξ/(d_i − d_s) ≤ γ/dt`` (as :class:`~cbopt.cb.limits.PositionLimit`
approaches a joint limit), so a step never overshoots ``d_s`` to first order; a pair
found closer than ``d_s`` (the second-order drift of a turning or sliding link) is pushed
back at that full rate, ``ḋ ≥ γ (d_s − d)/dt``, as a joint beyond its limit returns.

Only pairs whose world bounding boxes (coal's AABBs of the pieces at this ``q``) come
within ``d_i`` are given to the narrow phase: coal's broad-phase test, not a new one. The
rows are :class:`~cbopt.cb.limits.Rows`: an inequality level above every task, held
exactly when it can be, its least violation when it cannot.

With a task pressing against a damper, the task level's constrained least squares can
buy a vanishing gain with full-speed joint motion that flips sign every step (the
damper's rows nearly parallel to the task's); measured on the Panda against a sphere
and on Talos's arm against its torso, it chatters at the velocity limits unless the
constrained levels are damped: use the QP with
``HQPSettings(solver=LexicographicSettings(damping=0.1, damping_threshold=0.05,
constrained_damping=0.2))`` (:class:`~cbopt.cb.hqp.LexicographicSettings`). In
:func:`~cbopt.cb.inverse_kinematics`, whose steps are long (one second), the line search
keeps the pairs apart instead: :meth:`CollisionAvoidance.violation` (the closest pair's
shortfall from ``d_s``) may not grow from one step to the next.
"""

from __future__ import annotations

from collections.abc import Sequence

import coal
import numpy as np
import pinocchio as pin

from cbopt.cb.limits.base import Limit, Rows
from cbopt.cb.state import ControlState
from cbopt.checks import FloatArray, positive
from cbopt.errors import InputError, UnknownNameError
from cbopt.model import RobotModel
from cbopt.world import WorldObject

_WORLD_ALIGNED = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED
_NORMAL_FLOOR = 1e-9  # m: witness points closer than this do not define a direction


class CollisionAvoidance(Limit):
    """Velocity dampers that keep ``robot``'s collision geometry ``safety_distance`` away
    from ``obstacles`` and from itself (module docstring).

    Parameters
    ----------
    robot
        The robot; it must have a collision model.
    obstacles
        World objects (:class:`~cbopt.world.Obstacle`, :class:`~cbopt.world.Table` …) at
        their fixed poses.
    links
        The robot's links (frame names of its collision pieces) kept away from the
        obstacles; ``None``: every link with collision geometry.
    self_pairs
        Pairs of links kept apart from each other, or ``"model"``: every pair the
        robot's collision model lists (its SRDF's non-adjacent pairs).
    safety_distance
        ``d_s`` (m, ≥ 0).
    influence_distance
        ``d_i`` (m, > ``d_s``): pairs farther apart add no row.
    speed
        ``ξ`` (m/s): the approach speed allowed at ``d_i``.
    gain
        ``γ`` in (0, 1]: the fraction of the gap to ``d_s`` one step may close.
    """

    name = "collision avoidance"

    def __init__(
        self,
        robot: RobotModel,
        obstacles: Sequence[WorldObject] = (),
        *,
        links: Sequence[str] | None = None,
        self_pairs: Sequence[tuple[str, str]] | str = (),
        safety_distance: float = 0.01,
        influence_distance: float = 0.05,
        speed: float = 0.5,
        gain: float = 0.5,
    ) -> None:
        if robot.collision_model is None or not robot.collision_model.geometryObjects:
            raise InputError(f"{robot.name!r} has no collision model to avoid collisions with")
        self.safety_distance = positive(safety_distance, "safety_distance", allow_zero=True)
        self.influence_distance = positive(influence_distance, "influence_distance")
        if self.influence_distance <= self.safety_distance:
            raise InputError(
                f"influence_distance ({influence_distance} m) must exceed safety_distance "
                f"({safety_distance} m)"
            )
        self.speed = positive(speed, "speed")
        if not 0.0 < gain <= 1.0:
            raise InputError(f"gain must be in (0, 1], got {gain}")
        self.gain = float(gain)
        self.robot = robot
        model = robot.model
        geometry = robot.collision_model.copy()
        geometry.removeAllCollisionPairs()
        frame_of = [model.frames[g.parentFrame].name for g in geometry.geometryObjects]
        robot_pieces = len(frame_of)
        wanted = set(frame_of) if links is None else set(links)
        _check_links(wanted, frame_of)
        pairs = []
        for obstacle in obstacles:
            piece = pin.GeometryObject(obstacle.name, 0, 0, pin.SE3(obstacle.pose),
                                       obstacle.geometry())  # fmt: skip
            index = geometry.addGeometryObject(piece)
            pairs += [(i, index) for i in range(robot_pieces) if frame_of[i] in wanted]
        pairs += _self_pairs(robot.collision_model, self_pairs, frame_of)
        for i, j in pairs:
            geometry.addCollisionPair(pin.CollisionPair(i, j))
        self.pairs = tuple(
            (geometry.geometryObjects[i].name, geometry.geometryObjects[j].name) for i, j in pairs
        )
        """The pieces' names of every pair checked (obstacle pairs first)."""
        self._geometry, self._geometry_data = geometry, geometry.createData()
        self._data = model.createData()
        self._joints = [g.parentJoint for g in geometry.geometryObjects]
        for piece in geometry.geometryObjects:
            piece.geometry.computeLocalAABB()  # the broad phase's boxes start from these
        self._objects = [coal.CollisionObject(g.geometry) for g in geometry.geometryObjects]
        self._pair_indices = pairs
        self._pieces = sorted({i for pair in pairs for i in pair})
        self.last_distances: dict[tuple[str, str], float] = {}
        """The narrow-phase distances (m) of the pairs within ``d_i`` at the last call."""

    def acceleration(self, state: ControlState, dt: float) -> Rows | None:
        """Not modelled: a velocity damper constrains ``v``; at the acceleration level it
        would need ``d̈``. Raises :class:`~cbopt.errors.InputError` rather than leave the
        pairs unguarded."""
        raise InputError(
            f"{self.name} is a velocity-level limit: use HierarchicalQP.solve, not the "
            "acceleration or torque level"
        )

    def distances(self, q: object) -> dict[tuple[str, str], float]:
        """Every pair's distance (m) at ``q`` (no broad phase: for checks and plots)."""
        q = self.robot.check_q(q)  # type: ignore[arg-type]  # check_q checks it
        pin.updateGeometryPlacements(self.robot.model, self._data, self._geometry,
                                     self._geometry_data, q)  # fmt: skip
        return {
            name: float(pin.computeDistance(self._geometry, self._geometry_data, k).min_distance)
            for k, name in enumerate(self.pairs)
        }

    def _rate(self, joint: int, point: FloatArray, n: FloatArray) -> FloatArray:
        """``nᵀ J_p`` of a point ``p`` fixed to ``joint`` (zero for the world), as
        ``[n; (p − o_j) × n]ᵀ J`` — ``J_p = J_lin − [p − o_j]_× J_ang`` contracted first."""
        if joint == 0:
            return np.zeros(self.robot.nv)
        J = pin.getJointJacobian(self.robot.model, self._data, joint, _WORLD_ALIGNED)
        r = point - self._data.oMi[joint].translation
        moment = [r[1] * n[2] - r[2] * n[1], r[2] * n[0] - r[0] * n[2], r[0] * n[1] - r[1] * n[0]]
        return np.array([n[0], n[1], n[2], *moment]) @ J

    def violation(self, state: ControlState) -> float:
        """``max(0, d_s − d)`` of the closest pair (m): the dampers' rows are the
        distances' linearisation, which a long step overshoots."""
        return self.safety_distance - self._closest(state.q)

    def _closest(self, q: FloatArray) -> float:
        """The smallest distance (m) at ``q`` of the pairs closer than ``d_s``; ``d_s``
        when there is none (the narrow phase on the pairs that coal's broad phase finds
        within ``d_s``)."""
        pin.updateGeometryPlacements(self.robot.model, self._data, self._geometry,
                                     self._geometry_data, q)  # fmt: skip
        closest = self.safety_distance
        for k in self._near(closest):
            d = float(pin.computeDistance(self._geometry, self._geometry_data, k).min_distance)
            closest = min(closest, d)
        return closest

    def _near(self, within: float) -> list[int]:
        """The pairs whose world AABBs are at most ``within`` apart (coal's broad-phase
        test)."""
        boxes = {}
        for i in self._pieces:
            placement = self._geometry_data.oMg[i]
            obj = self._objects[i]
            obj.setTransform(coal.Transform3s(placement.rotation, placement.translation))
            obj.computeAABB()
            boxes[i] = obj.getAABB()
        return [k for k, (i, j) in enumerate(self._pair_indices)
                if boxes[i].distance(boxes[j]) <= within]  # fmt: skip

    def velocity(self, state: ControlState, dt: float) -> Rows | None:
        model, data = self.robot.model, self._data
        pin.computeJointJacobians(model, data, state.q)
        pin.updateGeometryPlacements(model, data, self._geometry, self._geometry_data)
        d_s, d_i = self.safety_distance, self.influence_distance
        back = self.gain / dt
        rate = min(self.speed / (d_i - d_s), back)
        rows, lower = [], []
        self.last_distances = {}
        for k in self._near(d_i):
            result = pin.computeDistance(self._geometry, self._geometry_data, k)
            d = float(result.min_distance)
            self.last_distances[self.pairs[k]] = d
            if d >= d_i:
                continue
            i, j = self._pair_indices[k]
            p1, p2 = result.getNearestPoint1(), result.getNearestPoint2()
            n = _normal(p1, p2, d, result.normal)
            if n is None:
                continue
            rows.append(self._rate(self._joints[j], p2, n) - self._rate(self._joints[i], p1, n))
            lower.append(-(rate if d >= d_s else back) * (d - d_s))
        if not rows:
            return None
        lo = np.array(lower)
        return Rows(np.vstack(rows), lo, np.full(lo.size, np.inf))


def _normal(p1: FloatArray, p2: FloatArray, d: float, reported: FloatArray) -> FloatArray | None:
    """The unit normal ``n`` from the first piece to the second, ``p₂ − p₁ = d n``: along
    the witness points when they are apart (coal leaves ``normal`` unset for some mesh
    pairs) — against them when the pieces overlap (``d < 0``: coal's witness points are
    then the deepest points, ``p₂`` inside the first piece) —, else coal's contact normal;
    ``None`` when neither defines one."""
    gap = p2 - p1
    length = float(np.sqrt(gap @ gap))
    if length > _NORMAL_FLOOR:
        return gap / (length if d >= 0.0 else -length)
    reported = np.asarray(reported)
    size = float(np.sqrt(reported @ reported))
    return reported / size if size > 0.5 else None


def _check_links(links: set[str], frame_of: list[str]) -> None:
    known = sorted(set(frame_of))
    for link in links:
        if link not in known:
            raise UnknownNameError("link with collision geometry", link, known)


def _self_pairs(
    collision_model: pin.GeometryModel,
    self_pairs: Sequence[tuple[str, str]] | str,
    frame_of: list[str],
) -> list[tuple[int, int]]:
    """Piece index pairs of the self-collision pairs: the model's own, or every piece of
    one link against every piece of the other for each given pair of links."""
    if isinstance(self_pairs, str):
        if self_pairs != "model":
            raise InputError(f"self_pairs must be pairs of links or 'model', got {self_pairs!r}")
        return [(p.first, p.second) for p in collision_model.collisionPairs]
    out = []
    for pair in self_pairs:
        if len(pair) != 2 or pair[0] == pair[1]:
            raise InputError(f"a self-collision pair is two different links, got {pair!r}")
        _check_links(set(pair), frame_of)
        a, b = pair
        out += [(i, j) for i, fa in enumerate(frame_of) if fa == a
                for j, fb in enumerate(frame_of) if fb == b]  # fmt: skip
    return out

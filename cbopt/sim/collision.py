"""Collision geometry of a simulation: the robot + box Pinocchio model, the world's coal
shapes, the collision pairs, and contact detection with a Verlet skin list.

The box is a free-flyer joint appended to the robot's model (``pinocchio.appendModel``),
so ``q = [q_robot, q_box]``; the fixed objects hang from the universe joint. The pairs are
robot–(table, obstacles, floor, box) and box–(table, obstacles, floor); robot
self-collision is not modelled, nor are pairs of two fixed objects, nor the floor against
robot geometry that rests on it at the home posture of a fixed-base robot (the uBot's
wheels: with the base welded to the world that contact could only lock the wheels).

Skin list (Verlet 1967): coal runs on every pair only when the list is refreshed, with the
security distance ``skin``; between refreshes only the pairs found closer than ``skin``
are checked, with the speculative ``margin``. A pair outside the list cannot come closer
than ``margin`` before the accumulated displacement bound ``Σ_j |Δq_j| R_j`` exceeds
``skin − margin``, where ``R_j`` bounds the distance of any moving geometry in joint
``j``'s subtree from that joint (a rotation by ``δθ`` moves such a point by at most
``R_j δθ``; a translation moves it by ``δx``); the list is refreshed before that.

Sleeping (as in Bullet, PhysX or MuJoCo): a box at rest with only fixed objects within
its skin is put to sleep by :class:`~cbopt.sim.contacts.ContactDynamics`; its pairs are
then not checked, until a refresh of the list finds something else near it (or the
world or the state changes), which wakes it.
"""

from __future__ import annotations

import copy
import math
from dataclasses import dataclass

import coal
import numpy as np
import pinocchio as pin

from cbopt.checks import FloatArray
from cbopt.errors import ModelError, SimulationError
from cbopt.model import RobotModel
from cbopt.world import Floor, World

_NO_POINTS = np.zeros((0, 3))
_NO_FRAMES = np.zeros((0, 3, 3))
_NO_POINTS.flags.writeable = _NO_FRAMES.flags.writeable = False
_LINEAR_DOFS = {
    "JointModelPX": (True,),
    "JointModelPY": (True,),
    "JointModelPZ": (True,),
    "JointModelPrismaticUnaligned": (True,),
    "JointModelTranslation": (True, True, True),
    "JointModelFreeFlyer": (True, True, True, False, False, False),
    "JointModelPlanar": (True, True, False),
}


@dataclass(frozen=True)
class Pair:
    """A collision pair and what the contact step needs of it."""

    index: int  # in geom_model.collisionPairs
    first: int  # geometry indices (coal's normal points from first to second)
    second: int
    joint1: int
    joint2: int
    friction: float  # μ = √(μ₁ μ₂)
    link: int  # index of the robot link in the pair, −1 when none
    sign: float  # +1: the robot link is the second geometry, −1: the first
    obstacle: str | None  # the obstacle in the pair (switched on and off), if any
    names: tuple[str, str]
    mesh: bool  # a geometry is a mesh (BVH): orient the patch normal by the contact's
    ball: bool  # a geometry is a sphere: a point contact (soft-finger torsion applies)


class CollisionScene:
    """The combined model, its geometry and pairs, and per-step contact detection.

    Parameters
    ----------
    robot, world
        What to simulate.
    margin, skin
        Speculative contact distance and skin-list distance (m), ``skin > margin``.
    max_patch_points, patch_tolerance, curved_samples, convex_meshes
        Contact settings (see :class:`~cbopt.sim.contacts.ContactSettings`).
    robot_friction
        μ of the robot's surfaces.
    """

    def __init__(
        self,
        robot: RobotModel,
        world: World,
        *,
        margin: float,
        skin: float,
        max_patch_points: int,
        patch_tolerance: float,
        curved_samples: int,
        robot_friction: float,
        convex_meshes: bool = True,
    ) -> None:
        self.world = world
        self.base_margin, self.base_skin, self.cap = margin, skin, max_patch_points
        self._patch_settings = (patch_tolerance, curved_samples)
        self._robot_friction = robot_friction
        self.model, self.geom_model = self._build_models(robot, world)
        if convex_meshes:
            _convexify(self.geom_model)
        self.n_robot_geoms = (
            len(robot.collision_model.geometryObjects) if (robot.collision_model) else 0
        )
        self._geom_id = {o.name: i for i, o in enumerate(self.geom_model.geometryObjects)}
        self.links = self._robot_links(robot)
        self.pairs = self._build_pairs(robot, world)
        self._reach = self._reach_bounds()
        self._box = None if world.box is None else self._geom_id[world.box.name]
        self._fresh()

    def _fresh(self) -> None:
        """The per-simulation part: Pinocchio and coal data, the skin list, the box's sleep
        and the obstacles' presence (all present), on the shared model and pairs."""
        gm = self.geom_model
        self.margin, self.skin = self.base_margin, self.base_skin
        self.data = self.model.createData()
        self.geom_data = gm.createData()  # after the collision pairs exist
        self._broad_data = gm.createData()
        patch_tolerance, curved_samples = self._patch_settings
        for request in self.geom_data.collisionRequests:
            request.enable_contact = True
            request.num_max_contacts = self.cap
            request.security_margin = self.margin
        for request in self.geom_data.contactPatchRequests:
            request.setPatchTolerance(patch_tolerance)
            request.setNumSamplesCurvedShapes(curved_samples)
            request.max_num_patch = 1
        for request in self._broad_data.collisionRequests:
            request.enable_contact = False
            request.security_margin = self.skin
        crs, prs = self.geom_data.collisionResults, self.geom_data.contactPatchResults
        self._narrow = [(p, crs[p.index], prs[p.index]) for p in self.pairs]
        self._broad = [(p, self._broad_data.collisionResults[p.index]) for p in self.pairs]
        self._present = {o.name: True for o in self.world.obstacles}
        self._near: list = []  # the pairs within the skin: (pair, result, patch result)
        self._checked: list = []  # those detect() checks (the near list but a sleeping box's)
        self.box_asleep = False
        self._box_key: tuple[int, ...] = ()  # the box's near pairs when it fell asleep
        self._travel = math.inf  # refresh the skin list at the next detection

    def copy(self) -> CollisionScene:
        """A scene of the same model, geometry and pairs (shared: built once, never changed
        by a simulation) with its own data, skin list and obstacle presence (copied)."""
        twin = copy.copy(self)
        twin._fresh()
        twin._present = dict(self._present)
        return twin

    # ------------------------------------------------------------------ construction
    @staticmethod
    def _build_models(robot: RobotModel, world: World) -> tuple[pin.Model, pin.GeometryModel]:
        robot_geom = robot.collision_model or pin.GeometryModel()
        model, geom = pin.Model(robot.model), robot_geom.copy()
        geom.removeAllCollisionPairs()  # a loader's self-collision pairs: not modelled
        if world.box is not None:
            box = world.box
            box_model = pin.Model()
            joint = box_model.addJoint(0, pin.JointModelFreeFlyer(), pin.SE3.Identity(), box.name)
            box_model.appendBodyToJoint(joint, box.inertia(), pin.SE3.Identity())
            frame = box_model.addBodyFrame(box.name, joint, pin.SE3.Identity(), 0)
            box_geom = pin.GeometryModel()
            box_geom.addGeometryObject(
                pin.GeometryObject(box.name, joint, frame, pin.SE3.Identity(), box.geometry())
            )
            model, geom = pin.appendModel(model, box_model, geom, box_geom, 0, pin.SE3.Identity())
        model.gravity.linear = np.asarray(world.gravity, dtype=float)
        for obj in world.fixed_objects():
            geom.addGeometryObject(pin.GeometryObject(obj.name, 0, 0, obj.pose, obj.geometry()))
        return model, geom

    @staticmethod
    def _robot_links(robot: RobotModel) -> tuple[str, ...]:
        names: list[str] = []
        for obj in robot.collision_model.geometryObjects if robot.collision_model else []:
            name = robot.model.frames[obj.parentFrame].name
            if name not in names:
                names.append(name)
        return tuple(names)

    def _name(self, geom_index: int, robot: RobotModel) -> str:
        """The robot link (frame) a geometry hangs from, or the world object's name. The
        combined model's frames are read: ``appendModel`` orders them by joint, which may
        differ from the robot model's order, and remaps the geometries to it."""
        obj = self.geom_model.geometryObjects[geom_index]
        if geom_index < self.n_robot_geoms:
            return self.model.frames[obj.parentFrame].name
        return obj.name

    def _friction(self, geom_index: int) -> float:
        if geom_index < self.n_robot_geoms:
            return self._robot_friction
        name = self.geom_model.geometryObjects[geom_index].name
        return next(o.friction for o in self.world.objects() if o.name == name)

    def _build_pairs(self, robot: RobotModel, world: World) -> list[Pair]:
        gm, n_robot = self.geom_model, self.n_robot_geoms
        fixed_base = robot.model.njoints < 2 or (
            robot.model.joints[1].shortname() != "JointModelFreeFlyer"
        )
        statics = [o.name for o in world.fixed_objects()]
        floor = world.floor
        resting = self._resting_on(floor, robot) if floor and fixed_base else set()
        box = None if world.box is None else self._geom_id[world.box.name]
        for i in range(n_robot):
            if gm.geometryObjects[i].parentJoint != 0:  # fixed robot parts meet only the box
                for name in statics:
                    if not (floor is not None and name == floor.name and i in resting):
                        gm.addCollisionPair(pin.CollisionPair(self._geom_id[name], i))
            if box is not None:
                gm.addCollisionPair(pin.CollisionPair(box, i))
        if box is not None:
            for name in statics:
                gm.addCollisionPair(pin.CollisionPair(self._geom_id[name], box))
        obstacles = {o.name for o in world.obstacles}
        pairs = []
        for index, cp in enumerate(gm.collisionPairs):
            link, sign = -1, 0.0
            for geom_index, s in ((cp.second, 1.0), (cp.first, -1.0)):
                if geom_index < n_robot:
                    link, sign = self.links.index(self._name(geom_index, robot)), s
            names = (self._name(cp.first, robot), self._name(cp.second, robot))
            pairs.append(Pair(
                index, cp.first, cp.second,
                gm.geometryObjects[cp.first].parentJoint, gm.geometryObjects[cp.second].parentJoint,
                math.sqrt(self._friction(cp.first) * self._friction(cp.second)),
                link, sign, next((n for n in names if n in obstacles), None), names,
                any(_is_mesh(gm.geometryObjects[g].geometry) for g in (cp.first, cp.second)),
                any(isinstance(gm.geometryObjects[g].geometry, coal.Sphere)
                    for g in (cp.first, cp.second)),
            ))  # fmt: skip
        return pairs

    def _resting_on(self, floor: Floor, robot: RobotModel) -> set[int]:
        """Robot geometries within the margin of the floor at the home posture."""
        geom = robot.collision_model
        if geom is None:  # no robot geometry (n_robot_geoms is 0): nothing rests on the floor
            return set()
        data = robot.model.createData()
        geom_data = geom.createData()
        pin.updateGeometryPlacements(robot.model, data, geom, geom_data, robot.q0)
        ground, identity = floor.geometry(), coal.Transform3s()
        resting = set()
        for i in range(self.n_robot_geoms):
            obj, placement = geom.geometryObjects[i], geom_data.oMg[i]
            request, result = coal.DistanceRequest(), coal.DistanceResult()
            tf = coal.Transform3s(placement.rotation, placement.translation)
            if coal.distance(obj.geometry, tf, ground, identity, request, result) < (
                self.base_margin
            ):
                resting.add(i)
        return resting

    def _reach_bounds(self) -> FloatArray:
        """``R`` per velocity DOF (m per rad, or 1 for a translation): a bound on how far
        a unit motion of that DOF moves any moving geometry (q-independent: sums of the
        link offsets along the chain plus the shape's bounding radius)."""
        m, gm = self.model, self.geom_model
        reach = np.zeros(m.njoints)
        for obj in gm.geometryObjects:
            if obj.parentJoint == 0:
                continue
            obj.geometry.computeLocalAABB()
            centre = np.asarray(obj.geometry.aabb_center, dtype=float)
            scale = float(np.max(np.abs(obj.meshScale)))
            extent = float(np.linalg.norm(obj.placement.act(centre * scale)))
            extent += obj.geometry.aabb_radius * scale
            joint = obj.parentJoint
            while joint > 0:
                reach[joint] = max(reach[joint], extent)
                extent += float(np.linalg.norm(m.jointPlacements[joint].translation))
                joint = m.parents[joint]
        per_dof = np.zeros(m.nv)
        for j in range(1, m.njoints):
            linear = _LINEAR_DOFS.get(m.joints[j].shortname(), (False,) * m.nvs[j])
            for k, is_linear in enumerate(linear):
                per_dof[m.idx_vs[j] + k] = 1.0 if is_linear else reach[j]
        return per_dof

    # ------------------------------------------------------------------ obstacles
    def set_present(self, obstacle: str, present: bool) -> None:
        """Switch the collision pairs of an obstacle on or off (wakes the box)."""
        self._present[obstacle] = present
        self.invalidate()

    def is_present(self, obstacle: str) -> bool:
        return self._present[obstacle]

    def _active(self, pair: Pair) -> bool:
        return pair.obstacle is None or self._present[pair.obstacle]

    # ------------------------------------------------------------------ detection
    def moved(self, speed_bound: float) -> None:
        """Add to the displacement since the skin list was refreshed (m)."""
        self._travel += speed_bound

    def speed_bound(self, v: FloatArray) -> float:
        """``Σ_j |v_j| R_j``: a bound on the speed of any moving geometry point (m/s)."""
        return float(np.abs(v) @ self._reach)

    def invalidate(self) -> None:
        """Wake the box and refresh the skin list at the next detection (after a jump of
        the state or a change of the world)."""
        self._travel = math.inf
        self.box_asleep = False

    def _box_pairs(self) -> tuple[int, ...]:
        box = self._box
        return tuple(p.index for p, _, _ in self._near if box in (p.first, p.second))

    def box_can_sleep(self) -> bool:
        """Whether only fixed objects are within the skin of the box."""
        box = self._box
        return box is not None and not any(
            p.link >= 0 for p, _, _ in self._near if box in (p.first, p.second)
        )

    def set_box_asleep(self, asleep: bool) -> None:
        """Put the box to sleep (its pairs are not checked) or wake it."""
        self.box_asleep = asleep
        self._box_key = self._box_pairs() if asleep else ()
        self._select()

    def _select(self) -> None:
        """Switch coal on for the pairs :meth:`detect` checks, off for the others."""
        gm = self.geom_model
        box = self._box if self.box_asleep else None
        self._checked = [e for e in self._near if box not in (e[0].first, e[0].second)]
        active = np.zeros((gm.ngeoms, gm.ngeoms), dtype=bool)
        for p, _, _ in self._checked:
            active[p.first, p.second] = active[p.second, p.first] = True
        self.geom_data.setActiveCollisionPairs(gm, active, True)

    def _refresh(self) -> None:
        gm, bd = self.geom_model, self._broad_data
        pin.updateGeometryPlacements(self.model, self.data, gm, bd)  # reuses the kinematics
        pin.computeCollisions(gm, bd, False)
        near = {p.index for p, cr in self._broad if cr.isCollision() and self._active(p)}
        self._near = [entry for entry in self._narrow if entry[0].index in near]
        if self.box_asleep and (self._box_pairs() != self._box_key or not self.box_can_sleep()):
            self.box_asleep = False  # something came near: wake up
        self._select()
        self._travel = 0.0

    def adapt(self, speed_bound: float, dt: float) -> None:
        """Widen the speculative margin when bodies move fast: a pair farther apart than
        the margin at one detection must not be able to interpenetrate by the next, so the
        margin is kept above ``1.5 × speed_bound × dt`` (with 25 % headroom when it grows),
        and the skin above twice the margin; both return to the settings' values once the
        bodies slow down."""
        needed = 1.5 * speed_bound * dt
        grow = needed > self.margin
        shrink = self.margin > self.base_margin and 1.25 * needed < 0.5 * self.margin
        if not (grow or shrink):
            return
        self.margin = max(self.base_margin, 1.25 * needed)
        self.skin = max(self.base_skin, 2.0 * self.margin)
        for request in self.geom_data.collisionRequests:
            request.security_margin = self.margin
        for request in self._broad_data.collisionRequests:
            request.security_margin = self.skin
        self._travel = math.inf  # the skin list was made for the old distances

    def detect(self, q: FloatArray) -> tuple[list[Pair], FloatArray, FloatArray, list[float]]:
        """The contact points at ``q`` (full model): for each point its pair, position
        (world, rows of ``(n, 3)``), contact frame (``(n, 3, 3)``, columns t₁, t₂, n) and
        gap (m). Also leaves the joint placements of ``q`` in :attr:`data`."""
        m, d, gm, gd = self.model, self.data, self.geom_model, self.geom_data
        pin.updateGeometryPlacements(m, d, gm, gd, q)
        if self._travel > self.skin - self.margin:
            self._refresh()
        if not self._checked or not pin.computeCollisions(gm, gd, False):
            return [], _NO_POINTS, _NO_FRAMES, []
        pin.computeContactPatches(gm, gd)
        found = self._gather(verify=False)
        _, points, frames, gaps = found
        # a check sum of squares of the points, frames and depths: NaN, inf or absurd
        # (≥ 1e200, an entry ≥ 1e100) when one is not finite; then find the pair and
        # recompute it
        p, f = points.reshape(-1), frames.reshape(-1)
        if not float(p @ p) + float(f @ f) + sum([x * x for x in gaps]) < 1e200:
            found = self._gather(verify=True)
        return found

    def _gather(self, verify: bool) -> tuple[list[Pair], FloatArray, FloatArray, list[float]]:
        """The contact points of the colliding pairs from the last collision pass (as
        :meth:`detect` returns them); with ``verify`` each pair's contacts are checked and
        a non-finite one recomputed (:meth:`_recompute`) — done only when :meth:`detect`'s
        check sum says so."""
        pairs: list[Pair] = []
        points: list = []
        frames: list[tuple[float, ...]] = []
        gaps: list[float] = []
        cap = self.cap
        for pair, cr, pr in self._checked:
            if not cr.isCollision():
                continue
            if verify and not _finite_contacts(cr):
                cr, pr = self._recompute(pair)
            if pr.numContactPatches():
                patch = pr.getContactPatch(0)
                size, point = patch.size(), patch.getPoint
                new = [point(i) for i in (range(size) if size <= cap else _spread(size, cap))]
                normal = patch.getNormal()
                if pair.mesh and normal @ cr.getContact(0).normal < 0.0:
                    normal = -normal  # coal 3.0 flips the patch of a (shape, mesh) pair
                count = len(new)
                frames += [_frame(normal)] * count
                gaps += [patch.penetration_depth] * count
            else:  # no patch for this shape pair (e.g. a mesh): coal's contact points
                contacts = cr.getContacts()[:cap]
                new = [c.pos for c in contacts]
                frames += [_frame(c.normal) for c in contacts]
                gaps += [c.penetration_depth for c in contacts]
            points += new
            pairs += [pair] * len(new)
        if not pairs:
            return [], _NO_POINTS, _NO_FRAMES, []
        return pairs, np.array(points), np.array(frames).reshape(-1, 3, 3), gaps

    def _recompute(self, pair: Pair) -> tuple[coal.CollisionResult, coal.ContactPatchResult]:
        """``pair``'s contact computed afresh by coal (a new result), for a result that came
        back non-finite; a :class:`~cbopt.errors.SimulationError` naming the pair if coal
        still cannot give a finite contact.

        Pinocchio's geometry data start coal's GJK from the guess cached at the previous
        call (fast); a box resting exactly on a face (zero penetration) then gets a NaN
        contact on every other call (6 of 72 small boxes resting on a table failed within
        0.3 s, measured). A fresh call gives the finite contact; keeping the cache for
        every other call is faster than starting every call from the default guess."""
        gm, gd = self.geom_model, self.geom_data
        shapes = []
        for g in (pair.first, pair.second):
            placement = gd.oMg[g]
            shapes += [gm.geometryObjects[g].geometry,
                       coal.Transform3s(placement.rotation, placement.translation)]  # fmt: skip
        result, patches = coal.CollisionResult(), coal.ContactPatchResult()
        coal.collide(*shapes, gd.collisionRequests[pair.index], result)
        if result.isCollision() and _finite_contacts(result):
            request = gd.contactPatchRequests[pair.index]
            coal.computeContactPatch(*shapes, result, request, patches)
            return result, patches
        raise SimulationError(
            f"coal gives no finite contact between {pair.names[0]!r} and {pair.names[1]!r} "
            f"at {gd.oMg[pair.first].translation.round(6).tolist()} and "
            f"{gd.oMg[pair.second].translation.round(6).tolist()}"
        )

    def penetrations(self, q: FloatArray, only: str | None = None) -> list[tuple[str, str, float]]:
        """``(first, second, depth)`` for every active pair closer than the margin at ``q``
        (``only``: the pairs of one object); depth > 0 (m) means they interpenetrate."""
        m, d, gm, gd = self.model, self.data, self.geom_model, self.geom_data
        self.invalidate()
        pin.updateGeometryPlacements(m, d, gm, gd, q)
        everything = np.zeros((gm.ngeoms, gm.ngeoms), dtype=bool)
        for p in self.pairs:
            if self._active(p) and (only is None or only in p.names):
                everything[p.first, p.second] = everything[p.second, p.first] = True
        gd.setActiveCollisionPairs(gm, everything, True)
        pin.computeCollisions(gm, gd, False)
        out = []
        for pair, cr, _ in self._narrow:
            if everything[pair.first, pair.second] and cr.isCollision():
                depth = -min(c.penetration_depth for c in cr.getContacts())
                out.append((pair.names[0], pair.names[1], depth))
        return out


def _finite_contacts(result: coal.CollisionResult) -> bool:
    """Whether every contact of a collision result has a finite position and normal."""
    return all(
        math.isfinite(c.penetration_depth) and abs(c.penetration_depth) < 1e100
        and np.isfinite(c.pos).all() and np.isfinite(c.normal).all()
        for c in result.getContacts()
    )  # fmt: skip


def _convexify(geom: pin.GeometryModel) -> None:
    """Replace every mesh (BVH) by its convex hull (qhull), as MuJoCo does for collisions:
    GJK/EPA and contact patches on a hull are fast and well defined. The hull's facets are
    triangulated; where coal cannot store that (a vertex with more than 255 neighbours,
    "Too many neighbors": centauro's 2 484-vertex pelvis, a big facet fanned out) they are
    kept as polygons — the same hull."""
    for obj in geom.geometryObjects:
        mesh = obj.geometry
        if _is_mesh(mesh) and mesh.num_vertices >= 4:
            try:
                mesh.buildConvexHull(True, "Qt")
            except RuntimeError as triangulated:
                try:
                    mesh.buildConvexHull(False, "")
                except RuntimeError:
                    reason = str(triangulated).strip().splitlines()[-1]
                    raise ModelError(
                        f"coal cannot build the convex hull of the collision mesh "
                        f"{obj.name!r} ({mesh.num_vertices} vertices): {reason}"
                    ) from triangulated
            obj.geometry = mesh.convex


def _is_mesh(geometry: coal.CollisionGeometry) -> bool:
    return geometry.getObjectType() == coal.OBJECT_TYPE.OT_BVH


def _frame(n: np.ndarray) -> tuple[float, ...]:
    """The entries, row by row, of a rotation whose third column is the unit normal ``n``
    (columns t₁, t₂, n)."""
    nx, ny, nz = n.tolist()
    t1 = (0.0, -nz, ny) if abs(nx) < 0.9 else (nz, 0.0, -nx)  # e_x × n, or e_y × n
    s = 1.0 / math.sqrt(t1[0] * t1[0] + t1[1] * t1[1] + t1[2] * t1[2])
    ax, ay, az = t1[0] * s, t1[1] * s, t1[2] * s
    bx, by, bz = ny * az - nz * ay, nz * ax - nx * az, nx * ay - ny * ax
    return (ax, bx, nx, ay, by, ny, az, bz, nz)


def _spread(size: int, count: int) -> list[int]:
    """``count`` indices spread evenly around a polygon of ``size`` vertices."""
    return sorted({round(i * size / count) % size for i in range(count)})

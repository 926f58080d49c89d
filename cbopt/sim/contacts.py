"""Frictional contacts between the robot, the free box and the world, solved by Pinocchio.

One time step at the velocity level (impulses), with the robot and the box in one
Pinocchio model ``q = [q_robot, q_box]`` (the box is a free-flyer joint appended to the
robot's model with ``pinocchio.appendModel``):

1. coal finds every collision pair closer than the speculative ``margin`` and its contact
   patch (``computeCollisions`` + ``computeContactPatches``; a face-to-face contact gives a
   polygon, a ball a single point). Each patch point becomes one
   ``PointContactConstraintModel`` whose frame has its z axis on the patch normal ``n``
   (coal's normal points from the pair's first geometry to its second) and whose Coulomb
   cone has ``μ = √(μ₁ μ₂)``.
2. With the constraint Jacobian ``J`` (rows: two tangents then the normal of each point,
   the relative velocity of the second body with respect to the first) and the Delassus
   operator ``G = J M⁻¹ Jᵀ`` from ``ConstraintCholeskyDecomposition`` (after ``crba``),
   ``ADMMConstraintSolver`` (``solve_ncp=True``: the nonlinear complementarity problem of
   true Coulomb friction with the De Saxcé correction) finds impulses ``λ`` in the friction
   cones ``K`` such that ``σ = G λ + g`` lies in the dual cone and ``σ ⟂ λ``, where
   ``g = J v_free + b``. The offset ``b`` acts on the normal rows only. The contacts are
   found at the step's midpoint ``q_m`` and the positions advance by ``(dt/2) v⁺`` from
   there, so ``b = gap / (dt/2)`` for a point still apart (a speculative contact: the
   bodies may close the gap this step but not cross it) and ``β·gap / (dt/2)``
   (``gap < 0``) to push a fraction β of a penetration out by the end of the step
   (Baumgarte).
3. ``v⁺ = v_free + M⁻¹ Jᵀ λ``; the contact force over the step is ``f = λ / dt``.

Impulses are warm-started from the previous step while the set of contacts persists.
Robot self-collision is not modelled (the robot's links pass through each other), nor are
contacts between two fixed objects (table, obstacles, floor) or between the floor and
robot geometry resting on it at the start of a fixed-base robot (the uBot's wheels: the
base is welded to the world, so that contact would only lock the wheels).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import NamedTuple

import coal
import numpy as np
import pinocchio as pin

from cbopt.checks import FloatArray, positive
from cbopt.errors import InputError, SimulationError, UnknownNameError
from cbopt.model import RobotModel
from cbopt.world import Floor, World

_WORLD = pin.Convention.WORLD


@dataclass(frozen=True)
class ContactSettings:
    """Contact model and solver settings (SI units).

    Attributes
    ----------
    margin
        Speculative contact distance (m): pairs closer than this enter the contact
        problem. It must exceed the largest approach speed × dt/2 (5 mm covers 10 m/s at
        dt = 1 ms).
    baumgarte
        Fraction β of a penetration pushed out per step (0 < β ≤ 1).
    robot_friction
        Coulomb μ of the robot's surfaces (combined with the other object's μ as √(μ₁μ₂)).
    max_patch_points
        Most points kept per contact patch (a face-to-face patch is a polygon).
    patch_tolerance
        coal's patch tolerance (m): support points within it belong to the patch.
    curved_samples
        Points sampled on the rim of a curved face (cylinder, capsule) in a patch.
    damping
        Regularisation added to the Delassus diagonal (m/s per N·s).
    max_iterations, tolerance
        ADMM iteration cap and absolute feasibility / complementarity tolerance (the
        relative tolerance is the same value).
    warm_start
        Start ADMM from the previous impulses while the contact set persists.
    overlap_tolerance
        Largest interpenetration (m) accepted where an object starts or appears.
    """

    margin: float = 5e-3
    baumgarte: float = 0.2
    robot_friction: float = 0.8
    max_patch_points: int = 4
    patch_tolerance: float = 1e-5
    curved_samples: int = 4
    damping: float = 1e-10
    max_iterations: int = 300
    tolerance: float = 1e-8
    warm_start: bool = True
    overlap_tolerance: float = 1e-4

    def __post_init__(self) -> None:
        positive(self.margin, "margin")
        if not 0.0 < self.baumgarte <= 1.0:
            raise InputError(f"baumgarte must be in (0, 1], got {self.baumgarte}")
        positive(self.robot_friction, "robot_friction", allow_zero=True)
        for name in ("max_patch_points", "curved_samples", "max_iterations"):
            value = getattr(self, name)
            if not isinstance(value, int) or value < 1:
                raise InputError(f"{name} must be a positive integer, got {value!r}")
        positive(self.patch_tolerance, "patch_tolerance")
        positive(self.damping, "damping")
        positive(self.tolerance, "tolerance")
        positive(self.overlap_tolerance, "overlap_tolerance")


class ContactPoint(NamedTuple):
    """One contact point of the last step (world frame, SI units).

    ``force`` is what ``first`` exerts on ``second`` (N); ``normal`` points from ``first``
    to ``second``; ``gap`` is their signed distance (m, < 0 when they interpenetrate).
    """

    first: str
    second: str
    position: FloatArray
    normal: FloatArray
    force: FloatArray
    gap: float


@dataclass(frozen=True)
class _Pair:
    """A collision pair and what the step needs of it."""

    index: int  # in geom_model.collisionPairs
    joint1: int
    joint2: int
    friction: float
    link: int  # index of the robot link in the pair, −1 when none
    sign: float  # +1: the robot link is the second geometry, −1: the first
    obstacle: str | None  # the obstacle in the pair (switched on and off), if any
    names: tuple[str, str]


def _tangent_frame(n: np.ndarray) -> np.ndarray:
    """A rotation whose third column is the unit normal ``n`` (columns t₁, t₂, n)."""
    nx, ny, nz = float(n[0]), float(n[1]), float(n[2])
    t1 = (0.0, -nz, ny) if abs(nx) < 0.9 else (nz, 0.0, -nx)  # e_x × n, or e_y × n
    s = 1.0 / math.sqrt(t1[0] * t1[0] + t1[1] * t1[1] + t1[2] * t1[2])
    ax, ay, az = t1[0] * s, t1[1] * s, t1[2] * s
    bx, by, bz = ny * az - nz * ay, nz * ax - nx * az, nx * ay - ny * ax
    return np.array([[ax, bx, nx], [ay, by, ny], [az, bz, nz]])


class ContactDynamics:
    """The robot + box Pinocchio model, the world's coal geometry, and the contact step.

    Parameters
    ----------
    robot
        The robot; its collision geometry collides with the world.
    world
        Table, box, obstacles (all obstacles get geometry; absent ones are switched off).
    settings
        :class:`ContactSettings`.
    """

    def __init__(self, robot: RobotModel, world: World, settings: ContactSettings) -> None:
        self.settings = settings
        self.world = world
        model, geom = self._build_models(robot, world)
        self.model, self.geom_model = model, geom
        self.data = model.createData()
        self.nq_robot, self.nv_robot = robot.nq, robot.nv
        self.has_box = world.box is not None
        self._geom_id = {o.name: i for i, o in enumerate(geom.geometryObjects)}
        self.links = self._robot_links(robot)
        self._pairs = self._build_pairs(robot, world)
        self.geom_data = geom.createData()  # after the collision pairs exist
        self._configure_requests()
        self._present = {o.name: True for o in world.obstacles}
        self._scan: list[_Pair] = list(self._pairs)
        crs, prs = self.geom_data.collisionResults, self.geom_data.contactPatchResults
        self._results = [(crs[p.index], prs[p.index]) for p in self._pairs]
        self._settings_admm = pin.ADMMSolverSettings()
        self._settings_admm.solve_ncp = True
        self._settings_admm.max_iterations = settings.max_iterations
        for name in (
            "absolute_feasibility_tol",
            "relative_feasibility_tol",
            "absolute_complementarity_tol",
            "relative_complementarity_tol",
        ):
            setattr(self._settings_admm, name, settings.tolerance)
        self._solver = pin.ADMMConstraintSolver(12)
        self._result = pin.ADMMSolverResult()
        self._layout: tuple[tuple[int, int], ...] = ()
        self.clear()

    # ------------------------------------------------------------------ construction
    @staticmethod
    def _build_models(robot: RobotModel, world: World) -> tuple[pin.Model, pin.GeometryModel]:
        robot_geom = robot.collision_model or pin.GeometryModel()
        model, geom = pin.Model(robot.model), robot_geom.copy()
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

    def _robot_links(self, robot: RobotModel) -> tuple[str, ...]:
        names: list[str] = []
        for obj in robot.collision_model.geometryObjects if robot.collision_model else []:
            name = robot.model.frames[obj.parentFrame].name
            if name not in names:
                names.append(name)
        return tuple(names)

    def _friction(self, geom_index: int, n_robot: int) -> float:
        if geom_index < n_robot:
            return self.settings.robot_friction
        name = self.geom_model.geometryObjects[geom_index].name
        return next(o.friction for o in self.world.objects() if o.name == name)

    def _build_pairs(self, robot: RobotModel, world: World) -> list[_Pair]:
        gm = self.geom_model
        n_robot = len(robot.collision_model.geometryObjects) if robot.collision_model else 0
        fixed_base = robot.model.njoints < 2 or robot.model.joints[1].shortname() != (
            "JointModelFreeFlyer"
        )
        statics = [o.name for o in world.fixed_objects()]
        floor = world.floor
        resting = self._resting_on(floor, robot, n_robot) if floor and fixed_base else set()
        wanted: list[tuple[int, int]] = []
        for i in range(n_robot):
            static_robot = gm.geometryObjects[i].parentJoint == 0
            for name in statics:
                if static_robot or (floor is not None and name == floor.name and i in resting):
                    continue
                wanted.append((self._geom_id[name], i))
            if world.box is not None:
                wanted.append((self._geom_id[world.box.name], i))
        if world.box is not None:
            wanted += [(self._geom_id[name], self._geom_id[world.box.name]) for name in statics]
        obstacles = {o.name for o in world.obstacles}
        pairs = []
        for a, b in wanted:
            gm.addCollisionPair(pin.CollisionPair(a, b))
        for index, cp in enumerate(gm.collisionPairs):
            g1, g2 = gm.geometryObjects[cp.first], gm.geometryObjects[cp.second]
            link, sign = -1, 0.0
            for geom_index, s in ((cp.second, 1.0), (cp.first, -1.0)):
                if geom_index < n_robot:
                    frame = robot.model.frames[gm.geometryObjects[geom_index].parentFrame].name
                    link, sign = self.links.index(frame), s
            names = (
                self._object_name(cp.first, n_robot, robot),
                self._object_name(cp.second, n_robot, robot),
            )
            mu = math.sqrt(self._friction(cp.first, n_robot) * self._friction(cp.second, n_robot))
            obstacle = next((n for n in names if n in obstacles), None)
            pairs.append(
                _Pair(index, g1.parentJoint, g2.parentJoint, mu, link, sign, obstacle, names)
            )
        return pairs

    def _object_name(self, geom_index: int, n_robot: int, robot: RobotModel) -> str:
        obj = self.geom_model.geometryObjects[geom_index]
        if geom_index < n_robot:
            return robot.model.frames[obj.parentFrame].name
        return obj.name

    def _resting_on(self, floor: Floor, robot: RobotModel, n_robot: int) -> set[int]:
        """Robot geometries within the margin of the floor at the home posture."""
        data = robot.model.createData()
        geom_data = robot.collision_model.createData()
        pin.updateGeometryPlacements(robot.model, data, robot.collision_model, geom_data, robot.q0)
        ground, identity = floor.geometry(), coal.Transform3s()
        resting = set()
        for i in range(n_robot):
            obj, placement = robot.collision_model.geometryObjects[i], geom_data.oMg[i]
            request, result = coal.DistanceRequest(), coal.DistanceResult()
            tf = coal.Transform3s(placement.rotation, placement.translation)
            if coal.distance(obj.geometry, tf, ground, identity, request, result) < (
                self.settings.margin
            ):
                resting.add(i)
        return resting

    def _configure_requests(self) -> None:
        s = self.settings
        for request in self.geom_data.collisionRequests:
            request.enable_contact = True
            request.num_max_contacts = s.max_patch_points
            request.security_margin = s.margin
        for request in self.geom_data.contactPatchRequests:
            request.setPatchTolerance(s.patch_tolerance)
            request.setNumSamplesCurvedShapes(s.curved_samples)
            request.max_num_patch = 1

    # ------------------------------------------------------------------ obstacles
    def set_present(self, obstacle: str, present: bool) -> None:
        """Switch the collision pairs of an obstacle on or off."""
        if obstacle not in self._present:
            raise UnknownNameError("obstacle", obstacle, list(self._present))
        self._present[obstacle] = present
        for pair in self._pairs:
            if pair.obstacle == obstacle:
                if present:
                    self.geom_data.activateCollisionPair(pair.index)
                else:
                    self.geom_data.deactivateCollisionPair(pair.index)
        self._scan = [p for p in self._pairs if p.obstacle is None or self._present[p.obstacle]]
        self._results = [
            (self.geom_data.collisionResults[p.index], self.geom_data.contactPatchResults[p.index])
            for p in self._scan
        ]
        self._layout = ()  # the contact set changes

    def is_present(self, obstacle: str) -> bool:
        """Whether the obstacle's collision pairs are on."""
        return self._present[obstacle]

    def penetrations(
        self, q_full: FloatArray, only: str | None = None
    ) -> list[tuple[str, str, float]]:
        """Pairs interpenetrating deeper than the overlap tolerance at ``q_full``:
        ``(first, second, depth in m)``; ``only`` restricts to the pairs of one object."""
        pin.updateGeometryPlacements(self.model, self.data, self.geom_model, self.geom_data, q_full)
        pin.computeCollisions(self.geom_model, self.geom_data, False)
        out = []
        for pair, (cr, _) in zip(self._scan, self._results, strict=True):
            if only is not None and only not in pair.names:
                continue
            if cr.isCollision():
                depth = -min(c.penetration_depth for c in cr.getContacts())
                if depth > self.settings.overlap_tolerance:
                    out.append((pair.names[0], pair.names[1], depth))
        return out

    # ------------------------------------------------------------------ the step
    def clear(self) -> None:
        """Forget the contact set (no warm start next step)."""
        self._layout = ()
        self._impulses = np.zeros(0)
        self._points = np.zeros((0, 3))
        self._frames = np.zeros((0, 3, 3))
        self._gaps = np.zeros(0)
        self._point_pairs: list[_Pair] = []
        self.link_forces = np.zeros((len(self.links), 3))
        self.iterations = 0
        self.converged = True

    def solve(self, q: FloatArray, v_free: FloatArray, dt: float) -> FloatArray:
        """The velocity after contact impulses, ``v⁺ = v_free + M⁻¹ Jᵀ λ`` (see the module
        docstring), at the mid-step configuration ``q`` (full model). Updates the contact set,
        :attr:`link_forces` (world-frame force on each robot link, N) and solver stats."""
        m, d, gm, gd = self.model, self.data, self.geom_model, self.geom_data
        pin.updateGeometryPlacements(m, d, gm, gd, q)
        if not pin.computeCollisions(gm, gd, False):
            if self._point_pairs:
                self.clear()
            return v_free
        pin.computeContactPatches(gm, gd)
        layout, points, frames, gaps, pairs = self._detect()
        if not layout:
            if self._point_pairs:
                self.clear()
            return v_free
        if layout != self._layout:
            self._build_constraints(layout, pairs)
        self._place_constraints(points, frames, pairs)
        pin.crba(m, d, q, _WORLD)  # M(q) and the joint Jacobians, before the Cholesky
        for cm, cd in self._constraint_list:
            cm.calc(m, d, cd)
        chol, cms, cds = self._chol, self._cms, self._cds
        chol.compute(m, d, cms, cds, self.settings.damping)
        J = pin.getConstraintsJacobian(m, d, cms, cds)
        g = J @ v_free
        gaps = np.asarray(gaps)
        g[2::3] += np.where(gaps > 0.0, gaps, self.settings.baumgarte * gaps) / (0.5 * dt)
        result = self._result
        if self.settings.warm_start and layout == self._layout and self._impulses.size:
            result.setConstraintImpulseGuess(self._impulses)
        else:
            result.clearConstraintImpulseGuess()
        self.converged = bool(
            self._solver.solve(
                chol.getDelassusOperatorCholeskyExpression(),
                g,
                cms,
                cds,
                self._settings_admm,
                result,
            )
        )
        self.iterations = int(result.iterations)
        impulses = result.retrieveConstraintImpulses().copy()
        if not np.isfinite(impulses).all():
            raise SimulationError("the contact solver returned non-finite impulses")
        self._layout = layout
        self._impulses, self._points, self._frames, self._gaps = impulses, points, frames, gaps
        self._point_pairs = pairs
        forces = np.matmul(frames, impulses.reshape(-1, 3, 1))[:, :, 0] / dt
        self._forces = forces
        self.link_forces = self._link_selection @ forces
        return v_free + chol.getInverseMassMatrix() @ (J.T @ impulses)

    def _detect(
        self,
    ) -> tuple[tuple[tuple[int, int], ...], FloatArray, FloatArray, list[float], list[_Pair]]:
        """The patch points of every pair in contact: layout (pair index, point count),
        points (k, 3), frames (k, 3, 3), gaps (k,), and the pair of each point."""
        layout: list[tuple[int, int]] = []
        points: list[np.ndarray] = []
        frames: list[np.ndarray] = []
        gaps: list[float] = []
        pairs: list[_Pair] = []
        cap = self.settings.max_patch_points
        for pair, (cr, pr) in zip(self._scan, self._results, strict=True):
            if not cr.isCollision():
                continue
            if pr.numContactPatches():
                patch = pr.getContactPatch(0)
                size = patch.size()
                if size == 0:
                    continue
                picks = range(size) if size <= cap else _spread(size, cap)
                frame = _tangent_frame(patch.getNormal())
                gap = patch.penetration_depth
                new = [patch.getPoint(i) for i in picks]
                frames += [frame] * len(new)
                gaps += [gap] * len(new)
            else:  # no patch for this shape pair (e.g. a mesh): coal's contact points
                contacts = cr.getContacts()[:cap]
                new = [c.pos for c in contacts]
                frames += [_tangent_frame(c.normal) for c in contacts]
                gaps += [c.penetration_depth for c in contacts]
            points += new
            pairs += [pair] * len(new)
            layout.append((pair.index, len(new)))
        if not layout:
            return (), np.zeros((0, 3)), np.zeros((0, 3, 3)), [], []
        return tuple(layout), np.array(points), np.array(frames), gaps, pairs

    def _build_constraints(self, layout: tuple[tuple[int, int], ...], pairs: list[_Pair]) -> None:
        m = self.model
        cms, cds = pin.StdVec_ConstraintModel(), pin.StdVec_ConstraintData()
        for pair in pairs:
            point = pin.PointContactConstraintModel(
                m, pair.joint1, pin.SE3.Identity(), pair.joint2, pin.SE3.Identity()
            )
            point.setFriction(pair.friction)
            cms.append(pin.ConstraintModel(point))
        for cm in cms:
            cds.append(cm.createData())
        self._cms, self._cds = cms, cds
        self._points_models = [cm.extract() for cm in cms]
        self._constraint_list = list(zip(cms, cds, strict=True))
        self._chol = pin.ConstraintCholeskyDecomposition(m, self.data, cms, cds)
        selection = np.zeros((len(self.links), len(pairs)))
        for k, pair in enumerate(pairs):
            if pair.link >= 0:
                selection[pair.link, k] = pair.sign
        self._link_selection = selection
        self._layout = ()  # no warm start across a change of the contact set
        self._impulses = np.zeros(0)

    def _place_constraints(
        self, points: FloatArray, frames: FloatArray, pairs: list[_Pair]
    ) -> None:
        oMi = self.data.oMi
        for point_model, p, R, pair in zip(self._points_models, points, frames, pairs, strict=True):
            oMc = pin.SE3(R, p)
            point_model.joint1_placement = oMi[pair.joint1].actInv(oMc)
            point_model.joint2_placement = oMi[pair.joint2].actInv(oMc)

    # ------------------------------------------------------------------ read-out
    def contact_points(self) -> tuple[ContactPoint, ...]:
        """The contact points of the last step (speculative ones included, force 0)."""
        out = []
        forces = self._forces if self._point_pairs else np.zeros((0, 3))
        for pair, p, R, f, gap in zip(
            self._point_pairs, self._points, self._frames, forces, self._gaps, strict=True
        ):
            out.append(
                ContactPoint(
                    pair.names[0], pair.names[1], p.copy(), R[:, 2].copy(), f.copy(), float(gap)
                )
            )
        return tuple(out)


def _spread(size: int, count: int) -> list[int]:
    """``count`` indices spread evenly around a polygon of ``size`` vertices."""
    return sorted({round(i * size / count) % size for i in range(count)})

"""Frictional contacts between the robot, the free box and the world, solved by Pinocchio.

One velocity-level (impulse) step, on the robot + box model of
:class:`~cbopt.sim.collision.CollisionScene`:

1. coal finds every collision pair closer than the speculative ``margin`` and its contact
   patch (``computeCollisions`` + ``computeContactPatches``; a face-to-face contact gives a
   polygon, a ball a single point). Each patch point becomes one
   ``PointContactConstraintModel`` whose frame has its z axis on the patch normal ``n``
   (coal's normal points from the pair's first geometry to its second) and whose Coulomb
   cone has ``μ = √(μ₁ μ₂)``.
2. With the constraint Jacobian ``J`` (rows: two tangents then the normal of each point;
   the velocity of the second body relative to the first) and the Delassus operator
   ``G = J M⁻¹ Jᵀ`` from ``ConstraintCholeskyDecomposition`` (after ``crba``),
   ``ADMMConstraintSolver`` (``solve_ncp=True``: the nonlinear complementarity problem of
   true Coulomb friction with the De Saxcé correction) finds impulses ``λ`` in the friction
   cones ``K`` such that ``σ = G λ + g`` lies in the dual cone and ``σ ⟂ λ``, where
   ``g = J v_free + b``. The offset ``b`` acts on the normal rows only. The contacts are
   found at the step's midpoint ``q_m`` and the positions advance by ``(dt/2) v⁺`` from
   there, so ``b = gap / (dt/2)`` for a point still apart (a speculative contact: the
   bodies may close the gap this step but not cross it) and ``β·gap / (dt/2)``
   (``gap < 0``) to push a fraction β of a penetration out by the end of the step
   (Baumgarte). The solver itself adds no position correction.
3. ``v⁺ = v_free + M⁻¹ Jᵀ λ``; the contact force over the step is ``f = λ / dt``.
4. Soft fingers: at a ball contact (a sphere on anything: the uBot's hands) a torque about
   the normal, bounded by ``γ f_n`` (``torsional_friction``), opposes the relative spin
   (:mod:`cbopt.sim.torsion`), a projection alternated with step 2 ``torsion_passes``
   times (with ``torsion_warm_start``, started from the last step's torsional impulses).

Impulses are warm-started from the previous step while the set of contacts persists
(about 7× fewer ADMM iterations). A point contact of Coulomb friction alone transmits no
torque: a box pinched between two balls would pivot freely about the line through the
contacts. Step 4 gives ball contacts the torsional friction of a real, slightly flattened
ball (the soft-finger model); they still have no rolling friction. Every contact —
robot–table, robot–box, robot–obstacle, robot–floor, box–table, box–obstacle, box–floor —
goes through this machinery; none needs a fallback model.
"""

from __future__ import annotations

import copy
import math
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np
import pinocchio as pin

from cbopt.checks import FloatArray, flags, positive
from cbopt.errors import InputError, SimulationError, UnknownNameError
from cbopt.model import RobotModel
from cbopt.sim.collision import CollisionScene, Pair
from cbopt.sim.torsion import TorsionalFriction
from cbopt.world import World

_WORLD = pin.Convention.WORLD
_NONE = np.zeros(0)
_NONE.flags.writeable = False
_isfinite = math.isfinite


@dataclass(frozen=True)
class ContactSettings:
    """Contact model and solver settings (SI units).

    Attributes
    ----------
    margin
        Speculative contact distance (m): pairs closer than this enter the contact
        problem. It must exceed the largest approach speed × dt (5 mm covers 5 m/s at
        dt = 1 ms); the simulator widens it while bodies move faster (up to
        ``1.5 × Σ_j |v_j| R_j × dt``, see :mod:`cbopt.sim.collision`).
    skin
        Skin-list distance (m, > margin): pairs farther than this are not checked until
        the bodies may have moved ``skin − margin`` (see :mod:`cbopt.sim.collision`).
    baumgarte
        Fraction β of a penetration pushed out per step (0 < β ≤ 1).
    max_push_out
        Largest separating velocity (m/s) the push-out may ask for, so that a deep
        penetration (after a fast impact) is resolved over a few steps instead of
        launching a light body.
    robot_friction
        Coulomb μ of the robot's surfaces (combined with the other object's μ as √(μ₁μ₂)).
    max_patch_points
        Most points kept per contact patch (a face-to-face patch is a polygon).
    patch_tolerance
        coal's patch tolerance (m): support points within it belong to the patch.
    curved_samples
        Points sampled on the rim of a curved face (cylinder, capsule) in a patch.
    convex_meshes
        Collide a mesh link (example-robot-data robots) as its convex hull, as MuJoCo
        does: exact for convex parts, and GJK/EPA and contact patches are fast and well
        defined on hulls (``False`` keeps the triangle meshes: slower, cavities kept).
    damping
        Regularisation added to the Delassus diagonal (m/s per N·s).
    max_iterations, tolerance
        ADMM iteration cap and absolute feasibility / complementarity tolerance (the
        relative tolerance is the same value). Looser values (1e-6) let a resting box
        jitter by mm/s.
    warm_start
        Start ADMM from the previous impulses while the contact set persists.
    overlap_tolerance
        Largest interpenetration (m) accepted where an object starts or appears.
    torsional_friction
        Soft-finger coefficient γ (m) of ball contacts (a sphere geometry on anything):
        the torque about the contact normal is bounded by ``γ f_n`` (see
        :mod:`cbopt.sim.torsion`; 0 leaves them point contacts). For a circular patch of
        radius ``a`` under uniform pressure ``γ = (2/3) μ a``: the default, 8 mm, is a
        rubber-covered hand (μ = 0.8) flattened into a patch of 1.5 cm radius.
    torsion_passes
        How many times the torsion and Coulomb projections alternate (a staggered
        projection; 1: the Coulomb impulses do not see the torsional ones).
    torsion_warm_start
        While the contact set persists, start a step's torsion from the last step's
        torsional impulses: the first Coulomb projection sees them and they stand for the
        first pass, so the step makes ``torsion_passes − 1`` passes (at least one); off by
        default, it changes the trajectory (measurements in :mod:`cbopt.sim.torsion`: with
        two passes, a smaller median and 99th-percentile residual at the cost of one pass).
    sleep, sleep_speed, sleep_time
        Put the box to sleep once its speed (m/s, rad/s) has stayed below
        ``sleep_speed`` for ``sleep_time`` s with only fixed objects within its skin
        distance: its velocity is then held at zero and its contacts are not solved, until
        something comes within the skin (or the world or the state changes). A sleeping
        box is exactly at rest; a box that would creep with an acceleration below about
        ``sleep_speed / sleep_time`` is held instead.
    """

    margin: float = 5e-3
    skin: float = 0.03
    baumgarte: float = 0.2
    max_push_out: float = 0.2
    robot_friction: float = 0.8
    max_patch_points: int = 4
    patch_tolerance: float = 1e-5
    curved_samples: int = 4
    convex_meshes: bool = True
    damping: float = 1e-10
    max_iterations: int = 300
    tolerance: float = 1e-8
    warm_start: bool = True
    overlap_tolerance: float = 1e-4
    torsional_friction: float = 8e-3
    torsion_passes: int = 2
    torsion_warm_start: bool = False
    sleep: bool = True
    sleep_speed: float = 1e-4
    sleep_time: float = 0.2

    def __post_init__(self) -> None:
        positive(self.margin, "margin")
        if not positive(self.skin, "skin") > self.margin:
            raise InputError(f"skin ({self.skin} m) must exceed margin ({self.margin} m)")
        if not 0.0 < self.baumgarte <= 1.0:
            raise InputError(f"baumgarte must be in (0, 1], got {self.baumgarte}")
        positive(self.robot_friction, "robot_friction", allow_zero=True)
        positive(self.max_push_out, "max_push_out")
        for name in ("max_patch_points", "curved_samples", "max_iterations", "torsion_passes"):
            value = getattr(self, name)
            if not isinstance(value, int) or value < 1:
                raise InputError(f"{name} must be a positive integer, got {value!r}")
        positive(self.patch_tolerance, "patch_tolerance")
        positive(self.damping, "damping")
        positive(self.tolerance, "tolerance")
        positive(self.overlap_tolerance, "overlap_tolerance")
        positive(self.torsional_friction, "torsional_friction", allow_zero=True)
        flags(self, ("warm_start", "torsion_warm_start", "sleep", "convex_meshes"))
        positive(self.sleep_speed, "sleep_speed")
        positive(self.sleep_time, "sleep_time")


def _frozen(array: np.ndarray) -> np.ndarray:
    array.flags.writeable = False
    return array


class ContactPoint(NamedTuple):
    """One contact point of the last step (world frame, SI units).

    ``position`` is where they touch (m); ``force`` is what ``first`` exerts on ``second``
    (N); ``normal`` points from ``first``
    to ``second``; ``gap`` is their signed distance (m, < 0 when they interpenetrate);
    ``torque`` is the soft-finger torque ``first`` exerts on ``second`` about ``normal``
    (N·m, 0 except at a ball contact, see :mod:`cbopt.sim.torsion`).
    """

    first: str
    second: str
    position: FloatArray
    normal: FloatArray
    force: FloatArray
    gap: float
    torque: float = 0.0


class ContactDynamics:
    """The contact step of a simulation (see the module docstring).

    Parameters
    ----------
    robot, world
        What is simulated (the model is built by
        :class:`~cbopt.sim.collision.CollisionScene`).
    settings
        :class:`ContactSettings`.
    """

    _layout: tuple[int, ...]
    _bound_of: FloatArray | None

    def __init__(self, robot: RobotModel, world: World, settings: ContactSettings) -> None:
        self.settings = settings
        self.scene = CollisionScene(
            robot, world, margin=settings.margin, skin=settings.skin,
            max_patch_points=settings.max_patch_points,
            patch_tolerance=settings.patch_tolerance, curved_samples=settings.curved_samples,
            robot_friction=settings.robot_friction, convex_meshes=settings.convex_meshes,
        )  # fmt: skip
        self.model, self.data, self.links = self.scene.model, self.scene.data, self.scene.links
        self._obstacles = {o.name for o in world.obstacles}
        admm = pin.ADMMSolverSettings()
        admm.solve_ncp = True
        admm.max_iterations = settings.max_iterations
        admm.absolute_feasibility_tol = admm.relative_feasibility_tol = settings.tolerance
        admm.absolute_complementarity_tol = admm.relative_complementarity_tol = settings.tolerance
        self._admm = admm
        gamma = settings.torsional_friction
        self._torsion = TorsionalFriction(gamma) if gamma > 0.0 else None
        self._solver = pin.ADMMConstraintSolver(12)
        self._result = pin.ADMMSolverResult()
        # flat indices of M⁻¹'s strict lower triangle and of their mirror entries
        nv = self.model.nv
        rows, cols = np.tril_indices(nv, -1)
        self._lower, self._upper = rows * nv + cols, cols * nv + rows
        nv_robot = robot.nv
        self._box_dofs = slice(nv_robot, nv_robot + 6) if world.box is not None else None
        self._sleep_speed2 = settings.sleep_speed**2
        self.clear()

    def copy(self) -> ContactDynamics:
        """A contact step of the same model, pairs and settings (shared, built once) with
        its own scene data, solver workspace and contact set (empty: a cold start)."""
        twin = copy.copy(self)
        twin.scene = self.scene.copy()
        twin.data = twin.scene.data
        twin._solver, twin._result = pin.ADMMConstraintSolver(12), pin.ADMMSolverResult()
        gamma = self.settings.torsional_friction
        twin._torsion = TorsionalFriction(gamma) if gamma > 0.0 else None
        twin.clear()
        return twin

    # ------------------------------------------------------------------ obstacles
    def set_present(self, obstacle: str, present: bool) -> None:
        """Switch the collision pairs of an obstacle on or off."""
        if obstacle not in self._obstacles:
            raise UnknownNameError("obstacle", obstacle, sorted(self._obstacles))
        self.scene.set_present(obstacle, present)
        self._layout = ()

    def is_present(self, obstacle: str) -> bool:
        """Whether the obstacle's collision pairs are on."""
        return self.scene.is_present(obstacle)

    def penetrations(self, q: FloatArray, only: str | None = None) -> list[tuple[str, str, float]]:
        """Pairs interpenetrating deeper than the overlap tolerance at ``q`` (full model):
        ``(first, second, depth in m)``; ``only`` restricts to the pairs of one object."""
        tolerance = self.settings.overlap_tolerance
        return [p for p in self.scene.penetrations(q, only) if p[2] > tolerance]

    # ------------------------------------------------------------------ the step
    @property
    def box_asleep(self) -> bool:
        """Whether the box sleeps (see :class:`ContactSettings`)."""
        return self.scene.box_asleep

    def clear(self) -> None:
        """Forget the contact set (no warm start next step), wake the box and re-check
        every pair (after a jump of the state)."""
        self._no_contacts()
        self._bound, self._bound_of = 0.0, None
        self._still = 0
        self._sleeping: tuple[ContactPoint, ...] = ()
        self.scene.invalidate()

    def _no_contacts(self) -> None:
        self._layout = ()
        self._impulses = np.zeros(0)
        self._pairs: list[Pair] = []
        self._points = np.zeros((0, 3))
        self._frames = np.zeros((0, 3, 3))
        self._gaps: list[float] = []
        self._torques = np.zeros(0)
        self._twist = _NONE  # the torsional impulses of the last step's ball contacts
        self.link_forces = _frozen(np.zeros((len(self.links), 3)))
        self.iterations = 0
        self.converged = True

    def solve(
        self, q: FloatArray, v: FloatArray, v_free: FloatArray, dt: float, aba_data: pin.Data
    ) -> FloatArray:
        """The velocity after contact impulses ``v⁺ = v_free + M⁻¹ Jᵀ λ`` at the mid-step
        configuration ``q`` (full model), reached from the step's start at velocity ``v``;
        ``aba_data`` holds the last ABA at ``q`` (for ``M⁻¹``). Updates the contact set,
        :attr:`link_forces` (world-frame force on each robot link, N) and solver stats."""
        scene = self.scene
        # the first half step moved the bodies at v: the bound of the last step's v⁺
        # unless the state jumped since (which refreshes the skin list anyway)
        bound = self._bound if v is self._bound_of else scene.speed_bound(v)
        scene.adapt(bound, dt)
        scene.moved(0.5 * dt * bound)
        pairs, points, frames, gaps = scene.detect(q)
        if pairs:
            v_next = self._impulse_step(q, v_free, dt, aba_data, pairs, points, frames, gaps)
        else:
            if self._pairs:
                self._no_contacts()
            v_next = v_free
        box = self._box_dofs
        if box is not None:
            if scene.box_asleep:
                v_next[box] = 0.0  # v_next is a new array
            else:
                self._sleeping = ()
                if self.settings.sleep:
                    self._maybe_sleep(v_next, dt)
        self._bound, self._bound_of = scene.speed_bound(v_next), v_next
        scene.moved(0.5 * dt * self._bound)
        return v_next

    def _maybe_sleep(self, v_next: FloatArray, dt: float) -> None:
        """Count the steps the box has been still; put it to sleep after ``sleep_time``."""
        box_v = v_next[self._box_dofs]
        if float(box_v @ box_v) >= self._sleep_speed2:
            self._still = 0
            return
        self._still += 1
        if self._still * dt >= self.settings.sleep_time and self.scene.box_can_sleep():
            box = self.scene._box
            self._sleeping = tuple(
                c
                for c, pair in zip(self.contact_points(), self._pairs, strict=True)
                if box in (pair.first, pair.second)
            )
            self.scene.set_box_asleep(True)
            v_next[self._box_dofs] = 0.0

    def _impulse_step(self, q, v_free, dt, aba_data, pairs, points, frames, gaps) -> FloatArray:
        m, d = self.model, self.data
        layout = tuple([p.index for p in pairs])
        same = layout == self._layout  # the contact set persists
        warm = self.settings.warm_start and same
        if not same:
            self._build_constraints(pairs, dt)
        self._place_constraints(points, frames)
        pin.crba(m, d, q, _WORLD)  # M(q) and the joint Jacobians, before the Cholesky
        for cm, cd in self._constraint_list:
            cm.calc(m, d, cd)
        chol, cms, cds = self._chol, self._cms, self._cds
        chol.compute(m, d, cms, cds, self.settings.damping)
        J = pin.getConstraintsJacobian(m, d, cms, cds)
        g = J @ v_free
        scale, beta, cap = 2.0 / dt, self.settings.baumgarte, -self.settings.max_push_out
        g[2::3] += [gap * scale if gap > 0.0 else max(beta * gap * scale, cap) for gap in gaps]
        self.iterations, self.converged = 0, True
        # M(q)⁻¹ from the last ABA (its upper triangle), contiguous for the flat view
        minv = np.ascontiguousarray(pin.computeMinverse(m, aba_data))
        flat = minv.reshape(-1)  # a view: minv is contiguous
        flat[self._lower] = flat[self._upper]
        guess = self._impulses if warm else None
        torques = np.zeros(len(pairs))
        if self._balls.size:
            twist = self._twist if same and self.settings.torsion_warm_start else None
            impulses, v_next, x = self._soft_fingers(J, g, minv, v_free, guess, twist,
                                                     frames[:, :, 2])  # fmt: skip
            torques[self._balls] = x / dt
        else:
            impulses = self._coulomb(g, guess)
            v_next = v_free + minv @ (J.T @ impulses)
            x = _NONE
        # the step's contact record, once it has succeeded (a failed step leaves the last)
        self._pairs, self._points, self._frames, self._gaps = pairs, points, frames, gaps
        self._layout, self._impulses, self._twist, self._torques = layout, impulses, x, torques
        world = np.matmul(frames, impulses.reshape(-1, 3, 1)).reshape(-1, 3)
        self.link_forces = _frozen(self._link_selection @ world)  # N: impulses / dt
        return v_next

    def _coulomb(self, g: FloatArray, guess: FloatArray | None) -> FloatArray:
        """Step 2: the Coulomb impulses ``λ`` for the free contact velocity ``g``."""
        result = self._result
        if guess is None:
            result.clearConstraintImpulseGuess()
        else:
            result.setConstraintImpulseGuess(guess)
        converged = self._solver.solve(self._delassus, g, self._cms, self._cds, self._admm, result)
        self.converged = self.converged and converged
        self.iterations += result.iterations
        impulses = result.retrieveConstraintImpulses()  # a new array
        if not _isfinite(sum(impulses.tolist())):
            raise SimulationError("the contact solver returned non-finite impulses")
        return impulses

    def _soft_fingers(
        self, J, g, minv, v_free, guess, twist, normals
    ) -> tuple[FloatArray, FloatArray, FloatArray]:
        """Steps 2 and 4 (module docstring) at a step with ball contacts: the Coulomb
        impulses ``λ`` (from ``guess``, or cold) alternated with the torsional impulses
        ``x`` ``torsion_passes`` times (one fewer, at least one, when the last step's
        ``twist`` is given: ``torsion_warm_start``) — each Coulomb step sees the last
        ``x`` (none at first, or ``twist``), each torsion step is bounded by the last
        normal impulses and sees the last ``v_coulomb = v_free + M⁻¹ Jᵀ λ``. Returns
        ``λ``, ``v⁺ = v_coulomb + M⁻¹ Tᵀ x`` and ``x``. ``normals`` are the step's contact
        normals (world frame)."""
        balls, torsion = self._balls, self._torsion
        if torsion is None:  # _build_constraints keeps no ball contacts without it
            raise SimulationError("soft-finger contacts need torsional_friction > 0")
        T = torsion.rows(self.model, self.data, self._ball_joints, normals[balls])
        MT = minv @ T.T
        G, JMT = torsion.scaled(T @ MT), J @ MT
        impulses, x = guess, twist
        passes = self.settings.torsion_passes
        if twist is not None:  # the last step's torsion stands for the first pass
            passes = max(1, passes - 1)
        for _ in range(passes):
            impulses = self._coulomb(g if x is None else g + JMT @ x, impulses)
            v_coulomb = v_free + minv @ (J.T @ impulses)
            x = torsion.solve(G, T @ v_coulomb, impulses[self._ball_normals])
        assert x is not None  # torsion_passes ≥ 1
        return impulses, v_coulomb + MT @ x, x

    def _build_constraints(self, pairs: list[Pair], dt: float) -> None:
        m = self.model
        cms, cds = pin.StdVec_ConstraintModel(), pin.StdVec_ConstraintData()
        identity = pin.SE3.Identity()
        for pair in pairs:
            point = pin.PointContactConstraintModel(m, pair.joint1, identity, pair.joint2,
                                                    identity)  # fmt: skip
            point.setFriction(pair.friction)
            cms.append(pin.ConstraintModel(point))
        for cm in cms:
            cds.append(cm.createData())
        self._cms, self._cds = cms, cds
        self._point_models = [cm.extract() for cm in cms]
        self._constraint_list = list(zip(cms, cds, strict=True))
        self._chol = pin.ConstraintCholeskyDecomposition(m, self.data, cms, cds)
        self._delassus = self._chol.getDelassusOperatorCholeskyExpression()  # G, as computed
        selection = np.zeros((len(self.links), len(pairs)))
        for k, pair in enumerate(pairs):
            if pair.link >= 0:
                selection[pair.link, k] = pair.sign / dt  # impulse (N·s) → force (N)
        self._link_selection = selection
        self._dt = dt
        torsion = self._torsion is not None
        self._balls = np.array([k for k, p in enumerate(pairs) if torsion and p.ball], dtype=int)
        self._ball_joints = [(pairs[k].joint1, pairs[k].joint2) for k in self._balls]
        self._ball_normals = 3 * self._balls + 2  # the rows of their normal impulses
        # per point: its constraint, a reusable contact frame, and where its joints'
        # placements sit in the step's list (-1: the world)
        joints = sorted({j for pair in pairs for j in (pair.joint1, pair.joint2) if j})
        slot = {j: i for i, j in enumerate(joints)}
        self._placed_joints = joints
        self._placed = [
            (point, pin.SE3.Identity(), slot.get(pair.joint1, -1), slot.get(pair.joint2, -1))
            for point, pair in zip(self._point_models, pairs, strict=True)
        ]

    def _place_constraints(self, points: FloatArray, frames: FloatArray) -> None:
        """Put each constraint's frame at its contact point, in both joints' frames
        (``oMj⁻¹ oMc``; the contact frame ``oMc`` itself for the world)."""
        oMi = self.data.oMi
        oMj = [oMi[j] for j in self._placed_joints]
        for (point, oMc, a, b), p, R in zip(self._placed, points, frames, strict=True):
            oMc.rotation = R
            oMc.translation = p
            point.joint1_placement = oMj[a].actInv(oMc) if a >= 0 else oMc
            point.joint2_placement = oMj[b].actInv(oMc) if b >= 0 else oMc

    # ------------------------------------------------------------------ read-out
    def contact_points(self) -> tuple[ContactPoint, ...]:
        """The contact points of the last step (speculative ones included, force 0), and
        those of a sleeping box as they were when it fell asleep."""
        if not self._pairs:
            return self._sleeping
        world = np.matmul(self._frames, self._impulses.reshape(-1, 3, 1)).reshape(-1, 3)
        forces = world / self._dt
        return (
            tuple(
                ContactPoint(
                    pair.names[0],
                    pair.names[1],
                    np.array(p),
                    R[:, 2].copy(),
                    f,
                    float(gap),
                    float(torque),
                )
                for pair, p, R, f, gap, torque in zip(
                    self._pairs,
                    self._points,
                    self._frames,
                    forces,
                    self._gaps,
                    self._torques,
                    strict=True,
                )
            )
            + self._sleeping
        )

"""The simulator: Pinocchio forward dynamics of the robot and the free box, with contacts.

One step of length ``h = dt`` is Moreau's midpoint time-stepping scheme (Moreau 1988;
Jean 1999) with the Coriolis terms evaluated at a predicted mid-step velocity:

    q_m    = q ⊕ (h/2) v                        half a step at the old velocity
    a₁     = ABA(q_m, v, τ)                      Featherstone: M a + C(q, v) v + g = τ
    v_free = v + h · ABA(q_m, v + (h/2) a₁, τ)
    v⁺     = v_free + M(q_m)⁻¹ J(q_m)ᵀ λ         contact impulses at q_m (:mod:`.contacts`)
    q⁺     = q_m ⊕ (h/2) v⁺                      pinocchio.integrate (Lie group for the box)

Without contacts this is second order and, like Störmer–Verlet (which it is when M is
constant), keeps the energy error of a free swing bounded; with contacts it is the
standard velocity-level (impulse) scheme: contacts are found at ``q_m``, and a gap must
not close by more than ``(h/2) v_n⁺`` by the end of the step.

The state is ``t, q, v`` of the robot (shapes ``(nq,)``, ``(nv,)``), plus the box pose and
velocity. Torques beyond a joint's effort limit are saturated by the actuator model and
reported (``SimTrajectory.saturated`` and ``"saturation"`` events), never silently. Joint
position limits are not enforced (no joint stops are simulated); a joint that passes one
is reported by a ``"joint_limit"`` event (and ``"joint_limit_end"`` when it is back).
"""

from __future__ import annotations

import contextlib
import copy
import math
from collections.abc import Callable, Iterator, Mapping
from dataclasses import dataclass
from typing import Any, NamedTuple

import numpy as np
import pinocchio as pin
from numpy.typing import ArrayLike
from tqdm.auto import tqdm

from cbopt import sizes
from cbopt.checks import FloatArray, as_array, instance_of, positive, seed_of
from cbopt.errors import InputError, ModelError, SimulationError, UnknownNameError
from cbopt.fields import documented
from cbopt.model import RobotModel
from cbopt.sim.actuators import EffortSaturation
from cbopt.sim.contacts import ContactDynamics, ContactPoint, ContactSettings
from cbopt.sim.passive import JointDamping, JointFriction
from cbopt.sim.recording import Recorder, SimTrajectory
from cbopt.trajectory import Event
from cbopt.world import Obstacle, World, as_pose

_WORLD = pin.Convention.WORLD
#: A coordinate or velocity beyond this (10⁶ m, rad, m/s or rad/s) is a diverged
#: simulation, not motion.
_DIVERGED = 1e6


@dataclass(frozen=True)
class SensorNoise:
    """Zero-mean Gaussian noise on the joint sensors: standard deviations ``q_std`` of ``q``
    (rad or m, added in the tangent space so unit-norm coordinates stay unit) and
    ``v_std`` of ``v`` (rad/s or m/s)."""

    q_std: float = 0.0
    v_std: float = 0.0

    def __post_init__(self) -> None:
        positive(self.q_std, "q_std", allow_zero=True)
        positive(self.v_std, "v_std", allow_zero=True)


class LinkForces(Mapping[str, FloatArray]):
    """A read-only map link name → world-frame contact force ``(3,)`` N (a view of one
    step's forces; the simulator never changes them afterwards)."""

    __slots__ = ("_forces", "_index")

    def __init__(self, index: Mapping[str, int], forces: FloatArray) -> None:
        self._index, self._forces = index, forces

    def __getitem__(self, link: str) -> FloatArray:
        try:
            return self._forces[self._index[link]]
        except KeyError:
            raise UnknownNameError("robot link with collision geometry", link,
                                   list(self._index)) from None  # fmt: skip

    def __contains__(self, link: object) -> bool:
        return link in self._index

    def get(self, link: str, default: Any = None) -> Any:
        """The force on ``link``, or ``default`` for a link without collision geometry."""
        i = self._index.get(link)
        return default if i is None else self._forces[i]

    def __iter__(self) -> Iterator[str]:
        return iter(self._index)

    def __len__(self) -> int:
        return len(self._index)

    def __repr__(self) -> str:
        return f"LinkForces({ {k: self[k].round(3).tolist() for k in self} })"


class Sensors(NamedTuple):
    """What a controller reads at time ``t`` (a frozen record; arrays are copies).

    Attributes
    ----------
    t
        Simulated time, s.
    q, v
        Joint positions ``(nq,)`` and velocities ``(nv,)`` (with the sensor noise).
    contact_forces
        Robot link name → world-frame force ``(3,)`` N that the environment exerted on
        that link during the last step (zeros when free). Every link with collision
        geometry is listed (for the uBot: ``left_hand``, ``right_hand``, the arm links …).
    box_pose
        Pose of the box centre (``pinocchio.SE3``), ``None`` without a box.
    box_velocity
        Box ``[linear; angular]`` velocity in the world frame ``(6,)``, or ``None``.
    """

    t: float
    q: FloatArray
    v: FloatArray
    contact_forces: Mapping[str, FloatArray]
    box_pose: pin.SE3 | None
    box_velocity: FloatArray | None


#: A controller: ``(t, sensors) -> τ`` with τ of shape ``(nv,)``. It may also have a
#: ``pop_events() -> list[Event]`` method; :meth:`Simulator.run` then logs its events.
Controller = Callable[[float, Sensors], ArrayLike]


@documented
class SimSnapshot(NamedTuple):
    """A saved :class:`Simulator` state (:meth:`Simulator.snapshot`); arrays are copies:
    the step count ``k``, ``q``, ``v``, the velocity before the last step ``v_before``,
    the torques ``tau`` applied, which obstacles are ``present``, the ``pending`` scheduled
    changes ``(t, name, present)`` and the random generator's ``rng_state``."""

    k: int
    q: FloatArray
    v: FloatArray
    v_before: FloatArray
    tau: FloatArray
    present: Mapping[str, bool]
    pending: tuple[tuple[float, str, bool], ...]
    rng_state: Mapping[str, Any]
    link_forces: FloatArray
    """The contact forces the sensors read (the last step's), ``(n_links, 3)`` N."""


_MASSLESS = 1e-12  # kg·m², kg: a diagonal entry of M(q) this small is no inertia at all


def _check_inertial(robot: RobotModel) -> None:
    """Every joint must move some inertia: a joint whose diagonal entry of ``M(q₀)`` (the
    inertia about its axis of every body it carries, plus its armature) vanishes makes
    ``M`` singular, and the forward dynamics undefined — example-robot-data's Bravo 7
    gripper fingers and Romeo's fingers are massless bodies, and the first step was NaN."""
    diagonal = np.diag(robot.mass_matrix(robot.q0))
    dead = [joint for joint in robot.joint_names
            if diagonal[robot.v_indices(joint)].min() <= _MASSLESS]  # fmt: skip
    if dead:
        raise ModelError(
            f"{robot.name}: {', '.join(dead)} move(s) no mass or inertia (their diagonal of "
            "M(q) is 0), so the forward dynamics are undefined: give those links an "
            "inertia in the model, or the joints an armature (rotor inertia: "
            "robot.model.armature[robot.v_indices(joint)] = 1e-4, say)"
        )


class Simulator:
    """Rigid-body simulation of a robot in a :class:`~cbopt.world.World`.

    Parameters
    ----------
    model
        The robot (its collision geometry touches the world).
    world
        Table, box, obstacles, floor; defaults to an empty world with a floor.
    dt
        Time step, s (> 0).
    seed
        Seed of the sensor-noise generator (``numpy.random.default_rng``).
    q0, v0
        Initial robot state; defaults to ``model.q0`` and rest. ``q0`` must lie within the
        joints' position limits (:class:`~cbopt.errors.LimitError` otherwise: the joints
        are not stopped at their limits, a start beyond one is no state to simulate).
    contact
        :class:`~cbopt.sim.contacts.ContactSettings`.
    noise
        :class:`SensorNoise` (none by default).
    effort_limits
        Saturate torques at the model's effort limits (joints whose limit is 0 or
        infinite are not limited).
    joint_dynamics
        Apply the model's passive joint forces, a URDF's ``<dynamics damping friction>``:
        viscous damping ``model.damping`` (implicit) and dry friction ``model.friction``
        (:mod:`cbopt.sim.passive`).

    Raises :class:`~cbopt.errors.InputError` if an object starts inside another (robot
    link, box, table, obstacle present at t = 0, floor).
    """

    def __init__(
        self,
        model: RobotModel,
        world: World | None = None,
        dt: float = 1e-3,
        *,
        seed: int | None = None,
        q0: ArrayLike | None = None,
        v0: ArrayLike | None = None,
        contact: ContactSettings | None = None,
        noise: SensorNoise | None = None,
        effort_limits: bool = True,
        joint_dynamics: bool = True,
    ) -> None:
        instance_of(model, RobotModel, "model")
        self.robot = model
        self.world = World() if world is None else world
        instance_of(self.world, World, "world")
        self.dt = positive(dt, "dt")
        self.contact_settings = ContactSettings() if contact is None else contact
        instance_of(self.contact_settings, ContactSettings, "contact")
        self.noise = SensorNoise() if noise is None else noise
        instance_of(self.noise, SensorNoise, "noise")
        self._seed = seed_of(seed)
        instance_of(effort_limits, bool, "effort_limits")
        self._effort_limits = effort_limits
        self._saturation = EffortSaturation(model, "actuators", enabled=effort_limits)
        instance_of(joint_dynamics, bool, "joint_dynamics")
        self._joint_dynamics = joint_dynamics
        self._lower, self._upper = model.lower, model.upper
        _check_inertial(model)
        self._build(self.world)
        self.reset(q0, v0)

    def copy(self) -> Simulator:
        """An independent simulator of the same robot, world and settings, in this one's
        state (as :meth:`restore` of a :meth:`snapshot` leaves it: the contact solver
        starts cold), with an empty event log. The combined Pinocchio model, the collision
        geometry and pairs are shared (they are built once and never changed by a
        simulation), so a copy skips their construction; data, solver workspaces and
        state are its own. For many short runs from one situation (a transition table, a
        sweep's cells) on one process."""
        twin = copy.copy(self)
        twin._saturation = EffortSaturation(self.robot, "actuators", enabled=self._effort_limits)
        twin._build(self.world, self._dyn.copy())
        twin.events = []
        twin._rng = np.random.default_rng(self._seed)
        twin.__dict__.pop("last_run", None)  # runs are not copied
        twin.restore(self.snapshot())
        return twin

    def _build(self, world: World, dynamics: ContactDynamics | None = None) -> None:
        self.world = world
        if dynamics is None:
            dynamics = ContactDynamics(self.robot, world, self.contact_settings)
        self._dyn = dynamics
        self._model = self._dyn.model
        self._data = self._model.createData()
        self._nq, self._nv = self.robot.nq, self.robot.nv
        self._obstacle_names = tuple(o.name for o in world.obstacles)
        self._has_box = world.box is not None
        self._tau_full = np.zeros(self._model.nv)
        nv, on = self._model.nv, self._joint_dynamics
        self._damping = JointDamping(self.robot, nv, enabled=on)
        self._friction = JointFriction(self.robot, nv, enabled=on)
        self._link_index = {name: i for i, name in enumerate(self._dyn.links)}

    # ------------------------------------------------------------------ state
    def reset(self, q0: ArrayLike | None = None, v0: ArrayLike | None = None) -> None:
        """Back to t = 0: robot at ``q0``/``v0`` (default home posture, rest), the box at
        its initial pose, obstacles as scheduled, the noise generator reseeded, the event
        log emptied."""
        self._k = 0
        self.events: list[Event] = []
        self._rng = np.random.default_rng(self._seed)
        self._pending = sorted(
            [(o.appear_at, o.name, True) for o in self.world.obstacles if o.appear_at is not None]
            + [
                (o.remove_at, o.name, False)
                for o in self.world.obstacles
                if o.remove_at is not None
            ],
            key=lambda e: (e[0], e[1]),
        )
        for obstacle in self.world.obstacles:
            self._dyn.set_present(obstacle.name, obstacle.present_at(0.0))
        q = self.robot.check_limits(self.robot.q0 if q0 is None else q0, "q0")
        v = np.zeros(self._nv) if v0 is None else self.robot.check_v(v0, "v0")
        box = self.world.box
        self._q = np.concatenate([q, pin.SE3ToXYZQUAT(box.pose)]) if box else q.copy()
        self._v = np.concatenate([v, np.zeros(6)]) if box else v.copy()
        self._v_before = self._v
        self._box_cache: tuple[pin.SE3, FloatArray] | None = None
        self._converged = True
        self._outside = np.zeros(self._nq, dtype=bool)
        self._outside_any = False
        self._tau = np.zeros(self._nv)
        self._saturation.reset()
        self._dyn.clear()
        self._check_overlaps(InputError, "starts")
        self._apply_schedule()

    def set_state(
        self,
        q: ArrayLike,
        v: ArrayLike | None = None,
        *,
        box_pose: pin.SE3 | ArrayLike | None = None,
        box_velocity: ArrayLike | None = None,
    ) -> None:
        """Place the robot (and the box) in a new state at the current time."""
        q = self.robot.check_limits(q)
        v = np.zeros(self._nv) if v is None else self.robot.check_v(v)
        qf, vf = self._q.copy(), self._v.copy()
        qf[: self._nq], vf[: self._nv] = q, v
        if box_pose is not None or box_velocity is not None:
            if self.world.box is None:
                raise InputError("this world has no box")
            if box_pose is not None:
                qf[self._nq :] = pin.SE3ToXYZQUAT(as_pose(box_pose, "box_pose"))
            if box_velocity is not None:
                vel = as_array(box_velocity, "box_velocity", (6,))
                R = pin.XYZQUATToSE3(qf[self._nq :]).rotation
                vf[self._nv :] = np.concatenate([R.T @ vel[:3], R.T @ vel[3:]])
        old = self._q, self._v
        self._q, self._v, self._box_cache = qf, vf, None
        try:
            self._check_overlaps(InputError, "is placed")
        except InputError:
            self._q, self._v = old
            self._box_cache = None
            raise
        self._dyn.clear()

    def snapshot(self) -> SimSnapshot:
        """The whole simulation state — time, robot and box, obstacle presence and
        schedule, noise generator, the contact forces the sensors read — to come back to
        with :meth:`restore` (e.g. to try several actions from one situation). The event
        log is not part of it."""
        return SimSnapshot(
            k=self._k,
            q=self._q.copy(),
            v=self._v.copy(),
            v_before=self._v_before.copy(),
            tau=self._tau.copy(),
            present={name: self._dyn.is_present(name) for name in self._obstacle_names},
            pending=tuple(self._pending),
            rng_state=self._rng.bit_generator.state,
            link_forces=self._dyn.link_forces.copy(),
        )

    def restore(self, snapshot: SimSnapshot) -> None:
        """Go back to a :meth:`snapshot` of this simulator. The contact solver restarts
        cold (no warm start), so the continuation matches the original run to the
        solver's tolerance rather than bit for bit; the sensors read the snapshot's contact
        forces until the next step."""
        if not isinstance(snapshot, SimSnapshot) or snapshot.q.shape != self._q.shape:
            raise InputError("restore() takes a snapshot() of this simulator")
        self._k = snapshot.k
        self._q, self._v = snapshot.q.copy(), snapshot.v.copy()
        self._v_before, self._tau = snapshot.v_before.copy(), snapshot.tau.copy()
        for name, present in snapshot.present.items():
            self._dyn.set_present(name, present)
        self._pending = list(snapshot.pending)
        self._rng.bit_generator.state = snapshot.rng_state
        self._box_cache = None
        self._converged = True
        robot_q = self._q[: self._nq]
        self._outside = (robot_q < self._lower) | (robot_q > self._upper)
        self._outside_any = bool(self._outside.any())
        self._saturation.reset()
        self._dyn.clear()
        forces = snapshot.link_forces.copy()
        forces.flags.writeable = False
        self._dyn.link_forces = forces

    @property
    def t(self) -> float:
        """Simulated time, s."""
        return self._k * self.dt

    @property
    def q(self) -> FloatArray:
        """Robot joint positions ``(nq,)`` (a copy)."""
        return self._q[: self._nq].copy()

    @property
    def v(self) -> FloatArray:
        """Robot joint velocities ``(nv,)`` (a copy)."""
        return self._v[: self._nv].copy()

    @property
    def a(self) -> FloatArray:
        """Mean robot joint acceleration over the last step ``(nv,)``."""
        return (self._v[: self._nv] - self._v_before[: self._nv]) / self.dt

    def _box_state(self) -> tuple[pin.SE3, FloatArray]:
        """The box pose and world-frame velocity of the current state (computed once)."""
        if self._box_cache is None:
            pose = pin.XYZQUATToSE3(self._q[self._nq :])
            local = self._v[self._nv :].reshape(2, 3)
            velocity = (local @ pose.rotation.T).reshape(6)  # [R v_lin; R ω]
            velocity.flags.writeable = False
            self._box_cache = (pose, velocity)
        return self._box_cache

    @property
    def box_pose(self) -> pin.SE3 | None:
        """Pose of the box centre, or ``None`` without a box."""
        return None if self.world.box is None else pin.SE3(self._box_state()[0])

    @property
    def box_velocity(self) -> FloatArray | None:
        """Box ``[linear; angular]`` velocity in the world frame ``(6,)``, or ``None``."""
        return None if self.world.box is None else self._box_state()[1].copy()

    @property
    def full_model(self) -> pin.Model:
        """The Pinocchio model that is integrated: the robot's joints, then the box's
        free-flyer (named after the box) when the world has a box."""
        return self._model

    @property
    def link_names(self) -> tuple[str, ...]:
        """Robot links reported in :attr:`Sensors.contact_forces`."""
        return self._dyn.links

    @property
    def obstacles_present(self) -> tuple[str, ...]:
        """Names of the obstacles present now."""
        return tuple(n for n in self._obstacle_names if self._dyn.is_present(n))

    def contacts(self) -> tuple[ContactPoint, ...]:
        """Every contact point of the last step, with its force (world frame)."""
        return self._dyn.contact_points()

    def solver_stats(self) -> dict[str, Any]:
        """Contact-solver statistics of the last step: ADMM ``iterations`` and
        ``converged``, the number of ``contacts`` solved, and whether the box is asleep."""
        return {
            "iterations": int(self._dyn.iterations),
            "converged": bool(self._dyn.converged),
            "contacts": len(self._dyn._pairs),
            "box_asleep": self._dyn.box_asleep,
        }

    # ------------------------------------------------------------------ obstacles
    def _check_overlaps(self, error: type[Exception], verb: str, only: str | None = None) -> None:
        deep = self._dyn.penetrations(self._q, only)
        if deep:
            a, b, depth = max(deep, key=lambda x: x[2])
            raise error(
                f"{b} {verb} inside {a} at t = {self.t:.4g} s (interpenetration "
                f"{depth * 1e3:.2f} mm > {self.contact_settings.overlap_tolerance * 1e3:.2f} mm)"
                + (f"; {len(deep) - 1} more overlapping pair(s)" if len(deep) > 1 else "")
                + self._floor_hint(deep)
            )

    def _floor_hint(self, deep: list[tuple[str, str, float]]) -> str:
        """How far to raise a floating base whose links start inside the floor (a stock
        legged robot's published posture stands a few millimetres in it), or ``""``."""
        floor = self.world.floor
        sunk = [depth for a, b, depth in deep if floor is not None and floor.name in (a, b)]
        if not sunk or self.robot.model.joints[1].shortname() != "JointModelFreeFlyer":
            return ""
        lift = math.ceil(max(sunk) * 1e4) / 1e4  # touching, to 0.1 mm
        return (
            f"; to stand it on the floor, raise its floating base by {lift * 1e3:.1f} mm: "
            f"q0 = robot.q0.copy(); q0[2] += {lift:.4f}; Simulator(robot, world, q0=q0)"
        )

    def _set_present(self, name: str, present: bool, by: str) -> None:
        if self._dyn.is_present(name) == present:
            return
        self._dyn.set_present(name, present)
        if present:
            try:
                self._check_overlaps(SimulationError, "is inside an obstacle: appears", name)
            except SimulationError:
                self._dyn.set_present(name, False)
                raise
        kind = "obstacle_appeared" if present else "obstacle_removed"
        self.events.append(Event(self.t, kind, name, {"by": by}))

    def _present_flags(self) -> np.ndarray:
        return np.array([self._dyn.is_present(o) for o in self._obstacle_names], dtype=bool)

    def _apply_schedule(self) -> None:
        t = self.t + 1e-9 * self.dt
        while self._pending and self._pending[0][0] <= t:
            _, name, present = self._pending.pop(0)
            self._set_present(name, present, "schedule")

    def remove_obstacle(self, name: str) -> None:
        """Remove an obstacle now (its pending scheduled changes are cancelled)."""
        self.world.obstacle(name)  # a clear error for unknown names
        self._pending = [p for p in self._pending if p[1] != name]
        self._set_present(name, False, "call")

    def add_obstacle(self, obstacle: Obstacle | str) -> None:
        """Make an obstacle of the world present now (by name; its pending scheduled
        changes are cancelled), or add a new :class:`~cbopt.world.Obstacle` (present now,
        or as its own ``appear_at`` / ``remove_at`` say). Raises
        :class:`~cbopt.errors.SimulationError` if it would appear inside something."""
        if isinstance(obstacle, str):
            self.world.obstacle(obstacle)
            self._pending = [p for p in self._pending if p[1] != obstacle]
            self._set_present(obstacle, True, "call")
            return
        if not isinstance(obstacle, Obstacle):
            raise InputError(f"expected an Obstacle or an obstacle name, got {obstacle!r}")
        if obstacle.name in [o.name for o in self.world.objects()]:
            raise InputError(f"the world already has an object named {obstacle.name!r}")
        present = dict.fromkeys(self.obstacles_present, True)
        self._build(self.world.with_obstacles([obstacle]))
        for name in self._obstacle_names:
            self._dyn.set_present(name, present.get(name, False))
        if obstacle.remove_at is not None and obstacle.remove_at > self.t:
            self._pending.append((obstacle.remove_at, obstacle.name, False))
        if obstacle.appear_at is not None and obstacle.appear_at > self.t:
            self._pending.append((obstacle.appear_at, obstacle.name, True))
        else:
            self._set_present(obstacle.name, True, "call")
        self._pending.sort(key=lambda e: (e[0], e[1]))

    # ------------------------------------------------------------------ stepping
    def sensors(self) -> Sensors:
        """The sensor record at the current time (noise drawn from the seeded generator).

        ``contact_forces`` is a read-only :class:`LinkForces` map, ``box_pose`` a new SE3
        and ``box_velocity`` a read-only array."""
        q, v = self._q[: self._nq].copy(), self._v[: self._nv].copy()
        noise = self.noise
        if noise.q_std > 0:
            q = pin.integrate(
                self.robot.model, q, noise.q_std * self._rng.standard_normal(self._nv)
            )
        if noise.v_std > 0:
            v += noise.v_std * self._rng.standard_normal(self._nv)
        forces = LinkForces(self._link_index, self._dyn.link_forces)
        if self._has_box:
            pose, velocity = self._box_state()
            return Sensors(self._k * self.dt, q, v, forces, pin.SE3(pose), velocity)
        return Sensors(self._k * self.dt, q, v, forces, None, None)

    def step(self, tau: ArrayLike) -> None:
        """Advance by ``dt`` with joint torques ``tau`` (shape ``(nv,)``, N·m or N)."""
        tau = self.robot.check_v(tau, "tau")
        if self._pending:
            self._apply_schedule()
        t = self._k * self.dt
        saturation = self._saturation
        applied = saturation(t, tau)
        if saturation.has_events:
            self.events.extend(saturation.pop_events())
        dt, m, d = self.dt, self._model, self._data
        q, v = self._q, self._v
        tau_full = self._tau_full
        tau_full[: self._nv] = applied
        half = 0.5 * dt
        q_mid = pin.integrate(m, q, half * v)
        a_predicted = pin.aba(m, d, q_mid, v, tau_full, _WORLD)
        v_free = v + dt * pin.aba(m, d, q_mid, v + half * a_predicted, tau_full, _WORLD)
        if self._damping.active:
            v_free = self._damping(m, d, q_mid, v_free, dt)
        if self._friction.active:
            v_free = self._friction(m, d, q_mid, v_free, dt)
        v_next = self._dyn.solve(q_mid, v, v_free, dt, d)
        q_next = pin.integrate(m, q_mid, half * v_next)
        # every |q_i|, |v_i| < 10⁶ if Σ q_i² + Σ v_i² < 10¹² (NaN fails): else look closer
        if not float(q_next @ q_next) + float(v_next @ v_next) < _DIVERGED * _DIVERGED:
            size = max(float(np.abs(q_next).max()), float(np.abs(v_next).max()))
            if not size < _DIVERGED:  # also catches NaN
                raise SimulationError(
                    f"the state diverged at t = {t:.4g} s (step {self._k}): max(|q|, |v|) = "
                    f"{size:.3g}; the torques or the contact problem are ill-posed"
                )
        if not self._dyn.converged and self._converged:
            self.events.append(Event(t, "contact_solver_not_converged", "contacts",
                                     {"iterations": int(self._dyn.iterations)}))  # fmt: skip
        self._converged = bool(self._dyn.converged)
        self._watch_limits(t + dt, q_next[: self._nq])
        self._v_before = v
        self._q, self._v, self._tau = q_next, v_next, applied
        self._box_cache = None
        self._k += 1

    def _watch_limits(self, t: float, q: FloatArray) -> None:
        """Log ``"joint_limit"`` / ``"joint_limit_end"`` when joints pass their position
        limits and come back (the limits are reported, not enforced)."""
        outside = (q < self._lower) | (q > self._upper)
        if not (self._outside_any or np.count_nonzero(outside)):  # (cheaper than .any())
            return
        for kind, mask in (("joint_limit", outside & ~self._outside),
                           ("joint_limit_end", self._outside & ~outside)):  # fmt: skip
            if mask.any():
                joints = sorted({self.robot.coordinate_joints[i] for i in np.flatnonzero(mask)})
                self.events.append(Event(t, kind, "joints", {"joints": joints}))
        self._outside, self._outside_any = outside, bool(outside.any())

    # ------------------------------------------------------------------ runs
    def run(
        self,
        controller: Controller,
        duration: float,
        *,
        until: Callable[[], bool] | None = None,
        progress: bool = False,
    ) -> SimTrajectory:
        """Run ``controller`` for ``duration`` seconds (rounded to whole steps) and return
        the :class:`~cbopt.sim.recording.SimTrajectory` of the run (its events: obstacles
        appearing / removed, saturation, and the controller's own). With ``until`` the run
        ends early, after the first step at whose end ``until()`` is true (``duration`` is
        then the longest it may take). The run is also kept as :attr:`last_run`; if the run
        fails, :attr:`last_run` holds the steps before the error."""
        if not callable(controller):
            raise InputError(f"controller must be callable (t, sensors) -> tau, got {controller!r}")
        n = round(positive(duration, "duration") / self.dt)
        if n < 1:
            raise InputError(f"duration {duration} s is shorter than one step dt = {self.dt} s")
        sizes.check_count(n, "MAX_SAMPLES", f"the run's number of steps (duration {duration:g} "
                          f"s / dt {self.dt:g} s)")  # fmt: skip
        per_step = 3 * (self._nq + self._nv) + 3 * len(self._dyn.links) + 13
        sizes.check_elements(n * per_step, f"the record of {n:,} steps")
        pop = getattr(controller, "pop_events", None)
        first_event = len(self.events)
        rec = Recorder(n, self._nq, self._nv, self._dyn.links, self._has_box,
                       self._obstacle_names, self.dt)  # fmt: skip
        nv, box_velocities, obstacles = self._nv, rec.box_velocity, bool(self._obstacle_names)
        box_name = None if self.world.box is None else self.world.box.name
        try:
            for k in tqdm(range(n), disable=not progress, desc="simulating", unit="step"):
                if self._pending:
                    self._apply_schedule()
                sensors = self.sensors()
                tau = controller(sensors.t, sensors)
                if pop is not None:
                    self.events.extend(pop())
                rec.t[k] = sensors.t
                rec.q_full.append(self._q)
                rec.v_full.append(self._v)
                if box_velocities is not None:  # the world has a box
                    box_velocities.append(self._box_state()[1])
                if obstacles:
                    rec.present.append(self._present_flags())
                self.step(tau)
                rec.tau[k] = self._tau
                rec.saturated.append(self._saturation.saturated)
                rec.forces.append(self._dyn.link_forces)
                rec.k = k + 1
                if until is not None and until():
                    break
        except BaseException:
            self.last_run = None
            if rec.k:  # keep what was simulated before the error, for a post-mortem
                with contextlib.suppress(Exception):
                    self.last_run = rec.finish(self.events[first_event:], self._v[:nv], box_name)
            raise
        self.last_run = rec.finish(self.events[first_event:], self._v[:nv], box_name)
        return self.last_run

    def link_force(self, link: str) -> FloatArray:
        """World-frame contact force on one robot link over the last step ``(3,)``."""
        try:
            return self._dyn.link_forces[self._dyn.links.index(link)].copy()
        except ValueError:
            raise UnknownNameError(
                "robot link with collision geometry", link, self._dyn.links
            ) from None

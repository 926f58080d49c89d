"""Subgoal detection: the moments of a recorded demonstration that a reproduction must keep.

A Control Basis demonstration (:class:`cbopt.cb.program.Demonstration`) says when each
controller converged, and its simulated record says when the hands touched, gripped,
lifted, set down and let go of the box. Each such moment becomes a
:class:`~cbopt.dmp.subgoals.Subgoal`: its time on the DMP's clock, the demonstrated
positions of the DMP's DOF then (``x(t_e)``, linear between samples), a tolerance, and the
predicate to check at run time. The demonstration is read duck-typed — this package does
not import :mod:`cbopt.cb` — as times, positions, events (anything with ``t``, ``kind``,
``source``) and a :class:`ContactRecord`:

==============  ============================================  =============================
subgoal         when (first sample, in this order)            predicate at run time
==============  ============================================  =============================
``S converged`` a ``converged`` event of controller step S    measured DOF in the box, or
                                                              if the hands touched then,
                                                              :class:`HandsPress` (touch)
``pre-grasp``   the last convergence before any hand touches  measured DOF in the box
``grasp``       every hand presses with ≥ ``grasp_force``     :class:`HandsPress`
``lifted``      then, still gripped, the box ≥ ``lift`` up    :class:`BoxHeld` (≥ ``lift``)
``placed``      then, still touched, the box back down        :class:`BoxHeld` (resting)
``released``    then every hand free (< ``contact_force``)    :class:`HandsFree`
                for ``persist`` s (at its end)
``holding k``   optional, every ``hold_spacing`` s in between   :class:`HandsPress` (touch)
==============  ============================================  =============================

Demonstration times map to the DMP's clock through ``time_map`` (e.g. the composition of
:meth:`~cbopt.dmp.trim.TrimResult.map_time` of the trimming and re-timing the DMP was fitted
after). Subgoals within ``margin`` of the movement's start or end are left out — the start
and the goal are the DMP's own — as are those within ``min_separation`` of an earlier one
(a contact change replaces a convergence at the same moment, which replaces a holding
subgoal).
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any, NamedTuple, cast

import numpy as np
from numpy.typing import ArrayLike, NDArray

from cbopt.checks import FloatArray, as_array, positive, strictly_increasing
from cbopt.dmp.subgoals import Predicate, Subgoal, SubgoalCheck
from cbopt.errors import InputError, ShapeError


@dataclass(frozen=True)
class DetectionSettings:
    """Thresholds of :func:`detect_subgoals` (SI units).

    - ``tol``: the tolerance of every subgoal (rad, each DOF);
    - ``contact_force``: a hand pressing with more than this touches (N);
    - ``grasp_force``: every hand pressing with at least this grips (N);
    - ``lift``: the box this far above its start height is lifted (m);
    - ``resting``: the box back within this of its start height is down (m);
    - ``margin``, ``min_separation``: see the module docstring (s, on the DMP's clock);
    - ``persist``: a contact state counts from the first sample after which it lasts this
      long (s; the impact of a hand on the box spikes its force for a few ms);
    - ``hold_spacing``: while the hands hold the box, from the grasp to the release, also
      a ``holding k`` subgoal every this many seconds of the DMP's clock (0: none) — in
      contact the motor command carries the grip, so its whole course is a subgoal;
    - ``check_fraction``: the run-time predicates ask for this fraction of ``grasp_force``
      and of ``lift`` (and allow ``resting`` divided by it; the touch and release
      predicates keep ``contact_force``): the demonstration only just crossed each
      threshold at its subgoal, a reproduction need not cross it as far.
    """

    tol: float = 0.02
    contact_force: float = 0.5
    grasp_force: float = 10.0
    lift: float = 0.10
    resting: float = 0.01
    margin: float = 0.05
    min_separation: float = 0.05
    check_fraction: float = 0.5
    persist: float = 0.1
    hold_spacing: float = 0.0

    def __post_init__(self) -> None:
        if not 0.0 < self.check_fraction <= 1.0:
            raise InputError(
                f"DetectionSettings.check_fraction must be in (0, 1], got {self.check_fraction}"
            )
        for name in ("tol", "contact_force", "grasp_force", "lift", "resting"):
            positive(getattr(self, name), f"DetectionSettings.{name}")
        for name in ("margin", "min_separation", "persist", "hold_spacing"):
            positive(getattr(self, name), f"DetectionSettings.{name}", allow_zero=True)
        if self.grasp_force < self.contact_force:
            raise InputError(
                f"DetectionSettings.grasp_force ({self.grasp_force} N) must be at least "
                f"contact_force ({self.contact_force} N)"
            )


@dataclass(frozen=True, eq=False)
class ContactRecord:
    """The contact signals of a demonstration: ``forces``, per hand the magnitude of its
    contact force ``(n,)`` (N) and, with a box, ``box_height``, the height of its centre
    ``(n,)`` (m), at the demonstration's samples."""

    forces: Mapping[str, FloatArray]
    box_height: FloatArray | None = None

    def __post_init__(self) -> None:
        if not isinstance(self.forces, Mapping) or not self.forces:
            raise InputError("a ContactRecord needs the contact force of at least one hand")
        forces = {str(h): as_array(f, f"forces[{h!r}]", (None,)) for h, f in self.forces.items()}
        sizes = {f.size for f in forces.values()}
        height = self.box_height
        if height is not None:
            height = as_array(height, "box_height", (None,))
            sizes.add(height.size)
        if len(sizes) != 1:
            raise ShapeError(f"the contact signals must have one length, got {sorted(sizes)}")
        object.__setattr__(self, "forces", forces)
        object.__setattr__(self, "box_height", height)

    @classmethod
    def of(cls, run: Any, hands: Sequence[str]) -> ContactRecord:
        """From a simulated run (a :class:`cbopt.sim.SimTrajectory`: ``contact_forces``
        ``(n, 3)`` per link and ``box_pose`` ``(n, 7)`` or ``None``) for ``hands``."""
        if isinstance(hands, str) or not hands:
            raise InputError(f"hands must be a non-empty sequence of link names, got {hands!r}")
        known = getattr(run, "contact_forces", {})
        missing = [h for h in hands if h not in known]
        if missing:
            raise InputError(
                f"the run records no contact force for {missing}; it has {list(known)}"
            )
        pose = getattr(run, "box_pose", None)
        return cls(
            {h: np.linalg.norm(np.asarray(known[h]), axis=1) for h in hands},
            None if pose is None else np.asarray(pose)[:, 2],
        )

    @property
    def n_samples(self) -> int:
        return int(next(iter(self.forces.values())).size)

    @property
    def hands(self) -> tuple[str, ...]:
        return tuple(self.forces)


# ---------------------------------------------------------------------- predicates
def _force(check: SubgoalCheck, hand: str) -> float:
    sensors = check.sensors
    forces = getattr(sensors, "contact_forces", None)
    if forces is None or hand not in forces:
        raise InputError(
            f"this subgoal reads the contact force of {hand!r}: run it with sensors that "
            f"have contact_forces[{hand!r}] (a simulator), got {type(sensors).__name__}"
        )
    return float(np.linalg.norm(forces[hand]))


def _box_height(check: SubgoalCheck) -> float:
    pose = getattr(check.sensors, "box_pose", None)
    if pose is None:
        raise InputError("this subgoal reads the box pose: run it with sensors that have one")
    return float(np.asarray(getattr(pose, "translation", pose))[2])


@dataclass(frozen=True)
class HandsPress:
    """Every hand of ``hands`` presses with at least ``force`` N (a grip)."""

    hands: tuple[str, ...]
    force: float

    def __call__(self, check: SubgoalCheck) -> bool:
        return all(_force(check, h) >= self.force for h in self.hands)


@dataclass(frozen=True)
class HandsFree:
    """Every hand of ``hands`` presses with less than ``force`` N (let go)."""

    hands: tuple[str, ...]
    force: float

    def __call__(self, check: SubgoalCheck) -> bool:
        return all(_force(check, h) < self.force for h in self.hands)


@dataclass(frozen=True)
class BoxHeld:
    """The box's centre between ``low`` and ``high`` m high while every hand presses with
    at least ``force`` N (lifted: ``low`` = start + lift; placed: start ± resting)."""

    hands: tuple[str, ...]
    force: float
    low: float
    high: float

    def __call__(self, check: SubgoalCheck) -> bool:
        z = _box_height(check)
        return self.low <= z <= self.high and HandsPress(self.hands, self.force)(check)


# ---------------------------------------------------------------------- detection
class _Candidate(NamedTuple):
    t: float
    name: str
    predicate: Predicate | None


def _rank(c: _Candidate) -> int:
    """Which of two subgoals too close together stays (lower): a contact change, then a
    convergence in contact, one without, a holding subgoal."""
    if c.name == "holding":
        return 3
    if c.name.endswith("converged") or c.name == "pre-grasp":
        return 1 if c.predicate is not None else 2
    return 0


def _convergences(events: Sequence[Any]) -> list[_Candidate]:
    found = []
    for e in events:
        if not all(hasattr(e, a) for a in ("t", "kind", "source")):
            raise InputError(f"events must have t, kind and source (an Event), got {e!r}")
        if e.kind == "timeout":
            raise InputError(
                f"the demonstration timed out in step {e.source!r} at t = {e.t:g} s: a failed "
                "run demonstrates no subgoals"
            )
        if e.kind == "converged":
            found.append(_Candidate(float(e.t), f"{e.source} converged", None))
    return found


def _first(mask: np.ndarray, start: int, n: int = 1) -> int | None:
    """The first index ``k ≥ start`` from which ``mask`` holds for ``n`` samples."""
    run = np.concatenate([[0], np.cumsum(mask[start:], dtype=np.int64)])
    lasting = run[n:] - run[:-n] == n
    hits = np.flatnonzero(lasting)
    return None if hits.size == 0 else start + int(hits[0])


def _contact_changes(
    t: FloatArray, contacts: ContactRecord, s: DetectionSettings
) -> tuple[list[_Candidate], np.ndarray]:
    """The contact subgoals, and whether any hand touches at each sample."""
    hands, f = contacts.hands, s.check_fraction
    n = max(1, round(s.persist / float(np.median(np.diff(t)))) if t.size > 1 else 1)

    def first(mask: np.ndarray, start: int) -> int | None:
        return _first(mask, start, n)

    force = np.stack([contacts.forces[h] for h in hands])
    touching = cast(NDArray[np.bool_], (force > s.contact_force).any(axis=0))  # (n,)
    gripped = cast(NDArray[np.bool_], (force >= s.grasp_force).all(axis=0))
    found: list[_Candidate] = []
    k = first(gripped, 0)
    if k is None:
        return found, touching
    grip = HandsPress(hands, f * s.grasp_force)
    found.append(_Candidate(float(t[k]), "grasp", grip))
    height = contacts.box_height
    if height is not None:
        z0 = float(height[0])
        lifted = first(gripped & (height >= z0 + s.lift), k)
        if lifted is not None:
            k = lifted
            up = BoxHeld(hands, grip.force, z0 + f * s.lift, np.inf)
            found.append(_Candidate(float(t[k]), "lifted", up))
            all_touch = (force > s.contact_force).all(axis=0)
            placed = first(all_touch & (np.abs(height - z0) <= s.resting), k)
            if placed is not None:
                k = placed
                rest = s.resting / f
                down = BoxHeld(hands, s.contact_force, z0 - rest, z0 + rest)
                found.append(_Candidate(float(t[k]), "placed", down))
    released = first(~touching, k)
    if released is not None:  # when the hands have been free for `persist`: clear of the box
        clear = min(released + n - 1, t.size - 1)
        found.append(_Candidate(float(t[clear]), "released", HandsFree(hands, s.contact_force)))
    if s.hold_spacing > 0:  # every sample of the grip; thinned on the DMP's clock
        end = t.size if released is None else released
        grasp = int(np.searchsorted(t, found[0].t))
        holding = HandsPress(hands, s.contact_force)
        found += [_Candidate(float(t[k]), "holding", holding) for k in range(grasp + 1, end)]
    return found, touching


def detect_subgoals(
    t: ArrayLike,
    x: ArrayLike,
    events: Sequence[Any] = (),
    *,
    contacts: ContactRecord | None = None,
    time_map: Callable[[FloatArray], ArrayLike] | None = None,
    settings: DetectionSettings | None = None,
) -> tuple[Subgoal, ...]:
    """The subgoals of a demonstration (module docstring), in time order.

    ``t`` ``(n,)`` are the demonstration's times (s, strictly increasing), ``x``
    ``(n, n_dof)`` the positions of the DMP's DOF there (what the DMP learned, e.g. the
    arm joints' motor command), ``events`` its controller events (a ``timeout`` raises:
    a failed run is no demonstration), ``contacts`` its contact signals at the same
    samples, ``time_map`` the map from demonstration times to the DMP's clock (default:
    the same clock, from ``t[0]``).
    """
    s = DetectionSettings() if settings is None else settings
    if not isinstance(s, DetectionSettings):
        raise InputError(f"settings must be DetectionSettings, got {type(s).__name__}")
    t = strictly_increasing(t, "t")
    x = as_array(x, "x", (t.size, None))
    candidates = _convergences(tuple(events))
    if contacts is not None:
        if not isinstance(contacts, ContactRecord):
            raise InputError(f"contacts must be a ContactRecord, got {type(contacts).__name__}")
        if contacts.n_samples != t.size:
            raise ShapeError(
                f"contacts has {contacts.n_samples} samples, the demonstration {t.size}"
            )
        changes, touching = _contact_changes(t, contacts, s)
        touched = _first(touching, 0)
        hands = contacts.hands
        for i, c in enumerate(candidates):
            k = min(int(np.searchsorted(t, c.t)), t.size - 1)
            if (
                touched is not None
                and k < touched
                and not any(d.t < t[touched] for d in candidates[i + 1 :])
            ):
                candidates[i] = c._replace(name="pre-grasp")  # the last convergence before contact
            elif touching[k]:  # converged in contact: the contact must still be there
                candidates[i] = c._replace(predicate=HandsPress(hands, s.contact_force))
        candidates += changes
    demo_times = np.array([c.t for c in candidates] + [t[0], t[-1]])
    clock = demo_times - t[0] if time_map is None else np.asarray(time_map(demo_times), float)
    if clock.shape != demo_times.shape or not np.isfinite(clock).all():
        raise InputError(f"time_map must map {demo_times.size} times to as many finite times")
    start, end = clock[-2], clock[-1]
    kept: list[tuple[float, _Candidate]] = []
    last_hold = -np.inf
    for i in sorted(range(len(candidates)), key=lambda i: (clock[i], _rank(candidates[i]))):
        time, c = float(clock[i] - start), candidates[i]
        if not s.margin <= time <= end - start - s.margin:
            continue
        if c.name == "holding":
            if time - last_hold < s.hold_spacing:
                continue
            last_hold = time
        if kept and time - kept[-1][0] < s.min_separation:
            if _rank(c) < _rank(kept[-1][1]):
                kept[-1] = (time, c)
            continue
        kept.append((time, c))
    count = 0
    for j, (time, c) in enumerate(kept):  # number the holding subgoals
        if c.name == "holding":
            count += 1
            kept[j] = (time, c._replace(name=f"holding {count}"))
    columns = range(x.shape[1])
    return tuple(
        Subgoal(
            time,
            np.array([np.interp(c.t, t, x[:, j]) for j in columns]),
            s.tol,
            c.name,
            c.predicate,
        )
        for time, c in kept
    )

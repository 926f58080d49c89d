r"""DMPs in sequence: each one starts from the state the previous one ended in (notation:
:mod:`cbopt.dmp`).

Segment ``i`` runs DMP ``i`` towards its own goal for ``switch · τ_i`` seconds of its
clock; segment ``i + 1`` starts from the position and velocity reached, ``x0 = x_i(end)``,
``ẋ0 = ẋ_i(end)`` (the transformation system's state carries over, Pastor et al. 2009), so
the velocity is continuous at every junction; the acceleration may step (each DMP's
attractor starts where its own movement does). ``switch = 1`` hands over when each movement
ends, a smaller one blends into the next while still moving; the last DMP plays its whole
``τ``.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from cbopt.checks import as_vector, positive
from cbopt.dmp.dmp import DMP, DMPTrajectory
from cbopt.dmp.online import DMPRun, StepResult
from cbopt.errors import InputError
from cbopt.trajectory import Event

_FORMAT = "cbopt.dmp.DMPSequence/1"


class DMPSequence:
    """Fitted DMPs of the same ``n_dof`` played one after the other (module docstring):
    ``dmps`` (one or more fitted :class:`~cbopt.dmp.DMP`), each handing over after
    ``switch`` of its ``τ`` (> 0, default 1; the last plays its whole ``τ``)."""

    def __init__(self, dmps: Sequence[DMP], *, switch: float = 1.0) -> None:
        items = tuple(dmps)
        if not items or not all(isinstance(d, DMP) and d.is_fitted for d in items):
            raise InputError("a DMP sequence needs one or more fitted DMPs")
        if len({d.n_dof for d in items}) != 1:
            raise InputError(f"the DMPs of a sequence must have one n_dof, got "
                             f"{[d.n_dof for d in items]}")  # fmt: skip
        self.dmps = items
        self.switch = positive(switch, "switch")

    @property
    def n_dof(self) -> int:
        """Number of DOF."""
        return self.dmps[0].n_dof

    def span(self, index: int) -> float:
        """How long DMP ``index`` plays (its movement's clock): ``switch · τ``, the last
        its whole ``τ``."""
        tau = self.dmps[index].tau
        assert tau is not None
        return tau if index == len(self.dmps) - 1 else self.switch * tau

    def rollout(self, x0: ArrayLike | None = None, dt: float | None = None) -> DMPTrajectory:
        """The whole sequence on one grid of step ``dt`` (default the first DMP's), from
        ``x0`` (default the first DMP's start); an event ``"segment"`` marks where each
        DMP starts (``data["index"]``)."""
        start = self.dmps[0].x0 if x0 is None else as_vector(x0, "x0", self.n_dof)
        step = self.dmps[0].dt if dt is None else positive(dt, "dt")
        assert start is not None and step is not None
        v0 = self.dmps[0].v0
        parts: list[DMPTrajectory] = []
        events, times, offset = [], [], 0.0
        for i, dmp in enumerate(self.dmps):
            part = dmp.rollout(x0=start, v0=v0, dt=step, duration=self.span(i))
            events.append(Event(offset, "segment", f"dmp {i}", {"index": i}))
            parts.append(part if i == 0 else _without_first(part))
            times.append(parts[-1].t + offset)
            start, v0 = part.x[-1], part.v[-1]
            offset += float(part.t[-1])
        x, v, a = (np.vstack([getattr(p, name) for p in parts]) for name in ("x", "v", "a"))
        s = np.concatenate([p.s for p in parts])
        return DMPTrajectory(np.concatenate(times), x, v, a, s=s, events=tuple(events))

    def start(self, x0: ArrayLike | None = None) -> SequenceRun:
        """An online run of the sequence (:class:`SequenceRun`) from ``x0`` (default the
        first DMP's start)."""
        first = self.dmps[0]
        run = first.start() if x0 is None else first.start(x0=as_vector(x0, "x0", self.n_dof))
        return SequenceRun(self, run)

    def to_dict(self) -> dict[str, Any]:
        """A JSON-safe description (:meth:`from_dict` rebuilds it exactly)."""
        return {"format": _FORMAT, "switch": self.switch, "dmps": [d.to_dict() for d in self.dmps]}

    @classmethod
    def from_dict(cls, data: Mapping[str, Any]) -> DMPSequence:
        """Rebuild from :meth:`to_dict`'s output."""
        if not isinstance(data, Mapping) or data.get("format") != _FORMAT:
            got = data.get("format") if isinstance(data, Mapping) else type(data).__name__
            raise InputError(f"expected a mapping with format {_FORMAT!r}, got {got!r}")
        try:
            return cls([DMP.from_dict(d) for d in data["dmps"]], switch=data["switch"])
        except KeyError as exc:
            raise InputError(f"DMP sequence description lacks the entry {exc.args[0]!r}") from exc


def _without_first(part: DMPTrajectory) -> DMPTrajectory:
    """A segment without its first sample (the previous segment's last)."""
    return DMPTrajectory(part.t[1:], part.x[1:], part.v[1:], part.a[1:], s=part.s[1:])


class SequenceRun:
    """An online run of the :class:`DMPSequence` ``sequence``: :meth:`step` steps the
    current DMP's :class:`~cbopt.dmp.DMPRun` (``run``, the first DMP's when made by
    :meth:`DMPSequence.start`) and starts the next one from its state once the current
    movement's clock has reached ``switch · τ`` (:attr:`segment` counts)."""

    def __init__(self, sequence: DMPSequence, run: DMPRun) -> None:
        self.sequence = sequence
        self.run = run
        self.segment = 0

    @property
    def finished(self) -> bool:
        """Whether the last DMP's movement has reached its ``τ``."""
        last = self.segment == len(self.sequence.dmps) - 1
        return last and self.run.movement_time >= self.sequence.span(self.segment) - 1e-9

    def step(self, dt: float, rate: float | None = None) -> StepResult:
        """One step of the current DMP (:meth:`cbopt.dmp.DMPRun.step`), handing over first
        when its time has come."""
        dmps = self.sequence.dmps
        if self.segment + 1 < len(dmps) and (
            self.run.movement_time >= self.sequence.span(self.segment) - 1e-9
        ):
            state = self.run.state
            self.segment += 1
            self.run = dmps[self.segment].start(x0=state.x, v0=state.v)
        return self.run.step(dt, rate)

"""Where a simulator step's time goes: each compiled call (Pinocchio, coal through
Pinocchio, DAQP) timed one by one inside a real closed-loop run, their sum — the floor of
a step made of these calls, were the Python around them free — and the rest (numpy on
small arrays, Python↔C++ argument passing, bookkeeping).

The calls are wrapped for the run (module functions and the methods of the Pinocchio
classes) and restored after; a wrapper adds ~0.2 µs per call, so the instrumented step
is a little slower than the plain one the main table reports.
"""

from __future__ import annotations

import contextlib
import time
from collections import defaultdict
from collections.abc import Callable, Iterator

import daqp
import pinocchio as pin

#: label → (owner, attribute) of every compiled call a uBot box step makes.
CALLS: dict[str, tuple[object, str]] = {
    "aba (×2: predictor, corrector)": (pin, "aba"),
    "integrate": (pin, "integrate"),
    "crba (M, joint Jacobians)": (pin, "crba"),
    "computeMinverse": (pin, "computeMinverse"),
    "updateGeometryPlacements": (pin, "updateGeometryPlacements"),
    "computeCollisions (coal)": (pin, "computeCollisions"),
    "computeContactPatches (coal)": (pin, "computeContactPatches"),
    "ConstraintModel.calc": (pin.ConstraintModel, "calc"),
    "ConstraintCholesky.compute": (pin.ConstraintCholeskyDecomposition, "compute"),
    "getConstraintsJacobian": (pin, "getConstraintsJacobian"),
    "ADMM solve (Coulomb)": (pin.ADMMConstraintSolver, "solve"),
    "SE3.actInv (contact frames)": (pin.SE3, "actInv"),
    "daqp.solve (torsion)": (daqp, "solve"),
    "rnea (tracker)": (pin, "rnea"),
    "difference (tracker)": (pin, "difference"),
    "isNormalized (checks)": (pin, "isNormalized"),
    "XYZQUATToSE3 (box pose)": (pin, "XYZQUATToSE3"),
}


@contextlib.contextmanager
def _instrumented(totals: dict[str, float], counts: dict[str, int]) -> Iterator[None]:
    clock = time.perf_counter
    saved = []
    for label, (owner, name) in CALLS.items():
        original = getattr(owner, name)
        saved.append((owner, name, original))

        def timed(*args, _f=original, _label=label, **kwargs):  # type: ignore[no-untyped-def]
            start = clock()
            try:
                return _f(*args, **kwargs)
            finally:
                totals[_label] += clock() - start
                counts[_label] += 1

        setattr(owner, name, timed)
    try:
        yield
    finally:
        for owner, name, original in saved:
            setattr(owner, name, original)


def breakdown(cases: dict[str, Callable[[], int]], rounds: int = 3) -> None:
    """Print, per case (a function that runs it and returns its number of steps), the µs
    per step of each compiled call (the best of ``rounds`` runs), their sum and the rest."""
    for case, run in cases.items():
        best: dict[str, float] = {}
        per_step: dict[str, float] = {}
        step_total = float("inf")
        for _ in range(rounds):
            totals: dict[str, float] = defaultdict(float)
            counts: dict[str, int] = defaultdict(int)
            with _instrumented(totals, counts):
                start = time.perf_counter()
                n = run()
                elapsed = time.perf_counter() - start
            step_total = min(step_total, elapsed / n)
            for label in totals:
                best[label] = min(best.get(label, float("inf")), totals[label] / n)
                per_step[label] = counts[label] / n
        floor = sum(best.values())
        print(f"\n{case}: {step_total * 1e6:.1f} µs/step instrumented (wall, best of {rounds})")
        print(f"  {'compiled call':<34}  {'µs/step':>8}  {'calls/step':>10}")
        for label in sorted(best, key=best.__getitem__, reverse=True):
            print(f"  {label:<34}  {best[label] * 1e6:8.2f}  {per_step[label]:10.2f}")
        print(f"  {'all compiled calls (the floor)':<34}  {floor * 1e6:8.2f}  "
              f"({floor / step_total:.0%} of the step)")  # fmt: skip
        print(f"  {'the rest (Python, numpy)':<34}  {(step_total - floor) * 1e6:8.2f}  "
              f"({1 - floor / step_total:.0%})")  # fmt: skip

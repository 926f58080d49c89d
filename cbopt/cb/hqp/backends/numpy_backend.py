"""The numpy reference: classical recursive null-space projection, no QP solver at all.

    x_k = x_{k−1} + N_{k−1} (A_k N_{k−1})⁺ (b_k − A_k x_{k−1}),
    N_k = N_{k−1} · null(A_k N_{k−1})

(Siciliano & Slotine 1991, with orthonormal SVD bases instead of projector matrices).
This is the exact lexicographic solution of equality levels, and the textbook against
which the QP back-ends are checked. It cannot honour bounds or inequality levels, so
:func:`~cbopt.cb.hqp.solve_lexicographic` refuses them with this back-end.
"""

from __future__ import annotations

from cbopt.cb.hqp.backends import register
from cbopt.cb.hqp.backends.base import Backend, LevelQP, LevelResult
from cbopt.errors import SolverError


@register
class NumpyBackend(Backend):
    """Closed-form projections only (see the module docstring)."""

    name = "numpy"
    handles_constraints = False

    def solve(self, qp: LevelQP) -> LevelResult:
        raise SolverError("the numpy reference back-end solves no QP (equality levels only)")

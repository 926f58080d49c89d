"""Variables that no level touches: the cascade solves for the others only.

Where every level's matrix is zero in column ``j`` (a finger that no controller of the
stack drives), ``x_j`` enters no objective and only its own box ``l_j ≤ x_j ≤ u_j``, so
the lexicographic problem splits: the cascade (:mod:`.cascade`) solves the levels on the
touched columns ``c`` alone, and ``x_j`` keeps the point both the cascade's start and its
final ``min ‖x‖²`` give it, the projection of 0 onto its box ``min(max(0, l_j), u_j)``.
Same solution, fewer and smaller factorisations; a posture on exactly the touched joints
becomes the identity on them (no factorisation at all).
"""

from __future__ import annotations

import numpy as np

from cbopt.cb.hqp.levels import Equality, Level
from cbopt.checks import FloatArray


def touched(levels: list[Level], columns: np.ndarray) -> np.ndarray:
    """Those of ``columns`` where some level's matrix is non-zero."""
    used = np.zeros(columns.shape[0], dtype=bool)
    for level in levels:
        M = level.A if isinstance(level, Equality) else level.C
        used |= M[:, columns].any(axis=0)
    return columns[used]


def embed(
    x: FloatArray, columns: np.ndarray | slice, lower: FloatArray, upper: FloatArray
) -> FloatArray:
    """The whole ``x`` from its part on ``columns``: the other variables at the projection
    of 0 onto their box (module docstring)."""
    full = np.minimum(np.maximum(0.0, lower), upper)
    full[columns] = x
    return full

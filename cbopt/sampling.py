"""Time grids of recorded movements: telling a uniform grid from an uneven one, and moving
samples from an uneven grid to a uniform one.

A demonstration may be sampled on any strictly increasing grid (a re-timed recording whose
pauses were compressed, a sensor with jitter, a grid crowded at one end). Finite
differences on an uneven grid give derivatives that need not integrate back to the
positions, and Gaussians of a DMP that fall between sparse samples are left unconstrained;
both are avoided by taking the samples through the C² interpolating cubic spline
(``scipy.interpolate.CubicSpline``, not-a-knot ends): it passes through every sample, and
its derivatives are exactly those of the curve it draws (de Boor 1978, ch. IV).
"""

from __future__ import annotations

import numpy as np
from scipy.interpolate import CubicHermiteSpline, CubicSpline

from cbopt import sizes
from cbopt.checks import FloatArray

#: Steps that differ by less than this fraction of the mean step count as one step
#: (``linspace`` and ``k · dt`` grids differ by rounding only).
UNIFORM_TOLERANCE = 1e-6
#: A uniform grid made from an uneven one has at most this many times its samples.
MAX_REFINEMENT = 4


def is_uniform(t: FloatArray) -> bool:
    """Whether the strictly increasing grid ``t`` has one step (within
    :data:`UNIFORM_TOLERANCE` of its mean step)."""
    if t.size < 3:
        return True
    steps = np.diff(t)
    return bool(steps.max() - steps.min() <= UNIFORM_TOLERANCE * steps.mean())


def uniform_times(t: FloatArray) -> FloatArray:
    """A uniform grid over ``[t[0], t[-1]]`` whose step is the median step of ``t``, or
    ``τ / (MAX_REFINEMENT (n − 1))`` when that is larger (a grid crowded at one end): the
    uneven grid's typical resolution, with at most ``MAX_REFINEMENT`` times its samples."""
    n, tau = t.size, float(t[-1] - t[0])
    step = max(float(np.median(np.diff(t))), tau / (MAX_REFINEMENT * (n - 1)))
    m = max(n, round(tau / step) + 1)
    sizes.check_count(m, "MAX_SAMPLES", "the uniform resampling's number of samples")
    return np.linspace(t[0], t[-1], m)


def spline(t: FloatArray, y: FloatArray) -> CubicSpline:
    """The C² cubic spline through the samples ``y`` (rows) at ``t``."""
    return CubicSpline(t, y, axis=0, bc_type="not-a-knot")


def spline_derivatives(t: FloatArray, y: FloatArray) -> tuple[FloatArray, FloatArray]:
    """First and second time derivatives, at ``t``, of the spline through ``y`` (module
    docstring): derivatives consistent with the positions on any grid."""
    curve = spline(t, y)
    return curve(t, 1), curve(t, 2)


def hermite(t: FloatArray, y: FloatArray, dy: FloatArray, at: FloatArray) -> FloatArray:
    """The samples ``y`` (rows, with their derivatives ``dy``) at ``t`` read at the times
    ``at`` through the piecewise cubic Hermite interpolant: O(h⁴) between samples where
    linear interpolation is O(h²) (how a rollout is compared with an uneven
    demonstration)."""
    return CubicHermiteSpline(t, y, dy, axis=0)(at)

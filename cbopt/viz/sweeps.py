"""matplotlib figures of sweeps, drawn from plain arrays (:mod:`cbopt.sweep.summary` makes
them from a results table): a rate map over two parameters, detection delay against false
alarms, a metric over one parameter."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from matplotlib import colormaps
from matplotlib.colors import Normalize
from matplotlib.figure import Figure

from cbopt.viz.plots import DMP_COLOR


def _ticks(values: np.ndarray) -> list[str]:
    return [f"{v:.4g}" if isinstance(v, float | np.floating) else str(v) for v in values]


def plot_rate_map(
    x: np.ndarray,
    y: np.ndarray,
    rate: np.ndarray,
    n: np.ndarray,
    *,
    x_label: str,
    y_label: str,
    rate_label: str = "success rate",
    title: str = "",
) -> Figure:
    """A heat map of ``rate`` ``(len(y), len(x))`` in [0, 1] (red 0 … green 1, grey where
    no cell ran), each cell labelled with its rate and its number of cells ``n``."""
    fig = Figure(figsize=(1.2 + 1.1 * max(len(x), 3), 1.4 + 0.8 * max(len(y), 3)),
                 layout="constrained")  # fmt: skip
    ax = fig.subplots()
    cmap = colormaps["RdYlGn"].with_extremes(bad="0.85")
    image = ax.imshow(np.ma.masked_invalid(rate), origin="lower", cmap=cmap,
                      norm=Normalize(0.0, 1.0), aspect="auto")  # fmt: skip
    for i in range(rate.shape[0]):
        for j in range(rate.shape[1]):
            text = "no cell" if n[i, j] == 0 else f"{rate[i, j]:.0%}\nn={n[i, j]}"
            ax.text(j, i, text, ha="center", va="center", fontsize=8)
    ax.set_xticks(range(len(x)), _ticks(x))
    ax.set_yticks(range(len(y)), _ticks(y))
    ax.set_xlabel(x_label)
    ax.set_ylabel(y_label)
    fig.colorbar(image, ax=ax, label=rate_label)
    ax.set_title(title, fontsize=10)
    return fig


def plot_detection_tradeoff(
    k: Sequence[float],
    epsilon: Sequence[float],
    false_alarm_rate: Sequence[float],
    median_delay: Sequence[float],
    *,
    title: str = "",
) -> Figure:
    """Median detection delay (s, log scale) against the false-alarm rate, one point per
    monitor setting ``(k, ε)``: a line through the ``ε`` of each ``k``, each point labelled
    with its ``ε`` (the ROC-like trade-off: the lower left is better). A setting that never
    detected a contact is drawn hollow on the top edge."""
    fig = Figure(figsize=(7.0, 4.8), layout="constrained")
    ax = fig.subplots()
    ks, eps = np.asarray(k, dtype=float), np.asarray(epsilon, dtype=float)
    rate, delay = np.asarray(false_alarm_rate, float), np.asarray(median_delay, float)
    seen_delay = delay[np.isfinite(delay) & (delay > 0)]
    bottom, top = (seen_delay.min() / 2, seen_delay.max() * 3) if seen_delay.size else (0.1, 10)
    for kv, colour in zip(np.unique(ks), _colours(np.unique(ks).size), strict=True):
        rows = np.flatnonzero(ks == kv)
        rows = rows[np.argsort(eps[rows])]
        seen = rows[np.isfinite(delay[rows])]
        ax.plot(rate[seen], delay[seen], "o-", color=colour, label=f"k = {kv:g}")
        blind = rows[~np.isfinite(delay[rows])]
        ax.plot(rate[blind], np.full(blind.size, top / 1.5), "o", mfc="none", color=colour)
        for r in rows:
            at = delay[r] if np.isfinite(delay[r]) else top / 1.5
            ax.annotate(f"ε={eps[r]:g}", (rate[r], at), textcoords="offset points",
                        xytext=(5, -3), fontsize=6, color=colour)  # fmt: skip
    ax.set_yscale("log")
    ax.set_xlim(-0.05, 1.05)
    ax.set_ylim(bottom, top)
    ax.set_xlabel("false-alarm rate (runs without contact in which the monitor fired)")
    ax.set_ylabel("median delay, first contact → detection [s]")
    ax.grid(True, which="both", linewidth=0.3, alpha=0.6)
    ax.legend(loc="best", fontsize=8)
    ax.set_title(title, fontsize=9)
    return fig


def plot_profile(
    x: np.ndarray,
    mean: np.ndarray,
    low: np.ndarray,
    high: np.ndarray,
    n: np.ndarray,
    *,
    x_label: str,
    y_label: str,
    title: str = "",
) -> Figure:
    """A metric's mean over a parameter, its interquartile range shaded, each point
    labelled with its number of cells; a positive parameter spanning two decades or more
    on a log axis."""
    fig = Figure(figsize=(6.4, 3.8), layout="constrained")
    ax = fig.subplots()
    if x.size > 1 and (x > 0).all() and x.max() >= 100 * x.min():
        ax.set_xscale("log")
    ax.fill_between(x, low, high, color=DMP_COLOR, alpha=0.2, label="25–75 %")
    ax.plot(x, mean, "o-", color=DMP_COLOR, label="mean")
    for xv, yv, cells in zip(x, mean, n, strict=True):
        ax.annotate(f"n={cells}", (xv, yv), textcoords="offset points", xytext=(0, 6),
                    ha="center", fontsize=7)  # fmt: skip
    ax.set_xlabel(x_label)
    ax.set_ylabel(y_label)
    ax.grid(True, linewidth=0.3, alpha=0.6)
    ax.legend(loc="best", fontsize=8)
    ax.set_title(title, fontsize=10)
    return fig


def _colours(n: int) -> list[tuple[float, float, float, float]]:
    cmap = colormaps["viridis"]
    return [cmap(v) for v in np.linspace(0.0, 0.85, n)]

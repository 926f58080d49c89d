"""What a results table says, aggregated for the figures: a success rate over two
parameters, the detection delay against the false-alarm rate over the monitor's ``(k, ε)``,
a metric over one parameter. Cells recorded with an error count in none of them (each
summary says how many there were); every other parameter and the seeds are pooled.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import NamedTuple

import numpy as np
import pandas as pd

from cbopt.errors import SweepError, UnknownNameError
from cbopt.sweep.cell import BOOKKEEPING, IDENTITY


class RateMap(NamedTuple):
    """``rate[i, j]``: the mean of a flag over the cells at ``y[i]``, ``x[j]`` (NaN where
    there is none), ``n[i, j]`` those cells (seeds and pooled parameters), and the
    ``errors``: cells left out for their error."""

    x: np.ndarray
    y: np.ndarray
    rate: np.ndarray
    n: np.ndarray
    errors: int


class Tradeoff(NamedTuple):
    """One monitor setting: its ``k`` and ``epsilon``; the fraction of its cells with no
    contact to detect (``negatives``) in which it fired all the same, and the median delay
    (s) from the first contact to the detection over the cells that touched the obstacle and
    detected it after (``positives``; NaN for none)."""

    k: float
    epsilon: float
    false_alarm_rate: float
    median_delay: float
    negatives: int
    positives: int


class Profile(NamedTuple):
    """A metric over one parameter: per value ``x``, the metric's ``mean``, ``low`` and
    ``high`` (its 25 and 75 % quantiles) and the number ``n`` of cells; the ``errors``:
    cells left out for their error."""

    x: np.ndarray
    mean: np.ndarray
    low: np.ndarray
    high: np.ndarray
    n: np.ndarray
    errors: int


def metric_columns(table: pd.DataFrame, parameters: Sequence[str]) -> list[str]:
    """The table's metrics: neither its identity, its bookkeeping nor a parameter."""
    taken = {*IDENTITY, *BOOKKEEPING, *parameters}
    return [c for c in table.columns if c not in taken]


def swept(table: pd.DataFrame, parameters: Sequence[str]) -> list[str]:
    """The parameters that take more than one value, most values first."""
    counts = {p: table[p].nunique() for p in parameters if p in table}
    return sorted((p for p, n in counts.items() if n > 1), key=lambda p: -counts[p])


def _ok(table: pd.DataFrame, *columns: str) -> tuple[pd.DataFrame, int]:
    for column in columns:
        if column not in table:
            raise UnknownNameError("column of the results table", column, list(table.columns))
    failed = table["error"].notna() if "error" in table else pd.Series(False, index=table.index)
    return table[~failed], int(failed.sum())


def rate_map(table: pd.DataFrame, x: str, y: str, flag: str) -> RateMap:
    """The mean of ``flag`` over the cells of each ``(x, y)`` pair (:class:`RateMap`)."""
    ok, errors = _ok(table, x, y, flag)
    ok = ok[ok[flag].notna()]
    xs, ys = np.sort(ok[x].unique()), np.sort(ok[y].unique())
    rate = np.full((ys.size, xs.size), np.nan)
    count = np.zeros((ys.size, xs.size), dtype=int)
    for (xv, yv), group in ok.groupby([x, y]):
        i, j = np.searchsorted(ys, yv), np.searchsorted(xs, xv)
        rate[i, j] = group[flag].astype(float).mean()
        count[i, j] = len(group)
    return RateMap(xs, ys, rate, count, errors)


def detection_tradeoff(
    table: pd.DataFrame,
    *,
    k: str = "k",
    epsilon: str = "epsilon",
    contact: str = "contact",
    false_alarm: str = "false_alarm",
    delay: str = "detection_delay_s",
) -> list[Tradeoff]:
    """Per monitor setting ``(k, ε)``: the false-alarm rate over the cells without contact
    and the median detection delay over those with one (:class:`Tradeoff`, an ROC's two
    axes), by ``k`` then ``ε``."""
    ok, _ = _ok(table, k, epsilon, contact, false_alarm, delay)
    points = []
    for (kv, ev), group in ok.groupby([k, epsilon]):
        touched = group[contact].astype(bool)
        negatives = group.loc[~touched, false_alarm].astype(float)
        delays = group.loc[touched, delay].dropna()
        points.append(Tradeoff(float(kv), float(ev),
                               float(negatives.mean()) if len(negatives) else float("nan"),
                               float(delays.median()) if len(delays) else float("nan"),
                               len(negatives), len(delays)))  # fmt: skip
    if not points:
        raise SweepError("no cell without an error to draw the detection trade-off from")
    return points


def profile(table: pd.DataFrame, parameter: str, metric: str) -> Profile:
    """``metric`` (a number or a flag) over the values of ``parameter`` (:class:`Profile`)."""
    ok, errors = _ok(table, parameter, metric)
    ok = ok[ok[metric].notna()]
    groups = ok.groupby(parameter)[metric]
    values = groups.apply(lambda s: s.astype(float).to_numpy())
    return Profile(
        np.asarray(values.index, dtype=float),
        np.array([v.mean() for v in values]),
        np.array([np.quantile(v, 0.25) for v in values]),
        np.array([np.quantile(v, 0.75) for v in values]),
        np.array([v.size for v in values]),
        errors,
    )

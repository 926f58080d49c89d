"""The figures of a results table (``cbopt sweep-plot``): a success-rate map over two
parameters, the detection delay against false alarms over the monitor's ``(k, ε)`` where
the table has them (the obstacle problem), and a metric over one parameter.

Defaults come from the table: the success flag is ``success`` (or ``task_success``), the
map's axes are the two parameters with the most values, the profile is the flag over the
first of them; each can be named instead.
"""

from __future__ import annotations

from pathlib import Path

import pandas as pd

from cbopt.errors import SweepError
from cbopt.sweep.summary import detection_tradeoff, profile, rate_map, swept
from cbopt.sweep.table import read_results
from cbopt.viz.plots import save_figure
from cbopt.viz.sweeps import plot_detection_tradeoff, plot_profile, plot_rate_map

FLAGS = ("success", "task_success")
TRADEOFF = ("k", "epsilon", "contact", "false_alarm", "detection_delay_s")


def write_figures(
    results: str | Path,
    out_dir: str | Path | None = None,
    *,
    flag: str | None = None,
    axes: tuple[str, str] | None = None,
    versus: tuple[str, str] | None = None,
) -> list[Path]:
    """Write the table's figures (module docstring) as PNG into ``out_dir`` (default:
    ``<table>_figures/`` beside it) and return their paths: ``success_map.png`` (``flag``
    over ``axes`` = ``(x, y)``), ``detection_tradeoff.png`` and
    ``<parameter>_vs_<metric>.png`` (``versus`` = ``(parameter, metric)``)."""
    results = Path(results)
    table = read_results(results)
    out = Path(out_dir) if out_dir is not None else results.with_name(results.stem + "_figures")
    varied = swept(table, table.attrs["parameters"])
    flag = flag or next((f for f in FLAGS if f in table), None)
    name = str(table["problem"].iloc[0])
    files = []
    if axes is None and len(varied) >= 2:
        axes = (varied[0], varied[1])
    if flag is not None and axes is not None:
        files.append(_rate_map(table, name, flag, axes, out / "success_map.png"))
    if all(column in table for column in TRADEOFF):
        points = detection_tradeoff(table)
        title = (f"{name}: detection delay vs false alarms over (k, ε); "
                 f"{sum(p.negatives for p in points)} cells without contact, "
                 f"{sum(p.positives for p in points)} contacts detected")  # fmt: skip
        fig = plot_detection_tradeoff([p.k for p in points], [p.epsilon for p in points],
                                      [p.false_alarm_rate for p in points],
                                      [p.median_delay for p in points], title=title)  # fmt: skip
        files.append(save_figure(fig, out / "detection_tradeoff.png"))
    if versus is None and varied and flag is not None:
        versus = (varied[0], flag)
    if versus is not None:
        parameter, metric = versus
        line = profile(table, parameter, metric)
        title = (
            f"{name}: {metric} over {parameter}{_pooled(table, parameter)}{_left_out(line.errors)}"
        )
        fig = plot_profile(*line[:5], x_label=parameter, y_label=metric, title=title)
        files.append(save_figure(fig, out / f"{parameter}_vs_{metric}.png"))
    if not files:
        raise SweepError(
            f"{results}: nothing to draw — name the flag, the map's axes or a parameter and a "
            f"metric (swept parameters: {varied or 'none'})"
        )
    return files


def _rate_map(table: pd.DataFrame, name: str, flag: str, axes: tuple[str, str], path: Path) -> Path:
    x, y = axes
    grid = rate_map(table, x, y, flag)
    title = f"{name}: {flag} rate over {x} × {y}{_pooled(table, *axes)}{_left_out(grid.errors)}"
    fig = plot_rate_map(grid.x, grid.y, grid.rate, grid.n, x_label=x, y_label=y,
                        rate_label=f"{flag} rate", title=title)  # fmt: skip
    return save_figure(fig, path)


def _pooled(table: pd.DataFrame, *shown: str) -> str:
    pooled = [p for p in swept(table, table.attrs["parameters"]) if p not in shown]
    return f"; pooled over {', '.join(pooled)} and seeds" if pooled else "; over seeds"


def _left_out(errors: int) -> str:
    return f" ({errors} cells with an error left out)" if errors else ""

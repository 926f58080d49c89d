"""The uBot problems' sweep cells at small settings (a 2 ms step), serially: the obstacle
cell tells a detection after contact from a false alarm, the box cell judges a faster pick-up.
Each problem learns its skill once per process (about 20 s here), then a cell takes seconds.
"""

from __future__ import annotations

import math

import pytest

from cbopt import cli
from cbopt.sweep import read_results, run_sweep

pytestmark = pytest.mark.slow


def test_the_obstacle_cell_measures_delay_and_false_alarms(tmp_path):
    path = tmp_path / "obstacle.parquet"
    spec = {"problem": "ubot_obstacle", "output": path,
            "fixed": {"dt": 2e-3, "mass_jitter": 0.3, "k": 25, "epsilon": 0.02,
                      "max_duration": 6.0},
            "grid": {"remove_at": [0.0, math.inf]}}  # fmt: skip
    result = run_sweep(spec, resolve=cli.sweep_problem, mode="serial", progress=False)
    assert (result.computed, result.failed) == (2, 0)
    rows = read_results(path).set_index("remove_at")
    assert rows["error"].isna().all() and rows["warnings"].isna().all()
    assert rows["box_mass_drawn_kg"].nunique() == 1  # the same seed draws the same box
    free, post = rows.loc[0.0], rows.loc[math.inf]
    # no post: the lighter-than-calibrated box trips the tight monitor — a false alarm
    assert not free["contact"] and free["detected"] and free["false_alarm"]
    assert math.isnan(free["detection_delay_s"])
    # the post: touched early in the reach, detected within 25 ticks of rising error
    assert post["contact"] and post["detected"] and not post["false_alarm"]
    assert 0.0 < post["detection_delay_s"] < 0.1
    assert post["outcome"] == "blocked" and post["reversals"] == 3 and not post["task_success"]


def test_the_box_cell_judges_a_faster_pickup(tmp_path):
    path = tmp_path / "box.parquet"
    spec = {"problem": "ubot_box_pickup", "output": path, "seeds": [3],
            "fixed": {"dt": 2e-3, "time_scale": 0.5, "box_jitter": 0.005}}  # fmt: skip
    result = run_sweep(spec, resolve=cli.sweep_problem, mode="serial", progress=False)
    assert (result.computed, result.failed) == (1, 0)
    row = read_results(path).iloc[0]
    assert row["success"] and row["completed"] and row["max_tilt_deg"] < 10.0
    assert abs(row["box_x_placed_m"] - 0.30) <= 0.005
    assert row["completion_time_s"] < 6.0  # the demonstration's DMP takes about 9 s
    assert "dmp_reproduces" in row  # the fit's own check, in every row

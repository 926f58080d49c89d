"""panda_ik end to end: the hand follows a pose target round a sphere and into a table, and
no link comes closer than the safety distance to either, or to another link."""

from __future__ import annotations

import numpy as np
import pytest

from problems import panda_ik


@pytest.fixture(scope="module")
def report(quick_report):
    """`cbopt run panda_ik --quick`."""
    return quick_report("run", "panda_ik")


def test_every_link_keeps_the_safety_distance(report):
    _, m = report
    d_s = m["safety_distance_m"]
    for key in ("closest_ball_m", "closest_table_m", "closest_self_m"):
        assert m[key] >= d_s - 1e-3, key
    # the barrier really worked: the arm came to the sphere and to the table
    assert m["closest_ball_m"] <= d_s + 2e-3 and m["closest_table_m"] <= d_s + 2e-3
    assert m["relaxed_steps"] == 0


def test_the_hand_follows_the_target_where_it_is_free(report):
    _, m = report
    assert m["hand_error_median_m"] < 0.04  # a few cm of lag at 10/s behind a 0.17 m/s target
    assert m["hand_error_max_m"] > 0.1  # the dip into the table cannot be followed


def test_the_report_has_the_figure_and_the_animation(report):
    folder, m = report
    assert (folder / panda_ik.FIGURE).stat().st_size > 10_000
    html = (folder / panda_ik.ANIMATION).read_text()
    assert "MeshCat.Viewer" in html and 'src="http' not in html  # offline, self-contained
    assert sorted(m["files"]) == sorted([panda_ik.FIGURE, panda_ik.ANIMATION, "metrics.json"])


def test_the_target_dips_below_the_table_on_one_side_only():
    period = 6.0
    heights = [panda_ik.target_position(t, period)[2] for t in np.linspace(0, period, 61)]
    assert min(heights) < panda_ik.TABLE.height - 0.05
    centre = panda_ik.BALL.pose.translation
    assert panda_ik.target_position(0.0, period)[2] == pytest.approx(centre[2])
    for t in np.linspace(0, period, 13):
        gap = panda_ik.target_position(t, period)[:2] - centre[:2]
        assert np.linalg.norm(gap) == pytest.approx(0.16)

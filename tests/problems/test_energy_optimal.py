"""`cbopt run energy_optimal --quick` end to end: the energy falls on the two-link arm and on
the uBot arm while every subgoal, the goal and the limits hold on the grid (1e-6) and when
re-simulated (1e-3 rad), and the optimised uBot DMP still completes the box task."""

from __future__ import annotations

import itertools
import re

import pytest

from cbopt.errors import InputError
from problems.energy_optimal import Settings

GRID = 1e-6
SIMULATED = 1e-3


@pytest.fixture(scope="module")
def report(quick_report):
    return quick_report("run", "energy_optimal")


def test_the_report_is_written(report):
    folder, m = report
    for name in m["files"]:
        assert (folder / name).stat().st_size > 1000, name
    assert {"two_link_energy.png", "ubot_arm_energy.png", "energy_bars.png",
            "energy_optimal.html", "energy_pareto.png",
            "ubot_arm_loaded_energy.png"} <= set(m["files"])  # fmt: skip


@pytest.mark.parametrize("case", ["two_link", "ubot_arm", "ubot_arm_loaded"])
def test_energy_falls_and_every_constraint_holds_on_the_grid(report, case):
    m = report[1][case]
    assert m["status"] == "optimal"
    assert m["energy_after"] < m["energy_before"]
    assert m["reduction"] == pytest.approx(1 - m["energy_after"] / m["energy_before"])
    assert m["grid_violation_max"] <= GRID
    groups = set(m["grid_violations"])
    assert {"goal position", "goal velocity", "joint limits", "torque limits"} <= groups
    assert set(m["subgoals"]) <= groups


def test_two_link_arm(report):
    m = report[1]["two_link"]
    assert m["reduction"] >= 0.10
    # the default trust region keeps every joint near the learned movement
    assert m["max_deviation_rad"] == 0.3 and m["max_change_rad"] <= 0.3 + GRID
    assert m["subgoals"] == ["via 1 converged"]
    sim = m["simulated"]  # the optimised DMP tracked in the simulator
    assert sim["subgoals"] <= SIMULATED and sim["goal"] <= SIMULATED
    assert sim["joint_limits"] <= SIMULATED and sim["saturation_events"] == 0


def test_ubot_arm_keeps_the_box_task(report):
    m = report[1]["ubot_arm"]
    assert {"pre-grasp", "grasp", "lifted", "placed", "released"} <= set(m["subgoals"])
    assert m["n_holding_subgoals"] > 10 and m["n_tube_subgoals"] > 10  # grip course, tube
    # the joint reference the simulated robot tracked passes every subgoal and ends at the
    # goal (the measured arm differs from it by the squeeze while in contact)
    ref = m["simulated_reference"]
    assert ref["subgoals"] <= SIMULATED and ref["goal"] <= SIMULATED
    assert ref["joint_limits"] <= SIMULATED
    assert m["outcome_before"]["success"]
    after = m["outcome_after"]
    assert after["completed"] and after["lifted_while_held"] and after["placed_while_held"]
    assert after["released"]
    enforced = m["enforced"]  # the optimised DMP with its subgoals enforced
    assert {"grasp", "lifted"} <= set(enforced["reached"])
    assert enforced["outcome"]["placed_while_held"] and enforced["outcome"]["released"]


def test_the_pareto_curve_trades_energy_for_deviation(report):
    points = report[1]["two_link"]["pareto"]
    bounded = [p for p in points if p["max_deviation_rad"] is not None]
    assert len(bounded) >= 4 and points[-1]["max_deviation_rad"] is None
    for p in points:
        assert p["status"] == "optimal"
        if p["max_deviation_rad"] is not None:
            assert p["reached_deviation_rad"] <= p["max_deviation_rad"] + GRID
    cuts = [p["reduction"] for p in points]  # a looser bound never saves less
    assert all(b >= a - 1e-6 for a, b in itertools.pairwise(cuts))
    assert cuts[-1] > cuts[0] > 0


def test_ubot_arm_with_the_box_in_the_dynamics(report):
    """The box's share in the right hand's dynamics while held: the optimised DMP, run in
    the simulator with the real box, still completes the task and costs less there."""
    m = report[1]["ubot_arm_loaded"]
    assert m["payload"]["frame"] == "right_hand" and m["payload"]["payload_kg"] == 0.75
    assert 0 < m["payload"]["start_s"] < m["payload"]["end_s"]
    assert m["n_tube_subgoals"] == 0  # the trust region instead of the tube
    after = m["outcome_after"]
    assert after["max_lift"] >= 0.1 and after["final_offset"] <= 0.02
    assert after["kept_level"] and after["success"]
    assert m["simulated_energy_after"] < m["simulated_energy_before"]


@pytest.mark.parametrize(
    ("changes", "words"),
    [
        ({"via": (0.9,)}, "via"),
        ({"ubot_dt": 0.0}, "ubot_dt"),
        ({"arm_dt": -1e-3}, "arm_dt"),
        ({"tube": (0.0, 0.1)}, "tube spacing"),
        ({"tube": (0.1, float("nan"))}, "tube tol"),
        ({"tube": (0.1,)}, "(spacing, tol)"),
    ],
)
def test_bad_settings(changes, words):
    with pytest.raises(InputError, match=re.escape(words)):
        Settings(**changes)

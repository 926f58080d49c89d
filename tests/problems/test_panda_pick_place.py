"""The Panda pick-and-place end to end: the learned Control Basis program with the gripper,
its DMP, the DMP at a new goal, and the DMP backing off from a ball in the reach's way."""

from __future__ import annotations

import json

import numpy as np
import pytest

import robots
from cbopt.cb.learning import TableEnvironment, learn_program
from cbopt.tasks import panda
from problems import panda_pick_place


@pytest.fixture(scope="module")
def report(quick_report):
    """`cbopt run panda_pick_place --quick`."""
    return quick_report("run", "panda_pick_place")


def test_the_learned_program_picks_lifts_places_and_releases(report):
    _, m = report
    program = m["learning"]["program"]
    assert m["learning"]["greedy_success"] and m["learning"]["success_rate"] == 1.0
    assert program.index("squeeze") < program.index("lift") < program.index("release")
    assert "home" not in program  # the distractor is not used
    outcome = m["cb"]["outcome"]
    assert outcome["max_lift_m"] >= panda.LIFTED and outcome["lifted_while_held"]
    assert outcome["placed_while_held"] and outcome["placement_error_m"] <= 0.02
    assert outcome["released"] and outcome["success"] and m["cb"]["program_completed"]
    assert m["cb"]["squeeze_while_held_n"] == pytest.approx(panda.SQUEEZE_FORCE, rel=0.2)


def test_the_learned_policy_succeeds_live(report):
    """The greedy policy run live in the simulator, the box moved by up to ±1 cm (one
    episode in the quick run)."""
    _, m = report
    assert m["learning"]["live_episodes"] >= 1 and m["learning"]["live_success_rate"] == 1.0


def test_the_dmp_reproduction_completes_the_task(report):
    _, m = report
    outcome = m["dmp"]["outcome"]
    assert outcome["success"], outcome
    assert outcome["max_lift_m"] >= panda.LIFTED and outcome["placement_error_m"] <= 0.02
    assert m["dmp"]["duration_s"] < m["cb"]["duration_s"]  # the CB's pauses are cut
    # the rollout fit reproduces the demonstration, the fingers' step closure included
    # (measured RMSE 2.2e-4, max 6.1e-3; the forcing-term fit missed the fingers by 2.5 cm)
    fit = m["dmp"]
    assert fit["fit_method"] == "rollout" and fit["reproduces"]
    assert fit["reproduction_error_of_span"] <= 0.1
    assert fit["rmse_to_demo_rad"] < 1e-3 and fit["max_error_to_demo_rad"] < 0.02


def test_the_dmp_at_a_new_goal_completes_the_task_there(report):
    """The box 3 cm further along y, the DMP's goal moved there by the hand's inverse
    kinematics: picked up there, lifted ≥ 5 cm, put down there and let go."""
    _, m = report
    new = m["new_goal"]
    outcome = new["outcome"]
    assert outcome["completed"] and outcome["max_lift_m"] >= panda.LIFTED
    assert outcome["placement_error_m"] <= 0.02  # from where the moved box started
    assert new["box_final_m"][1] == pytest.approx(0.03, abs=0.01)


def test_a_blocked_reach_is_detected_and_reversed(report):
    _, m = report
    blocked, removed = m["monitored"]["blocked"], m["monitored"]["removed"]
    assert blocked["detections"] >= 1 and blocked["reversals"] >= 1
    assert blocked["outcome"] == "blocked" and not blocked["task"]["lifted_while_held"]
    assert blocked["reversals"] == m["monitored"]["max_retries"]
    assert removed["detections"] >= 1 and removed["reversals"] >= 1
    assert removed["outcome"] == "completed" and removed["task"]["success"]
    assert removed["first_detection_s"] < m["monitored"]["removed_at_s"]
    for run in (blocked, removed):  # the hand touched the ball first (before the box)
        assert run["first_contact_s"] <= run["first_detection_s"] < 0.5


def test_the_report_files_exist(report):
    out, _ = report
    for name in ("figure_dmp.png", "figure_monitored.png", "learning_curve.png",
                 "panda_pick_place.html", "panda_pick_place_cb.html"):  # fmt: skip
        assert (out / name).stat().st_size > 10_000, name
    metrics = json.loads((out / "metrics.json").read_text())
    assert set(metrics) == {"learning", "cb", "dmp", "new_goal", "monitored", "units"}


def test_the_transition_table_matches_the_simulator():
    """The committed model is the simulator's: replay the learned path live and compare."""
    table = panda_pick_place.load_table()
    actions, success, _ = learn_program(TableEnvironment(table), panda.LEARNING, progress=False)
    assert success
    env = panda_pick_place.environment(robots.load("panda"))
    state = env.reset(np.random.default_rng(0))
    assert state == table.start
    for action in actions:
        step = env.step(action)
        expected = table.outcomes[(state, action)]
        assert step.state == expected.next_state, action
        assert step.done == expected.done
        assert step.info["duration"] == pytest.approx(expected.duration, abs=2e-3)
        state = step.state
    assert step.info["success"]

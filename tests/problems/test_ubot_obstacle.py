"""Error detection and recovery on the uBot box pick-up (report §4.1, Figures 4–6), end to
end: `cbopt run ubot_obstacle --quick` once for the module."""

from __future__ import annotations

import pytest

from problems import ubot_obstacle as problem

K = problem.MONITOR["k"]
RETRIES = problem.REVERSAL.max_retries


@pytest.fixture(scope="module")
def report(quick_report):
    return quick_report("run", "ubot_obstacle")


def kinds(scenario: dict, *wanted: str) -> list[str]:
    return [kind for _, kind in scenario["events"] if kind in wanted]


def test_no_false_alarms_on_the_unobstructed_runs(report):
    _, m = report
    a = m["scenarios"]["a"]
    assert a["outcome"] == "completed" and a["detections"] == 0 and a["task_success"]
    for name, check in m["false_alarm_checks"].items():  # incl. a heavier and a lighter box
        if check["saturated_steps"]:  # the arm could not follow: a detection is a true one
            continue
        assert check["detections"] == 0, name
        assert check["outcome"] == "completed" and check["task_success"], name
    assert m["false_alarm_checks"]["box 1.0 kg"]["saturated_steps"] == 0
    # the same test against the bare DMP state mistakes the squeeze for a blocked arm
    assert m["calibration"]["detections_without_nominal_offset"] >= 1


def test_the_blocked_arm_is_detected_within_k_plus_2_steps(report):
    _, m = report
    c = m["scenarios"]["c"]
    assert c["first_contact"] is not None and c["first_detection"] > c["first_contact"]
    assert 0 < c["delay_steps"] <= K + 2


@pytest.mark.parametrize("key", ["b", "c"])
def test_each_reversal_returns_to_the_state_k_steps_back_and_lets_go(report, key):
    _, m = report
    checks = m["scenarios"][key]["reversal_checks"]
    assert checks
    for check in checks:
        assert check["state_error"] < 1e-3  # rad, at the end of the hold
        assert check["left_hand_force"] == 0.0


def test_obstacle_removed_after_two_back_ups_then_the_task_completes(report):
    _, m = report
    b = m["scenarios"]["b"]
    assert b["reversals"] == 2 and b["outcome"] == "completed" and b["task_success"]
    assert kinds(b, "reversal_end", "obstacle_removed", "completed") == [
        "reversal_end", "reversal_end", "obstacle_removed", "completed"]  # fmt: skip


def test_a_post_never_removed_ends_blocked_after_the_retry_limit(report):
    _, m = report
    c = m["scenarios"]["c"]
    assert c["outcome"] == "blocked" and not c["task_success"]
    assert c["reversals"] == RETRIES and c["detections"] == RETRIES + 1
    assert kinds(c, "reversal_start", "blocked") == ["reversal_start"] * RETRIES + ["blocked"]
    assert kinds(c, "completed") == []


@pytest.mark.parametrize("key", ["b", "c", "e"])
def test_the_counts_add_up(report, key):
    """The figure's bands, the metrics' counts and the events agree: every retry is one
    reversing band and one reversal_end; the back-off after a block is named apart."""
    _, m = report
    s = m["scenarios"][key]
    assert s["reversing_bands"] == s["reversals"] == len(kinds(s, "reversal_end"))
    assert s["retreating_bands"] == s["retreats"] == len(kinds(s, "retreat_end"))
    assert s["retreats"] == (1 if s["outcome"] == "blocked" else 0)
    assert s["detections"] == len(s["detected_by"]) == len(kinds(s, "detected"))


def test_a_force_bound_backs_off_before_the_error_test_would(report):
    """(e): the report's test (the default) lets the hand press on the post until the error
    has risen for k ticks; the force bound backs off once it presses 10 N beyond what the
    unobstructed run felt, held for its window — without a false alarm on that run."""
    _, m = report
    c, e = m["scenarios"]["c"], m["scenarios"]["e"]
    assert set(e["detected_by"]) == {"force"} and set(c["detected_by"]) == {"error"}
    assert e["first_detection"] < c["first_detection"]
    assert e["peak_pressing_before_detection_n"] < c["peak_pressing_before_detection_n"]
    assert e["peak_pressing_before_detection_n"] <= e["force_bound_n"] + 1.0  # + a tick's rise
    assert e["unobstructed_detections_with_the_bound"] == 0
    assert e["outcome"] == "blocked"


def test_deflection_goes_around_the_ball_and_completes(report):
    _, m = report
    d = m["scenarios"]["d"]
    assert d["outcome"] == "completed" and d["task_success"]
    assert d["reversals"] == 0 and d["deflections"] == 1
    assert kinds(d, "deflection_start", "rejoined", "completed") == [
        "deflection_start", "rejoined", "completed"]  # fmt: skip
    assert len(d["contacts"]) == 1  # one contact, then it never touches the ball again
    assert d["min_clearance_after_first_contact"] > 0.0
    assert d["max_clearance_after_first_contact"] > 0.01  # it moved well clear


def test_the_report_files(report):
    folder, m = report
    for name in ("figure4_no_obstacle.png", "figure5_obstacle.png",  # the film strips
                 "figure6_left_shoulder.png", "figure_recovery.png", "ubot_obstacle.html",
                 "ubot_obstacle_deflection.html"):  # fmt: skip
        assert (folder / name).stat().st_size > 5000, name
    assert set(m) >= {"demonstration", "monitor", "calibration", "scenarios"}
    assert set(m["scenarios"]) == {"a", "b", "c", "d", "e"}

"""The main job end to end: learned CB program → demonstration → DMP → execution and
generalisation, on the uBot box task (report §4, Figures 2 and 3)."""

from __future__ import annotations

import json

import numpy as np
import pytest
from matplotlib.colors import to_hex

import robots
from cbopt.cb.learning import Outcome, TableEnvironment, TransitionTable, explore, learn_program
from cbopt.errors import InputError, UnknownNameError
from cbopt.execution.environment import SimulatorEnvironment
from cbopt.tasks import box
from cbopt.tasks.box.task import LIFTED, PLACED, TILT
from problems import ubot_box_pickup


def load_table() -> TransitionTable:
    return TransitionTable.from_json(ubot_box_pickup.TABLE.read_text(),
                                     predicates=box.PREDICATES, actions=box.ACTIONS)  # fmt: skip


def live(robot) -> SimulatorEnvironment:
    return ubot_box_pickup.environment(robot)


@pytest.fixture(scope="module")
def report(quick_report):
    """`cbopt demo --quick`, as `make demo` runs it (small settings)."""
    return quick_report("demo")


def test_the_learned_program_completes_the_box_task(report):
    _, m = report
    outcome = m["cb"]["outcome"]
    assert m["cb"]["success"]
    assert outcome["max_lift"] >= LIFTED and outcome["lifted_while_held"]
    assert outcome["placed_while_held"] and outcome["final_offset"] <= PLACED
    assert outcome["released"]
    program = m["learning"]["program"]
    assert program == ["reach", "squeeze", "lift", "place", "release"]


@pytest.mark.parametrize("run", ["cb", "dmp", "goal+5deg", "time x0.5", "time x1.5"])
def test_the_box_stays_level_while_it_is_carried(report, run):
    """The CB program and every DMP variant: the box within 10° of level from the grasp
    to the release (measured 1.9–2.7°; 43° and 35° before the hands' orientation was held),
    still lifted ≥ 0.1 m and put back within 2 cm."""
    _, m = report
    entry = m["cb"] if run == "cb" else m["executions"][run]
    outcome = entry["outcome"]
    assert entry["max_tilt_deg"] == outcome["max_tilt_deg"] <= np.rad2deg(TILT)
    assert outcome["max_lift"] >= LIFTED and outcome["lifted_while_held"]
    assert outcome["placed_while_held"] and outcome["final_offset"] <= PLACED
    assert entry["success"]


def test_q_learning_converges_to_a_program_that_succeeds(report):
    _, m = report
    assert m["learning"]["greedy_success"]
    assert m["learning"]["success_rate"] >= 0.95  # 20 seeded greedy evaluations


def test_the_learned_policy_succeeds_live_from_perturbed_starts(report):
    """The greedy policy run live in the simulator — not on the cached transition model —
    with the box moved by up to ±1 cm (``evaluate_live``; measured 9 of 10 seeded starts,
    the quick demo runs the first two)."""
    _, m = report
    assert m["learning"]["live_success_rate"] >= 0.5


def test_the_dmp_reproduction_completes_faster_and_smoother(report):
    _, m = report
    run = m["executions"]["dmp"]
    assert run["success"]
    assert m["dmp"]["completion_time_ratio"] < 1.0
    assert m["dmp"]["jerk_dmp"] < m["dmp"]["jerk_demo"]
    assert run["reference_error_max"] < 0.05  # the joint-limit level barely bends it
    # the DMP follows the (re-timed) demonstration but smooths the CB's velocity steps
    # (rollout fit, 50 Gaussians: measured RMSE 2.1e-3 rad, max 0.029 rad)
    assert m["dmp"]["fit_method"] == "rollout" and m["dmp"]["reproduces"]
    assert m["dmp"]["rmse_to_demo"] < 5e-3 and m["dmp"]["max_error_to_demo"] < 0.05


@pytest.mark.parametrize("variant", ["goal+5deg", "time x0.5", "time x1.5"])
def test_generalised_movements_complete(report, variant):
    _, m = report
    run = m["executions"][variant]
    assert run["completed"], run["outcome"]


@pytest.mark.parametrize("variant", ["goal+5deg", "time x0.5", "time x1.5"])
def test_generalised_movements_keep_their_shape(report, variant):
    """The joints go where the unconstrained generalisation goes (to 1e-2 rad at every
    phase); unless the limits slowed it, also with its speed profile."""
    _, m = report
    run = m["executions"][variant]
    assert run["path_deviation_rad"] <= 1e-2
    if run["time_scale"] == 1.0:
        assert run["shape_correlation_to_dmp"] >= 0.95


@pytest.mark.parametrize("variant", ["dmp", "goal+5deg", "time x0.5", "time x1.5"])
def test_every_variant_keeps_the_joint_speed_limits(report, variant):
    """No variant leaves a limit of the 3 rad/s arms; one whose unconstrained rollout asks
    for more has its phase slowed where the limit binds. (Time ×0.5 asked for 5.2 rad/s
    while the re-timing cut the CB's pauses; learned from :data:`cbopt.tasks.box.RETIME`
    it peaks at 0.55 of the limit, measured, and runs as asked.)"""
    _, m = report
    run = m["executions"][variant]
    assert run["peak_speed_over_limit"] <= 1.01 and run["limit_violations"] == 0
    assert max(run["peak_speed_rad_s"].values()) <= 1.01 * max(run["speed_limit_rad_s"].values())
    if run["free_peak_speed_over_limit"] > 1.01:
        assert run["time_scale"] > 1.0  # slowed where needed
        assert run["reference_error_max"] < 0.01  # the joint-limit level no longer bends it
    else:
        assert run["time_scale"] == 1.0


def test_time_scaling_changes_the_duration(report):
    _, m = report
    ex = m["executions"]
    assert ex["time x0.5"]["completion_time"] < ex["dmp"]["completion_time"]
    assert ex["time x1.5"]["completion_time"] > ex["dmp"]["completion_time"]


def test_figures_show_what_their_captions_say(report):
    out, _ = report
    for name in ("figure2_box_dmp.png", "figure3a_goal_offset.png",
                 "figure3b_time_scaling.png", "learning_curve.png",
                 "ubot_box_pickup.html", "ubot_box_pickup_cb.html", "metrics.json"):  # fmt: skip
        assert (out / name).stat().st_size > 500, name
    metrics = json.loads((out / "metrics.json").read_text())
    assert set(metrics) >= {"learning", "cb", "dmp", "executions"}


def test_figures_have_the_reports_panels_and_colours():
    from cbopt.trajectory import Trajectory

    robot = robots.load("ubot")
    t = np.linspace(0, 1, 50)
    demo = Trajectory.from_positions(t, np.tile(t[:, None], (1, 8)))
    slow = Trajectory.from_positions(2 * t, np.tile(t[:, None], (1, 8)))
    figs = ubot_box_pickup.make_figures(
        robot, demo, {"dmp": demo, "goal+5deg": demo, "time x0.5": demo, "time x2": slow}
    )
    top, bottom = figs["figure2_box_dmp"].axes
    assert top.get_ylabel() == "right shoulder pitch [rad]"
    assert bottom.get_ylabel() == "right elbow [rad]" and bottom.get_xlabel() == "time [s]"
    colors = [to_hex(line.get_color()) for line in top.get_lines()[:2]]
    assert colors == [ubot_box_pickup.DEMO_COLOR, ubot_box_pickup.DMP_COLOR]
    (panel,) = figs["figure3b_time_scaling"].axes
    ends = sorted(line.get_xdata()[-1] for line in panel.get_lines()[:3])
    assert np.allclose(ends, [1.0, 1.0, 2.0])  # the ×2 rollout lasts twice as long
    assert len(figs["figure3a_goal_offset"].axes[0].get_lines()) >= 3


def test_the_transition_table_matches_the_simulator():
    """The cached model is the simulator's: replay the learned path live and compare."""
    table = load_table()
    actions, success, _ = learn_program(TableEnvironment(table), box.LEARNING, progress=False)
    assert success
    env = live(robots.load("ubot"))
    state = env.reset(np.random.default_rng(0))
    assert state == table.start
    for action in actions:
        step = env.step(action)
        expected = table.outcomes[(state, action)]
        assert step.state == expected.next_state, action
        assert step.done == expected.done
        state = step.state
    assert step.info["success"]


def test_table_round_trip_and_unknown_pairs():
    table = load_table()
    again = TransitionTable.from_json(table.to_json())
    assert again.outcomes == table.outcomes and again.start == table.start
    assert again.predicates == box.PREDICATES and again.actions == box.ACTIONS
    env = TableEnvironment(TransitionTable(table.start, box.PREDICATES, box.ACTIONS))
    env.reset(np.random.default_rng(0))
    step = env.step("reach")
    assert step.done and not step.info["success"] and step.info["unknown"]
    with pytest.raises(InputError, match="recorded for predicates"):
        TransitionTable.from_json(table.to_json(), predicates=box.PREDICATES[:-1])
    with pytest.raises(InputError, match="not a transition table"):
        TransitionTable.from_json('{"start": "0"}')
    with pytest.raises(InputError, match="one symbol per predicate"):
        TransitionTable(("0",), box.PREDICATES, box.ACTIONS)
    with pytest.raises(UnknownNameError, match="did you mean 'reach'"):
        table.record(table.start, "rech", Outcome(table.start, 0.0, False, False, 0.1))


def test_exploring_one_level_records_every_action_from_the_start():
    """explore() with max_depth=1 simulates each action once from the start: the recorded
    outcomes are those of the committed table (the simulator is deterministic)."""
    table = load_table()
    env = live(robots.load("ubot"))
    first = explore(env, box.PREDICATES, max_depth=1, progress=False)
    assert first.start == table.start and len(first) == len(box.ACTIONS)
    for (state, action), outcome in first.outcomes.items():
        assert outcome.next_state == table.outcomes[(state, action)].next_state, action
        assert outcome.duration == pytest.approx(table.outcomes[(state, action)].duration,
                                                 abs=2e-3)  # fmt: skip


def test_every_goal_controller_reached_its_goal(report):
    """Converged is not reached: each step's goal controllers end within their tolerance."""
    _, m = report
    assert m["cb"]["program_outcome"] == "completed"
    steps = m["cb"]["goal_residuals"]
    assert set(steps) == set(m["learning"]["program"])
    for step, goals in steps.items():
        assert goals and all(g["reached"] for g in goals.values()), step

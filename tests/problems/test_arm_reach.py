"""arm_reach (report Figure 1): the CB demonstration reaches the goal, the DMP reproduces it
with the same start and goal, its simulated execution tracks it, and the report shows it."""

from __future__ import annotations

import json

import numpy as np
import pytest
import umsgpack
from matplotlib.colors import to_rgb

from cbopt import cli
from cbopt.errors import InputError
from cbopt.viz.plots import DEMO_COLOR, DMP_COLOR
from problems import arm_reach

# What "reached", "reproduced" and "tracked" mean here (rad for joints, m for the tip):
TIP_TOLERANCE = 2e-3  # the reach's predicate stops it at about 1 mm (Settings.convergence)
REPRODUCTION_RMSE = 1e-2  # 0.6°, on a motion of about 1.1 rad per joint
GOAL_TOLERANCE = 1e-3  # where the DMP and its execution end, from the CB's final posture
TRACKING_ERROR = 5e-3  # computed-torque tracking of the rollout, worst sample


@pytest.fixture(scope="module")
def result():
    return arm_reach.solve(arm_reach.QUICK)


@pytest.fixture(scope="module")
def metrics(result):
    return arm_reach.measure(result)


def _tip_error(result, q):
    tip = result.robot.frame_position(q, "tip")
    return float(np.linalg.norm((tip - result.target)[[0, 2]]))


def test_the_cb_demonstration_reaches_the_goal_inside_the_margin(result):
    demo = result.demonstration
    assert demo.completed and demo.failure is None
    assert [e.kind for e in demo.controller_events()] == ["start", "converged", "completed"]
    q = demo.trajectory.q
    assert _tip_error(result, q[-1]) < TIP_TOLERANCE
    assert _tip_error(result, q[0]) > 1.0  # it did travel: the tip starts 1.29 m away
    # the joint-limit level kept every joint out of its margin near the limits
    robot, margin = result.robot, result.settings.limit_margin
    lower, upper = robot.lower, robot.upper
    band = margin * (upper - lower)
    assert np.all(q >= lower + band - 1e-3) and np.all(q <= upper - band + 1e-3)


def test_the_dmp_reproduces_the_demonstration_with_its_start_and_goal(result, metrics):
    demo, rollout, cut = result.demonstration.trajectory, result.rollout, result.trimmed
    assert np.array_equal(rollout.q[0], demo.q[0])  # the same start …
    assert np.array_equal(result.dmp.x0, demo.q[0])
    assert np.abs(rollout.q[-1] - demo.q[-1]).max() < GOAL_TOLERANCE  # … and the same goal
    # sample by sample against its demonstration, on the DMP's own clock
    clock = cut.t - cut.t[0]
    for j in range(2):
        error = np.interp(clock, rollout.t, rollout.q[:, j]) - cut.x[:, j]
        rmse = float(np.sqrt(np.mean(error**2)))
        assert rmse < REPRODUCTION_RMSE
        assert metrics["dmp"]["reproduction_rmse_rad"][arm_reach.JOINTS[j]] == pytest.approx(rmse)
    assert _tip_error(result, rollout.q[-1]) < TIP_TOLERANCE
    # the learned movement does not wait for the CB's convergence test, and is smoother
    converged = metrics["cb"]["convergence_time_s"]
    assert result.dmp.tau < converged
    assert metrics["ratios"]["dmp_tau_over_cb_convergence"] == pytest.approx(
        result.dmp.tau / converged
    )
    assert rollout.integrated_squared_jerk() < demo.integrated_squared_jerk()


def test_the_simulated_dmp_execution_tracks_the_rollout(result, metrics):
    execution, rollout = result.execution, result.rollout
    assert execution.n_steps == rollout.n_steps
    assert np.allclose(execution.t, rollout.t)
    error = np.abs(execution.q - rollout.q).max(axis=0)
    assert error.max() < TRACKING_ERROR
    assert metrics["execution"]["tracking_max_error_rad"] == pytest.approx(
        dict(zip(arm_reach.JOINTS, error, strict=True))
    )
    assert np.abs(execution.q[-1] - result.goal).max() < GOAL_TOLERANCE
    assert _tip_error(result, execution.q[-1]) < TIP_TOLERANCE
    assert not execution.events_of("saturation")  # tracked within the effort limits


def test_figure1_shows_what_its_caption_says(result):
    fig = arm_reach.figure(result)
    axes = fig.axes
    assert len(axes) == 2  # one panel per joint
    demo, rollout = result.demonstration.trajectory, result.rollout
    for j, (ax, joint) in enumerate(zip(axes, arm_reach.JOINTS, strict=True)):
        assert ax.get_ylabel() == f"{joint} [rad]"
        assert ax.get_xlabel() in ("", "time [s]")  # shared x axis: labelled at the bottom
        lines = [line for line in ax.get_lines() if len(line.get_xdata()) > 2]
        red = [ln for ln in lines if np.allclose(to_rgb(ln.get_color()), to_rgb(DEMO_COLOR))]
        blue = [ln for ln in lines if np.allclose(to_rgb(ln.get_color()), to_rgb(DMP_COLOR))]
        assert len(red) == 1 and len(blue) == 1
        r, g, b = to_rgb(DEMO_COLOR)
        assert r > 2 * max(g, b)  # red is red …
        r, g, b = to_rgb(DMP_COLOR)
        assert b > 2 * r and b > g  # … and blue is blue
        # the red line is the demonstration, the blue one the DMP, against time in s
        assert np.allclose(red[0].get_xdata(), demo.t) and np.allclose(
            red[0].get_ydata(), demo.q[:, j]
        )
        assert np.allclose(blue[0].get_xdata(), rollout.t) and np.allclose(
            blue[0].get_ydata(), rollout.q[:, j]
        )
    assert axes[-1].get_xlabel() == "time [s]"
    labels = [t.get_text() for t in axes[0].get_legend().get_texts()]
    assert any("demonstration" in s for s in labels) and any("DMP" in s for s in labels)


def test_cbopt_run_writes_the_report(tmp_path, capsys):
    assert cli.main(["run", "arm_reach", "--quick", "--out", str(tmp_path)]) == 0
    out = tmp_path / "arm_reach"
    assert str(out) in capsys.readouterr().out
    assert (out / arm_reach.FIGURE).stat().st_size > 10_000
    html = (out / arm_reach.ANIMATION).read_text()
    assert "MeshCat.Viewer" in html and 'src="http' not in html  # offline, self-contained
    metrics = json.loads((out / "metrics.json").read_text())
    promised = {
        "cb": {"completed", "convergence_time_s", "duration_s", "tip_error_m",
               "integrated_squared_jerk", "settling_time_s"},
        "dmp": {"tau_s", "reproduction_rmse_rad", "final_goal_error_rad", "tip_error_m",
                "integrated_squared_jerk", "settling_time_s"},
        "execution": {"tracking_rmse_rad", "tracking_max_error_rad", "final_goal_error_rad",
                      "tip_error_m", "integrated_squared_jerk"},
        "ratios": {"dmp_tau_over_cb_convergence", "jerk_dmp_over_cb"},
    }  # fmt: skip
    for group, keys in promised.items():
        assert keys <= set(metrics[group]), f"{group} lacks {keys - set(metrics[group])}"
    assert set(metrics["dmp"]["reproduction_rmse_rad"]) == set(arm_reach.JOINTS)
    assert metrics["cb"]["completed"] is True
    assert sorted(metrics["files"]) == sorted([arm_reach.FIGURE, arm_reach.ANIMATION,
                                               "metrics.json"])  # fmt: skip


def test_bad_settings_are_named():
    with pytest.raises(InputError, match="reaches between"):
        arm_reach.check_reachable((2.0, 1.2))
    with pytest.raises(InputError, match="reaches between"):
        arm_reach.check_reachable((0.0, 1.2))  # the shoulder itself
    with pytest.raises(InputError, match="n_basis"):
        arm_reach.Settings(n_basis=1)
    with pytest.raises(InputError, match="dt"):
        arm_reach.Settings(dt=0.0)
    with pytest.raises(InputError, match="target"):
        arm_reach.Settings(target=(0.5, float("nan")))


def test_the_animation_plays_the_demonstration_then_the_dmp(result):
    from viz.test_scene import track_keys  # tests/ is on sys.path

    with arm_reach.scene(result) as view:
        commands = [umsgpack.unpackb(c) for c in view._window.commands()]
    (animation,) = [c for c in commands if c["type"] == "set_animation"]
    clips = {a["path"]: a["clip"] for a in animation["animations"]}
    demo, execution = result.demonstration.trajectory, result.execution
    frames = int(np.floor((demo.duration + 0.5 + execution.t[-1]) * result.settings.fps)) + 1
    tip = next(clip for path, clip in clips.items() if path.endswith("visuals/tip_0"))
    position = next(track for track in tip["tracks"] if track["name"] == ".position")
    assert len(track_keys(position)[0]) == frames
    # the marker of the playing motion is shown: red (CB) first, blue (DMP) at the end
    marker = {name: next(clip for path, clip in clips.items() if path.endswith(f"{name}_tip"))
              for name in ("cb", "dmp")}  # fmt: skip
    for name, first, last in (("cb", True, False), ("dmp", False, True)):
        (visible,) = [t for t in marker[name]["tracks"] if t["name"] == ".visible"]
        flags = track_keys(visible)[1]
        assert flags[0] is first and flags[-1] is last


@pytest.mark.browser
def test_the_animation_renders_in_chromium(result, tmp_path):
    from viz.test_scene import render_in_chromium  # tests/ is on sys.path

    with arm_reach.scene(result) as view:
        html = view.save_html(tmp_path / "arm_reach.html")
    img = render_in_chromium(html, tmp_path / "arm_reach.png")
    r, g, b = img[..., 0], img[..., 1], img[..., 2]
    orange_forearm = (r > 170) & (g > 70) & (g < 170) & (b < 70)
    blue_upper_arm = (b > 110) & (r < 70) & (g < 140)
    for name, mask in [("orange", orange_forearm), ("blue", blue_upper_arm)]:
        assert mask.sum() > 100, f"too few {name} pixels: {mask.sum()}"


def test_the_reach_reached_its_goal(metrics):
    cb = metrics["cb"]
    assert cb["program_outcome"] == "completed"
    assert cb["reach_residual_m"] <= cb["reach_tolerance_m"]

"""Robot drawings: one panel per view, every geometry object drawn, the image not blank."""

from __future__ import annotations

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg

from cbopt.viz.plots import plot_robot, save_figure


def test_plot_robot_draws_every_geometry(ubot, tmp_path):
    fig = plot_robot(ubot, views=("front", "side"))
    axes = fig.axes
    assert [ax.get_title() for ax in axes] == ["front", "side"]
    for ax in axes:
        assert len(ax.patches) == len(ubot.visual_model.geometryObjects)
        assert ax.get_xlabel().endswith("[m]") and ax.get_ylabel() == "z [m]"
    # the front view spans the robot's height and shoulder width
    x0, x1 = axes[0].get_xlim()
    y0, y1 = axes[0].get_ylim()
    assert y1 - y0 >= 0.8 and x1 - x0 >= 0.3
    path = save_figure(fig, tmp_path / "ubot.png")
    assert path.stat().st_size > 10_000


def test_plot_follows_the_configuration(arm):
    q = np.array([0.0, 0.0])  # arm horizontal along +x
    fig = plot_robot(arm, q, views=("side",))
    FigureCanvasAgg(fig).draw()
    (ax,) = fig.axes
    tip_x = max(p.get_xy()[:, 0].max() for p in ax.patches)
    assert tip_x > 1.05  # 0.6 + 0.5 m plus the tip ball


def test_joint_trajectory_plot_draws_each_curve_per_joint():
    from cbopt.trajectory import Event, Trajectory
    from cbopt.viz.plots import DEMO_COLOR, DMP_COLOR, plot_joint_trajectories

    t = np.linspace(0.0, 2.0, 101)
    demo = Trajectory.from_positions(t, np.stack([np.sin(t), t], axis=1))
    fast = Trajectory.from_positions(t / 2, np.stack([np.sin(t), t], axis=1))
    fig = plot_joint_trajectories(
        [("demonstration", demo, DEMO_COLOR, {"linewidth": 4.0, "alpha": 0.5}),
         ("DMP", fast, DMP_COLOR, {"linestyle": "--"})],
        [(0, "shoulder"), (1, "elbow")],
        title="two curves",
        events=[Event(1.0, "converged", "reach")],
        normalise_time=True,
    )  # fmt: skip
    top, bottom = fig.axes
    assert top.get_ylabel() == "shoulder [rad]" and bottom.get_xlabel().startswith("normalised")
    lines = [line for line in top.get_lines() if line.get_label() in ("demonstration", "DMP")]
    assert [line.get_color() for line in lines] == [DEMO_COLOR, DMP_COLOR]
    # the styles keep coinciding curves apart: a wide pale line under a dashed one
    assert lines[0].get_linewidth() == 4.0 and lines[0].get_alpha() == 0.5
    assert lines[1].get_linestyle() == "--"
    assert fig.get_suptitle() == "two curves"
    # time normalisation maps both movements onto [0, 1]
    assert all(np.isclose(line.get_xdata()[-1], 1.0) for line in lines)
    assert np.allclose(lines[0].get_ydata(), demo.q[:, 0])
    # a prismatic joint (a gripper finger) is labelled in metres
    fig = plot_joint_trajectories(
        [("demo", demo, DEMO_COLOR)], [(0, "shoulder"), (1, "finger", "m")], title="units"
    )
    assert [ax.get_ylabel() for ax in fig.axes] == ["shoulder [rad]", "finger [m]"]


def test_learning_curve_plot_shows_the_trailing_success_rate():
    from cbopt.viz.plots import plot_learning_curve

    successes = np.r_[np.zeros(30), np.ones(30)]
    fig = plot_learning_curve(np.where(successes, 10.0, -5.0), successes, window=10)
    rate_axis = fig.axes[1]
    (rate,) = rate_axis.get_lines()
    y = rate.get_ydata()
    assert y[29] == 0.0 and y[-1] == 1.0 and 0 < y[34] < 1
    assert fig.axes[0].get_title().startswith("Q-learning")  # every figure has a title


def test_snapshots_draw_the_robot_and_the_world_at_each_time(ubot):
    from cbopt.sim import Simulator
    from cbopt.viz.plots import plot_snapshots
    from cbopt.world import World

    world = World.ubot_box_task(obstacle=True, obstacle_remove_at=0.05)
    run = Simulator(ubot, world).run(lambda t, s: ubot.gravity(s.q), 0.1)
    fig = plot_snapshots(ubot, run, [0.0, 0.1], world=world, captions=["post", "no post"],
                         title="a strip")  # fmt: skip
    first, second = fig.axes
    assert fig.get_suptitle() == "a strip"
    assert first.get_title() == "t = 0.00 s\npost" and second.get_title().startswith("t = 0.10 s")
    (drawn,) = first.collections
    faces = len(drawn.get_facecolors())
    # the post is gone in the second frame: fewer faces
    assert faces > 500 and len(second.collections[0].get_facecolors()) < faces

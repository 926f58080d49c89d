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

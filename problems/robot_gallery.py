"""Render every project robot: a meshcat HTML scene and a PNG of orthographic views each.

Run with ``python -m problems.robot_gallery`` or ``cbopt run robot_gallery``.
"""

from __future__ import annotations

from pathlib import Path

import robots
from cbopt.viz.plots import plot_robot, save_figure
from cbopt.viz.scene import Scene
from problems import command_line, write_metrics


def run(out_dir: Path, *, quick: bool = False, progress: bool = True) -> dict:
    """Write ``<robot>.html`` and ``<robot>.png`` for each project robot into ``out_dir``."""
    metrics: dict = {}
    for name in robots.PROJECT_ROBOTS:
        robot = robots.load(name)
        with Scene(robot) as scene:
            html = scene.save_html(out_dir / f"{name}.html")
        png = save_figure(plot_robot(robot), out_dir / f"{name}.png")
        metrics[name] = {
            "nq": robot.nq,
            "nv": robot.nv,
            "mass_kg": round(robot.total_mass, 3),
            "groups": {g: list(j) for g, j in robot.groups.items()},
            "frames": list(robot.frames),
            "files": [html.name, png.name],
        }
        if progress:
            print(f"  {name}: {html.name}, {png.name}")
    write_metrics(out_dir, metrics)
    return metrics


def main(argv: list[str] | None = None) -> None:
    command_line("robot_gallery", run, __doc__, argv)


if __name__ == "__main__":
    main()

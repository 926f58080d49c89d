"""Draw the project robots and three of example-robot-data: a meshcat scene and a PNG of
orthographic views each.

The robots are :data:`ROBOTS`: ``two_link_arm`` and ``ubot`` (the project's own) and
``panda``, ``ur5`` and ``talos`` (example-robot-data's; any other of its robots loads by
name too, ``robots.available()`` lists them). Their meshes are sent as compact meshes
(:mod:`cbopt.viz.meshes`), so every page stays under 3 MB.

Run with ``python -m problems.robot_gallery`` or ``cbopt run robot_gallery``.
"""

from __future__ import annotations

from pathlib import Path

import robots
from cbopt.viz.plots import plot_robot, save_figure
from cbopt.viz.scene import Scene
from problems import command_line, write_metrics

#: How long the default run takes (s): ``cbopt run robot_gallery``, measured on a 2-core machine.
RUN_TIME_S = 12.0

#: The robots drawn: the project's own, then example-robot-data's.
ROBOTS = (*robots.PROJECT_ROBOTS, "panda", "ur5", "talos")


def run(out_dir: Path, *, quick: bool = False, progress: bool = True) -> dict:
    """Write ``<robot>.html`` and ``<robot>.png`` for each of :data:`ROBOTS` into
    ``out_dir`` (``quick`` changes nothing: drawing is the whole problem)."""
    metrics: dict = {}
    for name in ROBOTS:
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
            "html_bytes": html.stat().st_size,
        }
        if progress:
            print(f"  {name}: {html.name} ({html.stat().st_size / 1e6:.1f} MB), {png.name}")
    write_metrics(out_dir, metrics, {"nq": "1", "nv": "1"})
    return metrics


def main(argv: list[str] | None = None) -> None:
    command_line("robot_gallery", run, __doc__, argv)


if __name__ == "__main__":
    main()

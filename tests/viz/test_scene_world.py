"""Scenes of a world: the table, the box and the obstacles are drawn, and an animation of a
simulated run moves the box and shows or hides the obstacles (meshcat visible tracks)."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pinocchio as pin
import pytest
import umsgpack
from test_scene import render_in_chromium, track_keys  # tests/viz is on sys.path

from cbopt.errors import UnknownNameError, VisualizationError
from cbopt.sim import Simulator
from cbopt.viz.scene import Scene
from cbopt.world import Box, World


def _commands(scene):
    return [umsgpack.unpackb(c) for c in scene._window.commands()]


@pytest.fixture(scope="module")
def world():
    """The box task with the post, the box held 3 cm above the table (it drops), the post
    removed at t = 0.1 s."""
    task = World.ubot_box_task(obstacle=True, obstacle_remove_at=0.1)
    lifted = pin.SE3(task.box.pose)
    lifted.translation[2] += 0.03
    return replace(task, box=Box(size=task.box.size, mass=task.box.mass, pose=lifted))


@pytest.fixture(scope="module")
def run(ubot, world):
    return Simulator(ubot, world).run(lambda t, s: ubot.gravity(s.q), 0.3)


def test_world_objects_are_drawn(ubot, world):
    scene = Scene(ubot, world=World.ubot_box_task(obstacle=True, obstacle_appear_at=1.0))
    objects = {c["path"] for c in _commands(scene) if c["type"] == "set_object"}
    drawn = ["world/table/top", "world/table/leg_0", "world/table/leg_3", "world/box"]
    drawn += [f"world/left_post/{part}" for part in ("body", "top", "bottom")]  # a capsule
    for path in drawn:
        assert f"/meshcat/{path}" in objects, path
    visible = [c for c in _commands(scene) if c["type"] == "set_property"
               and c["path"] == "/meshcat/world/left_post"]  # fmt: skip
    assert visible[-1]["property"] == "visible" and visible[-1]["value"] is False  # not yet
    box = next(c for c in _commands(scene)
               if c["type"] == "set_transform" and c["path"] == "/meshcat/world/box")  # fmt: skip
    assert np.allclose(np.array(box["matrix"]).reshape(4, 4).T[:3, 3], [0.30, 0.0, 0.28])


def test_animation_moves_the_box_and_hides_the_removed_obstacle(ubot, world, run):
    scene = Scene(ubot, world=world)
    n = scene.animate(run, fps=50)
    assert n == 15
    (anim,) = [c for c in _commands(scene) if c["type"] == "set_animation"]
    clips = {a["path"]: a["clip"] for a in anim["animations"]}
    box_tracks = {t["name"]: track_keys(t) for t in clips["/meshcat/world/box"]["tracks"]}
    heights = box_tracks[".position"][1][:, 2]
    assert len(heights) == n
    assert heights[0] == pytest.approx(0.31) and heights[-1] == pytest.approx(0.28, abs=1e-4)
    assert np.all(np.diff(heights[:4]) < 0) and min(heights) > 0.28 - 5e-4  # falls, lands
    post = {t["name"]: t for t in clips["/meshcat/world/left_post"]["tracks"]}
    track = post[".visible"]
    assert track["type"] == "boolean"
    times, flags = track_keys(track)
    assert flags == [t < 5 for t in times]  # frames 0…4 are before t = 0.1 s
    # the static scene is left at the last frame: post hidden
    last = [c for c in _commands(scene) if c["type"] == "set_property"
            and c["path"] == "/meshcat/world/left_post"][-1]  # fmt: skip
    assert last["value"] is False


def test_show_world_and_bad_input(ubot, world):
    scene = Scene(ubot, world=world)
    scene.show_world(pin.SE3(np.eye(3), np.array([0.3, 0.0, 0.5])), {"left_post": False})
    with pytest.raises(UnknownNameError):
        scene.show_world(present={"nothing": True})
    with pytest.raises(VisualizationError, match="no world"):
        Scene(ubot).show_world(present={"left_post": True})
    with pytest.raises(VisualizationError, match="no box"):
        Scene(ubot, world=World.two_link_arm_obstacle()).show_world(pin.SE3.Identity())


def _colour_pixels(img):
    r, g, b = img[..., 0], img[..., 1], img[..., 2]
    return {
        "table": ((r > 120) & (r < 190) & (g > 80) & (g < 140) & (b > 40) & (b < 100)).sum(),
        "box": ((r > 150) & (g > 120) & (g < 200) & (b > 60) & (b < 130) & (r - b > 60)).sum(),
        "post": ((b > 100) & (r > 70) & (r < 150) & (g < 90)).sum(),
    }


@pytest.mark.browser
def test_chromium_renders_the_box_task(ubot, tmp_path):
    world = World.ubot_box_task(obstacle=True)
    with Scene(ubot, world=world) as scene:
        shown = scene.save_html(tmp_path / "task.html")
        scene.show_world(present={"left_post": False})
        hidden = scene.save_html(tmp_path / "hidden.html")
    with_post = _colour_pixels(render_in_chromium(shown, tmp_path / "task.png"))
    without = _colour_pixels(render_in_chromium(hidden, tmp_path / "hidden.png"))
    assert with_post["table"] > 2000 and with_post["box"] > 1000, with_post
    assert with_post["post"] > 200, with_post
    assert without["post"] < 20 and without["box"] > 1000, without

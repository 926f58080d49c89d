"""meshcat scenes: offline HTML export, animations, the live server's life cycle, and a
headless-Chromium rendering of the saved uBot page."""

from __future__ import annotations

import os
import shutil
import subprocess

import numpy as np
import pinocchio as pin
import pytest
import umsgpack
from PIL import Image

from cbopt.errors import ShapeError, UnknownNameError
from cbopt.trajectory import Trajectory
from cbopt.viz.scene import Scene


def _commands(scene):
    return [umsgpack.unpackb(c) for c in scene._window.commands()]


def test_html_is_self_contained(ubot, tmp_path):
    with Scene(ubot) as scene:
        path = scene.save_html(tmp_path / "sub" / "ubot.html")
    text = path.read_text()
    assert text.startswith("<!DOCTYPE html>")
    assert "MeshCat.Viewer" in text and "handle_command_bytearray" in text
    assert 'src="http' not in text  # nothing loaded from outside
    kinds = [c["type"] for c in _commands(scene)]
    objects = [c["path"] for c in _commands(scene) if c["type"] == "set_object"]
    assert kinds.count("set_object") == len(ubot.visual_model.geometryObjects) + len(
        ubot.collision_model.geometryObjects
    )
    assert any(p.endswith("visuals/left_hand_0") for p in objects)


def test_show_moves_the_robot(ubot):
    scene = Scene(ubot)

    def hand_transform():
        (cmd,) = [
            c for c in _commands(scene)
            if c["type"] == "set_transform" and c["path"].endswith("visuals/left_hand_0")
        ]  # fmt: skip
        return np.array(cmd["matrix"]).reshape(4, 4).T

    q = ubot.q0
    scene.show(q)
    assert np.allclose(hand_transform()[:3, 3], ubot.frame_position(q, "left_hand"))
    q[ubot.q_indices("left_shoulder_pitch")] = 1.2
    scene.show(q)
    assert np.allclose(hand_transform()[:3, 3], ubot.frame_position(q, "left_hand"))
    with pytest.raises(ShapeError):
        scene.show(np.zeros(3))


def test_animation_records_every_frame(arm):
    t = np.linspace(0.0, 2.0, 2001)
    q = np.stack([np.sin(t), 0.5 * t], axis=1)
    trajectory = Trajectory.from_positions(t, q)
    scene = Scene(arm)
    n = scene.animate(trajectory, fps=25)
    assert n == 51
    (anim,) = [c for c in _commands(scene) if c["type"] == "set_animation"]
    clips = {a["path"]: a["clip"] for a in anim["animations"]}
    tip = next(clip for path, clip in clips.items() if path.endswith("visuals/tip_0"))
    position = next(track for track in tip["tracks"] if track["name"] == ".position")
    assert len(position["keys"]) == n
    # frame k shows the sample at time k / fps
    k = 30
    i = int(np.argmin(np.abs(t - k / 25)))
    assert np.allclose(position["keys"][k]["value"], arm.frame_position(q[i], "tip"))


def _visual_positions(scene, robot, n_frames):
    """Per visual geometry of ``robot``: its animated world positions, ``(n_frames, 3)``."""
    (anim,) = [c for c in _commands(scene) if c["type"] == "set_animation"]
    out = {}
    for item in anim["animations"]:
        name = item["path"].rsplit("/", 1)[-1]
        (track,) = [tr for tr in item["clip"]["tracks"] if tr["name"] == ".position"]
        assert len(track["keys"]) == n_frames
        out[name] = np.array([key["value"] for key in track["keys"]])
    assert set(out) >= {g.name for g in robot.visual_model.geometryObjects}
    return out


def _placements(robot, q):
    """World positions of every visual geometry at ``q`` (Pinocchio, not the scene)."""
    data, geom_data = robot.model.createData(), robot.visual_model.createData()
    pin.updateGeometryPlacements(robot.model, data, robot.visual_model, geom_data, q)
    return {
        g.name: geom_data.oMg[i].translation.copy()
        for i, g in enumerate(robot.visual_model.geometryObjects)
    }


def test_an_arm_trajectory_animates_with_its_group_named(panda):
    t = np.linspace(0.0, 1.0, 101)
    arm = panda.select("arm", panda.q0) + np.outer(
        np.sin(np.pi * t), [0.6, -0.4, 0.5, 0.7, 0.3, 0.5, 0.8]
    )
    trajectory = Trajectory.from_positions(t, arm)  # 7 columns: a DMP rollout of the arm
    opened = panda.expand("gripper", [0.04, 0.04])
    finger = []
    for base, fingers in ((None, panda.q0[7:]), (opened, [0.04, 0.04])):
        scene = Scene(panda)
        n = scene.animate(trajectory, fps=20, group="arm", base=base)
        assert n == 21
        shown = _visual_positions(scene, panda, n)
        for k in (0, 7, 10, 20):  # frame k shows sample 5 k, the fingers at the base
            expected = _placements(panda, np.r_[arm[5 * k], fingers])
            for name, position in expected.items():
                assert np.allclose(shown[name][k], position, atol=1e-9), (name, k)
        assert np.linalg.norm(shown["panda_hand_0"][10] - shown["panda_hand_0"][0]) > 0.1
        finger.append(shown["panda_leftfinger_0"] - shown["panda_hand_0"])
    # the left finger slides 0.039 m further out in every frame: 0.04 m (base) vs 0.001 (q0)
    assert np.allclose(np.linalg.norm(finger[1] - finger[0], axis=1), 0.039, atol=1e-9)


def test_a_part_trajectory_without_its_group_is_refused(panda):
    t = np.linspace(0.0, 1.0, 11)
    trajectory = Trajectory.from_positions(t, np.zeros((11, 7)))
    scene = Scene(panda)
    with pytest.raises(ShapeError) as info:
        scene.animate(trajectory)
    message = str(info.value)
    assert "7 columns but panda has nq = 9" in message and "pass group=" in message
    assert "groups of 7: arm, chain_panda_joint7" in message
    with pytest.raises(
        ShapeError, match=r"expected 2 \(the q coordinates of group='gripper'\) or 9"
    ):
        scene.animate(trajectory, group="gripper")
    with pytest.raises(UnknownNameError, match="did you mean 'arm'"):
        scene.animate(trajectory, group="arms")
    full = Trajectory.from_positions(t, np.tile(panda.q0, (11, 1)))
    assert scene.animate(full, group="arm", fps=10) == 11  # full configurations still do


def test_live_server_is_ended(ubot):
    scene = Scene(ubot, server=True)
    server = scene.server
    assert server is not None and server.alive
    assert scene.url == server.web_url and scene.url.startswith("http://")
    assert server.process.poll() is None
    scene.close()
    assert server.process.poll() is not None and not server.alive
    assert scene.server is None and scene.url is None
    scene.close()  # twice is fine


def test_live_server_is_ended_on_error(ubot):
    with pytest.raises(RuntimeError), Scene(ubot, server=True) as scene:
        proc = scene.server.process
        raise RuntimeError("user code failed")
    assert proc.poll() is not None


def _chromium() -> str | None:
    path = shutil.which("chromium") or shutil.which("chromium-browser")
    if path is None and os.environ.get("CBOPT_REQUIRE_BROWSER"):
        pytest.fail("CBOPT_REQUIRE_BROWSER is set but no chromium is installed")
    return path


def render_in_chromium(html_path, png_path):
    """Screenshot a local page with headless Chromium (software WebGL)."""
    chromium = _chromium()
    if chromium is None:
        pytest.skip("chromium is not installed (.ci/run installs it)")
    subprocess.run(
        [
            chromium, "--headless", "--no-sandbox", "--disable-gpu",
            "--use-angle=swiftshader", "--enable-unsafe-swiftshader",
            "--disable-background-networking", "--disable-component-update",
            "--disable-sync", "--no-first-run", f"--user-data-dir={png_path.parent / 'profile'}",
            f"--screenshot={png_path}", "--window-size=800,600",
            "--virtual-time-budget=5000", f"file://{html_path}",
        ],
        check=True, capture_output=True, timeout=120,
    )  # fmt: skip
    return np.asarray(Image.open(png_path).convert("RGB")).astype(int)


@pytest.mark.browser
def test_chromium_renders_the_ubot(ubot, tmp_path):
    with Scene(ubot) as scene:
        html = scene.save_html(tmp_path / "ubot.html")
    img = render_in_chromium(html, tmp_path / "ubot.png")
    assert img.shape == (600, 800, 3)
    assert img.reshape(-1, 3).std(axis=0).max() > 10  # not one flat colour
    r, g, b = img[..., 0], img[..., 1], img[..., 2]
    red_hands = (r > 120) & (g < 70) & (b < 70)
    orange_arms = (r > 170) & (g > 70) & (g < 170) & (b < 70)
    blue_head = (b > 110) & (r < 70) & (g < 140)
    for name, mask in [("red", red_hands), ("orange", orange_arms), ("blue", blue_head)]:
        assert mask.sum() > 100, f"too few {name} pixels: {mask.sum()}"

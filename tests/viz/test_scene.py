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

from cbopt.dmp import Subgoal
from cbopt.errors import ShapeError, UnknownNameError, VisualizationError
from cbopt.sim import SimTrajectory
from cbopt.trajectory import Trajectory
from cbopt.viz.meshes import cluster_vertices, vertex_normals
from cbopt.viz.scene import ForceArrows, Scene


def _commands(scene):
    return [umsgpack.unpackb(c) for c in scene._window.commands()]


def track_keys(track) -> tuple[np.ndarray, list | np.ndarray]:
    """A recorded animation track's key times and values (one row per key), unpacked from
    the float32 arrays the scene stores them in; boolean tracks keep a list."""
    times = np.frombuffer(track["times"].data, dtype=np.float32)
    if track["type"] == "boolean":
        return times, track["values"]
    return times, np.frombuffer(track["values"].data, dtype=np.float32).reshape(times.size, -1)


def test_html_is_self_contained(ubot, tmp_path):
    with Scene(ubot) as scene:
        path = scene.save_html(tmp_path / "sub" / "ubot.html")
    text = path.read_text()
    assert text.startswith("<!DOCTYPE html>")
    assert "MeshCat.Viewer" in text and "handle_command_bytearray" in text
    assert 'src="http' not in text  # nothing loaded from outside
    objects = [c["path"] for c in _commands(scene) if c["type"] == "set_object"]
    robot = [p for p in objects if p.startswith("/meshcat/ubot/")]
    assert len(robot) == len(ubot.visual_model.geometryObjects)  # no hidden collision copies
    assert any(p.endswith("visuals/left_hand_0") for p in objects)
    assert "/meshcat/floor" in objects
    with Scene(ubot, show_collisions=True) as scene:
        drawn = [c["path"] for c in _commands(scene) if c["type"] == "set_object"]
    assert sum(p.startswith("/meshcat/ubot/collisions/") for p in drawn) == len(
        ubot.collision_model.geometryObjects
    )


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
    times, values = track_keys(position)
    assert len(times) == n and np.allclose(times, np.arange(n))  # keys at frame numbers
    # frame k shows the sample at time k / fps
    k = 30
    i = int(np.argmin(np.abs(t - k / 25)))
    assert np.allclose(values[k], arm.frame_position(q[i], "tip"), atol=1e-6)  # float32


def _visual_positions(scene, robot, n_frames):
    """Per visual geometry of ``robot``: its animated world positions, ``(n_frames, 3)``."""
    (anim,) = [c for c in _commands(scene) if c["type"] == "set_animation"]
    out = {}
    for item in anim["animations"]:
        name = item["path"].rsplit("/", 1)[-1]
        (track,) = [tr for tr in item["clip"]["tracks"] if tr["name"] == ".position"]
        times, values = track_keys(track)
        assert len(times) == n_frames
        out[name] = values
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
                assert np.allclose(shown[name][k], position, atol=1e-6), (name, k)
        assert np.linalg.norm(shown["panda_hand_0"][10] - shown["panda_hand_0"][0]) > 0.1
        finger.append(shown["panda_leftfinger_0"] - shown["panda_hand_0"])
    # the left finger slides 0.039 m further out in every frame: 0.04 m (base) vs 0.001 (q0)
    assert np.allclose(np.linalg.norm(finger[1] - finger[0], axis=1), 0.039, atol=1e-6)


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


def test_markers_paths_and_force_arrows_are_drawn(ubot):
    scene = Scene(ubot)
    scene.add_marker("target", [0.35, 0.15, 0.75])
    subgoal = Subgoal(1.0, ubot.select("arms", ubot.q0), 0.01, name="grasp")
    scene.add_subgoals([subgoal], ("left_hand", "right_hand"), group="arms")
    scene.add_path("line", [[0, 0, 0], [0.1, 0, 0], [0.1, 0.1, 0]])
    scene.show(ubot.q0, forces={"left_hand": [0.0, 0.0, 20.0], "right_hand": [0.0, 0.0, 0.1]})
    commands = _commands(scene)
    objects = {c["path"] for c in commands if c["type"] == "set_object"}
    for path in ("markers/target", "subgoals/grasp/left_hand", "subgoals/grasp/right_hand",
                 "paths/line", "forces/left_hand/shaft", "forces/left_hand/head"):  # fmt: skip
        assert f"/meshcat/{path}" in objects, path
    transforms = {c["path"]: np.array(c["matrix"]).reshape(4, 4).T for c in commands
                  if c["type"] == "set_transform"}  # fmt: skip
    hand = ubot.frame_position(ubot.q0, "right_hand")
    assert np.allclose(transforms["/meshcat/subgoals/grasp/right_hand"][:3, 3], hand)
    arrow = transforms["/meshcat/forces/left_hand"]
    assert np.allclose(arrow[:3, 3], ubot.frame_position(ubot.q0, "left_hand"))
    assert np.allclose(arrow[:3, 1], [0.0, 0.0, 1.0])  # the arrow's y axis along F
    assert transforms["/meshcat/forces/left_hand/shaft"][1, 1] == pytest.approx(0.2)  # 0.01 m/N
    visible = {c["path"]: c["value"] for c in commands
               if c["type"] == "set_property" and c["property"] == "visible"}  # fmt: skip
    assert visible["/meshcat/forces/left_hand"] and not visible["/meshcat/forces/right_hand"]
    with pytest.raises(UnknownNameError):
        scene.show(ubot.q0, forces={"nose": [0.0, 0.0, 1.0]})
    with pytest.raises(VisualizationError, match="#rrggbb"):
        scene.add_marker("bad", [0, 0, 0], color="green")


def test_an_animation_draws_the_contact_forces_when_asked(ubot):
    t = np.linspace(0.0, 1.0, 101)
    q = np.tile(ubot.q0, (t.size, 1))
    force = np.outer(t, [0.0, 10.0, 0.0])  # 0 … 10 N along y
    zeros = np.zeros((t.size, ubot.nv))
    run = SimTrajectory(t, q, zeros, zeros, tau=zeros, saturated=zeros > 0,
                        contact_forces={"left_hand": force})  # fmt: skip
    for forces, drawn in ((False, False), (ForceArrows(scale=0.02, min_force=1.0), True)):
        scene = Scene(ubot)
        n = scene.animate(run, fps=10, forces=forces)
        (anim,) = [c for c in _commands(scene) if c["type"] == "set_animation"]
        clips = {a["path"]: a["clip"] for a in anim["animations"]}
        assert ("/meshcat/forces/left_hand/shaft" in clips) is drawn
    shaft = clips["/meshcat/forces/left_hand/shaft"]["tracks"]
    tracks = {tr["name"]: track_keys(tr) for tr in shaft}
    frames, scales = tracks[".scale"]  # keys in the frames that show the arrow
    assert np.allclose(scales[:, 1], 0.02 * force[10 * frames.astype(int), 1], atol=1e-6)
    shown = track_keys(next(tr for tr in clips["/meshcat/forces/left_hand"]["tracks"]
                            if tr["name"] == ".visible"))[1]  # fmt: skip
    assert shown == [f >= 1.0 for f in force[::10, 1]] and len(shown) == n


def test_mesh_files_are_sent_compact(panda):
    # each Panda page was 15 MB (its Collada files as text); a 12 s animation included
    t = np.linspace(0.0, 12.0, 12001)
    arm = panda.select("arm", panda.q0) + np.outer(np.sin(np.pi * t / 12), np.full(7, 0.5))
    with Scene(panda) as scene:
        scene.animate(Trajectory.from_positions(t, arm), group="arm")
        size = len(scene.html().encode())
    assert size <= 3_000_000, f"{size / 1e6:.1f} MB"
    with Scene(panda, mesh_cell=None) as scene:  # the files as they are
        assert len(scene.html().encode()) > 10_000_000


def test_vertex_clustering_keeps_the_shape_and_both_faces_of_a_thin_wall():
    # a 1 mm thick plate, 10 × 10 cm, each face a 21 × 21 grid of vertices
    u = np.linspace(0.0, 0.1, 21)
    grid = np.array([(x, y) for x in u for y in u])
    faces, vertices = [], []
    for z, up in ((0.0, False), (1e-3, True)):
        start = len(vertices)
        vertices += [(x, y, z) for x, y in grid]
        for i in range(20):
            for j in range(20):
                a, b, c, d = (start + 21 * i + j, start + 21 * (i + 1) + j,
                              start + 21 * (i + 1) + j + 1, start + 21 * i + j + 1)  # fmt: skip
                quad = [(a, b, c), (a, c, d)] if up else [(a, c, b), (a, d, c)]
                faces += quad
    merged, triangles = cluster_vertices(np.array(vertices), np.array(faces), 0.02)
    assert len(triangles) < len(faces) / 10
    normals = vertex_normals(merged, triangles)
    assert np.isclose(np.abs(normals[:, 2]), 1.0).all()  # each face keeps its own vertices
    assert {round(z, 4) for z in merged[:, 2]} == {0.0, 0.001}


def _marker_pixels(img):
    r, g, b = img[..., 0], img[..., 1], img[..., 2]
    return {
        "green target": (g > 120) & (r < 90) & (b < 90),
        "cyan subgoal": (g > 130) & (b > 150) & (r < 90),
        "magenta force": (r > 150) & (b > 140) & (g < 90),
    }


@pytest.mark.browser
def test_chromium_renders_markers_forces_and_the_floor_under_the_robot(ubot, tmp_path):
    q = ubot.q0
    reach = q.copy()
    reach[ubot.q_indices("right_shoulder_pitch")] = 1.0  # the right hand forwards, up
    with Scene(ubot) as scene:
        scene.add_marker("target", [0.35, 0.15, 0.75], radius=0.03)
        scene.add_subgoals([Subgoal(1.0, ubot.select("arms", reach), 0.01, name="reach")],
                           "right_hand", group="arms", radius=0.03)  # fmt: skip
        scene.show(q, forces={"left_hand": [0.0, 0.0, 20.0], "right_hand": [0.0, -20.0, 0.0]})
        html = scene.save_html(tmp_path / "marked.html")
    img = render_in_chromium(html, tmp_path / "marked.png")
    for name, mask in _marker_pixels(img).items():
        assert mask.sum() > 80, f"too few {name} pixels: {mask.sum()}"
    r, g, b = img[..., 0], img[..., 1], img[..., 2]
    wheels = (r < 60) & (g < 60) & (b < 70)
    rows, cols = np.nonzero(wheels)
    bottom = rows.max()  # the wheels' lowest pixel row
    neutral = (np.abs(r - g) < 12) & (np.abs(g - b) < 16) & (r > 110) & (r < 175)
    grid = neutral & (np.arange(img.shape[0])[:, None] > bottom + 3)
    under = grid[:, cols.min() - 100 : cols.max() + 100]
    assert under.sum() > 300, f"{under.sum()} floor-grid pixels below the wheels"

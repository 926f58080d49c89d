"""World objects: validation, coal geometry, overlap checks and the ready-made worlds."""

from __future__ import annotations

import coal
import numpy as np
import pinocchio as pin
import pytest

from cbopt.errors import InputError, NonFiniteError, UnknownNameError
from cbopt.world import Box, Floor, Obstacle, Table, World, as_pose, signed_distance


def test_pose_inputs():
    assert np.allclose(as_pose([1, 2, 3]).translation, [1, 2, 3])
    M = np.eye(4)
    M[:3, 3] = [0.1, 0.2, 0.3]
    assert np.allclose(as_pose(M).homogeneous, M)
    R = pin.utils.rotate("z", 0.3)
    assert np.allclose(as_pose(pin.SE3(R, np.zeros(3))).rotation, R)
    with pytest.raises(InputError, match="orthonormal"):
        as_pose(np.diag([2.0, 1, 1, 1]))
    with pytest.raises(InputError, match="reflection"):
        as_pose(np.diag([-1.0, 1, 1, 1]))
    with pytest.raises(InputError, match="SE3"):
        as_pose([1, 2])
    with pytest.raises(NonFiniteError):
        as_pose([1.0, np.nan, 0.0])


@pytest.mark.parametrize(
    ("shape", "dims", "kind", "volume"),
    [
        ("sphere", (0.1,), coal.Sphere, 4 / 3 * np.pi * 0.1**3),
        ("box", (0.1, 0.2, 0.3), coal.Box, 0.006),
        ("capsule", (0.1, 0.4), coal.Capsule, np.pi * 0.01 * 0.4 + 4 / 3 * np.pi * 0.001),
    ],
)
def test_obstacle_geometry(shape, dims, kind, volume):
    obstacle = Obstacle(f"o_{shape}", shape, dims, [0.0, 0.0, 1.0])
    geometry = obstacle.geometry()
    assert isinstance(geometry, kind)
    assert geometry.computeVolume() == pytest.approx(volume, rel=1e-9)


def test_obstacle_validation():
    with pytest.raises(UnknownNameError, match="cone"):
        Obstacle("o", "cone", (0.1,), [0, 0, 0])
    with pytest.raises(InputError, match="radius"):
        Obstacle.sphere("o", -0.1, [0, 0, 0])
    with pytest.raises(InputError, match="needs dims"):
        Obstacle("o", "box", (0.1, 0.2), [0, 0, 0])
    with pytest.raises(InputError, match="remove_at"):
        Obstacle.sphere("o", 0.1, [0, 0, 0], appear_at=2.0, remove_at=1.0)
    with pytest.raises(InputError, match="appear_at"):
        Obstacle.sphere("o", 0.1, [0, 0, 0], appear_at=-1.0)
    with pytest.raises(InputError, match="name"):
        Obstacle.sphere("", 0.1, [0, 0, 0])
    with pytest.raises(InputError, match="color"):
        Obstacle.sphere("o", 0.1, [0, 0, 0], color=(1, 0, 0))
    with pytest.raises(InputError, match="friction"):
        Obstacle.sphere("o", 0.1, [0, 0, 0], friction=-0.1)


def test_obstacle_schedule():
    always = Obstacle.sphere("a", 0.1, [0, 0, 0])
    window = Obstacle.sphere("w", 0.1, [0, 0, 0], appear_at=1.0, remove_at=2.0)
    assert always.present_at(0.0) and always.present_at(1e6)
    assert [window.present_at(t) for t in (0.0, 0.99, 1.0, 1.5, 2.0, 3.0)] == [
        False, False, True, True, False, False,
    ]  # fmt: skip


def test_table_and_box():
    table = Table(height=0.5, size=(0.4, 0.6), position=(1.0, 0.2), thickness=0.04)
    assert np.allclose(table.pose.translation, [1.0, 0.2, 0.48])
    assert table.dims == (0.4, 0.6, 0.04)
    assert len(table.legs()) == 4
    box = Box.on(table, (1.0, 0.2), size=(0.1, 0.2, 0.3), mass=2.0, yaw=0.4)
    assert box.pose.translation[2] == pytest.approx(0.65)
    assert signed_distance(box, table) == pytest.approx(0.0, abs=1e-9)
    inertia = box.inertia()
    assert inertia.mass == 2.0
    assert np.allclose(np.diag(inertia.inertia), 2.0 / 12 * np.array([0.13, 0.1, 0.05]))
    with pytest.raises(InputError, match="mass"):
        Box(mass=0.0)
    with pytest.raises(InputError, match="thickness"):
        Table(height=0.02, thickness=0.05)


def test_world_rejects_overlaps_and_duplicates():
    table = Table()
    with pytest.raises(InputError, match="box starts inside table"):
        World(table=table, box=Box(pose=[0.36, 0.0, 0.27]))
    with pytest.raises(InputError, match="inside floor"):
        World(box=Box(pose=[0.0, 0.0, 0.05]))
    inside = Obstacle.sphere("ball", 0.05, [0.36, 0.0, 0.28])
    box = Box.on(table, (0.36, 0.0))
    with pytest.raises(InputError, match="inside ball"):
        World(table=table, box=box, obstacles=(inside,))
    later = Obstacle.sphere("ball", 0.05, [0.36, 0.0, 0.28], appear_at=1.0)
    World(table=table, box=box, obstacles=(later,))  # only checked when it appears
    with pytest.raises(InputError, match="unique"):
        World(obstacles=(Obstacle.sphere("a", 0.1, [0, 0, 1]),) * 2)
    with pytest.raises(InputError, match="unique"):
        World(obstacles=(Obstacle.sphere("floor", 0.1, [0, 0, 1]),))
    with pytest.raises(InputError, match="Obstacle"):
        World(obstacles=("not an obstacle",))


def test_world_objects_and_queries():
    world = World.ubot_box_task(obstacle=True, obstacle_remove_at=2.0)
    names = [o.name for o in world.objects()]
    assert names == ["table", "box", "left_post", "floor"]
    assert [o.name for o in world.fixed_objects()] == ["table", "left_post", "floor"]
    assert world.obstacle("left_post").remove_at == 2.0
    with pytest.raises(UnknownNameError):
        world.obstacle("nope")
    assert world.without_obstacles().obstacles == ()
    extra = world.with_obstacles([Obstacle.sphere("s", 0.02, [1.0, 1.0, 1.0])])
    assert [o.name for o in extra.obstacles] == ["left_post", "s"]
    assert isinstance(World().floor, Floor) and World(floor=None).objects() == ()


def test_ubot_box_task_layout():
    world = World.ubot_box_task(obstacle=True)
    box, table, post = world.box, world.table, world.obstacles[0]
    assert box.mass == 1.5
    assert box.pose.translation[2] - box.size[2] / 2 == pytest.approx(table.height)
    # the post stands on the table, beside the box's left (+y) face
    assert signed_distance(post, table) == pytest.approx(0.0, abs=1e-9)
    assert 0.0 < signed_distance(post, box) < 0.04
    assert post.pose.translation[1] > box.pose.translation[1]


def test_two_link_arm_world():
    world = World.two_link_arm_obstacle(position=(0.8, 0.7), radius=0.1, remove_at=1.0)
    (sphere,) = world.obstacles
    assert sphere.shape == "sphere" and sphere.dims == (0.1,)
    assert np.allclose(sphere.pose.translation, [0.8, 0.0, 0.7])
    assert sphere.remove_at == 1.0 and world.box is None

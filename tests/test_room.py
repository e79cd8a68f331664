"""A user's own room (epivs_mj.world.room): the robot attached, World(scene=path), and each
RoomError (one line naming what is missing)."""

from __future__ import annotations

import math
from pathlib import Path

import cv2
import mujoco
import numpy as np
import pytest

from epivs_mj.geometry import Camera, Pose
from epivs_mj.world import room
from epivs_mj.world.physics import CAMERA_HEIGHT, World, scene_path
from epivs_mj.world.room import RoomError, check_start, count_keypoints, robot_in_room

DATA = Path(__file__).resolve().parent / "data"
MINIMAL = DATA / "minimal_room.xml"


def room_texture(seed: int = 2024, size: int = 256) -> np.ndarray:
    """BGR uint8 (size, size, 3): random rectangles, discs and letters on a grey ground, drawn
    without anti-aliasing (the same pixels on every machine); tests/data/minimal_room_texture.png
    is ``room_texture()``."""
    rng = np.random.default_rng(seed)
    img = np.full((size, size, 3), 128, np.uint8)
    for _ in range(60):
        col = tuple(int(v) for v in rng.integers(0, 256, 3))
        x, y = (int(v) for v in rng.integers(0, size, 2))
        s = int(rng.integers(6, size // 6))
        if rng.random() < 0.5:
            cv2.rectangle(img, (x, y), (x + s, y + int(rng.integers(4, s + 1))), col, -1)
        else:
            cv2.circle(img, (x, y), s // 2, col, -1)
    for _ in range(12):
        col = tuple(int(v) for v in rng.integers(0, 256, 3))
        text = "".join(rng.choice(list("ABCDEFGHKMNPRSTWXYZ23456789"), 3))
        org = (int(rng.integers(0, size - 60)), int(rng.integers(20, size)))
        cv2.putText(img, text, org, cv2.FONT_HERSHEY_SIMPLEX, 0.8, col, 2, cv2.LINE_8)
    return img


def room_text(walls: str = "", *, light: bool = True, floor: bool = True,
              texture: str | None = "tex.png", extra: str = "") -> str:
    """MJCF of a small room: a floor, a light and ``walls`` (geoms); a material "tex" with the
    image ``texture`` (none if None)."""
    asset = (f'<texture name="tex" type="2d" file="{texture}"/>'
             '<material name="tex" texture="tex" texrepeat="1 1"/>' if texture else "")
    head = '<headlight ambient="0.5 0.5 0.5" diffuse="0.3 0.3 0.3"/>' if light else \
        '<headlight ambient="0 0 0" diffuse="0 0 0"/>'
    sun = '<light name="sun" directional="true" dir="0 0 -1"/>' if light else ""
    ground = '<geom name="floor" type="plane" size="6 6 1"/>' if floor else ""
    return (f'<mujoco model="test room"><visual>{head}</visual><asset>{asset}</asset>'
            f'<worldbody>{sun}{ground}{walls}</worldbody>{extra}</mujoco>')


#: A textured wall 3 m ahead of the target, facing it, and one on its left.
WALLS = ('<geom name="front" type="box" pos="3 0 1" size="0.05 2.5 1" material="tex"/>'
         '<geom name="left" type="plane" pos="0 2 1" xyaxes="1 0 0 0 0 1" size="3 1 3" '
         'material="tex"/>')


def write_room(folder: Path, text: str, texture_seed: int | None = 7) -> Path:
    """Write ``text`` as folder/room.xml and, with a seed, its texture folder/tex.png."""
    if texture_seed is not None:
        cv2.imwrite(str(folder / "tex.png"), room_texture(texture_seed))
    path = folder / "room.xml"
    path.write_text(text)
    return path


def one_line_error(path, fragment: str) -> str:
    with pytest.raises(RoomError) as info:
        robot_in_room(path)
    msg = str(info.value)
    assert "\n" not in msg and fragment in msg, msg
    return msg


@pytest.fixture(scope="module")
def world() -> World:
    return World(Camera(), scene=str(MINIMAL))


@pytest.fixture(scope="module")
def renderer(world, render_backend):
    from epivs_mj.world.rendering import Renderer

    r = Renderer(world.model)
    yield r
    r.close()


def test_minimal_room_texture_is_generated():
    got = cv2.imread(str(DATA / "minimal_room_texture.png"))
    np.testing.assert_array_equal(got, room_texture())


def test_robot_attached_with_its_names():
    m = robot_in_room(MINIMAL)
    assert m.joint("root").type == mujoco.mjtJoint.mjJNT_FREE
    for name in ("left_wheel", "right_wheel"):
        assert m.actuator(name).id >= 0 and m.geom(name).id >= 0 and m.joint(name).id >= 0
    assert m.camera("onboard").id >= 0 and m.geom("wall_front").id >= 0
    assert m.opt.integrator == mujoco.mjtIntegrator.mjINT_IMPLICITFAST  # the robot's option
    assert scene_path(str(MINIMAL)) == MINIMAL


def test_world_in_minimal_room(world: World):
    pose = Pose(0.4, -2.5, 0.2)
    world.set_pose(pose)
    got = world.camera_pose()
    assert (got.x, got.z, got.phi) == pytest.approx(tuple(pose), abs=1e-6)
    assert world.camera_height() == pytest.approx(CAMERA_HEIGHT, abs=1e-3)
    world.set_command(0.3, 0.0)
    world.step(500)
    p = world.camera_pose()
    moved = math.hypot(p.x - pose.x, p.z - pose.z)
    assert 0.15 < moved < 0.35
    assert math.atan2(-(p.x - pose.x), p.z - pose.z) == pytest.approx(pose.phi, abs=0.05)
    assert world.warnings() == []


def test_minimal_room_onboard_view_is_textured(world: World, renderer):
    for pose in (Pose(0.0, 0.0, 0.0), Pose(-1.0, -3.0, 0.3), Pose(1.0, -1.5, -0.3)):
        world.set_pose(pose)
        image = renderer.render(world.data, "onboard")
        assert image.shape == (480, 640, 3)
        assert count_keypoints(image) >= 200, pose
    check_start(world, Pose(0.5, -2.0, 0.1), render=lambda: renderer.render(world.data, "onboard"))
    assert world.camera_pose().z == pytest.approx(-2.0, abs=1e-6)  # left reset at the start


def test_room_written_by_the_test(tmp_path: Path, render_backend):
    path = write_room(tmp_path, room_text(WALLS))
    w = World(Camera(), scene=str(path))
    w.set_pose(Pose(-0.5, -2.0, 0.2))
    w.set_command(0.2, 0.3)
    w.step(250)
    assert w.warnings() == []
    from epivs_mj.world.rendering import Renderer

    r = Renderer(w.model)
    try:
        w.set_pose(Pose(0.0, -2.0, 0.3))
        assert count_keypoints(r.render(w.data, "onboard")) >= 200
    finally:
        r.close()


def test_not_a_file(tmp_path: Path):
    one_line_error(tmp_path / "nowhere.xml", "no such file")


def test_malformed_xml(tmp_path: Path):
    path = tmp_path / "room.xml"
    path.write_text('<mujoco><worldbody><geom type="box" size="1 1 1"></worldbody></mujoco>')
    one_line_error(path, "is not MJCF")
    path.write_text('<robot name="urdf"><link name="base"/></robot>')
    one_line_error(path, "not <mujoco>")


def test_robot_already_in_it(tmp_path: Path):
    msg = one_line_error(scene_path("lab"), "already holds a robot")  # the lab includes p3dx.xml
    assert "joint 'root'" in msg and "camera 'onboard'" in msg
    body = '<body name="mine"><freejoint name="root"/><geom type="sphere" size="0.1"/></body>'
    path = write_room(tmp_path, room_text(WALLS + body))
    assert "joint 'root'" in one_line_error(path, "already holds a robot")


def test_no_light(tmp_path: Path):
    one_line_error(write_room(tmp_path, room_text(WALLS, light=False)), "has no light")


def test_no_texture(tmp_path: Path):
    walls = '<geom name="front" type="box" pos="3 0 1" size="0.05 2.5 1" rgba="0.8 0.2 0.2 1"/>'
    one_line_error(write_room(tmp_path, room_text(walls, texture=None), None), "has no texture")


def test_texture_file_missing(tmp_path: Path):
    one_line_error(write_room(tmp_path, room_text(WALLS), None), "does not compile")


def test_no_floor(tmp_path: Path):
    one_line_error(write_room(tmp_path, room_text(WALLS, floor=False)), "no floor under the origin")


def test_target_inside_a_geom(tmp_path: Path):
    pillar = '<geom name="pillar" type="cylinder" pos="0.1 0 0.5" size="0.2 0.5"/>'
    msg = one_line_error(write_room(tmp_path, room_text(WALLS + pillar)), "at the target")
    assert "geom 'pillar'" in msg


def test_start_inside_a_wall(world: World):
    with pytest.raises(RoomError) as info:  # wall_left stands at Y = 2.5 m, paper x = -2.5 m
        check_start(world, Pose(-2.5, -1.0, 0.0), min_keypoints=0)
    msg = str(info.value)
    assert "\n" not in msg and "inside geom 'wall_left'" in msg, msg
    check_start(world, Pose(-1.5, -1.0, 0.0), min_keypoints=0)  # 1 m away: fine


def test_no_texture_in_view(tmp_path: Path, render_backend):
    behind = '<geom name="back" type="box" pos="-5 0 1" size="0.05 2.5 1" material="tex"/>'
    w = World(Camera(), scene=str(write_room(tmp_path, room_text(behind))))
    with pytest.raises(RoomError) as info:
        check_start(w, Pose(0.0, -2.0, 0.0))
    msg = str(info.value)
    assert "\n" not in msg and "too little texture in view at the target" in msg, msg


def test_plant_start_check(render_backend):
    from epivs_mj.world.plant_mujoco import MujocoPlant

    plant = MujocoPlant(Camera(), scene=str(MINIMAL))
    try:
        room.check_plant_start(plant, Pose(0.3, -2.0, 0.0))
        assert plant.pose().x == pytest.approx(0.3, abs=1e-6)
        with pytest.raises(RoomError, match="inside geom 'wall_front'"):
            room.check_plant_start(plant, Pose(0.0, 4.0, 0.0), min_keypoints=0)
    finally:
        plant.close()

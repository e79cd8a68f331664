"""World wrapper: frame mapping, camera pose, wheel servo tracking, scene vs patterns.py."""

from __future__ import annotations

import math

import numpy as np
import pytest

from epivs_mj import patterns
from epivs_mj.geometry import Camera, Pose
from epivs_mj.plant import AXLE_TRACK, WHEEL_RADIUS, KinematicPlant
from epivs_mj.plant_mujoco import MujocoPlant
from epivs_mj.world import CAMERA_HEIGHT, World, mujoco_to_paper, paper_to_mujoco, scene_path


@pytest.fixture(scope="module")
def world() -> World:
    return World(Camera())


def test_scene_path_exists():
    assert scene_path().is_file()


def test_point_mapping_round_trip():
    p = np.array([[1.0, -0.5, 3.0], [-2.0, 0.3, -1.0]])
    m = paper_to_mujoco(p)
    np.testing.assert_allclose(m[0], [3.0, -1.0, CAMERA_HEIGHT + 0.5])
    np.testing.assert_allclose(mujoco_to_paper(m), p)


@pytest.mark.parametrize("pose", [Pose(0.0, 0.0, 0.0), Pose(1.2, -3.0, 0.4),
                                  Pose(-1.5, -1.2, -1.1), Pose(0.3, -2.0, 3.0)])
def test_set_pose_camera_pose_round_trip(world: World, pose: Pose):
    world.set_pose(pose)
    got = world.camera_pose()
    assert got.x == pytest.approx(pose.x, abs=1e-6)
    assert got.z == pytest.approx(pose.z, abs=1e-6)
    assert math.remainder(got.phi - pose.phi, 2 * math.pi) == pytest.approx(0.0, abs=1e-6)


def test_camera_height_and_axes(world: World):
    world.set_pose(Pose(0.0, 0.0, 0.0))
    assert world.camera_height() == pytest.approx(CAMERA_HEIGHT, abs=1e-3)
    cid = world.model.camera("onboard").id
    R = world.data.cam_xmat[cid].reshape(3, 3)
    np.testing.assert_allclose(-R[:, 2], [1, 0, 0], atol=1e-3)  # looks along +X = paper +z
    np.testing.assert_allclose(R[:, 0], [0, -1, 0], atol=1e-3)  # image x = -Y = paper +x


def test_pose_follows_eq2_direction(world: World):
    """A small forward motion at heading phi moves along (-sin phi, cos phi) (eq. 2)."""
    phi = 0.6
    world.set_pose(Pose(0.0, -2.0, phi))
    world.set_command(0.3, 0.0)
    world.step(500)
    p = world.camera_pose()
    d = np.array([p.x - 0.0, p.z + 2.0])
    d /= np.linalg.norm(d)
    np.testing.assert_allclose(d, [-math.sin(phi), math.cos(phi)], atol=0.01)


@pytest.mark.parametrize("v,w", [(0.5, 0.0), (0.3, 0.5), (0.0, 1.0), (-0.2, -0.4)])
def test_steady_state_tracking(world: World, v: float, w: float):
    world.set_pose(Pose(0.0, -2.5, 0.0))
    world.set_command(v, w)
    world.step(1000)  # 2 s
    vm, wm = world.body_velocity()
    scale = max(abs(v), abs(w) * 0.5 * AXLE_TRACK, 1e-9)
    assert abs(vm - v) <= 0.05 * scale + 1e-3
    assert abs(wm - w) <= 0.05 * max(abs(w), abs(v) / (0.5 * AXLE_TRACK), 1e-9) + 1e-3
    cl, cr, al, ar = world.wheel_speeds()
    assert cl == pytest.approx((v - 0.5 * AXLE_TRACK * w) / WHEEL_RADIUS)
    assert cr == pytest.approx((v + 0.5 * AXLE_TRACK * w) / WHEEL_RADIUS)
    assert al == pytest.approx(cl, rel=0.05, abs=0.02)
    assert ar == pytest.approx(cr, rel=0.05, abs=0.02)
    assert not world.warnings()


def test_command_clipped_to_ctrlrange(world: World):
    world.set_pose(Pose(0.0, -2.0, 0.0))
    world.set_command(5.0, 0.0)
    cl, cr, _, _ = world.wheel_speeds()
    assert cl == pytest.approx(world.wheel_speed_limit()) and cr == pytest.approx(cl)


def test_agrees_with_unicycle_at_low_speed():
    start = Pose(0.8, -3.0, 0.3)
    mj, kin = MujocoPlant(Camera()), KinematicPlant(timestep=0.002)
    for p in (mj, kin):
        p.reset(start)
    for k in range(40):  # 4 s at 10 Hz of slowly varying commands
        v, w = 0.2 + 0.05 * math.sin(0.3 * k), 0.2 * math.cos(0.2 * k)
        for p in (mj, kin):
            p.set_command(v, w)
            p.step(50)
    a, b = mj.pose(), kin.pose()
    # the servo lag (~30 ms) shifts the path by a few mm; the unicycle holds otherwise
    assert math.hypot(a.x - b.x, a.z - b.z) < 0.02
    assert abs(a.phi - b.phi) < 0.01
    assert mj.warning() is None
    mj.close()


def test_wheel_friction_scale_causes_slip():
    good, bad = World(Camera()), World(Camera(), wheel_friction_scale=0.02)
    for w in (good, bad):
        w.set_pose(Pose(0.0, -3.0, 0.0))
        w.set_command(1.0, 0.0)
        w.step(250)
    assert bad.camera_pose().z - (-3.0) < 0.5 * (good.camera_pose().z - (-3.0))


def test_scene_boards_match_patterns(world: World):
    m, d = world.model, world.data
    for b in patterns.BOARDS:
        g = m.geom(f"pattern_{b.name}")
        w, h = b.size
        np.testing.assert_allclose(m.geom_size[g.id][:2], [w / 2, h / 2], atol=1e-5)
        centre = mujoco_to_paper(d.geom_xpos[g.id])[0]
        np.testing.assert_allclose(centre, b.centre, atol=1e-4)
        R = d.geom_xmat[g.id].reshape(3, 3)
        # local x = board u, local z = front normal (both mapped to MuJoCo axes)
        u = mujoco_to_paper(R[:, 0] + [0, 0, CAMERA_HEIGHT])[0]
        n = mujoco_to_paper(R[:, 2] + [0, 0, CAMERA_HEIGHT])[0]
        np.testing.assert_allclose(u, b.u, atol=1e-5)
        np.testing.assert_allclose(n, b.normal, atol=1e-5)
        tex = m.mat_texid[m.geom_matid[g.id]]
        assert m.texture(int(np.max(tex))).name == f"board_{b.name}"
        # the frame stands on the floor; a board below camera height keeps its frame below it
        fg = m.geom(f"board_{b.name}")
        frame_top = d.geom_xpos[fg.id][2] + m.geom_size[fg.id][1]
        assert d.geom_xpos[fg.id][2] - m.geom_size[fg.id][1] == pytest.approx(0.0, abs=1e-6)
        assert frame_top >= b.bottom + b.size[1]
        if b.bottom + b.size[1] < CAMERA_HEIGHT:
            assert frame_top < CAMERA_HEIGHT


def test_layout_depth_layers_never_occlude():
    """Every board lies entirely above or entirely below camera height, and the target's view holds
    boards of at least three planes at clearly different depths (see patterns)."""
    for b in patterns.BOARDS:
        lo, hi = b.bottom, b.bottom + b.size[1]
        assert hi < CAMERA_HEIGHT or lo > CAMERA_HEIGHT or b.name.startswith("wing"), b.name
    vis = patterns.visible_corners(Camera(), Pose(0.0, 0.0, 0.0), margin_px=8.0)
    ids = patterns.corner_ids()
    per = {b.name: int((vis & (ids.board == k)).sum()) for k, b in enumerate(patterns.BOARDS)}
    assert sum(per.values()) >= 300, per
    in_view = [b for k, b in enumerate(patterns.BOARDS) if per[b.name] >= 20]
    assert len({(round(b.yaw, 3), round(b.centre[2], 1)) for b in in_view}) >= 3, per
    z = patterns.pattern_corners()[vis][:, 2]
    assert z.max() / z.min() > 3.0


def test_textures_match_patterns():
    cv2 = pytest.importorskip("cv2")
    folder = scene_path().parent / "assets"
    for k, b in enumerate(patterns.BOARDS):
        img = cv2.imread(str(folder / f"board_{b.name}.png"))[:, :, ::-1]
        t = img.shape[0] // b.rows
        assert img.shape[:2] == (b.rows * t, b.cols * t)
        centres = img[t // 2 :: t, t // 2 :: t] / 255.0
        np.testing.assert_allclose(centres, patterns.PALETTE[patterns.square_colours(k)], atol=0.01)


def test_corner_codes_unique():
    codes = patterns.corner_codes()
    assert len({tuple(c) for c in codes}) == len(codes)
    for i in (0, 100, len(codes) - 1):
        assert patterns.corner_of_code(tuple(codes[i])) == i
    ids = patterns.corner_ids()
    dark = (ids.row + ids.col) % 2 == 0  # square (row, col) (bottom-right) is dark when even
    assert np.all((codes[:, 3] < len(patterns.DARK)) == dark)

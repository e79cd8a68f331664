"""World wrapper: frame mapping, camera pose, wheel servo tracking, scene vs patterns.py."""

from __future__ import annotations

import math

import numpy as np
import pytest

from epivs_mj.geometry import Camera, Pose
from epivs_mj.world import patterns
from epivs_mj.world.physics import CAMERA_HEIGHT, World, mujoco_to_paper, paper_to_mujoco, scene_path
from epivs_mj.world.plant import AXLE_TRACK, WHEEL_RADIUS, KinematicPlant
from epivs_mj.world.plant_mujoco import MujocoPlant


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


@pytest.fixture(scope="module")
def route_world() -> World:
    return World(Camera(), scene="route")


def test_scene_path_names_both_scenes():
    assert scene_path() == scene_path("lab") and scene_path("lab").name == "scene.xml"
    assert scene_path("route").name == "scene_route.xml" and scene_path("route").is_file()
    with pytest.raises(ValueError):
        scene_path("moon")
    assert patterns.layout("lab") is patterns.LAB and patterns.layout("route") is patterns.ROUTE
    assert patterns.LAB.boards == patterns.BOARDS


def test_scene_boards_match_patterns(world: World):
    _check_boards(world, patterns.LAB, "board")


def test_route_scene_boards_match_patterns(route_world: World):
    _check_boards(route_world, patterns.ROUTE, "route")


def _check_boards(world: World, layout: patterns.Layout, prefix: str) -> None:
    m, d = world.model, world.data
    for b in layout.boards:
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
        assert m.texture(int(np.max(tex))).name == f"{prefix}_{b.name}"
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


@pytest.mark.parametrize("layout,prefix", [(patterns.LAB, "board"), (patterns.ROUTE, "route")],
                         ids=["lab", "route"])
def test_textures_match_patterns(layout: patterns.Layout, prefix: str):
    cv2 = pytest.importorskip("cv2")
    folder = scene_path().parent / "assets"
    for k, b in enumerate(layout.boards):
        img = cv2.imread(str(folder / f"{prefix}_{b.name}.png"))[:, :, ::-1]
        t = img.shape[0] // b.rows
        assert img.shape[:2] == (b.rows * t, b.cols * t)
        centres = img[t // 2 :: t, t // 2 :: t] / 255.0
        np.testing.assert_allclose(centres, patterns.PALETTE[patterns.square_colours(k, layout)],
                                   atol=0.01)


@pytest.mark.parametrize("layout", [patterns.LAB, patterns.ROUTE], ids=["lab", "route"])
def test_corner_codes_unique(layout: patterns.Layout):
    codes = patterns.corner_codes(layout)
    assert len({tuple(c) for c in codes}) == len(codes)
    for i in range(len(codes)):
        assert patterns.corner_of_code(tuple(codes[i]), layout) == i
    n = len(patterns.PALETTE)
    keys = ((codes[:, 0] * n + codes[:, 1]) * n + codes[:, 2]) * n + codes[:, 3]
    np.testing.assert_array_equal(patterns.code_table(layout)[keys], np.arange(len(codes)))
    assert np.count_nonzero(patterns.code_table(layout) >= 0) == len(codes)
    ids = patterns.corner_ids(layout)
    dark = (ids.row + ids.col) % 2 == 0  # square (row, col) (bottom-right) is dark when even
    assert np.all((codes[:, 3] < len(patterns.DARK)) == dark)
    grid, brc = patterns.grid_index(layout)
    np.testing.assert_array_equal(grid[brc[:, 0], brc[:, 1] + 1, brc[:, 2] + 1], np.arange(len(brc)))


def test_lab_layout_unchanged():
    """The lab's corners and codes are those of the single-layout code (sha256 prefixes)."""
    import hashlib

    def digest(a: np.ndarray) -> str:
        return hashlib.sha256(np.ascontiguousarray(a).tobytes()).hexdigest()[:16]

    assert digest(patterns.pattern_corners()) == "b8f09dc4efce3947"
    assert digest(patterns.corner_codes().astype(np.int64)) == "9f14b76d2591681f"
    assert patterns.LAB.seed == 2011 and len(patterns.pattern_corners()) == 1047


# --- the route room -----------------------------------------------------------------------------


def _segment_distance(p: np.ndarray, a: np.ndarray, b: np.ndarray) -> float:
    t = np.clip((p - a) @ (b - a) / ((b - a) @ (b - a)), 0.0, 1.0)
    return float(np.linalg.norm(p - a - t * (b - a)))


def test_route_layout():
    """Wall bands wholly above the camera, low boards (frame included) wholly below it and at least
    0.6 m from the loop; the loop is closed, at least 15 m long, inside the room; the corner count
    stays well under the coding's capacity (1800)."""
    wx, wz = patterns.ROUTE_ROOM
    loop = [np.array(p) for p in patterns.route_loop()]
    assert np.allclose(loop[0], loop[-1])
    length = sum(np.linalg.norm(b - a) for a, b in zip(loop[:-1], loop[1:], strict=True))
    assert length >= 15.0
    corridor = patterns.route_corridor()
    assert np.linalg.norm(np.subtract(corridor[1], corridor[0])) >= 5.0
    assert len(patterns.pattern_corners(patterns.ROUTE)) <= 1300
    for b in patterns.ROUTE.boards:
        lo, hi = b.bottom, b.bottom + b.size[1]
        w = 0.5 * b.size[0] + b.frame_margin
        ends = [np.array(b.centre)[[0, 2]] + s * w * b.u[[0, 2]] for s in (-1.0, 1.0)]
        for e in ends:  # inside the walls
            assert abs(e[0]) < wx and abs(e[1]) < wz, b.name
        if b.name.startswith("wall"):
            assert lo > CAMERA_HEIGHT, b.name
            continue
        assert hi + b.frame_margin < CAMERA_HEIGHT, b.name
        pts = [ends[0] + t * (ends[1] - ends[0]) for t in np.linspace(0.0, 1.0, 41)]
        clearance = min(_segment_distance(p, a, c) for p in pts
                        for a, c in zip(loop[:-1], loop[1:], strict=True))
        assert clearance >= 0.6, (b.name, clearance)


def _planes_seen(pose: Pose, min_per_board: int = 8) -> tuple[int, bool, dict[str, int]]:
    """(corners on the boards with at least ``min_per_board`` visible corners, whether two of those
    boards are distinct planes for F, per-board counts) at ``pose`` (margin 8 px).

    Two boards are distinct planes when their yaws differ by more than 10 deg, or when they are
    parallel and the camera's distances to them differ by more than 25 %."""
    lay = patterns.ROUTE
    vis = patterns.visible_corners(Camera(), pose, margin_px=8.0, layout=lay)
    per = np.bincount(patterns.corner_ids(lay).board[vis], minlength=len(lay.boards))
    use = [k for k in range(len(lay.boards)) if per[k] >= min_per_board]
    o = np.array([pose.x, 0.0, pose.z])
    distinct = False
    for i in use:
        for j in use:
            a, b = lay.boards[i], lay.boards[j]
            if j <= i:
                continue
            if abs(math.remainder(a.yaw - b.yaw, 2 * math.pi)) > math.radians(10.0):
                distinct = True
            da, db = (abs((o - np.array(q.centre)) @ q.normal) for q in (a, b))
            distinct |= max(da, db) > 1.25 * min(da, db)
    return int(per[use].sum()), distinct, {lay.boards[k].name: int(per[k]) for k in use}


@pytest.mark.parametrize("direction", ["ccw", "cw"])
def test_route_loop_well_seen(direction: str):
    """Every pose every <= 0.25 m along the loop (heading along the tangent) and every 10 deg of
    each corner turn sees >= 60 corners on boards with >= 8 corners each, two of them distinct
    planes (``_planes_seen``); either way round."""
    loop = patterns.route_loop()
    poses = patterns.path_poses(loop if direction == "ccw" else loop[::-1], 0.25, 10.0)
    assert len(poses) >= 16.0 / 0.25 + 4 * 8
    for pose in poses:
        n, distinct, per = _planes_seen(pose)
        assert n >= 60 and distinct, (pose, n, per)


def test_path_poses():
    poses = patterns.path_poses([(0.0, 0.0), (0.0, 1.0), (-1.0, 1.0)], 0.25, 10.0)
    assert [round(p.z, 3) for p in poses[:5]] == [0.0, 0.25, 0.5, 0.75, 1.0]
    assert all(p.phi == 0.0 for p in poses[:5])
    turn = [math.degrees(p.phi) for p in poses[4:13]]  # arrival heading, then every 10 deg
    np.testing.assert_allclose(turn, np.arange(0.0, 90.0, 10.0), atol=1e-9)
    assert all((p.x, p.z) == (0.0, 1.0) for p in poses[4:14])
    last = poses[-1]
    assert (last.x, last.z) == (-1.0, 1.0) and math.degrees(last.phi) == pytest.approx(90.0)
    # heading 90 deg drives along (-sin phi, cos phi) = (-1, 0) (eq. 2)
    assert poses[-2].x > last.x


def test_scenario_scene_reaches_every_part():
    """A scenario's ``scene`` picks the plant's world, the vision's codes and the points cloud."""
    from epivs_mj.config import scenario
    from epivs_mj.sensing import rendered
    from epivs_mj.sensing.factory import point_cloud
    from epivs_mj.world.plants import make_plant

    for scene, lay in (("lab", patterns.LAB), ("route", patterns.ROUTE)):
        scn = scenario.from_dict({"scene": scene, "plant": "mujoco", "sensing": "points"})
        assert rendered.params_of(scn).layout == scene
        np.testing.assert_array_equal(point_cloud(scn), patterns.pattern_corners(lay))
        plant = make_plant(scn)
        assert plant.scene == scene
        names = {plant.world.model.geom(i).name for i in range(plant.world.model.ngeom)}
        assert {f"pattern_{b.name}" for b in lay.boards} <= names
        plant.close()

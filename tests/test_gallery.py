"""The gallery (models/p3dx/scene_gallery.xml): natural procedural textures, no coded squares; the
robot drives, and every workspace view holds plenty of keypoints on at least two planes."""

from __future__ import annotations

import importlib.util
import math
import sys

import cv2
import mujoco
import numpy as np
import pytest

from epivs_mj.geometry import TARGET, Camera, Pose
from epivs_mj.world.physics import World, scene_path
from epivs_mj.world.room import count_keypoints

GALLERY = scene_path("gallery")
ASSETS = GALLERY.parent / "assets" / "gallery"
#: Workspace corners and middle (x, z, heading): starts behind the target, facing +X within 30 deg.
STARTS = (Pose(-1.5, -4.0, math.radians(30)), Pose(1.5, -1.0, math.radians(-30)),
          Pose(0.0, -2.5, 0.0), Pose(1.5, -4.0, math.radians(-30)))


def _make_textures():
    """assets/gallery/make_textures.py as a module (no bytecode left in models/)."""
    spec = importlib.util.spec_from_file_location("gallery_textures", ASSETS / "make_textures.py")
    mod = importlib.util.module_from_spec(spec)
    saved, sys.dont_write_bytecode = sys.dont_write_bytecode, True
    try:
        spec.loader.exec_module(mod)
    finally:
        sys.dont_write_bytecode = saved
    return mod


@pytest.fixture(scope="module")
def world() -> World:
    return World(Camera(), scene="gallery")


@pytest.fixture(scope="module")
def renderers(world: World, render_backend):
    from epivs_mj.world.rendering import Renderer

    rgb = Renderer(world.model)
    seg = mujoco.Renderer(world.model, 480, 640)
    seg.enable_segmentation_rendering()
    yield rgb, seg
    rgb.close()
    seg.close()


def textured_planes(world: World, seg: mujoco.Renderer, min_share: float = 0.03) -> list:
    """Distinct planes (unit normal, offset) of the textured geoms that cover at least
    ``min_share`` of the onboard image; a poster 2 cm in front of its wall is the wall's plane."""
    m, d = world.model, world.data
    opt = mujoco.MjvOption()
    opt.sitegroup[:] = 0
    seg.update_scene(d, camera="onboard", scene_option=opt)
    ids = seg.render()
    geoms = ids[..., 0][ids[..., 1] == int(mujoco.mjtObj.mjOBJ_GEOM)]
    planes: list[tuple[np.ndarray, float]] = []
    for g, n in zip(*np.unique(geoms, return_counts=True), strict=True):
        mat = m.geom_matid[g]
        if n < min_share * ids.shape[0] * ids.shape[1] or mat < 0 or not (m.mat_texid[mat] >= 0).any():
            continue
        normal = d.geom_xmat[g].reshape(3, 3)[:, 2]
        offset = float(normal @ d.geom_xpos[g])
        if not any(abs(normal @ q) > 0.996 and abs(offset - (normal @ q) * o) < 0.05 for q, o in planes):
            planes.append((normal, offset))
    return planes


def test_gallery_is_a_menagerie_scene_without_coded_squares(world: World):
    m = world.model
    assert "p3dx.xml" in GALLERY.read_text() and m.camera("overview").id >= 0
    assert m.opt.integrator == mujoco.mjtIntegrator.mjINT_IMPLICITFAST
    names = [m.texture(i).name for i in range(m.ntex)]
    assert len(names) >= 10 and not any(n.startswith(("board_far", "pattern", "route")) for n in names)
    assert m.nlight == 1 and m.light_type[0] == mujoco.mjtLightType.mjLIGHT_DIRECTIONAL
    assert not m.light_castshadow.any()
    assert not m.light_specular.any() and m.vis.quality.shadowsize == 0


def test_gallery_textures_are_small_and_generated():
    pngs = sorted(ASSETS.glob("*.png"))
    assert sum(p.stat().st_size for p in pngs) < 3_000_000
    mod = _make_textures()
    assert {p.stem for p in pngs} == {s.name for s in mod.SURFACES}
    text = GALLERY.read_text()
    for block in (mod.assets_xml(), mod.walls_xml(), mod.surfaces_xml()):
        assert block in text  # the XML is what make_textures.py writes
    for p in pngs:
        assert cv2.imread(str(p)).shape[:2] in ((512, 512), (512, 1024))
    s = next(s for s in mod.SURFACES if s.name == "poster_city")  # one repainted: same pixels
    np.testing.assert_array_equal(cv2.imread(str(ASSETS / "poster_city.png"))[:, :, ::-1], mod.texture(s))


def test_robot_drives_in_the_gallery(world: World):
    start = Pose(0.5, -3.0, 0.2)
    world.set_pose(start)
    world.set_command(0.4, 0.3)
    world.step(500)
    p = world.camera_pose()
    assert math.hypot(p.x - start.x, p.z - start.z) > 0.2 and p.phi > start.phi + 0.1
    assert world.warnings() == []


@pytest.mark.parametrize("pose", [TARGET, *STARTS],
                         ids=lambda p: f"{p.x:g},{p.z:g},{math.degrees(p.phi):.0f}")
def test_workspace_views_are_textured_on_two_planes(world: World, renderers, pose: Pose):
    rgb, seg = renderers
    world.set_pose(pose)
    assert count_keypoints(rgb.render(world.data, "onboard")) >= 200
    assert len(textured_planes(world, seg)) >= 2

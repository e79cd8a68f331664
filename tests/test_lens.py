"""Lens distortion as a warp of an ideal render (``world.lens``): corners of rendered, distorted
frames against OpenCV's projection with the same K and distortion; coverage, folding, inverses."""

from __future__ import annotations

import numpy as np
import pytest

from epivs_mj.geometry import Camera, Pose, world_to_camera
from epivs_mj.world import lens, shutter

cv2 = pytest.importorskip("cv2")

CAM = Camera()  # 640x480, f = 6 mm, 10 um pixels: alpha = 600 px
POSES = [Pose(-1.0, -3.0, 0.0), Pose(0.5, -2.0, 0.2)]


@pytest.fixture(scope="module")
def lab(lab_world):
    return lab_world


def _corner_errors(world, renderer, k1: float, pose: Pose) -> np.ndarray:
    """Distances (px) between the identified corners of the distorted frame and cv2.projectPoints
    of their 3D points with the same K and distortion."""
    from epivs_mj.vision.identification import detect_identified
    from epivs_mj.vision.params import VisionParams
    from epivs_mj.world.corners import pattern_corners
    from epivs_mj.world.layouts import layout

    d = (k1, 0.0, 0.0, 0.0, 0.0)
    lens.check_distortion(CAM, d)
    wide = lens.render_camera(CAM, d)
    mapx, mapy = lens.frame_map(CAM, d, wide)
    assert lens.covered(mapx, mapy, wide)
    world.set_camera(wide)
    world.set_pose(pose)
    frame = shutter.expose(renderer.render(world.data), mapx, mapy, None, None, 0.0, 0.0)
    assert frame.shape == (CAM.height, CAM.width, 3) and frame.dtype == np.uint8
    found = detect_identified(frame, VisionParams(layout="lab"))
    assert len(found) >= 400
    ids = np.array(sorted(found))
    pc = world_to_camera(world.camera_pose(), pattern_corners(layout("lab"))[ids])
    uv = cv2.projectPoints(pc.reshape(-1, 1, 3), np.zeros(3), np.zeros(3), lens.K_of(CAM),
                           np.array(d))[0].reshape(-1, 2)
    return np.linalg.norm(np.array([found[i] for i in ids]) - uv, axis=1)


@pytest.mark.parametrize("k1", [-0.3, -0.25, 0.2, 0.0])
def test_distorted_corners_match_opencv_projection(lab, k1: float):
    """Measured (detect_identified, cornerSubPix half window 5), median / max px over ~600-750
    corners per frame: k1 = -0.3: 0.094 / 0.26 and 0.097 / 0.27; -0.25: 0.094 / 0.29 and
    0.098 / 0.27; 0.2: 0.093 / 0.22 and 0.101 / 0.30; no distortion (the detector's own error on
    the ideal render): 0.108 / 0.22 and 0.107 / 0.22. The warp adds nothing measurable."""
    world, renderer = lab
    for pose in POSES:
        err = _corner_errors(world, renderer, k1, pose)
        assert np.median(err) < 0.15, (pose, np.median(err))
        assert np.percentile(err, 90) < 0.2, (pose, np.percentile(err, 90))  # p95 0.17-0.21
        assert err.max() < 0.4, (pose, err.max())


def test_no_distortion_is_no_warp():
    assert lens.render_camera(CAM, [0.0] * 5) is CAM
    assert lens.render_camera(CAM, None) is CAM
    mapx, mapy = lens.frame_map(CAM, None, CAM)
    img = np.random.default_rng(0).integers(0, 256, (CAM.height, CAM.width, 3), dtype=np.uint8)
    assert shutter.expose(img, mapx, mapy, None, None, 0.0, 0.0) is img
    np.testing.assert_array_equal(lens.K_of(CAM), CAM.K_opencv)
    assert lens.K_of(CAM)[0, 2] == 319.5 and lens.K_of(CAM)[1, 2] == 239.5


@pytest.mark.parametrize("cam, k1s", [
    (CAM, np.linspace(-0.334, 0.4, 9)),  # k1 < -0.3345 folds this camera's corners (r = 0.665)
    (Camera(focal_mm=8.0), np.linspace(-0.4, 0.4, 5)),  # corners at r = 0.5: all of it
    (Camera(principal_px=(20.0, -12.0)), [-0.25, 0.3]),  # corners 423 px out: k1 >= -0.298
])
def test_full_coverage(cam: Camera, k1s):
    for k1 in k1s:
        d = (float(k1), 0.0, 0.0, 0.0, 0.0)
        lens.check_distortion(cam, d)
        wide = lens.render_camera(cam, d)
        assert wide.alpha == cam.alpha and wide.principal_px == (0.0, 0.0)
        assert wide.width % 2 == 0 and wide.height % 2 == 0
        assert wide.width >= cam.width and wide.height >= cam.height
        mapx, mapy = lens.frame_map(cam, d, wide)
        assert mapx.shape == (cam.height, cam.width) and mapx.dtype == np.float32
        assert lens.covered(mapx, mapy, wide), k1
        m = lens.MARGIN_PX
        if k1 < 0:  # barrel: the wide image is as small as the margin allows
            assert min(mapx.min(), mapy.min()) < m + 1.5
        if k1 != 0:  # (no distortion: the identity map of the frame itself)
            assert min(mapx.min(), mapy.min()) >= m - 1e-3


def test_frame_map_is_exact():
    """Distorting the ray each map entry points at gives back that pixel (<< 0.01 px)."""
    for d in ((-0.3, 0.0, 0.0, 0.0, 0.0), (0.4, 0.0, 0.0, 0.0, 0.0),
              (-0.2, 0.05, 0.002, -0.001, 0.01)):
        lens.check_distortion(CAM, d)
        wide = lens.render_camera(CAM, d)
        mapx, mapy = lens.frame_map(CAM, d, wide)
        Kw = lens.K_of(wide)
        v, u = np.mgrid[0:CAM.height:7, 0:CAM.width:7]
        ray = np.stack(((mapx[v, u] - Kw[0, 2]) / Kw[0, 0], (mapy[v, u] - Kw[1, 2]) / Kw[1, 1],
                        np.ones(u.shape)), axis=-1).reshape(-1, 1, 3).astype(np.float64)
        back = cv2.projectPoints(ray, np.zeros(3), np.zeros(3), lens.K_of(CAM),
                                 np.array(d))[0].reshape(-1, 2)
        err = np.hypot(back[:, 0] - u.ravel(), back[:, 1] - v.ravel())
        assert err.max() < 5e-3, (d, err.max())  # float32 maps: ~1e-4 px


@pytest.mark.parametrize("d", [(-1.5, 0.0, 0.0, 0.0, 0.0), (-0.4, 0.0, 0.0, 0.0, 0.0),
                               (0.0, -0.5, 0.0, 0.0, 0.0)])
def test_folding_distortion_raises_one_line(d):
    with pytest.raises(ValueError) as exc:
        lens.check_distortion(CAM, d)
    msg = str(exc.value)
    assert "\n" not in msg and "folds the image" in msg and "camera.distortion" in msg


def test_too_large_render_raises():
    with pytest.raises(ValueError, match="4096"):  # pincushion: the wide render is the frame's size
        lens.check_distortion(Camera(4100, 480), (0.01, 0.0, 0.0, 0.0, 0.0))
    with pytest.raises(ValueError, match="4 or 5"):
        lens.check_distortion(CAM, (0.1, 0.2))


@pytest.mark.parametrize("d", [(-0.3, 0.0, 0.0, 0.0, 0.0), (0.4, 0.0, 0.0, 0.0, 0.0),
                               (-0.2, 0.05, 0.002, -0.001, 0.01)])
def test_undistort_points_inverts_distortion(d):
    rng = np.random.default_rng(3)
    K = lens.K_of(CAM)
    # ideal pinhole points whose distorted images lie in the frame
    ideal = rng.uniform([0.0, 0.0], [CAM.width - 1.0, CAM.height - 1.0], (500, 2))
    ray = np.column_stack(((ideal - K[:2, 2]) / CAM.alpha, np.ones(len(ideal))))
    seen = cv2.projectPoints(ray.reshape(-1, 1, 3), np.zeros(3), np.zeros(3), K,
                             np.array(d))[0].reshape(-1, 2)
    back = lens.undistort_points(seen, K, d)
    assert back.shape == (500, 2)
    assert np.abs(back - ideal).max() < 0.01
    np.testing.assert_array_equal(lens.undistort_points(seen, K, None), seen)

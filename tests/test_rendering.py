"""Rendered onboard camera vs the pinhole model of geometry.Camera, and pattern visibility."""

from __future__ import annotations

import math
import time

import numpy as np
import pytest

from epivs_mj.geometry import Camera, Pose, world_to_camera
from epivs_mj.world import patterns

cv2 = pytest.importorskip("cv2")


def workspace_poses() -> list[Pose]:
    """Corners and edges of the workspace, headings up to 20 deg off the bearing to the target,
    and poses along straight paths from them to the target."""
    out = []
    for x in (-1.5, -0.25, 0.25, 1.5):
        for z in (-4.0, -2.5, -1.2):
            bearing = math.atan2(x, -z)
            for d in (-20.0, 0.0, 20.0):
                p0 = Pose(x, z, bearing + math.radians(d))
                out += [Pose(x * (1 - t), z * (1 - t), p0.phi * (1 - t))
                        for t in np.linspace(0.0, 1.0, 6)]
    out += [Pose(dx, dz, math.radians(a)) for dx in (-0.1, 0.1) for dz in (-0.3, 0.0)
            for a in (-15.0, 15.0)]
    return out


def test_corners_visible_everywhere_in_workspace():
    cam = Camera()
    counts = [int(patterns.visible_corners(cam, p).sum()) for p in workspace_poses()]
    assert min(counts) >= 200, min(counts)


CAMERAS = [Camera(), Camera(principal_px=(20.0, -12.0)), Camera(focal_mm=8.0)]
POSES = [Pose(0.0, 0.0, 0.0), Pose(0.8, -2.5, math.radians(25.0)),
         Pose(-1.5, -1.2, math.radians(-60.0)), Pose(1.5, -4.0, math.radians(5.0))]


def _refine(gray: np.ndarray, pts: np.ndarray) -> np.ndarray:
    crit = (cv2.TERM_CRITERIA_EPS + cv2.TERM_CRITERIA_MAX_ITER, 50, 1e-3)
    return cv2.cornerSubPix(gray, pts.astype(np.float32).reshape(-1, 1, 2), (4, 4), (-1, -1),
                            crit).reshape(-1, 2)


@pytest.mark.parametrize("cam", CAMERAS, ids=["nominal", "principal", "f8mm"])
def test_rendered_corners_match_pinhole(render_backend: str, cam: Camera):
    from epivs_mj.world.plant_mujoco import MujocoPlant
    from epivs_mj.world.rendering import to_gray

    plant = MujocoPlant(cam)
    centre = np.array([(cam.width - 1) / 2.0, (cam.height - 1) / 2.0])
    worst = 0.0
    for pose in POSES:
        plant.reset(pose)
        img = plant.render()
        assert img.shape == (cam.height, cam.width, 3) and img.dtype == np.uint8
        gray = to_gray(img)
        p = plant.pose()
        vis = patterns.visible_corners(cam, p, margin_px=12.0)
        assert vis.sum() >= 150
        uv, _ = cam.project(p, patterns.pattern_corners()[vis])
        truth = uv + centre  # OpenCV pixel coordinates (pixel centres on integers)
        pc = world_to_camera(p, patterns.pattern_corners()[vis])
        h = (cam.K_opencv @ pc.T).T
        np.testing.assert_allclose(truth, h[:, :2] / h[:, 2:], atol=1e-9)
        err = np.linalg.norm(_refine(gray, truth) - truth, axis=1)
        worst = max(worst, float(err.max()))
        assert np.median(err) < 0.2
    plant.close()
    assert worst < 0.5, worst


def _classify(samples: np.ndarray) -> np.ndarray:
    """Nearest palette index of RGB samples (N, 3) in [0, 1], up to a gain in [0.5, 1.2]."""
    pal = patterns.PALETTE
    res = np.empty((len(samples), len(pal)))
    for k, c in enumerate(pal):
        cc = float(c @ c)
        g = np.clip(samples @ c / cc, 0.5, 1.2) if cc > 0 else np.zeros(len(samples))
        res[:, k] = np.linalg.norm(samples - g[:, None] * c, axis=1)
    return np.argmin(res, axis=1)


def test_square_colours_recoverable(render_backend: str):
    """The coding survives rendering: square centres classify to the colours of patterns.py."""
    from epivs_mj.world.plant_mujoco import MujocoPlant

    cam = Camera()
    plant = MujocoPlant(cam)
    centre = np.array([(cam.width - 1) / 2.0, (cam.height - 1) / 2.0])
    for pose in POSES:
        plant.reset(pose)
        img = plant.render() / 255.0
        p = plant.pose()
        for k, b in enumerate(patterns.BOARDS):
            rr, cc = np.mgrid[0 : b.rows, 0 : b.cols]
            pts = np.array([b.point(r + 0.5, c + 0.5) for r, c in zip(rr.ravel(), cc.ravel(),
                                                                       strict=True)])
            uv, _ = cam.project(p, pts)
            vis = patterns.visible_points(cam, p, pts, np.full(len(pts), k), margin_px=2.0,
                                          occluder_px=2.0)
            if vis.sum() < 20:
                continue
            px = np.rint(uv[vis] + centre).astype(int)
            got = _classify(img[px[:, 1], px[:, 0]])
            want = patterns.square_colours(k).ravel()[vis]
            assert np.mean(got == want) > 0.98, (pose, b.name, np.mean(got == want))
    plant.close()


def test_render_cost_and_gray(render_backend: str):
    from epivs_mj.world.plant_mujoco import MujocoPlant
    from epivs_mj.world.rendering import to_gray

    plant = MujocoPlant(Camera())
    plant.reset(Pose(0.5, -2.0, 0.2))
    plant.render()
    ts = []
    for _ in range(30):
        plant.step(50)
        t0 = time.perf_counter()
        img = plant.render()
        ts.append(time.perf_counter() - t0)
    print(f"onboard 640x480: {1e3 * np.median(ts):.1f} ms per frame ({render_backend})")
    assert np.median(ts) < 0.1
    g = to_gray(img)
    assert g.shape == (480, 640) and g.dtype == np.uint8
    over = plant.render("overview")
    assert over.ndim == 3 and over.std() > 0
    plant.close()


def test_backend_error_is_named():
    from epivs_mj.world.rendering import RenderBackendError

    assert issubclass(RenderBackendError, RuntimeError)


# --- the route room (models/p3dx/scene_route.xml) ------------------------------------------------


@pytest.fixture(scope="module")
def route_shot():
    """``shot(pose)``: identified corners of a rendered 640x480 onboard frame of the route room,
    (ids (N,), detected centre-relative px (N, 2), projected truth (N, 2))."""
    from epivs_mj.vision.detection import centred
    from epivs_mj.vision.identification import detect_identified
    from epivs_mj.vision.params import VisionParams
    from epivs_mj.world.physics import World
    from epivs_mj.world.rendering import Renderer

    cam = Camera()
    world = World(cam, scene="route")
    renderer = Renderer(world.model)
    prm = VisionParams(layout="route")
    truth = patterns.pattern_corners(patterns.ROUTE)

    def shot(pose: Pose) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        world.set_pose(pose)
        det = detect_identified(renderer.render(world.data, "onboard"), prm)
        ids = np.array(sorted(det), dtype=int)
        pts = centred(np.array([det[i] for i in ids]).reshape(-1, 2), cam.width, cam.height)
        uv, _ = cam.project(pose, truth[ids])
        return ids, pts, uv

    yield shot
    renderer.close()


@pytest.mark.parametrize("pose", [Pose(1.4, 0.0, 0.0), Pose(1.4, 2.6, math.radians(20.0)),
                                  Pose(1.4, 2.6, math.radians(50.0)), Pose(0.0, 2.6, math.pi / 2),
                                  Pose(-1.4, -2.6, math.radians(200.0))],
                         ids=["straight", "corner20", "corner50", "short", "corner200"])
def test_route_rendered_corners_identified(render_backend: str, route_shot, pose: Pose):
    """Along the loop (mid long straight, in two corner turns, mid short straight) the route codes
    identify >= 50 corners of a rendered frame, every one within 1 px of its projected truth."""
    ids, pts, uv = route_shot(pose)
    assert len(ids) >= 50
    err = np.linalg.norm(pts - uv, axis=1)
    assert err.max() < 1.0, err.max()


def test_route_rendered_grazing_views(render_backend: str, route_shot):
    """From the start of the long straight (7 m from the far wall) the side wall and a low board
    are seen at grazing angles: their few-px-wide squares bias some sub-pixel corners by 1-2 px,
    but every identity is right (well under half a square) and nearly all within 1 px."""
    ids, pts, uv = route_shot(Pose(1.4, -2.6, 0.0))
    err = np.linalg.norm(pts - uv, axis=1)
    assert len(ids) >= 200
    assert err.max() < 3.0 and np.mean(err < 1.0) > 0.95, (err.max(), np.mean(err < 1.0))


@pytest.mark.parametrize("a,b,tol", [
    (Pose(1.4, 0.0, 0.0), Pose(1.4, 1.0, 0.0), 2.0),  # along the long straight
    (Pose(0.5, -2.6, -math.pi / 2), Pose(-0.5, -2.6, -math.pi / 2), 3.0),  # short straight, cw
    (Pose(1.4, 1.6, 0.0), Pose(1.4, 2.6, math.radians(20.0)), 3.0),  # into the corner turn
], ids=["long", "short", "turn"])
def test_route_pair_epipoles(render_backend: str, route_shot, a: Pose, b: Pose, tol: float):
    """Two frames 1 m apart along the loop: the 8-point epipoles of the identified matches are
    within ``tol`` px of the analytic ones (eqs. 3-5)."""
    from epivs_mj.geometry import epipole
    from epivs_mj.vision.fundamental import pair_epipoles

    ia, pa, _ = route_shot(a)
    ib, pb, _ = route_shot(b)
    _, xa, xb = np.intersect1d(ia, ib, return_indices=True)
    assert len(xa) >= 50
    est = pair_epipoles(pa[xa], pb[xb])
    assert est.valid, est.reason
    alpha = Camera().alpha
    assert est.e_ab == pytest.approx(epipole(a, b, alpha), abs=tol)
    assert est.e_ba == pytest.approx(epipole(b, a, alpha), abs=tol)

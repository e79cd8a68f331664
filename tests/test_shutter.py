"""Motion blur and rolling shutter as warps of one ideal render (``world.shutter``), checked
against MuJoCo renders: the motion field's signs and size, the blur streak's length and the
rolling shutter's skew; and ``Renderer.render_with_depth``."""

from __future__ import annotations

import math

import numpy as np
import pytest

from epivs_mj.geometry import Camera, Pose
from epivs_mj.world import lens, shutter

cv2 = pytest.importorskip("cv2")

CAM = Camera()  # alpha = 600 px
ALPHA = CAM.alpha
#: A vertical edge of the near board's left panel seen from the target (column 277 of the ideal
#: frame, x = -0.07: 1 + x^2 = 1.005), between squares 38 px wide, on rows 270-440.
EDGE_COL, EDGE_ROWS = 277, range(270, 445, 5)


@pytest.fixture(scope="module")
def lab(lab_world):
    return lab_world


def _shot(lab, pose: Pose) -> tuple[np.ndarray, np.ndarray]:
    world, renderer = lab
    world.set_pose(pose)
    return renderer.render_with_depth(world.data)


def _gray(rgb: np.ndarray) -> np.ndarray:
    return cv2.cvtColor(rgb, cv2.COLOR_RGB2GRAY).astype(np.float64)


def _crossing(prof: np.ndarray, level: float, start: int, stop: int) -> float:
    """First sub-pixel x in [start, stop) where ``prof`` crosses ``level`` (linear)."""
    s = prof[start:stop + 1] - level
    for i in range(len(s) - 1):
        if s[i] == 0.0:
            return float(start + i)
        if s[i] * s[i + 1] < 0.0:
            return start + i + s[i] / (s[i] - s[i + 1])
    return math.nan


def _edge(prof: np.ndarray, guess: float, half: float) -> tuple[float, float, float]:
    """(x50, ramp width (x90 - x10) / 0.8, contrast) of the step edge nearest ``guess`` in a row
    profile whose ramp is about 2 ``half`` px wide: the plateaus are read beyond the ramp."""
    g = int(round(guess))
    grad = np.abs(np.convolve(np.diff(prof), np.ones(3), "same"))
    c = g - 12 + int(np.argmax(grad[g - 12:g + 13]))
    h = int(math.ceil(half))
    lo = float(np.median(prof[c - h - 8:c - h - 1]))
    hi = float(np.median(prof[c + h + 2:c + h + 9]))
    a, b = c - h - 2, c + h + 3
    x10 = _crossing(prof, lo + 0.1 * (hi - lo), a, b)
    x50 = _crossing(prof, lo + 0.5 * (hi - lo), a, b)
    x90 = _crossing(prof, lo + 0.9 * (hi - lo), a, b)
    return x50, (x90 - x10) / 0.8, abs(hi - lo)


def _good_rows(g0: np.ndarray) -> list[int]:
    """Rows of EDGE_ROWS where the ideal edge is a clean step: contrast > 60 grey levels, a ramp
    under 3.5 px, and flat plateaus 3-16 px on either side (away from the squares' slanted
    horizontal edges, which a streak would cross)."""
    out = []
    for r in EDGE_ROWS:
        x50, width, contrast = _edge(g0[r], EDGE_COL, 2.0)
        c = int(round(x50))
        flat = max(np.ptp(g0[r, c - 16:c - 2]), np.ptp(g0[r, c + 3:c + 17]))
        if contrast > 60.0 and width < 3.5 and flat < 4.0:
            out.append(r)
    assert len(out) >= 10, out
    return out


def test_render_with_depth(lab):
    world, renderer = lab
    world.set_pose(Pose(0.0, 0.0, 0.0))
    rgb, depth = renderer.render_with_depth(world.data)
    np.testing.assert_array_equal(rgb, renderer.render(world.data))  # render is unchanged
    assert depth.shape == (CAM.height, CAM.width) and depth.dtype == np.float32
    # the far board is frontal at z = 4.6 m, entirely above the camera (rows 10-240 here): the
    # depth is its plane distance, along the optical axis, at every column
    np.testing.assert_allclose(depth[30:230:20, 5:635:30], 4.6, atol=2e-3)
    # rows match the RGB: the board's top edge (frame over grey background) is on the same row
    g = _gray(rgb)
    top_rgb = int(np.argmax(np.abs(np.diff(g[:40, 100]))))
    top_depth = int(np.argmax(np.abs(np.diff(depth[:40, 100]))))
    assert abs(top_rgb - top_depth) <= 1, (top_rgb, top_depth)
    # the near board's panels (below the horizon) are nearer than 1.2 m
    assert 0.7 < float(np.median(depth[300:460, 100:540])) < 1.2


def test_flow_signs_and_size_match_mujoco(lab):
    """A yaw of +0.01 rad (w > 0: a left turn) sweeps the corners to +x by alpha (1 + x^2) dphi,
    and 0.1 m forward expands them from the principal point by alpha x dz / Z: the measured
    corner shifts between two renders against flow * dt. Measured (~610 corners): least-squares
    gain 0.9995 (rotation, 6.3 px median shift, residual median 0.09 / max 0.27 px) and 1.017
    (translation, 2.7 px, 0.16 / 0.29 px; the depth at the first view, not mid-way)."""
    from epivs_mj.vision.identification import detect_identified
    from epivs_mj.vision.params import VisionParams

    prm = VisionParams(layout="lab")
    p0 = Pose(0.3, -2.0, 0.1)
    rgb0, depth0 = _shot(lab, p0)
    c0 = detect_identified(rgb0, prm)
    mapx, mapy = lens.frame_map(CAM, None, CAM)
    ds = 0.1
    ahead = Pose(p0.x - math.sin(p0.phi) * ds, p0.z + math.cos(p0.phi) * ds, p0.phi)
    for name, p1, v, w, dt in (("yaw", Pose(p0.x, p0.z, p0.phi + 0.01), 0.0, 1.0, 0.01),
                               ("forward", ahead, 1.0, 0.0, ds)):
        fx, fy = shutter.flow(mapx, mapy, CAM, depth0, v, w)
        assert fx.shape == mapx.shape and fx.dtype == np.float32
        c1 = detect_identified(_shot(lab, p1)[0], prm)
        ids = sorted(set(c0) & set(c1))
        assert len(ids) > 300, name
        a = np.array([c0[i] for i in ids])
        b = np.array([c1[i] for i in ids])
        mid = ((a + b) / 2.0).astype(np.float32).reshape(-1, 1, 2)
        pred = np.column_stack([cv2.remap(f, mid[..., 0], mid[..., 1], cv2.INTER_LINEAR).ravel()
                                for f in (fx, fy)]) * dt
        meas = b - a
        gain = float(np.sum(meas * pred) / np.sum(pred * pred))
        resid = np.linalg.norm(meas - pred, axis=1)
        assert abs(gain - 1.0) < 0.03, (name, gain)
        assert np.median(resid) < 0.25, (name, np.median(resid))
        if name == "yaw":
            assert np.all(meas[:, 0] > 0.0)  # everything moves right on a left turn
            assert np.median(np.abs(meas[:, 0] - ALPHA * dt * (1 + ((a[:, 0] - 319.5) / ALPHA)
                                                                 ** 2))) < 0.15


def test_blur_length(lab):
    """w = 0.5 rad/s, E = 30 ms: the streak of a vertical edge near the centre must be alpha w E
    (1 + x^2) = 9.05 px. Measured (10-90 % ramp width / 0.8, 30 clean rows): median 9.18 px,
    9.12-9.22 px (+1.5 %: the ideal edge's own ramp is 2.7 px by the same measure)."""
    rgb, depth = _shot(lab, Pose(0.0, 0.0, 0.0))
    mapx, mapy = lens.frame_map(CAM, None, CAM)
    w, E = 0.5, 0.030
    fx, fy = shutter.flow(mapx, mapy, CAM, depth, 0.0, w)
    assert shutter.samples_for(fx, fy, E) == 12  # 600 * 0.5 * 0.03 * (1 + 0.28) at the corners
    out = shutter.expose(rgb, mapx, mapy, fx, fy, E, 0.0)
    assert out.shape == rgb.shape and out.dtype == np.uint8
    g0, g1 = _gray(rgb), _gray(out)
    x = (EDGE_COL - 319.5) / ALPHA
    want = ALPHA * w * E * (1.0 + x * x)
    widths = []
    for r in _good_rows(g0):
        x0 = _edge(g0[r], EDGE_COL, 2.0)[0]
        x1, width, _ = _edge(g1[r], x0, want / 2.0 + 1.0)
        assert abs(x1 - x0) < 0.5  # a symmetric exposure does not move the edge
        widths.append(width)
    assert abs(np.median(widths) / want - 1.0) < 0.10, (np.median(widths), want)
    assert np.all(np.abs(np.array(widths) / want - 1.0) < 0.15), widths


def test_rolling_shutter_skew(lab):
    """Readout 30 ms, exposure 0, w = 1 rad/s: the vertical edge slants by alpha w R (1 + x^2) / H
    = 0.0377 px per row. Measured between rows 270 and 440: 6.37 px against 6.41 px; and each
    row's edge sits where a MuJoCo render at that row's time (heading w t_r) puts it: 0.02 px
    off on both rows."""
    w, R = 1.0, 0.030
    rgb, depth = _shot(lab, Pose(0.0, 0.0, 0.0))
    mapx, mapy = lens.frame_map(CAM, None, CAM)
    fx, fy = shutter.flow(mapx, mapy, CAM, depth, 0.0, w)
    out = shutter.expose(rgb, mapx, mapy, fx, fy, 0.0, R)
    g0, g1 = _gray(rgb), _gray(out)
    rows = _good_rows(g0)
    r1, r2 = rows[0], rows[-1]
    x = (EDGE_COL - 319.5) / ALPHA
    want = ALPHA * w * R * (1.0 + x * x) * (r2 - r1) / CAM.height
    shift = {}
    for r in (r1, r2):
        x0 = _edge(g0[r], EDGE_COL, 2.0)[0]
        shift[r] = _edge(g1[r], x0 + ALPHA * w * shutter.row_times(CAM.height, R)[r], 2.0)[0] - x0
    got = shift[r2] - shift[r1]
    assert abs(got / want - 1.0) < 0.10, (got, want)
    assert shift[r2] > shift[r1] > 0.0  # lower rows are read later, after more of the left turn
    # the time convention against MuJoCo: row r shows the scene at t_r = ((r + .5)/H - .5) R
    tr = shutter.row_times(CAM.height, R)
    for r in (r1, r2):
        g_t = _gray(_shot(lab, Pose(0.0, 0.0, w * float(tr[r])))[0])
        truth = _edge(g_t[r], EDGE_COL + ALPHA * w * tr[r], 2.0)[0]
        assert abs(_edge(g1[r], truth, 2.0)[0] - truth) < 0.1, r


def test_expose_without_motion_is_the_lens_warp():
    rng = np.random.default_rng(0)
    d = (-0.25, 0.0, 0.0, 0.0, 0.0)
    wide = lens.render_camera(CAM, d)
    mapx, mapy = lens.frame_map(CAM, d, wide)
    img = rng.integers(0, 256, (wide.height, wide.width, 3), dtype=np.uint8)
    still = shutter.expose(img, mapx, mapy, None, None, 0.0, 0.0)
    assert still.shape == (CAM.height, CAM.width, 3)
    # float maps and the fixed-point maps expose uses differ by OpenCV's 1/32 px interpolation grid
    ref = cv2.remap(img, mapx, mapy, cv2.INTER_LINEAR)
    assert np.abs(still.astype(int) - ref).mean() < 1.5
    zero = np.zeros_like(mapx)
    # nothing moves: every sample is the same remap, so the average is the still frame exactly
    np.testing.assert_array_equal(shutter.expose(img, mapx, mapy, zero, zero, 0.02, 0.03), still)
    assert shutter.samples_for(zero, zero, 0.02) == 2
    assert shutter.samples_for(zero + 3000.0, zero, 0.02) == shutter.MAX_SAMPLES
    assert shutter.samples_for(zero + 3000.0, zero, 0.0) == 1
    t = shutter.row_times(480, 0.024)
    assert t[0] == pytest.approx(-0.012 + 0.012 / 480) and t[-1] == pytest.approx(-t[0])


def test_motion_margin_keeps_samples_inside():
    """``render_camera(motion_px=...)`` widens the render so that blurred samples stay inside."""
    d = (0.0,) * 5
    wide = lens.render_camera(CAM, d, motion_px=10.0)
    assert wide.width >= CAM.width + 20 and wide.height >= CAM.height + 20
    mapx, mapy = lens.frame_map(CAM, d, wide)
    fx = np.full_like(mapx, ALPHA * 0.5 * 1.3)  # 0.5 rad/s, with the corners' 1 + x^2
    for t in (-0.02, 0.02):  # a 40 ms window about the rendered instant
        assert lens.covered(mapx - t * fx, mapy, wide)

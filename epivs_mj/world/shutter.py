"""Motion blur and rolling shutter of the onboard camera as warps of one ideal render. Pure
numpy/cv2.

Time convention. The rendered state (the wide ideal render and its depth) is the instant t = 0 at
which the frame's CENTRE row is at mid-exposure. Row r of the real frame (0 = top, H rows) is
exposed over [t_r - E/2, t_r + E/2] with

    t_r = ((r + 0.5) / H - 0.5) * readout_s,    E = exposure_s,

so the top row is read readout_s / 2 before the rendered instant and the bottom row as much after
it (readout_s is the time from the top row's exposure to the bottom row's).

Motion. The camera sits on the robot's vertical rotation axis, so over a frame it moves by a yaw
at rate w (rad/s, +Z up: w > 0 turns left, the paper's phi' = w) and a translation along its
optical axis at speed v (m/s); both are taken constant over the frame (the plant knows them:
``World.body_velocity``). A static point at camera coordinates (X, Y, Z) (x right, y down, z
forward; Z = depth along the optical axis) with normalized image coordinates x = X/Z, y = Y/Z then
moves in the image (px/s, alpha = focal in px) at

    u' = alpha (w (1 + x^2) + v x / Z),    v' = alpha (w x y + v y / Z),

i.e. a turn to the left (w > 0) sweeps the scene to the right (+x) and driving forward (v > 0)
makes it expand from the principal point. These signs were measured on MuJoCo renders
(``tests/test_shutter.py``: a render at phi + dphi, and one dz ahead).

Warp. The real frame's pixel p at time t sees what the rendered instant's image shows at
q(p) - t f(q(p)), where q = (mapx, mapy) is the lens map (``lens.frame_map``) and f the image
velocity above at q (first order in t: a static point seen at q at time t was at q - t f at
time 0). ``expose`` averages such remaps over the exposure of each row.
"""

from __future__ import annotations

import math

import cv2
import numpy as np

from epivs_mj.geometry import Camera

#: Most samples of the exposure (``expose``): one per pixel of the longest blur streak, 2 to 16.
MAX_SAMPLES = 16
#: Grid step (px of the real frame) on which ``flow`` evaluates the motion field.
FLOW_STEP = 4


def row_times(height: int, readout_s: float) -> np.ndarray:
    """t_r (s) of each row (H,) float32: its mid-exposure time relative to the rendered instant."""
    return (((np.arange(height, dtype=np.float64) + 0.5) / height - 0.5) * readout_s).astype(
        np.float32)


def flow(mapx: np.ndarray, mapy: np.ndarray, wide: Camera, depth: np.ndarray, v: float, w: float,
         step: int = FLOW_STEP) -> tuple[np.ndarray, np.ndarray]:
    """Image velocity (fx, fy) float32 (H, W), px/s in the wide image's coordinates, of the static
    scene point that each pixel of the real frame sees (at its lens map position mapx, mapy), for a
    yaw rate ``w`` (rad/s) and a forward speed ``v`` (m/s) of the camera; ``depth`` (Hw, Ww) is the
    wide render's metric depth (``Renderer.render_with_depth``).

    Evaluated on a grid of one point per ``step`` x ``step`` block (the maps area-averaged to its
    centre, the depth read there with nearest-neighbour) and upsampled bilinearly: exact for the
    rotation (smooth) and within ``step`` px of depth edges for the translation.
    """
    H, W = mapx.shape
    a = float(wide.alpha)
    K = wide.K_opencv
    cx, cy = float(K[0, 2]), float(K[1, 2])
    s = max(1, int(step))
    hc, wc = max(1, math.ceil(H / s)), max(1, math.ceil(W / s))
    if (hc, wc) != (H, W):
        mx = cv2.resize(np.asarray(mapx, np.float32), (wc, hc), interpolation=cv2.INTER_AREA)
        my = cv2.resize(np.asarray(mapy, np.float32), (wc, hc), interpolation=cv2.INTER_AREA)
    else:
        mx, my = np.asarray(mapx, np.float32), np.asarray(mapy, np.float32)
    x = (mx - cx) / a
    y = (my - cy) / a
    fx = (a * w) * (1.0 + x * x)
    fy = (a * w) * (x * y)
    if v != 0.0:
        z = cv2.remap(np.asarray(depth, np.float32), mx, my, cv2.INTER_NEAREST,
                      borderMode=cv2.BORDER_REPLICATE)
        inv = (a * v) / np.maximum(z, 1e-3)
        fx = fx + inv * x
        fy = fy + inv * y
    fx, fy = fx.astype(np.float32), fy.astype(np.float32)
    if (hc, wc) != (H, W):
        fx = cv2.resize(fx, (W, H), interpolation=cv2.INTER_LINEAR)
        fy = cv2.resize(fy, (W, H), interpolation=cv2.INTER_LINEAR)
    return fx, fy


def samples_for(fx: np.ndarray, fy: np.ndarray, exposure_s: float) -> int:
    """Samples ``expose`` averages: about one per pixel of the longest blur streak, 2 to
    ``MAX_SAMPLES`` (1 without exposure)."""
    if exposure_s <= 0.0:
        return 1
    streak = exposure_s * math.hypot(float(np.max(np.abs(fx))), float(np.max(np.abs(fy))))
    return int(min(MAX_SAMPLES, max(2, math.ceil(streak))))


_IDENTITY: dict[tuple[int, int], tuple[np.ndarray, np.ndarray]] = {}


def _is_identity(mapx: np.ndarray, mapy: np.ndarray) -> bool:
    key = mapx.shape
    if key not in _IDENTITY:
        H, W = key
        _IDENTITY[key] = tuple(np.meshgrid(np.arange(W, dtype=np.float32),
                                           np.arange(H, dtype=np.float32)))
    ix, iy = _IDENTITY[key]
    return bool(np.array_equal(mapx, ix) and np.array_equal(mapy, iy))


def expose(wide_rgb: np.ndarray, mapx: np.ndarray, mapy: np.ndarray, fx: np.ndarray | None,
           fy: np.ndarray | None, exposure_s: float, readout_s: float) -> np.ndarray:
    """The real frame, uint8 RGB (H, W, 3), from the wide ideal render ``wide_rgb``.

    Without exposure and readout (or without flow): one bilinear ``cv2.remap`` with the lens map,
    or ``wide_rgb`` itself when that map is the identity. Otherwise the mean of N remaps
    (``samples_for``), sample s of row r at t = t_r + E ((s + 0.5) / N - 0.5) (module docstring)
    with the maps (mapx - t fx, mapy - t fy); summed exactly in uint16, rounded to uint8. Samples
    that leave the wide image repeat its edge pixels (``lens.render_camera``'s ``motion_px`` keeps
    them inside). The maps go to OpenCV's fixed point (``cv2.convertMaps``, 1/32 px: what
    ``cv2.remap`` does with float maps anyway, and the same pixels) before each remap.
    """
    H, W = mapx.shape
    moving = fx is not None and fy is not None and (exposure_s > 0.0 or readout_s > 0.0)
    if not moving:
        if wide_rgb.shape[:2] == (H, W) and _is_identity(mapx, mapy):
            return wide_rgb
        return _remap(wide_rgb, *_static_fixed(mapx, mapy))
    n = samples_for(fx, fy, exposure_s)
    tr = row_times(H, readout_s)[:, None]
    dt = exposure_s / n
    t0 = tr + np.float32(exposure_s * (0.5 / n - 0.5))  # (H, 1): the first sample's time per row
    mx = mapx - t0 * fx
    my = mapy - t0 * fy
    if n == 1:
        return _remap(wide_rgb, *cv2.convertMaps(mx, my, cv2.CV_16SC2))
    acc = np.zeros((H, W) + wide_rgb.shape[2:], np.uint16)
    for s in range(n):
        if s:
            mx = cv2.scaleAdd(fx, -dt, mx)
            my = cv2.scaleAdd(fy, -dt, my)
        img = _remap(wide_rgb, *cv2.convertMaps(mx, my, cv2.CV_16SC2))
        np.add(acc, img, out=acc)
    return cv2.convertScaleAbs(acc, alpha=1.0 / n)  # rounds to nearest


def _remap(img: np.ndarray, m1: np.ndarray, m2: np.ndarray) -> np.ndarray:
    return cv2.remap(img, m1, m2, cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)


_STATIC: list = []  # the last static lens map and its fixed-point form: [mapx, mapy, m1, m2]


def _static_fixed(mapx: np.ndarray, mapy: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Fixed-point form of a static lens map, converted once for the map last used (the
    ``lens.frame_map`` cache hands out the same read-only arrays every frame)."""
    if not (_STATIC and _STATIC[0] is mapx and _STATIC[1] is mapy and not mapx.flags.writeable):
        _STATIC[:] = [mapx, mapy, *cv2.convertMaps(mapx, mapy, cv2.CV_16SC2)]
    return _STATIC[2], _STATIC[3]

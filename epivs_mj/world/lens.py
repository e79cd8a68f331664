"""Lens distortion of the onboard camera as a warp of an ideal (pinhole) render. Pure numpy/cv2.

Model. OpenCV's: ``dist = (k1, k2, p1, p2, k3)``; a ray with normalized pinhole coordinates
(x, y) = (X / Z, Y / Z), r^2 = x^2 + y^2, lands on the (distorted) image at

    x_d = x (1 + k1 r^2 + k2 r^4 + k3 r^6) + 2 p1 x y + p2 (r^2 + 2 x^2)
    y_d = y (1 + k1 r^2 + k2 r^4 + k3 r^6) + p1 (r^2 + 2 y^2) + 2 p2 x y

and then on pixel K (x_d, y_d, 1). k1 < 0 is barrel distortion, k1 > 0 pincushion.

Pixels. OpenCV pixel coordinates throughout (pixel centres on integers, as in ``vision.detection``
and ``cv2.remap``): the calibration matrix is ``Camera.K_opencv``, with the principal point at
((W - 1) / 2 + x0, (H - 1) / 2 + y0) for ``principal_px = (x0, y0)``; ``K_of`` returns it. The
rendered pinhole matches it to ~0.1 px (``tests/test_rendering.py``).

Use. ``check_distortion`` validates a distortion for a camera; ``render_camera`` gives the wider
ideal pinhole to render (``World.set_camera`` it); ``frame_map`` the static remap maps from the
real (distorted) frame into that wide render; ``shutter.expose`` applies them (one bilinear
``cv2.remap`` when nothing moves). ``undistort_points`` is the vision's "believed" undistortion.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from functools import lru_cache

import cv2
import numpy as np

from epivs_mj.geometry import Camera, lens_reach

#: Largest side (px) of the wide render ``check_distortion`` accepts.
MAX_RENDER_PX = 4096
#: Margin (px) kept between the wide render's edge and the farthest ray of the real frame (the
#: bilinear remap reads one pixel beyond a sample).
MARGIN_PX = 2
#: Stop criterion of the iterative undistortion (iterations, reprojection error in px).
UNDISTORT_CRIT = (cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 100, 1e-9)

Dist = tuple[float, float, float, float, float]


def as_dist(dist: Sequence[float] | np.ndarray | None) -> Dist:
    """``dist`` as a 5-tuple of floats (k1, k2, p1, p2, k3); None, or 4 values, pad with zeros."""
    if dist is None:
        return (0.0,) * 5
    d = [float(v) for v in np.asarray(dist, dtype=float).ravel()]
    if len(d) not in (4, 5) or not all(math.isfinite(v) for v in d):
        raise ValueError(f"camera.distortion must be 4 or 5 finite numbers (k1, k2, p1, p2[, k3]),"
                         f" not {list(d)}")
    return tuple(d + [0.0] * (5 - len(d)))  # type: ignore[return-value]


def is_zero(dist: Sequence[float] | np.ndarray | None) -> bool:
    """Whether ``dist`` is no distortion at all."""
    return not any(as_dist(dist))


def K_of(camera: Camera) -> np.ndarray:
    """3x3 calibration matrix in OpenCV pixel coordinates: ``camera.K_opencv`` (alpha on the
    diagonal, principal point ((W - 1) / 2 + x0, (H - 1) / 2 + y0))."""
    return camera.K_opencv


def _radial(r: np.ndarray, d: Dist) -> np.ndarray:
    r2 = r * r
    return r * (1.0 + r2 * (d[0] + r2 * (d[1] + r2 * d[4])))


def _corner_radius(camera: Camera) -> float:
    """Largest normalized distance of a frame corner (pixel centre) from the principal point."""
    K = K_of(camera)
    xs = np.array([0.0, camera.width - 1.0]) - K[0, 2]
    ys = np.array([0.0, camera.height - 1.0]) - K[1, 2]
    return float(np.max(np.hypot(xs[:, None], ys[None, :]))) / camera.alpha


def _fold_message(d: Dist, why: str) -> str:
    return f"camera.distortion {[round(v, 6) for v in d]} folds the image: {why}"


@lru_cache(maxsize=16)
def _undistorted(camera: Camera, d: Dist) -> tuple[np.ndarray, np.ndarray, float]:
    """Normalized pinhole coordinates (xn, yn) float64 (H, W) of every pixel's ray, and the
    largest reprojection error (px) of that inversion (``_cv_undistort``, then two Newton
    steps on the distortion model)."""
    W, H = camera.width, camera.height
    K = K_of(camera)
    u, v = np.meshgrid(np.arange(W, dtype=np.float64), np.arange(H, dtype=np.float64))
    pts = np.stack((u.ravel(), v.ravel()), axis=1).reshape(-1, 1, 2)
    xy = _cv_undistort(pts, K, d, None).reshape(-1, 2)
    x, y = xy[:, 0].astype(np.float64), xy[:, 1].astype(np.float64)
    a = camera.alpha
    xd = (u.ravel() - K[0, 2]) / a
    yd = (v.ravel() - K[1, 2]) / a
    for _ in range(2):  # Newton on distort(x, y) = (xd, yd): the fixed point can stall near a fold
        fx, fy, jxx, jxy, jyx, jyy = _distort_jac(x, y, d)
        ex, ey = fx - xd, fy - yd
        det = jxx * jyy - jxy * jyx
        ok = np.abs(det) > 1e-12
        det = np.where(ok, det, 1.0)
        x = x - np.where(ok, (jyy * ex - jxy * ey) / det, 0.0)
        y = y - np.where(ok, (jxx * ey - jyx * ex) / det, 0.0)
    fx, fy = _distort_jac(x, y, d)[:2]
    err = float(np.max(np.hypot(fx - xd, fy - yd))) * a if len(x) else 0.0
    return x.reshape(H, W), y.reshape(H, W), err


def _cv_undistort(pts: np.ndarray, K: np.ndarray, d: Dist, P: np.ndarray | None) -> np.ndarray:
    """OpenCV's iterative undistortion with ``UNDISTORT_CRIT`` (``undistortPointsIter`` in OpenCV
    4, ``undistortPoints`` with criteria in OpenCV 5, which dropped the former)."""
    if hasattr(cv2, "undistortPointsIter"):
        return cv2.undistortPointsIter(pts, K, np.array(d), None, P, UNDISTORT_CRIT)
    return cv2.undistortPoints(pts, K, np.array(d), R=None, P=P, criteria=UNDISTORT_CRIT)


def _distort_jac(x: np.ndarray, y: np.ndarray, d: Dist):
    """OpenCV's distortion of normalized points and its Jacobian: (xd, yd, dxd/dx, dxd/dy,
    dyd/dx, dyd/dy)."""
    k1, k2, p1, p2, k3 = d
    r2 = x * x + y * y
    g = 1.0 + r2 * (k1 + r2 * (k2 + r2 * k3))
    dg = k1 + r2 * (2.0 * k2 + 3.0 * k3 * r2)  # dg / d(r^2)
    xd = x * g + 2.0 * p1 * x * y + p2 * (r2 + 2.0 * x * x)
    yd = y * g + p1 * (r2 + 2.0 * y * y) + 2.0 * p2 * x * y
    jxx = g + 2.0 * x * x * dg + 2.0 * p1 * y + 6.0 * p2 * x
    jxy = 2.0 * x * y * dg + 2.0 * p1 * x + 2.0 * p2 * y
    jyx = 2.0 * x * y * dg + 2.0 * p1 * x + 2.0 * p2 * y
    jyy = g + 2.0 * y * y * dg + 6.0 * p1 * y + 2.0 * p2 * x
    return xd, yd, jxx, jxy, jyx, jyy


def _wide_size(camera: Camera, d: Dist, motion_px: float) -> tuple[int, int]:
    """(W, H) of the centred wide pinhole that holds every ray of the frame, ``MARGIN_PX`` +
    ``motion_px`` inside its edges (even, at least the frame's size)."""
    x, y, _ = _undistorted(camera, d)
    a = camera.alpha
    m = MARGIN_PX + max(0.0, float(motion_px))
    out = []
    for ext, own in ((np.max(np.abs(x)), camera.width), (np.max(np.abs(y)), camera.height)):
        n = math.ceil(2.0 * (a * float(ext) + m) + 1.0 - 1e-9)  # (n - 1) / 2 >= a ext + m
        out.append(max(own, n + (n % 2)))
    return out[0], out[1]


def check_distortion(camera: Camera, dist: Sequence[float] | np.ndarray | None) -> None:
    """Raise ValueError (one line) unless ``dist`` is a usable distortion of ``camera``.

    Unusable: the radial mapping r -> r (1 + k1 r^2 + k2 r^4 + k3 r^6) stops growing before it
    reaches the frame's farthest corner (the lens folds: some pixels would have no ray, others
    two), the frame's rays cannot be inverted to 1e-3 px, or the wide render would be larger than
    ``MAX_RENDER_PX`` on a side. For the default camera (640x480, alpha = 600 px, corners at
    r = 0.665) barrel distortion with k1 alone is usable down to k1 = -0.3345; pincushion
    (k1 > 0) always is.
    """
    d = as_dist(dist)
    if not any(d):
        return
    a = camera.alpha
    rc = _corner_radius(camera)
    reach = lens_reach(d)
    if reach < rc:
        raise ValueError(_fold_message(d, (
            f"the radius it maps to stops growing at {reach * a:.0f} px from the principal "
            f"point, inside the frame (its corners are {rc * a:.0f} px out)")))
    if math.isinf(reach) and float(_radial(np.array([20.0]), d)[0]) < rc:
        raise ValueError(_fold_message(d, f"no ray within 87 deg reaches the corners "
                                          f"({rc * a:.0f} px out)"))
    err = _undistorted(camera, d)[2]
    if not err < 1e-3:
        raise ValueError(_fold_message(d, f"its inverse misses some pixels by {err:.2g} px"))
    W, H = _wide_size(camera, d, 0.0)
    if max(W, H) > MAX_RENDER_PX:
        raise ValueError(f"camera.distortion {[round(v, 6) for v in d]} needs a {W}x{H} ideal "
                         f"render (more than {MAX_RENDER_PX} px on a side)")


def render_camera(camera: Camera, dist: Sequence[float] | np.ndarray | None,
                  motion_px: float = 0.0) -> Camera:
    """The ideal pinhole to render for the distorted frame of ``camera``.

    Same focal_mm and pixel_um (same alpha), principal point centred, width and height the least
    even numbers (at least the frame's own) that hold the ray of every pixel of the frame
    ``MARGIN_PX`` + ``motion_px`` inside the edge (``motion_px``: the most that motion blur and
    rolling shutter shift a sample, see ``shutter``). ``camera`` itself when there is no
    distortion and no motion margin (no warp then).
    """
    d = as_dist(dist)
    if not any(d) and motion_px <= 0.0:
        return camera
    W, H = _wide_size(camera, d, motion_px)
    return Camera(W, H, camera.focal_mm, camera.pixel_um, (0.0, 0.0))


@lru_cache(maxsize=16)
def _frame_map(camera: Camera, d: Dist, wide: Camera) -> tuple[np.ndarray, np.ndarray]:
    W, H = camera.width, camera.height
    if wide == camera and not any(d):
        mx, my = np.meshgrid(np.arange(W, dtype=np.float32), np.arange(H, dtype=np.float32))
    else:
        x, y, _ = _undistorted(camera, d)
        Kw = K_of(wide)
        mx = (Kw[0, 0] * x + Kw[0, 2]).astype(np.float32)
        my = (Kw[1, 1] * y + Kw[1, 2]).astype(np.float32)
    mx.setflags(write=False)
    my.setflags(write=False)
    return mx, my


def frame_map(camera: Camera, dist: Sequence[float] | np.ndarray | None,
              wide: Camera) -> tuple[np.ndarray, np.ndarray]:
    """(mapx, mapy) float32 (H, W) for ``cv2.remap``: for every pixel of the real (distorted)
    frame of ``camera``, the position in the ideal render of ``wide`` (OpenCV pixel coordinates)
    that its ray hits. Exact to ~1e-6 px (before the float32 rounding); cached (read-only)."""
    return _frame_map(camera, as_dist(dist), wide)


def covered(mapx: np.ndarray, mapy: np.ndarray, wide: Camera) -> bool:
    """Whether every sample of the maps lies inside the wide image (no border pixel is read)."""
    return bool(mapx.min() >= 0.0 and mapy.min() >= 0.0 and mapx.max() <= wide.width - 1
                and mapy.max() <= wide.height - 1)


def undistort_points(pts_px: np.ndarray, camera_K_believed: np.ndarray,
                     dist: Sequence[float] | np.ndarray | None) -> np.ndarray:
    """Points (N, 2) of a distorted image (OpenCV pixel coordinates) moved to where the ideal
    pinhole of the same K puts their rays: OpenCV's iterative undistortion (``_cv_undistort``) with
    P = K, to 1e-9 px."""
    p = np.asarray(pts_px, dtype=np.float64).reshape(-1, 1, 2)
    d = as_dist(dist)
    if len(p) == 0 or not any(d):
        return p.reshape(-1, 2).copy()
    K = np.asarray(camera_K_believed, dtype=np.float64)
    out = _cv_undistort(p, K, d, K)
    return out.reshape(-1, 2).astype(np.float64)

"""The run video's left panel: the onboard image with the corners in use (yellow) and vertical
lines at the measured epipoles e23 (current vs target, red) and e21 (current vs initial, blue),
relative to the image centre; on a route run, the current key's image in its lower right corner.

The image is the frame the rendered sensing just measured, a render made for the video (mujoco
plant, exact or points sensing), or a dark panel (kinematic plant) with the projected points.
"""

from __future__ import annotations

import math

import cv2
import numpy as np

from epivs_mj.geometry import Camera, Pose
from epivs_mj.outputs.frame_layout import AA, BLACK, BLUE, KEY_H, KEY_W, PANEL_H, PANEL_W, RED, WHITE, YELLOW
from epivs_mj.outputs.frame_text import label

#: A route's current key as the panel shows it: its name and its image (KEY_W x KEY_H) or None.
KeyThumb = tuple[str, np.ndarray | None]


def key_thumbnail(key) -> KeyThumb:
    """The name and the image, shrunk to KEY_W x KEY_H, of ``key`` (a ``route.Key``)."""
    img = None
    if key.image is not None:
        img = cv2.resize(np.asarray(key.image, dtype=np.uint8), (KEY_W, KEY_H),
                         interpolation=cv2.INTER_AREA)
    return f"key {key.index}", img


def _camera_image(cam: Camera, sensing, plant) -> tuple[np.ndarray, str]:
    """The onboard image of the period (a copy, at the camera's size) and its title."""
    last = getattr(sensing, "last_image", None)
    if last is not None:  # rendered sensing: the frame it just measured
        return np.array(last, dtype=np.uint8, copy=True), "onboard camera"
    if hasattr(plant, "world"):
        return np.array(plant.render("onboard"), dtype=np.uint8, copy=True), "onboard camera"
    img = np.full((cam.height, cam.width, 3), 30, np.uint8)
    return img, "projected points (no image)" if hasattr(sensing, "points") else "exact epipoles (no image)"


def _corners(cam: Camera, sensing, pose: Pose) -> tuple[np.ndarray, str]:
    """The corners in use (N, 2) in OpenCV pixels and the title's note on them."""
    tracker = getattr(sensing, "tracker", None)
    if tracker is not None:
        pts = np.asarray(tracker.pts, dtype=float).reshape(-1, 2)  # OpenCV pixels
        return pts, f", {len(pts)} tracked corners"
    if hasattr(sensing, "points"):
        uv, vis = cam.project(pose, sensing.points)
        pts = uv[vis] + np.array([(cam.width - 1) / 2.0, (cam.height - 1) / 2.0])
        return pts, f", {len(pts)} points in view"
    return np.zeros((0, 2)), ""


def _epipoles(img: np.ndarray, cam: Camera, reading) -> None:
    """Vertical lines at the finite epipoles e23 and e21 with their tags, or an arrow at the side
    of the panel for one off the image."""
    sx = PANEL_W / cam.width
    for i, (name, e, colour) in enumerate((("e23", reading.e23, RED), ("e21", reading.e21, BLUE))):
        if not math.isfinite(e):
            continue
        u = (e + (cam.width - 1) / 2.0) * sx
        y = 40 + 26 * i  # the tag's top
        if 0 <= u <= PANEL_W - 1:
            ui = int(round(u))
            cv2.line(img, (ui, 0), (ui, PANEL_H - 1), colour, 2, AA)
            label(img, name, (ui + 3 if ui < PANEL_W - 50 else ui - 42, y), box=colour, alpha=1.0)
        else:  # off the image: an arrow at the side it is on
            x0, x1 = (PANEL_W - 30, PANEL_W - 4) if u > 0 else (30, 4)
            cv2.arrowedLine(img, (x0, y + 10), (x1, y + 10), colour, 2, AA, tipLength=0.4)
            label(img, name, (x0 - 42 if u > 0 else x0 + 4, y), box=colour, alpha=1.0)


def _key(img: np.ndarray, key: KeyThumb) -> None:
    """The route's current key in the lower right corner: its image, framed, and its name."""
    name, key_img = key
    x0, y0 = PANEL_W - KEY_W - 6, PANEL_H - KEY_H - 6
    if key_img is not None:
        img[y0:y0 + KEY_H, x0:x0 + KEY_W] = key_img
        cv2.rectangle(img, (x0 - 1, y0 - 1), (x0 + KEY_W, y0 + KEY_H), WHITE, 1)
    label(img, f"target: {name}" + ("" if key_img is not None else " (no image)"),
          (x0, y0 - 22 if key_img is not None else PANEL_H - 28))


def onboard_panel(cam: Camera, sensing, plant, pose: Pose, reading,
                  key: KeyThumb | None = None) -> np.ndarray:
    """The PANEL_W x PANEL_H onboard panel of one control period (``reading`` its measurement)."""
    img, title = _camera_image(cam, sensing, plant)
    pts, note = _corners(cam, sensing, pose)
    title += note
    for u, v in np.rint(pts).astype(int):
        cv2.circle(img, (u, v), 4, BLACK, -1, AA)
        cv2.circle(img, (u, v), 3, YELLOW, -1, AA)
    if img.shape[:2] != (PANEL_H, PANEL_W):
        img = cv2.resize(img, (PANEL_W, PANEL_H), interpolation=cv2.INTER_AREA)
    _epipoles(img, cam, reading)
    label(img, title, (6, 6))
    if key is not None:
        _key(img, key)
    return img

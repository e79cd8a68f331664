"""Run videos: onboard view with corners and epipoles beside an external view, H.264 MP4.

``epivs-mj run SCENARIO --out DIR --video`` writes ``DIR/video.mp4``. The loop calls
``RunVideo.record`` once per control period, after the period's row of ``log.csv`` is written, so
every frame is the state the log describes (frames come from the run, never from re-simulating):

* left, 640 x 480: the onboard image (on the mujoco plant the frame the rendered sensing just
  measured, or a render made for the video under exact / points sensing; on the kinematic plant a
  drawing of the projected points, or a blank panel under exact sensing) with the corners in use
  (yellow) and vertical lines at the measured epipoles, relative to the image centre: e23 (current
  vs target, red) and e21 (current vs initial, blue), when finite;
* right, 640 x 480: the robot's ``tracking`` camera (it follows the robot, looking ahead at the
  patterns) with the path so far (blue), the start (green) and the target pose (red) drawn on the
  floor, and a top-down inset in its lower right corner (path, start, target pose, the robot and
  its heading); or a schematic top view for the kinematic plant;
* below, a text strip: time, step, the active law (the command's ``mode``), v and w, the pose and
  the sensing's problem of the period, if any; on the last frame, how the run ended (the stop
  reason and message of metrics.json).

Titles, legends and the inset's title are light text on a dark, semi-opaque box (``label``), the
epipole tags white on a box of their line's colour; all text is wrapped to the width it has
(``wrap``, by the text's measured width) and the strip's text shrinks rather than overflow. Only
the kinematic top view's tick numbers and axis names are plain dark text, on its light panel.

Frames are 1280 x 592 (even, multiples of 8), written with imageio-ffmpeg (libx264, yuv420p,
``+faststart``), which plays in any browser; OpenCV's wheels cannot write H.264. The file is
written as ``video.part.mp4`` and renamed when the writer is closed, which the loop does however
the run ends, so ``video.mp4`` is always a finished file; a run that ended before its first
control period leaves none.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import NamedTuple

import cv2
import numpy as np

from epivs_mj.geometry import TARGET, Camera, Pose

PANEL_W, PANEL_H, STRIP_H = 640, 480, 112
FRAME_SIZE = (2 * PANEL_W, PANEL_H + STRIP_H)  # (width, height) of every frame
INSET_W, INSET_H = 200, 150  # the top-down inset of the tracking view
INSET_TITLE_H = 18  # its title line, above the map
KEY_W, KEY_H = 192, 144  # a route's current key image, in the onboard panel
# RGB colours.
RED, BLUE, GREEN, YELLOW = (220, 40, 40), (40, 90, 230), (30, 160, 50), (250, 210, 20)
WHITE, BLACK, GREY, DARK = (255, 255, 255), (0, 0, 0), (150, 150, 150), (40, 40, 40)
LIGHT_BLUE, LIGHT_GREEN, LIGHT_RED = (90, 170, 255), (80, 220, 100), (255, 90, 90)  # on dark
BOX_ALPHA = 0.65  # opacity of the dark box under labels
FONT = cv2.FONT_HERSHEY_SIMPLEX
AA = cv2.LINE_AA


class VideoWriter:
    """Appends RGB frames of one size to an H.264 / yuv420p MP4 at ``fps``.

    Opens ffmpeg on the first frame; writes ``<stem>.part.mp4`` beside ``path`` and renames it to
    ``path`` on ``close``. No frame, no file (an older file at ``path`` is removed at once).
    """

    def __init__(self, path: Path | str, fps: float):
        self.path = Path(path)
        self.part = self.path.with_name(self.path.stem + ".part" + self.path.suffix)
        self.fps = float(fps)
        self.frames = 0
        self._w = None
        for p in (self.path, self.part):
            p.unlink(missing_ok=True)

    def add(self, frame: np.ndarray) -> None:
        if self._w is None:
            import imageio.v2 as imageio

            self._w = imageio.get_writer(
                str(self.part), format="FFMPEG", fps=self.fps, codec="libx264", pixelformat="yuv420p",
                macro_block_size=8, quality=7, ffmpeg_log_level="error",
                output_params=["-preset", "veryfast", "-movflags", "+faststart"])
        self._w.append_data(frame)
        self.frames += 1

    def close(self) -> int:
        """Finish the file; the number of frames written. Safe to call twice."""
        if self._w is not None:
            self._w.close()
            self._w = None
            self.part.replace(self.path)
        return self.frames


# --- the top view of the kinematic plant ---------------------------------------------------------


class View(NamedTuple):
    """A top view of the floor, ``w`` x ``h`` px: paper point (cx, cz) at its centre, ``scale`` px
    per metre."""

    cx: float
    cz: float
    scale: float
    w: int = PANEL_W
    h: int = PANEL_H


def top_px(view: View, x, z) -> np.ndarray:
    """View pixels (..., 2) of floor points (x, z) in metres: x to the right, z (forward) up."""
    x, z = np.asarray(x, dtype=float), np.asarray(z, dtype=float)
    u = view.w / 2.0 + view.scale * (x - view.cx)
    v = view.h / 2.0 - view.scale * (z - view.cz)
    return np.rint(np.stack((u, v), axis=-1)).astype(np.int32)


def fit_view(xz: np.ndarray, margin_m: float = 0.5, fill: float = 0.86,
             size: tuple[int, int] = (PANEL_W, PANEL_H)) -> View:
    """The view of ``size`` (w, h) that shows every point of ``xz`` (N, 2) with ``margin_m``
    around them."""
    lo, hi = xz.min(axis=0) - margin_m, xz.max(axis=0) + margin_m
    span = np.maximum(hi - lo, 1.0)
    scale = fill * min(size[0] / span[0], size[1] / span[1])
    c = (lo + hi) / 2.0
    return View(float(c[0]), float(c[1]), float(scale), int(size[0]), int(size[1]))


def _tick(scale: float, min_px: float = 55.0) -> float:
    """Grid spacing (m): the smallest of 0.1, 0.25, 0.5, 1, 2, 5, ... at least ``min_px`` apart."""
    for step in (0.1, 0.25, 0.5, 1.0, 2.0, 5.0, 10.0, 20.0, 50.0):
        if step * scale >= min_px:
            return step
    return 100.0


def top_view(view: View, path: np.ndarray, start: Pose, pose: Pose,
             target: Pose = TARGET) -> np.ndarray:
    """Schematic top view: metre grid and axes, path so far, start, target and robot."""
    img = np.full((PANEL_H, PANEL_W, 3), 248, np.uint8)
    step = _tick(view.scale)
    half_w, half_h = PANEL_W / 2.0 / view.scale, PANEL_H / 2.0 / view.scale
    for x in np.arange(math.ceil((view.cx - half_w) / step), math.floor((view.cx + half_w) / step) + 1):
        u = int(top_px(view, x * step, 0.0)[0])
        cv2.line(img, (u, 0), (u, PANEL_H - 1), (120, 120, 120) if x == 0 else (215, 215, 215), 1)
        cv2.putText(img, f"{x * step:g}", (u + 3, PANEL_H - 8), FONT, 0.4, DARK, 1, AA)
    for z in np.arange(math.ceil((view.cz - half_h) / step), math.floor((view.cz + half_h) / step) + 1):
        v = int(top_px(view, 0.0, z * step)[1])
        cv2.line(img, (0, v), (PANEL_W - 1, v), (120, 120, 120) if z == 0 else (215, 215, 215), 1)
        cv2.putText(img, f"{z * step:g}", (4, v - 4), FONT, 0.4, DARK, 1, AA)
    cv2.putText(img, "x (m)", (PANEL_W - 60, PANEL_H - 24), FONT, 0.5, DARK, 1, AA)
    if len(path) > 1:
        cv2.polylines(img, [top_px(view, path[:, 0], path[:, 1])], False, BLUE, 2, AA)
    tgt = top_px(view, target.x, target.z)
    cv2.circle(img, tuple(int(c) for c in tgt), 14, RED, 2, AA)
    for p, colour in ((target, RED), (start, GREEN), (pose, BLACK)):
        _glyph(img, top_px(view, p.x, p.z), p.phi, colour)
    x1 = label(img, "top view", (6, 6))[2]
    cv2.putText(img, "z (m)", (x1 + 10, 22), FONT, 0.5, DARK, 1, AA)  # axis names: dark on light
    _legend(img, (("path", BLUE), ("start", GREEN), ("target", RED), ("robot", BLACK)),
            (PANEL_W - 6, 6))
    return img


def _glyph(img: np.ndarray, at: np.ndarray, phi: float, colour: tuple, size: float = 12.0) -> None:
    """A triangle at pixel ``at`` pointing along the heading, forward (-sin phi, cos phi) in (x, z)."""
    f = np.array([-math.sin(phi), -math.cos(phi)])  # image y grows downward, z up
    left = np.array([f[1], -f[0]])
    tri = np.array([at + 1.2 * size * f, at - 0.6 * size * f + 0.5 * size * left,
                    at - 0.6 * size * f - 0.5 * size * left])
    cv2.polylines(img, [np.rint(tri).astype(np.int32)], True, colour, 2, AA)


def _legend(img: np.ndarray, items: tuple[tuple[str, tuple], ...], top_right: tuple[int, int],
            scale: float = 0.45) -> None:
    """Colour swatches and names, one a line, on a dark box whose top right corner is at
    ``top_right``."""
    tw = max(text_width(name, scale) for name, _ in items)
    lh = line_height(scale)
    x1, y0 = top_right
    x0 = x1 - (tw + 32)
    _dark_box(img, (x0, y0, x1, y0 + lh * len(items) + 8))
    for i, (name, colour) in enumerate(items):
        y = y0 + 4 + lh * i
        cv2.rectangle(img, (x0 + 6, y + 4), (x0 + 20, y + lh - 4), colour, -1)
        cv2.rectangle(img, (x0 + 6, y + 4), (x0 + 20, y + lh - 4), WHITE, 1)
        _put(img, name, (x0 + 26, y), WHITE, scale)


# --- text: measured, wrapped, on a dark box ------------------------------------------------------


def text_width(s: str, scale: float) -> int:
    """Width (px) of ``s`` in FONT at ``scale``, thickness 1, as cv2 draws it."""
    return cv2.getTextSize(s, FONT, scale, 1)[0][0]


def line_height(scale: float) -> int:
    """Pixels from one line's top to the next's in FONT at ``scale`` (ascent, descent, a gap)."""
    (_, h), base = cv2.getTextSize("Ag", FONT, scale, 1)
    return h + base + max(2, round(6 * scale))


def wrap(text: str, width: int, scale: float) -> list[str]:
    """``text`` broken into lines no wider than ``width`` px in FONT at ``scale``.

    Breaks at spaces; a word wider than ``width`` on its own is broken between characters (a
    single character wider than ``width`` is the only thing that can exceed it). Newlines are kept.
    """
    lines: list[str] = []
    for para in text.split("\n"):
        line = ""
        for word in para.split(" "):
            joined = f"{line} {word}" if line else word
            if text_width(joined, scale) <= width:
                line = joined
                continue
            if line.strip():
                lines.append(line.rstrip())
            while len(word) > 1 and text_width(word, scale) > width:
                k = 1
                while k < len(word) and text_width(word[: k + 1], scale) <= width:
                    k += 1
                lines.append(word[:k])
                word = word[k:]
            line = word
        lines.append(line.rstrip())
    return lines


def fit_text(paragraphs: list[str], width: int, height: int, scale: float,
             min_scale: float = 0.3) -> tuple[list[str], float]:
    """The lines of ``paragraphs`` wrapped to ``width`` and the largest scale, from ``scale`` down
    in steps of 0.05 to ``min_scale``, at which they fit ``height``."""
    while True:
        lines = [line for p in paragraphs for line in wrap(p, width, scale)]
        if len(lines) * line_height(scale) <= height or scale <= min_scale + 1e-9:
            return lines, scale
        scale = round(scale - 0.05, 2)


def _dark_box(img: np.ndarray, box: tuple[int, int, int, int], colour: tuple = BLACK,
              alpha: float = BOX_ALPHA) -> None:
    """Blend ``colour`` at ``alpha`` into the pixels of ``box`` (x0, y0, x1, y1), clipped to
    the image."""
    h, w = img.shape[:2]
    x0, y0, x1, y1 = max(0, box[0]), max(0, box[1]), min(w, box[2]), min(h, box[3])
    if x1 > x0 and y1 > y0:
        roi = img[y0:y1, x0:x1]
        roi[:] = np.rint(roi * (1.0 - alpha) + np.array(colour) * alpha).astype(np.uint8)


def _put(img: np.ndarray, s: str, top_left: tuple[int, int], colour: tuple, scale: float) -> None:
    """One line of text whose line box starts at ``top_left`` (cv2 anchors at the baseline)."""
    (_, h), _ = cv2.getTextSize("Ag", FONT, scale, 1)
    gap = max(1, round(3 * scale))
    cv2.putText(img, s, (top_left[0], top_left[1] + gap + h), FONT, scale, colour, 1, AA)


def label(img: np.ndarray, text: str, top_left: tuple[int, int], colour: tuple = WHITE,
          scale: float = 0.5, box: tuple = BLACK, alpha: float = BOX_ALPHA,
          max_width: int | None = None) -> tuple[int, int, int, int]:
    """``text`` on a box of colour ``box`` (dark, semi-opaque by default), wrapped to
    ``max_width`` (default: up to the image's right edge); the box (x0, y0, x1, y1) drawn."""
    pad = 4
    x, y = top_left
    room = (img.shape[1] - x if max_width is None else max_width) - 2 * pad
    lines = wrap(text, max(room, 1), scale)
    lh = line_height(scale)
    rect = (x, y, x + 2 * pad + max(text_width(s, scale) for s in lines), y + lh * len(lines) + pad)
    _dark_box(img, rect, box, alpha)
    for i, s in enumerate(lines):
        _put(img, s, (x + pad, y + pad // 2 + lh * i), colour, scale)
    return rect


# --- the top-down inset of the tracking view -----------------------------------------------------


def inset_map(view: View, path: np.ndarray, start: Pose, pose: Pose,
              target: Pose = TARGET) -> np.ndarray:
    """A title line over a ``view.w`` x ``view.h`` top-down map, for blending onto a dark box:
    faint grid, path so far, start, target pose and the robot with its heading; black where
    nothing is drawn."""
    out = np.zeros((INSET_TITLE_H + view.h, view.w, 3), np.uint8)
    img = out[INSET_TITLE_H:]  # the map (a view: drawing on it draws on ``out``)
    step = _tick(view.scale, min_px=25.0)
    lo = np.array([view.cx - view.w / 2 / view.scale, view.cz - view.h / 2 / view.scale])
    hi = np.array([view.cx + view.w / 2 / view.scale, view.cz + view.h / 2 / view.scale])
    for x in np.arange(math.ceil(lo[0] / step), math.floor(hi[0] / step) + 1) * step:
        u = int(top_px(view, x, 0.0)[0])
        cv2.line(img, (u, 0), (u, view.h - 1), (70, 70, 70), 1)
    for z in np.arange(math.ceil(lo[1] / step), math.floor(hi[1] / step) + 1) * step:
        v = int(top_px(view, 0.0, z)[1])
        cv2.line(img, (0, v), (view.w - 1, v), (70, 70, 70), 1)
    if len(path) > 1:
        cv2.polylines(img, [top_px(view, path[:, 0], path[:, 1])], False, LIGHT_BLUE, 2, AA)
    cv2.circle(img, tuple(int(c) for c in top_px(view, target.x, target.z)), 9, LIGHT_RED, 1, AA)
    for p, colour in ((target, LIGHT_RED), (start, LIGHT_GREEN), (pose, WHITE)):
        _glyph(img, top_px(view, p.x, p.z), p.phi, colour, size=8.0)
    label(out, f"top view, grid {step:g} m", (1, 0), (220, 220, 220), 0.4, alpha=0.0)
    cv2.line(out, (0, INSET_TITLE_H - 1), (view.w - 1, INSET_TITLE_H - 1), (120, 120, 120), 1)
    return out


def draw_inset(img: np.ndarray, inset: np.ndarray, top_left: tuple[int, int]) -> None:
    """Put ``inset`` (from ``inset_map``) on a dark box at ``top_left``, with a thin frame."""
    h, w = inset.shape[:2]
    x, y = top_left
    _dark_box(img, (x, y, x + w, y + h), alpha=0.7)
    roi = img[y : y + h, x : x + w]
    drawn = inset.any(axis=2)
    roi[drawn] = inset[drawn]
    cv2.rectangle(img, (x, y), (x + w - 1, y + h - 1), (200, 200, 200), 1)


# --- the overview camera of the MuJoCo scene -----------------------------------------------------


def overview_px(model, data, camera: str, size: tuple[int, int], xz: np.ndarray,
                near_m: float = 0.2) -> tuple[np.ndarray, np.ndarray]:
    """Pixels (N, 2) in the ``camera`` image of ``size`` (w, h) of floor points (N, 2) paper (x, z),
    and which of them lie at least ``near_m`` in front of the camera (the others are put far off
    the image; draw nothing that ends at one).

    MuJoCo cameras look along their -z with image x right, y up; fovy is the vertical field of view.
    """
    import mujoco

    cid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_CAMERA, camera)
    pos, R = data.cam_xpos[cid], data.cam_xmat[cid].reshape(3, 3)
    xz = np.atleast_2d(np.asarray(xz, dtype=float))
    world = np.column_stack((xz[:, 1], -xz[:, 0], np.full(len(xz), 0.01)))  # world.py's mapping
    pc = (world - pos) @ R  # coordinates along the camera's x, y, z axes
    w, h = size
    f = 0.5 * h / math.tan(math.radians(model.cam_fovy[cid]) / 2.0)
    depth = -pc[:, 2]
    ok = depth >= near_m
    d = np.where(ok, depth, 1.0)
    px = np.column_stack((w / 2.0 + f * pc[:, 0] / d, h / 2.0 - f * pc[:, 1] / d)) - 0.5
    px[~ok] = -1e4
    return np.rint(np.clip(px, -1e4, 1e4)).astype(np.int32), ok


def runs(ok: np.ndarray) -> list[slice]:
    """The slices of the consecutive runs of True in ``ok`` (N,), at least two long."""
    edges = np.flatnonzero(np.diff(np.concatenate(([0], ok.astype(np.int8), [0]))))
    return [slice(a, b) for a, b in zip(edges[::2], edges[1::2], strict=True) if b - a > 1]


# --- one frame per control period ----------------------------------------------------------------


class RunVideo:
    """Composes and writes one frame per control period of a run; ``record`` is the loop's hook.

    Args:
        path: the MP4 to write (``DIR/video.mp4``).
        fps: frames per second (one frame per period plays in real time at the camera rate).
        camera: the true onboard camera (image size, intrinsics for projected points).
        start: the start pose (drawn in the external view).
        plant: the run's plant; a ``MujocoPlant`` (it has ``world``) renders both views.
        sensing: the run's sensing: ``last_image`` and ``tracker`` (rendered), ``points`` (points).
    """

    CAMERA = "tracking"  # the external view: models/p3dx/p3dx.xml's camera that follows the robot

    def __init__(self, path: Path | str, fps: float, camera: Camera, start: Pose, plant, sensing):
        self.writer = VideoWriter(path, fps)
        self.cam = camera
        self.start = start
        self.plant = plant
        self.sensing = sensing
        self.mujoco = hasattr(plant, "world")
        self.path: list[tuple[float, float]] = []
        self._view: View | None = None
        self._inset: View | None = None
        self._frame = np.zeros((FRAME_SIZE[1], FRAME_SIZE[0], 3), np.uint8)
        self._pending: tuple | None = None  # the state of the frame in _frame, not yet written
        self.target = TARGET  # the target pose drawn: C3, or a route's current key (``aim``)
        self._key: tuple[str, np.ndarray | None] | None = None

    def aim(self, key) -> None:
        """A route run (``epivs_mj.route.teach``): from now on the target is ``key`` (a ``route.Key``),
        whose image is shown in the onboard panel's lower right corner."""
        self.target = key.pose
        img = None
        if key.image is not None:
            img = cv2.resize(np.asarray(key.image, dtype=np.uint8), (KEY_W, KEY_H),
                             interpolation=cv2.INTER_AREA)
        self._key = (f"key {key.index}", img)

    def record(self, t: float, pose: Pose, cmd, reading) -> None:
        """Add the frame of one control period (the state of its log row).

        Each frame is written when the next one comes, or by ``close``, which can add the way the
        run ended to the last one's strip.
        """
        if self._pending is not None:
            self.writer.add(self._frame)
        self.path.append((pose.x, pose.z))
        frame = self._frame
        frame[:PANEL_H, :PANEL_W] = self._onboard(pose, reading)
        frame[:PANEL_H, PANEL_W:] = self._external(pose)
        frame[PANEL_H:] = self._strip(t, pose, cmd, reading)
        self._pending = (t, pose, cmd, reading)

    def close(self, ending: str = "") -> int:
        """Write the last frame, its strip naming ``ending`` (how the run ended) if given, and
        finish ``video.mp4``; the number of frames. Safe to call twice."""
        if self._pending is not None:
            if ending:
                self._frame[PANEL_H:] = self._strip(*self._pending, ending=ending)
            self.writer.add(self._frame)
            self._pending = None
        return self.writer.close()

    # -- panels ------------------------------------------------------------------------------

    def _onboard(self, pose: Pose, reading) -> np.ndarray:
        cam, s = self.cam, self.sensing
        title = "onboard camera"
        last = getattr(s, "last_image", None)
        if last is not None:  # rendered sensing: the frame it just measured
            img = np.array(last, dtype=np.uint8, copy=True)
        elif self.mujoco:
            img = np.array(self.plant.render("onboard"), dtype=np.uint8, copy=True)
        else:
            img = np.full((cam.height, cam.width, 3), 30, np.uint8)
            title = "projected points (no image)" if hasattr(s, "points") else "exact epipoles (no image)"
        tracker = getattr(s, "tracker", None)
        if tracker is not None:
            pts = np.asarray(tracker.pts, dtype=float).reshape(-1, 2)  # OpenCV pixels
            title += f", {len(pts)} tracked corners"
        elif hasattr(s, "points"):
            uv, vis = cam.project(pose, s.points)
            pts = uv[vis] + np.array([(cam.width - 1) / 2.0, (cam.height - 1) / 2.0])
            title += f", {len(pts)} points in view"
        else:
            pts = np.zeros((0, 2))
        for u, v in np.rint(pts).astype(int):
            cv2.circle(img, (u, v), 4, BLACK, -1, AA)
            cv2.circle(img, (u, v), 3, YELLOW, -1, AA)
        if img.shape[:2] != (PANEL_H, PANEL_W):
            img = cv2.resize(img, (PANEL_W, PANEL_H), interpolation=cv2.INTER_AREA)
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
        label(img, title, (6, 6))
        if self._key is not None:
            name, key_img = self._key
            x0, y0 = PANEL_W - KEY_W - 6, PANEL_H - KEY_H - 6
            if key_img is not None:
                img[y0:y0 + KEY_H, x0:x0 + KEY_W] = key_img
                cv2.rectangle(img, (x0 - 1, y0 - 1), (x0 + KEY_W, y0 + KEY_H), WHITE, 1)
            label(img, f"target: {name}" + ("" if key_img is not None else " (no image)"),
                  (x0, y0 - 22 if key_img is not None else PANEL_H - 28))
        return img

    def _external(self, pose: Pose) -> np.ndarray:
        path = np.array(self.path)
        if not self.mujoco:
            needed = np.vstack((path, [[self.start.x, self.start.z], [self.target.x, self.target.z]]))
            if self._view is None or not _inside(self._view, needed):
                self._view = fit_view(needed)  # zooms out only when the path leaves the view
            return top_view(self._view, path, self.start, pose, self.target)
        w = self.plant.world
        img = np.array(self.plant.render(self.CAMERA), dtype=np.uint8, copy=True)
        size = (img.shape[1], img.shape[0])

        def px(xz) -> tuple[np.ndarray, np.ndarray]:
            return overview_px(w.model, w.data, self.CAMERA, size, np.asarray(xz, dtype=float))

        if len(path) > 1:
            uv, ok = px(path)
            cv2.polylines(img, [uv[r] for r in runs(ok)], False, BLUE, 2, AA)
        for p, colour in ((self.start, GREEN), (self.target, RED)):
            fwd = (p.x - 0.5 * math.sin(p.phi), p.z + 0.5 * math.cos(p.phi))
            (a, b), ok = px([(p.x, p.z), fwd])
            if not ok.all():  # behind the camera
                continue
            cv2.circle(img, tuple(int(c) for c in a), 6, colour, 2, AA)
            cv2.arrowedLine(img, tuple(int(c) for c in a), tuple(int(c) for c in b), colour, 2, AA,
                            tipLength=0.3)
        if size != (PANEL_W, PANEL_H):
            img = cv2.resize(img, (PANEL_W, PANEL_H), interpolation=cv2.INTER_AREA)
        _legend(img, (("path", BLUE), ("start", GREEN), ("target", RED)), (PANEL_W - 6, 6))
        label(img, "tracking camera", (6, 6))
        draw_inset(img, self._inset_map(path, pose), (PANEL_W - INSET_W - 6, PANEL_H - INSET_H - 6))
        return img

    def _inset_map(self, path: np.ndarray, pose: Pose) -> np.ndarray:
        """The top-down inset; its view zooms out only when the path leaves it."""
        needed = np.vstack((path, [[self.start.x, self.start.z], [self.target.x, self.target.z]]))
        if self._inset is None or not _inside(self._inset, needed, pad_px=10):
            self._inset = fit_view(needed, margin_m=0.3, fill=0.9, size=(INSET_W, INSET_H - INSET_TITLE_H))
        return inset_map(self._inset, path, self.start, pose, self.target)

    def _strip(self, t: float, pose: Pose, cmd, reading, ending: str = "") -> np.ndarray:
        """The text strip: state and command, pose and epipoles, the period's problem and how the
        run ended (last frame), wrapped to the width and scaled down to fit."""
        strip = np.zeros((STRIP_H, 2 * PANEL_W, 3), np.uint8)
        line1 = (f"t = {t:6.2f} s    step {cmd.step}    law: {cmd.mode:<12s}   v = {cmd.v:+.3f} m/s    "
                 f"w = {cmd.w:+.4f} rad/s ({math.degrees(cmd.w):+6.2f} deg/s)")
        line2 = (f"pose x = {pose.x:+.3f} m  z = {pose.z:+.3f} m  phi = {math.degrees(pose.phi):+7.2f} deg"
                 f"    e23 = {reading.e23:+.1f} px  e21 = {reading.e21:+.1f} px")
        items = [(line1, WHITE), (line2, (205, 205, 205))]
        if reading.problem:
            items.append((f"problem: {reading.problem}", (255, 200, 120)))
        if ending:
            good = ending.startswith("converged")
            items.append((f"run ended: {ending}", (140, 235, 140) if good else (255, 130, 130)))
        _, scale = strip_lines([s for s, _ in items])
        y, lh = STRIP_PAD, line_height(scale)
        for s, colour in items:
            for line in wrap(s, STRIP_TEXT_W, scale):
                _put(strip, line, (STRIP_PAD, y), colour, scale)
                y += lh
        return strip


STRIP_PAD = 8
STRIP_TEXT_W = 2 * PANEL_W - 2 * STRIP_PAD  # the strip's text width (px)


def strip_lines(paragraphs: list[str]) -> tuple[list[str], float]:
    """The strip's lines and font scale: ``paragraphs`` wrapped to the frame's width, at 0.55 or
    smaller so that all of them fit the strip's height."""
    return fit_text(paragraphs, STRIP_TEXT_W, STRIP_H - 2 * STRIP_PAD, 0.55)


def _inside(view: View, xz: np.ndarray, pad_px: int = 16) -> bool:
    p = top_px(view, xz[:, 0], xz[:, 1])
    return bool(np.all((p >= pad_px) & (p <= np.array([view.w, view.h]) - pad_px)))

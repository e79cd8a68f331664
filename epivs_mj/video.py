"""Run videos: onboard view with corners and epipoles beside an external view, H.264 MP4.

``epivs-mj run SCENARIO --out DIR --video`` writes ``DIR/video.mp4``. The loop calls
``RunVideo.record`` once per control period, after the period's row of ``log.csv`` is written, so
every frame is the state the log describes (frames come from the run, never from re-simulating):

* left, 640 x 480: the onboard image (on the mujoco plant the frame the rendered sensing just
  measured, or a render made for the video under exact / points sensing; on the kinematic plant a
  drawing of the projected points, or a blank panel under exact sensing) with the corners in use
  (yellow) and vertical lines at the measured epipoles, relative to the image centre: e23 (current
  vs target, red) and e21 (current vs initial, blue), when finite;
* right, 640 x 480: the scene's ``overview`` camera with the path so far (blue), the start (green)
  and the target pose (red) drawn in, or a schematic top view for the kinematic plant;
* below, a text strip: time, step, the active law (the command's ``mode``), v and w, the pose and
  the sensing's problem of the period, if any.

Frames are 1280 x 536 (even, multiples of 8), written with imageio-ffmpeg (libx264, yuv420p,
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

from .geometry import TARGET, Camera, Pose

PANEL_W, PANEL_H, STRIP_H = 640, 480, 56
FRAME_SIZE = (2 * PANEL_W, PANEL_H + STRIP_H)  # (width, height) of every frame
# RGB colours.
RED, BLUE, GREEN, YELLOW = (220, 40, 40), (40, 90, 230), (30, 160, 50), (250, 210, 20)
WHITE, BLACK, GREY, DARK = (255, 255, 255), (0, 0, 0), (150, 150, 150), (40, 40, 40)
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
    """A top view of the floor: paper point (cx, cz) at the panel centre, ``scale`` px per metre."""

    cx: float
    cz: float
    scale: float


def top_px(view: View, x, z) -> np.ndarray:
    """Panel pixels (..., 2) of floor points (x, z) in metres: x to the right, z (forward) up."""
    x, z = np.asarray(x, dtype=float), np.asarray(z, dtype=float)
    u = PANEL_W / 2.0 + view.scale * (x - view.cx)
    v = PANEL_H / 2.0 - view.scale * (z - view.cz)
    return np.rint(np.stack((u, v), axis=-1)).astype(np.int32)


def fit_view(xz: np.ndarray, margin_m: float = 0.5, fill: float = 0.86) -> View:
    """The view that shows every point of ``xz`` (N, 2) with ``margin_m`` around them."""
    lo, hi = xz.min(axis=0) - margin_m, xz.max(axis=0) + margin_m
    span = np.maximum(hi - lo, 1.0)
    scale = fill * min(PANEL_W / span[0], PANEL_H / span[1])
    c = (lo + hi) / 2.0
    return View(float(c[0]), float(c[1]), float(scale))


def _tick(scale: float, min_px: float = 55.0) -> float:
    """Grid spacing (m): the smallest of 0.1, 0.25, 0.5, 1, 2, 5, ... at least ``min_px`` apart."""
    for step in (0.1, 0.25, 0.5, 1.0, 2.0, 5.0, 10.0, 20.0, 50.0):
        if step * scale >= min_px:
            return step
    return 100.0


def top_view(view: View, path: np.ndarray, start: Pose, pose: Pose) -> np.ndarray:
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
    cv2.putText(img, "z (m)", (40, 18), FONT, 0.5, DARK, 1, AA)
    if len(path) > 1:
        cv2.polylines(img, [top_px(view, path[:, 0], path[:, 1])], False, BLUE, 2, AA)
    tgt = top_px(view, TARGET.x, TARGET.z)
    cv2.circle(img, tuple(int(c) for c in tgt), 14, RED, 2, AA)
    for p, colour in ((TARGET, RED), (start, GREEN), (pose, BLACK)):
        _glyph(img, top_px(view, p.x, p.z), p.phi, colour)
    _legend(img, (("path", BLUE), ("start", GREEN), ("target", RED), ("robot", BLACK)),
            (PANEL_W - 90, 40), outline=False)
    cv2.putText(img, "top view", (PANEL_W - 90, 18), FONT, 0.5, DARK, 1, AA)
    return img


def _glyph(img: np.ndarray, at: np.ndarray, phi: float, colour: tuple, size: float = 12.0) -> None:
    """A triangle at pixel ``at`` pointing along the heading, forward (-sin phi, cos phi) in (x, z)."""
    f = np.array([-math.sin(phi), -math.cos(phi)])  # image y grows downward, z up
    left = np.array([f[1], -f[0]])
    tri = np.array([at + 1.2 * size * f, at - 0.6 * size * f + 0.5 * size * left,
                    at - 0.6 * size * f - 0.5 * size * left])
    cv2.polylines(img, [np.rint(tri).astype(np.int32)], True, colour, 2, AA)


def _legend(img: np.ndarray, items: tuple[tuple[str, tuple], ...], at: tuple[int, int],
            outline: bool = True) -> None:
    """Colour swatches and names, one a line from ``at``; white outlined text, or dark plain text."""
    x, y = at
    for i, (name, colour) in enumerate(items):
        yy = y + 18 * i
        cv2.rectangle(img, (x, yy - 8), (x + 14, yy + 2), colour, -1)
        if outline:
            _text(img, name, (x + 20, yy + 2), WHITE, 0.45)
        else:
            cv2.putText(img, name, (x + 20, yy + 2), FONT, 0.45, DARK, 1, AA)


# --- the overview camera of the MuJoCo scene -----------------------------------------------------


def overview_px(model, data, camera: str, size: tuple[int, int], xz: np.ndarray) -> np.ndarray:
    """Pixels (N, 2) in the ``camera`` image of ``size`` (w, h) of floor points (N, 2) paper (x, z).

    MuJoCo cameras look along their -z with image x right, y up; fovy is the vertical field of view.
    Points behind the camera are put far off the image.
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
    ok = depth > 1e-3
    d = np.where(ok, depth, 1.0)
    px = np.column_stack((w / 2.0 + f * pc[:, 0] / d, h / 2.0 - f * pc[:, 1] / d)) - 0.5
    px[~ok] = -1e4
    return np.rint(np.clip(px, -1e4, 1e4)).astype(np.int32)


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

    OVERVIEW = "overview"

    def __init__(self, path: Path | str, fps: float, camera: Camera, start: Pose, plant, sensing):
        self.writer = VideoWriter(path, fps)
        self.cam = camera
        self.start = start
        self.plant = plant
        self.sensing = sensing
        self.mujoco = hasattr(plant, "world")
        self.path: list[tuple[float, float]] = []
        self._view: View | None = None
        self._frame = np.zeros((FRAME_SIZE[1], FRAME_SIZE[0], 3), np.uint8)

    def record(self, t: float, pose: Pose, cmd, reading) -> None:
        """Add the frame of one control period (the state of its log row)."""
        self.path.append((pose.x, pose.z))
        frame = self._frame
        frame[:PANEL_H, :PANEL_W] = self._onboard(pose, reading)
        frame[:PANEL_H, PANEL_W:] = self._external(pose)
        frame[PANEL_H:] = self._strip(t, pose, cmd, reading)
        self.writer.add(frame)

    def close(self) -> int:
        """Finish ``video.mp4``; the number of frames."""
        return self.writer.close()

    # -- panels ------------------------------------------------------------------------------

    def _onboard(self, pose: Pose, reading) -> np.ndarray:
        cam, s = self.cam, self.sensing
        label = "onboard camera"
        last = getattr(s, "last_image", None)
        if last is not None:  # rendered sensing: the frame it just measured
            img = np.array(last, dtype=np.uint8, copy=True)
        elif self.mujoco:
            img = np.array(self.plant.render("onboard"), dtype=np.uint8, copy=True)
        else:
            img = np.full((cam.height, cam.width, 3), 30, np.uint8)
            label = "projected points (no image)" if hasattr(s, "points") else "exact epipoles (no image)"
        tracker = getattr(s, "tracker", None)
        if tracker is not None:
            pts = np.asarray(tracker.pts, dtype=float).reshape(-1, 2)  # OpenCV pixels
            label += f", {len(pts)} tracked corners"
        elif hasattr(s, "points"):
            uv, vis = cam.project(pose, s.points)
            pts = uv[vis] + np.array([(cam.width - 1) / 2.0, (cam.height - 1) / 2.0])
            label += f", {len(pts)} points in view"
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
            y = 44 + 22 * i
            if 0 <= u <= PANEL_W - 1:
                ui = int(round(u))
                cv2.line(img, (ui, 0), (ui, PANEL_H - 1), colour, 2, AA)
                _tag(img, name, (ui + 3 if ui < PANEL_W - 50 else ui - 38, y), colour)
            else:  # off the image: an arrow at the side it is on
                x0, x1 = (PANEL_W - 30, PANEL_W - 4) if u > 0 else (30, 4)
                cv2.arrowedLine(img, (x0, y), (x1, y), colour, 2, AA, tipLength=0.4)
                _tag(img, name, (x0 - 38 if u > 0 else x0 + 4, y + 5), colour)
        _text(img, label, (8, 20), WHITE)
        return img

    def _external(self, pose: Pose) -> np.ndarray:
        path = np.array(self.path)
        if not self.mujoco:
            needed = np.vstack((path, [[self.start.x, self.start.z], [TARGET.x, TARGET.z]]))
            if self._view is None or not _inside(self._view, needed):
                self._view = fit_view(needed)  # zooms out only when the path leaves the view
            return top_view(self._view, path, self.start, pose)
        w = self.plant.world
        img = np.array(self.plant.render(self.OVERVIEW), dtype=np.uint8, copy=True)
        size = (img.shape[1], img.shape[0])

        def px(xz) -> np.ndarray:
            return overview_px(w.model, w.data, self.OVERVIEW, size, np.asarray(xz, dtype=float))

        if len(path) > 1:
            cv2.polylines(img, [px(path)], False, BLUE, 2, AA)
        for p, colour in ((self.start, GREEN), (TARGET, RED)):
            fwd = (p.x - 0.5 * math.sin(p.phi), p.z + 0.5 * math.cos(p.phi))
            a, b = px([(p.x, p.z), fwd])
            cv2.circle(img, tuple(int(c) for c in a), 6, colour, 2, AA)
            cv2.arrowedLine(img, tuple(int(c) for c in a), tuple(int(c) for c in b), colour, 2, AA,
                            tipLength=0.3)
        if size != (PANEL_W, PANEL_H):
            img = cv2.resize(img, (PANEL_W, PANEL_H), interpolation=cv2.INTER_AREA)
        _legend(img, (("path", BLUE), ("start", GREEN), ("target", RED)), (PANEL_W - 90, 40))
        _text(img, "overview camera", (8, 20), WHITE)
        return img

    def _strip(self, t: float, pose: Pose, cmd, reading) -> np.ndarray:
        strip = np.zeros((STRIP_H, 2 * PANEL_W, 3), np.uint8)
        line1 = (f"t = {t:6.2f} s    step {cmd.step}    law: {cmd.mode:<12s}   v = {cmd.v:+.3f} m/s    "
                 f"w = {cmd.w:+.4f} rad/s ({math.degrees(cmd.w):+6.2f} deg/s)")
        line2 = (f"pose x = {pose.x:+.3f} m  z = {pose.z:+.3f} m  phi = {math.degrees(pose.phi):+7.2f} deg"
                 f"    e23 = {reading.e23:+.1f} px  e21 = {reading.e21:+.1f} px")
        if reading.problem:
            line2 += f"    {reading.problem}"
        cv2.putText(strip, line1, (10, 22), FONT, 0.6, WHITE, 1, AA)
        cv2.putText(strip, line2[:150], (10, 46), FONT, 0.5, (200, 200, 200), 1, AA)
        return strip


def _inside(view: View, xz: np.ndarray, pad_px: int = 16) -> bool:
    p = top_px(view, xz[:, 0], xz[:, 1])
    return bool(np.all((p >= pad_px) & (p <= np.array([PANEL_W, PANEL_H]) - pad_px)))


def _tag(img: np.ndarray, s: str, at: tuple[int, int], colour: tuple) -> None:
    """White text on a box of ``colour``: a label that reads on a busy image."""
    (w, h), _ = cv2.getTextSize(s, FONT, 0.5, 1)
    cv2.rectangle(img, (at[0] - 2, at[1] - h - 3), (at[0] + w + 2, at[1] + 4), colour, -1)
    cv2.putText(img, s, at, FONT, 0.5, WHITE, 1, AA)


def _text(img: np.ndarray, s: str, at: tuple[int, int], colour: tuple, scale: float = 0.5) -> None:
    """Text with a dark outline, legible on any background."""
    cv2.putText(img, s, at, FONT, scale, BLACK, 3, AA)
    cv2.putText(img, s, at, FONT, scale, colour, 1, AA)

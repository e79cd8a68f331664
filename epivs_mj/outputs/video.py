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

The panels are drawn by ``onboard_panel``, ``tracking_panel`` and ``top_view``, the strip by
``status_strip``, all text by ``frame_text``; ``frame_layout`` holds the sizes and colours. This
module composes the frames and writes them.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from epivs_mj.geometry import TARGET, Camera, Pose
from epivs_mj.outputs.frame_layout import FRAME_SIZE, INSET_H, INSET_TITLE_H, INSET_W, PANEL_H, PANEL_W
from epivs_mj.outputs.onboard_panel import KeyThumb, key_thumbnail, onboard_panel
from epivs_mj.outputs.status_strip import status_strip
from epivs_mj.outputs.top_view import View, follow, inset_map, top_view
from epivs_mj.outputs.tracking_panel import CAMERA, tracking_panel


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

    CAMERA = CAMERA  # the external view: models/p3dx/p3dx.xml's camera that follows the robot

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
        self._key: KeyThumb | None = None

    def aim(self, key) -> None:
        """A route run (``epivs_mj.route.teach``): from now on the target is ``key`` (a ``route.Key``),
        whose image is shown in the onboard panel's lower right corner."""
        self.target = key.pose
        self._key = key_thumbnail(key)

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
        """The onboard panel of the period (``onboard_panel``), with the route's key if any."""
        return onboard_panel(self.cam, self.sensing, self.plant, pose, reading, self._key)

    def _external(self, pose: Pose) -> np.ndarray:
        """The tracking camera's panel (mujoco plant) or the schematic top view (kinematic); either
        view zooms out only when the path leaves it."""
        path = np.array(self.path)
        needed = np.vstack((path, [[self.start.x, self.start.z], [self.target.x, self.target.z]]))
        if not self.mujoco:
            self._view = follow(self._view, needed)
            return top_view(self._view, path, self.start, pose, self.target)
        self._inset = follow(self._inset, needed, pad_px=10, margin_m=0.3, fill=0.9,
                             size=(INSET_W, INSET_H - INSET_TITLE_H))
        inset = inset_map(self._inset, path, self.start, pose, self.target)
        return tracking_panel(self.plant, path, self.start, self.target, inset, self.CAMERA)

    def _strip(self, t: float, pose: Pose, cmd, reading, ending: str = "") -> np.ndarray:
        """The text strip of the period (``status_strip``)."""
        return status_strip(t, pose, cmd, reading, ending)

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

Frames are 1280 x 592 (even, multiples of 8), written by imageio-ffmpeg's ffmpeg (libx264,
yuv420p, ``+faststart``), which plays in any browser; OpenCV's wheels cannot write H.264. The file
is written as ``video.part.mp4`` and renamed when the writer is closed, which the loop does however
the run ends, so ``video.mp4`` is always a finished file; a run that ended before its first
control period leaves none. A video that cannot be written (a full disk: ffmpeg fails) is no
file at all, and ``close`` raises ``record.WriteError`` naming it and ffmpeg's reason.

The video never takes the room the run's own record needs: before each frame the writer reads the
free space of its folder, and below ``RESERVE_BYTES`` (1 MiB) it stops ffmpeg, removes the part
file and fails as a full disk (``ENOSPC``). Without that, the encoder and ``log.csv`` raced for a
disk's last bytes, and which lost (the video: the run converges; the log: ``write_failed``) hung
on how fast ffmpeg ran beside the loop.

The panels are drawn by ``onboard_panel``, ``tracking_panel`` and ``top_view``, the strip by
``status_strip``, all text by ``frame_text``; ``frame_layout`` holds the sizes and colours. This
module composes the frames and writes them.
"""

from __future__ import annotations

import errno
import os
import shutil
import subprocess
import threading
from fractions import Fraction
from pathlib import Path

import numpy as np

from epivs_mj.geometry import TARGET, Camera, Pose
from epivs_mj.outputs.frame_layout import FRAME_SIZE, INSET_H, INSET_TITLE_H, INSET_W, PANEL_H, PANEL_W
from epivs_mj.outputs.onboard_panel import KeyThumb, key_thumbnail, onboard_panel
from epivs_mj.outputs.record import WriteError
from epivs_mj.outputs.status_strip import status_strip
from epivs_mj.outputs.top_view import View, follow, inset_map, top_view
from epivs_mj.outputs.tracking_panel import CAMERA, tracking_panel

#: Reasons ffmpeg may give for a file it could not write, as ``os.strerror`` words them.
_WRITE_ERRNOS = (errno.ENOSPC, errno.EDQUOT, errno.EIO, errno.EROFS, errno.EACCES, errno.ENOENT,
                 errno.EFBIG)
#: Free bytes the video leaves on its disk for the run's log, metrics and plots.
RESERVE_BYTES = 1 << 20


class VideoWriter:
    """Appends RGB frames of one size to an H.264 / yuv420p MP4 at ``fps``.

    Starts ffmpeg on the first frame; writes ``<stem>.part.mp4`` beside ``path`` and renames it to
    ``path`` on ``close``. No frame, no file (an older file at ``path`` is removed at once). When
    ffmpeg fails (a full disk), the frames after are dropped, the part file is removed and
    ``close`` raises ``WriteError``: never a torn ``path``, never ffmpeg's own lines on stderr.
    Below ``RESERVE_BYTES`` of free space it stops as a full disk would, before the run's record
    meets one.
    """

    def __init__(self, path: Path | str, fps: float):
        self.path = Path(path)
        self.part = self.path.with_name(self.path.stem + ".part" + self.path.suffix)
        self.fps = float(fps)
        self.frames = 0
        self.failed: WriteError | None = None
        self._told = False  # ``failed`` raised by ``close``
        self._p: subprocess.Popen | None = None
        self._log = bytearray()  # the end of ffmpeg's stderr
        for p in (self.path, self.part):
            p.unlink(missing_ok=True)

    def _start(self, frame: np.ndarray) -> None:
        """ffmpeg, as imageio-ffmpeg's ``write_frames`` runs it, its stderr read here."""
        import imageio_ffmpeg

        h, w = frame.shape[:2]
        cmd = [imageio_ffmpeg.get_ffmpeg_exe(), "-y", "-f", "rawvideo", "-vcodec", "rawvideo",
               "-s", f"{w}x{h}", "-pix_fmt", "rgb24", "-r", str(Fraction(self.fps).limit_denominator()),
               "-i", "-", "-an", "-vcodec", "libx264", "-pix_fmt", "yuv420p", "-crf", "15",
               "-v", "error", "-preset", "veryfast", "-movflags", "+faststart", str(self.part)]
        self._p = subprocess.Popen(cmd, stdin=subprocess.PIPE, stdout=subprocess.DEVNULL,
                                   stderr=subprocess.PIPE, start_new_session=True)  # no SIGINT
        self._reader = threading.Thread(target=self._drain, args=(self._p.stderr,), daemon=True)
        self._reader.start()

    def _drain(self, pipe) -> None:
        for line in pipe:
            self._log = (self._log + line)[-4096:]

    def add(self, frame: np.ndarray) -> None:
        if self.failed is not None:
            return
        if self._short_of_room():
            self._stop()
            return
        try:
            if self._p is None:
                self._start(frame)
            self._p.stdin.write(np.ascontiguousarray(frame, np.uint8).data)
        except OSError as exc:  # ffmpeg gone (its file failed), or never started
            self._finish(exc)
            return
        self.frames += 1

    def _short_of_room(self) -> bool:
        try:
            return shutil.disk_usage(self.part.parent).free < RESERVE_BYTES
        except OSError:  # the folder gone: ffmpeg's own failure names it
            return False

    def _stop(self) -> None:
        """Kill ffmpeg, remove the part file and fail as a full disk (``RESERVE_BYTES``)."""
        p, self._p = self._p, None
        if p is not None:
            p.kill()
            p.wait()
            self._reader.join()
            for pipe in (p.stdin, p.stderr):
                try:
                    pipe.close()
                except OSError:
                    pass
        self.part.unlink(missing_ok=True)
        self.failed = WriteError(errno.ENOSPC, os.strerror(errno.ENOSPC), str(self.path))

    def _finish(self, exc: OSError | None = None) -> None:
        """Wait for ffmpeg; rename the part file, or remove it and set ``failed`` when ffmpeg (or
        ``exc``) failed."""
        p, self._p = self._p, None
        code = 0
        if p is not None:
            try:
                p.stdin.close()
            except OSError:
                pass
            code = p.wait()
            self._reader.join()
        if exc is None and code == 0:
            try:
                self.part.replace(self.path)
                return
            except OSError as err:
                exc = err
        self.part.unlink(missing_ok=True)
        self.failed = WriteError(*self._reason(code, exc), str(self.path))

    def _reason(self, code: int, exc: OSError | None) -> tuple[int | None, str]:
        """(errno, text) of a failure: the system's reason in ffmpeg's words, else its last line."""
        text = self._log.decode(errors="replace")
        for e in _WRITE_ERRNOS:
            if os.strerror(e) in text:
                return e, os.strerror(e)
        lines = [ln.strip() for ln in text.splitlines() if ln.strip()]
        if lines:
            return None, lines[-1]
        if code:
            return None, f"ffmpeg exited with code {code}"
        return exc.errno, exc.strerror or str(exc)

    def close(self) -> int:
        """Finish the file; the number of frames written. Raises ``WriteError`` once when the
        video could not be written. Safe to call twice."""
        if self._p is not None:
            self._finish()
        if self.failed is not None and not self._told:
            self._told = True
            raise self.failed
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
        if self.writer.failed is not None:  # the file failed: no frame is kept, none is drawn
            return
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
        finish ``video.mp4``; the number of frames. Safe to call twice. ``record.WriteError`` (no
        file) when the video could not be written."""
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

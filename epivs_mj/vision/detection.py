"""Corner detection on the rendered images: Shi-Tomasi corners (``goodFeaturesToTrack``) refined
to sub-pixel accuracy (``cornerSubPix``) on a grey image; the checkerboard saddles of the coded
patterns are strong responses.

Coordinates: OpenCV pixel coordinates (pixel centres on integers) in the whole corner pipeline
(``detection``, ``identification``, ``tracker``); ``centred`` converts them to pixels relative to
the image centre ((W - 1) / 2, (H - 1) / 2), the coordinates of every F estimate (the controller
assumes the principal point at the centre).
"""

from __future__ import annotations

import cv2
import numpy as np

from epivs_mj.vision.params import DEFAULT_PARAMS, VisionParams

#: Sub-pixel refinement stop criterion (iterations, squared step in px^2: 0.03 px).
SUBPIX_CRIT = (cv2.TERM_CRITERIA_EPS + cv2.TERM_CRITERIA_MAX_ITER, 40, 1e-3)


def gray(rgb: np.ndarray) -> np.ndarray:
    """uint8 (H, W) grey image (ITU-R BT.601 luma) of a uint8 RGB (H, W, 3) image."""
    return cv2.cvtColor(np.ascontiguousarray(rgb), cv2.COLOR_RGB2GRAY)


def centred(pts: np.ndarray, width: int, height: int) -> np.ndarray:
    """OpenCV pixel coordinates (N, 2) -> relative to the image centre ((W - 1) / 2, (H - 1) / 2)."""
    return np.asarray(pts, dtype=float) - np.array([(width - 1) / 2.0, (height - 1) / 2.0])


def refine(g: np.ndarray, pts: np.ndarray, half: int = 3,
           crit: tuple[int, int, float] = SUBPIX_CRIT) -> np.ndarray:
    """Sub-pixel saddle positions (N, 2) float32 near ``pts`` in the grey image ``g``."""
    if len(pts) == 0:
        return np.empty((0, 2), np.float32)
    p = np.ascontiguousarray(pts, dtype=np.float32).reshape(-1, 1, 2)
    return cv2.cornerSubPix(g, p, (half, half), (-1, -1), crit).reshape(-1, 2)


def detect_raw(g: np.ndarray, prm: VisionParams) -> np.ndarray:
    """Shi-Tomasi corners (N, 2) float32 at whole pixels."""
    c = cv2.goodFeaturesToTrack(g, prm.max_corners, prm.quality, prm.min_distance, blockSize=3)
    return np.empty((0, 2), np.float32) if c is None else c.reshape(-1, 2)


def detect_corners(g: np.ndarray, prm: VisionParams = DEFAULT_PARAMS) -> np.ndarray:
    """Sub-pixel corners (N, 2) float32 (OpenCV pixel coordinates) of a grey image."""
    return refine(g, detect_raw(g, prm), prm.subpix_half)

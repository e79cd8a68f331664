"""What a camera sees of a layout's pattern corners: in front of it, inside its image, on the front
side of their board and not hidden behind (or grazing the outline of) another board. Pure numpy.
"""

from __future__ import annotations

from functools import cache

import numpy as np

from epivs_mj.geometry import TARGET, Camera, Pose
from epivs_mj.world.boards import CAMERA_HEIGHT, Board
from epivs_mj.world.corners import corner_ids, corner_table
from epivs_mj.world.layouts import LAB, Layout


def _occluded(origin: np.ndarray, points: np.ndarray, boards: tuple[Board, ...],
              own: np.ndarray, pad_per_m: float = 0.0) -> np.ndarray:
    """True where the segment origin -> point crosses another board (its pattern area or the grey
    frame around it, which stands on the floor), grown by ``pad_per_m`` metres per metre of range
    (a fixed margin in pixels: a corner that grazes a nearer board's edge is not cleanly seen)."""
    out = np.zeros(len(points), dtype=bool)
    d = points - origin
    for k, b in enumerate(boards):
        n = b.normal
        denom = d @ n
        # a segment parallel to the board (denom = 0) gives t = +-inf and NaN hits: never inside
        with np.errstate(divide="ignore", invalid="ignore"):
            t = (np.asarray(b.centre) - origin) @ n / denom
            hit = origin + t[:, None] * d
            rel = hit - np.asarray(b.centre)
            pad = pad_per_m * np.linalg.norm(hit - origin, axis=1)
            w, h = b.size
            top = -0.5 * h - b.frame_margin - pad  # paper y (down) relative to the centre row
            floor = CAMERA_HEIGHT - b.centre[1]
            inside = ((np.abs(rel @ b.u) <= 0.5 * w + b.frame_margin + pad)
                      & (rel[:, 1] >= top) & (rel[:, 1] <= floor))
        out |= (own != k) & (t > 1e-9) & (t < 1 - 1e-9) & inside
    return out


def visible_points(camera: Camera, pose: Pose, points: np.ndarray, board: np.ndarray,
                   margin_px: float = 0.0, occluder_px: float = 4.0,
                   layout: Layout = LAB) -> np.ndarray:
    """(N,) bool: which ``points`` (N, 3) on boards ``board`` (N,) the camera at ``pose`` sees: in
    front of it, inside the image (minus ``margin_px``), on the front side of their board, neither
    hidden behind another board nor within ``occluder_px`` of a nearer board's outline."""
    uv, vis = camera.project(pose, points)
    half = np.array([camera.width / 2.0, camera.height / 2.0]) - margin_px
    vis &= np.all(np.abs(uv) < half, axis=1)
    origin = np.array([pose.x, 0.0, pose.z])
    boards = layout.boards
    normals = np.array([b.normal for b in boards])[board]
    centres = np.array([b.centre for b in boards])[board]
    vis &= np.einsum("ij,ij->i", origin - centres, normals) > 0.0
    vis &= ~_occluded(origin, points, boards, board, occluder_px / camera.alpha)
    return vis


def visible_corners(camera: Camera, pose: Pose, margin_px: float = 0.0,
                    occluder_px: float = 4.0, layout: Layout = LAB) -> np.ndarray:
    """(N,) bool: the pattern corners (``pattern_corners(layout)``) that the camera at ``pose``
    sees (see ``visible_points``)."""
    return visible_points(camera, pose, corner_table(layout)[0], corner_ids(layout).board,
                          margin_px, occluder_px, layout)


def shared_corners(camera: Camera, pose: Pose, margin_px: float = 0.0, layout: Layout = LAB) -> int:
    """How many pattern corners the camera sees both at ``pose`` and at the target C3: the most
    correspondences the I2-I3 pair can have there (``visible_corners`` of both views).

    The paper assumes enough of the target scene in view all along the path (sec. 4): with a
    conventional camera that holds while the robot's heading stays within about one field of view
    of the target's (see ``workspace.rendered_workspace``)."""
    return int(np.count_nonzero(visible_corners(camera, pose, margin_px, layout=layout)
                                & _target_view(camera, margin_px, layout)))


@cache
def _target_view(camera: Camera, margin_px: float, layout: Layout = LAB) -> np.ndarray:
    """``visible_corners`` at the target C3, once per camera and layout (read-only)."""
    vis = visible_corners(camera, TARGET, margin_px, layout=layout)
    vis.setflags(write=False)
    return vis

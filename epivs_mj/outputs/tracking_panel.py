"""The run video's right panel on the mujoco plant: the robot's ``tracking`` camera (it follows
the robot, looking ahead at the patterns) with the path so far (blue), the start (green) and the
target pose (red) drawn on the floor, and a top-down inset in its lower right corner."""

from __future__ import annotations

import math

import cv2
import numpy as np

from epivs_mj.geometry import Pose
from epivs_mj.outputs.frame_layout import AA, BLUE, GREEN, INSET_H, INSET_W, PANEL_H, PANEL_W, RED
from epivs_mj.outputs.frame_text import label, legend
from epivs_mj.outputs.top_view import draw_inset

#: The external view: models/p3dx/p3dx.xml's camera that follows the robot.
CAMERA = "tracking"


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


def tracking_panel(plant, path: np.ndarray, start: Pose, target: Pose, inset: np.ndarray,
                   camera: str = CAMERA) -> np.ndarray:
    """The PANEL_W x PANEL_H panel: ``camera``'s render of ``plant`` (a ``MujocoPlant``) with the
    path so far (N, 2), the start and the target pose (a ring and a heading arrow each, where in
    front of the camera), a legend, and ``inset`` (``top_view.inset_map``) in its lower right."""
    w = plant.world
    img = np.array(plant.render(camera), dtype=np.uint8, copy=True)
    size = (img.shape[1], img.shape[0])

    def px(xz) -> tuple[np.ndarray, np.ndarray]:
        return overview_px(w.model, w.data, camera, size, np.asarray(xz, dtype=float))

    if len(path) > 1:
        uv, ok = px(path)
        cv2.polylines(img, [uv[r] for r in runs(ok)], False, BLUE, 2, AA)
    for p, colour in ((start, GREEN), (target, RED)):
        fwd = (p.x - 0.5 * math.sin(p.phi), p.z + 0.5 * math.cos(p.phi))
        (a, b), ok = px([(p.x, p.z), fwd])
        if not ok.all():  # behind the camera
            continue
        cv2.circle(img, tuple(int(c) for c in a), 6, colour, 2, AA)
        cv2.arrowedLine(img, tuple(int(c) for c in a), tuple(int(c) for c in b), colour, 2, AA,
                        tipLength=0.3)
    if size != (PANEL_W, PANEL_H):
        img = cv2.resize(img, (PANEL_W, PANEL_H), interpolation=cv2.INTER_AREA)
    legend(img, (("path", BLUE), ("start", GREEN), ("target", RED)), (PANEL_W - 6, 6))
    label(img, "tracking camera", (6, 6))
    draw_inset(img, inset, (PANEL_W - INSET_W - 6, PANEL_H - INSET_H - 6))
    return img

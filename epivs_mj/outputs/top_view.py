"""Top views of the floor in the run video: the kinematic plant's schematic panel (metre grid,
path, start, target, robot) and the top-down inset of the tracking camera's panel.

A view zooms out only when the path leaves it (``follow``), so that it holds still while it can.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import cv2
import numpy as np

from epivs_mj.geometry import TARGET, Pose
from epivs_mj.outputs.frame_layout import (
    AA,
    BLACK,
    BLUE,
    DARK,
    FONT,
    GREEN,
    INSET_TITLE_H,
    LIGHT_BLUE,
    LIGHT_GREEN,
    LIGHT_RED,
    PANEL_H,
    PANEL_W,
    RED,
    WHITE,
)
from epivs_mj.outputs.frame_text import dark_box, label, legend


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


def _inside(view: View, xz: np.ndarray, pad_px: int = 16) -> bool:
    """Whether every point of ``xz`` (N, 2) lies at least ``pad_px`` inside the view's edges."""
    p = top_px(view, xz[:, 0], xz[:, 1])
    return bool(np.all((p >= pad_px) & (p <= np.array([view.w, view.h]) - pad_px)))


def follow(view: View | None, xz: np.ndarray, pad_px: int = 16, **fit) -> View:
    """``view`` while it shows every point of ``xz`` ``pad_px`` inside its edges, else the view
    ``fit_view(xz, **fit)``: it zooms out only when the path leaves it."""
    if view is None or not _inside(view, xz, pad_px):
        return fit_view(xz, **fit)
    return view


def _tick(scale: float, min_px: float = 55.0) -> float:
    """Grid spacing (m): the smallest of 0.1, 0.25, 0.5, 1, 2, 5, ... at least ``min_px`` apart."""
    for step in (0.1, 0.25, 0.5, 1.0, 2.0, 5.0, 10.0, 20.0, 50.0):
        if step * scale >= min_px:
            return step
    return 100.0


def draw_robot(img: np.ndarray, at: np.ndarray, phi: float, colour: tuple, size: float = 12.0) -> None:
    """A triangle at pixel ``at`` pointing along the heading, forward (-sin phi, cos phi) in (x, z)."""
    f = np.array([-math.sin(phi), -math.cos(phi)])  # image y grows downward, z up
    left = np.array([f[1], -f[0]])
    tri = np.array([at + 1.2 * size * f, at - 0.6 * size * f + 0.5 * size * left,
                    at - 0.6 * size * f - 0.5 * size * left])
    cv2.polylines(img, [np.rint(tri).astype(np.int32)], True, colour, 2, AA)


def _metre_grid(img: np.ndarray, view: View) -> None:
    """The top view's grid lines (the axes darker) and their numbers, in metres."""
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


def top_view(view: View, path: np.ndarray, start: Pose, pose: Pose,
             target: Pose = TARGET) -> np.ndarray:
    """Schematic top view: metre grid and axes, path so far, start, target and robot."""
    img = np.full((PANEL_H, PANEL_W, 3), 248, np.uint8)
    _metre_grid(img, view)
    cv2.putText(img, "x (m)", (PANEL_W - 60, PANEL_H - 24), FONT, 0.5, DARK, 1, AA)
    if len(path) > 1:
        cv2.polylines(img, [top_px(view, path[:, 0], path[:, 1])], False, BLUE, 2, AA)
    tgt = top_px(view, target.x, target.z)
    cv2.circle(img, tuple(int(c) for c in tgt), 14, RED, 2, AA)
    for p, colour in ((target, RED), (start, GREEN), (pose, BLACK)):
        draw_robot(img, top_px(view, p.x, p.z), p.phi, colour)
    x1 = label(img, "top view", (6, 6))[2]
    cv2.putText(img, "z (m)", (x1 + 10, 22), FONT, 0.5, DARK, 1, AA)  # axis names: dark on light
    legend(img, (("path", BLUE), ("start", GREEN), ("target", RED), ("robot", BLACK)),
           (PANEL_W - 6, 6))
    return img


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
        draw_robot(img, top_px(view, p.x, p.z), p.phi, colour, size=8.0)
    label(out, f"top view, grid {step:g} m", (1, 0), (220, 220, 220), 0.4, alpha=0.0)
    cv2.line(out, (0, INSET_TITLE_H - 1), (view.w - 1, INSET_TITLE_H - 1), (120, 120, 120), 1)
    return out


def draw_inset(img: np.ndarray, inset: np.ndarray, top_left: tuple[int, int]) -> None:
    """Put ``inset`` (from ``inset_map``) on a dark box at ``top_left``, with a thin frame."""
    h, w = inset.shape[:2]
    x, y = top_left
    dark_box(img, (x, y, x + w, y + h), alpha=0.7)
    roi = img[y : y + h, x : x + w]
    drawn = inset.any(axis=2)
    roi[drawn] = inset[drawn]
    cv2.rectangle(img, (x, y), (x + w - 1, y + h - 1), (200, 200, 200), 1)

"""The run video's text strip below the panels: time, step, the active law (the command's
``mode``), v and w, the pose and the epipoles, the sensing's problem of the period, if any, and on
the last frame how the run ended; wrapped to the frame's width, its text shrunk rather than cut."""

from __future__ import annotations

import math

import numpy as np

from epivs_mj.geometry import Pose
from epivs_mj.outputs.frame_layout import PANEL_W, STRIP_H, WHITE
from epivs_mj.outputs.frame_text import fit_text, line_height, put_line, wrap

STRIP_PAD = 8
STRIP_TEXT_W = 2 * PANEL_W - 2 * STRIP_PAD  # the strip's text width (px)


def strip_lines(paragraphs: list[str]) -> tuple[list[str], float]:
    """The strip's lines and font scale: ``paragraphs`` wrapped to the frame's width, at 0.55 or
    smaller so that all of them fit the strip's height."""
    return fit_text(paragraphs, STRIP_TEXT_W, STRIP_H - 2 * STRIP_PAD, 0.55)


def status_strip(t: float, pose: Pose, cmd, reading, ending: str = "") -> np.ndarray:
    """The strip (STRIP_H x 2 PANEL_W): state and command, pose and epipoles, the period's problem
    and how the run ended (``ending``, last frame), wrapped to the width and scaled down to fit."""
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
            put_line(strip, line, (STRIP_PAD, y), colour, scale)
            y += lh
    return strip

"""Text on the video's frames: measured, wrapped to the width it has, on a dark semi-opaque box;
and legends of colour swatches."""

from __future__ import annotations

import cv2
import numpy as np

from epivs_mj.outputs.frame_layout import AA, BLACK, BOX_ALPHA, FONT, WHITE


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


def dark_box(img: np.ndarray, box: tuple[int, int, int, int], colour: tuple = BLACK,
             alpha: float = BOX_ALPHA) -> None:
    """Blend ``colour`` at ``alpha`` into the pixels of ``box`` (x0, y0, x1, y1), clipped to
    the image."""
    h, w = img.shape[:2]
    x0, y0, x1, y1 = max(0, box[0]), max(0, box[1]), min(w, box[2]), min(h, box[3])
    if x1 > x0 and y1 > y0:
        roi = img[y0:y1, x0:x1]
        roi[:] = np.rint(roi * (1.0 - alpha) + np.array(colour) * alpha).astype(np.uint8)


def put_line(img: np.ndarray, s: str, top_left: tuple[int, int], colour: tuple, scale: float) -> None:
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
    dark_box(img, rect, box, alpha)
    for i, s in enumerate(lines):
        put_line(img, s, (x + pad, y + pad // 2 + lh * i), colour, scale)
    return rect


def legend(img: np.ndarray, items: tuple[tuple[str, tuple], ...], top_right: tuple[int, int],
           scale: float = 0.45) -> None:
    """Colour swatches and names, one a line, on a dark box whose top right corner is at
    ``top_right``."""
    tw = max(text_width(name, scale) for name, _ in items)
    lh = line_height(scale)
    x1, y0 = top_right
    x0 = x1 - (tw + 32)
    dark_box(img, (x0, y0, x1, y0 + lh * len(items) + 8))
    for i, (name, colour) in enumerate(items):
        y = y0 + 4 + lh * i
        cv2.rectangle(img, (x0 + 6, y + 4), (x0 + 20, y + lh - 4), colour, -1)
        cv2.rectangle(img, (x0 + 6, y + 4), (x0 + 20, y + lh - 4), WHITE, 1)
        put_line(img, name, (x0 + 26, y), WHITE, scale)

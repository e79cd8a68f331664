"""Paint the procedural textures of the gallery and write its textured geoms into scene_gallery.xml.

Run from anywhere: ``python models/p3dx/assets/gallery/make_textures.py``. Needs numpy and opencv
only. Every texture comes from its own fixed seed, so a run rewrites the same images (PNG, 1024x512
or 512x512). Each is painted at the aspect of the surface it covers (``SURFACES``: width x height in
metres) and then resized to its file size, so that the picture is not stretched on the surface.

The layout is defined here (MuJoCo world frame, see ``../../scene_gallery.xml``): ``WALLS`` (grey
collision boxes), ``SURFACES`` (textured finite planes, no contacts: one on the inner face of each
wall, posters on the walls, the faces of the free-standing boards) and ``BOARDS`` (the grey frames
behind the free-standing faces). The script rewrites the blocks between the ``assets:begin`` /
``assets:end``, ``walls:begin`` / ``walls:end`` and ``surfaces:begin`` / ``surfaces:end`` markers
of ``../../scene_gallery.xml``.
"""

from __future__ import annotations

import math
import sys
from collections.abc import Callable
from pathlib import Path
from typing import NamedTuple

import cv2
import numpy as np

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parent))
from scene_blocks import write_blocks  # noqa: E402

SCENE = HERE.parents[1] / "scene_gallery.xml"

# --- the room (MuJoCo frame: the target camera at the origin looking along +X) -----------------

#: Inner faces of the walls: X from REAR to FAR, Y from -SIDE to +SIDE (m); wall height (m).
FAR, REAR, SIDE, WALL_HEIGHT = 7.0, -6.0, 5.0, 3.5
WALL_THICKNESS = 0.1
#: A wall's textured plane stands this far in front of it, a poster this far in front of that (m).
WALL_GAP, POSTER_GAP = 0.002, 0.02
#: Free-standing boards: the frame's half thickness and the gap of the face in front of it (m).
BOARD_HALF_THICKNESS, BOARD_GAP = 0.01, 0.001


class Surface(NamedTuple):
    """A textured vertical rectangle: centre (X, Y, Z), yaw of its front normal about +Z (deg;
    0 faces +X), width and height (m), texture painter and file size (w, h), and whether a grey
    frame box stands behind it (a free-standing board) or a wall does."""

    name: str
    centre: tuple[float, float, float]
    yaw_deg: float
    width: float
    height: float
    painter: str
    size: tuple[int, int]
    seed: int
    frame: bool = False

    @property
    def normal(self) -> np.ndarray:
        a = math.radians(self.yaw_deg)
        return np.array([math.cos(a), math.sin(a), 0.0])

    @property
    def u(self) -> np.ndarray:
        """Rightward along the face as seen from the front (= image column direction)."""
        a = math.radians(self.yaw_deg)
        return np.array([-math.sin(a), math.cos(a), 0.0])


def _on_wall(name, wall, along, z, w, h, painter, size, seed, gap=WALL_GAP + POSTER_GAP):
    """A surface on the inner face of ``wall`` ('far', 'rear', 'left', 'right'), centred at
    ``along`` (Y on far/rear walls, X on side walls) and height ``z``."""
    if wall == "far":
        return Surface(name, (FAR - gap, along, z), 180.0, w, h, painter, size, seed)
    if wall == "rear":
        return Surface(name, (REAR + gap, along, z), 0.0, w, h, painter, size, seed)
    if wall == "left":
        return Surface(name, (along, SIDE - gap, z), -90.0, w, h, painter, size, seed)
    return Surface(name, (along, -SIDE + gap, z), 90.0, w, h, painter, size, seed)


def _standing(name, x, y, yaw_deg, w, bottom, h, painter, size, seed):
    return Surface(name, (x, y, bottom + 0.5 * h), yaw_deg, w, h, painter, size, seed, frame=True)


def _low_panel(name, side, w, painter, seed):
    """One half of the low folded board: its inner edge at X = LOW_X (Y = side * 1 cm), running
    outward (toward Y of sign ``side``) and toward the robot, yawed LOW_YAW; wholly below the
    camera (0.40 m)."""
    a = math.radians(LOW_YAW)
    x = LOW_X - 0.5 * w * math.sin(a)
    y = side * (0.01 + 0.5 * w * math.cos(a))
    return _standing(name, x, y, 180.0 + side * LOW_YAW, w, LOW_BOTTOM, LOW_HEIGHT, painter,
                     (512, 512), seed)


LOW_X, LOW_YAW, LOW_BOTTOM, LOW_HEIGHT = 1.3, 20.0, 0.02, 0.32
MID_X, MID_Y, MID_YAW, MID_W, MID_BOTTOM, MID_H = 3.8, 2.1, 20.0, 2.4, 0.15, 2.0
H = WALL_HEIGHT

SURFACES: tuple[Surface, ...] = (
    # the walls' faces
    _on_wall("wall_far", "far", 0.0, 0.5 * H, 2 * SIDE, H, "stone", (1024, 512), 11, WALL_GAP),
    _on_wall("wall_left", "left", 0.5 * (FAR + REAR), 0.5 * H, FAR - REAR, H, "wood", (1024, 512),
             12, WALL_GAP),
    _on_wall("wall_right", "right", 0.5 * (FAR + REAR), 0.5 * H, FAR - REAR, H, "ashlar",
             (1024, 512), 13, WALL_GAP),
    _on_wall("wall_rear", "rear", 0.0, 0.5 * H, 2 * SIDE, H, "fabric", (1024, 512), 14, WALL_GAP),
    # posters
    _on_wall("poster_landscape", "far", 4.0, 1.5, 1.6, 1.2, "landscape", (512, 512), 21),
    _on_wall("poster_city", "far", -4.0, 1.5, 1.6, 1.2, "city", (512, 512), 22),
    _on_wall("poster_type", "far", 0.0, 2.65, 2.0, 1.0, "typography", (512, 512), 23),
    _on_wall("poster_shapes", "left", 2.6, 1.3, 1.6, 1.6, "shapes", (512, 512), 24),
    _on_wall("poster_bauhaus", "right", 2.6, 1.3, 1.6, 1.6, "bauhaus", (512, 512), 25),
    # free-standing boards: a middle layer, yawed toward the workspace
    _standing("board_foliage", MID_X, MID_Y, -180.0 + MID_YAW, MID_W, MID_BOTTOM, MID_H, "foliage",
              (1024, 512), 31),
    _standing("board_painting", MID_X, -MID_Y, 180.0 - MID_YAW, MID_W, MID_BOTTOM, MID_H,
              "painting", (1024, 512), 32),
    # a low folded board near the target, wholly below camera height
    _low_panel("low_left", 1.0, 1.4, "pebbles", 41),
    _low_panel("low_right", -1.0, 1.4, "mosaic", 42),
)

#: (name, centre, half sizes) of the grey wall boxes (their inner faces at FAR, REAR, +-SIDE).
T2 = 0.5 * WALL_THICKNESS
WALLS = (
    ("far", (FAR + T2, 0.0, 0.5 * H), (T2, SIDE + WALL_THICKNESS, 0.5 * H)),
    ("rear", (REAR - T2, 0.0, 0.5 * H), (T2, SIDE + WALL_THICKNESS, 0.5 * H)),
    ("left", (0.5 * (FAR + REAR), SIDE + T2, 0.5 * H), (0.5 * (FAR - REAR), T2, 0.5 * H)),
    ("right", (0.5 * (FAR + REAR), -SIDE - T2, 0.5 * H), (0.5 * (FAR - REAR), T2, 0.5 * H)),
)


# --- painting helpers (RGB uint8 canvases) ----------------------------------------------------

def _noise(rng: np.random.Generator, h: int, w: int, cells: float, octaves: int = 4) -> np.ndarray:
    """Fractal value noise (h, w) float32 in [0, 1]: ``cells`` cells across the longer side at the
    coarsest octave, each octave twice as fine and half as strong."""
    out = np.zeros((h, w), np.float32)
    amp, total = 1.0, 0.0
    for o in range(octaves):
        c = cells * 2 ** o
        gh, gw = max(2, round(c * h / max(h, w)) + 1), max(2, round(c * w / max(h, w)) + 1)
        g = rng.random((gh, gw), dtype=np.float32)
        out += amp * cv2.resize(g, (w, h), interpolation=cv2.INTER_CUBIC)
        total += amp
        amp *= 0.5
    out -= out.min()
    return out / max(float(out.max()), 1e-6)


def _shade(img: np.ndarray, factor: np.ndarray) -> np.ndarray:
    return np.clip(img.astype(np.float32) * factor[..., None], 0, 255).astype(np.uint8)


def _col(rgb) -> tuple[int, int, int]:
    return tuple(int(np.clip(v, 0, 255)) for v in rgb)


def _hsv(h: float, s: float, v: float) -> tuple[int, int, int]:
    """RGB tuple of hue h (deg), saturation and value in [0, 1]."""
    px = np.uint8([[[int(h / 2) % 180, int(s * 255), int(v * 255)]]])
    return _col(cv2.cvtColor(px, cv2.COLOR_HSV2RGB)[0, 0])


def _voronoi(img: np.ndarray, rng: np.random.Generator, n: int,
             colour: Callable[[np.random.Generator], tuple[int, int, int]],
             edge: tuple[int, int, int] | None, thickness: int) -> None:
    h, w = img.shape[:2]
    sub = cv2.Subdiv2D((-w // 4, -h // 4, w + w // 2, h + h // 2))
    pts = rng.random((n, 2)) * [w * 1.1, h * 1.1] - [w * 0.05, h * 0.05]
    for p in pts:
        sub.insert((float(p[0]), float(p[1])))
    facets, _ = sub.getVoronoiFacetList([])
    for f in facets:
        poly = np.round(f).astype(np.int32)
        cv2.fillConvexPoly(img, poly, colour(rng), lineType=cv2.LINE_AA)
        if edge is not None:
            cv2.polylines(img, [poly], True, edge, thickness, lineType=cv2.LINE_AA)


# --- painters: (rng, width px, height px) -> RGB image ----------------------------------------

def stone(rng, w, h):
    """Rubble stone wall: irregular cells in greys and ochres, dark mortar, shaded."""
    img = np.zeros((h, w, 3), np.uint8)

    def c(r):
        t = r.uniform(0.35, 0.8)
        tint = r.choice([(1.0, 0.97, 0.9), (0.95, 0.85, 0.7), (0.85, 0.85, 0.88), (0.9, 0.8, 0.75)])
        return _col(np.array(tint) * t * 255)

    _voronoi(img, rng, int(w * h / 900), c, (45, 40, 36), 3)
    return _shade(img, 0.75 + 0.5 * _noise(rng, h, w, 24))


def wood(rng, w, h):
    """Wall panelling: horizontal planks of random lengths, wavy grain, seams and knots."""
    img = np.zeros((h, w, 3), np.uint8)
    rows = 14
    edges = np.linspace(0, h, rows + 1).round().astype(int)
    yy, xx = np.mgrid[0:h, 0:w].astype(np.float32)
    warp = _noise(rng, h, w, 10, 3) * 6.0
    grain = 0.5 + 0.5 * np.sin((yy * 0.9 + warp * 8.0 + xx * 0.01) * 0.8)
    for r in range(rows):
        y0, y1 = edges[r], edges[r + 1]
        x = -int(rng.integers(0, w // 6))
        while x < w:
            length = int(rng.integers(w // 10, w // 4))
            base = np.array(_hsv(rng.uniform(18, 34), rng.uniform(0.45, 0.7), rng.uniform(0.45, 0.8)))
            xa, xb = max(x, 0), min(x + length, w)
            g = grain[y0:y1, xa:xb, None]
            img[y0:y1, xa:xb] = np.clip(base * (0.8 + 0.3 * g), 0, 255).astype(np.uint8)
            cv2.line(img, (xb, y0), (xb, y1), (50, 30, 18), 2)
            for _ in range(int(rng.integers(0, 3))):  # knots
                cx, cy = int(rng.integers(xa, max(xa + 1, xb))), int(rng.integers(y0, y1))
                ax = int(rng.integers(3, 8))
                for k in range(3, 0, -1):
                    cv2.ellipse(img, (cx, cy), (ax * k, max(1, ax * k // 2)), 0, 0, 360,
                                _col(base * (0.35 + 0.12 * k)), -1, cv2.LINE_AA)
            x += length
        cv2.line(img, (0, y1 - 1), (w, y1 - 1), (40, 25, 15), 2)
    return img


def ashlar(rng, w, h):
    """Dressed stone blocks in courses of random heights, staggered joints, tinted and shaded."""
    img = np.full((h, w, 3), 200, np.uint8)
    y = 0
    while y < h:
        ch = int(rng.integers(h // 14, h // 8))
        x = -int(rng.integers(0, w // 10))
        while x < w:
            bw = int(rng.integers(w // 28, w // 12))
            t = rng.uniform(0.5, 0.9)
            col = _col(np.array([1.0, 0.93, 0.8]) * t * 255 + rng.normal(0, 8, 3))
            cv2.rectangle(img, (x + 1, y + 1), (x + bw - 2, y + ch - 2), col, -1)
            x += bw
        y += ch
    return _shade(img, 0.7 + 0.6 * _noise(rng, h, w, 40))


def fabric(rng, w, h):
    """Tartan of random stripes (no period), with embroidered motifs."""
    img = np.zeros((h, w, 3), np.float32)
    palette = [np.array(_hsv(rng.uniform(0, 360), rng.uniform(0.4, 0.9), rng.uniform(0.3, 0.9)),
                        np.float32) for _ in range(6)]
    img[:] = palette[0] * 0.6
    for axis in (0, 1):
        pos, n = 0, (w if axis == 1 else h)
        while pos < n:
            width = int(rng.integers(3, 28))
            col = palette[int(rng.integers(0, len(palette)))]
            sl = (slice(None), slice(pos, pos + width)) if axis == 1 else (slice(pos, pos + width),)
            img[sl] = 0.5 * img[sl] + 0.5 * col
            pos += width + int(rng.integers(2, 30))
    img = img.astype(np.uint8)
    for _ in range(int(w * h / 6000)):  # motifs: small stars and rosettes
        cx, cy, r = int(rng.integers(0, w)), int(rng.integers(0, h)), int(rng.integers(4, 12))
        col = _hsv(rng.uniform(0, 360), 0.3, 0.95)
        k = int(rng.integers(4, 8))
        pts = [(cx + (r if i % 2 == 0 else r // 2.5) * math.cos(math.pi * i / k),
                cy + (r if i % 2 == 0 else r // 2.5) * math.sin(math.pi * i / k)) for i in range(2 * k)]
        cv2.fillPoly(img, [np.round(pts).astype(np.int32)], col, cv2.LINE_AA)
    return img


def foliage(rng, w, h):
    """Dense leaves in greens, back layers darker, each with a midrib."""
    img = np.zeros((h, w, 3), np.uint8)
    img[:] = (20, 40, 18)
    n = int(w * h / 160)
    for i in range(n):
        depth = i / n
        cx, cy = int(rng.integers(-10, w + 10)), int(rng.integers(-10, h + 10))
        length, width = rng.uniform(10, 26), rng.uniform(4, 10)
        ang = rng.uniform(0, 180)
        col = _hsv(rng.uniform(70, 140), rng.uniform(0.4, 0.9), 0.2 + 0.7 * depth * rng.uniform(0.6, 1.0))
        cv2.ellipse(img, (cx, cy), (int(length), int(width)), ang, 0, 360, col, -1, cv2.LINE_AA)
        a = math.radians(ang)
        dx, dy = length * math.cos(a), length * math.sin(a)
        cv2.line(img, (int(cx - dx), int(cy - dy)), (int(cx + dx), int(cy + dy)),
                 _col(np.array(col) * 0.6), 1, cv2.LINE_AA)
    return img


def painting(rng, w, h):
    """An abstract painting: overlapping circles, bars, triangles and strokes on a warm ground."""
    img = np.zeros((h, w, 3), np.uint8)
    img[:] = _hsv(40, 0.15, 0.92)
    for _ in range(int(w * h / 2500)):
        kind = rng.integers(0, 4)
        col = _hsv(rng.uniform(0, 360), rng.uniform(0.5, 1.0), rng.uniform(0.3, 1.0))
        cx, cy = int(rng.integers(0, w)), int(rng.integers(0, h))
        s = int(rng.integers(8, max(10, h // 6)))
        if kind == 0:
            cv2.circle(img, (cx, cy), s, col, -1 if rng.random() < 0.6 else 3, cv2.LINE_AA)
        elif kind == 1:
            box = ((cx, cy), (s * rng.uniform(0.3, 3), s * rng.uniform(0.1, 0.6)), rng.uniform(0, 180))
            cv2.fillPoly(img, [np.round(cv2.boxPoints(box)).astype(np.int32)], col, cv2.LINE_AA)
        elif kind == 2:
            tri = np.array([(cx, cy), (cx + rng.integers(-s, s), cy + rng.integers(-s, s)),
                            (cx + rng.integers(-s, s), cy + rng.integers(-s, s))], np.int32)
            cv2.fillPoly(img, [tri], col, cv2.LINE_AA)
        else:
            pts = np.cumsum(rng.normal(0, s / 3, (6, 2)), axis=0) + (cx, cy)
            cv2.polylines(img, [np.round(pts).astype(np.int32)], False, col, int(rng.integers(1, 4)),
                          cv2.LINE_AA)
    return img


def pebbles(rng, w, h):
    """River pebbles: packed ellipses in greys and browns, each lit from the top left."""
    img = np.zeros((h, w, 3), np.uint8)
    img[:] = (70, 62, 55)
    for _ in range(int(w * h / 180)):
        cx, cy = int(rng.integers(0, w)), int(rng.integers(0, h))
        a, b = int(rng.integers(4, 14)), int(rng.integers(3, 10))
        ang = rng.uniform(0, 180)
        base = np.array(_hsv(rng.uniform(15, 45), rng.uniform(0.05, 0.4), rng.uniform(0.35, 0.9)))
        cv2.ellipse(img, (cx, cy), (a, b), ang, 0, 360, _col(base * 0.55), -1, cv2.LINE_AA)
        cv2.ellipse(img, (cx - 1, cy - 1), (max(1, a - 2), max(1, b - 2)), ang, 0, 360, _col(base),
                    -1, cv2.LINE_AA)
    return img


def mosaic(rng, w, h):
    """Mosaic of bright irregular tiles with grout."""
    img = np.zeros((h, w, 3), np.uint8)
    _voronoi(img, rng, int(w * h / 260),
             lambda r: _hsv(r.uniform(0, 360), r.uniform(0.4, 0.95), r.uniform(0.4, 1.0)),
             (225, 220, 205), 2)
    return img


def landscape(rng, w, h):
    """A landscape print: sky, sun, three mountain ranges, a forest, a lake and a white mount."""
    img = np.zeros((h, w, 3), np.uint8)
    for y in range(h):
        t = y / h
        img[y] = _col(np.array([90, 140, 210]) * (1 - t) + np.array([230, 200, 170]) * t)
    cv2.circle(img, (int(w * rng.uniform(0.6, 0.85)), int(h * 0.22)), int(h * 0.07), (250, 235, 180),
               -1, cv2.LINE_AA)
    for _ in range(6):  # clouds
        cx, cy = int(rng.integers(0, w)), int(rng.integers(h // 12, h // 3))
        for _ in range(5):
            cv2.ellipse(img, (cx + int(rng.integers(-30, 30)), cy + int(rng.integers(-6, 6))),
                        (int(rng.integers(15, 35)), int(rng.integers(6, 12))), 0, 0, 360,
                        (245, 245, 250), -1, cv2.LINE_AA)
    horizon = int(h * 0.68)
    for k, (lo, col) in enumerate(((0.3, (120, 130, 160)), (0.42, (80, 100, 110)), (0.55, (50, 80, 60)))):
        ridge = _noise(rng, 1, w, 6 + 4 * k, 4)[0] * h * 0.18 + h * lo
        poly = np.array([(0, horizon)] + [(x, int(ridge[x])) for x in range(0, w, 2)] + [(w, horizon)],
                        np.int32)
        cv2.fillPoly(img, [poly], col, cv2.LINE_AA)
    for _ in range(90):  # pines at the lake shore
        x, s = int(rng.integers(0, w)), int(rng.integers(8, 26))
        col = _hsv(rng.uniform(100, 140), 0.6, rng.uniform(0.15, 0.4))
        cv2.fillPoly(img, [np.array([(x, horizon - 3 * s), (x - s, horizon), (x + s, horizon)], np.int32)],
                     col, cv2.LINE_AA)
    lake = img[horizon - (h - horizon):horizon][::-1].astype(np.float32)
    img[horizon:] = np.clip(lake[: h - horizon] * 0.55 + np.array([20, 40, 70]), 0, 255).astype(np.uint8)
    for _ in range(40):  # ripples
        y = int(rng.integers(horizon + 2, h))
        x = int(rng.integers(0, w))
        cv2.line(img, (x, y), (x + int(rng.integers(10, 40)), y), (200, 210, 225), 1, cv2.LINE_AA)
    m = max(6, w // 30)
    cv2.rectangle(img, (0, 0), (w - 1, h - 1), (240, 238, 230), m)
    return img


def city(rng, w, h):
    """A night skyline: buildings with lit and dark windows under a gradient sky."""
    img = np.zeros((h, w, 3), np.uint8)
    for y in range(h):
        t = y / h
        img[y] = _col(np.array([15, 20, 60]) * (1 - t) + np.array([160, 80, 90]) * t)
    for _ in range(60):
        cv2.circle(img, (int(rng.integers(0, w)), int(rng.integers(0, h // 3))), 1, (250, 250, 220), -1)
    for layer in range(2):
        x = -int(rng.integers(0, 20))
        while x < w:
            bw = int(rng.integers(w // 14, w // 6))
            top = int(h * rng.uniform(0.15 + 0.2 * layer, 0.6 + 0.1 * layer))
            col = _col(np.array([30, 30, 45]) * (1.6 - 0.6 * layer) + rng.normal(0, 6, 3))
            cv2.rectangle(img, (x, top), (x + bw, h), col, -1)
            ww, wh, gap = int(rng.integers(3, 7)), int(rng.integers(4, 9)), int(rng.integers(3, 6))
            for yy in range(top + gap, h - wh, wh + gap):
                for xx in range(x + gap, x + bw - ww, ww + gap):
                    if rng.random() < 0.55:
                        lit = _hsv(rng.uniform(35, 55), rng.uniform(0.2, 0.7), rng.uniform(0.7, 1.0))
                        cv2.rectangle(img, (xx, yy), (xx + ww, yy + wh), lit, -1)
            x += bw + int(rng.integers(0, 8))
    m = max(6, w // 30)
    cv2.rectangle(img, (0, 0), (w - 1, h - 1), (20, 20, 20), m)
    return img


def typography(rng, w, h):
    """A typographic poster: lines of random words in several sizes, fonts and colours."""
    img = np.zeros((h, w, 3), np.uint8)
    img[:] = _hsv(rng.uniform(0, 360), 0.25, 0.95)
    fonts = (cv2.FONT_HERSHEY_SIMPLEX, cv2.FONT_HERSHEY_DUPLEX, cv2.FONT_HERSHEY_TRIPLEX,
             cv2.FONT_HERSHEY_COMPLEX, cv2.FONT_HERSHEY_PLAIN)
    letters = np.array(list("ABCDEFGHIJKLMNOPQRSTUVWXYZ0123456789"))
    y = int(h * 0.08)
    while y < h * 0.96:
        scale = rng.uniform(0.5, 1.8) * h / 512
        font = fonts[int(rng.integers(0, len(fonts)))]
        x = int(w * 0.04)
        (_, th), _ = cv2.getTextSize("A", font, scale, 1)
        y += th + 6
        while x < w * 0.9:
            word = "".join(rng.choice(letters, int(rng.integers(2, 8))))
            col = _hsv(rng.uniform(0, 360), rng.uniform(0.5, 1.0), rng.uniform(0.1, 0.7))
            thick = int(rng.integers(1, 4))
            cv2.putText(img, word, (x, y), font, scale, col, thick, cv2.LINE_AA)
            (tw, _), _ = cv2.getTextSize(word, font, scale, thick)
            x += tw + int(12 * scale)
        y += int(rng.integers(4, 14))
    return img


def shapes(rng, w, h):
    """Painted geometric shapes: a grid of cells, each a different figure and colour pair."""
    img = np.zeros((h, w, 3), np.uint8)
    n = 6
    cw, chh = w / n, h / n
    for i in range(n):
        for j in range(n):
            x0, y0 = int(j * cw), int(i * chh)
            x1, y1 = int((j + 1) * cw), int((i + 1) * chh)
            bg = _hsv(rng.uniform(0, 360), rng.uniform(0.3, 0.9), rng.uniform(0.3, 0.95))
            fg = _hsv(rng.uniform(0, 360), rng.uniform(0.5, 1.0), rng.uniform(0.2, 1.0))
            cv2.rectangle(img, (x0, y0), (x1, y1), bg, -1)
            cx, cy, r = (x0 + x1) // 2, (y0 + y1) // 2, int(min(cw, chh) * rng.uniform(0.25, 0.42))
            k = int(rng.integers(0, 4))
            if k == 0:
                cv2.circle(img, (cx, cy), r, fg, -1, cv2.LINE_AA)
            elif k == 1:
                cv2.rectangle(img, (cx - r, cy - r // 2), (cx + r, cy + r // 2), fg, -1)
            else:
                m = 3 + k + int(rng.integers(0, 3))
                rot = rng.uniform(0, math.pi)
                angles = rot + 2 * math.pi * np.arange(m) / m
                pts = np.column_stack((cx + r * np.cos(angles), cy + r * np.sin(angles)))
                cv2.fillPoly(img, [np.round(pts).astype(np.int32)], fg, cv2.LINE_AA)
    return img


def bauhaus(rng, w, h):
    """A Bauhaus-like composition: black bars, primary-coloured fields, circles and arcs."""
    img = np.zeros((h, w, 3), np.uint8)
    img[:] = (238, 232, 218)
    prim = [(200, 30, 30), (30, 60, 170), (240, 190, 20), (20, 20, 20), (235, 235, 235)]
    for _ in range(18):
        x0, y0 = int(rng.integers(0, w)), int(rng.integers(0, h))
        cv2.rectangle(img, (x0, y0), (x0 + int(rng.integers(20, w // 3)), y0 + int(rng.integers(20, h // 3))),
                      prim[int(rng.integers(0, 5))], -1)
    for _ in range(10):
        cv2.circle(img, (int(rng.integers(0, w)), int(rng.integers(0, h))), int(rng.integers(10, h // 6)),
                   prim[int(rng.integers(0, 5))], -1 if rng.random() < 0.5 else 6, cv2.LINE_AA)
    for _ in range(8):
        cv2.ellipse(img, (int(rng.integers(0, w)), int(rng.integers(0, h))),
                    (int(rng.integers(20, h // 4)),) * 2, 0, rng.uniform(0, 360), rng.uniform(0, 360) + 90,
                    prim[int(rng.integers(0, 5))], int(rng.integers(4, 12)), cv2.LINE_AA)
    for _ in range(7):
        if rng.random() < 0.5:
            y = int(rng.integers(0, h))
            cv2.rectangle(img, (0, y), (w, y + int(rng.integers(4, 14))), (15, 15, 15), -1)
        else:
            x = int(rng.integers(0, w))
            cv2.rectangle(img, (x, 0), (x + int(rng.integers(4, 14)), h), (15, 15, 15), -1)
    return img


PAINTERS: dict[str, Callable[[np.random.Generator, int, int], np.ndarray]] = {
    f.__name__: f for f in (stone, wood, ashlar, fabric, foliage, painting, pebbles, mosaic,
                            landscape, city, typography, shapes, bauhaus)
}


def texture(s: Surface) -> np.ndarray:
    """RGB uint8 image (s.size[1], s.size[0], 3) of surface ``s``: painted at the surface's aspect
    inside the file size, then resized to it (row 0 = the top edge, column 0 = the left edge as
    seen from the front)."""
    fw, fh = s.size
    aspect = s.width / s.height
    cw, ch = (fw, max(8, round(fw / aspect))) if fw / fh <= aspect else (max(8, round(fh * aspect)), fh)
    img = PAINTERS[s.painter](np.random.default_rng(s.seed), cw, ch)
    # nearest: each canvas pixel becomes a block of whole texels (rows or columns repeated), which
    # keeps the picture exactly and lets PNG's filters compress the repeats away
    return cv2.resize(img, (fw, fh), interpolation=cv2.INTER_NEAREST)


# --- XML ------------------------------------------------------------------------------------

def _fmt(v) -> str:
    return " ".join(f"{float(x):.6g}" if abs(float(x)) > 1e-9 else "0" for x in v)


def assets_xml() -> str:
    out = []
    for s in SURFACES:
        out.append(f'    <texture name="{s.name}" type="2d" file="gallery/{s.name}.png"/>\n'
                   f'    <material name="{s.name}" class="surface" texture="{s.name}"/>\n')
    return "".join(out)


def walls_xml() -> str:
    return "".join(f'    <geom name="wall_{n}_box" class="wall" type="box" pos="{_fmt(c)}" '
                   f'size="{_fmt(hs)}"/>\n' for n, c, hs in WALLS)


def surfaces_xml() -> str:
    out = []
    for s in SURFACES:
        xy = f"{_fmt(s.u)} 0 0 1"
        c = np.asarray(s.centre)
        half = 0.5 * max(s.width, s.height)  # plane grid spacing: a handful of quads
        if s.frame:
            margin = 0.01 if s.centre[2] + 0.5 * s.height < 0.40 else 0.04
            top = s.centre[2] + 0.5 * s.height + margin
            fpos = c - (BOARD_GAP + BOARD_HALF_THICKNESS) * s.normal
            fpos[2] = 0.5 * top
            size = _fmt([0.5 * s.width + margin, 0.5 * top, BOARD_HALF_THICKNESS])
            out.append(f'    <geom name="{s.name}_frame" class="board_frame" type="box" '
                       f'pos="{_fmt(fpos)}"\n          xyaxes="{xy}" size="{size}"/>\n')
        size = _fmt([0.5 * s.width, 0.5 * s.height, half])
        out.append(f'    <geom name="{s.name}" class="surface" type="plane" pos="{_fmt(c)}"\n'
                   f'          xyaxes="{xy}" size="{size}" material="{s.name}"/>\n')
    return "".join(out)


def write_scene(path: Path = SCENE) -> None:
    write_blocks(path, (("assets", assets_xml()), ("walls", walls_xml()), ("surfaces", surfaces_xml())))


def main() -> None:
    for old in HERE.glob("*.png"):
        old.unlink()
    for s in SURFACES:
        path = HERE / f"{s.name}.png"
        cv2.imwrite(str(path), cv2.cvtColor(texture(s), cv2.COLOR_RGB2BGR),
                    [cv2.IMWRITE_PNG_COMPRESSION, 9])
        print(path, path.stat().st_size // 1024, "KiB")
    write_scene()


if __name__ == "__main__":
    main()

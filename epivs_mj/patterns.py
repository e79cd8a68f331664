"""Square patterns of the MuJoCo scene and the point cloud of the ideal simulation. Pure numpy.

This module is the single source of truth for the pattern layout: ``models/p3dx/scene.xml`` places
its boards where ``BOARDS`` says (a test checks), and ``models/p3dx/assets/make_textures.py``
paints the textures from ``square_colours``.

Frames. Everything here is in the paper's 3D target frame (see ``geometry``): x lateral, y DOWN,
z forward, origin at the target camera's optical centre C3. The MuJoCo world maps as
X = z, Y = -x, Z = CAMERA_HEIGHT - y (see ``world``).

Layout (Fig. 10 of the paper used "two planes consisting on squared patterns"; here three
vertical boards form a concave "U" beyond the target so that a robot anywhere in the workspace
sees one or two of them from the inside, never one board behind another):

* ``centre``: frontal (facing -z), 24 x 12 squares, centred on x = 0 at z = 3.2 m;
* ``left`` and ``right``: wings yawed by +-45 deg whose inner edges meet the centre board's ends
  and run 3.5 m outward and toward the robot (down to z ~ 0.8 m).

Squares are 0.13 m; wings are 27 x 12 squares; pattern areas span 0.10 m to 1.66 m above the floor
(camera at 0.40 m).

Coding (identifiable corners). Each board is a checkerboard whose squares alternate between a
DARK palette (``DARK``: 5 colours) and a LIGHT palette (``LIGHT``: 6 colours), so every inner
corner is a strong grey-level saddle for a corner detector. Square (row, col) is dark when
(row + col) is even. A corner's code is the ordered 4-tuple of palette indices (``PALETTE`` =
DARK + LIGHT, so indices 0-4 dark, 5-10 light) of its neighbouring squares (top-left, top-right,
bottom-left, bottom-right) as seen from the front. The colours are chosen (seeded local search)
so that every code is unique over ALL boards: ``corner_of_code`` maps a code back to its corner.
Rows count downward from the top edge, columns rightward as seen from the front.
"""

from __future__ import annotations

import math
from functools import cache
from typing import NamedTuple

import numpy as np

from .geometry import Camera, Pose

#: Height of the onboard (and target) camera's optical centre above the floor (m). Must match
#: the ``onboard`` camera of ``models/p3dx/p3dx.xml`` (a test checks).
CAMERA_HEIGHT = 0.40

#: Side of one square (m) and height of the lower edge of the pattern areas above the floor (m).
SQUARE = 0.13
PATTERN_BOTTOM = 0.10

#: Palettes (RGB in [0, 1]): dark squares, light squares. PALETTE indices: DARK first, then LIGHT.
DARK = np.array([
    [0.0, 0.0, 0.0],  # black
    [0.55, 0.0, 0.0],  # dark red
    [0.0, 0.05, 0.6],  # dark blue
    [0.0, 0.4, 0.05],  # dark green
    [0.4, 0.0, 0.45],  # dark purple
])
LIGHT = np.array([
    [1.0, 1.0, 1.0],  # white
    [1.0, 0.95, 0.1],  # yellow
    [0.15, 0.9, 1.0],  # cyan
    [0.45, 1.0, 0.35],  # green
    [1.0, 0.5, 0.9],  # pink
    [1.0, 0.55, 0.1],  # orange
])
PALETTE = np.vstack((DARK, LIGHT))
PALETTE_NAMES = ("black", "dark_red", "dark_blue", "dark_green", "dark_purple",
                 "white", "yellow", "cyan", "green", "pink", "orange")
_SEED = 2011


class Board(NamedTuple):
    """A vertical planar pattern of ``cols`` x ``rows`` squares of side ``square`` (m).

    ``centre`` is the centre of the pattern area (paper frame, m); ``yaw`` (rad) is the heading of a
    camera that faces the board squarely (its front normal is (sin yaw, 0, -cos yaw)).
    """

    name: str
    centre: tuple[float, float, float]
    yaw: float
    cols: int
    rows: int
    square: float

    @property
    def u(self) -> np.ndarray:
        """Unit vector along the columns (rightward as seen from the front), paper frame."""
        return np.array([math.cos(self.yaw), 0.0, math.sin(self.yaw)])

    @property
    def normal(self) -> np.ndarray:
        """Unit front normal (pointing toward the viewer), paper frame."""
        return np.array([math.sin(self.yaw), 0.0, -math.cos(self.yaw)])

    @property
    def size(self) -> tuple[float, float]:
        """(width, height) of the pattern area (m)."""
        return self.cols * self.square, self.rows * self.square

    def point(self, row: float, col: float) -> np.ndarray:
        """Paper-frame point at fractional (row, col) grid coordinates; (0, 0) is the top-left."""
        du = (col - 0.5 * self.cols) * self.square
        dv = (row - 0.5 * self.rows) * self.square
        return np.asarray(self.centre) + du * self.u + np.array([0.0, dv, 0.0])


def _make_boards() -> tuple[Board, ...]:
    rows = 12
    yc = CAMERA_HEIGHT - (PATTERN_BOTTOM + 0.5 * rows * SQUARE)  # paper y of the centre row
    centre_cols, wing_cols = 24, 27
    zc = 3.2
    half = 0.5 * centre_cols * SQUARE
    wing_len = wing_cols * SQUARE
    a = math.radians(45.0)
    gap = 0.03  # between the centre board's end and a wing's inner edge (m)
    boards = [Board("centre", (0.0, yc, zc), 0.0, centre_cols, rows, SQUARE)]
    for name, sgn in (("left", -1.0), ("right", 1.0)):
        # inner edge at (sgn * (half + gap), zc); the wing runs outward and toward -z
        ix, iz = sgn * (half + gap), zc
        cx = ix + sgn * 0.5 * wing_len * math.cos(a)
        cz = iz - 0.5 * wing_len * math.sin(a)
        boards.append(Board(name, (cx, yc, cz), -sgn * a, wing_cols, rows, SQUARE))
    return tuple(boards)


#: The boards of the scene, paper frame.
BOARDS: tuple[Board, ...] = _make_boards()


class CornerIds(NamedTuple):
    """Identity of each inner corner: index into ``BOARDS``, row (1..rows-1) and col (1..cols-1).

    A corner (row, col) is the common vertex of squares (row-1, col-1), (row-1, col), (row, col-1)
    and (row, col).
    """

    board: np.ndarray
    row: np.ndarray
    col: np.ndarray


@cache
def _corners() -> tuple[np.ndarray, CornerIds]:
    pts, bi, ri, ci = [], [], [], []
    for k, b in enumerate(BOARDS):
        for r in range(1, b.rows):
            for c in range(1, b.cols):
                pts.append(b.point(r, c))
                bi.append(k)
                ri.append(r)
                ci.append(c)
    return np.array(pts), CornerIds(np.array(bi), np.array(ri), np.array(ci))


def pattern_corners() -> np.ndarray:
    """Inner corners of all boards (N, 3), paper frame (x, y down from camera height, z), m."""
    return _corners()[0].copy()


def corner_ids() -> CornerIds:
    """Identity (board, row, col) of each row of ``pattern_corners()``."""
    return _corners()[1]


def _window_codes(grid: np.ndarray) -> np.ndarray:
    """Codes of all 2x2 windows of one colour grid (rows, cols) -> (rows-1, cols-1) int keys."""
    tl, tr, bl, br = grid[:-1, :-1], grid[:-1, 1:], grid[1:, :-1], grid[1:, 1:]
    n = len(PALETTE)
    return ((tl * n + tr) * n + bl) * n + br


@cache
def _colour_grids() -> tuple[np.ndarray, ...]:
    """Palette index per square for each board, with globally unique corner codes.

    Seeded random start, then min-conflicts repair: a square of a window whose code is shared
    takes the colour (of its own palette) that minimises the number of shared codes.
    """
    rng = np.random.default_rng(_SEED)
    nd, nl = len(DARK), len(LIGHT)
    n = len(PALETTE)
    grids = []
    for b in BOARDS:
        rr, cc = np.mgrid[0 : b.rows, 0 : b.cols]
        dark = (rr + cc) % 2 == 0
        grids.append(np.where(dark, rng.integers(0, nd, dark.shape),
                              nd + rng.integers(0, nl, dark.shape)))

    def code(g: np.ndarray, r: int, c: int) -> int:
        return int(((g[r, c] * n + g[r, c + 1]) * n + g[r + 1, c]) * n + g[r + 1, c + 1])

    windows = [(k, r, c) for k, g in enumerate(grids)
               for r in range(g.shape[0] - 1) for c in range(g.shape[1] - 1)]
    counts: dict[int, int] = {}
    for k, r, c in windows:
        key = code(grids[k], r, c)
        counts[key] = counts.get(key, 0) + 1

    def touching(k: int, r: int, c: int) -> list[tuple[int, int]]:
        g = grids[k]
        return [(r - i, c - j) for i in (0, 1) for j in (0, 1)
                if 0 <= r - i < g.shape[0] - 1 and 0 <= c - j < g.shape[1] - 1]

    for _ in range(100000):
        bad = [w for w in windows if counts[code(grids[w[0]], w[1], w[2])] > 1]
        if not bad:
            return tuple(grids)
        k, r, c = bad[int(rng.integers(len(bad)))]
        g = grids[k]
        r, c = r + int(rng.integers(0, 2)), c + int(rng.integers(0, 2))
        wins = touching(k, r, c)
        for wr, wc in wins:
            counts[code(g, wr, wc)] -= 1
        options = range(nd) if g[r, c] < nd else range(nd, n)
        scores = []
        for colour in options:
            g[r, c] = colour
            scores.append(sum(counts.get(code(g, wr, wc), 0) for wr, wc in wins))
        best = [o for o, s in zip(options, scores, strict=True) if s == min(scores)]
        g[r, c] = best[int(rng.integers(len(best)))]
        for wr, wc in wins:
            key = code(g, wr, wc)
            counts[key] = counts.get(key, 0) + 1
    raise RuntimeError("no unique corner coding found")  # pragma: no cover


def square_colours(board: int) -> np.ndarray:
    """Palette index (rows, cols) of every square of ``BOARDS[board]``; row 0 is the top row."""
    return _colour_grids()[board].copy()


def corner_codes() -> np.ndarray:
    """(N, 4) palette indices (top-left, top-right, bottom-left, bottom-right) of each corner."""
    ids = corner_ids()
    out = np.empty((len(ids.board), 4), dtype=int)
    for k in range(len(BOARDS)):
        g = _colour_grids()[k]
        m = ids.board == k
        r, c = ids.row[m], ids.col[m]
        out[m] = np.column_stack((g[r - 1, c - 1], g[r - 1, c], g[r, c - 1], g[r, c]))
    return out


@cache
def _code_index() -> dict[tuple[int, int, int, int], int]:
    return {tuple(int(v) for v in code): i for i, code in enumerate(corner_codes())}


def corner_of_code(code: tuple[int, int, int, int]) -> int | None:
    """Row of ``pattern_corners()`` with this code (palette indices TL, TR, BL, BR), or None."""
    return _code_index().get(tuple(int(v) for v in code))


# --- visibility --------------------------------------------------------------------------------


def _occluded(origin: np.ndarray, points: np.ndarray, boards: tuple[Board, ...],
              own: np.ndarray) -> np.ndarray:
    """True where the segment origin -> point crosses another board's pattern area."""
    out = np.zeros(len(points), dtype=bool)
    d = points - origin
    for k, b in enumerate(boards):
        n = b.normal
        denom = d @ n
        with np.errstate(divide="ignore", invalid="ignore"):
            t = (np.asarray(b.centre) - origin) @ n / denom
        hit = origin + t[:, None] * d
        rel = hit - np.asarray(b.centre)
        w, h = b.size
        inside = (np.abs(rel @ b.u) <= 0.5 * w) & (np.abs(rel[:, 1]) <= 0.5 * h)
        out |= (own != k) & (t > 1e-9) & (t < 1 - 1e-9) & inside
    return out


def visible_corners(camera: Camera, pose: Pose, margin_px: float = 0.0) -> np.ndarray:
    """(N,) bool: pattern corners in front of the camera at ``pose``, inside the image (minus
    ``margin_px``), on the front side of their board and not hidden behind another board."""
    pts = pattern_corners()
    ids = corner_ids()
    uv, vis = camera.project(pose, pts)
    half = np.array([camera.width / 2.0, camera.height / 2.0]) - margin_px
    vis &= np.all(np.abs(uv) < half, axis=1)
    origin = np.array([pose.x, 0.0, pose.z])
    normals = np.array([b.normal for b in BOARDS])[ids.board]
    centres = np.array([b.centre for b in BOARDS])[ids.board]
    vis &= np.einsum("ij,ij->i", origin - centres, normals) > 0.0
    vis &= ~_occluded(origin, pts, BOARDS, ids.board)
    return vis

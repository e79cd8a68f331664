"""Square patterns of the MuJoCo scene and the point cloud of the ideal simulation. Pure numpy.

This module is the single source of truth for the pattern layout: ``models/p3dx/scene.xml`` places
its boards where ``BOARDS`` (``LAB.boards``) says, ``scene_route.xml`` where ``ROUTE.boards``
says (tests check), and ``models/p3dx/assets/make_textures.py``
paints the textures from ``square_colours``.

Frames. Everything here is in the paper's 3D target frame (see ``geometry``): x lateral, y DOWN,
z forward, origin at the target camera's optical centre C3. The MuJoCo world maps as
X = z, Y = -x, Z = CAMERA_HEIGHT - y (see ``world``).

Layout (Fig. 10 of the paper used "two planes consisting on squared patterns"). The camera is
level at ``CAMERA_HEIGHT``, so the horizon (image row 0) separates what is above camera height
from what is below it in EVERY view: a board entirely below camera height never hides a farther
board entirely above it (and vice versa). The layout uses that to put three depth layers in the
target's view that never occlude one another, wherever the robot is:

* ``far``: frontal (facing -z) at z = 4.6 m, 40 x 12 squares of 0.14 m (5.6 m wide), pattern area
  0.44 m to 2.12 m above the floor, entirely ABOVE the camera;
* ``near_left``, ``near_right``: a low board folded in two, 15 x 5 squares of 0.07 m each, pattern
  area 0.02 m to 0.37 m above the floor (entirely BELOW the camera, its frame too); the panels meet
  at x = 0, z = 1.1 m and are yawed +-20 deg so that their outer ends come toward the robot
  (z ~ 0.74 m): two more planes, at a quarter of the far board's depth;
* ``wing_left``, ``wing_right``: 24 x 12 squares of 0.14 m (0.10 m to 1.78 m above the floor),
  yawed +-45 deg, their inner edges 3 cm beyond the far board's ends, running 3.36 m outward and
  toward the robot (down to z ~ 2.2 m): they fill the view of a robot that looks far to the side.

From the target the image holds 385 corners of ``far`` (upper half) and 56 of the near panels
(lower half); a pair of views 1 m apart is far from any homography (7-20 px RMS for three such
workspace pairs, the most for the last metre to the target). Squares are 0.14 m on the far
boards (>= 9.5 px from the farthest workspace pose) and 0.07 m on the near board (>= 8 px from
there).

Coding (identifiable corners). Each board is a checkerboard whose squares alternate between a
DARK palette (``DARK``: 5 colours) and a LIGHT palette (``LIGHT``: 6 colours), so every inner
corner is a strong grey-level saddle for a corner detector. Square (row, col) is dark when
(row + col) is even. A corner's code is the ordered 4-tuple of palette indices (``PALETTE`` =
DARK + LIGHT, so indices 0-4 dark, 5-10 light) of its neighbouring squares (top-left, top-right,
bottom-left, bottom-right) as seen from the front. The colours are chosen (seeded local search)
so that every code is unique over ALL boards: ``corner_of_code`` maps a code back to its corner.
Rows count downward from the top edge, columns rightward as seen from the front.

Layouts. A world's boards and coding seed form a ``Layout`` (frozen, hashable); every derived
table is cached per layout and every function here takes an optional ``layout`` (default
``LAB``, the layout above, whose boards, seed and colour grids are those of the single-layout
code). ``ROUTE`` is the route room of ``models/p3dx/scene_route.xml`` (``route_loop``,
``route_corridor``; see ``models/p3dx/README.md``); ``layout(name)`` maps a scenario's
``scene`` to its layout. Codes are unique within a layout, not across layouts.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import cache
from typing import NamedTuple

import numpy as np

from epivs_mj.geometry import TARGET, Camera, Pose

#: Height of the onboard (and target) camera's optical centre above the floor (m). Must match
#: the ``onboard`` camera of ``models/p3dx/p3dx.xml`` (a test checks).
CAMERA_HEIGHT = 0.40

#: Grey frame around a pattern area (m), beyond its sides and above its top edge; a board below
#: camera height keeps its whole frame below it (``LOW_FRAME_MARGIN``).
FRAME_MARGIN = 0.05
LOW_FRAME_MARGIN = 0.01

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

    @property
    def frame_margin(self) -> float:
        """Grey frame beyond the pattern area's sides and top (m); the frame stands on the floor."""
        return LOW_FRAME_MARGIN if self.bottom + self.size[1] < CAMERA_HEIGHT else FRAME_MARGIN

    @property
    def bottom(self) -> float:
        """Height of the pattern area's lower edge above the floor (m)."""
        return CAMERA_HEIGHT - (self.centre[1] + 0.5 * self.rows * self.square)

    def point(self, row: float, col: float) -> np.ndarray:
        """Paper-frame point at fractional (row, col) grid coordinates; (0, 0) is the top-left."""
        du = (col - 0.5 * self.cols) * self.square
        dv = (row - 0.5 * self.rows) * self.square
        return np.asarray(self.centre) + du * self.u + np.array([0.0, dv, 0.0])


def _board(name: str, x: float, z: float, yaw_deg: float, cols: int, rows: int, square: float,
           bottom: float) -> Board:
    """A board whose pattern area is centred on (x, z), its lower edge ``bottom`` above the floor."""
    yc = CAMERA_HEIGHT - (bottom + 0.5 * rows * square)  # paper y (down) of the centre row
    return Board(name, (x, yc, z), math.radians(yaw_deg), cols, rows, square)


def _make_boards() -> tuple[Board, ...]:
    far_z, far_sq, far_cols, far_rows, far_bottom = 4.6, 0.14, 40, 12, 0.44
    near_z, near_sq, near_cols, near_rows, near_bottom, near_yaw = 1.1, 0.07, 15, 5, 0.02, 20.0
    wing_sq, wing_cols, wing_rows, wing_bottom, wing_yaw = 0.14, 24, 12, 0.10, 45.0
    near_gap, wing_gap = 0.02, 0.03  # at the near board's fold; between the far board and a wing (m)
    boards = [_board("far", 0.0, far_z, 0.0, far_cols, far_rows, far_sq, far_bottom)]
    for name, s in (("near_left", -1.0), ("near_right", 1.0)):
        boards.append(_panel(name, s, s * 0.5 * near_gap, near_z, near_yaw, near_cols, near_rows,
                             near_sq, near_bottom))
    for name, s in (("wing_left", -1.0), ("wing_right", 1.0)):
        boards.append(_panel(name, s, s * (0.5 * far_cols * far_sq + wing_gap), far_z, wing_yaw,
                             wing_cols, wing_rows, wing_sq, wing_bottom))
    return tuple(boards)


def _panel(name: str, side: float, inner_x: float, inner_z: float, yaw_deg: float, cols: int,
           rows: int, square: float, bottom: float) -> Board:
    """A board whose inner edge stands at (inner_x, inner_z) and which runs outward (toward x of
    sign ``side``) and toward the robot, yawed by ``yaw_deg``."""
    a, w = math.radians(yaw_deg), cols * square
    return _board(name, inner_x + side * 0.5 * w * math.cos(a), inner_z - 0.5 * w * math.sin(a),
                  -side * yaw_deg, cols, rows, square, bottom)


@dataclass(frozen=True)
class Layout:
    """A world's pattern layout: its boards (paper frame) and the seed of its colour coding.

    Frozen and hashable: every derived table (corners, ids, colour grids, codes, code table, grid
    index) is computed once per layout by the module's cached functions, which all take a
    ``layout`` argument (default ``LAB``). ``layout(name)`` maps a scenario's ``scene`` to one.
    """

    name: str
    boards: tuple[Board, ...]
    seed: int


#: The lab of ``models/p3dx/scene.xml`` (the target at the origin; see the module docstring).
LAB = Layout("lab", _make_boards(), _SEED)

#: The boards of the lab, paper frame (``LAB.boards``).
BOARDS: tuple[Board, ...] = LAB.boards


# --- the route world (models/p3dx/scene_route.xml) ---------------------------------------------

#: Half extents (x, z) of the route room's floor inside its walls (m): walls at x = +-ROOM[0] and
#: z = +-ROOM[1], paper frame, centred on the origin (which is not a target pose here).
ROUTE_ROOM = (3.2, 4.4)
#: Half extents (x, z) of the intended loop, a rectangle (m): long straights along z at x = +-1.4,
#: short ones along x at z = +-2.6 (16 m around); 1.8 m from every wall.
ROUTE_PATH = (1.4, 2.6)
#: Height of the room's walls (m).
ROUTE_WALL_HEIGHT = 2.0
#: The pattern plane of a wall band stands this far in front of its wall (its frame between, m).
WALL_GAP = 0.025
_ROUTE_SEED = 2013


def _make_route_boards() -> tuple[Board, ...]:
    """Wall bands (high) and low boards ahead of the loop's corners; see ``ROUTE``."""
    wx, wz = ROUTE_ROOM
    px, pz = ROUTE_PATH
    sq, bottom, rows = 0.16, 0.44, 5  # wall bands: 0.44-1.24 m, wholly above the camera
    boards = [
        _board("wall_north", 0.0, wz - WALL_GAP, 0.0, 37, rows, sq, bottom),  # z = +wz, faces -z
        _board("wall_south", 0.0, -wz + WALL_GAP, 180.0, 37, rows, sq, bottom),
        _board("wall_east", wx - WALL_GAP, 0.0, -90.0, 52, rows, sq, bottom),  # x = +wx, faces -x
        _board("wall_west", -wx + WALL_GAP, 0.0, 90.0, 52, rows, sq, bottom),
    ]
    lsq, lbottom, lcols, lrows, ahead, yaw = 0.08, 0.03, 20, 4, 1.1, 20.0
    for sx, sz, tag in ((1, 1, "ne"), (-1, 1, "nw"), (-1, -1, "sw"), (1, -1, "se")):
        # ahead of the corner (sx px, sz pz) for a robot arriving along the long straight (along z)
        # and along the short one (along x); each yawed toward the room's inside
        boards.append(_board(f"low_{tag}_z", sx * px, sz * (pz + ahead),
                             (0.0 if sz > 0 else 180.0) - sz * sx * yaw, lcols, lrows, lsq, lbottom))
        boards.append(_board(f"low_{tag}_x", sx * (px + ahead), sz * pz,
                             -sx * 90.0 + sz * sx * yaw, lcols, lrows, lsq, lbottom))
    return tuple(boards)


#: The route room of ``models/p3dx/scene_route.xml``: a band of 0.16 m squares on each wall
#: (pattern area 0.44-1.24 m above the floor, wholly above the camera) and eight low boards of
#: 0.08 m squares (0.03-0.35 m, wholly below it) standing 1.1 m ahead of the loop's corners.
ROUTE = Layout("route", _make_route_boards(), _ROUTE_SEED)

LAYOUTS = {"lab": LAB, "route": ROUTE}


def layout(name: str) -> Layout:
    """The pattern layout of a scene: ``LAB`` for "lab", ``ROUTE`` for "route"."""
    try:
        return LAYOUTS[name]
    except KeyError:
        raise ValueError(f"unknown pattern layout {name!r} (one of {', '.join(LAYOUTS)})") from None


def route_loop() -> list[tuple[float, float]]:
    """Waypoints [(x, z), ...] (m, paper frame) of the route room's intended loop, closed (the last
    equals the first): the ``ROUTE_PATH`` rectangle driven counter-clockwise seen from above (left
    turns, heading increasing), starting mid-way along the long straight x = +1.4 m heading +z
    (phi = 0). The robot turns on the spot at each corner (90 deg); 16 m around."""
    px, pz = ROUTE_PATH
    return [(px, 0.0), (px, pz), (-px, pz), (-px, -pz), (px, -pz), (px, 0.0)]


def route_corridor() -> list[tuple[float, float]]:
    """Waypoints of a "long corridor" route: the whole long straight x = +1.4 m from z = -2.6 to
    +2.6 m (5.2 m, heading +z), then a left turn onto the short straight to x = -1.4 m."""
    px, pz = ROUTE_PATH
    return [(px, -pz), (px, pz), (-px, pz)]


def path_poses(waypoints: list[tuple[float, float]], step: float = 0.25,
               turn_step_deg: float = 10.0) -> list[Pose]:
    """Poses along a polyline of ``waypoints`` [(x, z), ...]: every ``step`` (m) along each segment
    with the heading of its tangent (phi = atan2(-dx, dz), eq. (2)), and at each inner waypoint the
    turn on the spot from one tangent to the next, every ``turn_step_deg`` (deg)."""
    out: list[Pose] = []
    w = [np.asarray(p, dtype=float) for p in waypoints]
    heads = [math.atan2(-(b - a)[0], (b - a)[1]) for a, b in zip(w[:-1], w[1:], strict=True)]
    for i, (a, b) in enumerate(zip(w[:-1], w[1:], strict=True)):
        if i > 0:  # the turn at a, from the previous heading (arrival) to this one (excluded)
            turn = math.remainder(heads[i] - heads[i - 1], 2.0 * math.pi)
            n = max(1, int(math.ceil(abs(math.degrees(turn)) / turn_step_deg)))
            out.extend(Pose(float(a[0]), float(a[1]), heads[i - 1] + turn * k / n) for k in range(n))
        length = float(np.linalg.norm(b - a))
        n = max(1, int(math.ceil(length / step)))
        last = i == len(heads) - 1
        for k in range(n + (1 if last else 0)):
            p = a + (b - a) * k / n
            out.append(Pose(float(p[0]), float(p[1]), heads[i]))
    return out


class CornerIds(NamedTuple):
    """Identity of each inner corner: index into the layout's boards, row (1..rows-1) and col (1..cols-1).

    A corner (row, col) is the common vertex of squares (row-1, col-1), (row-1, col), (row, col-1)
    and (row, col).
    """

    board: np.ndarray
    row: np.ndarray
    col: np.ndarray


@cache
def _corners(layout: Layout) -> tuple[np.ndarray, CornerIds]:
    pts, bi, ri, ci = [], [], [], []
    for k, b in enumerate(layout.boards):
        for r in range(1, b.rows):
            for c in range(1, b.cols):
                pts.append(b.point(r, c))
                bi.append(k)
                ri.append(r)
                ci.append(c)
    return np.array(pts), CornerIds(np.array(bi), np.array(ri), np.array(ci))


def pattern_corners(layout: Layout = LAB) -> np.ndarray:
    """Inner corners of all boards (N, 3), paper frame (x, y down from camera height, z), m."""
    return _corners(layout)[0].copy()


def corner_ids(layout: Layout = LAB) -> CornerIds:
    """Identity (board index into ``layout.boards``, row, col) of each row of ``pattern_corners()``."""
    return _corners(layout)[1]


def _window_codes(grid: np.ndarray) -> np.ndarray:
    """Codes of all 2x2 windows of one colour grid (rows, cols) -> (rows-1, cols-1) int keys."""
    tl, tr, bl, br = grid[:-1, :-1], grid[:-1, 1:], grid[1:, :-1], grid[1:, 1:]
    n = len(PALETTE)
    return ((tl * n + tr) * n + bl) * n + br


@cache
def _colour_grids(layout: Layout) -> tuple[np.ndarray, ...]:
    """Palette index per square for each board, with corner codes unique over the layout.

    Seeded random start (``layout.seed``), then min-conflicts repair: a square of a window whose
    code is shared takes the colour (of its own palette) that minimises the number of shared codes.
    At most 2 * 5 * 6 * 6 * 5 = 1800 codes exist (checkerboard parity); the repair slows down near
    that capacity.
    """
    rng = np.random.default_rng(layout.seed)
    nd, nl = len(DARK), len(LIGHT)
    n = len(PALETTE)
    grids = []
    for b in layout.boards:
        rr, cc = np.mgrid[0 : b.rows, 0 : b.cols]
        dark = (rr + cc) % 2 == 0
        grids.append(np.where(dark, rng.integers(0, nd, dark.shape),
                              nd + rng.integers(0, nl, dark.shape)))

    def code(g: np.ndarray, r: int, c: int) -> int:
        return int(((g[r, c] * n + g[r, c + 1]) * n + g[r + 1, c]) * n + g[r + 1, c + 1])

    windows = [(k, r, c) for k, g in enumerate(grids)
               for r in range(g.shape[0] - 1) for c in range(g.shape[1] - 1)]
    index = {w: i for i, w in enumerate(windows)}
    keys = [code(grids[k], r, c) for k, r, c in windows]  # current code of each window
    holders: dict[int, set[int]] = {}  # code -> windows that have it
    for i, key in enumerate(keys):
        holders.setdefault(key, set()).add(i)
    shared = np.array([len(holders[key]) > 1 for key in keys])  # kept in step with holders

    def move(i: int, key: int) -> None:
        """Window i changes its code to ``key``: update holders and the shared flags."""
        old = keys[i]
        holders[old].discard(i)
        for j in holders[old]:
            shared[j] = len(holders[old]) > 1
        keys[i] = key
        holders.setdefault(key, set()).add(i)
        for j in holders[key]:
            shared[j] = len(holders[key]) > 1
        shared[i] = len(holders[key]) > 1

    def touching(k: int, r: int, c: int) -> list[int]:
        g = grids[k]
        return [index[(k, r - i, c - j)] for i in (0, 1) for j in (0, 1)
                if 0 <= r - i < g.shape[0] - 1 and 0 <= c - j < g.shape[1] - 1]

    for _ in range(100000):
        bad = np.flatnonzero(shared)  # windows (in order) whose code another window shares
        if not len(bad):
            return tuple(grids)
        k, r, c = windows[bad[int(rng.integers(len(bad)))]]
        g = grids[k]
        r, c = r + int(rng.integers(0, 2)), c + int(rng.integers(0, 2))
        wins = touching(k, r, c)
        options = range(nd) if g[r, c] < nd else range(nd, n)
        scores = []
        for colour in options:
            g[r, c] = colour
            # windows outside ``wins`` that already hold each resulting code
            scores.append(sum(len(holders.get(code(g, *windows[i][1:]), set()) - set(wins))
                              for i in wins))
        best = [o for o, s in zip(options, scores, strict=True) if s == min(scores)]
        g[r, c] = best[int(rng.integers(len(best)))]
        for i in wins:
            move(i, code(g, *windows[i][1:]))
    raise RuntimeError("no unique corner coding found")  # pragma: no cover


def square_colours(board: int, layout: Layout = LAB) -> np.ndarray:
    """Palette index (rows, cols) of every square of ``layout.boards[board]``; row 0 is the top row."""
    return _colour_grids(layout)[board].copy()


def corner_codes(layout: Layout = LAB) -> np.ndarray:
    """(N, 4) palette indices (top-left, top-right, bottom-left, bottom-right) of each corner."""
    return _corner_codes(layout).copy()


@cache
def _corner_codes(layout: Layout) -> np.ndarray:
    ids = corner_ids(layout)
    out = np.empty((len(ids.board), 4), dtype=int)
    for k in range(len(layout.boards)):
        g = _colour_grids(layout)[k]
        m = ids.board == k
        r, c = ids.row[m], ids.col[m]
        out[m] = np.column_stack((g[r - 1, c - 1], g[r - 1, c], g[r, c - 1], g[r, c]))
    out.setflags(write=False)
    return out


@cache
def _code_index(layout: Layout) -> dict[tuple[int, int, int, int], int]:
    return {tuple(int(v) for v in code): i for i, code in enumerate(_corner_codes(layout))}


@cache
def code_table(layout: Layout = LAB) -> np.ndarray:
    """(P^4,) int: corner id of every code (TL, TR, BL, BR palette indices, key ((TL P + TR) P + BL)
    P + BR with P = len(PALETTE)), -1 for codes not in use; ``corner_of_code`` vectorised."""
    n = len(PALETTE)
    table = np.full(n**4, -1, dtype=int)
    c = _corner_codes(layout)
    table[((c[:, 0] * n + c[:, 1]) * n + c[:, 2]) * n + c[:, 3]] = np.arange(len(c))
    return table


def corner_of_code(code: tuple[int, int, int, int], layout: Layout = LAB) -> int | None:
    """Row of ``pattern_corners(layout)`` with this code (palette indices TL, TR, BL, BR), or None."""
    return _code_index(layout).get(tuple(int(v) for v in code))


@cache
def grid_index(layout: Layout = LAB) -> tuple[np.ndarray, np.ndarray]:
    """(boards, rows + 2, cols + 2) corner id at (board, row + 1, col + 1), -2 where there is none
    (a margin of one all round), and the (N, 3) (board, row, col) of each corner id; read-only."""
    c = corner_ids(layout)
    brc = np.column_stack((c.board, c.row, c.col))
    grid = np.full((len(layout.boards), brc[:, 1].max() + 3, brc[:, 2].max() + 3), -2, dtype=int)
    grid[brc[:, 0], brc[:, 1] + 1, brc[:, 2] + 1] = np.arange(len(brc))
    grid.setflags(write=False)
    brc.setflags(write=False)
    return grid, brc


# --- visibility --------------------------------------------------------------------------------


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
    return visible_points(camera, pose, _corners(layout)[0], corner_ids(layout).board, margin_px,
                          occluder_px, layout)


def shared_corners(camera: Camera, pose: Pose, margin_px: float = 0.0, layout: Layout = LAB) -> int:
    """How many pattern corners the camera sees both at ``pose`` and at the target C3: the most
    correspondences the I2-I3 pair can have there (``visible_corners`` of both views).

    The paper assumes enough of the target scene in view all along the path (sec. 4): with a
    conventional camera that holds while the robot's heading stays within about one field of view
    of the target's (see ``rendered_workspace``)."""
    return int(np.count_nonzero(visible_corners(camera, pose, margin_px, layout=layout)
                                & _target_view(camera, margin_px, layout)))


@cache
def _target_view(camera: Camera, margin_px: float, layout: Layout = LAB) -> np.ndarray:
    """``visible_corners`` at the target C3, once per camera and layout (read-only)."""
    vis = visible_corners(camera, TARGET, margin_px, layout=layout)
    vis.setflags(write=False)
    return vis


#: Largest bearing-plus-heading-offset (deg) of a rendered-workspace start; see ``rendered_workspace``.
RENDERED_TURN_DEG = 45.0


def rendered_workspace(x: float, z: float, heading_off_deg: float) -> bool:
    """Whether a lab start (x, z, phi = atan2(x, -z) + heading_off_deg) lies in the workspace of
    the rendered loop with the lab camera (alpha = 600 px, 56 deg across).

    The lab workspace (0.25 <= |x| <= 1.5 m, -4 <= z <= -1.2 m, |heading_off| <= 20 deg) less the
    starts whose first turn leaves the target's view: sigma of eq. (18) sends the e23 reference to
    the side opposite to e32, so the robot first turns to a heading of about
    |atan(x / z)| + |heading_off| (the bearing of the start seen from the target, plus the offset).
    Up to 45 deg the current image shares at least 80 corners with the target image along the
    law's whole path; beyond about 55 deg it shares none of the far board (tests/test_workspace.py).
    """
    bearing = math.degrees(math.atan2(abs(x), -z))
    return (0.25 <= abs(x) <= 1.5 and -4.0 <= z <= -1.2 and abs(heading_off_deg) <= 20.0
            and bearing + abs(heading_off_deg) <= RENDERED_TURN_DEG)

"""Square patterns of the MuJoCo scene and the point cloud of the ideal simulation. Pure numpy.

This module is the single source of truth for the pattern layout: ``models/p3dx/scene.xml`` places
its boards where ``BOARDS`` says (a test checks), and ``models/p3dx/assets/make_textures.py``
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
"""

from __future__ import annotations

import math
from functools import cache
from typing import NamedTuple

import numpy as np

from .geometry import TARGET, Camera, Pose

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


@cache
def code_table() -> np.ndarray:
    """(P^4,) int: corner id of every code (TL, TR, BL, BR palette indices, key ((TL P + TR) P + BL)
    P + BR with P = len(PALETTE)), -1 for codes not in use; ``corner_of_code`` vectorised."""
    n = len(PALETTE)
    table = np.full(n**4, -1, dtype=int)
    c = corner_codes()
    table[((c[:, 0] * n + c[:, 1]) * n + c[:, 2]) * n + c[:, 3]] = np.arange(len(c))
    return table


def corner_of_code(code: tuple[int, int, int, int]) -> int | None:
    """Row of ``pattern_corners()`` with this code (palette indices TL, TR, BL, BR), or None."""
    return _code_index().get(tuple(int(v) for v in code))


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
                   margin_px: float = 0.0, occluder_px: float = 4.0) -> np.ndarray:
    """(N,) bool: which ``points`` (N, 3) on boards ``board`` (N,) the camera at ``pose`` sees: in
    front of it, inside the image (minus ``margin_px``), on the front side of their board, neither
    hidden behind another board nor within ``occluder_px`` of a nearer board's outline."""
    uv, vis = camera.project(pose, points)
    half = np.array([camera.width / 2.0, camera.height / 2.0]) - margin_px
    vis &= np.all(np.abs(uv) < half, axis=1)
    origin = np.array([pose.x, 0.0, pose.z])
    normals = np.array([b.normal for b in BOARDS])[board]
    centres = np.array([b.centre for b in BOARDS])[board]
    vis &= np.einsum("ij,ij->i", origin - centres, normals) > 0.0
    vis &= ~_occluded(origin, points, BOARDS, board, occluder_px / camera.alpha)
    return vis


def visible_corners(camera: Camera, pose: Pose, margin_px: float = 0.0,
                    occluder_px: float = 4.0) -> np.ndarray:
    """(N,) bool: the pattern corners (``pattern_corners``) that the camera at ``pose`` sees (see
    ``visible_points``)."""
    return visible_points(camera, pose, pattern_corners(), corner_ids().board, margin_px, occluder_px)


def shared_corners(camera: Camera, pose: Pose, margin_px: float = 0.0) -> int:
    """How many pattern corners the camera sees both at ``pose`` and at the target C3: the most
    correspondences the I2-I3 pair can have there (``visible_corners`` of both views).

    The paper assumes enough of the target scene in view all along the path (sec. 4): with a
    conventional camera that holds while the robot's heading stays within about one field of view
    of the target's (see ``rendered_workspace``)."""
    return int(np.count_nonzero(visible_corners(camera, pose, margin_px)
                                & _target_view(camera, margin_px)))


@cache
def _target_view(camera: Camera, margin_px: float) -> np.ndarray:
    """``visible_corners`` at the target C3, once per camera (read-only)."""
    vis = visible_corners(camera, TARGET, margin_px)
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

"""A board of the MuJoCo scene: a vertical planar pattern of squares standing on the floor, and
the camera height that every board is placed against. Pure numpy.

Frames. Everything here is in the paper's 3D target frame (see ``geometry``): x lateral, y DOWN,
z forward, origin at the target camera's optical centre C3. The MuJoCo world maps as
X = z, Y = -x, Z = CAMERA_HEIGHT - y (see ``world``).

The camera is level at ``CAMERA_HEIGHT``, so the horizon (image row 0) separates what is above
camera height from what is below it in EVERY view: a board entirely below camera height never
hides a farther board entirely above it (and vice versa); the layouts (``layouts``) use that.
Rows count downward from the top edge, columns rightward as seen from the front.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

#: Height of the onboard (and target) camera's optical centre above the floor (m). Must match
#: the ``onboard`` camera of ``models/p3dx/p3dx.xml`` (a test checks).
CAMERA_HEIGHT = 0.40

#: Grey frame around a pattern area (m), beyond its sides and above its top edge; a board below
#: camera height keeps its whole frame below it (``LOW_FRAME_MARGIN``).
FRAME_MARGIN = 0.05
LOW_FRAME_MARGIN = 0.01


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


def standing_board(name: str, x: float, z: float, yaw_deg: float, cols: int, rows: int,
                   square: float, bottom: float) -> Board:
    """A board whose pattern area is centred on (x, z), its lower edge ``bottom`` above the floor."""
    yc = CAMERA_HEIGHT - (bottom + 0.5 * rows * square)  # paper y (down) of the centre row
    return Board(name, (x, yc, z), math.radians(yaw_deg), cols, rows, square)


def panel(name: str, side: float, inner_x: float, inner_z: float, yaw_deg: float, cols: int,
          rows: int, square: float, bottom: float) -> Board:
    """A board whose inner edge stands at (inner_x, inner_z) and which runs outward (toward x of
    sign ``side``) and toward the robot, yawed by ``yaw_deg``."""
    a, w = math.radians(yaw_deg), cols * square
    return standing_board(name, inner_x + side * 0.5 * w * math.cos(a),
                          inner_z - 0.5 * w * math.sin(a), -side * yaw_deg, cols, rows, square,
                          bottom)

"""The inner corners of a layout's boards: their 3D points (the point cloud of the ideal
simulation and the truth of the rendered one), their identities (board, row, col) and the grid of
corner ids by board position. Pure numpy.

A corner's id is its row in ``pattern_corners(layout)``: boards in layout order, each row by row
from the top, column by column from the left (as seen from the front). Paper frame (see
``boards``).
"""

from __future__ import annotations

from functools import cache
from typing import NamedTuple

import numpy as np

from epivs_mj.world.layouts import LAB, Layout


class CornerIds(NamedTuple):
    """Identity of each inner corner: index into the layout's boards, row (1..rows-1) and col (1..cols-1).

    A corner (row, col) is the common vertex of squares (row-1, col-1), (row-1, col), (row, col-1)
    and (row, col).
    """

    board: np.ndarray
    row: np.ndarray
    col: np.ndarray


@cache
def corner_table(layout: Layout) -> tuple[np.ndarray, CornerIds]:
    """The (N, 3) corner points and their ``CornerIds``, computed once per layout and shared (do
    not modify: ``pattern_corners`` gives a copy)."""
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
    return corner_table(layout)[0].copy()


def corner_ids(layout: Layout = LAB) -> CornerIds:
    """Identity (board index into ``layout.boards``, row, col) of each row of ``pattern_corners()``."""
    return corner_table(layout)[1]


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

"""The colour coding that makes every corner of a layout identifiable: the palettes, each board's
colour grid, each corner's code and the tables from a code back to its corner. Pure numpy.

Each board is a checkerboard whose squares alternate between a DARK palette (``DARK``: 5 colours)
and a LIGHT palette (``LIGHT``: 6 colours), so every inner corner is a strong grey-level saddle
for a corner detector. Square (row, col) is dark when (row + col) is even. A corner's code is the
ordered 4-tuple of palette indices (``PALETTE`` = DARK + LIGHT, so indices 0-4 dark, 5-10 light)
of its neighbouring squares (top-left, top-right, bottom-left, bottom-right) as seen from the
front. The colours are chosen (seeded local search, ``layout.seed``) so that every code is unique
over ALL boards of a layout: ``corner_of_code`` maps a code back to its corner (its row in
``corners.pattern_corners``). Rows count downward from the top edge, columns rightward as seen
from the front. ``models/p3dx/assets/make_textures.py`` paints the textures from
``square_colours``.
"""

from __future__ import annotations

from functools import cache

import numpy as np

from epivs_mj.world.corners import corner_ids
from epivs_mj.world.layouts import LAB, Layout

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

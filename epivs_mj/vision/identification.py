"""Identity of the image corners: each corner's code is the palette colours of its 4 neighbouring
squares (see ``world.coding``), sampled at the square centres along the local grid directions
(``grid_vectors``, found from the neighbouring corners) and looked up in ``coding.code_table``.
Images are matched by these identities, never by nearest neighbour.

* ``identify``: the identity of every detected corner (or of the corners asked for), kept only
  where a grid neighbour carries the identity the board predicts for it;
* ``verified``: whether a tracked corner still shows its own code, its grid steps taken from its
  tracked neighbours;
* ``detect_identified``: the identified sub-pixel corners of one image.

OpenCV pixel coordinates throughout (see ``detection``).
"""

from __future__ import annotations

from functools import cache

import numpy as np

from epivs_mj.vision.colours import classify, square_samples
from epivs_mj.vision.detection import detect_corners, gray
from epivs_mj.vision.neighbours import Tree
from epivs_mj.vision.params import DEFAULT_PARAMS, VisionParams
from epivs_mj.world.coding import DARK, PALETTE, code_table, corner_codes
from epivs_mj.world.corners import grid_index
from epivs_mj.world.layouts import LAB, Layout, layout

#: Nearest neighbours searched for the grid steps (foreshortened rows put several row neighbours
#: before the column neighbour).
_NEIGHBOURS = 16


def grid_vectors(pts: np.ndarray, tree: Tree | None = None,
                 rows: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Local image grid steps at each corner (or at the corners ``rows`` only) from its neighbours
    among all of ``pts``: (h, v, ok), one row per corner asked for.

    h (N, 2): one square along the row (pointing right, +x); v (N, 2): one square down the column
    (+y). The camera is level (no pitch, no roll), so the boards' vertical edges are vertical in the
    image: v is the nearest neighbour within ~14 deg of vertical, h the nearest within 45 deg of
    horizontal (left or right neighbour, sign-corrected). ``ok`` is False where one is missing.
    """
    p = np.asarray(pts, dtype=float)
    q = p if rows is None else p[rows]
    n = len(q)
    if len(p) < 2:
        return np.zeros((n, 2)), np.zeros((n, 2)), np.zeros(n, dtype=bool)
    k = min(len(p), _NEIGHBOURS + 1)
    dist, nb = (Tree(p) if tree is None else tree).query(q, k=k)
    dist, nb = dist[:, 1:], nb[:, 1:]  # drop the point itself
    d = p[nb] - q[:, None, :]  # (N, k - 1, 2): p_j - p_i
    adx, ady = np.abs(d[..., 0]), np.abs(d[..., 1])
    dv = np.where(adx < 0.25 * ady, dist, np.inf)
    dh = np.where(ady < adx, dist, np.inf)
    jv, jh = np.argmin(dv, axis=1), np.argmin(dh, axis=1)
    rows = np.arange(n)
    ok = np.isfinite(dv[rows, jv]) & np.isfinite(dh[rows, jh])
    v = d[rows, jv] * np.sign(d[rows, jv, 1])[:, None]
    h = d[rows, jh] * np.sign(d[rows, jh, 0])[:, None]
    # A neighbour much farther than the other direction's is a diagonal or another board's corner.
    lv, lh = np.hypot(v[:, 0], v[:, 1]), np.hypot(h[:, 0], h[:, 1])
    ok &= (lh < 1.3 * lv) & (lh > 0.15 * lv)
    return h, v, ok


def identify(rgb: np.ndarray, pts: np.ndarray, prm: VisionParams = DEFAULT_PARAMS,
             known: np.ndarray | None = None) -> np.ndarray:
    """Identity of each corner (N,) int: its row in ``corners.pattern_corners(layout)`` (the
    layout ``prm.layout`` names), or -1.

    With ``known`` (N,) int, only the corners marked -2 there are identified; the others keep
    their given identity (-1 or an id), serve as neighbours (grid steps, neighbour check) and
    count as claims (an identity also given to another corner is -1).

    The 4 squares around a corner (top-left, top-right, bottom-left, bottom-right) are sampled at
    their centres p +- h/2 +- v/2 (``grid_vectors``) and classified (``classify``); the diagonal
    that is darker must hold dark-palette colours, the other light ones (checkerboard parity); the
    4-tuple is looked up in the layout's ``coding.code_table``. Corners whose code is unknown, whose
    colours fit badly, or whose identity is claimed by two corners are -1.
    """
    n = len(pts)
    ids = np.full(n, -1, dtype=int) if known is None else np.array(known, dtype=int)
    ask = np.arange(n) if known is None else np.flatnonzero(ids == -2)
    ids[ask] = -1
    if len(ask) == 0:
        return ids
    p_all = np.asarray(pts, dtype=float)
    tree = Tree(p_all)  # shared by the grid steps and the neighbour check
    h, v, ok = grid_vectors(p_all, tree, None if known is None else ask)
    p = p_all[ask]
    samples = square_samples(rgb, p, h, v)  # (N, 4, 3): TL, TR, BL, BR
    ok &= np.all(np.isfinite(samples), axis=(1, 2))
    samples = np.nan_to_num(samples)
    idx, res, gain = classify(samples, prm)
    luma = samples @ np.array([0.299, 0.587, 0.114])
    tl_dark = luma[:, 0] + luma[:, 3] < luma[:, 1] + luma[:, 2]
    nd = len(DARK)
    is_dark = idx < nd
    parity = np.where(tl_dark[:, None], is_dark == np.array([1, 0, 0, 1], bool),
                      is_dark == np.array([0, 1, 1, 0], bool))
    ok &= np.all(parity, axis=1) & np.all(res < prm.colour_tol, axis=1)
    # The 4 squares lie on one board under one light: their gains must agree (this rejects
    # T-junctions with the grey frame, which is white at half the gain).
    spread = np.fmax.reduce(gain, axis=1) / np.fmin.reduce(gain, axis=1)  # NaN-ignoring
    ok &= spread < prm.max_gain_ratio
    n_pal = len(PALETTE)
    key = ((idx[:, 0] * n_pal + idx[:, 1]) * n_pal + idx[:, 2]) * n_pal + idx[:, 3]
    got = np.full(len(ask), -1, dtype=int)
    lay = layout(prm.layout)
    got[ok] = code_table(lay)[key[ok]]
    uniq, counts = np.unique(got[got >= 0], return_counts=True)
    got[np.isin(got, uniq[counts > 1])] = -1
    if known is not None:  # an identity a given corner holds is claimed twice as well
        got[np.isin(got, np.delete(ids, ask))] = -1
    ids[ask] = got
    ids[ask] = _neighbour_consistent(p_all, ask, h, v, ids, tree, lay)
    return ids


@cache
def _codes(lay: Layout) -> np.ndarray:
    """``coding.corner_codes`` of a layout, computed once."""
    return corner_codes(lay)


def _neighbour_consistent(p: np.ndarray, ask: np.ndarray, h: np.ndarray, v: np.ndarray,
                          ids: np.ndarray, tree: Tree, lay: Layout = LAB) -> np.ndarray:
    """The identities of the corners ``ask`` (rows of ``p`` and ``ids``; h, v theirs), each kept
    only if a grid neighbour (the corner nearest p +- h, p +- v, within a third of a square)
    carries the identity that the board's grid predicts for it.

    One misclassified square often turns a corner's code into another valid code (about half of
    the codes are in use); an isolated wrong identity then has no consistent neighbour, while a
    correct one has up to four."""
    out = ids[ask].copy()
    cand = np.flatnonzero(out >= 0)  # rows of ask
    if len(cand) == 0:
        return out
    grid, brc = grid_index(lay)
    step = (np.hypot(h[cand, 0], h[cand, 1]) + np.hypot(v[cand, 0], v[cand, 1])) / 2.0
    agree = np.zeros(len(cand), dtype=bool)
    b, r, c = brc[out[cand]].T
    at = p[ask[cand]]
    for vec, dr, dc in ((h, 0, 1), (-h, 0, -1), (v, 1, 0), (-v, -1, 0)):
        dist, j = tree.query(at + vec[cand], k=1)
        want = grid[b, r + dr + 1, c + dc + 1]
        agree |= (dist < step / 3.0) & (ids[j] == want)
    out[cand[~agree]] = -1
    return out


def verified(rgb: np.ndarray, ids: np.ndarray, pts: np.ndarray,
             prm: VisionParams = DEFAULT_PARAMS) -> np.ndarray:
    """(M,) bool: the tracked corner (id, OpenCV position) still shows its own code.

    Its 4 squares are sampled with grid steps taken from its tracked grid neighbours (the corners
    one column right or left and one row down or up on its board, found by id: no neighbour
    search) and must classify as the palette colours of its code, within ``colour_tol`` and with
    agreeing gains. A track that slipped onto another corner fails (codes are unique), and so does
    one without tracked neighbours in both directions, or with a slipped one: those are left to
    ``identify``."""
    m = len(ids)
    if m == 0:
        return np.zeros(0, dtype=bool)
    lay = layout(prm.layout)
    grid, brc = grid_index(lay)
    at = np.full(len(brc) + 2, -1)  # corner id -> row in ids; -2 (no corner) lands on a -1
    at[ids] = np.arange(m)
    b, r, c = brc[ids].T

    def step(dr: int, dc: int) -> np.ndarray:
        j = at[grid[b, r + dr + 1, c + dc + 1]]
        return np.where((j >= 0)[:, None], pts[np.maximum(j, 0)] - pts, np.nan)

    right, down = step(0, 1), step(1, 0)
    h = np.where(np.isnan(right), -step(0, -1), right)
    v = np.where(np.isnan(down), -step(-1, 0), down)
    ok = np.all(np.isfinite(h), axis=1) & np.all(np.isfinite(v), axis=1)
    h, v = np.nan_to_num(h), np.nan_to_num(v)
    p = np.asarray(pts, dtype=float)
    samples = square_samples(rgb, p, h, v)
    ok &= np.all(np.isfinite(samples), axis=(1, 2))
    idx, res, gain = classify(np.nan_to_num(samples), prm)
    ok &= np.all(idx == _codes(lay)[ids], axis=1) & np.all(res < prm.colour_tol, axis=1)
    spread = np.fmax.reduce(gain, axis=1) / np.fmin.reduce(gain, axis=1)
    return ok & (spread < prm.max_gain_ratio)


def detect_identified(rgb: np.ndarray, prm: VisionParams = DEFAULT_PARAMS) -> dict[int, np.ndarray]:
    """Identified sub-pixel corners of one image: {corner id: (2,) OpenCV pixel position}."""
    pts = detect_corners(gray(rgb), prm)
    ids = identify(rgb, pts, prm)
    return {int(i): pts[j].astype(float) for j, i in enumerate(ids) if i >= 0}

"""The image pipeline of the rendered sensing: corners of the coded square patterns, their identity,
and Lucas-Kanade tracking from frame to frame. OpenCV lives here (and in ``fundamental``).

* ``detect_corners``: Shi-Tomasi corners (``goodFeaturesToTrack``) refined to sub-pixel accuracy
  (``cornerSubPix``) on a grey image; the checkerboard saddles are strong responses.
* ``identify``: each corner's code is the palette colours of its 4 neighbouring squares (see
  ``patterns``), sampled at the square centres along the local grid directions (found from the
  neighbouring corners) and looked up in ``patterns.code_table``. Images are matched by these
  identities, never by nearest neighbour.
* ``Tracker``: id -> position, pyramidal Lucas-Kanade with a forward-backward check, sub-pixel
  re-refinement, and re-detection / re-identification of lost corners (every ``redetect_every``
  frames, and on any frame that loses tracks). The forward pass starts each track at its position
  plus its displacement into the last frame (``lk_predict``): in a turn the checkerboards' squares
  repeat every 10-20 px, and a pass that starts 25 px short may settle one square off.

Coordinates: OpenCV pixel coordinates (pixel centres on integers) inside this module; ``centred``
converts them to pixels relative to the image centre ((W - 1) / 2, (H - 1) / 2), the coordinates of
every F estimate (the controller assumes the principal point at the centre).
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from functools import cache

import cv2
import numpy as np

# pykdtree queries through OpenMP, whose idle threads spin between the small queries of a frame
# (5x the CPU time, taken from the render worker): one thread unless the user asks for more.
os.environ.setdefault("OMP_NUM_THREADS", "1")
from pykdtree.kdtree import KDTree  # noqa: E402

from epivs_mj.world import patterns

#: Nearest neighbours searched for the grid steps (foreshortened rows put several row neighbours
#: before the column neighbour).
_NEIGHBOURS = 16

#: A tracked corner and a fresh detection of the same id farther apart than this are different
#: image points (px): the track slipped.
_SAME_PX = 1.0

#: A whole-pixel detection this near a track is that track's corner (no refinement needed).
_RAW_SAME_PX = 1.5

#: Sub-pixel refinement stop criterion (iterations, squared step in px^2: 0.03 px).
_SUBPIX_CRIT = (cv2.TERM_CRITERIA_EPS + cv2.TERM_CRITERIA_MAX_ITER, 40, 1e-3)

#: Lucas-Kanade of the forward-backward check, which compares two passes: tighter than the forward
#: pass (whose tracks are re-refined to the saddle after it).
_FB_CRIT = (cv2.TERM_CRITERIA_EPS + cv2.TERM_CRITERIA_COUNT, 30, 0.01)

#: The same for tracks, which Lucas-Kanade puts within a few hundredths of a pixel of the saddle:
#: a step under 0.1 px ends it (mostly after one iteration; the positions move by 1e-3 px median,
#: 4e-3 px p99, against 0.1 px median error).
_TRACK_SUBPIX_CRIT = (cv2.TERM_CRITERIA_EPS + cv2.TERM_CRITERIA_MAX_ITER, 40, 1e-2)


@dataclass(frozen=True)
class VisionParams:
    """Settings of the corner pipeline (pixels unless stated)."""

    max_corners: int = 2000
    quality: float = 0.02  # goodFeaturesToTrack quality level (fraction of the best response)
    min_distance: float = 5.0
    subpix_half: int = 5  # cornerSubPix half window, (2 h + 1)^2 px (5: 0.10 px median, 3: 0.12)
    lk_window_px: int = 11
    lk_levels: int = 3
    lk_iterations: int = 30  # forward Lucas-Kanade: most iterations per pyramid level
    lk_eps_px: float = 0.01  # and the step (px at that level) below which a level ends
    lk_predict: bool = True  # start the forward pass at each track's last displacement (``flow``)
    fb_max_px: float = 0.5
    colour_tol: float = 0.15  # largest RGB residual (in [0, 1]) of a square colour classification
    min_gain: float = 0.5  # shading of the palette colours the classifier accepts (MuJoCo lighting)
    max_gain: float = 1.2
    max_gain_ratio: float = 1.15  # largest ratio of the gains of the 4 squares around one corner
    redetect_every: int = 3  # frames between re-detections / re-identifications (1 = every frame)
    redetect_lost: int = 4  # a frame whose tracking drops more tracks than this is re-detected
    redetect_unverified: int = 20  # and so is one that keeps more unverified tracks than this
    check_every: int = 0  # also identify every track again every this many frames (0: never)
    layout: str = "lab"  # the pattern layout whose codes identify corners (``patterns.layout``)


def gray(rgb: np.ndarray) -> np.ndarray:
    """uint8 (H, W) grey image (ITU-R BT.601 luma) of a uint8 RGB (H, W, 3) image."""
    return cv2.cvtColor(np.ascontiguousarray(rgb), cv2.COLOR_RGB2GRAY)


def centred(pts: np.ndarray, width: int, height: int) -> np.ndarray:
    """OpenCV pixel coordinates (N, 2) -> relative to the image centre ((W - 1) / 2, (H - 1) / 2)."""
    return np.asarray(pts, dtype=float) - np.array([(width - 1) / 2.0, (height - 1) / 2.0])


def refine(g: np.ndarray, pts: np.ndarray, half: int = 3,
           crit: tuple[int, int, float] = _SUBPIX_CRIT) -> np.ndarray:
    """Sub-pixel saddle positions (N, 2) float32 near ``pts`` in the grey image ``g``."""
    if len(pts) == 0:
        return np.empty((0, 2), np.float32)
    p = np.ascontiguousarray(pts, dtype=np.float32).reshape(-1, 1, 2)
    return cv2.cornerSubPix(g, p, (half, half), (-1, -1), crit).reshape(-1, 2)


def _detect_raw(g: np.ndarray, prm: VisionParams) -> np.ndarray:
    """Shi-Tomasi corners (N, 2) float32 at whole pixels."""
    c = cv2.goodFeaturesToTrack(g, prm.max_corners, prm.quality, prm.min_distance, blockSize=3)
    return np.empty((0, 2), np.float32) if c is None else c.reshape(-1, 2)


class Tree:
    """Nearest neighbours among image points (N, 2): pykdtree's KD-tree (a millisecond to import,
    where scipy.spatial took 0.3-0.45 s of every rendered run's start), queried as scipy's."""

    def __init__(self, pts: np.ndarray):
        self.pts = np.ascontiguousarray(pts, dtype=np.float64).reshape(-1, 2)
        self._tree = KDTree(self.pts)

    def query(self, q: np.ndarray, k: int = 1,
              distance_upper_bound: float = np.inf) -> tuple[np.ndarray, np.ndarray]:
        """(distances, indices) of the ``k`` nearest points to each of ``q`` (N, 2): shape (N,) for
        k = 1, (N, k) else; inf and ``len(self.pts)`` where none is within the bound."""
        q = np.ascontiguousarray(q, dtype=np.float64).reshape(-1, 2)
        return self._tree.query(q, k=k, distance_upper_bound=distance_upper_bound)

    def pairs(self, r: float, most: int = 4) -> np.ndarray:
        """(M, 2) index pairs i < j of points within ``r`` of each other (each point's ``most``
        nearest others: clusters of more points on one spot are not expected)."""
        k = min(len(self.pts), most + 1)
        if k < 2:
            return np.zeros((0, 2), dtype=int)
        d, j = self.query(self.pts, k=k, distance_upper_bound=np.nextafter(r, np.inf))
        i = np.broadcast_to(np.arange(len(self.pts))[:, None], j.shape)
        near = np.isfinite(d) & (i < j)
        return np.unique(np.column_stack((i[near], j[near])).astype(int), axis=0)


def detect_corners(g: np.ndarray, prm: VisionParams = VisionParams()) -> np.ndarray:
    """Sub-pixel corners (N, 2) float32 (OpenCV pixel coordinates) of a grey image."""
    return refine(g, _detect_raw(g, prm), prm.subpix_half)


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


def classify(samples: np.ndarray,
             prm: VisionParams = VisionParams()) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Nearest palette colour of RGB samples (..., 3) in [0, 1], up to a shading gain.

    Returns (index into ``patterns.PALETTE``, residual, gain), each of shape samples.shape[:-1].
    The gain of a colour is the least-squares one, clipped to [min_gain, max_gain]; black (a zero
    vector) has none (NaN) and matches only dark samples.
    """
    s = np.asarray(samples, dtype=float)
    flat = s.reshape(-1, 3)
    # In place where it can be: the (M, K) temporaries are large enough that each new one costs
    # its page faults.
    dots = flat @ patterns.PALETTE.T  # (M, K): s . c
    g = np.divide(dots, _PAL_DIV)
    np.clip(g, prm.min_gain, prm.max_gain, out=g)
    g[:, ~_PAL_LIT] = 0.0
    # |s - g c|^2 = |s|^2 - 2 g s.c + g^2 |c|^2, for all colours at once
    sq = np.multiply(g, 2.0)
    sq *= dots
    np.subtract(np.einsum("ij,ij->i", flat, flat)[:, None], sq, out=sq)
    g2 = np.multiply(g, g, out=dots)
    g2 *= _PAL_CC
    sq += g2
    res = np.sqrt(np.maximum(sq, 0.0, out=sq), out=sq)
    best = np.argmin(res, axis=1)
    rows = np.arange(len(flat))
    gains = np.where(_PAL_LIT[best], g[rows, best], np.nan)
    shape = s.shape[:-1]
    return best.reshape(shape), res[rows, best].reshape(shape), gains.reshape(shape)


#: |c|^2 of each palette colour (0 for black), which are lit (not black), and the divisor of the
#: gains (|c|^2, 1 for black: its gain is set to 0).
_PAL_CC = np.einsum("kj,kj->k", patterns.PALETTE, patterns.PALETTE)
_PAL_LIT = _PAL_CC > 0
_PAL_DIV = np.where(_PAL_LIT, _PAL_CC, 1.0)


#: The 4 squares around a corner, top-left, top-right, bottom-left, bottom-right: their centres
#: are p + a h + b v for these (a, b).
_SQUARE_A = np.array([-0.5, 0.5, -0.5, 0.5])[None, :, None]
_SQUARE_B = np.array([-0.5, -0.5, 0.5, 0.5])[None, :, None]


def _square_samples(rgb: np.ndarray, p: np.ndarray, h: np.ndarray, v: np.ndarray) -> np.ndarray:
    """RGB in [0, 1] (N, 4, 3) at the nearest pixels of the 4 square centres around the corners
    p (N, 2) with grid steps h, v (N, 2); NaN outside the image."""
    q = p[:, None, :] + _SQUARE_A * h[:, None, :] + _SQUARE_B * v[:, None, :]
    hgt, wid = rgb.shape[:2]
    qi = np.rint(q.reshape(-1, 2)).astype(np.intp)
    x, y = qi[:, 0], qi[:, 1]
    inside = (x >= 0) & (x < wid) & (y >= 0) & (y < hgt)
    out = np.full((len(qi), 3), np.nan)
    out[inside] = rgb.reshape(-1, 3)[y[inside] * wid + x[inside]] / 255.0
    return out.reshape(len(p), 4, 3)


def identify(rgb: np.ndarray, pts: np.ndarray, prm: VisionParams = VisionParams(),
             known: np.ndarray | None = None) -> np.ndarray:
    """Identity of each corner (N,) int: its row in ``patterns.pattern_corners(layout)`` (the
    layout ``prm.layout`` names), or -1.

    With ``known`` (N,) int, only the corners marked -2 there are identified; the others keep
    their given identity (-1 or an id), serve as neighbours (grid steps, neighbour check) and
    count as claims (an identity also given to another corner is -1).

    The 4 squares around a corner (top-left, top-right, bottom-left, bottom-right) are sampled at
    their centres p +- h/2 +- v/2 (``grid_vectors``) and classified (``classify``); the diagonal
    that is darker must hold dark-palette colours, the other light ones (checkerboard parity); the
    4-tuple is looked up in the layout's ``patterns.code_table``. Corners whose code is unknown, whose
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
    samples = _square_samples(rgb, p, h, v)  # (N, 4, 3): TL, TR, BL, BR
    ok &= np.all(np.isfinite(samples), axis=(1, 2))
    samples = np.nan_to_num(samples)
    idx, res, gain = classify(samples, prm)
    luma = samples @ np.array([0.299, 0.587, 0.114])
    tl_dark = luma[:, 0] + luma[:, 3] < luma[:, 1] + luma[:, 2]
    nd = len(patterns.DARK)
    is_dark = idx < nd
    parity = np.where(tl_dark[:, None], is_dark == np.array([1, 0, 0, 1], bool),
                      is_dark == np.array([0, 1, 1, 0], bool))
    ok &= np.all(parity, axis=1) & np.all(res < prm.colour_tol, axis=1)
    # The 4 squares lie on one board under one light: their gains must agree (this rejects
    # T-junctions with the grey frame, which is white at half the gain).
    spread = np.fmax.reduce(gain, axis=1) / np.fmin.reduce(gain, axis=1)  # NaN-ignoring
    ok &= spread < prm.max_gain_ratio
    n_pal = len(patterns.PALETTE)
    key = ((idx[:, 0] * n_pal + idx[:, 1]) * n_pal + idx[:, 2]) * n_pal + idx[:, 3]
    got = np.full(len(ask), -1, dtype=int)
    lay = patterns.layout(prm.layout)
    got[ok] = patterns.code_table(lay)[key[ok]]
    uniq, counts = np.unique(got[got >= 0], return_counts=True)
    got[np.isin(got, uniq[counts > 1])] = -1
    if known is not None:  # an identity a given corner holds is claimed twice as well
        got[np.isin(got, np.delete(ids, ask))] = -1
    ids[ask] = got
    ids[ask] = _neighbour_consistent(p_all, ask, h, v, ids, tree, lay)
    return ids


@cache
def _codes(layout: patterns.Layout) -> np.ndarray:
    """``patterns.corner_codes`` of a layout, computed once."""
    return patterns.corner_codes(layout)


def _neighbour_consistent(p: np.ndarray, ask: np.ndarray, h: np.ndarray, v: np.ndarray,
                          ids: np.ndarray, tree: Tree,
                          layout: patterns.Layout = patterns.LAB) -> np.ndarray:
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
    grid, brc = patterns.grid_index(layout)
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
             prm: VisionParams = VisionParams()) -> np.ndarray:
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
    lay = patterns.layout(prm.layout)
    grid, brc = patterns.grid_index(lay)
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
    samples = _square_samples(rgb, p, h, v)
    ok &= np.all(np.isfinite(samples), axis=(1, 2))
    idx, res, gain = classify(np.nan_to_num(samples), prm)
    ok &= np.all(idx == _codes(lay)[ids], axis=1) & np.all(res < prm.colour_tol, axis=1)
    spread = np.fmax.reduce(gain, axis=1) / np.fmin.reduce(gain, axis=1)
    return ok & (spread < prm.max_gain_ratio)


def detect_identified(rgb: np.ndarray, prm: VisionParams = VisionParams()) -> dict[int, np.ndarray]:
    """Identified sub-pixel corners of one image: {corner id: (2,) OpenCV pixel position}."""
    pts = detect_corners(gray(rgb), prm)
    ids = identify(rgb, pts, prm)
    return {int(i): pts[j].astype(float) for j, i in enumerate(ids) if i >= 0}


class Tracker:
    """Identified corners followed from frame to frame: ``ids`` (M,), ``pts`` (M, 2) and ``flow``
    (M, 2), each one's displacement into the current frame (``lk_predict``).

    ``start`` detects and identifies; ``update`` tracks with pyramidal Lucas-Kanade
    (``cv2.calcOpticalFlowPyrLK``), re-refines each track to the saddle (no drift), drops tracks
    that no longer show their own code and whose forward-backward error exceeds ``fb_max_px``
    (``_follow``: the backward pass runs on those tracks only), or whose id is re-detected
    elsewhere, then
    adds re-detected, re-identified corners that are not tracked (re-detection every
    ``redetect_every`` frames, and at once on a frame whose tracking drops more than
    ``redetect_lost`` tracks or keeps more than ``redetect_unverified`` unverified ones; the
    frames between are tracked only).
    """

    def __init__(self, prm: VisionParams = VisionParams()):
        self.prm = prm
        self.ids = np.empty(0, dtype=int)
        self.pts = np.empty((0, 2), np.float32)
        self.flow = np.zeros((0, 2), np.float32)  # each track's displacement into this frame (px)
        self._gray: np.ndarray | None = None
        self._frame = 0
        self._since = 0  # frames since the last re-detection
        self.dropped_fb = 0
        self.dropped_id = 0
        self.added = 0

    def __len__(self) -> int:
        return len(self.ids)

    def positions(self) -> dict[int, np.ndarray]:
        """{corner id: (2,) OpenCV pixel position} of the current frame."""
        return {int(i): self.pts[j].astype(float) for j, i in enumerate(self.ids)}

    def start(self, rgb: np.ndarray) -> None:
        """Detect and identify the corners of the first frame."""
        g = gray(rgb)
        pts = detect_corners(g, self.prm)
        ids = identify(rgb, pts, self.prm)
        keep = ids >= 0
        self.ids, self.pts, self._gray = ids[keep], pts[keep], g
        self.flow = np.zeros_like(self.pts)

    def _check(self, rgb: np.ndarray, g: np.ndarray, ids: np.ndarray, pts: np.ndarray,
               flow: np.ndarray, ok: np.ndarray | None = None) -> None:
        """Re-detect; identify what is new and a rotating subset of the tracks; keep the rest.

        ``flow`` (M, 2): the tracks' displacements into this frame; ``ok`` (M,) bool: the tracks
        that ``verified`` already passed at these positions (None: verify them here).

        Tracked corners keep their identity. A detection farther than ``min_distance`` from every
        track is new: it is identified (``_fresh``: at whole pixels where it is far from
        every track, refined once identified), and enters under its id unless a track holds
        that id. Each frame a rotating subset of the tracks (id = frame mod ``check_every``), and
        any two tracks on one corner, are identified again at their own positions: a track that
        now sits on another identified corner has slipped (typically by one square) and is
        dropped; the corner it left re-enters as new once it is found.
        """
        prm = self.prm
        tree = Tree(pts) if len(pts) else None  # of the tracks, for every query on them below
        fresh, coarse = self._fresh(g, tree)
        dmin = np.full(len(fresh), np.inf)
        if len(pts) and len(fresh):
            dmin = tree.query(fresh, k=1)[0]
            far = dmin > _SAME_PX
            fresh, dmin, coarse = fresh[far], dmin[far], coarse[far]
        checked = ~(verified(rgb, ids, pts, prm) if ok is None else ok)
        if len(fresh) and len(pts):  # a detection 1-5 px from a track: it may have drifted
            checked |= np.isfinite(Tree(fresh).query(pts, k=1,
                                                        distance_upper_bound=prm.min_distance)[0])
        if prm.check_every > 0:
            checked |= (ids % prm.check_every) == (self._frame % prm.check_every)
        # Two tracks on one corner: one has slipped onto the other's. Both are checked, at one
        # point (the twin would be its own nearest neighbour).
        twin = np.arange(len(pts))
        if len(pts) > 1:
            for a, b in tree.pairs(_SAME_PX):
                twin[max(a, b)] = twin[min(a, b)]
        lead = twin == np.arange(len(pts))
        checked |= np.isin(np.arange(len(pts)), twin[~lead]) | ~lead
        known = np.concatenate((np.where(checked, -2, ids)[lead], np.full(len(fresh), -2)))
        allp = np.vstack((pts.reshape(-1, 2)[lead], fresh)).astype(np.float32)
        got = identify(rgb, allp, prm, known)
        n_lead = int(lead.sum())
        new_ids = got[n_lead:]
        again = np.full(len(ids), -1)
        again[lead] = got[:n_lead]
        again = again[twin]  # a twin takes the identity found at its lead's point
        keep = ~(checked & (again >= 0) & (again != ids))  # sits on another identified corner
        keep &= ~(checked & np.isin(ids, new_ids[new_ids >= 0]))  # its corner found elsewhere
        self.dropped_id += int((~keep).sum())
        new = np.flatnonzero(new_ids >= 0)
        late = new[coarse[new]]  # identified at whole pixels: refined now
        fresh[late] = refine(g, fresh[late], prm.subpix_half)
        if len(late) and len(pts):
            dmin[late] = tree.query(fresh[late], k=1)[0]
        if len(new) and keep.any() and not keep.all():  # away from every track that stays
            dmin[new] = Tree(pts[keep]).query(fresh[new], k=1)[0]
        elif not keep.any():
            dmin[:] = np.inf
        new = new[dmin[new] > prm.min_distance]
        self.added += len(new)
        self.ids = np.concatenate((ids[keep], new_ids[new]))
        self.pts = np.vstack((pts[keep].reshape(-1, 2), fresh[new])).astype(np.float32)
        # A track keeps its displacement; a new one starts at the median of those kept.
        moved = np.median(flow[keep], axis=0) if keep.any() else np.zeros(2)
        self.flow = np.vstack((flow[keep], np.broadcast_to(moved, (len(new), 2)))).astype(np.float32)

    def _fresh(self, g: np.ndarray, tree: Tree | None) -> tuple[np.ndarray, np.ndarray]:
        """Detections (N, 2) float32 that are not at a track already (``tree``: a KD-tree of the
        tracks, None without tracks), and which of them (N,) bool are still at whole pixels.

        A detection within ``min_distance`` + 1 px of a track is refined now (it may be that
        track's corner, or show that the track drifted). The others, mostly corners that
        ``identify`` rejects again every frame (the frames' corners, T-junctions), are identified
        at whole pixels (the square centres it samples are 10 px and more away) and only those it
        identifies are refined (``_check``)."""
        prm = self.prm
        raw = _detect_raw(g, prm)
        coarse = np.zeros(len(raw), dtype=bool)
        if tree is not None and len(raw):
            d = tree.query(raw, k=1)[0]
            raw, d = raw[d > _RAW_SAME_PX], d[d > _RAW_SAME_PX]  # not at a track already
            coarse = d > prm.min_distance + 1.0
        fresh = raw.copy()
        fresh[~coarse] = refine(g, raw[~coarse], prm.subpix_half)
        return fresh, coarse

    def _lk(self, g: np.ndarray, p0: np.ndarray, back: bool = False,
            guess: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
        """Pyramidal Lucas-Kanade of the points ``p0`` (N, 2) from the previous grey image into
        ``g`` (``back``: from ``g`` into the previous one, the forward-backward check), starting
        at ``guess`` (N, 2) where given: positions (N, 2) and found (N,) bool.

        The forward pass stops at ``lk_iterations`` per level or a step under ``lk_eps_px``;
        each track is re-refined to its saddle after it. Fewer iterations are cheaper on a
        call alone (10 at 0.05 px: 3.2 ms on 550 tracks, against 4.8 ms at the default 30 at
        0.01 px), but a whole lab drive's tracking was no faster with them once the pass starts at
        the predicted positions (``lk_predict``), and the lab grid's median e23 and e32 errors
        were 3% larger. (The rendered u-turn route that lost a key with 10 lost it at a corner
        whose pair had too little parallax, for any change of the tracks: the no-parallax floor,
        ``vision.no_parallax_px``.) The backward pass keeps ``_FB_CRIT``."""
        prm = self.prm
        a, b = (g, self._gray) if back else (self._gray, g)
        crit = _FB_CRIT if back else (cv2.TERM_CRITERIA_EPS + cv2.TERM_CRITERIA_COUNT,
                                      prm.lk_iterations, prm.lk_eps_px)
        start = None if guess is None else np.array(guess, dtype=np.float32).reshape(-1, 1, 2)
        p, st, _ = cv2.calcOpticalFlowPyrLK(
            a, b, np.ascontiguousarray(p0, dtype=np.float32).reshape(-1, 1, 2), start,
            winSize=(prm.lk_window_px, prm.lk_window_px), maxLevel=prm.lk_levels, criteria=crit,
            flags=0 if guess is None else cv2.OPTFLOW_USE_INITIAL_FLOW)
        return p.reshape(-1, 2), st.ravel() == 1

    def _follow(self, rgb: np.ndarray,
                g: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """The tracks in the new frame: (ids, sub-pixel positions, verified, displacements), the
        lost ones dropped.

        Forward Lucas-Kanade, then re-refinement to the saddle. A track that still shows its own
        code there (``verified``) is kept as it is; only the others get the backward pass and are
        dropped where the forward-backward error exceeds ``fb_max_px``. A track lost by either
        pass or outside the image is dropped."""
        prm = self.prm
        p0 = self.pts.reshape(-1, 2)
        p1, good = self._lk(g, p0, guess=p0 + self.flow if prm.lk_predict else None)
        hgt, wid = g.shape
        good &= (p1[:, 0] >= 0) & (p1[:, 0] <= wid - 1) & (p1[:, 1] >= 0) & (p1[:, 1] <= hgt - 1)
        ids, p0 = self.ids[good], p0[good]
        pts = refine(g, p1[good], prm.subpix_half, _TRACK_SUBPIX_CRIT)
        ok = verified(rgb, ids, pts, prm)
        doubt = np.flatnonzero(~ok)
        if len(doubt):
            pb, back = self._lk(g, p1[good][doubt], back=True)
            back &= np.linalg.norm(pb - p0[doubt], axis=1) <= prm.fb_max_px
            keep = np.ones(len(ids), dtype=bool)
            keep[doubt] = back
            ids, pts, ok, p0 = ids[keep], pts[keep], ok[keep], p0[keep]
        self.dropped_fb += len(self.ids) - len(ids)
        return ids, pts, ok, pts - p0

    def update(self, rgb: np.ndarray) -> None:
        """Follow the tracked corners into the new frame ``rgb`` and re-find lost ones."""
        prm = self.prm
        g = gray(rgb)
        ids, pts, flow = self.ids, self.pts, self.flow
        ok = None
        if len(ids) and self._gray is not None:
            ids, pts, ok, flow = self._follow(rgb, g)
        self._frame += 1
        self._since += 1
        lost = len(self.ids) - len(ids) > prm.redetect_lost or (
            ok is not None and len(ok) - int(ok.sum()) > prm.redetect_unverified)
        if self._since < prm.redetect_every and not lost:  # tracking only this frame
            self.ids, self.pts, self.flow, self._gray = ids, pts.astype(np.float32), flow, g
            return
        self._since = 0
        self._check(rgb, g, ids, pts, flow, ok)
        self._gray = g

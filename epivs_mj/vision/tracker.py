"""The Lucas-Kanade tracker of the rendered sensing (``Tracker``): identified corners followed from
frame to frame, id -> position. OpenCV lives here (and in ``detection``, ``fundamental``).

Pyramidal Lucas-Kanade with a forward-backward check, sub-pixel re-refinement, and re-detection /
re-identification of lost corners (every ``redetect_every`` frames, and on any frame that loses
tracks); the corners come from ``detection`` and their identities from ``identification``. The
forward pass starts each track at its position plus its displacement into the last frame
(``lk_predict``): in a turn the checkerboards' squares repeat every 10-20 px, and a pass that
starts 25 px short may settle one square off. OpenCV pixel coordinates (see ``detection``).
"""

from __future__ import annotations

import cv2
import numpy as np

from epivs_mj.vision.detection import detect_corners, detect_raw, gray, refine
from epivs_mj.vision.identification import identify, verified
from epivs_mj.vision.neighbours import Tree
from epivs_mj.vision.params import DEFAULT_PARAMS, VisionParams

#: A tracked corner and a fresh detection of the same id farther apart than this are different
#: image points (px): the track slipped.
_SAME_PX = 1.0

#: A whole-pixel detection this near a track is that track's corner (no refinement needed).
_RAW_SAME_PX = 1.5

#: Lucas-Kanade of the forward-backward check, which compares two passes: tighter than the forward
#: pass (whose tracks are re-refined to the saddle after it).
_FB_CRIT = (cv2.TERM_CRITERIA_EPS + cv2.TERM_CRITERIA_COUNT, 30, 0.01)

#: The same for tracks, which Lucas-Kanade puts within a few hundredths of a pixel of the saddle:
#: a step under 0.1 px ends it (mostly after one iteration; the positions move by 1e-3 px median,
#: 4e-3 px p99, against 0.1 px median error).
_TRACK_SUBPIX_CRIT = (cv2.TERM_CRITERIA_EPS + cv2.TERM_CRITERIA_MAX_ITER, 40, 1e-2)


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

    def __init__(self, prm: VisionParams = DEFAULT_PARAMS):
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
        raw = detect_raw(g, prm)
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

"""The generic tracker (``GenericTracker``): ORB, AKAZE or SIFT features (``keypoints``) followed
from frame to frame with pyramidal Lucas-Kanade, their identities taken from the target image I3 by
descriptor matching. The counterpart of ``tracker.Tracker`` for scenes without the colour codes: it
sees texture only, and has the same interface (``start``, ``update``, ``ids``, ``pts``, ``len``).

Identities: I3's features are ids 0..M-1 (``take_target``). A feature matched to I3 (ratio test,
then the inliers of a MAGSAC++ F between the image and I3) holds that I3 id, each I3 id one track at
most; any other feature gets a fresh id from ``FRESH`` on, so that the I1-I2 pairs still have it.
Checks: a forward-backward Lucas-Kanade pass (``fb_max_px``); at each re-detection (every
``redetect_every`` frames, and at once when a frame loses many tracks) a MAGSAC++ F between all the
tracks that hold I3 ids and the new matches, whose outliers are dropped; and halfway between
re-detections the holders are described again where they are and dropped when a descriptor is
farther than ``identity_max`` from the I3 feature's it claims (``_check_identity``).
No randomness: OpenCV's generator is seeded before each MAGSAC call (same images, same ids).

The I1-I2 pairs (``tracks12``, ``first12``; ``GenericParams.relink12``): each track holds the index
of an I1 feature (``ids1``), taken anew at each re-detection from the descriptors, as the I3 ids
are: the detections are matched to I1's features (ratio test, then a MAGSAC++ F), and a track whose
re-detection matched one holds it (one that did not holds none). Between re-detections
Lucas-Kanade carries them. A track followed since I1 drifts on the surface as its blob's scale
changes (snapped to re-detections, or not), and the I1-I2 epipoles of such tracks were 2-4 px off
at the target, in a cycle of the re-detections; pairs of two detections matched by descriptor, as
I2-I3's are, are not.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import cv2
import numpy as np

from epivs_mj.vision import keypoints as kp
from epivs_mj.vision.detection import gray
from epivs_mj.vision.keypoints import FeatureParams, Features
from epivs_mj.vision.neighbours import Tree
from epivs_mj.vision.params import DEFAULT_PARAMS, VisionParams

#: The first id of a feature that I3 does not hold (I3's are 0..M-1).
FRESH = 1_000_000

#: Lucas-Kanade of the backward pass of the forward-backward check.
_FB_CRIT = (cv2.TERM_CRITERIA_EPS + cv2.TERM_CRITERIA_COUNT, 30, 0.01)


@dataclass(frozen=True)
class GenericParams:
    """Settings of the generic tracker beyond Lucas-Kanade's (``VisionParams``)."""

    magsac_px: float = 1.0  # MAGSAC++ threshold (px) of the F that keeps identities
    confidence: float = 0.999
    min_distance_px: float = 6.0  # no two tracks nearer than this (new detections are thinned)
    same_px: float = 1.5  # a detection this near a track is that track's (its keypoint renewed)
    max_tracks: int = 1000  # most tracks; those holding an I3 id come first
    min_window_px: int = 21  # Lucas-Kanade window at least this (blob centres need more than 11)
    min_levels: int = 4  # and pyramid levels (3 slip by a period of the checkerboards in turns)
    lost_fraction: float = 0.1  # a frame that drops more than this fraction of tracks re-detects
    seed: int = 0  # of cv2.setRNGSeed before each MAGSAC call
    relink12: bool = True  # I1-I2 pairs by descriptor matches to I1 at each re-detection (else ids)


def opponent(fp: FeatureParams, on: bool) -> FeatureParams:
    """``fp`` described on the opponent colour channels too (``on``): its identity distance
    scaled by sqrt(3) for SIFT's L2 over three joined descriptors, by 3 for Hamming bits."""
    if not on:
        return fp
    scale = 3.0 if fp.binary else 3.0 ** 0.5
    return replace(fp, opponent=True, identity_max=fp.identity_max * scale)


def _grey(img: np.ndarray) -> np.ndarray:
    return img if img.ndim == 2 else gray(img)


class GenericTracker:
    """Generic features of one detector kind ("orb" | "akaze" | "sift"), tracked with identities
    from the target image: ``ids`` (N,) int, ``pts`` (N, 2) float32 OpenCV px, ``len``.

    Counters: ``n_matched_target`` (tracks holding an I3 id), ``inlier_ratio`` (of the last
    MAGSAC F between the tracks and I3), ``dropped_fb``, ``dropped_f``, ``dropped_id``, ``added``.
    """

    def __init__(self, kind: str = "sift", params: VisionParams = DEFAULT_PARAMS,
                 features: FeatureParams | None = None, settings: GenericParams = GenericParams()):
        self.prm = params
        self.fp = features or opponent(kp.defaults(kind), params.descriptors == "opponent")
        if self.fp.kind != kind:
            raise ValueError(f"features are for {self.fp.kind!r}, the tracker for {kind!r}")
        self.cfg = settings
        self.target = Features.empty(self.fp)
        self.ids = np.empty(0, dtype=int)
        self.pts = np.empty((0, 2), np.float32)
        self.flow = np.zeros((0, 2), np.float32)
        self._kps: list = []  # each track's keypoint (size, angle, octave) for describe_at
        self.first = Features.empty(self.fp)  # I1's features (``start``, ``retarget``)
        self.ids1 = np.empty(0, dtype=int)  # each track's I1 feature (index in ``first``; -1 none)
        self._start_ids, self._start_pts = self.ids1, np.empty((0, 2), np.float32)  # I1's tracks
        self._gray: np.ndarray | None = None
        self._img: np.ndarray | None = None  # the frame as given (RGB: its colour for descriptors)
        self._next = FRESH
        self._frame = 0
        self._since = 0
        self.inlier_ratio = float("nan")
        self.dropped_fb = self.dropped_f = self.dropped_id = self.added = 0

    def __len__(self) -> int:
        return len(self.ids)

    @property
    def target_ids(self) -> np.ndarray:
        return np.arange(len(self.target))

    @property
    def target_pts(self) -> np.ndarray:
        return self.target.pts

    @property
    def n_matched_target(self) -> int:
        return int((self.ids < FRESH).sum())

    def first12(self) -> tuple[np.ndarray, np.ndarray]:
        """(keys, positions) of I1's features for the I1-I2 pairs: with ``relink12`` every I1
        feature by its index, else the tracks as they started (their ids)."""
        if not self.cfg.relink12:
            return self._start_ids, self._start_pts
        return np.arange(len(self.first)), self.first.pts

    def tracks12(self) -> tuple[np.ndarray, np.ndarray]:
        """(keys, positions) of the current image for its pairs with ``first12``."""
        if not self.cfg.relink12:
            return self.ids, self.pts
        has = self.ids1 >= 0
        return self.ids1[has], self.pts[has]

    def _link1(self, feats: Features) -> np.ndarray:
        """(N,) the I1 feature of each of ``feats`` (index in ``first``; -1 none): ratio-test
        matches, then the inliers of a MAGSAC++ F between them."""
        out = np.full(len(feats), -1)
        if not self.cfg.relink12 or not len(feats) or len(self.first) < 2:
            return out
        ia, ib, _ = kp.match(feats.desc, self.first.desc, self.fp)
        inl = self._inliers(feats.pts[ia], self.first.pts[ib])
        if inl is not None:
            out[ia[inl]] = ib[inl]
        return out

    def positions(self) -> dict[int, np.ndarray]:
        """{id: (2,) OpenCV pixel position} of the current frame."""
        return {int(i): self.pts[j].astype(float) for j, i in enumerate(self.ids)}

    def take_target(self, img: np.ndarray) -> int:
        """Detect and describe the target image I3; its features become ids 0..M-1. Returns M."""
        self.target = kp.detect(img, self.fp)
        return len(self.target)

    def _fresh(self, n: int) -> np.ndarray:
        out = np.arange(self._next, self._next + n)
        self._next += n
        return out

    def _inliers(self, pa: np.ndarray, pb: np.ndarray) -> np.ndarray | None:
        """(N,) bool: the inliers of a MAGSAC++ F of the pairs; None under 8 pairs or without F."""
        if len(pa) < 8:
            return None
        cv2.setRNGSeed(self.cfg.seed)
        try:
            F, mask = cv2.findFundamentalMat(np.ascontiguousarray(pa, np.float64),
                                             np.ascontiguousarray(pb, np.float64), cv2.USAC_MAGSAC,
                                             self.cfg.magsac_px, self.cfg.confidence)
        except cv2.error:  # USAC asserts on some degenerate samples
            return None
        if F is None or mask is None or F.shape != (3, 3):
            return None
        return mask.ravel().astype(bool)

    def _identify(self, feats: Features, held: np.ndarray | None = None,
                  held_pts: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
        """I3 ids (N,) of ``feats`` (-1: none) and which of the tracks ``held`` (I3 ids at
        ``held_pts``) the joint MAGSAC F keeps (K,) bool. I3 ids already held are not given again."""
        held = np.empty(0, dtype=int) if held is None else held
        held_pts = np.empty((0, 2)) if held_pts is None else held_pts
        ids = np.full(len(feats), -1)
        ia, ib, _ = kp.match(feats.desc, self.target.desc, self.fp)
        free = ~np.isin(ib, held)
        ia, ib = ia[free], ib[free]
        pa = np.vstack((held_pts.reshape(-1, 2), feats.pts[ia]))
        pb = np.vstack((self.target.pts[held].reshape(-1, 2), self.target.pts[ib]))
        inl = self._inliers(pa, pb)
        k = len(held)
        if inl is None:  # no F: no new identity, no verdict on the held ones
            return ids, np.ones(k, dtype=bool)
        self.inlier_ratio = float(inl.mean())
        ids[ia[inl[k:]]] = ib[inl[k:]]
        return ids, inl[:k]

    def _set(self, ids: np.ndarray, pts: np.ndarray, kps: list, flow: np.ndarray | None = None,
             ids1: np.ndarray | None = None) -> None:
        self.ids = np.asarray(ids, dtype=int)
        self.pts = np.asarray(pts, np.float32).reshape(-1, 2)
        self._kps = list(kps)
        self.flow = np.zeros_like(self.pts) if flow is None else np.asarray(flow, np.float32)
        self.ids1 = np.full(len(self.ids), -1) if ids1 is None else np.asarray(ids1, dtype=int)

    def start(self, img: np.ndarray) -> None:
        """Detect and describe I1, identify its features against I3; the tracks start on all."""
        g = _grey(img)
        f = kp.detect(img, self.fp)
        ids, _ = self._identify(f)
        order = np.argsort(ids < 0, kind="stable")  # the I3 holders first, else detector order
        sel = order[kp.thinned(f.pts[order], np.empty((0, 2)), self.cfg.min_distance_px,
                            self.cfg.max_tracks, g.shape)]
        first = f
        f, ids = f.take(sel), ids[sel]
        ids[ids < 0] = self._fresh(int((ids < 0).sum()))
        self._set(ids, f.pts, list(f.kps), ids1=sel)
        self.first, self._start_ids, self._start_pts = first, self.ids.copy(), self.pts.copy()
        self._gray, self._img, self._frame, self._since = g, img, 0, 0

    def retarget(self, img: np.ndarray) -> int:
        """A new target image I3: detect and describe it, and identify the current tracks (described
        where they are now) against it; their ids change (I3 ids or fresh ones). Returns M."""
        n = self.take_target(img)
        if len(self.ids) and self._gray is not None:
            desc, ok = kp.describe_at(self._img, tuple(self._kps), self.pts, self.fp)
            f = Features(self.pts.astype(np.float64), desc, tuple(self._kps))
            ids = np.full(len(f), -1)
            got, _ = self._identify(f.take(ok))
            ids[np.flatnonzero(ok)] = got
            ids[ids < 0] = self._fresh(int((ids < 0).sum()))
            self.ids = ids
            self._first_is(f, ok)
        return n

    def _first_is(self, f: Features, ok: np.ndarray) -> None:
        """I1 is the current image: its features the tracks ``ok`` of ``f`` (the tracks described)."""
        self.first = f.take(ok)
        self.ids1 = np.full(len(self.ids), -1)
        self.ids1[np.flatnonzero(ok)] = np.arange(int(np.count_nonzero(ok)))
        self._start_ids, self._start_pts = self.ids.copy(), self.pts.copy()

    def _lk(self, a: np.ndarray, b: np.ndarray, p0: np.ndarray, guess: np.ndarray | None,
            crit: tuple) -> tuple[np.ndarray, np.ndarray]:
        prm = self.prm
        win = max(prm.lk_window_px, self.cfg.min_window_px)
        start = None if guess is None else np.ascontiguousarray(guess, np.float32).reshape(-1, 1, 2)
        p, st, _ = cv2.calcOpticalFlowPyrLK(
            a, b, np.ascontiguousarray(p0, np.float32).reshape(-1, 1, 2), start,
            winSize=(win, win), maxLevel=max(prm.lk_levels, self.cfg.min_levels), criteria=crit,
            flags=0 if guess is None else cv2.OPTFLOW_USE_INITIAL_FLOW)
        return p.reshape(-1, 2), st.ravel() == 1

    def _follow(self, g: np.ndarray) -> np.ndarray:
        """Forward and backward Lucas-Kanade into ``g``: the tracks kept (N,) bool, ``pts`` and
        ``flow`` moved."""
        prm = self.prm
        p0 = self.pts
        crit = (cv2.TERM_CRITERIA_EPS + cv2.TERM_CRITERIA_COUNT, prm.lk_iterations, prm.lk_eps_px)
        p1, good = self._lk(self._gray, g, p0, p0 + self.flow if prm.lk_predict else None, crit)
        pb, back = self._lk(g, self._gray, p1, None, _FB_CRIT)
        h, w = g.shape
        good &= back & (np.linalg.norm(pb - p0, axis=1) <= prm.fb_max_px)
        good &= (p1[:, 0] >= 0) & (p1[:, 0] <= w - 1) & (p1[:, 1] >= 0) & (p1[:, 1] <= h - 1)
        self.flow, self.pts = p1 - p0, p1
        return good

    def _keep(self, keep: np.ndarray) -> None:
        self.ids, self.pts, self.flow = self.ids[keep], self.pts[keep], self.flow[keep]
        self.ids1 = self.ids1[keep]
        self._kps = [k for k, y in zip(self._kps, keep, strict=True) if y]

    def _check_identity(self, img: np.ndarray) -> None:
        """Describe the I3 holders where they are and drop those whose descriptor is farther than
        ``identity_max`` from their I3 feature's: every ``redetect_every`` frames, halfway
        between re-detections (one ``compute`` builds SIFT's or AKAZE's whole scale space, 40-60 ms
        whatever the points: all at once cost a third of a rotating third each frame)."""
        every = max(1, self.prm.redetect_every)
        if every > 1 and self._since != every // 2:
            return
        sel = np.flatnonzero(self.ids < FRESH)
        if not len(sel) or not len(self.target):
            return
        desc, ok = kp.describe_at(img, tuple(self._kps[i] for i in sel), self.pts[sel], self.fp)
        d = kp.distances(desc, self.target.desc[self.ids[sel]], self.fp.binary)
        bad = sel[ok & (d > self.fp.identity_max)]
        keep = np.ones(len(self.ids), dtype=bool)
        keep[bad] = False
        self.dropped_id += len(bad)
        self._keep(keep)

    def _redetect(self, img: np.ndarray) -> None:
        """Detect anew: renew the keypoints of the tracks that a detection sits on, check the I3
        holders with a joint MAGSAC F (outliers dropped), and add the detections where no track is
        (their I3 id, where they match one that no track holds, or a fresh id)."""
        cfg = self.cfg
        f = kp.detect(img, self.fp)
        link = self._link1(f)
        far = np.ones(len(f), dtype=bool)
        if len(self.ids) and len(f):
            d, j = Tree(self.pts).query(f.pts, k=1)
            relinked = np.zeros(len(self.ids), dtype=bool)
            for i in np.flatnonzero(d <= cfg.same_px):  # its detection: no drift kept
                self._kps[j[i]] = f.kps[i]
                if self.fp.snap:
                    self.pts[j[i]] = f.pts[i]
                if cfg.relink12 and not relinked[j[i]]:
                    self.ids1[j[i]], relinked[j[i]] = link[i], True
            if cfg.relink12:  # an I1 feature a re-detection took is no other track's
                taken = np.isin(self.ids1, self.ids1[relinked & (self.ids1 >= 0)]) & ~relinked
                self.ids1[taken] = -1
            far = d > cfg.min_distance_px
        new, new1 = f.take(far), link[far]
        new1[np.isin(new1, self.ids1[self.ids1 >= 0])] = -1
        held = np.flatnonzero(self.ids < FRESH)
        ids, keep_held = self._identify(new, self.ids[held], self.pts[held])
        keep = np.ones(len(self.ids), dtype=bool)
        keep[held[~keep_held]] = False
        self.dropped_f += int((~keep_held).sum())
        self._keep(keep)
        order = np.argsort(ids < 0, kind="stable")  # new I3 holders first
        room = max(int((ids >= 0).sum()), cfg.max_tracks - len(self.ids))  # holders always enter
        sel = order[kp.thinned(new.pts[order], self.pts, cfg.min_distance_px, room, img.shape[:2])]
        new, ids, new1 = new.take(sel), ids[sel], new1[sel]
        ids[ids < 0] = self._fresh(int((ids < 0).sum()))
        moved = np.median(self.flow, axis=0) if len(self.flow) else np.zeros(2)
        self.added += len(new)
        self._set(np.concatenate((self.ids, ids)), np.vstack((self.pts, new.pts)),
                  self._kps + list(new.kps),
                  np.vstack((self.flow, np.broadcast_to(moved, (len(new), 2)))),
                  np.concatenate((self.ids1, new1)))

    def update(self, img: np.ndarray) -> None:
        """Follow the tracks into the new frame, check identities, re-detect when due."""
        g = _grey(img)
        n0 = len(self.ids)
        if n0 and self._gray is not None:
            good = self._follow(g)
            self.dropped_fb += int((~good).sum())
            self._keep(good)
        self._frame += 1
        self._since += 1
        self._check_identity(img)
        lost = n0 - len(self.ids) > self.cfg.lost_fraction * max(n0, 1)
        if self._since >= self.prm.redetect_every or lost or self._gray is None:
            self._since = 0
            self._redetect(img)
        self._gray, self._img = g, img

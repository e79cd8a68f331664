"""Generic image features: ORB, AKAZE and SIFT keypoints with their descriptors (OpenCV only), and
descriptor matching (Lowe's ratio test, optional cross-check). They see texture only, never the
colour codes of ``identification``; ``generic.GenericTracker`` follows them from frame to frame.

* ``detect_orb``, ``detect_akaze``, ``detect_sift`` (``detect`` picks one by ``FeatureParams.kind``):
  the ``Features`` of a grey image, positions in OpenCV pixel coordinates (see ``detection``);
* ``describe_at``: descriptors of keypoints moved to new positions (a track's identity check);
* ``match``: indices of the ratio-test matches, each feature of either side in one match at most;
* ``distances``: row-wise descriptor distances (Hamming for binary descriptors, L2 for SIFT);
* ``thinned``: points kept at a least distance from each other and from others.

AKAZE is in OpenCV 4's main module, in OpenCV 5's contrib one (``cv2.xfeatures2d``, the
opencv-contrib-python-headless wheel); without either, ``detect_akaze`` raises
``FeatureUnavailable``. The defaults (``defaults``) were measured on the lab scene's renders
(640x480): see ``DEFAULTS``.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from functools import lru_cache
from typing import NamedTuple

import cv2
import numpy as np

from epivs_mj.vision.detection import gray

KINDS = ("orb", "akaze", "sift")


class FeatureUnavailable(RuntimeError):
    """The OpenCV build has no implementation of the detector asked for."""


@dataclass(frozen=True)
class FeatureParams:
    """Settings of one detector kind, of the descriptor matching and of the identity check."""

    kind: str = "sift"
    max_features: int = 0  # most features kept per image (0: all; ORB needs a number)
    threshold: float = 0.04  # SIFT contrast threshold, AKAZE response threshold, ORB FAST threshold
    upright: bool = False  # describe at angle 0 (the onboard camera does not roll)
    orb_patch_px: int = 31  # ORB's patch (and border) size at the finest level
    orb_levels: int = 8
    orb_scale: float = 1.2
    orb_first_level: int = 0  # ORB's pyramid level of the image itself (those above: upscaled)
    subpix_half: int = 0  # cornerSubPix half window on the keypoints (0: the detector's positions)
    ratio: float = 0.8  # Lowe's ratio test: best / second-best descriptor distance below this
    cross_check: bool = False  # keep only mutual best matches
    identity_max: float = 280.0  # a descriptor this far from its I3 feature's is another feature
    snap: bool = True  # a track moves onto its re-detection (detector more precise than LK drift)
    opponent: bool = False  # described on the luma and two opponent colour channels, joined

    @property
    def width(self) -> int:
        """Descriptor length: bytes (binary) or floats (SIFT)."""
        one = 128 if self.kind == "sift" else 32 if self.kind == "orb" else 61
        return one * (3 if self.opponent else 1)

    @property
    def binary(self) -> bool:
        """Binary descriptors (ORB, AKAZE's MLDB): Hamming distances; else (SIFT) L2."""
        return self.kind != "sift"


class Features(NamedTuple):
    """One image's features: positions (N, 2) float64, descriptors (N, D) (uint8 binary or float32)
    and the keypoints (size, angle, octave) that ``describe_at`` describes again elsewhere."""

    pts: np.ndarray
    desc: np.ndarray
    kps: tuple

    def __len__(self) -> int:
        return len(self.pts)

    def take(self, idx: np.ndarray) -> Features:
        """The features at the indices (or bool mask) ``idx``."""
        idx = np.flatnonzero(idx) if np.asarray(idx).dtype == bool else np.asarray(idx, dtype=int)
        return Features(self.pts[idx], self.desc[idx], tuple(self.kps[i] for i in idx))

    @staticmethod
    def empty(prm: FeatureParams) -> Features:
        dtype = np.float32 if prm.kind == "sift" else np.uint8
        return Features(np.empty((0, 2)), np.empty((0, prm.width), dtype), ())


def _akaze_module():
    """The module that holds AKAZE in this OpenCV build (main or contrib), or None."""
    if hasattr(cv2, "AKAZE_create"):
        return cv2
    x = getattr(cv2, "xfeatures2d", None)
    return x if x is not None and hasattr(x, "AKAZE_create") else None


def available(kind: str) -> bool:
    """Whether this OpenCV build has the detector ``kind``."""
    return kind in ("orb", "sift") or (kind == "akaze" and _akaze_module() is not None)


@lru_cache(maxsize=16)
def _detector(prm: FeatureParams):
    """The OpenCV detector-descriptor of ``prm`` (made once per settings)."""
    if prm.kind == "orb":
        return cv2.ORB_create(nfeatures=prm.max_features or 5000, scaleFactor=prm.orb_scale,
                              nlevels=prm.orb_levels, edgeThreshold=prm.orb_patch_px,
                              firstLevel=prm.orb_first_level,
                              patchSize=prm.orb_patch_px, fastThreshold=int(prm.threshold))
    if prm.kind == "sift":
        return cv2.SIFT_create(nfeatures=prm.max_features, contrastThreshold=prm.threshold)
    if prm.kind == "akaze":
        m = _akaze_module()
        if m is None:
            raise FeatureUnavailable(
                f"AKAZE is not in OpenCV {cv2.__version__} as installed: OpenCV 5 keeps it in the contrib "
                "modules (opencv-contrib-python-headless), OpenCV 4 in its main module")
        kind = m.AKAZE_DESCRIPTOR_MLDB_UPRIGHT if prm.upright else m.AKAZE_DESCRIPTOR_MLDB
        return m.AKAZE_create(descriptor_type=kind, threshold=prm.threshold)
    raise ValueError(f"unknown detector kind {prm.kind!r}: one of {', '.join(KINDS)}")


def _channels(img: np.ndarray, opponent: bool) -> list[np.ndarray]:
    """The uint8 images that features are described on: the luma, and where ``opponent`` (and
    ``img`` is RGB) the opponent channels (R - G) / 2 and (R + G - 2B) / 4, offset to mid-grey."""
    g = img if img.ndim == 2 else gray(img)
    if not opponent or img.ndim == 2:
        return [g]
    r, gr, b = (img[..., i].astype(np.int16) for i in range(3))
    o1 = np.clip((r - gr) // 2 + 128, 0, 255).astype(np.uint8)
    o2 = np.clip((r + gr - 2 * b) // 4 + 128, 0, 255).astype(np.uint8)
    return [g, o1, o2]


def _describe(det, chans: list[np.ndarray], kps) -> tuple[tuple, np.ndarray | None]:
    """Keypoints kept and their descriptors on each channel, joined (the luma's drops the border
    ones; the others describe exactly those)."""
    kps, desc = det.compute(chans[0], kps)
    if desc is None or len(chans) == 1 or not len(kps):
        return kps, desc
    more = [det.compute(c, kps)[1] for c in chans[1:]]
    return kps, np.hstack([desc, *more])


def _features(img: np.ndarray, prm: FeatureParams, mask: np.ndarray | None) -> Features:
    """Detect (on the luma), make upright where asked, describe, and refine (``subpix_half``)."""
    det = _detector(prm)
    chans = _channels(img, prm.opponent)
    g = chans[0]
    kps = det.detect(g, mask)
    if prm.max_features and len(kps) > prm.max_features:  # the strongest, ties by position
        kps = sorted(kps, key=lambda k: (-k.response, k.pt[1], k.pt[0]))[:prm.max_features]
    if prm.upright and prm.kind != "akaze":  # AKAZE's upright descriptor ignores the angle
        for k in kps:
            k.angle = 0.0
    kps, desc = _describe(det, chans, kps) if len(kps) else ((), None)
    if desc is None or not len(kps):
        return Features.empty(prm)
    pts = np.array([k.pt for k in kps], dtype=np.float64).reshape(-1, 2)
    if prm.subpix_half > 0:
        h = prm.subpix_half
        crit = (cv2.TERM_CRITERIA_EPS + cv2.TERM_CRITERIA_MAX_ITER, 40, 1e-3)
        pts = cv2.cornerSubPix(g, pts.astype(np.float32).reshape(-1, 1, 2), (h, h), (-1, -1),
                               crit).reshape(-1, 2).astype(np.float64)
    return Features(pts, desc, tuple(kps))


def detect_orb(g: np.ndarray, prm: FeatureParams) -> Features:
    """ORB (oriented FAST, rotated BRIEF: 256-bit) features of a uint8 grey image."""
    return _features(g, replace(prm, kind="orb"), None)


def detect_akaze(g: np.ndarray, prm: FeatureParams) -> Features:
    """AKAZE (non-linear scale space, MLDB: 486-bit) features of a uint8 grey image."""
    return _features(g, replace(prm, kind="akaze"), None)


def detect_sift(g: np.ndarray, prm: FeatureParams) -> Features:
    """SIFT (difference of Gaussians, 128 floats) features of a uint8 grey image."""
    return _features(g, replace(prm, kind="sift"), None)


def detect(g: np.ndarray, prm: FeatureParams, mask: np.ndarray | None = None) -> Features:
    """The features of ``prm.kind`` of a uint8 grey (or RGB: its luma, and its colour where
    ``prm.opponent``) image, where ``mask`` (uint8, H x W) is not 0."""
    if prm.kind not in KINDS:
        raise ValueError(f"unknown detector kind {prm.kind!r}: one of {', '.join(KINDS)}")
    return _features(g, prm, mask)


def describe_at(g: np.ndarray, kps: tuple, pts: np.ndarray,
                prm: FeatureParams) -> tuple[np.ndarray, np.ndarray]:
    """Descriptors (N, D) of the keypoints ``kps`` (their size, angle and octave) moved to ``pts``
    (N, 2), and which of them (N,) bool the detector could describe there (not at the border).
    ``g`` is grey, or RGB (its luma, and its colour where ``prm.opponent``)."""
    n = len(pts)
    out = np.zeros((n, prm.width), Features.empty(prm).desc.dtype)
    if n == 0:
        return out, np.zeros(0, dtype=bool)
    moved = [cv2.KeyPoint(float(p[0]), float(p[1]), k.size, k.angle, k.response, k.octave, k.class_id)
             for k, p in zip(kps, pts, strict=True)]
    got, desc = _describe(_detector(prm), _channels(g, prm.opponent), moved)
    ok = np.zeros(n, dtype=bool)
    if desc is None or not len(got):
        return out, ok
    where = {(float(p[0]), float(p[1])): i for i, p in enumerate(k.pt for k in moved)}
    for j, k in enumerate(got):  # the detector drops some (border): map back by position
        i = where.get((k.pt[0], k.pt[1]))
        if i is not None:
            out[i], ok[i] = desc[j], True
    return out, ok


def distances(da: np.ndarray, db: np.ndarray, binary: bool) -> np.ndarray:
    """Row-wise descriptor distances (N,): Hamming bits for binary descriptors, L2 otherwise."""
    if binary:
        return np.unpackbits(np.bitwise_xor(da, db), axis=1).sum(axis=1).astype(float)
    return np.linalg.norm(da.astype(np.float64) - db.astype(np.float64), axis=1)


def match(da: np.ndarray, db: np.ndarray, prm: FeatureParams) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Matches of descriptors ``da`` to ``db`` that pass the ratio test (``prm.ratio``), and the
    cross-check where asked: (ia, ib, distance), by ascending distance; each index once at most
    (the nearer match of a contested ``db`` feature wins)."""
    empty = (np.empty(0, dtype=int), np.empty(0, dtype=int), np.empty(0))
    if len(da) == 0 or len(db) < 2:
        return empty
    bf = cv2.BFMatcher(cv2.NORM_HAMMING if prm.binary else cv2.NORM_L2)
    knn = bf.knnMatch(da, db, k=2)
    got = [(m[0].queryIdx, m[0].trainIdx, m[0].distance) for m in knn
           if len(m) == 2 and m[0].distance < prm.ratio * m[1].distance]
    if prm.cross_check and got:
        back = {m.queryIdx: m.trainIdx for m in bf.match(db, da)}
        got = [g for g in got if back.get(g[1]) == g[0]]
    if not got:
        return empty
    a, b, d = (np.array(v) for v in zip(*got, strict=True))
    order = np.lexsort((a, d))  # by distance, ties by index: deterministic
    a, b, d = a[order], b[order], d[order]
    _, first = np.unique(b, return_index=True)
    keep = np.sort(first)
    return a[keep].astype(int), b[keep].astype(int), d[keep].astype(float)


def thinned(pts: np.ndarray, taken: np.ndarray, r: float, most: int, shape: tuple[int, int]) -> np.ndarray:
    """Indices of ``pts`` (N, 2), in their order, each farther than ``r`` from ``taken`` (K, 2)
    and from those before it that were kept; ``most`` at most."""
    free = np.full(shape, 255, np.uint8)
    rad = max(1, int(np.ceil(r)))
    for p in taken:
        cv2.circle(free, (int(round(p[0])), int(round(p[1]))), rad, 0, -1)
    h, w = shape
    keep: list[int] = []
    for i, p in enumerate(pts):
        if len(keep) >= most:
            break
        x, y = int(round(p[0])), int(round(p[1]))
        if 0 <= x < w and 0 <= y < h and free[y, x]:
            keep.append(i)
            cv2.circle(free, (x, y), rad, 0, -1)
    return np.array(keep, dtype=int)


#: Defaults per kind, measured on lab renders (I1 at 1.2-4 m from C3, I3 at C3; see the tests):
#: SIFT as OpenCV ships it (oriented: upright SIFT matched 2-3x fewer); AKAZE with the upright MLDB
#: descriptor (2x the correct matches of the oriented one); ORB upright with a 51 px patch, ten
#: pyramid levels at 1.25 with the image at the fourth (``orb_first_level`` 3: the three above it
#: are upscaled, 1.95x at the top) and 6000 features. The lab's near boards are about six times
#: larger in I3 than in I1, beyond ORB's eight levels at 1.2 from the image down: its matches to
#: I3 then kept to the far board (depth-checked: 1-34 near-board matches of 130-1412), one plane,
#: and the I1-I3 epipoles of eight lab starts were 0.0-1418 px off (median 73, on the lab's
#: opponent descriptors); with the upscaled levels 0.4-1.4 px (median 0.6, 14-109 near-board
#: matches of 381-2034). Its tracks do not snap to its re-detections (``snap`` off): FAST
#: positions are neither saddles nor blob centres, and in the gallery snapped tracks lay 1.0 px
#: off their I3 features, unsnapped ones 0.5 px. 6000 features and no snap took the gallery's
#: closed-loop epipole error (``studies/features``) from 5.3 px to 1.3 px. ``identity_max``:
#: about 2% of the correct tracks of three 10-frame drives rejected (SIFT L2 280: 6% of the nearest
#: wrong I3 features accepted; AKAZE 110 bits of 486: 1.5%; ORB 135 bits of 256: the checkerboards'
#: neighbours are nearer than the right feature, its check catches gross slips only). ``snap``
#: on: AKAZE's I2-I3 epipoles of two 10-frame drives 0.30 / 0.82 and 0.42 / 1.52 px (median / max),
#: against 0.95 / 1.87 and 0.95 / 1.81 without (its positions, 0.4-0.5 px off, are noisier than
#: Lucas-Kanade's drift: its I1-I2 epipoles are better without on a straight drive, 3.6 px to 5.4).
DEFAULTS: dict[str, FeatureParams] = {
    "sift": FeatureParams(kind="sift", threshold=0.04, identity_max=280.0),
    "akaze": FeatureParams(kind="akaze", threshold=0.001, upright=True, identity_max=110.0),
    "orb": FeatureParams(kind="orb", max_features=6000, threshold=20, upright=True, orb_patch_px=51,
                         orb_levels=10, orb_scale=1.25, orb_first_level=3, snap=False,
                         identity_max=135.0),
}


def defaults(kind: str) -> FeatureParams:
    """The measured default settings of detector ``kind``."""
    if kind not in DEFAULTS:
        raise ValueError(f"unknown detector kind {kind!r}: one of {', '.join(KINDS)}")
    return DEFAULTS[kind]

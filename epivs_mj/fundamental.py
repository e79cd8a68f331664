"""Fundamental matrices from correspondences and the epipoles they give.

``estimate_F`` runs the normalised 8-point algorithm (``geometry.fundamental_8point``), or OpenCV's
RANSAC / LMedS (``cv2.findFundamentalMat``) refined by the 8-point algorithm on the inliers.
``pair_epipoles`` guards the result: too few points, a pair a homography explains (planar scene or
too short a baseline), a degenerate F or an epipole that is not finite all come back as an invalid
``PairEstimate`` instead of an exception or a NaN fed onward.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import cv2
import numpy as np

from .geometry import epipoles_from_F, fundamental_8point

#: Estimators by name: the paper's plain 8-point, and robust schemes refined on their inliers.
METHODS = {"8point": cv2.FM_8POINT, "ransac": cv2.FM_RANSAC, "lmeds": cv2.FM_LMEDS}

MIN_POINTS = 8

#: A pair whose points a homography explains to within this RMS (px) is degenerate for F: a planar
#: scene, or a baseline too short for the points' noise (pure rotation).
PLANAR_RMS_PX = 0.25


class PairEstimate(NamedTuple):
    """F and epipoles for one image pair (a, b); e_ab in image a, e_ba in image b (pixels)."""

    e_ab: float
    e_ba: float
    n: int
    inliers: int
    valid: bool
    reason: str = ""


INVALID = PairEstimate(math.nan, math.nan, 0, 0, False, "not measured")


def estimate_F(pa: np.ndarray, pb: np.ndarray, method: str = "8point",
               ransac_px: float = 1.0) -> tuple[np.ndarray | None, np.ndarray | None]:
    """F (3x3, x_b^T F x_a = 0) and the inlier mask from (N, 2) correspondences, or (None, None)."""
    if len(pa) < MIN_POINTS:
        return None, None
    pa = np.ascontiguousarray(pa, dtype=np.float64)
    pb = np.ascontiguousarray(pb, dtype=np.float64)
    if method == "8point":
        F, mask = fundamental_8point(pa, pb), None
    else:
        F, mask = cv2.findFundamentalMat(pa, pb, METHODS[method], ransac_px, 0.999)
        if F is not None and F.shape == (3, 3) and mask is not None:
            inl = mask.ravel().astype(bool)
            if inl.sum() >= MIN_POINTS:  # refine on the inliers with the normalised 8-point
                F = fundamental_8point(pa[inl], pb[inl])
    if F is None or F.shape != (3, 3) or not np.all(np.isfinite(F)):
        return None, None
    return F, mask


def homography_rms(pa: np.ndarray, pb: np.ndarray) -> float:
    """RMS transfer error (px) of the least-squares homography pa -> pb; inf if none fits."""
    H, _ = cv2.findHomography(np.asarray(pa, np.float64), np.asarray(pb, np.float64), 0)
    if H is None:
        return math.inf
    q = cv2.perspectiveTransform(np.asarray(pa, np.float64).reshape(-1, 1, 2), H).reshape(-1, 2)
    return float(np.sqrt(np.mean(np.sum((q - pb) ** 2, axis=1))))


def pair_epipoles(pa: np.ndarray, pb: np.ndarray, method: str = "8point",
                  ransac_px: float = 1.0, planar_px: float = PLANAR_RMS_PX) -> PairEstimate:
    """Epipoles (e_ab, e_ba) of one pair, with the number of correspondences and inliers."""
    n = len(pa)
    if n < MIN_POINTS:
        return PairEstimate(math.nan, math.nan, n, 0, False, "too few correspondences")
    if homography_rms(pa, pb) < planar_px:
        return PairEstimate(math.nan, math.nan, n, 0, False, "degenerate: a homography explains the pair")
    F, mask = estimate_F(pa, pb, method, ransac_px)
    if F is None:
        return PairEstimate(math.nan, math.nan, n, 0, False, "degenerate F")
    inliers = int(mask.sum()) if mask is not None else n
    e_ab, e_ba = epipoles_from_F(F)
    if not (math.isfinite(e_ab) and math.isfinite(e_ba)):
        return PairEstimate(math.nan, math.nan, n, inliers, False, "epipole at infinity")
    return PairEstimate(e_ab, e_ba, n, inliers, True)

"""Fundamental matrices from correspondences and the epipoles they give.

``estimate_F`` runs the normalised 8-point algorithm (``geometry.fundamental_8point``, the paper's),
or a robust scheme of OpenCV (``cv2.findFundamentalMat``: MAGSAC++, RANSAC or LMedS) whose inliers
are then fitted by the 8-point algorithm and refined to the least Sampson error (``refine_sampson``,
Hartley & Zisserman sec. 11.4-11.5). Classic RANSAC is fragile on this scene: most corners lie on
one plane, so a minimal sample drawn from that plane alone fits a wrong F that the plane's points
all agree with; MAGSAC++ (OpenCV's USAC) scores models without a hard threshold and checks for that
degeneracy.
``pair_epipoles`` guards the result: too few points, a pair a homography explains (planar scene or
too short a baseline), a degenerate F or an epipole that is not finite all come back as an invalid
``PairEstimate`` instead of an exception or a NaN fed onward.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import cv2
import numpy as np
from scipy.optimize import least_squares
from scipy.spatial.transform import Rotation

from .geometry import _normalise, epipoles_from_F, fundamental_8point

#: Estimators by name: the paper's plain 8-point, and robust schemes refined on their inliers.
METHODS = {"8point": cv2.FM_8POINT, "magsac": cv2.USAC_MAGSAC, "ransac": cv2.FM_RANSAC,
           "lmeds": cv2.FM_LMEDS}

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
            if inl.sum() >= MIN_POINTS:  # refit on the inliers: 8-point, then least Sampson error
                F = refine_sampson(fundamental_8point(pa[inl], pb[inl]), pa[inl], pb[inl])
    if F is None or F.shape != (3, 3) or not np.all(np.isfinite(F)):
        return None, None
    return F, mask


def sampson_errors(F: np.ndarray, pa: np.ndarray, pb: np.ndarray) -> np.ndarray:
    """(N,) signed Sampson distances of correspondences to F (first-order geometric error, px)."""
    xa = np.column_stack([pa, np.ones(len(pa))])
    xb = np.column_stack([pb, np.ones(len(pb))])
    fa, fb = xa @ F.T, xb @ F
    return np.sum(xb * fa, axis=1) / np.sqrt(fa[:, 0] ** 2 + fa[:, 1] ** 2 + fb[:, 0] ** 2 + fb[:, 1] ** 2)


def refine_sampson(F: np.ndarray, pa: np.ndarray, pb: np.ndarray) -> np.ndarray:
    """F refined from ``F`` to the least sum of squared Sampson errors (H&Z sec. 11.4.3).

    Rank 2 is kept by the parametrisation F = U diag(1, s, 0) V^T, U and V perturbed by rotation
    vectors (7 parameters), in Hartley-normalised coordinates; Levenberg-Marquardt from ``F``."""
    Ta, qa = _normalise(pa)
    Tb, qb = _normalise(pb)
    G = np.linalg.inv(Tb).T @ F @ np.linalg.inv(Ta)
    U, S, Vt = np.linalg.svd(G)
    U, V = U * np.sign(np.linalg.det(U)), Vt.T * np.sign(np.linalg.det(Vt))

    def make(x: np.ndarray) -> np.ndarray:
        ru, rv = Rotation.from_rotvec(x[:3]).as_matrix(), Rotation.from_rotvec(x[3:6]).as_matrix()
        return (U @ ru) @ np.diag([1.0, x[6], 0.0]) @ (V @ rv).T

    x0 = np.r_[np.zeros(6), S[1] / S[0]]
    res = least_squares(lambda x: sampson_errors(make(x), qa, qb), x0, method="lm")
    out = Tb.T @ make(res.x) @ Ta
    return out / np.linalg.norm(out)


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

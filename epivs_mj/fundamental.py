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

from .geometry import epipoles_from_F, fundamental_8point, hartley_normalise

#: Estimators by name: the paper's plain 8-point, and robust schemes refined on their inliers.
METHODS = {"8point": cv2.FM_8POINT, "magsac": cv2.USAC_MAGSAC, "ransac": cv2.FM_RANSAC,
           "lmeds": cv2.FM_LMEDS}

MIN_POINTS = 8

#: A pair whose points a homography explains to within this RMS (px) is degenerate for F: a planar
#: scene, or a baseline too short for the points' noise (pure rotation).
PLANAR_RMS_PX = 0.25

#: Most Gauss-Newton steps of ``refine_sampson`` (it converges in 2-4 from the 8-point fit).
GN_ITERATIONS = 8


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
        try:
            F, mask = cv2.findFundamentalMat(pa, pb, METHODS[method], ransac_px, 0.999)
        except cv2.error:  # USAC asserts on some degenerate samples instead of returning None
            return None, None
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
    fa, fb = xa @ F.T, xb @ F  # rows F x_a, F^T x_b
    return np.sum(xb * fa, axis=1) / np.sqrt(fa[:, 0] ** 2 + fa[:, 1] ** 2 + fb[:, 0] ** 2 + fb[:, 1] ** 2)


def _rotations(r: np.ndarray) -> np.ndarray:
    """Rotation matrices (..., 3, 3) of rotation vectors (..., 3) (Rodrigues' formula)."""
    theta = np.linalg.norm(r, axis=-1)[..., None, None]
    k = np.zeros(r.shape[:-1] + (3, 3))
    k[..., 0, 1], k[..., 0, 2], k[..., 1, 2] = -r[..., 2], r[..., 1], -r[..., 0]
    k = k - np.swapaxes(k, -1, -2)
    with np.errstate(invalid="ignore", divide="ignore"):
        a = np.where(theta > 1e-12, np.sin(theta) / theta, 1.0)
        b = np.where(theta > 1e-12, (1.0 - np.cos(theta)) / theta**2, 0.5)
    return np.eye(3) + a * k + b * (k @ k)


def refine_sampson(F: np.ndarray, pa: np.ndarray, pb: np.ndarray) -> np.ndarray:
    """F refined from ``F`` to the least sum of squared Sampson errors (H&Z sec. 11.4.3).

    Rank 2 is kept by the parametrisation F = U diag(1, s, 0) V^T, U and V perturbed by rotation
    vectors (7 parameters), in Hartley-normalised coordinates; damped Gauss-Newton from ``F`` with
    the analytic derivative of the Sampson error with respect to F."""
    Ta, qa = hartley_normalise(pa)
    Tb, qb = hartley_normalise(pb)
    G = np.linalg.inv(Tb).T @ F @ np.linalg.inv(Ta)
    U, S, Vt = np.linalg.svd(G)
    U, V = U * np.sign(np.linalg.det(U)), Vt.T * np.sign(np.linalg.det(Vt))

    def make(x: np.ndarray) -> np.ndarray:  # x (..., 7) -> F (..., 3, 3)
        d = np.zeros(x.shape[:-1] + (3, 3))
        d[..., 0, 0], d[..., 1, 1] = 1.0, x[..., 6]
        return (U @ _rotations(x[..., :3])) @ d @ np.swapaxes(V @ _rotations(x[..., 3:6]), -1, -2)

    xa = np.column_stack([qa, np.ones(len(qa))])
    xb = np.column_stack([qb, np.ones(len(qb))])
    outer = (xb[:, :, None] * xa[:, None, :]).reshape(-1, 9)  # d(x_b^T F x_a) / dF, row-major
    h = 1e-7

    def jac(x: np.ndarray) -> np.ndarray:
        """d(Sampson) / dx = d(Sampson) / dF (analytic, N x 9) @ dF / dx (forward differences)."""
        f0 = make(x)
        dfdx = ((make(x + h * np.eye(7)) - f0) / h).reshape(7, 9).T  # (9, 7)
        fa, fb = xa @ f0.T, xb @ f0  # F x_a, F^T x_b
        e = np.sum(xb * fa, axis=1)
        g = fa[:, 0] ** 2 + fa[:, 1] ** 2 + fb[:, 0] ** 2 + fb[:, 1] ** 2
        dg = np.zeros((len(e), 3, 3))  # dg / dF_ij
        dg[:, :2, :] = 2.0 * fa[:, :2, None] * xa[:, None, :]
        dg[:, :, :2] += 2.0 * xb[:, :, None] * fb[:, None, :2]
        dr = outer / np.sqrt(g)[:, None] - (e / (2.0 * g**1.5))[:, None] * dg.reshape(-1, 9)
        return dr @ dfdx

    # Gauss-Newton from a good start (the 8-point fit of the inliers): a few steps, each kept only
    # if it lowers the cost (then halved, at most 4 times).
    x = np.r_[np.zeros(6), S[1] / S[0]]
    r = sampson_errors(make(x), qa, qb)
    cost = float(r @ r)
    for _ in range(GN_ITERATIONS):
        step = np.linalg.lstsq(jac(x), -r, rcond=None)[0]
        for _ in range(5):
            x1 = x + step
            r1 = sampson_errors(make(x1), qa, qb)
            if float(r1 @ r1) < cost:
                break
            step = 0.5 * step
        else:
            break
        converged = cost - float(r1 @ r1) < 1e-12 * cost
        x, r, cost = x1, r1, float(r1 @ r1)
        if converged:
            break
    out = Tb.T @ make(x) @ Ta
    return out / np.linalg.norm(out)


#: ``homography_rms`` fits at most this many correspondences (an even stride through them): the
#: degeneracy guard needs the RMS, not the best homography, and costs O(N).
HOMOGRAPHY_POINTS = 200


def homography_rms(pa: np.ndarray, pb: np.ndarray) -> float:
    """RMS transfer error (px) of the algebraic least-squares homography pa -> pb (normalised DLT,
    H&Z alg. 4.2); inf if none fits."""
    stride = max(1, len(pa) // HOMOGRAPHY_POINTS)
    pa, pb = np.asarray(pa, np.float64)[::stride], np.asarray(pb, np.float64)[::stride]
    if len(pa) < 4:
        return math.inf
    Ta, qa = hartley_normalise(pa)
    Tb, qb = hartley_normalise(pb)
    x, y = qa[:, 0:1], qa[:, 1:2]
    u, v = qb[:, 0:1], qb[:, 1:2]
    one, zero = np.ones_like(x), np.zeros_like(x)
    A = np.vstack([np.hstack([x, y, one, zero, zero, zero, -u * x, -u * y, -u]),
                   np.hstack([zero, zero, zero, x, y, one, -v * x, -v * y, -v])])
    H = np.linalg.inv(Tb) @ np.linalg.svd(A, full_matrices=False)[2][-1].reshape(3, 3) @ Ta
    q = np.column_stack([pa, np.ones(len(pa))]) @ H.T
    with np.errstate(divide="ignore", invalid="ignore"):
        err = q[:, :2] / q[:, 2:] - pb
    rms = float(np.sqrt(np.mean(np.sum(err**2, axis=1))))
    return rms if math.isfinite(rms) else math.inf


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

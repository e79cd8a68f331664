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

from epivs_mj.geometry import (
    _8point_svd,
    epipoles_8point,
    epipoles_from_F,
    fundamental_8point,
    hartley_normalise,
    homogeneous,
    homogeneous_t,
    least_eigenvector,
)

#: Estimators by name: the paper's plain 8-point, and robust schemes refined on their inliers.
METHODS = {"8point": cv2.FM_8POINT, "magsac": cv2.USAC_MAGSAC, "ransac": cv2.FM_RANSAC,
           "lmeds": cv2.FM_LMEDS}

MIN_POINTS = 8

#: A pair whose points a homography explains to within this RMS (px) is degenerate for F: a planar
#: scene, or a baseline too short for the points' noise (pure rotation).
PLANAR_RMS_PX = 0.25

#: ``PairEstimate.reason`` of a pair that a homography explains (no parallax: planar scene, pure
#: rotation, or the views too close for the points' noise).
NO_PARALLAX = "degenerate: a homography explains the pair"
#: ``PairEstimate.reason`` of a pair with fewer than ``MIN_POINTS`` correspondences.
TOO_FEW = "too few correspondences"

#: Most Gauss-Newton steps of ``refine_sampson`` (it converges in 2-4 from the 8-point fit), and
#: the relative decrease of the cost below which it stops (the epipoles then move < 1e-5 px).
GN_ITERATIONS = 8
CONVERGED = 1e-9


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
                (Ta, qa), (Tb, qb) = hartley_normalise(pa[inl]), hartley_normalise(pb[inl])
                F = _denormalised(Ta, _refine(*_8point_svd(qa, qb), qa, qb), Tb)
    if F is None or F.shape != (3, 3) or not np.all(np.isfinite(F)):
        return None, None
    return F, mask


def sampson_errors(F: np.ndarray, pa: np.ndarray, pb: np.ndarray) -> np.ndarray:
    """(N,) signed Sampson distances of correspondences to F (first-order geometric error, px)."""
    return _sampson(F, homogeneous(pa), homogeneous(pb))


def _sampson(F: np.ndarray, xa: np.ndarray, xb: np.ndarray) -> np.ndarray:
    """``sampson_errors`` of homogeneous points (N, 3)."""
    fa, fb = xa @ F.T, xb @ F  # rows F x_a, F^T x_b
    return np.einsum("ij,ij->i", xb, fa) / np.sqrt(fa[:, 0] ** 2 + fa[:, 1] ** 2 + fb[:, 0] ** 2
                                                   + fb[:, 1] ** 2)


def _rotation(r: np.ndarray) -> np.ndarray:
    """Rotation matrix of a rotation vector (3,) (Rodrigues' formula,
    R = cos t I + sin t / t [r]x + (1 - cos t) / t^2 r r^T)."""
    x, y, z = float(r[0]), float(r[1]), float(r[2])
    t2 = x * x + y * y + z * z
    theta = math.sqrt(t2)
    if theta < 1e-12:
        return np.array([[1.0, -z, y], [z, 1.0, -x], [-y, x, 1.0]])
    c, a, b = math.cos(theta), math.sin(theta) / theta, (1.0 - math.cos(theta)) / t2
    return np.array([[c + b * x * x, b * x * y - a * z, b * x * z + a * y],
                     [b * x * y + a * z, c + b * y * y, b * y * z - a * x],
                     [b * x * z - a * y, b * y * z + a * x, c + b * z * z]])


#: Generators of rotations about x, y, z: d R(r) / d r_k at r = 0.
_GENERATORS = np.array([[[0, 0, 0], [0, 0, -1], [0, 1, 0]], [[0, 0, 1], [0, 0, 0], [-1, 0, 0]],
                        [[0, -1, 0], [1, 0, 0], [0, 0, 0]]], dtype=float)
_E22 = np.diag([0.0, 1.0, 0.0])


def refine_sampson(F: np.ndarray, pa: np.ndarray, pb: np.ndarray) -> np.ndarray:
    """F refined from ``F`` to the least sum of squared Sampson errors (H&Z sec. 11.4.3).

    Rank 2 is kept by the parametrisation F = U diag(1, s, 0) V^T with U, V rotations (7
    parameters: a rotation vector for each, and s), in Hartley-normalised coordinates. Damped
    Gauss-Newton from ``F``, each step taken about the current (U, s, V), so that the derivative of F
    is exact and closed-form there (U G_k D V^T, U D G_k^T V^T, U E_22 V^T for the generators G_k),
    times the analytic derivative of the Sampson error with respect to F. Each step solves the 7x7
    normal equations J^T J d = -J^T r, formed through the 9x9 Gram matrix of d(Sampson) / dF."""
    Ta, qa = hartley_normalise(pa)
    Tb, qb = hartley_normalise(pb)
    G = np.linalg.inv(Tb).T @ F @ np.linalg.inv(Ta)
    return _denormalised(Ta, _refine(*np.linalg.svd(G), qa, qb), Tb)


def _denormalised(Ta: np.ndarray, G: np.ndarray, Tb: np.ndarray) -> np.ndarray:
    """Unit-norm F in pixels of G in the coordinates qa = Ta pa, qb = Tb pb."""
    out = Tb.T @ G @ Ta
    return out / np.linalg.norm(out)


def _refine(U: np.ndarray, S: np.ndarray, Vt: np.ndarray, qa: np.ndarray, qb: np.ndarray) -> np.ndarray:
    """``refine_sampson`` in normalised coordinates, from the SVD U diag(S) Vt of the start."""
    U, V = U * np.sign(np.linalg.det(U)), Vt.T * np.sign(np.linalg.det(Vt))
    xa, xb = homogeneous_t(qa), homogeneous_t(qb)  # (3, N): the products below run along N
    # Gauss-Newton from a good start (the 8-point fit of the inliers): a few steps, each kept only
    # if it lowers the cost (then halved, at most 4 times).
    at = _SampsonAt(U, S[1] / S[0], V, xa, xb)
    for _ in range(GN_ITERATIONS):
        step = at.step()
        for _ in range(5):
            trial = _SampsonAt(at.U @ _rotation(step[:3]), at.s + step[6],
                               at.V @ _rotation(step[3:6]), xa, xb)
            if trial.cost < at.cost:
                break
            step = 0.5 * step
        else:
            break
        converged = at.cost - trial.cost < CONVERGED * at.cost
        at = trial
        if converged:
            break
    return at.F


class _SampsonAt:
    """The Sampson residuals r (N,) of normalised homogeneous points (3, N) at
    F = U diag(1, s, 0) V^T, their cost r^T r, and the Gauss-Newton step about (U, s, V)."""

    __slots__ = ("U", "s", "V", "F", "xa", "xb", "fa", "fb", "e", "g", "r", "cost")

    def __init__(self, U: np.ndarray, s: float, V: np.ndarray, xa: np.ndarray, xb: np.ndarray):
        self.U, self.s, self.V, self.xa, self.xb = U, s, V, xa, xb
        self.F = (U * np.array([1.0, s, 0.0])) @ V.T
        self.fa, self.fb = self.F @ xa, self.F.T @ xb  # columns F x_a, F^T x_b
        self.e = np.einsum("ij,ij->j", xb, self.fa)  # x_b^T F x_a
        fa, fb = self.fa, self.fb
        self.g = fa[0] * fa[0] + fa[1] * fa[1] + fb[0] * fb[0] + fb[1] * fb[1]
        self.r = self.e / np.sqrt(self.g)
        self.cost = float(self.r @ self.r)

    def step(self) -> np.ndarray:
        """The Gauss-Newton step (7,) (rotation vectors of U and V, then s) from the normal
        equations (least squares where they are singular).

        d(Sampson) / dF = (dE - e / (2 g) dg) / sqrt(g), with dE = x_b x_a^T and
        dg = 2 [F x_a]_{1,2} x_a^T + 2 x_b [F^T x_b]_{1,2}^T (the first two rows, resp. columns)."""
        d = np.array([1.0, self.s, 0.0])
        dfdx = self.U @ np.concatenate((_GENERATORS * d, d[:, None] * np.swapaxes(_GENERATORS, 1, 2),
                                        _E22[None])) @ self.V.T  # (7, 3, 3): dF / d(step_k)
        xa, xb, n = self.xa, self.xb, len(self.e)
        k2 = self.e / self.g  # 2 * e / (2 g)
        a = xb.copy()
        a[:2] -= k2 * self.fa[:2]
        dr = a[:, None, :] * xa[None, :, :]  # (3, 3, N)
        dr[:, :2] -= k2 * xb[:, None, :] * self.fb[None, :2]
        dr = dr.reshape(9, n) * (1.0 / np.sqrt(self.g))  # d(Sampson_n) / dF_ij, row-major
        dfdx = dfdx.reshape(7, 9)
        A = dfdx @ (dr @ dr.T) @ dfdx.T
        b = dfdx @ (dr @ self.r)
        try:
            return np.linalg.solve(A, -b)
        except np.linalg.LinAlgError:
            return np.linalg.lstsq((dfdx @ dr).T, -self.r, rcond=None)[0]


#: ``homography_rms`` fits at most this many correspondences (an even stride through them): the
#: degeneracy guard needs the RMS, not the best homography, and costs O(N).
HOMOGRAPHY_POINTS = 200


def homography_rms(pa: np.ndarray, pb: np.ndarray) -> float:
    """RMS transfer error (px) of the algebraic least-squares homography pa -> pb (normalised DLT,
    H&Z alg. 4.2); inf if none fits."""
    if len(pa) < 4:
        return math.inf
    (_, qa), (Tb, qb) = hartley_normalise(pa), hartley_normalise(pb)
    return _homography_rms(qa, qb) / Tb[0, 0]


def _dlt_maps() -> tuple[np.ndarray, np.ndarray]:
    """9x9 maps from w = (X, u X, v X) to the DLT's two rows (X, 0, -u X) and (0, X, -v X)."""
    one, nil = np.eye(3), np.zeros((3, 3))
    return (np.block([[one, nil, nil], [nil, nil, nil], [nil, -one, nil]]),
            np.block([[nil, nil, nil], [one, nil, nil], [nil, nil, -one]]))


_DLT_U, _DLT_V = _dlt_maps()


def _homography_rms(qa: np.ndarray, qb: np.ndarray) -> float:
    """``homography_rms`` of Hartley-normalised points, in their units (divide by the scale of b
    for pixels); at most ``HOMOGRAPHY_POINTS`` of them, an even stride through them.

    The DLT's 2N x 9 system A h = 0 (rows [X, 0, -u X] and [0, X, -v X], X = (x, y, 1)) is solved
    through its 9x9 normal matrix A^T A = U G U^T + V G V^T, G = W^T W, without forming A."""
    stride = max(1, len(qa) // HOMOGRAPHY_POINTS)
    if len(qa[::stride]) < 4:
        return math.inf
    Xt, u, v = homogeneous_t(qa[::stride]), qb[::stride, 0], qb[::stride, 1]  # (3, M), (M,), (M,)
    Wt = np.empty((9, Xt.shape[1]))  # W = [X, u X, v X]: W^T W holds every block of A^T A
    Wt[0:3], Wt[3:6], Wt[6:9] = Xt, u * Xt, v * Xt
    G = Wt @ Wt.T
    M = _DLT_U @ G @ _DLT_U.T + _DLT_V @ G @ _DLT_V.T
    q = least_eigenvector(M).reshape(3, 3) @ Xt
    with np.errstate(divide="ignore", invalid="ignore"):
        ex, ey = q[0] / q[2] - u, q[1] / q[2] - v
    rms = math.sqrt(float(ex @ ex + ey @ ey) / len(ex))
    return rms if math.isfinite(rms) else math.inf


def pair_epipoles(pa: np.ndarray, pb: np.ndarray, method: str = "8point",
                  ransac_px: float = 1.0, planar_px: float = PLANAR_RMS_PX,
                  alpha: float = math.nan) -> PairEstimate:
    """Epipoles (e_ab, e_ba) of one pair, with the number of correspondences and inliers.

    ``method = "planar"``: the 2-parameter essential matrix of a level camera moving in the plane
    (``planar.planar_epipoles``), which needs ``alpha`` (px) and points relative to the principal
    point; the others fit a general F."""
    n = len(pa)
    if n < MIN_POINTS:
        return PairEstimate(math.nan, math.nan, n, 0, False, TOO_FEW)
    pa = np.ascontiguousarray(pa, dtype=np.float64)
    pb = np.ascontiguousarray(pb, dtype=np.float64)
    (Ta, qa), (Tb, qb) = hartley_normalise(pa), hartley_normalise(pb)
    if _homography_rms(qa, qb) / Tb[0, 0] < planar_px:
        return PairEstimate(math.nan, math.nan, n, 0, False, NO_PARALLAX)
    if method == "planar":
        from epivs_mj.vision.planar import planar_epipoles

        if not alpha > 0.0:
            raise ValueError("the planar estimator needs the camera's alpha (px)")
        got = planar_epipoles(pa, pb, alpha, ransac_px)
        if got is None:
            return PairEstimate(math.nan, math.nan, n, 0, False, "degenerate E")
        e_ab, e_ba, inliers = got
    elif method == "8point":  # the normalisation of the guard serves the 8-point fit too
        e_ab, e_ba = epipoles_8point(Ta, qa, Tb, qb)
        inliers = n
    else:
        F, mask = estimate_F(pa, pb, method, ransac_px)
        if F is None:
            return PairEstimate(math.nan, math.nan, n, 0, False, "degenerate F")
        inliers = int(mask.sum()) if mask is not None else n
        e_ab, e_ba = epipoles_from_F(F)
    if not (math.isfinite(e_ab) and math.isfinite(e_ba)):
        return PairEstimate(math.nan, math.nan, n, inliers, False, "epipole at infinity")
    return PairEstimate(e_ab, e_ba, n, inliers, True)

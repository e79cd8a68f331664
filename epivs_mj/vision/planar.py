"""Epipoles of a level camera that moves in the plane: a 2-parameter essential matrix.

The robot's camera is level and turns about the vertical (eq. 2): between two views a and b the
rotation is R_y(theta) and the translation lies in the x-z plane, so the essential matrix
(q_a^T E q_b = 0, q = (x / alpha, y / alpha, 1), X_a = R X_b + t) has four non-zero entries

    E = [[0, -t_z, 0], [t_z c - t_x s, 0, -t_z s - t_x c], [0, t_x, 0]],  c, s = cos, sin theta,

two degrees of freedom (theta and the direction of t) where a fundamental matrix has seven. The
epipoles follow in closed form: e_ab = alpha t_x / t_z, and e_ba = alpha C_x / C_z with
C = -R^T t, the centre of a in b's frame (the sign of t cancels in both).

The general 8-point F confuses a small turn with a small sideways translation through a 56 deg lens
(the bas-relief ambiguity): for a 1 m forward pair in the route room, 0.5 px of corner noise puts
its epipoles hundreds of px off, where this model's stay within a few px (tests/test_planar.py).
It needs the camera's alpha (the controller's belief, ``controller.Gains.alpha_e``) and assumes
the planar motion of the paper's robot; a scene point's height plays no part.

Fit (``planar_epipoles``): the linear least-squares solution of the four entries (a "4-point"
algorithm; 3 correspondences determine it), then iteratively reweighted least squares on the
Sampson error of the two parameters (Huber weights at ``huber_px``), dropping correspondences
beyond ``inlier_px`` and refitting once.
"""

from __future__ import annotations

import math

import numpy as np


def essential(theta: float, tau: float) -> np.ndarray:
    """E of a turn ``theta`` (rad) and a translation along (sin tau, 0, cos tau) (module formula)."""
    c, s = math.cos(theta), math.sin(theta)
    tx, tz = math.sin(tau), math.cos(tau)
    return np.array([[0.0, -tz, 0.0], [tz * c - tx * s, 0.0, -tz * s - tx * c], [0.0, tx, 0.0]])


def epipoles(theta: float, tau: float, alpha: float) -> tuple[float, float]:
    """(e_ab, e_ba) (px) of a pair with turn ``theta`` and translation direction ``tau``."""
    c, s = math.cos(theta), math.sin(theta)
    tx, tz = math.sin(tau), math.cos(tau)
    cx, cz = -(c * tx + s * tz), -(-s * tx + c * tz)  # -R^T t
    e_ab = alpha * tx / tz if tz != 0.0 else math.copysign(math.inf, tx)
    e_ba = alpha * cx / cz if cz != 0.0 else math.copysign(math.inf, cx)
    return e_ab, e_ba


def _rays(p: np.ndarray, alpha: float) -> np.ndarray:
    return np.column_stack((np.asarray(p, dtype=float) / alpha, np.ones(len(p))))


def _linear(qa: np.ndarray, qb: np.ndarray, w: np.ndarray | None = None) -> tuple[float, float] | None:
    """(theta, tau) from the (weighted) least-squares 4-entry E; None when degenerate."""
    A = np.column_stack((qa[:, 0] * qb[:, 1], qa[:, 1] * qb[:, 0], qa[:, 1] * qb[:, 2],
                         qa[:, 2] * qb[:, 1]))
    if w is not None:
        A = A * w[:, None]
    try:
        e01, e10, e12, e21 = np.linalg.svd(A, full_matrices=False)[2][-1]
    except np.linalg.LinAlgError:
        return None
    tz, tx = -e01, e21
    n2 = tx * tx + tz * tz
    if n2 < 1e-12:
        return None
    # (e10, e12) = [[tz, -tx], [-tx, -tz]] (c, s)
    c = (tz * e10 - tx * e12) / n2
    s = (-tx * e10 - tz * e12) / n2
    return math.atan2(s, c), math.atan2(tx, tz)


def sampson_px(theta: float, tau: float, qa: np.ndarray, qb: np.ndarray, alpha: float) -> np.ndarray:
    """Sampson distances (px) of the correspondences to the model (theta, tau)."""
    E = essential(theta, tau)
    eb, ea = qb @ E.T, qa @ E
    num = np.einsum("ij,ij->i", qa, eb)
    den = eb[:, 0] ** 2 + eb[:, 1] ** 2 + ea[:, 0] ** 2 + ea[:, 1] ** 2
    return alpha * num / np.sqrt(den + 1e-300)


def _refine(theta: float, tau: float, qa: np.ndarray, qb: np.ndarray, alpha: float,
            huber_px: float, iters: int = 15) -> tuple[float, float]:
    """Gauss-Newton with Huber weights on the Sampson distances (numerical Jacobian)."""
    x = np.array([theta, tau])
    h = 1e-6
    for _ in range(iters):
        r = sampson_px(x[0], x[1], qa, qb, alpha)
        w = np.where(np.abs(r) <= huber_px, 1.0, huber_px / np.maximum(np.abs(r), 1e-12))
        J = np.column_stack([(sampson_px(*(x + h * d), qa, qb, alpha) - r) / h
                             for d in np.eye(2)])
        sw = np.sqrt(w)
        step, *_ = np.linalg.lstsq(J * sw[:, None], -r * sw, rcond=None)
        x = x + step
        if np.max(np.abs(step)) < 1e-10:
            break
    return float(x[0]), float(x[1])


def planar_epipoles(pa: np.ndarray, pb: np.ndarray, alpha: float, inlier_px: float = 1.0,
                    huber_px: float = 0.5) -> tuple[float, float, int] | None:
    """(e_ab, e_ba, inliers) of matched centre-relative image points (N, 2) of views a and b
    under planar motion (the module's model and fit); None when the fit degenerates."""
    qa, qb = _rays(pa, alpha), _rays(pb, alpha)
    if len(qa) < 3:
        return None
    lin = _linear(qa, qb)
    if lin is None:
        return None
    theta, tau = _refine(*lin, qa, qb, alpha, huber_px)
    r = np.abs(sampson_px(theta, tau, qa, qb, alpha))
    keep = r <= max(inlier_px, 3.0 * huber_px)
    if 3 <= keep.sum() < len(keep):
        theta, tau = _refine(theta, tau, qa[keep], qb[keep], alpha, huber_px)
    e_ab, e_ba = epipoles(theta, tau, alpha)
    return e_ab, e_ba, int(keep.sum())

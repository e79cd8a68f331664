"""Cameras and the pairwise epipolar geometry of three views (paper section 2).

Pure numpy. Conventions follow the paper (eq. 2, Fig. 1a and 2):

* Planar poses ``Pose(x, z, phi)`` in the target frame C3 = (0, 0, 0): ``x`` lateral, ``z`` forward
  (the target camera looks along +z), ``phi`` the heading. Kinematics x' = -sin(phi) v,
  z' = cos(phi) v, phi' = w (eq. 2).
* A camera at heading ``phi`` has its optical axis (forward) along (-sin phi, cos phi) and its image
  x-axis (lateral) along (cos phi, sin phi) in the (x, z) plane. In 3D this is the computer-vision
  frame: x right, y down, z forward; world points are (x, y, z) with y pointing down.
* Image coordinates are pixels relative to the image centre (the principal point the controller
  assumes); ``Camera.principal_px`` is the true offset of the principal point from that centre.
* ``e_ab`` is the x-coordinate of camera b's centre in image a (eqs. 3-5).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np


class Pose(NamedTuple):
    """Planar camera pose in the target frame: x, z (m) and heading phi (rad), eq. (2)."""

    x: float
    z: float
    phi: float


@dataclass(frozen=True)
class Camera:
    """A pinhole camera without skew, eq. (1).

    Attributes:
        width, height: image size (pixels).
        focal_mm: focal length f (mm).
        pixel_um: pixel size (micrometres); alpha_x = alpha_y = f / pixel size.
        principal_px: (x0, y0), offset of the principal point from the image centre (pixels).
    """

    width: int = 640
    height: int = 480
    focal_mm: float = 6.0
    pixel_um: float = 10.0
    principal_px: tuple[float, float] = (0.0, 0.0)

    @property
    def alpha(self) -> float:
        """alpha_x = f m_x (pixels), eq. (1)."""
        return alpha_x(self.focal_mm, self.pixel_um)

    @property
    def K(self) -> np.ndarray:
        """3x3 calibration matrix of eq. (1), in centre-relative pixel coordinates."""
        a = self.alpha
        x0, y0 = self.principal_px
        return np.array([[a, 0.0, x0], [0.0, a, y0], [0.0, 0.0, 1.0]])

    @property
    def K_opencv(self) -> np.ndarray:
        """Calibration matrix in OpenCV pixel coordinates (pixel centres on integers).

        The image centre is at ((W - 1) / 2, (H - 1) / 2) there, not (W/2, H/2).
        """
        K = self.K.copy()
        K[0, 2] += (self.width - 1) / 2.0
        K[1, 2] += (self.height - 1) / 2.0
        return K

    def project(self, pose: Pose, points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Project world points (N, 3) seen from ``pose``.

        Returns (uv, visible): uv (N, 2) centre-relative pixels, visible (N,) bool for points in
        front of the camera and inside the image.
        """
        xc, yc, zc = world_to_camera(pose, points).T
        uv = np.empty((len(zc), 2))
        with np.errstate(divide="ignore", invalid="ignore"):
            k = self.alpha / zc
            uv[:, 0] = k * xc + self.principal_px[0]
            uv[:, 1] = k * yc + self.principal_px[1]
        visible = ((zc > 1e-6) & (np.abs(uv[:, 0]) < self.width / 2.0)
                   & (np.abs(uv[:, 1]) < self.height / 2.0))
        return uv, visible


def lens_reach(dist) -> float:
    """The largest normalised radius the radial part of OpenCV's lens model, r (1 + k1 r^2 +
    k2 r^4 + k3 r^6) with ``dist`` = [k1, k2, p1, p2, k3], reaches while it grows, out to r = 20
    (87 deg off axis): a frame whose corners lie farther out (normalised by alpha) folds, its
    corner pixels have no ray. ``inf`` when it grows all the way."""
    k1, k2, k3 = float(dist[0]), float(dist[1]), float(dist[4]) if len(dist) > 4 else 0.0
    r = np.linspace(0.0, 20.0, 400001)
    r2 = r * r
    rd = r * (1.0 + r2 * (k1 + r2 * (k2 + r2 * k3)))
    stop = np.flatnonzero(np.diff(rd) <= 0.0)
    return float(rd[stop[0]]) if len(stop) else math.inf


def wrap_angle(a: float) -> float:
    """``a`` (rad) wrapped to [-pi, pi)."""
    return (a + math.pi) % (2.0 * math.pi) - math.pi


def alpha_x(focal_mm: float, pixel_um: float) -> float:
    """alpha_x = f / pixel size in pixels, eq. (1)."""
    return focal_mm * 1e-3 / (pixel_um * 1e-6)


def world_to_camera(pose: Pose, points: np.ndarray) -> np.ndarray:
    """World points (N, 3) = (x, y down, z) into the camera frame of ``pose`` (x right, y down, z fwd)."""
    p = np.asarray(points, dtype=float)
    dx = p[:, 0] - pose.x
    dz = p[:, 2] - pose.z
    c, s = math.cos(pose.phi), math.sin(pose.phi)
    out = np.empty((len(p), 3))
    out[:, 0], out[:, 1], out[:, 2] = c * dx + s * dz, p[:, 1], -s * dx + c * dz
    return out


def epipole(a: Pose, b: Pose, alpha: float) -> float:
    """x-coordinate of camera b's centre in image a (pixels), the general form of eqs. (3)-(5).

    alpha times lateral over forward coordinate of C_b - C_a in camera a's frame. Infinite or NaN
    when the centres coincide or b lies in a's image plane (no finite epipole).
    """
    dx, dz = b.x - a.x, b.z - a.z
    c, s = math.cos(a.phi), math.sin(a.phi)
    lat = c * dx + s * dz
    fwd = -s * dx + c * dz
    if fwd == 0.0:
        return math.nan if lat == 0.0 else math.copysign(math.inf, lat)
    return alpha * lat / fwd


TARGET = Pose(0.0, 0.0, 0.0)


class Epipoles(NamedTuple):
    """Epipole x-coordinates (pixels) among the initial C1, current C2 and target C3 views."""

    e13: float
    e31: float
    e23: float
    e32: float
    e12: float
    e21: float


def epipoles_three_views(c1: Pose, c2: Pose, alpha: float) -> Epipoles:
    """The six epipoles of eqs. (3)-(5) for C1, C2 and the target C3 = (0, 0, 0)."""
    return Epipoles(
        e13=epipole(c1, TARGET, alpha),
        e31=epipole(TARGET, c1, alpha),
        e23=epipole(c2, TARGET, alpha),
        e32=epipole(TARGET, c2, alpha),
        e12=epipole(c1, c2, alpha),
        e21=epipole(c2, c1, alpha),
    )


class Polar(NamedTuple):
    """Polar coordinates of C2 about the target, eq. (6): x2 = -d23 sin psi2, z2 = d23 cos psi2."""

    d23: float
    psi2: float


def polar_from_pose(c2: Pose) -> Polar:
    """Signed polar coordinates of eq. (6); d23 < 0 behind the target (z2 < 0), |psi2| < pi/2."""
    psi = -math.atan(c2.x / c2.z) if c2.z != 0.0 else math.copysign(math.pi / 2, -c2.x)
    d = c2.z / math.cos(psi) if c2.z != 0.0 else -c2.x / math.sin(psi)
    return Polar(d, psi)


def angles_from_epipoles(e23: float, e32: float, alpha: float) -> tuple[float, float]:
    """(phi2 - psi2, psi2) from the epipoles, below eq. (6).

    psi2 = -arctan(e32 / alpha), phi2 - psi2 = arctan(e23 / alpha).
    """
    return math.atan(e23 / alpha), -math.atan(e32 / alpha)


def decoupling_matrix(phi2: float, psi2: float, d23: float, alpha: float) -> np.ndarray:
    """M of eq. (10): d/dt (e23, e32) = M (v, w). ``d23`` is the *signed* distance of eq. (6)."""
    a = phi2 - psi2
    s, c1, c2 = math.sin(a), math.cos(a), math.cos(psi2)
    return np.array(
        [[-alpha * s / (d23 * c1 * c1), alpha / (c1 * c1)], [-alpha * s / (d23 * c2 * c2), 0.0]]
    )


def decoupling_matrix_inv(phi2_minus_psi2: float, psi2: float, d23: float, alpha: float) -> np.ndarray:
    """M^-1 of eq. (11) (singular when sin(phi2 - psi2) = 0). ``d23`` signed, as in eq. (6)."""
    s = math.sin(phi2_minus_psi2)
    c1sq = math.cos(phi2_minus_psi2) ** 2
    c2sq = math.cos(psi2) ** 2
    return np.array([[0.0, -d23 * c2sq / s], [c1sq, -c2sq]]) / alpha


def depth_gain(phi1_minus_psi12: float, phi2_minus_psi12: float, d12: float, alpha: float) -> float:
    """g of eq. (19): d/dt e12 = g v, g = alpha sin(phi2 - psi12) / (d12 cos^2(phi1 - psi12)).

    ``d12`` is the signed distance of eq. (7) (negative when C1 is behind C2).
    """
    return alpha * math.sin(phi2_minus_psi12) / (d12 * math.cos(phi1_minus_psi12) ** 2)


# --- epipoles from the fundamental matrix -------------------------------------------------------


def epipoles_from_F(F: np.ndarray) -> tuple[float, float]:
    """x-coordinates of the two epipoles of F, where x_b^T F x_a = 0 for points x_a, x_b.

    Returns (e_ab, e_ba): e_ab in image a is the null vector of F (F e = 0), e_ba in image b that of
    F^T (the last right and left singular vectors of one SVD). Coordinates are those of the points F
    was estimated from (centre-relative pixels here). An epipole at infinity (third coordinate 0)
    comes back as +-inf.
    """
    U, _, Vt = np.linalg.svd(F)
    out = []
    for e in (Vt[-1], U[:, -1]):
        if e[2] == 0.0:
            out.append(math.copysign(math.inf, e[0]))
        else:
            out.append(float(e[0] / e[2]))
    return out[0], out[1]


def fundamental_8point(pa: np.ndarray, pb: np.ndarray) -> np.ndarray:
    """Normalised 8-point estimate of F from (N >= 8, 2) correspondences, x_b^T F x_a = 0.

    Hartley's algorithm (Hartley & Zisserman, sec. 11.2): translate and scale each image's points
    to zero mean and RMS distance sqrt(2), solve the linear system A f = 0 in least squares, enforce
    rank 2, undo the normalisation. The solution is the eigenvector of the 9x9 A^T A with the least
    eigenvalue (a quarter of the cost of the SVD of the N x 9 A; in normalised coordinates it loses
    nothing that matters: ~1e-8 px on exact points). Float64 throughout (OpenCV's 8-point loses
    ~1e-5 px on exact points).
    """
    return normalised_8point(*hartley_normalise(pa), *hartley_normalise(pb))


def normalised_8point(Ta: np.ndarray, qa: np.ndarray, Tb: np.ndarray, qb: np.ndarray) -> np.ndarray:
    """``fundamental_8point`` on points already normalised: qa = Ta pa, qb = Tb pb (unit-norm F
    in the pixel coordinates of pa, pb)."""
    U, S, Vt = _8point_svd(qa, qb)
    F = Tb.T @ ((U * np.array([S[0], S[1], 0.0])) @ Vt) @ Ta
    return F / np.linalg.norm(F)


def epipoles_8point(Ta: np.ndarray, qa: np.ndarray, Tb: np.ndarray,
                    qb: np.ndarray) -> tuple[float, float]:
    """``epipoles_from_F(normalised_8point(...))`` without forming F: the null vectors of the
    normalised rank-2 F (its SVD's last right and left singular vectors) mapped back by the
    inverse normalisations, e_a = Ta^-1 v3, e_b = Tb^-1 u3. NaN where an epipole is at infinity."""
    U, _, Vt = _8point_svd(qa, qb)
    out = []
    for T, e in ((Ta, Vt[2]), (Tb, U[:, 2])):  # T = [[s, 0, -s cx], [0, s, -s cy], [0, 0, 1]]
        out.append(e[0] / (T[0, 0] * e[2]) - T[0, 2] / T[0, 0] if e[2] != 0.0 else math.nan)
    return float(out[0]), float(out[1])


def _8point_svd(qa: np.ndarray, qb: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """SVD (U, S, Vt) of the least-squares F of normalised correspondences (before rank 2)."""
    xa, xb = homogeneous_t(qa), homogeneous_t(qb)  # (3, N): the products below run along N
    At = (xb[:, None, :] * xa[None, :, :]).reshape(9, len(qa))  # A^T; row i * 3 + j is b_i a_j
    f = least_eigenvector(At @ At.T)  # F row-major
    return np.linalg.svd(f.reshape(3, 3))


def least_eigenvector(M: np.ndarray) -> np.ndarray:
    """Unit eigenvector of the symmetric matrix M with the least eigenvalue: the least-squares
    solution of A x = 0, |x| = 1, for M = A^T A."""
    return np.linalg.eigh(M)[1][:, 0]


def homogeneous(p: np.ndarray) -> np.ndarray:
    """(N, 2) points -> (N, 3) homogeneous points (x, y, 1)."""
    out = np.empty((len(p), 3))
    out[:, :2] = p
    out[:, 2] = 1.0
    return out


def homogeneous_t(p: np.ndarray) -> np.ndarray:
    """(N, 2) points -> (3, N) contiguous rows x, y, 1 (the transpose of ``homogeneous``)."""
    out = np.empty((3, len(p)))
    out[0:2] = p.T
    out[2] = 1.0
    return out


def hartley_normalise(p: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Hartley normalisation (H&Z sec. 4.4.4): (T, p') with p' = T p of zero mean and RMS distance sqrt 2."""
    p = np.asarray(p, dtype=float)
    n = len(p)
    c = np.einsum("ij->j", p) / n
    q = p - c
    ms = float(np.einsum("ij,ij->", q, q)) / n
    s = math.sqrt(2.0 / ms) if ms > 0 else 1.0
    T = np.array([[s, 0.0, -s * c[0]], [0.0, s, -s * c[1]], [0.0, 0.0, 1.0]])
    return T, q * s


def fundamental_from_poses(a: Pose, b: Pose, cam: Camera) -> np.ndarray:
    """Analytic F with x_b^T F x_a = 0 for the pinhole ``cam`` at poses a and b (centre-relative px)."""
    Ra, ta = _extrinsics(a)
    Rb, tb = _extrinsics(b)
    R = Rb @ Ra.T
    t = tb - R @ ta
    tx = np.array([[0, -t[2], t[1]], [t[2], 0, -t[0]], [-t[1], t[0], 0]])
    Kinv = np.linalg.inv(cam.K)
    F = Kinv.T @ tx @ R @ Kinv
    return F / np.linalg.norm(F)


def _extrinsics(p: Pose) -> tuple[np.ndarray, np.ndarray]:
    """(R, t) with X_cam = R X_world + t for the conventions of ``world_to_camera``."""
    c, s = math.cos(p.phi), math.sin(p.phi)
    R = np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])
    return R, -R @ np.array([p.x, 0.0, p.z])

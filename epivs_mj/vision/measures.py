"""What a law may ask of the sensing beyond the epipoles: the camera pose and a feature scale error.

Plain functions of matched image points, shared by the three sensings (``sensing.ExactSensing``,
``sensing.PointsSensing``, ``rendered.RenderedSensing``). A sensing computes them only when the
law's ``Needs`` ask for them (``laws.make_law``), so the other laws' cost and logs do not change.

* ``pnp_pose``: the planar camera pose from known 3D points and their image positions
  (OpenCV ``solvePnP``, SQPnP then Levenberg-Marquardt refinement), with the controller's believed
  camera (alpha_e, principal point at the image centre). The position-based baseline (``laws.pbvs``).
* ``scale_error``: how much the current image I2 is scaled about the image centre against the
  target image I3, sum (p2 - p3) . p3 / sum |p3|^2 over the matched points. For a camera aligned
  with the target (x = 0, phi = 0) at depth z each point scales by Z3 / (Z3 - z) (Z3: its depth
  in the target camera), so the error is a weighted mean of z / (Z3 - z): negative behind the
  target, zero at it. The feature-based depth step of ``laws.mariottini2007``.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from epivs_mj.geometry import Pose


class Needs(NamedTuple):
    """What a law needs from the sensing each period besides the epipoles."""

    #: the camera pose (``Reading.pose_x``, ``pose_z``, ``pose_phi``): the true pose under exact
    #: sensing, ``pnp_pose`` with ``alpha_e`` under points and rendered sensing.
    pose: bool = False
    #: the I2-I3 feature scale error (``Reading.scale23``, ``scale_error``), zoom and horizontal
    #: shift (``Reading.zoom23``, ``Reading.shift23``, ``zoom_shift``).
    scale: bool = False
    #: the believed alpha_x (px) that ``pnp_pose`` uses.
    alpha_e: float = math.nan


#: The epipoles only (the paper's law and the two-view SMC).
EPIPOLES_ONLY = Needs()

#: Fewest points ``pnp_pose`` takes (SQPnP needs 3; more keep one bad corner from deciding).
MIN_PNP_POINTS = 6


def pnp_pose(world: np.ndarray, uv: np.ndarray, alpha_e: float) -> Pose | None:
    """Planar camera pose (x, z, phi) from world points (N, 3) (x, y down, z) and their image
    positions (N, 2) (px relative to the image centre), for a pinhole of focal ``alpha_e`` px with
    the principal point at the centre. None with fewer than ``MIN_PNP_POINTS`` points or when
    OpenCV finds no pose.

    ``solvePnP`` returns (R, t) with X_cam = R X_world + t; for a level camera at heading phi,
    R = [[cos phi, 0, sin phi], [0, 1, 0], [-sin phi, 0, cos phi]] (``geometry._extrinsics``), so
    phi = atan2(R[0, 2], R[0, 0]) and the centre is C = -R^T t (its y, the height, is dropped).
    """
    import cv2

    world = np.ascontiguousarray(world, dtype=np.float64).reshape(-1, 3)
    uv = np.ascontiguousarray(uv, dtype=np.float64).reshape(-1, 2)
    if len(world) < MIN_PNP_POINTS or len(world) != len(uv):
        return None
    K = np.array([[alpha_e, 0.0, 0.0], [0.0, alpha_e, 0.0], [0.0, 0.0, 1.0]])
    try:
        ok, rvec, tvec = cv2.solvePnP(world, uv, K, None, flags=cv2.SOLVEPNP_SQPNP)
        if ok:
            rvec, tvec = cv2.solvePnPRefineLM(world, uv, K, None, rvec, tvec)
    except cv2.error:
        return None
    if not ok:
        return None
    R, _ = cv2.Rodrigues(rvec)
    c = -R.T @ tvec.reshape(3)
    pose = Pose(float(c[0]), float(c[2]), math.atan2(R[0, 2], R[0, 0]))
    return pose if all(map(math.isfinite, pose)) else None


def zoom_shift(p2: np.ndarray, p3: np.ndarray) -> tuple[float, float]:
    """(z, u): the least-squares fit p2 = (1 + z) p3 + (u, v) of matched image points (N, 2) of
    I2 and I3 (px); (NaN, NaN) with fewer than 2 points or no spread.

    z is how much larger I2 looks than I3 (negative behind the view of I3, zero at it), whatever
    the direction of the motion; u, the horizontal shift left once the zoom is removed, is about
    alpha (phi2 - phi3) for two views from one place (a turn moves every point by about alpha
    times the angle), plus the parallax of a lateral offset and -z times the epipole: the image
    cues of a robot's heading toward a view and its distance to it, robust where the epipoles of a
    forward pair are not (``route``)."""
    p2 = np.asarray(p2, dtype=float).reshape(-1, 2)
    p3 = np.asarray(p3, dtype=float).reshape(-1, 2)
    if len(p3) < 2:
        return math.nan, math.nan
    m2, m3 = p2.mean(axis=0), p3.mean(axis=0)
    c3 = p3 - m3
    den = float(np.einsum("ij,ij->", c3, c3))
    if den <= 0.0:
        return math.nan, math.nan
    k = float(np.einsum("ij,ij->", p2 - m2, c3)) / den
    return k - 1.0, float(m2[0] - k * m3[0])


def scale_error(p2: np.ndarray, p3: np.ndarray) -> float:
    """sum (p2 - p3) . p3 / sum |p3|^2 for matched image points (N, 2) of I2 and I3 (px relative
    to the image centre); NaN without points. Zero when I2 = I3, about z / Z3 for an aligned
    camera a little off in depth (see the module)."""
    p2 = np.asarray(p2, dtype=float)
    p3 = np.asarray(p3, dtype=float)
    den = float(np.einsum("ij,ij->", p3, p3)) if len(p3) else 0.0
    if den <= 0.0:
        return math.nan
    return float(np.einsum("ij,ij->", p2 - p3, p3)) / den

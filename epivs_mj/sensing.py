"""Sensing: the world in, measured epipoles out.

Two ideal kinds behind one interface (``start``, ``measure``, ``store_aligned``):

* ``ExactSensing``: eqs. (3)-(5) at the true poses with the true camera (its alpha_x and principal
  point offset), plus optional Gaussian noise on each epipole.
* ``PointsSensing``: the paper's simulation. Fixed 3D points are projected by the true pinhole
  camera, with Gaussian noise of ``noise_px`` on every image point; points behind the camera or
  outside the image are dropped; F by the 8-point algorithm; epipoles from F.

The rendered kind (MuJoCo images through the vision pipeline) lives in ``epivs_mj.rendered``.
All epipoles are x-coordinates in pixels relative to the image centre (the controller's belief of
the principal point).
"""

from __future__ import annotations

import math
import time
from typing import NamedTuple, Protocol

import numpy as np

from .fundamental import INVALID, NO_PARALLAX, PairEstimate, pair_epipoles
from .geometry import TARGET, Camera, Pose, epipole
from .measures import EPIPOLES_ONLY, Needs, pnp_pose, scale_error, zoom_shift

NAN = math.nan


def paper_points() -> np.ndarray:
    """The 3D points of the paper's ideal simulation (N = 1100, world frame x, y down, z; m).

    Two fronto-parallel grids beyond the target, 4 m apart in depth so the set is far from planar:
    z = 5 m, x in [-6, 6] every 0.25 m, y in [-1.5, 1.5] every 0.3 m (539 points) and z = 9 m,
    x in [-10, 10] every 0.4 m, y in [-2.5, 2.5] every 0.5 m (561 points). Both planes stay in view
    from the target with focal lengths up to 10 mm, from (2, -7, 30 deg) and from (-6, -16, -10 deg).
    Columns are offset by a few cm so that no point lies in the plane x = 0.
    """
    planes = []
    for z, xs, ys in ((5.0, np.arange(-6.0, 6.01, 0.25), np.arange(-1.5, 1.51, 0.3)),
                      (9.0, np.arange(-10.0, 10.01, 0.4), np.arange(-2.5, 2.51, 0.5))):
        gx, gy = np.meshgrid(xs + 0.03, ys + 0.02)
        planes.append(np.column_stack((gx.ravel(), gy.ravel(), np.full(gx.size, z))))
    return np.vstack(planes)


def rms_distance(pa: np.ndarray, pb: np.ndarray) -> float:
    """RMS of the distances between corresponding image points (N, 2) (px)."""
    return float(np.sqrt(np.mean(np.sum((np.asarray(pa) - np.asarray(pb)) ** 2, axis=1))))


class Reading(NamedTuple):
    """What one control period measured (pixels; NaN where not measured) and what it cost (ms)."""

    e23: float = NAN
    e32: float = NAN
    e12: float = NAN
    e21: float = NAN
    e22ar: float = NAN
    e2ar2: float = NAN
    n12: int = 0
    n23: int = 0
    n22ar: int = 0
    inliers12: int = 0
    inliers23: int = 0
    inliers22ar: int = 0
    #: RMS distance (px) between the current image's points and the same points in the target image
    #: I3: near 0 only at the target (the arrival check of ``controller.stop_image_px``).
    match23_px: float = NAN
    #: The I2-I3 pair has no parallax (a homography explains it, ``fundamental.NO_PARALLAX``):
    #: the current view is near C3 (``controller.step2_entry = "parallax"``).
    no_parallax23: bool = False
    render_ms: float = 0.0
    track_ms: float = 0.0
    estimate_ms: float = 0.0
    problem: str = ""
    #: The camera pose the sensing measured (m, m, rad; NaN unless the law asks for it,
    #: ``measures.Needs.pose``): the true pose under exact sensing, PnP on the known 3D points
    #: otherwise (``measures.pnp_pose``).
    pose_x: float = NAN
    pose_z: float = NAN
    pose_phi: float = NAN
    #: Scale of I2 against I3 about the image centre (``measures.scale_error``; NaN unless the law
    #: asks for it, ``measures.Needs.scale``).
    scale23: float = NAN
    #: Zoom of I2 against I3 and its horizontal shift (px) once the zoom is removed
    #: (``measures.zoom_shift``; with ``scale23``).
    zoom23: float = NAN
    shift23: float = NAN

    def with_pose(self, pose: Pose | None) -> Reading:
        """This reading with the measured pose (NaN where ``pose`` is None)."""
        if pose is None:
            return self
        return self._replace(pose_x=pose.x, pose_z=pose.z, pose_phi=pose.phi)


class SensingFailure(RuntimeError):
    """A sensing problem that ends the run; ``reason`` is the run's ``stop_reason``."""

    def __init__(self, reason: str, message: str):
        super().__init__(message)
        self.reason = reason


class Sensing(Protocol):
    """Measures epipoles among I1 (start), I2 (current), I3 (target) and I2ar (aligned).

    ``needs`` (``measures.Needs``, set by the loop from the law) asks for the measured pose and the
    I2-I3 scale error as well; by default neither is computed.
    """

    needs: Needs

    def start(self, c1: Pose) -> tuple[float, float]:
        """Take I3 at the target and I1 at ``c1``; return the constant epipoles (e13, e31)."""

    def measure(self, c2: Pose) -> Reading:
        """Take I2 at the current pose ``c2`` (true pose; ideal kinds only) and measure."""

    def store_aligned(self) -> None:
        """Keep the last current image as I2ar (end of step 1, eq. 22)."""

    def retarget(self, key) -> tuple[float, float, Reading]:
        """Route runs (``epivs_mj.route``): the next segment. The last current image becomes I1
        and ``key`` (a ``route.Key``) the target I3; returns the new (e13, e31) and the last
        image's reading against the new target. ``SensingFailure("lost_key")`` when the key cannot
        be matched."""

    def target_match_px(self) -> float:
        """RMS distance (px) between the current image's points and the same points in the target
        image I3, NaN where it cannot be known (the arrival check of ``controller.stop_image_px``)."""


def zoom_fields(p2: np.ndarray, p3: np.ndarray) -> dict[str, float]:
    """``Reading`` fields zoom23, shift23 of matched I2, I3 points (``measures.zoom_shift``)."""
    zoom, shift = zoom_shift(p2, p3)
    return {"zoom23": zoom, "shift23": shift}


class ExactSensing:
    """Eqs. (3)-(5) at the true poses: alpha of the true camera, its principal point offset."""

    def __init__(self, camera: Camera, noise_px: float = 0.0, rng: np.random.Generator | None = None,
                 points: np.ndarray | None = None):
        self.camera = camera
        self.scene_points = points  # for ``target_match_px`` only (no image is made of them)
        self.alpha = camera.alpha
        self.x0 = camera.principal_px[0]
        self.noise = noise_px
        self.rng = rng or np.random.default_rng(0)
        self.occlusion = None  # no image: an occlusion has no effect on exact epipoles
        self.needs = EPIPOLES_ONLY
        self.target = TARGET  # C3; a route key's pose on a route (``retarget``)
        self._c1 = self._c2 = self._ar = None

    def _e(self, a: Pose, b: Pose) -> float:
        e = epipole(a, b, self.alpha) + self.x0
        if self.noise > 0.0:
            e += self.noise * float(self.rng.standard_normal())
        return e if math.isfinite(e) else NAN

    def start(self, c1: Pose) -> tuple[float, float]:
        self._c1, self._ar = c1, None
        return self._e(c1, self.target), self._e(self.target, c1)

    def retarget(self, key) -> tuple[float, float, Reading]:
        self.target = key.pose
        e13, e31 = self.start(self._c2)
        return e13, e31, self.measure(self._c2)

    def measure(self, c2: Pose) -> Reading:
        self._c2 = c2
        c1, ar, tgt = self._c1, self._ar, self.target
        moved = math.hypot(c2.x - c1.x, c2.z - c1.z) > 1e-9
        at_target = math.hypot(c2.x - tgt.x, c2.z - tgt.z) <= 1e-9
        r = Reading(
            e23=NAN if at_target else self._e(c2, tgt),
            e32=NAN if at_target else self._e(tgt, c2),
            e12=self._e(c1, c2) if moved else NAN,
            e21=self._e(c2, c1) if moved else NAN,
            no_parallax23=at_target,
        )
        if ar is not None and math.hypot(c2.x - ar.x, c2.z - ar.z) > 1e-9:
            r = r._replace(e22ar=self._e(c2, ar), e2ar2=self._e(ar, c2))
        if self.needs.pose:
            r = r.with_pose(c2)  # exact: the true pose
        if self.needs.scale:
            scale, zoom, shift, match = self._scale(c2)
            r = r._replace(scale23=scale, zoom23=zoom, shift23=shift, match23_px=match)
        return r

    def _scale(self, c2: Pose) -> tuple[float, float, float, float]:
        """``measures.scale_error``, ``zoom_shift`` and the RMS distance of the noiseless
        pinhole images of the scene's points at ``c2`` and at the target."""
        if self.scene_points is None:
            return NAN, NAN, NAN, NAN
        ua, va = self.camera.project(c2, self.scene_points)
        ub, vb = self.camera.project(self.target, self.scene_points)
        both = va & vb
        if not both.any():
            return NAN, NAN, NAN, NAN
        pa, pb = ua[both], ub[both]
        return (scale_error(pa, pb), *zoom_shift(pa, pb), rms_distance(pa, pb))

    def store_aligned(self) -> None:
        self._ar = self._c2

    def target_match_px(self) -> float:
        """RMS distance (px) between the scene's points seen from the current pose and from the
        target (the noiseless pinhole images; NaN without points or common points). Computed on
        demand, at the law's stop, so that exact sensing keeps its per-period cost."""
        if self.scene_points is None or self._c2 is None:
            return NAN
        ua, va = self.camera.project(self._c2, self.scene_points)
        ub, vb = self.camera.project(self.target, self.scene_points)
        both = va & vb
        return rms_distance(ua[both], ub[both]) if both.any() else NAN


class PointsSensing:
    """The paper's simulation: noisy pinhole projections of fixed 3D points, 8-point F, epipoles.

    Args:
        camera: the true camera (focal, pixel size, principal point offset, image size).
        points: (N, 3) world points (x, y down, z) in the target frame.
        noise_px: std of the Gaussian noise added to every image point (px).
        method: "8point" (the paper's), "ransac", "lmeds", "magsac" or "planar" (with alpha_e).
    """

    def __init__(self, camera: Camera, points: np.ndarray, noise_px: float = 0.0,
                 rng: np.random.Generator | None = None, method: str = "8point",
                 min_points: int = 8, alpha_e: float = math.nan):
        self.camera = camera
        self.points = np.asarray(points, dtype=float)
        self.noise = noise_px
        self.rng = rng or np.random.default_rng(0)
        self.method = method
        self.alpha_e = alpha_e  # the believed alpha of ``method = "planar"``
        self.min_points = max(8, min_points)
        self.occlusion = None  # a faults.Occlusion, set by the loop
        self.needs = EPIPOLES_ONLY
        self.target = TARGET  # C3; a route key's pose on a route (``retarget``)
        self._i1 = self._i3 = self._i2 = self._ar = None
        self._c2: Pose | None = None
        self._match = NAN

    def image(self, pose: Pose) -> tuple[np.ndarray, np.ndarray]:
        """Noisy image points (N, 2) and their visibility mask at ``pose``."""
        uv, vis = self.camera.project(pose, self.points)
        if self.noise > 0.0:
            uv = uv + self.noise * self.rng.standard_normal(uv.shape)
        if self.occlusion is not None:
            vis = self.occlusion.mask(uv, vis)
        return uv, vis

    @staticmethod
    def _matched(a: tuple[np.ndarray, np.ndarray],
                 b: tuple[np.ndarray, np.ndarray]) -> tuple[np.ndarray, np.ndarray]:
        """Positions (M, 2) in two images of the points visible in both."""
        both = a[1] & b[1]
        return a[0][both], b[0][both]

    def _pair(self, pa: np.ndarray, pb: np.ndarray) -> PairEstimate:
        if len(pa) < self.min_points:
            return PairEstimate(NAN, NAN, len(pa), 0, False, "too few correspondences")
        return pair_epipoles(pa, pb, self.method, alpha=self.alpha_e)

    def start(self, c1: Pose) -> tuple[float, float]:
        self._i3 = self.image(self.target)
        self._i1 = self.image(c1)
        self._ar = None
        if self._i3[1].sum() < self.min_points:
            raise SensingFailure("too_few_features", "the target image sees too few points")
        if self._i1[1].sum() < self.min_points:
            raise SensingFailure("too_few_features", "the initial image sees too few points")
        p13 = self._pair(*self._matched(self._i1, self._i3))
        if not p13.valid:
            raise SensingFailure("degenerate_geometry", f"I1-I3: {p13.reason}")
        return p13.e_ab, p13.e_ba

    def retarget(self, key) -> tuple[float, float, Reading]:
        self.target = key.pose
        self._i3 = self.image(key.pose)
        self._i1, self._ar = self._i2, None
        p13 = self._pair(*self._matched(self._i1, self._i3))
        if not p13.valid and p13.reason != NO_PARALLAX:  # no parallax: the key is a turn away
            raise SensingFailure("lost_key", f"key {key.index}: I1-I3 ({p13.n} correspondences): "
                                 f"{p13.reason}")
        return p13.e_ab, p13.e_ba, self._read(time.perf_counter())

    def measure(self, c2: Pose) -> Reading:
        t0 = time.perf_counter()
        self._i2 = self.image(c2)
        self._c2 = c2
        return self._read(t0)

    def _read(self, t0: float) -> Reading:
        """The reading of the current image ``_i2`` (``t0``: when it was taken)."""
        t1 = time.perf_counter()
        p2, p3 = self._matched(self._i2, self._i3)  # for the I2-I3 pair and the arrival check
        p23 = self._pair(p2, p3)
        p12 = self._pair(*self._matched(self._i1, self._i2))
        par = self._pair(*self._matched(self._i2, self._ar)) if self._ar is not None else INVALID
        t2 = time.perf_counter()
        problem = "" if p23.valid else f"I2-I3: {p23.reason}"
        match = self._match = rms_distance(p2, p3) if len(p2) else NAN
        r = Reading(
            e23=p23.e_ab, e32=p23.e_ba, e12=p12.e_ab, e21=p12.e_ba, e22ar=par.e_ab, e2ar2=par.e_ba,
            n12=p12.n, n23=p23.n, n22ar=par.n,
            inliers12=p12.inliers, inliers23=p23.inliers, inliers22ar=par.inliers, match23_px=match,
            no_parallax23=p23.reason == NO_PARALLAX, render_ms=(t1 - t0) * 1e3,
            estimate_ms=(t2 - t1) * 1e3, problem=problem,
        )
        if self.needs.pose:
            uv, vis = self._i2
            r = r.with_pose(pnp_pose(self.points[vis], uv[vis], self.needs.alpha_e))
        if self.needs.scale:
            r = r._replace(scale23=scale_error(p2, p3), **zoom_fields(p2, p3))
        return r

    def store_aligned(self) -> None:
        self._ar = self._i2

    def target_match_px(self) -> float:
        """The ``match23_px`` of the last ``measure``."""
        return self._match

"""Points sensing: the paper's simulation. Fixed 3D points are projected by the true pinhole
camera, with Gaussian noise of ``noise_px`` on every image point; points behind the camera or
outside the image are dropped; F by the 8-point algorithm; epipoles from F."""

from __future__ import annotations

import math
import time

import numpy as np

from epivs_mj.geometry import TARGET, Camera, Pose
from epivs_mj.sensing.reading import (
    NAN,
    Failure,
    Reading,
    SensingFailure,
    TargetView,
    believed_view,
    problem_of,
    rms_distance,
    zoom_fields,
)
from epivs_mj.vision.fundamental import INVALID, NO_PARALLAX, PairEstimate, pair_epipoles
from epivs_mj.vision.measures import EPIPOLES_ONLY, pnp_pose, scale_error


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


class PointsSensing:
    """The paper's simulation: noisy pinhole projections of fixed 3D points, 8-point F, epipoles.

    Args:
        camera: the true camera (focal, pixel size, principal point offset, image size).
        points: (N, 3) world points (x, y down, z) in the target frame.
        noise_px: std of the Gaussian noise added to every image point (px).
        method: "8point" (the paper's), "ransac", "lmeds", "magsac" or "planar" (with alpha_e).
    """

    #: Nothing of the machine can fail under an ideal sensing (``Sensing.incidents``).
    incidents: tuple[str, ...] = ()
    worker_restarts = 0

    def __init__(self, camera: Camera, points: np.ndarray, noise_px: float = 0.0,
                 rng: np.random.Generator | None = None, method: str = "8point",
                 min_points: int = 8, alpha_e: float = math.nan, believed: Camera | None = None):
        self.camera = camera
        self.believed = believed or camera  # the law's camera: the search's rule (``view``)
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

    def take_target(self, c1: Pose) -> None:
        """Take I3 (its noise drawn now, as ``start`` would, before I1's)."""
        self._i3 = self.image(self.target)
        if self._i3[1].sum() < self.min_points:
            raise SensingFailure(Failure.TOO_FEW_FEATURES, "the target image sees too few points")

    def view(self, c2: Pose) -> TargetView:
        """``reading.believed_view`` of the points: the same rule as exact sensing's, less the
        points an occlusion (``faults.occlusion_box``) hides in the current image."""
        pts = self.points
        if self.occlusion is not None:
            uv, vis = self.camera.project(c2, pts)
            pts = pts[self.occlusion.mask(uv, vis) | ~vis]  # hidden: in view and under the box
        return believed_view(self.believed, c2, self.target, pts, self.min_points)

    def start_here(self, c2: Pose) -> tuple[float, float, Reading]:
        e13, e31 = self.start(c2)
        return e13, e31, self.measure(c2)

    def start(self, c1: Pose) -> tuple[float, float]:
        """Take I3 (unless ``take_target`` took it) and I1 at ``c1``; (e13, e31)."""
        if self._i3 is None:
            self.take_target(c1)
        self._i1 = self.image(c1)
        self._ar = None
        if self._i1[1].sum() < self.min_points:
            raise SensingFailure(Failure.TOO_FEW_FEATURES, "the initial image sees too few points")
        p13 = self._pair(*self._matched(self._i1, self._i3))
        if not p13.valid:
            raise SensingFailure(Failure.DEGENERATE_GEOMETRY, f"I1-I3: {p13.reason}")
        return p13.e_ab, p13.e_ba

    def retarget(self, key) -> tuple[float, float, Reading]:
        self.target = key.pose
        self._i3 = self.image(key.pose)
        self._i1, self._ar = self._i2, None
        p13 = self._pair(*self._matched(self._i1, self._i3))
        if not p13.valid and p13.reason != NO_PARALLAX:  # no parallax: the key is a turn away
            raise SensingFailure(Failure.LOST_KEY, f"key {key.index}: I1-I3 ({p13.n} correspondences): "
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
            estimate_ms=(t2 - t1) * 1e3, problem=problem, kind=problem_of(p23),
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

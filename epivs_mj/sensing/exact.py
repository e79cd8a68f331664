"""Exact sensing: eqs. (3)-(5) at the true poses with the true camera (its alpha_x and principal
point offset), plus optional Gaussian noise on each epipole (the paper's ideal simulation)."""

from __future__ import annotations

import math

import numpy as np

from epivs_mj.geometry import TARGET, Camera, Pose, epipole
from epivs_mj.sensing.reading import NAN, Reading, TargetView, believed_view, rms_distance
from epivs_mj.vision.measures import EPIPOLES_ONLY, scale_error, zoom_shift


class ExactSensing:
    """Eqs. (3)-(5) at the true poses: alpha of the true camera, its principal point offset."""

    #: Nothing of the machine can fail under an ideal sensing (``Sensing.incidents``).
    incidents: tuple[str, ...] = ()
    worker_restarts = 0

    def __init__(self, camera: Camera, noise_px: float = 0.0, rng: np.random.Generator | None = None,
                 points: np.ndarray | None = None, believed: Camera | None = None):
        self.camera = camera
        self.believed = believed or camera  # the law's camera: the search's rule (``view``)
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

    def take_target(self, c1: Pose) -> None:
        """Nothing to take: the target's pose is known."""

    def view(self, c2: Pose) -> TargetView:
        """``reading.believed_view`` of the scene's points (enough, without them: no search)."""
        if self.scene_points is None:
            return TargetView(enough=True)
        return believed_view(self.believed, c2, self.target, self.scene_points, 8)

    def start_here(self, c2: Pose) -> tuple[float, float, Reading]:
        e13, e31 = self.start(c2)
        return e13, e31, self.measure(c2)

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

"""Rendered sensing: MuJoCo onboard images through the vision pipeline to measured epipoles.

``RenderedSensing`` implements ``sensing.Sensing`` for ``sensing = "rendered"`` on the mujoco
plant. Only images are used: the true pose handed to ``measure`` is ignored.

* start: render I3 at the target (the robot is moved there, then reset at C1, so the plant is
  exactly as after a fresh reset at C1), render I1; detect and identify the corners of both; e13,
  e31 from the I1-I3 pair, matched by corner identity (``vision.identify``).
* measure: render I2, track the corners from the previous frame (``vision.front``: the coded
  ``vision.Tracker`` or the generic ``vision.generic.GenericTracker``; Lucas-Kanade,
  forward-backward check, re-detection and re-identification of lost corners); pairs by identity
  I2-I3 (e23, e32), I1-I2 (e12, e21) and, after ``store_aligned``, I2-I2ar (e22ar, e2ar2).
* frames one ahead: with a latency of a control period or more (and a process allowed to start
  one, ``render_worker.available``) every image comes from a ``render_worker.RenderWorker``; the
  loop hands ``ahead`` the next frame's state before each ``measure``, which then reads the frame
  rendered meanwhile (``render_ms`` is the wait for it). The images, and so the numbers, are the
  same as rendered in-process.
* a render worker that dies (``render_worker.RenderWorkerDied``: killed, e.g. by the OOM killer)
  is replaced by a fresh one that renders the frames in flight again (``RenderWorker.replacement``),
  at most ``MAX_RESTARTS`` times in a run; after that, or when no fresh one starts, frames are
  rendered in this process. Either way the images are the same, so log.csv is too (no random draw
  depends on it); each death leaves one line in ``incidents`` and a fresh worker counts in
  ``worker_restarts`` (metrics.json's ``faults``).
* ``camera.noise_px`` adds Gaussian noise to the corner positions fed to F (each image's points are
  drawn once: I1, I3 and I2ar when stored, I2 every period), not to the tracker's state.

Guards: a pair with fewer than ``vision.min_corners`` correspondences, a degenerate or invalid F,
or an epipole that jumps more than ``vision.max_jump_px`` from the pair's previous estimate (valid
F, accepted or not, so that one outlier costs at most two periods) gives NaN epipoles for that pair
and a short ``Reading.problem``; the controller holds its command on NaN. Fewer than
``min_corners`` tracked corners in the current image raise ``SensingFailure(Failure.LOST_FEATURES)``.
"""

from __future__ import annotations

import math
import os
import time
from typing import NamedTuple

import cv2
import numpy as np

from epivs_mj.config import auto
from epivs_mj.config.scenario import Scenario, descriptors_of, estimator_of, features_of
from epivs_mj.geometry import TARGET, Pose
from epivs_mj.sensing.reading import (
    Failure,
    Reading,
    SensingFailure,
    TargetView,
    median_distance,
    problem_of,
    rms_distance,
    zoom_fields,
)
from epivs_mj.vision.detection import centred
from epivs_mj.vision.front import front_of
from epivs_mj.vision.fundamental import NO_PARALLAX, PairEstimate, pair_epipoles
from epivs_mj.vision.measures import EPIPOLES_ONLY, pnp_pose, scale_error
from epivs_mj.vision.params import VisionParams
from epivs_mj.world import render_worker
from epivs_mj.world.render_worker import RenderWorker, RenderWorkerDied, RenderWorkerError

NAN = math.nan
#: Render workers started in a run to replace one that died; a further death renders in-process.
MAX_RESTARTS = 3

# OpenCV takes as many threads as Mesa's llvmpipe (LP_NUM_THREADS, which sweeps with several workers
# set to 1; 2 otherwise): the stages run one after the other, and LK, corner detection and
# refinement split over points, so the numbers are the same with 1 or 2 threads (log.csv identical).
cv2.setNumThreads(int(os.environ.get("LP_NUM_THREADS", "2")))


def params_of(scn: Scenario) -> VisionParams:
    """Corner pipeline settings from the scenario's ``[vision]``; the codes of its ``scene``."""
    v = scn.vision
    return VisionParams(lk_window_px=v.lk_window_px, lk_levels=v.lk_levels,
                        lk_iterations=v.lk_iterations, lk_eps_px=v.lk_eps_px,
                        lk_predict=v.lk_predict, fb_max_px=v.fb_max_px,
                        redetect_every=v.redetect_every, layout=scn.scene,
                        descriptors=descriptors_of(scn))


def no_parallax_px(scn: Scenario) -> float:
    """The homography residual (RMS px) below which a pair has no parallax for ``scn``:
    ``vision.no_parallax_px``, "auto" resolved (``auto.no_parallax_px``)."""
    return auto.no_parallax_px(scn.vision.no_parallax_px, scn.camera.noise_px)


def believed_undistortion(scn: Scenario):
    """For ``vision.undistort = "believed"``: a function that takes centre-relative points (N, 2)
    seen through the lens ``controller.distortion`` to where the believed pinhole (focal length
    ``controller.focal_mm`` / ``pixel_um``, the principal point at the centre) puts them; None
    for ``"none"`` (the points go to F as they are seen)."""
    if scn.vision.undistort != "believed" or not any(scn.controller.distortion):
        return None
    from epivs_mj.world.lens import undistort_points

    a = scn.controller.alpha_e
    c = ((scn.camera.width - 1) / 2.0, (scn.camera.height - 1) / 2.0)
    k = np.array([[a, 0.0, c[0]], [0.0, a, c[1]], [0.0, 0.0, 1.0]])
    dist = np.asarray(scn.controller.distortion, dtype=float)
    return lambda p: undistort_points(p + c, k, dist) - c


class Corners(NamedTuple):
    """One image's identified corners: ids (N,) ascending and their centre-relative positions
    (N, 2) (px, with the camera's noise)."""

    ids: np.ndarray
    pts: np.ndarray

    @staticmethod
    def empty() -> Corners:
        return Corners(np.empty(0, dtype=int), np.empty((0, 2)))

    def matched(self, other: Corners) -> tuple[np.ndarray, np.ndarray]:
        """Positions (M, 2) in self and in other of the ids both hold, by ascending id."""
        _, ia, ib = np.intersect1d(self.ids, other.ids, assume_unique=True, return_indices=True)
        return self.pts[ia], other.pts[ib]


class RenderedSensing:
    """Epipoles from rendered onboard images of the MuJoCo plant (``plant.render("onboard")``).

    Args:
        scn: the scenario (``camera`` for image size and noise, ``vision`` for the pipeline).
        plant: a ``MujocoPlant`` (``reset``, ``render``).
        rng: the run's generator, for the image-point noise.
        worker: the render worker (``render_worker.for_scenario``; "auto" starts one here), or
            None to render in-process; ``close`` stops it.
    """

    def __init__(self, scn: Scenario, plant, rng: np.random.Generator,
                 worker: RenderWorker | None | str = "auto"):
        self.plant = plant
        self.cam = scn.camera.camera
        self.noise = scn.camera.noise_px
        self.vision = scn.vision
        self.estimator = estimator_of(scn)
        self.alpha_e = scn.controller.alpha_e  # the belief the planar estimator uses
        self.rng = rng
        #: ``vision.undistort = "believed"``: centre-relative points through the believed lens.
        self.undistort = believed_undistortion(scn)
        self.prm = params_of(scn)
        #: What the images are matched by (``vision.features``): "coded" or a generic detector.
        self.features = features_of(scn)
        self.generic = self.features != "coded"
        self.front = front_of(self.features, self.prm)  # ``tracker`` too, for the video
        self.min_n = max(8, scn.vision.min_corners)
        self.planar_px = no_parallax_px(scn)
        self._i1 = self._i3 = self._i2 = Corners.empty()
        self._i1k = self._i12 = Corners.empty()  # I1's and I2's points for the I1-I2 pair
        self._ar: Corners | None = None
        self._last: dict[str, tuple[float, float]] = {}
        self._first = False
        self._taken = False  # I3 taken (``take_target``)
        self._match = NAN
        self.needs = EPIPOLES_ONLY  # set by the loop from the law (``measures.Needs``)
        self.worker = render_worker.for_scenario(scn, plant.timestep) if worker == "auto" else worker
        #: The control period (s) and the periods ``ahead`` has started: the sim time of the period
        #: (the loop calls ``ahead`` once each, from t = 0), which ``incidents`` name.
        self._period_s = round(1.0 / (scn.camera.rate_hz * plant.timestep)) * plant.timestep
        self._periods = 0
        self._cv_threads = cv2.getNumThreads()
        if self.worker is not None:  # the worker renders on the other core (render_worker)
            cv2.setNumThreads(1)
        #: ``ahead(qpos)``, when frames are rendered one ahead in the worker (the loop calls it with
        #: the next frame's state before each ``measure``); None otherwise.
        self.ahead = self._ahead if self.worker is not None else None
        self._now: int | None = None  # the worker's ticket of the frame the next measure reads
        self._next: int | None = None  # and of the frame after it
        #: The target image I3 (RGB), when it is given (a route key) rather than rendered at C3.
        self.target_image: np.ndarray | None = None
        self.incidents: list[str] = []  # ``Sensing.incidents``
        self.worker_restarts = 0

    # -- helpers -----------------------------------------------------------------------------

    @property
    def tracker(self):
        """The current image's tracks (``ids``, ``pts``): the front end's."""
        return self.front

    def _measured(self, ids: np.ndarray, pts: np.ndarray) -> Corners:
        """Centre-relative corner positions with the camera's Gaussian noise (drawn in the given
        order), sorted by id."""
        p = centred(np.asarray(pts, dtype=float).reshape(-1, 2), self.cam.width, self.cam.height)
        if self.noise > 0.0 and len(p):
            p = p + self.noise * self.rng.standard_normal(p.shape)
        if self.undistort is not None and len(p):
            p = self.undistort(p)
        order = np.argsort(ids, kind="stable")
        return Corners(np.asarray(ids)[order], p[order])

    def _take_first(self) -> None:
        """I1's points for the I1-I2 pair, ``_i1k``: ``_i1``, or on generic features I1's own
        features (``front.first12``), which the current tracks are relinked to by descriptor."""
        self._i1k = self._measured(*self.front.first12()) if self.generic else self._i1

    def _take_current(self) -> None:
        """The current image's points: ``_i2`` (the tracks, for I3), and ``_i12`` for the pair
        with I1's ``_i1k`` (the same, but on generic features the tracks that hold an I1 feature
        matched by descriptor: ``front.tracks12``)."""
        self._i2 = self._measured(self.front.ids, self.front.pts)
        self._i12 = self._measured(*self.front.tracks12()) if self.generic else self._i2

    def _pair(self, name: str, pa: np.ndarray, pb: np.ndarray) -> PairEstimate:
        """Epipoles (e_ab, e_ba) of matched positions (``Corners.matched``), with the guards of
        the module."""
        n = len(pa)
        if n < self.min_n:
            return PairEstimate(NAN, NAN, n, 0, False, f"{n} correspondences < {self.min_n}")
        est = pair_epipoles(pa, pb, self.estimator, self.vision.ransac_px, self.planar_px,
                            alpha=self.alpha_e)
        if not est.valid:
            return est
        prev = self._last.get(name)
        self._last[name] = (est.e_ab, est.e_ba)
        lim = self.vision.max_jump_px
        if prev is not None and max(abs(est.e_ab - prev[0]), abs(est.e_ba - prev[1])) > lim:
            return est._replace(e_ab=NAN, e_ba=NAN, valid=False, reason=f"jump > {lim:g} px")
        return est

    def _render(self) -> np.ndarray:
        """The onboard image of the plant's state now (in the worker, if there is one)."""
        if self.worker is not None:
            t = self._clock()
            ticket = self._with_worker(lambda w: w.submit(self.plant.qpos()), t)
            image = self._with_worker(lambda w: w.result(ticket), t)
            if image is not None:
                return self._painted(image)
        return self.plant.render("onboard")

    def _clock(self) -> float:
        """The sim time of the loop's current period (0 before the first ``ahead``)."""
        return max(0, self._periods - 1) * self._period_s

    def _with_worker(self, call, t: float):
        """``call(self.worker)``; when the worker has died, ``_replace`` it and call again (the
        frames in flight are in flight in the fresh one). None once frames are rendered in-process."""
        while self.worker is not None:
            try:
                return call(self.worker)
            except RenderWorkerDied as exc:
                self._replace(exc, t)
        return None

    def _replace(self, exc: RenderWorkerDied, t: float) -> None:
        """The render worker died at sim time ``t`` (the period's): a fresh one takes over, or
        (restarts used up, none starts) this process renders from now on; one line in
        ``incidents`` says which. The dead one is reaped and its shared memory freed."""
        from epivs_mj.world.rendering import RenderBackendError

        dead, fresh, why = self.worker, None, f"{MAX_RESTARTS} restarts used"
        if self.worker_restarts < MAX_RESTARTS:
            try:
                fresh = dead.replacement()
            except (RenderWorkerError, RenderBackendError) as err:
                why = "no fresh worker: " + (str(err).strip().splitlines() or [type(err).__name__])[0]
        dead.close()
        self.worker = fresh
        if fresh is not None:
            self.worker_restarts += 1
            took = f"a fresh render worker took over (restart {self.worker_restarts} of {MAX_RESTARTS})"
        else:
            took = f"frames are rendered in the main process from now on ({why})"
            self._now = self._next = None
            self.ahead = None
            cv2.setNumThreads(self._cv_threads)
        self.incidents.append(f"render worker died at t = {t:.3f} s, {exc.how}: {took}")

    def _painted(self, image: np.ndarray) -> np.ndarray:
        occ = self.plant.occlusion  # as ``plant.render`` paints it, at the time of the measure
        return image if occ is None else occ.paint(image)

    def _ahead(self, qpos: np.ndarray) -> None:
        """Start rendering the next frame (state ``qpos``); the one before becomes the current.
        (The plant is a period ahead here.) Nothing once frames are rendered in-process."""
        self._periods += 1
        t = self._clock()
        if self._now is not None:  # a frame no measure read (dropped): let it go
            now = self._now
            self._with_worker(lambda w: w.result(now), t)
        ticket = self._with_worker(lambda w: w.submit(qpos), t)
        self._now, self._next = (None, None) if self.worker is None else (self._next, ticket)

    def _frame(self) -> np.ndarray:
        """The current image: the frame rendered during the last period when there is one
        (``ahead``), else rendered now."""
        img = None
        if self._now is not None:  # rendered during the last period (render_ms: the wait for it)
            now, self._now = self._now, None
            img = self._with_worker(lambda w: w.result(now), self._clock())
            img = None if img is None else self._painted(img)
        return self._render() if img is None else img

    def close(self) -> None:
        """Stop the render worker, if any."""
        if self.worker is not None:
            self.worker.close()
            cv2.setNumThreads(self._cv_threads)

    # -- the Sensing protocol ----------------------------------------------------------------

    def take_target(self, c1: Pose) -> None:
        """Render I3 at the target (or take ``target_image``), the plant reset at ``c1`` after;
        ``TOO_FEW_FEATURES`` when it has fewer than ``min_corners`` identified corners."""
        if self.target_image is None:
            self.plant.reset(TARGET)
            with self.plant.target_light():
                i3 = self._measured(*self.front.target(self._render()))
        else:
            i3 = self._measured(*self.front.target(self.target_image))
        self.plant.reset(c1)  # exactly a fresh reset at C1: set_pose resets the whole state
        if len(i3.ids) < self.min_n:
            raise SensingFailure(
                Failure.TOO_FEW_FEATURES, f"the target image I3 has {len(i3.ids)} "
                f"{self.front.points}, fewer than vision.min_corners = {self.min_n}: the patterns "
                "are not in view")
        self._i3 = i3
        self._taken = True

    def start(self, c1: Pose) -> tuple[float, float]:
        """Render I3 at the target (unless ``take_target`` took it) and I1 at ``c1``; return
        (e13, e31) from the I1-I3 pair."""
        if not self._taken:
            self.take_target(c1)
        self.plant.reset(c1)  # exactly a fresh reset at C1: set_pose resets the whole state
        return self._initial(self._render())

    def view(self, c2: Pose) -> TargetView:
        """Render the current image (the frame in flight, if any) and count its identified corners
        that I3 holds too: ``enough`` from ``vision.min_corners`` on (no noise drawn)."""
        del c2
        img = self._frame()
        self.last_image = img
        ids = self.front.view(img)
        known = set(self._i3.ids.tolist())
        shared = [i for i in ids if i in known]
        side = NAN
        if shared:
            pts = centred(np.array([ids[i] for i in shared], dtype=float).reshape(-1, 2),
                          self.cam.width, self.cam.height)
            side = float(np.mean(pts[:, 0]))
        return TargetView(len(shared), side, len(shared) >= self.min_n)

    def start_here(self, c2: Pose) -> tuple[float, float, Reading]:
        """The last ``view``'s image becomes I1 and the first I2 (as ``start`` and the first
        ``measure`` take them at C1)."""
        del c2
        img = self.last_image
        e13, e31 = self._initial(img)
        t0 = time.perf_counter()
        self.front.update(img)
        self._take_current()
        return e13, e31, self._read(t0, t0, time.perf_counter())

    def _initial(self, img: np.ndarray) -> tuple[float, float]:
        """I1 from ``img`` (the tracker starts on it); (e13, e31) from the I1-I3 pair."""
        self.front.start(img)
        self._last = {}
        self._ar = None
        self._first = True
        n = len(self.front)
        if n < self.min_n:
            raise SensingFailure(
                Failure.TOO_FEW_FEATURES, f"the initial image I1 has {n} {self.front.points}, fewer "
                f"than vision.min_corners = {self.min_n}: the patterns are not in view")
        self._i1 = self._measured(self.front.ids, self.front.pts)
        self._take_first()
        shared = len(np.intersect1d(self._i1.ids, self._i3.ids, assume_unique=True))
        if shared < self.min_n:
            raise SensingFailure(
                Failure.TOO_FEW_FEATURES, f"the initial image I1 shares {shared} {self.front.points} with "
                f"the target image I3, fewer than vision.min_corners = {self.min_n}: the patterns "
                "that the target sees are out of view from this start")
        p13 = self._pair("13", *self._i1.matched(self._i3))
        if not p13.valid:
            raise SensingFailure(Failure.DEGENERATE_GEOMETRY, f"I1-I3 ({p13.n} correspondences): "
                                 f"{p13.reason}")
        return p13.e_ab, p13.e_ba

    def retarget(self, key) -> tuple[float, float, Reading]:
        """The next route segment: the current image's corners become I1, the key's image
        (``key.image``, RGB) the target I3; (e13, e31) and the current image's reading against it."""
        self._i3 = self._measured(*self.front.retarget(key.image))
        if self.generic:  # the current tracks were identified against the key: their ids changed
            self._take_current()
        self._i1, self._ar, self._last = self._i2, None, {}
        self._take_first()
        shared = len(np.intersect1d(self._i1.ids, self._i3.ids, assume_unique=True))
        if shared < self.min_n:
            raise SensingFailure(Failure.LOST_KEY, f"key {key.index} shares {shared} {self.front.points} "
                                 f"with the current view, fewer than vision.min_corners = "
                                 f"{self.min_n}")
        p13 = self._pair("13", *self._i1.matched(self._i3))
        if not p13.valid and p13.reason != NO_PARALLAX:  # no parallax: the key is a turn away
            raise SensingFailure(Failure.LOST_KEY, f"key {key.index}: I1-I3 ({p13.n} correspondences): "
                                 f"{p13.reason}")
        self._first = p13.valid
        return p13.e_ab, p13.e_ba, self._read(*([time.perf_counter()] * 3))

    def measure(self, c2: Pose) -> Reading:
        """Render I2 and measure; ``c2`` (the true pose) is not used."""
        del c2
        t0 = time.perf_counter()
        # the current image I2, kept for run videos (epivs_mj.outputs.video)
        img = self.last_image = self._frame()
        t1 = time.perf_counter()
        self.front.update(img)
        t2 = time.perf_counter()
        if len(self.front) < self.min_n:
            raise SensingFailure(
                Failure.LOST_FEATURES, f"the current image tracks {len(self.front)} corners, fewer than "
                f"vision.min_corners = {self.min_n}")
        self._take_current()
        return self._read(t0, t1, t2)

    def _read(self, t0: float, t1: float, t2: float) -> Reading:
        """The reading of the current image's corners ``_i2`` (t0-t2: when it was taken and
        tracked)."""
        p2, p3 = self._i2.matched(self._i3)  # for the I2-I3 pair and the arrival check
        p23 = self._pair("23", p2, p3)
        p12 = self._pair("12", *self._i1k.matched(self._i12))
        par = self._pair("22ar", *self._i2.matched(self._ar)) if self._ar is not None else None
        t3 = time.perf_counter()
        if self._first and not p23.valid:  # the controller cannot start from a NaN e23(0), e32(0)
            raise SensingFailure(Failure.DEGENERATE_GEOMETRY, f"I2-I3 at the start: {p23.reason}")
        self._first = False
        problems = [f"I2-I3: {p23.reason}" if not p23.valid else "",
                    f"I1-I2: {p12.reason}" if not p12.valid else "",
                    f"I2-I2ar: {par.reason}" if par is not None and not par.valid else ""]
        distance = median_distance if self.generic else rms_distance
        match = self._match = distance(p2, p3) if len(p2) else NAN
        r = Reading(
            e23=p23.e_ab, e32=p23.e_ba, e12=p12.e_ab, e21=p12.e_ba,
            n12=p12.n, n23=p23.n, inliers12=p12.inliers, inliers23=p23.inliers, match23_px=match,
            no_parallax23=p23.reason == NO_PARALLAX,
            render_ms=(t1 - t0) * 1e3, track_ms=(t2 - t1) * 1e3, estimate_ms=(t3 - t2) * 1e3,
            problem="; ".join(p for p in problems if p), kind=problem_of(p23, p12, par),
        )
        if par is not None:
            r = r._replace(e22ar=par.e_ab, e2ar2=par.e_ba, n22ar=par.n, inliers22ar=par.inliers)
        if self.needs.pose:  # PnP on the identified corners, whose 3D positions are known
            from epivs_mj.world.corners import pattern_corners
            from epivs_mj.world.layouts import layout

            r = r.with_pose(pnp_pose(pattern_corners(layout(self.prm.layout))[self._i2.ids], self._i2.pts,
                                     self.needs.alpha_e))
        if self.needs.scale:
            r = r._replace(scale23=scale_error(p2, p3), **zoom_fields(p2, p3))
        return r

    def store_aligned(self) -> None:
        """Keep the current image's (noisy) corners as I2ar (end of step 1, eq. 22)."""
        self._ar = self._i2
        self._last.pop("22ar", None)

    def target_match_px(self) -> float:
        """The ``match23_px`` of the last ``measure``."""
        return self._match

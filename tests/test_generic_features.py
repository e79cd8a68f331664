"""Generic image features (``vision.keypoints``) and their tracker (``vision.generic``) on renders of
the lab scene: the detectors see the boards' texture only, never the codes.

Figures measured when the defaults were chosen (640x480, one OpenCV thread): I1-I3 epipole errors
over the starts below, median / max px: SIFT 0.21 / 0.74, AKAZE 0.55 / 1.10 (OpenCV with AKAZE:
4.x, or 5.x contrib); ORB fails (9 to 385 px: it matches the far board only, one plane). Along the
turning drive, I2-I3: SIFT 0.28 / 0.56, AKAZE 0.30 / 0.82.
"""

from __future__ import annotations

import math
from pathlib import Path

import cv2
import numpy as np
import pytest

from epivs_mj.config import auto, scenario
from epivs_mj.geometry import TARGET, Camera, Pose, epipole, fundamental_from_poses
from epivs_mj.vision.detection import centred, gray
from epivs_mj.vision.fundamental import pair_epipoles, sampson_errors
from epivs_mj.vision.generic import FRESH, GenericParams, GenericTracker, opponent
from epivs_mj.vision.keypoints import (
    KINDS,
    FeatureParams,
    available,
    defaults,
    detect,
    detect_orb,
    detect_sift,
    distances,
    match,
)
from epivs_mj.vision.params import VisionParams

CAM = Camera(640, 480, 6.0, 10.0)
#: Starts 1.2-3.2 m from the target (each sees the far board and the two near ones of I3).
STARTS = [Pose(-1.0, -3.0, 0.0), Pose(1.0, -2.5, -0.2), Pose(0.3, -1.2, 0.1), Pose(-0.5, -2.0, 0.15)]
#: Starts 45 deg off the target's axis, 1.5-1.7 m out: their I1-I3 SIFT matches gather on the far
#: board and one near one, where a general F put the epipoles up to 9.6 px off.
WIDE = [Pose(-0.9, -1.2, math.radians(-44.87)), Pose(1.2, -1.2, math.radians(45.0))]
#: A turning drive: 0.22 m forward and 0.25 rad, 19 px of image motion a frame.
DRIVE = [Pose(-0.5 + 0.1 * t, -2.0 + 0.2 * t, 0.15 - 0.25 * t) for t in np.linspace(0.0, 1.0, 10)]


def _kinds():
    return [pytest.param(k, marks=[] if available(k) else
                         [pytest.mark.skip(reason=f"no {k} in this OpenCV build")]) for k in KINDS]


def _lab_tracker(kind: str) -> GenericTracker:
    """The tracker of ``kind`` on the lab's "auto" descriptors, the opponent channels."""
    return GenericTracker(kind, VisionParams(descriptors=auto.descriptors(auto.AUTO, True)))


def _tracker(kind: str) -> GenericTracker:
    """The tracker of ``kind``: SIFT and AKAZE on grey descriptors, as their defaults were chosen;
    ORB on the lab's (on the luma its matches mix up the squares that repeat their grey pattern:
    I1-I3 epipoles up to 5000 px off)."""
    return _lab_tracker(kind) if kind == "orb" else GenericTracker(kind)


@pytest.fixture(scope="module")
def renders():
    """{"target": I3, "starts": [I1...], "drive": [frames...]} of the lab scene."""
    from epivs_mj.world.plant_mujoco import MujocoPlant

    plant = MujocoPlant(CAM)

    def at(p: Pose) -> np.ndarray:
        plant.reset(p)
        return plant.render("onboard")

    try:
        yield {"target": at(TARGET), "starts": [at(p) for p in STARTS], "drive": [at(p) for p in DRIVE],
               "wide": [at(p) for p in WIDE]}
    finally:
        plant.close()


def _held(tr: GenericTracker) -> tuple[np.ndarray, np.ndarray]:
    """Centre-relative positions of the tracks that hold I3 ids, and of their I3 features."""
    held = tr.ids < FRESH
    p = centred(tr.pts[held], CAM.width, CAM.height)
    q = centred(tr.target_pts[tr.ids[held]], CAM.width, CAM.height)
    return p, q


def _errors(p: np.ndarray, q: np.ndarray, a: Pose, b: Pose) -> tuple[float, float]:
    est = pair_epipoles(p, q, "magsac", 1.0, 0.5)
    return abs(est.e_ab - epipole(a, b, CAM.alpha)), abs(est.e_ba - epipole(b, a, CAM.alpha))


@pytest.mark.parametrize("kind", _kinds())
def test_initial_epipoles_from_identities(renders, kind):
    """I1-I3 epipoles from the pairs by identity, within 1.5 px median of eqs. (3)-(5)."""
    tr = _tracker(kind)
    assert tr.take_target(renders["target"]) > 300
    errs = []
    for pose, img in zip(STARTS, renders["starts"], strict=True):
        tr.start(img)
        p, q = _held(tr)
        assert len(p) >= 30 and tr.n_matched_target == len(p)
        assert len(np.unique(tr.ids)) == len(tr)  # an I3 id is held once at most
        errs += _errors(p, q, pose, TARGET)
    assert np.median(errs) <= 1.5, errs
    assert max(errs) <= 3.0, errs


def test_auto_estimator_takes_planar_motion_at_wide_starts(renders):
    """vision.estimator = "auto" on generic features is the planar estimator (2 parameters): at
    the wide starts, on the lab's SIFT defaults (opponent descriptors), its I1-I3 epipoles are
    within 1.5 px (e13) and 3 px (e31, 450-600 px out) of eqs. (3)-(5); MAGSAC++ put them 3.7 and
    9.6 px off. The coded corners keep MAGSAC++."""
    lab = Path(__file__).parents[1] / "scenarios/rendered/lab_direct.toml"
    assert scenario.estimator_of(scenario.load(lab)) == "magsac"
    method = scenario.estimator_of(scenario.load(lab, ["vision.features=sift"]))
    assert method == "planar"
    tr = _lab_tracker("sift")
    tr.take_target(renders["target"])
    for pose, img in zip(WIDE, renders["wide"], strict=True):
        tr.start(img)
        p, q = _held(tr)
        est = pair_epipoles(p, q, method, 1.0, 0.5, alpha=CAM.alpha)
        assert abs(est.e_ab - epipole(pose, TARGET, CAM.alpha)) <= 1.5, est
        assert abs(est.e_ba - epipole(TARGET, pose, CAM.alpha)) <= 3.0, est


@pytest.mark.parametrize("kind", _kinds())
def test_drive_keeps_identities(renders, kind):
    """Along a turning drive the I3 holders stay on their I3 features (the analytic F's residual)
    and the I2-I3 epipoles stay within a few px of eqs. (3)-(5)."""
    frames = renders["drive"]
    tr = _tracker(kind)
    tr.take_target(renders["target"])
    tr.start(frames[0])
    first = set(tr.ids.tolist())
    errs = []
    for pose, img in zip(DRIVE[1:], frames[1:], strict=True):
        tr.update(img)
        p, q = _held(tr)
        assert len(p) >= 30
        assert len(np.unique(tr.ids)) == len(tr)
        res = np.abs(sampson_errors(fundamental_from_poses(pose, TARGET, CAM), p, q))
        assert np.mean(res < 2.0) >= 0.95, np.percentile(res, [50, 95])
        errs += _errors(p, q, pose, TARGET)
        assert 0.5 <= tr.inlier_ratio <= 1.0
    assert np.median(errs) <= 1.5 and max(errs) <= 3.0, errs
    assert len(first & set(tr.ids.tolist())) >= 30  # I1-I2 pairs by id remain


def test_deterministic(renders):
    """Two runs on the same images give the same ids and positions."""
    def run() -> tuple[np.ndarray, np.ndarray]:
        tr = GenericTracker("sift")
        tr.take_target(renders["target"])
        tr.start(renders["drive"][0])
        for img in renders["drive"][1:5]:
            tr.update(img)
        return tr.ids.copy(), tr.pts.copy()

    (ia, pa), (ib, pb) = run(), run()
    assert np.array_equal(ia, ib) and np.array_equal(pa, pb)


def test_blank_image_has_no_features(renders):
    """A flat image: no features and no exception, whatever the step."""
    blank = np.full((CAM.height, CAM.width, 3), 128, np.uint8)
    for kind in KINDS:
        if available(kind):
            assert len(detect(gray(blank), defaults(kind))) == 0
    tr = GenericTracker("sift")
    assert tr.take_target(blank) == 0
    tr.start(renders["starts"][0])  # nothing to match: every feature has a fresh id
    assert len(tr) > 0 and tr.n_matched_target == 0 and (tr.ids >= FRESH).all()
    tr.update(blank)  # every track lost
    assert len(tr) == 0
    tr.update(blank)
    tr2 = GenericTracker("orb")
    tr2.take_target(renders["target"])
    tr2.start(blank)
    tr2.update(blank)
    assert len(tr2) == 0 and tr2.retarget(blank) == 0


def test_retarget_to_the_current_image(renders):
    """Retargeting to the current frame gives the tracks the new I3 ids at their own positions."""
    frames = renders["drive"]
    tr = GenericTracker("sift")
    tr.take_target(renders["target"])
    tr.start(frames[0])
    tr.update(frames[1])
    m = tr.retarget(frames[1])
    assert m > 300
    p, q = _held(tr)
    assert tr.n_matched_target >= 0.5 * len(tr)
    assert np.median(np.linalg.norm(p - q, axis=1)) < 0.5


def test_match_ratio_and_cross_check():
    """The ratio test drops ambiguous matches; each feature is matched once at most."""
    rng = np.random.default_rng(0)
    db = rng.standard_normal((50, 128)).astype(np.float32)
    da = np.vstack((db[:20] + 0.01, db[:5] + 0.02)).astype(np.float32)  # 5 contested
    prm = defaults("sift")
    ia, ib, d = match(da, db, prm)
    assert len(np.unique(ib)) == len(ib) == 20 and np.all(np.diff(d) >= 0)
    ia, ib, _ = match(da, db, FeatureParams(kind="sift", cross_check=True))
    assert sorted(ib.tolist()) == list(range(20))
    amb = np.vstack((db[:1], db[:1] + 2e-3)).astype(np.float32)  # two equally near candidates
    assert len(match(db[:1] + 1e-3, amb, prm)[0]) == 0


def test_detectors_on_texture(renders):
    """The detectors find texture features with descriptors of their kind."""
    g = gray(renders["target"])
    s = detect_sift(g, defaults("sift"))
    o = detect_orb(g, defaults("orb"))
    assert len(s) > 300 and s.desc.shape == (len(s), 128) and s.desc.dtype == np.float32
    assert len(o) > 300 and o.desc.shape == (len(o), 32) and o.desc.dtype == np.uint8
    assert math.isfinite(float(s.pts.sum()))


@pytest.mark.parametrize("kind", [k for k in KINDS if available(k)])
def test_opponent_descriptors_tell_apart_what_the_luma_cannot(kind):
    """vision.descriptors = "opponent": one texture in two colours of the same luma gives the same
    grey descriptors, and opponent descriptors (luma, then R - G and R + G - 2B) that differ; the
    luma third is the grey descriptor, the keypoints are the same."""
    rng = np.random.default_rng(3)
    tex = cv2.resize(rng.random((24, 32)), (160, 120), interpolation=cv2.INTER_CUBIC).clip(0, 1)
    left, right = np.array([200.0, 50.0, 100.0]), np.array([0.0, 150.0, 110.0])  # luma 100.6 both
    img = np.concatenate([tex[..., None] * left, tex[..., None] * right], axis=1).astype(np.uint8)
    img = cv2.copyMakeBorder(img, 40, 40, 40, 40, cv2.BORDER_CONSTANT, value=0)
    grey_fp = defaults(kind)
    opp_fp = opponent(grey_fp, True)
    g, o = detect(img, grey_fp), detect(img, opp_fp)
    assert np.array_equal(g.pts, o.pts) and len(g) >= 10
    assert o.desc.shape == (len(g), opp_fp.width) and opp_fp.width == 3 * grey_fp.width
    assert np.array_equal(o.desc[:, :grey_fp.width], g.desc)
    half = g.pts[:, 0] < 40 + 160
    pairs = [(i, j) for i in np.flatnonzero(half) for j in np.flatnonzero(~half)
             if np.linalg.norm(g.pts[j] - g.pts[i] - (160, 0)) < 0.5]  # the same texture point
    assert len(pairs) >= 5
    a, b = (np.array(v) for v in zip(*pairs, strict=True))
    d_grey = distances(g.desc[a], g.desc[b], grey_fp.binary)
    d_opp = distances(o.desc[a], o.desc[b], grey_fp.binary)
    assert np.median(d_opp) > 3 * max(np.median(d_grey), 1.0), (d_grey, d_opp)


def test_i1_pairs_are_relinked_by_descriptor_at_each_redetection(renders):
    """``relink12``: the current tracks' keys (``tracks12``) are indices of I1's features
    (``first12``), each held once, and the pairs agree with the analytic F of (C1, C2); without it
    the pairs are by track id from the tracks I1 started."""
    frames = renders["drive"]
    tr = GenericTracker("sift")
    tr.take_target(renders["target"])
    tr.start(frames[0])
    keys1, pts1 = tr.first12()
    assert len(keys1) == len(tr.first) >= len(tr)
    relinked = 0
    for pose, img in zip(DRIVE[1:], frames[1:], strict=True):
        tr.update(img)
        keys, pts = tr.tracks12()
        assert len(np.unique(keys)) == len(keys) >= 30 and keys.max() < len(keys1)
        p = centred(pts1[keys], CAM.width, CAM.height)
        q = centred(pts, CAM.width, CAM.height)
        res = np.abs(sampson_errors(fundamental_from_poses(DRIVE[0], pose, CAM), p, q))
        assert np.mean(res < 2.0) >= 0.95, np.percentile(res, [50, 95])
        relinked += int(tr._since == 0)
    assert relinked >= 2
    old = GenericTracker("sift", settings=GenericParams(relink12=False))
    old.take_target(renders["target"])
    old.start(frames[0])
    ids, pts = old.first12()
    assert np.array_equal(ids, old.ids) and np.array_equal(pts, old.pts)

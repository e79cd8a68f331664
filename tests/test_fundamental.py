"""F estimation: the robust estimators and the Sampson refinement against the analytic epipoles,
and OpenCV failures turned into an invalid estimate."""

import math

import cv2
import numpy as np
import pytest

from epivs_mj.geometry import Camera, Pose, epipole
from epivs_mj.sensing.points import paper_points
from epivs_mj.vision import fundamental

CAM = Camera()
A, B = Pose(0.8, -2.5, math.radians(10.0)), Pose(0.3, -1.0, math.radians(25.0))


def _views(noise: float, seed: int = 0) -> tuple[np.ndarray, np.ndarray]:
    rng = np.random.default_rng(seed)
    pts = paper_points()
    (ua, va), (ub, vb) = CAM.project(A, pts), CAM.project(B, pts)
    ok = va & vb
    return (ua[ok] + noise * rng.standard_normal(ua[ok].shape),
            ub[ok] + noise * rng.standard_normal(ub[ok].shape))


@pytest.mark.parametrize("method", ["8point", "magsac", "ransac", "lmeds"])
def test_estimators_find_the_analytic_epipoles(method):
    pa, pb = _views(0.3)
    est = fundamental.pair_epipoles(pa, pb, method)
    assert est.valid, est.reason
    assert est.e_ab == pytest.approx(epipole(A, B, CAM.alpha), abs=2.0)
    assert est.e_ba == pytest.approx(epipole(B, A, CAM.alpha), abs=2.0)


def test_sampson_refinement_lowers_the_geometric_error():
    pa, pb = _views(0.5, seed=3)
    F0 = fundamental.fundamental_8point(pa, pb)
    F1 = fundamental.refine_sampson(F0, pa, pb)
    e0 = np.mean(fundamental.sampson_errors(F0, pa, pb) ** 2)
    e1 = np.mean(fundamental.sampson_errors(F1, pa, pb) ** 2)
    assert e1 < e0
    assert np.linalg.matrix_rank(F1, tol=1e-9 * np.linalg.norm(F1)) == 2


def test_opencv_assertion_is_an_invalid_estimate_not_an_exception(monkeypatch):
    def boom(*args, **kwargs):
        raise cv2.error("USAC: !model.empty()")

    monkeypatch.setattr(fundamental.cv2, "findFundamentalMat", boom)
    pa, pb = _views(0.0)
    est = fundamental.pair_epipoles(pa, pb, "magsac")
    assert not est.valid and est.reason == "degenerate F" and math.isnan(est.e_ab)


def test_a_homography_pair_is_refused():
    pa, _ = _views(0.0)
    H = np.array([[1.02, 0.01, 3.0], [-0.01, 0.99, -2.0], [1e-5, 0.0, 1.0]])
    q = np.column_stack([pa, np.ones(len(pa))]) @ H.T
    est = fundamental.pair_epipoles(pa, q[:, :2] / q[:, 2:], "magsac")
    assert not est.valid and "homography" in est.reason


def test_a_pair_without_parallax_is_reported_as_such():
    """Near C3 (2 mm away, turned 5 deg) a homography explains I2-I3 (0.1 px of parallax): the
    pair is invalid with the reason NO_PARALLAX, and PointsSensing flags no_parallax23 (the
    controller's step2_entry = "parallax"); from 1 m away it is valid and unflagged."""
    from epivs_mj.geometry import TARGET
    from epivs_mj.sensing.points import PointsSensing

    s = PointsSensing(CAM, paper_points())
    s.start(Pose(0.8, -2.5, math.radians(10.0)))
    near = s.measure(Pose(0.002, -0.001, math.radians(5.0)))
    assert math.isnan(near.e23) and near.no_parallax23
    far = s.measure(Pose(0.5, -1.0, math.radians(10.0)))
    assert math.isfinite(far.e23) and not far.no_parallax23
    pa, pb = CAM.project(TARGET, paper_points())[0], CAM.project(Pose(0.0, 0.0, 0.1), paper_points())[0]
    ok = CAM.project(TARGET, paper_points())[1] & CAM.project(Pose(0.0, 0.0, 0.1), paper_points())[1]
    assert fundamental.pair_epipoles(pa[ok], pb[ok]).reason == fundamental.NO_PARALLAX  # rotation only

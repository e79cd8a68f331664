"""The planar-motion essential matrix (epivs_mj.vision.planar) against the analytic epipoles (eqs. 3-5)."""

import math

import numpy as np
import pytest

from epivs_mj.geometry import Camera, Pose, epipole
from epivs_mj.vision.fundamental import pair_epipoles
from epivs_mj.vision.planar import epipoles, essential, planar_epipoles
from epivs_mj.world import patterns

CAM = Camera()
ALPHA = CAM.alpha

# Pairs of the route room: 1 m along a straight (the forward pair the 8-point F gets wrong under
# noise), the same a little off the axis, into a corner turn, and an oblique one.
PAIRS = [
    (Pose(1.4, 0.0, 0.0), Pose(1.4, 1.02, 0.0)),
    (Pose(1.45, 0.0, 0.05), Pose(1.4, 1.02, 0.0)),
    (Pose(1.2, 2.2, 0.5), Pose(1.35, 2.48, 0.6)),
    (Pose(0.9, -1.0, 0.1), Pose(1.4, 1.02, 0.0)),
]


def _views(a: Pose, b: Pose) -> tuple[np.ndarray, np.ndarray]:
    pts = patterns.pattern_corners(patterns.ROUTE)
    vis = (patterns.visible_corners(CAM, a, layout=patterns.ROUTE)
           & patterns.visible_corners(CAM, b, layout=patterns.ROUTE))
    return CAM.project(a, pts[vis])[0], CAM.project(b, pts[vis])[0]


def test_the_model_matches_the_epipolar_constraint_and_eqs_3_5():
    """E of the module's formula holds q_a^T E q_b = 0 for projected points, and its closed-form
    epipoles are those of eqs. (3)-(5)."""
    for a, b in PAIRS:
        ua, ub = _views(a, b)
        theta = b.phi - a.phi
        c, s = math.cos(a.phi), math.sin(a.phi)
        dx, dz = b.x - a.x, b.z - a.z
        tau = math.atan2(c * dx + s * dz, -s * dx + c * dz)  # direction of C_b in a's frame
        qa = np.column_stack((ua / ALPHA, np.ones(len(ua))))
        qb = np.column_stack((ub / ALPHA, np.ones(len(ub))))
        res = np.einsum("ij,jk,ik->i", qa, essential(theta, tau), qb)
        assert np.max(np.abs(res)) < 1e-12
        e_ab, e_ba = epipoles(theta, tau, ALPHA)
        assert e_ab == pytest.approx(epipole(a, b, ALPHA), abs=1e-6)
        assert e_ba == pytest.approx(epipole(b, a, ALPHA), abs=1e-6)


def test_noiseless_points_give_the_analytic_epipoles():
    for a, b in PAIRS:
        e_ab, e_ba, n = planar_epipoles(*_views(a, b), ALPHA)
        assert e_ab == pytest.approx(epipole(a, b, ALPHA), abs=1e-4)
        assert e_ba == pytest.approx(epipole(b, a, ALPHA), abs=1e-4)
        assert n > 100


def test_with_half_a_pixel_of_noise_it_stays_within_pixels_where_8_point_f_does_not():
    """Median errors over 10 draws of 0.5 px noise: a few px for the planar model on every pair,
    against hundreds of px for MAGSAC's F on the forward pair (the bas-relief ambiguity)."""
    rng = np.random.default_rng(0)
    for i, (a, b) in enumerate(PAIRS):
        ua, ub = _views(a, b)
        truth = np.array([epipole(a, b, ALPHA), epipole(b, a, ALPHA)])
        planar, magsac = [], []
        for _ in range(10):
            na = ua + 0.5 * rng.standard_normal(ua.shape)
            nb = ub + 0.5 * rng.standard_normal(ub.shape)
            planar.append(pair_epipoles(na, nb, "planar", planar_px=1.25, alpha=ALPHA)[:2])
            magsac.append(pair_epipoles(na, nb, "magsac", planar_px=1.25)[:2])
        err = np.median(np.abs(np.array(planar) - truth), axis=0)
        scale = 1.0 + np.abs(truth) / 100.0  # a few px, or a few % of a far epipole
        assert np.all(err < 5.0 * scale), (i, err)
        if i == 0:
            assert np.all(np.median(np.abs(np.array(magsac) - truth), axis=0) > 50.0)


def test_the_planar_estimator_needs_alpha_and_reports_degenerate_input():
    ua, ub = _views(*PAIRS[0])
    with pytest.raises(ValueError, match="alpha"):
        pair_epipoles(ua, ub, "planar")
    assert planar_epipoles(ua[:2], ub[:2], ALPHA) is None

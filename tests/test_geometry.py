"""Geometry: eqs. (3)-(7) and (10)-(11), (19) against finite differences; epipoles from F."""

import math

import numpy as np
import pytest

from epivs_mj import geometry as g
from epivs_mj.sensing.points import paper_points
from epivs_mj.vision.fundamental import pair_epipoles

ALPHA = 600.0
POSES = [g.Pose(2.0, -7.0, math.radians(30)), g.Pose(-6.0, -16.0, math.radians(-10)),
         g.Pose(-0.3, -1.3, 0.0), g.Pose(1.0, -3.0, math.radians(10)),
         g.Pose(0.7, -2.5, math.radians(-12))]


def unicycle(p: g.Pose, v: float, w: float, h: float) -> g.Pose:
    """Eq. (2) integrated over h (exact arc)."""
    if abs(w) < 1e-15:
        return g.Pose(p.x - math.sin(p.phi) * v * h, p.z + math.cos(p.phi) * v * h, p.phi)
    phi1 = p.phi + w * h
    return g.Pose(p.x + v / w * (math.cos(phi1) - math.cos(p.phi)),
                  p.z + v / w * (math.sin(phi1) - math.sin(p.phi)), phi1)


def test_alpha_from_focal_and_pixel():
    assert g.alpha_x(6.0, 10.0) == pytest.approx(600.0)
    assert g.Camera(focal_mm=9.0).alpha == pytest.approx(900.0)


def test_epipoles_match_eqs_3_to_5_as_printed():
    c1, c2 = POSES[0], POSES[3]
    e = g.epipoles_three_views(c1, c2, ALPHA)
    x1, z1, p1 = c1
    x2, z2, p2 = c2
    assert e.e13 == pytest.approx(ALPHA * (x1 * math.cos(p1) + z1 * math.sin(p1))
                                  / (z1 * math.cos(p1) - x1 * math.sin(p1)))
    assert e.e31 == pytest.approx(ALPHA * x1 / z1)
    assert e.e32 == pytest.approx(ALPHA * x2 / z2)
    dx, dz = x1 - x2, z1 - z2
    assert e.e12 == pytest.approx(ALPHA * (dx * math.cos(p1) + dz * math.sin(p1))
                                  / (dz * math.cos(p1) - dx * math.sin(p1)))
    assert e.e21 == pytest.approx(ALPHA * (dx * math.cos(p2) + dz * math.sin(p2))
                                  / (dz * math.cos(p2) - dx * math.sin(p2)))


@pytest.mark.parametrize("c2", POSES)
def test_polar_coordinates_eq6_are_signed(c2):
    d23, psi2 = g.polar_from_pose(c2)
    assert d23 < 0  # behind the target
    assert -d23 * math.sin(psi2) == pytest.approx(c2.x)
    assert d23 * math.cos(psi2) == pytest.approx(c2.z)
    e23 = g.epipole(c2, g.TARGET, ALPHA)
    e32 = g.epipole(g.TARGET, c2, ALPHA)
    a, psi = g.angles_from_epipoles(e23, e32, ALPHA)
    assert psi == pytest.approx(psi2)
    assert a == pytest.approx(c2.phi - psi2)


@pytest.mark.parametrize("c2", POSES)
def test_decoupling_matrix_eq10_matches_finite_differences(c2):
    """M of (10), with the signed d23 of (6), is the Jacobian of (e23, e32) w.r.t. (v, w)."""
    h = 1e-6
    d23, psi2 = g.polar_from_pose(c2)
    M = g.decoupling_matrix(c2.phi, psi2, d23, ALPHA)

    def y(p):
        return np.array([g.epipole(p, g.TARGET, ALPHA), g.epipole(g.TARGET, p, ALPHA)])

    J = np.column_stack([(y(unicycle(c2, *u, h)) - y(unicycle(c2, *u, -h))) / (2 * h)
                         for u in ((1.0, 0.0), (0.0, 1.0))])
    np.testing.assert_allclose(M, J, rtol=1e-5, atol=1e-6)
    # With the paper's positive d23 the translational column has the wrong sign.
    M_pos = g.decoupling_matrix(c2.phi, psi2, abs(d23), ALPHA)
    assert np.sign(M_pos[1, 0]) == -np.sign(J[1, 0])


@pytest.mark.parametrize("c2", POSES)
def test_inverse_decoupling_matrix_eq11(c2):
    d23, psi2 = g.polar_from_pose(c2)
    M = g.decoupling_matrix(c2.phi, psi2, d23, ALPHA)
    Minv = g.decoupling_matrix_inv(c2.phi - psi2, psi2, d23, ALPHA)
    np.testing.assert_allclose(M @ Minv, np.eye(2), atol=1e-9)


@pytest.mark.parametrize("c1,c2", [(POSES[0], g.Pose(0.3, -2.0, 0.05)),
                                   (POSES[1], g.Pose(-0.2, -1.0, -0.02)),
                                   (POSES[3], g.Pose(0.4, -1.5, 0.1))])
def test_depth_gain_eq19_matches_finite_differences(c1, c2):
    """d e12 / dt = g v of (19) with the signed d12 of (7); e12 does not depend on w."""
    h = 1e-6
    dx, dz = c1.x - c2.x, c1.z - c2.z
    psi12 = -math.atan(dx / dz)
    d12 = dz / math.cos(psi12)
    assert d12 < 0  # C1 behind C2
    assert -d12 * math.sin(psi12) == pytest.approx(dx)
    e12 = g.epipole(c1, c2, ALPHA)
    e21 = g.epipole(c2, c1, ALPHA)
    assert c1.phi - math.atan(e12 / ALPHA) == pytest.approx(psi12)
    assert c2.phi - math.atan(e21 / ALPHA) == pytest.approx(psi12)
    gain = g.depth_gain(c1.phi - psi12, c2.phi - psi12, d12, ALPHA)

    def e(p):
        return g.epipole(c1, p, ALPHA)

    fd_v = (e(unicycle(c2, 1.0, 0.0, h)) - e(unicycle(c2, 1.0, 0.0, -h))) / (2 * h)
    fd_w = (e(unicycle(c2, 0.0, 1.0, h)) - e(unicycle(c2, 0.0, 1.0, -h))) / (2 * h)
    assert gain == pytest.approx(fd_v, rel=1e-5)
    assert abs(fd_w) < 1e-6


@pytest.mark.parametrize("a,b", [(POSES[0], g.TARGET), (POSES[1], POSES[2]),
                                 (POSES[3], g.Pose(0.2, -1.0, 0.03))])
def test_analytic_F_is_rank_2_with_the_analytic_epipoles(a, b):
    cam = g.Camera()
    F = g.fundamental_from_poses(a, b, cam)
    assert np.linalg.matrix_rank(F, tol=1e-9) == 2
    e_ab, e_ba = g.epipoles_from_F(F)
    assert e_ab == pytest.approx(g.epipole(a, b, cam.alpha), abs=1e-6)
    assert e_ba == pytest.approx(g.epipole(b, a, cam.alpha), abs=1e-6)


@pytest.mark.parametrize("a,b", [(POSES[0], g.TARGET), (POSES[1], g.TARGET),
                                 (POSES[0], g.Pose(0.3, -2.0, 0.05))])
def test_8point_epipoles_on_exact_points_match_eqs_3_to_5(a, b):
    cam = g.Camera()
    pts = paper_points()
    ua, va = cam.project(a, pts)
    ub, vb = cam.project(b, pts)
    both = va & vb
    est = pair_epipoles(ua[both], ub[both], "8point")
    assert est.valid
    assert est.e_ab == pytest.approx(g.epipole(a, b, cam.alpha), abs=1e-6)
    assert est.e_ba == pytest.approx(g.epipole(b, a, cam.alpha), abs=1e-6)
    # The epipolar constraint x_b^T F x_a = 0 holds on the points.
    F = g.fundamental_from_poses(a, b, cam)
    xa = np.column_stack((ua[both], np.ones(both.sum())))
    xb = np.column_stack((ub[both], np.ones(both.sum())))
    assert np.max(np.abs(np.einsum("ij,jk,ik->i", xb, F, xa))) < 1e-9


def test_principal_point_offset_shifts_projected_epipoles():
    cam = g.Camera(principal_px=(7.0, -3.0))
    pts = paper_points()
    a = POSES[0]
    ua, va = cam.project(a, pts)
    u3, v3 = cam.project(g.TARGET, pts)
    both = va & v3
    est = pair_epipoles(ua[both], u3[both])
    assert est.e_ab == pytest.approx(g.epipole(a, g.TARGET, cam.alpha) + 7.0, abs=1e-5)


def test_planar_points_are_refused_as_degenerate():
    cam = g.Camera()
    pts = paper_points()
    plane = pts[pts[:, 2] == 5.0]
    ua, va = cam.project(POSES[0], plane)
    u3, v3 = cam.project(g.TARGET, plane)
    both = va & v3
    est = pair_epipoles(ua[both], u3[both])
    assert not est.valid and "homography" in est.reason


def test_too_few_points_are_refused():
    est = pair_epipoles(np.zeros((5, 2)), np.zeros((5, 2)))
    assert not est.valid and "too few" in est.reason

"""Issue 26: step 1 on time (the governor's budget, the note), the band's speed, the e21 heading."""

import math

import pytest

from epivs_mj.config.gains import Gains
from epivs_mj.geometry import TARGET, Pose, epipole
from epivs_mj.laws import smc as c
from epivs_mj.laws.arrival import px_per_m
from epivs_mj.laws.references import (
    depth_exponent,
    e23_reference_start,
    needed_T,
    peak_speed,
    reference_speed,
)
from tests.test_controller import ALPHA, closed_loop


def _start(p: Pose, g: Gains) -> tuple[float, float]:
    e23, e32 = epipole(p, TARGET, ALPHA), epipole(TARGET, p, ALPHA)
    return e23_reference_start(e23, e32, ALPHA, g.T_h, g.escape_band, g.escape_ratio), e32


@pytest.mark.parametrize("start", [Pose(-2.0, -8.0, math.radians(-5.0)),
                                   Pose(3.0, -10.0, math.radians(5.0))])
def test_peak_speed_is_what_the_law_asks_on_the_references(start):
    """The unsaturated law, told the true distance, follows (18): its largest v matches
    peak_speed of d(t) = d0 c^k (a check of the exponent k against eqs. 3-5 through the plant),
    past the first 2 s (the reaching transient of (13)-(14))."""
    g = Gains.of_profile("paper", T_s=16.0, distances="triangle", d23_m=math.hypot(start.x, start.z),
                         v_max=100.0, w_max_deg=36000.0, escape_band=0.0)
    _, cmds = closed_loop(start, g, rate=200.0, duration=14.0)
    e23s, e32 = _start(start, g)
    want = peak_speed(math.hypot(start.x, start.z), depth_exponent(e23s, e32, ALPHA), 16.0)
    assert k_ok(e23s, e32) and max(abs(cm.v) for cm in cmds[400:]) == pytest.approx(want, rel=0.05)


def k_ok(e23s: float, e32: float) -> bool:
    return depth_exponent(e23s, e32, ALPHA) > 1.0  # below 1/2 the speed grows without bound at T


def test_reference_speed_is_the_decoupled_v_on_the_references():
    """(15)'s v with e23 = e23d and u_t = de32d: finite differences of e32 (eq. 4) along v."""
    p = Pose(-1.0, -4.0, math.radians(10.0))
    d = -math.hypot(p.x, p.z)
    e23, e32 = epipole(p, TARGET, ALPHA), epipole(TARGET, p, ALPHA)
    h = 1e-6  # move forward by h: x' = -sin(phi) v, z' = cos(phi) v (eq. 2)
    q = Pose(p.x - math.sin(p.phi) * h, p.z + math.cos(p.phi) * h, p.phi)
    de32 = (epipole(TARGET, q, ALPHA) - e32) / h  # e32 per metre driven
    psi2 = -math.atan(e32 / ALPHA)
    assert reference_speed(d, psi2, e23, de32, ALPHA) == pytest.approx(1.0, rel=1e-4)


def test_needed_T_grows_with_the_distance_and_fits_v_max():
    k = 1.3
    t = needed_T(10.0, k, 1.2, 0.0)
    assert peak_speed(10.0, k, t) == pytest.approx(1.2)
    assert needed_T(20.0, k, 1.2, 0.0) == pytest.approx(2 * t)


def test_step1_ends_by_its_budget_and_the_paper_does_not():
    """A robot that cannot move (v, w ignored): the governed clock still reaches T by
    (1 + governor_margin) T; with governor_margin = 0 it crawls at governor_min."""
    p = Pose(1.0, -3.0, math.radians(5.0))
    e13, e31 = epipole(p, TARGET, ALPHA), epipole(TARGET, p, ALPHA)
    for margin, ends in ((0.1, True), (0.0, False)):
        ctl = c.EpipolarSMC(Gains(T_s=10.0, governor_margin=margin).resolved(10.0, 0.1))
        ctl.reset(e13, e31, e13, e31)
        m = c.Measured(e13, e31, e13, e31)
        steps = [ctl(k / 10.0, m).step for k in range(112)]
        assert (2 in steps) == ends
        if ends:
            assert steps.index(2) <= 110


def test_a_far_start_gets_a_note_with_the_T_it_needs():
    p = Pose(1.0, -3.0, math.radians(5.0))
    e13, e31 = epipole(p, TARGET, ALPHA), epipole(TARGET, p, ALPHA)
    ctl = c.EpipolarSMC(Gains(T_s=4.0, d23_m=20.0).resolved(10.0, 0.1))
    ctl.reset(e13, e31, e13, e31)
    assert len(ctl.notes) == 1 and "T_s >= " in ctl.notes[0]
    ctl = c.EpipolarSMC(Gains(T_s=16.0).resolved(10.0, 0.1))
    ctl.reset(e13, e31, e13, e31)
    assert ctl.notes == []


def test_the_band_drives_at_the_references_pace_not_k_v():
    """Inside the band (16): v from reference_speed for the robust profile, k_v for the paper's."""
    p = Pose(-0.42, -3.2, math.radians(-8.0))
    e23, e32 = epipole(p, TARGET, ALPHA), epipole(TARGET, p, ALPHA)
    vs = {}
    for band in ("references", "k_v"):
        g = Gains(band_speed=band, threshold_rad=0.2, rotate_first=False).resolved(10.0, 0.1)
        ctl = c.EpipolarSMC(g)
        ctl.reset(e23, e32, e23, e32)
        cmd = ctl(5.0, c.Measured(e23, e32, e23, e32))
        assert cmd.mode == "bounded"
        vs[band] = abs(cmd.v_raw)
    assert vs["k_v"] <= 0.1 + 1e-12 and vs["references"] > 2.0 * vs["k_v"]


def test_px_per_m_is_the_slope_of_xi12():
    """d e12 / d(depth) near the target against finite differences of eq. (3)."""
    c1, p = Pose(1.0, -3.0, math.radians(10.0)), Pose(0.0, -0.2, 0.0)
    h = 1e-6
    slope = (epipole(c1, Pose(0.0, -0.2 + h, 0.0), ALPHA) - epipole(c1, p, ALPHA)) / h
    a1, a2 = math.atan(epipole(c1, p, ALPHA) / ALPHA), math.atan(epipole(p, c1, ALPHA) / ALPHA)
    d12 = math.hypot(c1.x - p.x, c1.z - p.z)
    assert px_per_m(ALPHA, a1, a2, d12) == pytest.approx(abs(slope), rel=0.02)

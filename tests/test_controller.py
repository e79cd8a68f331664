"""The control law: references (18), bounded law (16)-(17), step 2 (19)-(22), saturation."""

import math
import random
from dataclasses import replace

import pytest

from epivs_mj.config.gains import Gains
from epivs_mj.geometry import TARGET, Pose, epipole
from epivs_mj.laws import smc as c
from epivs_mj.laws.command import saturate
from epivs_mj.laws.distances import path_scale, scene_depth, triangle_ratios, zoom_depth
from epivs_mj.laws.references import references
from epivs_mj.world.plant import KinematicPlant

ALPHA = 600.0


def measured(p: Pose, c1: Pose, ar: Pose | None = None) -> c.Measured:
    return c.Measured(epipole(p, TARGET, ALPHA), epipole(TARGET, p, ALPHA), epipole(c1, p, ALPHA),
                      epipole(p, c1, ALPHA), epipole(p, ar, ALPHA) if ar else math.nan)


def closed_loop(start: Pose, gains: Gains, rate: float = 50.0, duration: float = 40.0,
                e13_bias: float = 0.0, zoom=None):
    """Exact epipoles on the unicycle, e13 off by ``e13_bias`` (px), the zoom of I2 against I3
    ``zoom(pose)`` if given; returns (final pose, commands)."""
    ctl = c.EpipolarSMC(gains)
    e13, e31 = epipole(start, TARGET, ALPHA), epipole(TARGET, start, ALPHA)
    ctl.reset(e13 + e13_bias, e31, e13, e31)
    plant = KinematicPlant(1.0 / rate)
    plant.reset(start)
    ar, cmds = None, []
    for k in range(int(duration * rate)):
        p = plant.pose()
        m = measured(p, start, ar)
        cmd = ctl(k / rate, m if zoom is None else m._replace(zoom23=zoom(p)))
        cmds.append(cmd)
        if cmd.store_aligned:
            ar = p
        if cmd.stop:
            break
        plant.set_command(cmd.v, cmd.w)
        plant.step(1)
    return plant.pose(), cmds


def test_sigma_reference_starts_opposite_to_e32():
    # Paper (18): sigma = -sign(e23(0) e32(0)), so the reference starts at -sign(e32(0)) |e23(0)|.
    assert c.e23_reference_start(80.0, -200.0, ALPHA, 0.03, 0.0) == pytest.approx(80.0)
    assert c.e23_reference_start(80.0, 200.0, ALPHA, 0.03, 0.0) == pytest.approx(-80.0)
    assert c.e23_reference_start(-80.0, -200.0, ALPHA, 0.03, 0.0) == pytest.approx(80.0)


def test_escape_band_lifts_a_reference_that_starts_on_the_singularity():
    floor = ALPHA * math.tan(3 * 0.03)
    assert c.e23_reference_start(0.0, -300.0, ALPHA, 0.03, 3.0) == pytest.approx(floor)
    assert c.e23_reference_start(0.0, 300.0, ALPHA, 0.03, 3.0) == pytest.approx(-floor)
    assert c.e23_reference_start(0.0, 300.0, ALPHA, 0.03, 0.0) == 0.0  # the paper's (18)


def test_references_eq18_shape():
    e23d, e32d, de23d, de32d = references(0.0, 50.0, -100.0, 16.0)
    assert (e23d, e32d, de23d, de32d) == (50.0, -100.0, 0.0, 0.0)
    e23d, e32d, _, _ = references(8.0, 50.0, -100.0, 16.0)
    assert e23d == pytest.approx(25.0) and e32d == pytest.approx(-50.0)
    assert references(16.0, 50.0, -100.0, 16.0) == (0.0, 0.0, 0.0, 0.0)
    h = 1e-6
    def ref(t):
        return references(t, 50.0, -100.0, 16.0)[0]

    num = (ref(5.0 + h) - ref(5.0 - h)) / (2 * h)
    assert references(5.0, 50.0, -100.0, 16.0)[2] == pytest.approx(num, rel=1e-6)


def test_saturation_keeps_curvature_and_bounds():
    v, w = saturate(3.0, 1.0, 1.2, math.radians(300))
    assert abs(v) <= 1.2 and w / v == pytest.approx(1.0 / 3.0)
    v, w = saturate(0.1, 10.0, 1.2, math.radians(300))
    assert abs(w) == pytest.approx(math.radians(300)) and w / v == pytest.approx(100.0)
    assert saturate(0.5, 0.5, 1.2, 5.0) == (0.5, 0.5)


def test_bounded_law_acts_inside_the_band_and_decoupling_outside():
    g = Gains.of_profile("paper")
    ctl = c.EpipolarSMC(g)
    ctl.reset(100.0, -200.0, 100.0, -200.0)
    assert ctl(0.0, c.Measured(100.0, -200.0, math.nan, math.nan)).mode == "decoupling"
    inside = ALPHA * math.tan(0.5 * g.T_h)
    cmd = ctl(1.0, c.Measured(inside, -200.0, math.nan, math.nan))
    assert cmd.mode == "bounded"
    assert abs(cmd.w) == pytest.approx(g.k_w) and abs(cmd.v) in (0.0, pytest.approx(g.k_v))


def test_bounded_law_sign_of_b_drives_e32_toward_its_reference():
    """b of (17) with the signed d23: the bounded v reduces |s_t| (finite-difference check)."""
    g = Gains.of_profile("paper")
    p = Pose(1.0, -4.0, math.atan2(1.0, 4.0) + 0.01)  # inside the band, phi2 - psi2 = 0.01 rad
    ctl = c.EpipolarSMC(g)
    e23, e32 = epipole(p, TARGET, ALPHA), epipole(TARGET, p, ALPHA)
    ctl.reset(e23, e32, e23, e32)
    ref = references(4.0, ctl._e23_start, ctl._e32_0, g.T)[1]
    cmd = ctl(4.0, c.Measured(e23, e32, math.nan, math.nan))
    assert cmd.mode == "bounded" and cmd.v != 0.0
    plant = KinematicPlant(1e-3)
    plant.reset(p)
    plant.set_command(cmd.v, 0.0)
    plant.step(1)
    assert abs(epipole(TARGET, plant.pose(), ALPHA) - ref) < abs(e32 - ref)


def test_aligned_start_is_detected():
    ctl = c.EpipolarSMC(Gains.of_profile("paper"))
    with pytest.raises(c.AlignedStartError):
        ctl.reset(30.0, 0.0, 30.0, 0.0)


def test_step2_stores_the_aligned_image_and_switches_rotational_feedback():
    start = Pose(2.0, -7.0, math.radians(30))
    g = Gains.of_profile("paper", final_heading="e22ar", e23_switch_px=1.0)
    _, cmds = closed_loop(start, g)
    stored = [k for k, cmd in enumerate(cmds) if cmd.store_aligned]
    assert len(stored) == 1 and cmds[stored[0]].step == 2
    modes = [cmd.mode for cmd in cmds[stored[0]:]]
    assert "depth_e23" in modes and "depth_e22ar" in modes
    assert modes.index("depth_e22ar") > modes.index("depth_e23")  # latched after e23
    assert "depth_e23" not in modes[modes.index("depth_e22ar"):]
    assert cmds[-1].stop


@pytest.mark.parametrize("offset_deg", [0.0, 0.5, -0.5, 1.2, -1.5])
def test_starts_on_or_near_the_singularity_converge(offset_deg):
    """Looking at the target (e23 = 0) or within T_h of it: the escape band gets out."""
    x, z = 1.0, -3.0
    start = Pose(x, z, math.atan2(x, -z) + math.radians(offset_deg))
    final, cmds = closed_loop(start, Gains.of_profile("paper"))
    assert cmds[-1].stop
    assert math.hypot(final.x, final.z) < 0.005
    assert abs(math.degrees(final.phi)) < 0.2


def test_the_paper_law_as_printed_stays_in_the_band_from_a_singular_start():
    """Without the escape band the law cannot leave |phi2 - psi2| < T_h (design.md's trap)."""
    x, z = 1.0, -3.0
    start = Pose(x, z, math.atan2(x, -z) + math.radians(0.5))
    final, _ = closed_loop(start, Gains.of_profile("paper", escape_band=0.0), duration=25.0)
    assert math.hypot(final.x, final.z) > 0.03  # 7.8 cm here, against < 5 mm with the escape


def test_velocities_never_exceed_the_saturation():
    g = Gains.of_profile("paper")
    _, cmds = closed_loop(Pose(-6.0, -16.0, math.radians(-10)), Gains.of_profile("paper", T_s=32.0))
    assert max(abs(cmd.v) for cmd in cmds) <= g.v_max + 1e-12
    assert max(abs(cmd.w) for cmd in cmds) <= g.w_max + 1e-12
    assert max(abs(cmd.v_raw) for cmd in cmds) > g.v_max  # the raw law does ask for more


def test_missing_measurement_holds_the_last_command():
    ctl = c.EpipolarSMC(Gains.of_profile("paper"))
    ctl.reset(100.0, -200.0, 100.0, -200.0)
    first = ctl(0.0, c.Measured(100.0, -200.0, math.nan, math.nan))
    held = ctl(0.1, c.Measured(math.nan, -200.0, math.nan, math.nan))
    assert held.mode == "hold" and (held.v, held.w) == (first.v, first.w)


@pytest.mark.parametrize("c1,c2", [(Pose(2.0, -7.0, 0.5), Pose(0.4, -3.0, 0.2)),
                                   (Pose(-1.0, -3.0, -0.2), Pose(-0.1, -0.5, 0.05)),
                                   (Pose(0.6, -2.5, 0.3), Pose(0.02, -0.2, 0.01))])
def test_triangle_ratios_give_the_true_distance_ratios(c1, c2):
    """Law of sines on the triangle C1 C2 C3 from the epipoles alone (distances = "triangle")."""
    r = triangle_ratios(epipole(c1, TARGET, ALPHA), epipole(TARGET, c1, ALPHA),
                          epipole(c1, c2, ALPHA), epipole(TARGET, c2, ALPHA), ALPHA)
    d13 = math.hypot(c1.x, c1.z)
    assert r[0] == pytest.approx(math.hypot(c2.x, c2.z) / d13, rel=1e-9)
    assert r[1] == pytest.approx(math.hypot(c1.x - c2.x, c1.z - c2.z) / d13, rel=1e-9)


def test_triangle_ratios_refuse_a_collinear_triangle():
    c1 = Pose(1.0, -3.0, 0.3)
    assert triangle_ratios(epipole(c1, TARGET, ALPHA), epipole(TARGET, c1, ALPHA), math.nan,
                             epipole(TARGET, c1, ALPHA), ALPHA) is None


def _early(entry: str, periods: int = 3) -> c.EpipolarSMC:
    ctl = c.EpipolarSMC(Gains.of_profile("paper", T_s=10.0, step2_entry=entry,
                                           step2_early_periods=periods))
    ctl.reset(e13=-60.0, e31=-30.0, e23_0=-40.0, e32_0=-120.0)
    ctl(0.0, c.Measured(-40.0, -120.0, math.nan, math.nan))
    return ctl


@pytest.mark.parametrize("entry,step,mode", [("time", 1, "hold"), ("parallax", 2, "depth_e21")])
def test_step2_early_when_i2_i3_is_unmeasurable_late_in_step1(entry, step, mode):
    """step2_entry = parallax: from T/2 on, I2-I3 without epipoles (e12, e21 usable) for
    step2_early_periods periods in a row starts step 2 (storing I2ar; e23 unusable, so w from e21)
    instead of holding; with the paper's "time" the command is held."""
    ctl = _early(entry, periods=1)
    lost = c.Measured(math.nan, math.nan, -55.0, -20.0)
    assert ctl(4.9, lost).mode == "hold"  # before T/2 a loss is not the end of the parallax
    cmd = ctl(6.0, lost)
    assert (cmd.step, cmd.mode) == (step, mode)
    assert cmd.store_aligned == (step == 2)


def test_step2_early_waits_for_a_loss_that_lasts():
    """A one-frame dropout late in step 1 holds (a glitch); step2_early_periods = 3 periods in a
    row without e23, e32 start step 2."""
    ctl = _early("parallax")
    lost = c.Measured(math.nan, math.nan, -55.0, -20.0)
    assert ctl(8.0, lost).mode == "hold"
    assert ctl(8.1, c.Measured(-30.0, -100.0, -55.0, -20.0)).step == 1  # measured again
    assert [ctl(t, lost).step for t in (8.2, 8.3, 8.4)] == [1, 1, 2]


@pytest.mark.parametrize("entry,step,mode", [("time", 1, "hold"), ("parallax", 2, "depth_e21")])
def test_step2_early_when_i2_i3_has_no_parallax(entry, step, mode):
    """An I2-I3 pair reported without parallax (near C3) counts at any time in step 1, even before
    T/2; a NaN for another reason that early still holds."""
    ctl = _early(entry, periods=1)
    assert ctl(3.0, c.Measured(math.nan, math.nan, -55.0, -20.0)).mode == "hold"
    cmd = ctl(3.1, c.Measured(math.nan, math.nan, -55.0, -20.0, no_parallax23=True))
    assert (cmd.step, cmd.mode) == (step, mode)
    assert cmd.store_aligned == (step == 2)


# -- profiles and the robust defaults (issue: robust by default) ------------------------------------


def test_auto_settings_follow_the_loop_delay():
    """threshold_rad and boundary_px = auto resolve by the documented rule, tau = period + latency;
    an unresolved "auto" is refused by the law."""
    g = Gains()
    with pytest.raises(ValueError, match="auto"):
        c.EpipolarSMC(g)
    r = g.resolved(10.0, 0.1)
    assert r.threshold_rad == pytest.approx(0.08) and r.boundary_px == pytest.approx(2 * 600 * 0.1 * 0.2)
    r = g.resolved(50.0, 0.0)
    assert r.threshold_rad == pytest.approx(0.03) and r.boundary_px == pytest.approx(2 * 600 * 0.1 * 0.02)
    assert Gains(threshold_rad=0.05).resolved(10.0, 0.1).threshold_rad == 0.05  # a number stays


def test_profiles_differ_only_where_documented():
    paper, printed = Gains.of_profile("paper"), Gains.of_profile("printed")
    assert (paper.escape_band, paper.final_heading, paper.governor) == (3.0, "e21", False)
    assert (printed.escape_band, printed.final_heading, printed.anti_windup) == (0.0, "e22ar", False)
    assert Gains.of_profile("paper", k1=0.5).k1 == 0.5


def test_robust_stop_has_no_parking_equilibrium():
    """From (-4, -8, 20 deg) the paper's (21) parks at xi12 = -(k1/k0) sign(s) = 1 px with v -> 0
    (its believed d12 is 5 times the true one, so s leaves the surface and keeps its sign); the
    robust law, on its surface, reaches the target."""
    start = Pose(-4.0, -8.0, math.radians(20.0))
    final, cmds = closed_loop(start, Gains.of_profile("paper", T_s=16.0), duration=30.0)
    assert not cmds[-1].stop and math.hypot(final.x, final.z) > 0.01
    final, cmds = closed_loop(start, Gains(T_s=16.0).resolved(50.0), duration=60.0)
    assert cmds[-1].stop and math.hypot(final.x, final.z) < 0.01


def test_robust_stop_scales_with_the_geometry():
    """A far start moves e12 a few px per metre near the target: the paper's fixed 0.05 px stops
    a centimetre short, the robust stop (stop_depth_m of depth at the current geometry) within
    millimetres."""
    start = Pose(1.5, -14.0, math.radians(16.0))  # 10 deg off the bearing
    final, cmds = closed_loop(start, Gains.of_profile("paper", T_s=16.0), duration=60.0)
    assert cmds[-1].stop and math.hypot(final.x, final.z) > 0.01
    final, cmds = closed_loop(start, Gains(T_s=16.0).resolved(50.0), duration=60.0)
    assert cmds[-1].stop and math.hypot(final.x, final.z) < 0.005


def test_a_hold_decays():
    """Without usable epipoles the robust law repeats its last command times hold_decay each
    period (no saturated command held near C3); the paper holds it."""
    for g, factor in ((Gains().resolved(10.0, 0.1), 0.5), (Gains.of_profile("paper"), 1.0)):
        ctl = c.EpipolarSMC(g)
        ctl.reset(e13=-60.0, e31=-30.0, e23_0=-40.0, e32_0=-120.0)
        first = ctl(0.0, c.Measured(-40.0, -120.0, math.nan, math.nan))
        lost = c.Measured(math.nan, math.nan, math.nan, math.nan)
        held = [ctl(0.1 * k, lost) for k in (1, 2)]
        assert held[0].mode == "hold"
        assert held[0].w == pytest.approx(first.w * factor)
        assert held[1].w == pytest.approx(first.w * factor**2)


@pytest.mark.parametrize("focal_mm,pixel_um", [(6.0, 10.0), (9.0, 10.0), (4.2, 7.5)])
def test_the_believed_alpha_is_the_cameras_to_the_bit(focal_mm, pixel_um):
    """Gains.alpha_e and geometry.alpha_x agree exactly: the paper profile's logs stay
    byte-identical to the law's before its settings moved into Gains (600.0000000000001 is not 600)."""
    from epivs_mj.geometry import alpha_x

    assert Gains(focal_mm=focal_mm, pixel_um=pixel_um).alpha_e == alpha_x(focal_mm, pixel_um)


def test_accel_max_bounds_the_growth_of_v():
    """Robust: noisy e32 near the singular band makes the decoupled v of (15) flip sign from one
    period to the next; in step 1 |v| grows by at most accel_max per second (a reversal brakes to
    rest first), braking is free. The paper's v is unlimited."""
    rng = random.Random(0)
    for g, bound in ((Gains().resolved(10.0, 0.1), 0.3), (Gains.of_profile("paper"), None)):
        ctl = c.EpipolarSMC(g)
        ctl.reset(e13=-60.0, e31=-30.0, e23_0=60.0, e32_0=-600.0)
        vs = [ctl(0.1 * k, c.Measured(60.0 + rng.gauss(0.0, 3.0), -600.0 + rng.gauss(0.0, 20.0),
                                      math.nan, math.nan)).v for k in range(30)]
        pairs = list(zip(vs[:-1], vs[1:], strict=True))
        growth = max(abs(b) - (abs(a) if a * b > 0.0 else 0.0) for a, b in pairs)
        if bound is None:
            assert growth > 0.3
        else:
            assert growth <= bound + 1e-12 and abs(vs[0]) == 0.0


def _in_step2(g: Gains) -> c.EpipolarSMC:
    ctl = c.EpipolarSMC(g)
    ctl.reset(e13=-60.0, e31=-300.0, e23_0=-40.0, e32_0=-120.0)
    ctl(0.0, c.Measured(-40.0, -120.0, -50.0, -300.0))
    ctl(g.T + 0.1, c.Measured(0.0, 0.0, -50.0, -300.0))  # step 2 from T on
    assert ctl.step == 2
    return ctl


def test_turn_first_holds_v_while_the_heading_is_off():
    """Robust step 2 on e21: v of (21) waits while xi21 says the heading is over turn_first_deg
    off (xi12 = xi21 = 0 on the whole line C1 C3); the paper translates at once."""
    far = c.Measured(math.nan, math.nan, -50.0, -300.0 + 400.0)  # e23 lost, xi21 = 400 px
    for g, moves in ((Gains().resolved(10.0, 0.1), False), (Gains.of_profile("paper"), True)):
        ctl = _in_step2(g)
        cmds = [ctl(g.T + 0.1 * k, far) for k in range(2, 6)]
        assert cmds[-1].mode == "depth_e21" and (abs(cmds[-1].v) > 0.0) == moves


def test_one_lost_e23_does_not_latch_the_switch_of_eq22():
    """Robust: eq. (22)'s switch from e23 needs e23 lost or large e23_switch_periods periods in a
    row; the paper latches on the first."""
    for g, latched in ((Gains().resolved(10.0, 0.1), False), (Gains.of_profile("paper"), True)):
        ctl = _in_step2(g)
        ctl(g.T + 0.2, c.Measured(math.nan, math.nan, -50.0, -300.0))
        cmd = ctl(g.T + 0.3, c.Measured(2.0, 1.0, -50.0, -300.0))
        assert (cmd.mode == "depth_e21") == latched


def test_path_scale_only_raises_the_belief():
    """distance_scale = path: the commanded path over |C1 C2| / |C1 C3| replaces the belief only
    when it is more than PATH_MARGIN times longer; a shorter one keeps the belief."""
    assert path_scale(2.4, 0.2, 5.0) == pytest.approx(12.0)
    assert path_scale(1.2, 0.2, 5.0) == 5.0  # 6 m: within the margin of 5 m
    assert path_scale(0.4, 0.2, 5.0) == 5.0  # 2 m: never lowered
    assert path_scale(1.0, 0.0, 5.0) == 5.0


def test_a_far_start_converges_at_the_pace_of_its_true_distance():
    """From (2.2, -11.74, 11.8 deg) of the paper's region, 5 m believed against 11.9 m: with the
    belief alone every gain of the law is 2.4 times too small, and the run takes over 45 s
    (T = 16 s; over 60 s before step 1's saturation read the references' v, 52 s since); with
    the distance raised by the path it stops within 25 s, at the same millimetres."""
    start = Pose(2.2, -11.74, math.radians(11.8))
    slow = Gains(T_s=16.0, distance_scale="belief", band_rate=0.0, band_speed="k_v",
                 governor_margin=0.0, heading_switch_m=0.0).resolved(50.0)
    final, cmds = closed_loop(start, slow, duration=60.0)
    assert len(cmds) / 50.0 > 45.0
    final, cmds = closed_loop(start, Gains(T_s=16.0).resolved(50.0), duration=25.0)
    assert cmds[-1].stop and math.hypot(final.x, final.z) < 0.005


def test_step1_that_passes_through_c3_hands_over_to_step2():
    """A robot driven along the target's axis through C3 in step 1 (exact epipoles never lose
    their parallax, and along a line through C3 they do not change): with step2_passed the
    triangle's |C2 C3| / |C1 C3|, come near 0 and grown again, starts step 2 within 3 cm past
    C3; without it step 1 goes on (the MuJoCo study's run backed 0.5 m away and ended diverged)."""
    c1 = Pose(1.0, -3.0, math.radians(18.0))
    e13, e31 = epipole(c1, TARGET, ALPHA), epipole(TARGET, c1, ALPHA)
    for passed, want in ((0.05, True), (0.0, False)):
        ctl = c.EpipolarSMC(Gains(T_s=60.0, step2_passed=passed).resolved(50.0))
        ctl.reset(e13, e31, e13, e31)
        zs = [z for z in (-0.5 + 0.005 * k for k in range(200))
              if ctl(1.0 + 0.02 * (z + 0.5) / 0.005, measured(Pose(0.0, z, 0.0), c1)).step == 2]
        assert bool(zs) == want
        if want:
            assert 0.0 < zs[0] < 0.03


def test_zoom_depth_and_scene_depth_invert_a_plane():
    """A plane Z deep seen from delta in front of the target scales by Z / (Z - delta)."""
    for z, delta in ((3.0, -0.4), (6.5, 0.2), (2.0, -2.5)):
        zoom = z / (z - delta) - 1.0
        assert zoom_depth(zoom, z) == pytest.approx(delta)
        zoom_far = z / (z - (delta - 1.0)) - 1.0  # one metre behind
        assert scene_depth(zoom_far, zoom, 1.0, 9.0) == pytest.approx(z)
    assert scene_depth(-0.2, -0.19, 0.05, 3.0) == 3.0  # too little motion: the belief
    assert scene_depth(-0.2, -0.1, -1.0, 3.0) == 3.0  # a negative depth: the belief


def _zoom_loop(start: Pose, gains: Gains, e13_bias: float, rate: float = 10.0):
    """``closed_loop`` with the I2-I3 zoom of the paper's point cloud and a bias on e13 (the
    noise of the one I1-I3 estimate a rendered run lives with)."""
    from epivs_mj.geometry import Camera
    from epivs_mj.sensing.points import paper_points
    from epivs_mj.vision.measures import zoom_shift

    cam, pts = Camera(focal_mm=6.0, pixel_um=10.0), paper_points()
    u3, v3 = cam.project(TARGET, pts)

    def zoom(p: Pose) -> float:
        u2, v2 = cam.project(p, pts)
        return zoom_shift(u2[v2 & v3], u3[v2 & v3])[0]

    final, cmds = closed_loop(start, gains, rate, 60.0, e13_bias, zoom)
    return final, cmds[-1]


def test_the_zoom_trims_the_depth_that_a_biased_e13_leaves():
    """Near the target's axis e12 moves a few px per metre of depth: 0.35 px of error on e13
    stops the e12 law centimetres short; the zoom of I2 against I3 trims it to millimetres."""
    start = Pose(0.25, -4.0, math.radians(3.576))
    g = Gains(T_s=15.0).resolved(10.0, 0.0)
    final, cmd = _zoom_loop(start, replace(g, depth_cue="e12"), 0.35)
    assert cmd.stop and abs(final.z) > 0.02
    final, cmd = _zoom_loop(start, g, 0.35)
    assert cmd.stop and abs(final.z) < 0.003 and abs(final.x) < 0.01

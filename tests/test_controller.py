"""The control law: references (18), bounded law (16)-(17), step 2 (19)-(22), saturation."""

import math

import pytest

from epivs_mj import controller as c
from epivs_mj.geometry import TARGET, Pose, epipole
from epivs_mj.plant import KinematicPlant

ALPHA = 600.0


def measured(p: Pose, c1: Pose, ar: Pose | None = None) -> c.Measured:
    return c.Measured(epipole(p, TARGET, ALPHA), epipole(TARGET, p, ALPHA), epipole(c1, p, ALPHA),
                      epipole(p, c1, ALPHA), epipole(p, ar, ALPHA) if ar else math.nan)


def closed_loop(start: Pose, gains: c.Gains, rate: float = 50.0, duration: float = 40.0):
    """Exact epipoles on the unicycle; returns (final pose, commands)."""
    ctl = c.EpipolarSMC(gains)
    e13, e31 = epipole(start, TARGET, ALPHA), epipole(TARGET, start, ALPHA)
    ctl.reset(e13, e31, e13, e31)
    plant = KinematicPlant(1.0 / rate)
    plant.reset(start)
    ar, cmds = None, []
    for k in range(int(duration * rate)):
        p = plant.pose()
        cmd = ctl(k / rate, measured(p, start, ar))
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
    e23d, e32d, de23d, de32d = c.references(0.0, 50.0, -100.0, 16.0)
    assert (e23d, e32d, de23d, de32d) == (50.0, -100.0, 0.0, 0.0)
    e23d, e32d, _, _ = c.references(8.0, 50.0, -100.0, 16.0)
    assert e23d == pytest.approx(25.0) and e32d == pytest.approx(-50.0)
    assert c.references(16.0, 50.0, -100.0, 16.0) == (0.0, 0.0, 0.0, 0.0)
    h = 1e-6
    def ref(t):
        return c.references(t, 50.0, -100.0, 16.0)[0]

    num = (ref(5.0 + h) - ref(5.0 - h)) / (2 * h)
    assert c.references(5.0, 50.0, -100.0, 16.0)[2] == pytest.approx(num, rel=1e-6)


def test_saturation_keeps_curvature_and_bounds():
    v, w = c.saturate(3.0, 1.0, 1.2, math.radians(300))
    assert abs(v) <= 1.2 and w / v == pytest.approx(1.0 / 3.0)
    v, w = c.saturate(0.1, 10.0, 1.2, math.radians(300))
    assert abs(w) == pytest.approx(math.radians(300)) and w / v == pytest.approx(100.0)
    assert c.saturate(0.5, 0.5, 1.2, 5.0) == (0.5, 0.5)


def test_bounded_law_acts_inside_the_band_and_decoupling_outside():
    g = c.Gains()
    ctl = c.EpipolarSMC(g)
    ctl.reset(100.0, -200.0, 100.0, -200.0)
    assert ctl(0.0, c.Measured(100.0, -200.0, math.nan, math.nan)).mode == "decoupling"
    inside = ALPHA * math.tan(0.5 * g.T_h)
    cmd = ctl(1.0, c.Measured(inside, -200.0, math.nan, math.nan))
    assert cmd.mode == "bounded"
    assert abs(cmd.w) == pytest.approx(g.k_w) and abs(cmd.v) in (0.0, pytest.approx(g.k_v))


def test_bounded_law_sign_of_b_drives_e32_toward_its_reference():
    """b of (17) with the signed d23: the bounded v reduces |s_t| (finite-difference check)."""
    g = c.Gains()
    p = Pose(1.0, -4.0, math.atan2(1.0, 4.0) + 0.01)  # inside the band, phi2 - psi2 = 0.01 rad
    ctl = c.EpipolarSMC(g)
    e23, e32 = epipole(p, TARGET, ALPHA), epipole(TARGET, p, ALPHA)
    ctl.reset(e23, e32, e23, e32)
    ref = c.references(4.0, ctl._e23_start, ctl._e32_0, g.T)[1]
    cmd = ctl(4.0, c.Measured(e23, e32, math.nan, math.nan))
    assert cmd.mode == "bounded" and cmd.v != 0.0
    plant = KinematicPlant(1e-3)
    plant.reset(p)
    plant.set_command(cmd.v, 0.0)
    plant.step(1)
    assert abs(epipole(TARGET, plant.pose(), ALPHA) - ref) < abs(e32 - ref)


def test_aligned_start_is_detected():
    ctl = c.EpipolarSMC(c.Gains())
    with pytest.raises(c.AlignedStartError):
        ctl.reset(30.0, 0.0, 30.0, 0.0)


def test_step2_stores_the_aligned_image_and_switches_rotational_feedback():
    start = Pose(2.0, -7.0, math.radians(30))
    g = c.Gains(final_heading="e22ar", e23_switch_px=1.0)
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
    final, cmds = closed_loop(start, c.Gains())
    assert cmds[-1].stop
    assert math.hypot(final.x, final.z) < 0.005
    assert abs(math.degrees(final.phi)) < 0.2


def test_the_paper_law_as_printed_stays_in_the_band_from_a_singular_start():
    """Without the escape band the law cannot leave |phi2 - psi2| < T_h (design.md's trap)."""
    x, z = 1.0, -3.0
    start = Pose(x, z, math.atan2(x, -z) + math.radians(0.5))
    final, _ = closed_loop(start, c.Gains(escape_band=0.0), duration=25.0)
    assert math.hypot(final.x, final.z) > 0.03  # 7.8 cm here, against < 5 mm with the escape


def test_velocities_never_exceed_the_saturation():
    g = c.Gains()
    _, cmds = closed_loop(Pose(-6.0, -16.0, math.radians(-10)), c.Gains(T=32.0))
    assert max(abs(cmd.v) for cmd in cmds) <= g.v_max + 1e-12
    assert max(abs(cmd.w) for cmd in cmds) <= g.w_max + 1e-12
    assert max(abs(cmd.v_raw) for cmd in cmds) > g.v_max  # the raw law does ask for more


def test_missing_measurement_holds_the_last_command():
    ctl = c.EpipolarSMC(c.Gains())
    ctl.reset(100.0, -200.0, 100.0, -200.0)
    first = ctl(0.0, c.Measured(100.0, -200.0, math.nan, math.nan))
    held = ctl(0.1, c.Measured(math.nan, -200.0, math.nan, math.nan))
    assert held.mode == "hold" and (held.v, held.w) == (first.v, first.w)


@pytest.mark.parametrize("c1,c2", [(Pose(2.0, -7.0, 0.5), Pose(0.4, -3.0, 0.2)),
                                   (Pose(-1.0, -3.0, -0.2), Pose(-0.1, -0.5, 0.05)),
                                   (Pose(0.6, -2.5, 0.3), Pose(0.02, -0.2, 0.01))])
def test_triangle_ratios_give_the_true_distance_ratios(c1, c2):
    """Law of sines on the triangle C1 C2 C3 from the epipoles alone (distances = "triangle")."""
    r = c.triangle_ratios(epipole(c1, TARGET, ALPHA), epipole(TARGET, c1, ALPHA),
                          epipole(c1, c2, ALPHA), epipole(TARGET, c2, ALPHA), ALPHA)
    d13 = math.hypot(c1.x, c1.z)
    assert r[0] == pytest.approx(math.hypot(c2.x, c2.z) / d13, rel=1e-9)
    assert r[1] == pytest.approx(math.hypot(c1.x - c2.x, c1.z - c2.z) / d13, rel=1e-9)


def test_triangle_ratios_refuse_a_collinear_triangle():
    c1 = Pose(1.0, -3.0, 0.3)
    assert c.triangle_ratios(epipole(c1, TARGET, ALPHA), epipole(TARGET, c1, ALPHA), math.nan,
                             epipole(TARGET, c1, ALPHA), ALPHA) is None


@pytest.mark.parametrize("frac,step,mode", [(1.0, 1, "hold"), (0.7, 2, "depth_e21")])
def test_step2_early_when_i2_i3_is_unmeasurable_late_in_step1(frac, step, mode):
    """Late in step 1 (t >= step2_early_frac T) a NaN e23/e32 with usable e12/e21 starts step 2
    (storing I2ar; e23 unusable, so w from e21) instead of holding; before that, and always with
    the paper's 1.0, the command is held."""
    ctl = c.EpipolarSMC(c.Gains(T=10.0, step2_early_frac=frac))
    ctl.reset(e13=-60.0, e31=-30.0, e23_0=-40.0, e32_0=-120.0)
    ctl(0.0, c.Measured(-40.0, -120.0, math.nan, math.nan))
    lost = c.Measured(math.nan, math.nan, -55.0, -20.0)
    assert ctl(6.9, lost).mode == "hold"
    cmd = ctl(8.0, lost)
    assert (cmd.step, cmd.mode) == (step, mode)
    assert cmd.store_aligned == (step == 2)


def test_step2_early_waits_for_a_loss_that_lasts():
    """With step2_early_periods = 3 a one-frame dropout late in step 1 holds (a glitch), and three
    periods in a row without e23, e32 start step 2."""
    ctl = c.EpipolarSMC(c.Gains(T=10.0, step2_early_frac=0.7, step2_early_periods=3))
    ctl.reset(e13=-60.0, e31=-30.0, e23_0=-40.0, e32_0=-120.0)
    ctl(0.0, c.Measured(-40.0, -120.0, math.nan, math.nan))
    lost = c.Measured(math.nan, math.nan, -55.0, -20.0)
    assert ctl(8.0, lost).mode == "hold"
    assert ctl(8.1, c.Measured(-30.0, -100.0, -55.0, -20.0)).step == 1  # measured again
    assert [ctl(t, lost).step for t in (8.2, 8.3, 8.4)] == [1, 1, 2]


@pytest.mark.parametrize("on,step,mode", [(False, 1, "hold"), (True, 2, "depth_e21")])
def test_step2_at_once_when_i2_i3_has_no_parallax(on, step, mode):
    """With step2_no_parallax, an I2-I3 pair reported without parallax (near C3) starts step 2 at
    any time in step 1, even before step2_early_frac T; a NaN for another reason still holds."""
    ctl = c.EpipolarSMC(c.Gains(T=10.0, step2_early_frac=0.7, step2_no_parallax=on))
    ctl.reset(e13=-60.0, e31=-30.0, e23_0=-40.0, e32_0=-120.0)
    ctl(0.0, c.Measured(-40.0, -120.0, math.nan, math.nan))
    assert ctl(3.0, c.Measured(math.nan, math.nan, -55.0, -20.0)).mode == "hold"
    cmd = ctl(3.1, c.Measured(math.nan, math.nan, -55.0, -20.0, no_parallax23=True))
    assert (cmd.step, cmd.mode) == (step, mode)
    assert cmd.store_aligned == (step == 2)

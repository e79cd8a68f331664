"""Issue 26: a far start that lags its references, a quiet stop, step 2's pace (k0 = auto, the
heading's turn rate), the mirror of a Fig. 4b start kept in view, and headings all round."""

import math
from collections import deque

import pytest

from epivs_mj.config.gains import Gains
from epivs_mj.geometry import TARGET, Pose, epipole
from epivs_mj.laws import smc as c
from epivs_mj.laws.arrival import reached
from epivs_mj.laws.references import e23_reference_start
from epivs_mj.studies.sweep_file import RandomStarts
from tests.test_controller import ALPHA, closed_loop


def _err(p: Pose) -> tuple[float, float]:
    return math.hypot(p.x, p.z), abs(math.degrees(p.phi))


def test_a_far_start_that_lags_its_references_drives_at_full_speed():
    """(-5.89, -15.19, -34 deg), 16.3 m away under the believed 5 m: the path raises the belief at
    5 s, when the robot lags e32's reference. The decoupled v is then large because of the lag,
    not the singularity, and the robot drives to catch up. Scaling the whole v by 2 v_max / |v|
    made it crawl at 0.05-0.7 m/s for 14 s, and it timed out at 30 s with T_s = 16 s."""
    start = Pose(-5.8929, -15.1853, math.radians(-34.142))
    g = Gains(T_s=16.0).resolved(50.0, 0.0)
    final, cmds = closed_loop(start, g, rate=50.0, duration=30.0)
    assert cmds[-1].stop
    pos, head = _err(final)
    assert pos < 0.01 and head < 0.5
    decoupled = [cm.v for cm in cmds[300:750] if cm.mode == "decoupling"]  # 6-15 s
    assert decoupled and min(decoupled) > 0.5


def test_a_quiet_window_stops_on_its_last_value():
    """No noise: a decay already within the tolerance stops, where the window's mean lags it
    (at 5 Hz a decay at 1 / s has a mean 2.5 times its last value). A noisy window keeps the
    mean's test."""
    decay = deque((math.exp(-0.2 * k) for k in range(8)), maxlen=8)
    last = decay[-1]
    assert reached(last, decay, 1.1 * last, 10.0)
    assert sum(decay) / len(decay) > 1.1 * last  # the mean's test alone would not have stopped
    noisy = deque((0.3 * (-1) ** k + 0.6 for k in range(8)), maxlen=8)  # sigma 0.73, mean 0.6
    assert not reached(0.05, noisy, 0.06, 10.0)  # the mean is beyond its gate 2 sigma / sqrt(8)


@pytest.mark.parametrize("rate, latency, want", [(50.0, 0.0, 3.0), (10.0, 0.1, 1.0),
                                                 (5.0, 0.15, 1.0), (20.0, 0.05, 1.5),
                                                 (10.0, 0.0, 1.5)])
def test_k0_auto_follows_the_delay(rate, latency, want):
    assert Gains().resolved(rate, latency).k0 == pytest.approx(want)
    assert Gains.of_profile("paper").resolved(rate, latency).k0 == 1.0
    assert Gains.of_profile("printed").k0 == 1.0


def test_the_law_refuses_an_unresolved_k0():
    with pytest.raises(ValueError, match="k0"):
        c.EpipolarSMC(Gains(threshold_rad=0.05, boundary_px=1.0))


def _step2_turn(turn_rate: float) -> list[float]:
    """|w| of step 2 on e21 for a robot near C3 turned 70 deg off (e23 lost to one side, so
    eq. (22)'s switch comes after e23_switch_periods)."""
    c1, p = Pose(1.0, -3.0, math.radians(10.0)), Pose(0.02, -0.05, math.radians(70.0))
    g = Gains(T_s=0.1, turn_rate=turn_rate).resolved(10.0, 0.1)
    ctl = c.EpipolarSMC(g)
    e13, e31 = epipole(c1, TARGET, ALPHA), epipole(TARGET, c1, ALPHA)
    ctl.reset(e13, e31, e13, e31)
    m = c.Measured(epipole(p, TARGET, ALPHA), epipole(TARGET, p, ALPHA), epipole(c1, p, ALPHA),
                   epipole(p, c1, ALPHA))
    return [abs(cm.w) for cm in (ctl(0.2 + 0.1 * k, m) for k in range(6)) if cm.mode == "depth_e21"]


def test_step2_turns_at_the_pace_of_its_heading_error():
    """turn_rate 1 / s: a heading 70 deg off turns at about 1.2 rad/s, not at k_w = 0.1 rad/s."""
    fast, slow = _step2_turn(1.0), _step2_turn(0.0)
    assert fast and slow
    assert min(fast) > 0.8 and max(slow) <= 0.1 + 1e-12


def test_the_mirror_of_a_fig4b_start_stays_in_view():
    """e23(0) = -312 px on the side of e32(0) = -522 px: the paper's mirror is +312 px (27.5 deg
    past the target's direction); mirror_max_deg = 15 starts it at alpha tan(15 deg), above the
    floor. A direct start (Fig. 4a) keeps its own e23(0)."""
    g = Gains().resolved(10.0, 0.1)
    cap = math.radians(g.mirror_max_deg)
    assert e23_reference_start(-312.0, -522.0, ALPHA, g.T_h, g.escape_band, g.escape_ratio, cap) \
        == pytest.approx(ALPHA * math.tan(cap))
    assert e23_reference_start(-312.0, -522.0, ALPHA, g.T_h, g.escape_band, g.escape_ratio) \
        == pytest.approx(312.0)
    assert e23_reference_start(312.0, -522.0, ALPHA, g.T_h, g.escape_band, g.escape_ratio, cap) \
        == pytest.approx(312.0)
    assert Gains.of_profile("paper").mirror_max_deg == 90.0


def test_random_headings_all_round_stay_in_range():
    starts = RandomStarts(n=200, seed=1, x=(-1.5, 1.5), z=(-4.0, -1.2),
                          heading_off_deg=(-180.0, 180.0)).draw()
    phis = [phi for _, _, phi in starts]
    assert all(-180.0 < phi <= 180.0 for phi in phis)
    assert min(phis) < -150.0 and max(phis) > 150.0

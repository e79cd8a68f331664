"""The rendered lab on generic features with its codes unused (``vision.features = "sift"``), the
defaults otherwise (``vision.descriptors = "auto"``: the opponent colour channels; I1-I2 pairs
relinked by descriptor, ``GenericParams.relink12``): starts that failed on the luma alone, or on
the I1-I2 pairs of tracks followed since I1, converge.

Measured over the 14 starts of ``studies/features_lab_starts``: luma, track pairs 8 of 14 (p95
100.7 cm); luma, relinked 9; opponent, track pairs 8 (p95 13.6 cm); opponent, relinked 13 and one
stopped within the goal (p95 1.86 cm); the same on the planar estimator (``vision.estimator =
"auto"``), 14 of 14 (p95 2.14 cm, 0.28 deg)."""

import pytest
from conftest import SCENARIOS

from epivs_mj.config import scenario
from epivs_mj.run import loop

LAB = SCENARIOS / "rendered" / "lab_direct.toml"

pytestmark = pytest.mark.usefixtures("render_backend")


def _run(tmp_path, x: float, z: float, phi_deg: float, *more: str) -> dict:
    scn = scenario.load(LAB, ['vision.features="sift"', f"start.x={x}", f"start.z={z}",
                              f"start.phi_deg={phi_deg}", *more])
    return loop.run(scn, tmp_path / "run")


@pytest.mark.slow
def test_a_near_start_turned_45_deg_keeps_the_target_on_colour_descriptors(tmp_path):
    """(-1.2, -1.2, -45 deg): on the luma the squares, alike in grey, matched I3 too rarely as the
    law turned the view (fewer than 30 I2-I3 pairs at 2.7 s: ``invalid_epipole``)."""
    m = _run(tmp_path, -1.2, -1.2, -45.0)
    assert m["converged"], (m["stop_reason"], m["message"])
    assert m["final_error"]["position_m"] < 0.03 and m["final_error"]["heading_deg"] < 1.0


@pytest.mark.long
def test_a_far_start_near_the_axis_reaches_the_depth_on_relinked_pairs(tmp_path):
    """(0.4, -3.5, 21.5 deg): e12 moves about 10 px per metre of depth there, and the I1-I2 pairs
    of tracks followed since I1 jumped by 3 px at each re-detection (a timeout 3.7 cm out)."""
    m = _run(tmp_path, 0.4, -3.5, 21.52)
    assert m["converged"], (m["stop_reason"], m["message"])
    assert m["final_error"]["position_m"] < 0.03 and m["final_error"]["heading_deg"] < 1.0


@pytest.mark.slow
def test_a_wide_start_ends_on_the_target_heading_on_the_planar_estimator(tmp_path):
    """(-0.9, -1.2, -44.87 deg): MAGSAC++ put the I1-I3 pair's e31 (450 px out) 9.6 px off, and
    the law, which ends step 2 at e21 = e31, stopped 0.80 deg off the target's heading (``stopped_short``
    at the 8 px image check); the planar estimator's e31 is 1.1 px off."""
    m = _run(tmp_path, -0.9, -1.2, -44.87)
    assert m["converged"], (m["stop_reason"], m["message"])
    assert m["final_error"]["position_m"] < 0.03 and m["final_error"]["heading_deg"] < 0.4

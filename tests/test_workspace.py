"""The MuJoCo robot across the documented workspace, exact epipoles, 10 Hz, 100 ms latency."""

import math

import numpy as np
import pytest
from conftest import PAPER_LAB, SCENARIOS

from epivs_mj.config import scenario
from epivs_mj.run import loop

LAB = SCENARIOS / "lab" / "exact_mujoco.toml"

#: Starts over the workspace: 0.25 <= |x| <= 1.5 m, z in [-4, -1.2] m, heading within 20 deg of
#: facing the target (phi = atan2(x, -z) + offset).
STARTS = [(x, z, off) for x, z, off in [
    (-1.5, -4.0, -20.0), (-1.5, -1.2, 20.0), (1.5, -4.0, 20.0), (1.5, -1.2, -20.0),
    (0.25, -4.0, 0.0), (-0.25, -1.2, 20.0), (0.8, -2.5, 0.0), (-0.6, -3.0, 10.0),
    (1.0, -1.8, -10.0), (-1.1, -2.2, -15.0), (0.4, -3.5, 15.0), (-0.3, -2.0, -5.0)]]


def test_workspace_starts_converge_on_the_mujoco_plant(tmp_path):
    pos, head = [], []
    for i, (x, z, off) in enumerate(STARTS):
        phi = math.degrees(math.atan2(x, -z)) + off
        scn = scenario.load(LAB, [f"start.x={x}", f"start.z={z}", f"start.phi_deg={phi}"])
        m = loop.run(scn, tmp_path / str(i))
        assert m["converged"], (x, z, off, m["stop_reason"], m["message"])
        assert m["max_abs_v"] <= 1.2 + 1e-12
        pos.append(m["final_error"]["position_m"])
        head.append(m["final_error"]["heading_deg"])
    assert np.percentile(pos, 95) <= 0.02
    assert np.percentile(head, 95) <= 1.0


def test_lab_scenario_runs_the_wheels(tmp_path):
    m = loop.run(scenario.load(LAB), tmp_path)
    assert m["converged"]
    import csv

    rows = list(csv.DictReader(open(tmp_path / "log.csv")))
    moving = [r for r in rows if r["mode"] not in ("final", "stop") and abs(float(r["v"])) > 0.3]
    assert moving
    # Achieved wheel speeds follow the commands within 10 % once the motion settles.
    r = moving[len(moving) // 2]
    assert float(r["wl"]) == pytest.approx(float(r["wl_cmd"]), rel=0.1, abs=0.2)


def test_a_far_start_that_stops_short_is_named(tmp_path):
    """6 m away, with the lab's former settings (the paper's law, T_s = 15 s), step 1 ends off
    the target's axis; the law's |e12 - e13| stop then holds on the line C1-C3, 2.4 m short. The
    arrival check (controller.stop_image_px, from the scene's points under exact sensing) names it
    stopped_short instead of converged. The robust defaults reach the target from there."""
    start = ["start.x=2.5366", "start.z=-5.6564", "start.phi_deg=22.053"]
    m = loop.run(scenario.load(LAB, start + PAPER_LAB), tmp_path)
    assert m["stop_reason"] == "stopped_short" and not m["converged"], m["message"]
    assert m["final_error"]["position_m"] > 1.0
    m = loop.run(scenario.load(LAB, start), tmp_path / "robust")
    assert m["converged"] and m["final_error"]["position_m"] < 0.02, m["message"]


def _fewest_shared_corners(tmp_path, x, z, off):
    """Run the lab scenario (exact epipoles) from a start; the fewest corners that the current
    image shares with the target image along the law's path (patterns.shared_corners)."""
    import csv

    from epivs_mj.geometry import Camera, Pose
    from epivs_mj.world import patterns

    phi = math.degrees(math.atan2(x, -z)) + off
    m = loop.run(scenario.load(LAB, [f"start.x={x}", f"start.z={z}", f"start.phi_deg={phi}"]), tmp_path)
    assert m["converged"]
    rows = list(csv.DictReader(open(tmp_path / "log.csv")))
    return min(patterns.shared_corners(Camera(), Pose(float(r["x"]), float(r["z"]), float(r["phi"])))
               for r in rows[::3])


@pytest.mark.parametrize("x,z,off", [(1.2, -1.2, 0.0), (-1.5, -4.0, -20.0), (-0.9, -1.2, -8.0)])
def test_rendered_workspace_keeps_the_target_in_view(tmp_path, x, z, off):
    """At the edges of patterns.rendered_workspace the law's path keeps >= 80 corners of the
    target image in view (the rendered loop needs vision.min_corners = 30)."""
    from epivs_mj.world import patterns

    assert patterns.rendered_workspace(x, z, off)
    assert _fewest_shared_corners(tmp_path, x, z, off) >= 80


def test_near_corner_start_turns_the_target_out_of_view(tmp_path):
    """From a near corner of the lab workspace the first turn (sigma of eq. 18) heads the camera
    ~66 deg off the target's axis: the view shares almost nothing with the target image there, so
    this start is outside the rendered workspace (and a rendered run stops, test_vision.py)."""
    from epivs_mj.world import patterns

    assert not patterns.rendered_workspace(1.5, -1.2, -20.0)
    assert _fewest_shared_corners(tmp_path, 1.5, -1.2, -20.0) < 30

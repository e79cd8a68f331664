"""The rendered closed loop across its workspace (patterns.rendered_workspace), 10 Hz, 100 ms latency,
no added noise: every start converges, and the measured epipoles match eqs. (3)-(5)."""

import csv
import math

import numpy as np
import pytest
from conftest import SCENARIOS

from epivs_mj.config import scenario
from epivs_mj.geometry import TARGET, Pose, alpha_x, epipole
from epivs_mj.run import loop
from epivs_mj.world import patterns

LAB = SCENARIOS / "rendered" / "lab_direct.toml"

#: (x, z, heading offset from facing the target, deg): the far corners, the near edge (bearing plus
#: offset at the workspace's 45 deg), the axis, and starts between.
STARTS = [(-1.5, -4.0, -20.0), (1.5, -4.0, 20.0), (-1.2, -1.2, 0.0), (1.2, -1.2, 0.0),
          (0.25, -4.0, 0.0), (-0.25, -1.2, 20.0), (0.8, -2.5, 0.0), (-0.6, -3.0, 10.0),
          (1.0, -1.8, -10.0), (-1.1, -2.2, -15.0), (0.4, -3.5, 15.0), (-0.3, -2.0, -5.0),
          (1.5, -1.6, 0.0), (-0.9, -1.2, -8.0)]


pytestmark = pytest.mark.usefixtures("render_backend")


def _epipole_errors(log: list[dict], alpha: float) -> dict[str, list[float]]:
    """|measured - analytic| (px) of e23, e32, e12, e21 in each period whose pair's baseline is
    at least 1 m (the analytic values from the logged true poses)."""
    c1 = Pose(float(log[0]["x"]), float(log[0]["z"]), float(log[0]["phi"]))
    out: dict[str, list[float]] = {"e23": [], "e32": [], "e12": [], "e21": []}
    for r in log:
        if r["mode"] in ("final", "stop"):
            continue
        c2 = Pose(float(r["x"]), float(r["z"]), float(r["phi"]))
        for key, (a, b) in {"e23": (c2, TARGET), "e32": (TARGET, c2), "e12": (c1, c2),
                            "e21": (c2, c1)}.items():
            if r[key] and math.hypot(a.x - b.x, a.z - b.z) >= 1.0:
                out[key].append(abs(float(r[key]) - epipole(a, b, alpha)))
    return out


@pytest.mark.slow
def test_every_rendered_workspace_start_converges(tmp_path):
    pos, head = [], []
    errors: dict[str, list[float]] = {"e23": [], "e32": [], "e12": [], "e21": []}
    for i, (x, z, off) in enumerate(STARTS):
        assert patterns.rendered_workspace(x, z, off)
        phi = math.degrees(math.atan2(x, -z)) + off
        scn = scenario.load(LAB, [f"start.x={x}", f"start.z={z}", f"start.phi_deg={phi}"])
        m = loop.run(scn, tmp_path / str(i))
        assert m["converged"], (x, z, off, m["stop_reason"], m["message"])
        pos.append(m["final_error"]["position_m"])
        head.append(m["final_error"]["heading_deg"])
        log = list(csv.DictReader(open(tmp_path / str(i) / "log.csv")))
        for k, v in _epipole_errors(log, alpha_x(scn.camera.focal_mm, scn.camera.pixel_um)).items():
            errors[k] += v
    print(f"position p50 {100 * np.median(pos):.2f} cm, p95 {100 * np.percentile(pos, 95):.2f} cm; "
          f"heading p95 {np.percentile(head, 95):.3f} deg")
    assert np.median(pos) <= 0.015 and np.percentile(pos, 95) <= 0.03
    assert np.percentile(head, 95) <= 1.0
    for k, v in errors.items():
        assert len(v) > 100, k
        assert np.median(v) <= 1.5 and np.percentile(v, 95) <= 5.0, (k, np.median(v), np.percentile(v, 95))


@pytest.mark.slow
def test_a_near_corner_start_outside_the_workspace_stops_named(tmp_path):
    """From (1.5, -1.2) looking 20 deg inside the target, the law's first turn heads the camera past
    every corner the target image sees (tests/test_workspace.py): the run stops within a few
    seconds, named, instead of driving blind."""
    x, z, off = 1.5, -1.2, -20.0
    assert not patterns.rendered_workspace(x, z, off)
    phi = math.degrees(math.atan2(x, -z)) + off
    m = loop.run(scenario.load(LAB, [f"start.x={x}", f"start.z={z}", f"start.phi_deg={phi}"]), tmp_path)
    assert m["stop_reason"] in ("invalid_epipole", "lost_features") and not m["converged"]
    assert "I2-I3" in m["message"] or "tracks" in m["message"]
    assert m["sim_time_s"] < 5.0


@pytest.mark.slow
@pytest.mark.parametrize("x, z, phi_deg, seed", [(0.25, -4.0, 3.576, 104), (1.2, -1.2, 45.0, 100)])
def test_noisy_starts_that_once_stopped_centimetres_off_converge(tmp_path, x, z, phi_deg, seed):
    """0.5 px of corner noise. The near-axis start stopped 16.2 cm short on the e12 depth alone
    (``controller.depth_cue = "zoom"`` trims it); the steep one reached C3 by T/2 with its heading
    30 deg off and kept 8.5 cm of lateral error (``controller.escape_ratio`` keeps its depth).
    As in scenarios/studies/defaults_rendered.toml, without lab_direct's arrival check (8 px RMS
    from I3, a report: 0.66 deg of heading is 7 px)."""
    scn = scenario.load(LAB, [f"start.x={x}", f"start.z={z}", f"start.phi_deg={phi_deg}",
                              f"seed={seed}", "camera.noise_px=0.5", "controller.stop_image_px=0"])
    m = loop.run(scn, tmp_path / "run")
    assert m["converged"], (m["stop_reason"], m["message"])
    assert m["final_error"]["position_m"] < 0.03 and m["final_error"]["heading_deg"] < 1.0

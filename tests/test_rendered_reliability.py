"""The rendered loop as a user meets it: determinism, interruption, starts without patterns, faults."""

import json

import pytest
from conftest import PAPER_LAB, SCENARIOS, interrupt_run

from epivs_mj.config import scenario
from epivs_mj.run import loop

LAB = SCENARIOS / "rendered" / "lab_direct.toml"


pytestmark = pytest.mark.usefixtures("render_backend")


def test_same_rendered_scenario_and_seed_give_identical_logs(tmp_path):
    """Image noise, LK, MAGSAC and the physics: byte-identical log.csv run to run."""
    over = ["duration_s=2.5", "camera.noise_px=0.3"]
    for name in ("a", "b"):
        loop.run(scenario.load(LAB, over), tmp_path / name)
    a, b = ((tmp_path / n / "log.csv").read_bytes() for n in ("a", "b"))
    assert a == b and a.count(b"\n") >= 26
    loop.run(scenario.load(LAB, [*over, "seed=7"]), tmp_path / "c")
    assert (tmp_path / "c" / "log.csv").read_bytes() != a  # the seed drives the noise


def test_start_that_sees_no_patterns_exits_2_with_one_line(cli, tmp_path):
    """Without the search turn (controller.search = false, the paper's: it starts with the target
    in view) a start that sees no pattern is refused; tests/test_search.py has the search."""
    r = cli("run", str(LAB), "--out", str(tmp_path / "o"), "--set", "start.phi_deg=85.0",
            "--set", "controller.search=false")
    assert r.returncode == 2, r.stderr
    assert r.stderr.count("\n") == 1 and "Traceback" not in r.stderr
    assert r.stderr.startswith("epivs-mj: error: ") and "identified corners" in r.stderr


def test_start_that_sees_none_of_the_targets_corners_exits_2(cli, tmp_path):
    """(-1.5, -1.2) looking 20 deg beyond the bearing sees a wing only, which the target image does
    not: without the search turn, refused at the start with one line, not a run that fails."""
    r = cli("run", str(LAB), "--out", str(tmp_path / "o"), "--set", "start.x=-1.5",
            "--set", "start.z=-1.2", "--set", "start.phi_deg=-71.34", "--set", "controller.search=false")
    assert r.returncode == 2, r.stderr
    assert r.stderr.count("\n") == 1 and "shares 0 identified corners" in r.stderr


def test_interrupted_rendered_run_keeps_its_rows(tmp_path):
    out = tmp_path / "run"
    p, err = interrupt_run(LAB, out, 12)
    assert p.returncode == 130, err
    m = json.loads((out / "metrics.json").read_text())
    assert m["stop_reason"] == "interrupted" and not m["converged"]
    lines = (out / "log.csv").read_text().splitlines()
    assert len(lines) == m["steps"] + 2 and len(lines) >= 12 and lines[-1].split(",")[9] == "final"
    assert "Traceback" not in err


def test_patterns_occluded_mid_run_stop_with_lost_features(tmp_path):
    m = loop.run(scenario.load(LAB, ["faults.occlusion_box=[0.0, 0.0, 1.0, 1.0]",
                                     "faults.occlusion_window_s=[1.0, 30.0]"]), tmp_path)
    assert m["stop_reason"] == "lost_features" and not m["converged"]
    assert 1.0 <= m["sim_time_s"] < 2.5
    assert (tmp_path / "log.csv").read_text().count("\n") >= 11


def test_partial_occlusion_still_converges(tmp_path):
    """A quarter of the image hidden for 3 s: tracks there are lost, re-found after, the run ends well."""
    m = loop.run(scenario.load(LAB, ["faults.occlusion_box=[0.0, 0.0, 0.25, 1.0]",
                                     "faults.occlusion_window_s=[2.0, 5.0]"]), tmp_path)
    assert m["converged"], m["message"]
    assert m["final_error"]["position_m"] <= 0.03


def test_a_stop_short_of_the_target_is_not_called_converged(tmp_path):
    """6 m away, with the lab's former settings, T_s = 15 s ends step 1 off the target's axis;
    the law's |e12 - e13| stop then holds on the line C1-C3, metres short of the target (as in
    tests/test_workspace.py with exact epipoles); the image check names it instead of
    'converged'."""
    start = ["start.x=2.5366", "start.z=-5.6564", "start.phi_deg=22.053"]
    m = loop.run(scenario.load(LAB, start + PAPER_LAB + ["controller.stop_px=0.3",
                                                         'controller.step2_entry="parallax"',
                                                         "limits.diverge_rise_m=0.0"]),
                 tmp_path)  # the divergence guard (tests/test_loop.py) off: this tests the arrival check
    assert m["stop_reason"] == "stopped_short" and not m["converged"], m["message"]
    # 2.91 m short with the identification of 857cc0f, whose e23 was up to 51 px off in the first
    # 6 s here; 0.88 m since tracks keep their identity (e23 within 1.8 px there); 0.28 m with
    # vision.lk_predict and the 0.5 px no-parallax floor together (3.17 m and 3.27 m with either
    # alone): where this stop falls moves with the tracks' sub-pixel positions; that it falls
    # short of the target (which a converged run reaches within 3 cm) and is named so holds.
    assert m["final_error"]["position_m"] > 0.1
    assert "px RMS from the target image" in m["message"]

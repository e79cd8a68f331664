"""The paper's scenarios in the ideal modes: final pose error (the issue's goals)."""

import json
import math

import pytest
from conftest import SCENARIOS

from epivs_mj.config import scenario
from epivs_mj.run import loop

PAPER = sorted((SCENARIOS / "paper").glob("*.toml"))


@pytest.mark.parametrize("path", PAPER, ids=lambda p: p.stem)
def test_paper_scenario_files_validate(path):
    scn = scenario.load(path)
    scenario.check_runnable(scn, path.name)
    assert scenario.load(path) == scenario.from_dict(
        __import__("tomllib").loads(scenario.dumps(scn)))  # resolved file loads back identically


@pytest.mark.parametrize("path", [p for p in PAPER if p.stem.startswith("fig5")] +
                         [SCENARIOS / "paper" / "real_experiment.toml"], ids=lambda p: p.stem)
@pytest.mark.parametrize("sensing", ["exact", "points"])
def test_paper_starts_converge_at_50hz(path, sensing, tmp_path):
    """exact at 50 Hz: <= 5 mm, <= 0.2 deg; noise-free points at 50 Hz: <= 1 cm, <= 0.5 deg."""
    scn = scenario.load(path, [f"sensing='{sensing}'", "camera.rate_hz=50.0"])
    m = loop.run(scn, tmp_path)
    assert m["converged"], m["message"]
    pos, head = (0.005, 0.2) if sensing == "exact" else (0.01, 0.5)
    assert m["final_error"]["position_m"] <= pos
    assert m["final_error"]["heading_deg"] <= head
    assert m["max_abs_v"] <= 1.2 + 1e-12 and m["max_abs_w"] <= math.radians(300) + 1e-12


@pytest.mark.parametrize("focal_mm", [4.0, 5.0, 7.0, 8.0, 10.0])
def test_fig7_true_focal_differs_from_the_belief(focal_mm, tmp_path):
    scn = scenario.load(SCENARIOS / "paper" / "fig7_focal.toml", [f"camera.focal_mm={focal_mm}"])
    assert scn.controller.focal_mm == 6.0
    m = loop.run(scn, tmp_path)
    assert m["converged"], m["message"]
    assert m["final_error"]["position_m"] <= 0.01
    assert m["final_error"]["heading_deg"] <= 0.5


@pytest.mark.parametrize("x0_px", [-10.0, 10.0])
def test_fig7_principal_point_offset(x0_px, tmp_path):
    scn = scenario.load(SCENARIOS / "paper" / "fig7_focal.toml", [f"camera.principal_px=[{x0_px}, 0.0]"])
    m = loop.run(scn, tmp_path)
    assert m["converged"], m["message"]
    assert m["final_error"]["position_m"] <= 0.05


@pytest.mark.parametrize("seed", range(5))
def test_fig8_noise_converges_for_any_seed(seed, tmp_path):
    scn = scenario.load(SCENARIOS / "paper" / "fig8_noise.toml", [f"seed={seed}"])
    m = loop.run(scn, tmp_path)
    assert m["converged"], m["message"]
    assert m["final_error"]["position_m"] <= 0.05
    assert m["final_error"]["heading_deg"] <= 1.0
    saved = json.loads((tmp_path / "metrics.json").read_text())
    assert saved["final_error"] == pytest.approx(m["final_error"])

"""The table shared by the sweep's reports (studies.condition_report), DIR/features.md
(studies.features_report: each generic detector's epipoles judged by the issue's 1.5 px, what
"auto" picks without codes) and scenarios/studies/features.toml. Fabricated rows and run folders,
no rendering."""

from __future__ import annotations

import math
from pathlib import Path

import pytest
from conftest import RENDERED_TOML

from epivs_mj.config.scenario import load
from epivs_mj.geometry import TARGET, Pose, epipole
from epivs_mj.studies import camera_report, condition_report, features_report
from epivs_mj.studies.sweep_file import load_sweep

RENDERED = RENDERED_TOML

FEATURES = Path(__file__).resolve().parents[1] / "scenarios" / "studies" / "features.toml"

#: (condition, scene, vision.features, epipole offset px, goal reached, matches, inlier ratio,
#: track_ms + estimate_ms of each period)
RUNS = (("lab coded", "lab", "coded", 0.2, True, 300, 0.98, (4.0, 6.0)),
        ("lab orb", "lab", "orb", 2.0, True, 120, 0.80, (30.0, 40.0)),
        ("gallery orb", "gallery", "orb", 3.0, False, 40, 0.60, (30.0, 50.0)),
        ("gallery sift", "gallery", "sift", 0.6, True, 250, 0.95, (90.0, 110.0)),
        ("gallery sift", "gallery", "sift", 0.8, True, 200, 0.90, (100.0, 120.0)))


def _scenario_text(scene: str, features: str) -> str:
    return f'scene = "{scene}"\n' + RENDERED + f'[vision]\nfeatures = "{features}"\n'


def _log(run: Path, offset_px: float) -> None:
    """log.csv: three periods 1-2.6 m from the target, e23 and e32 ``offset_px`` off eqs. (3)-(5),
    and one 0.5 m from it whose error (100 px) must not count."""
    cam = load(run / "scenario.toml").camera
    alpha, x0 = cam.camera.alpha, float(cam.principal_px[0])
    lines = ["t,x,z,phi,e23,e32"]
    for t, (x, z, phi) in enumerate(((0.8, -2.5, 0.1745), (0.6, -1.6, 0.2), (0.3, -1.0, 0.1),
                                     (0.1, -0.5, 0.05))):
        c2 = Pose(x, z, phi)
        off = offset_px if math.hypot(x, z) >= 1.0 else 100.0
        lines.append(f"{t},{x},{z},{phi},{epipole(c2, TARGET, alpha) + x0 + off},"
                     f"{epipole(TARGET, c2, alpha) + x0 - off}")
    (run / "log.csv").write_text("\n".join(lines) + "\n")


def _fabricate(tmp_path: Path) -> tuple[object, list[dict]]:
    (tmp_path / "base.toml").write_text(RENDERED)
    sweep = tmp_path / "sw.toml"
    text = 'base = "base.toml"\nname = "feats"\n'
    for cond in dict.fromkeys(r[0] for r in RUNS):
        scene, feats = next((r[1], r[2]) for r in RUNS if r[0] == cond)
        text += f'[[conditions]]\nname = "{cond}"\nscene = "{scene}"\nvision.features = "{feats}"\n'
    sweep.write_text(text)
    rows = []
    for i, (cond, scene, feats, off, goal, matches, ratio, costs) in enumerate(RUNS):
        run = tmp_path / "runs" / f"r{i}"
        run.mkdir(parents=True)
        (run / "scenario.toml").write_text(_scenario_text(scene, feats))
        _log(run, off)
        (run / "timing.csv").write_text(
            "t,render_ms,track_ms,estimate_ms,control_ms\n"
            + "".join(f"{k / 10},5.0,{c - 2.0},2.0,0.1\n" for k, c in enumerate(costs)))
        rows.append({"condition": cond, "run_dir": f"runs/r{i}", "converged": str(goal),
                     "goal_reached": str(goal), "stop_reason": "converged" if goal else "time_limit",
                     "position_m": "0.01" if goal else "0.4", "heading_deg": "0.2",
                     "min_target_matches": str(matches), "inlier_ratio23": str(ratio)})
    return load_sweep(sweep), rows


def test_condition_table_has_a_row_per_condition_with_every_column(tmp_path):
    sw, rows = _fabricate(tmp_path)
    lines, stats = condition_report.table(rows, tmp_path, [])
    assert lines[0] == "| " + " | ".join(condition_report.COLUMNS) + " |"
    assert [s.name for s in stats] == ["lab coded", "lab orb", "gallery orb", "gallery sift"]
    sift = stats[-1]
    assert (sift.runs, sift.converged, sift.goal_reached) == (2, 2, 2)
    assert sift.epipole_px == pytest.approx(0.7)         # median of the runs' 0.6 and 0.8
    assert sift.fewest_matches == 200 and sift.inlier_ratio == pytest.approx(0.925)
    assert sift.vision_ms == pytest.approx(105.0)         # median of the runs' 100 and 110
    assert "| gallery orb | 1 | 0 | 0 | 40.00 | 0.20 | 3.00 | 40 | 0.60 | 40.0 | time_limit 1 |" in lines
    # a run folder without its files: "-", not an error
    bare = [{"condition": "x", "run_dir": "runs/missing", "stop_reason": "error"}]
    assert condition_report.table(bare, tmp_path, [])[0][-1] == \
        "| x | 1 | 0 | 0 | - | - | - | - | - | - | error 1 |"


def test_label_appends_grid_keys_to_a_condition():
    row = {"condition": "lab orb", "camera.noise_px": 0.5}
    assert condition_report.label(row, ["camera.noise_px"]) == "lab orb, camera.noise_px = 0.5"
    assert condition_report.label({"vision.features": "orb"}, ["vision.features"]) == \
        "vision.features = orb"
    assert condition_report.label({}, []) == "all"


def test_features_report_judges_each_generic_detector_by_its_rule(tmp_path):
    sw, rows = _fabricate(tmp_path)
    assert features_report.varies(sw) and not camera_report.varies(sw)
    md = features_report.maybe_report(sw, rows, tmp_path)[0].read_text()
    assert (tmp_path / "features.md").is_file() and md.startswith("# feats:")
    assert f"Rule: {features_report.EPIPOLE_RULE}." in md and "1.5 px" in md
    # orb: runs at 2.0 and 3.0 px -> 2.5 px, not met; sift: 0.6 and 0.8 -> 0.7 px, met
    assert "- orb: 2.50 px median over 2 runs (lab 2.00 px, gallery 3.00 px): **not met**" in md
    assert "- sift: 0.70 px median over 2 runs (gallery 0.70 px): **met**" in md
    assert "- coded: 0.20 px median over 1 run (lab 0.20 px): the coded corners" in md
    assert "- akaze: not run" in md
    assert md.index("- orb:") < md.index("- sift:") < md.index("- coded:")
    # auto: sift without codes, and this sweep agrees with it
    assert features_report.auto_pick() == "sift"
    assert 'picks **sift** in a scene without coded boards' in md
    assert "is sift (0.70 px): it agrees with that pick" in md
    # the verdict follows the figure: sift's runs 2 px off -> not met, orb best measured here
    for i in (3, 4):
        _log(tmp_path / "runs" / f"r{i}", 4.0)
    md = features_report.markdown(sw, rows, tmp_path)
    assert "- sift: 4.00 px median over 2 runs (gallery 4.00 px): **not met**" in md
    assert "does not agree: sift is not the best measured here" in md


def test_features_report_only_for_a_sweep_over_features_or_scene(tmp_path):
    (tmp_path / "base.toml").write_text(RENDERED)
    sweep = tmp_path / "sw.toml"
    sweep.write_text('base = "base.toml"\nname = "noise"\n[grid]\ncamera.noise_px = [0.0, 0.5]\n')
    assert features_report.maybe_report(load_sweep(sweep), [], tmp_path) == []
    sweep.write_text('base = "base.toml"\nname = "s"\n[grid]\nscene = ["lab", "gallery"]\n')
    assert features_report.varies(load_sweep(sweep))


def test_features_study_loads_with_seven_conditions_and_four_starts():
    sw = load_sweep(FEATURES)
    names = ["lab coded", "lab orb", "lab sift", "lab akaze", "gallery orb", "gallery sift", "gallery akaze"]
    assert [c.name for c in sw.conditions] == names
    assert len(sw.starts) == 4 and len(sw.condition_list()) * len(sw.start_list()) == 28
    assert features_report.varies(sw) and not camera_report.varies(sw)
    scenes = {c.name: c.sets.get("scene", "lab") for c in sw.conditions}
    feats = {c.name: c.sets["vision.features"] for c in sw.conditions}
    assert scenes == {n: n.split()[0] for n in names}
    assert feats == {n: n.split()[1] for n in names}

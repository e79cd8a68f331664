"""From anywhere (``controller.search``, ``run.search``): a start that does not see the target turns
on the spot until it does, then the law starts there; a whole turn without: ``target_not_found``."""

import csv
import math

import pytest

from epivs_mj import cli
from epivs_mj.config import scenario
from epivs_mj.run import loop
from epivs_mj.run.search import SEARCH_DEG_S, Search
from epivs_mj.sensing.reading import TargetView

#: Exact sensing on the kinematic plant: the quick case.
IDEAL = {"sensing": "exact", "plant": "kinematic", "duration_s": 60.0,
         "camera": {"rate_hz": 10.0}, "controller": {"T_s": 16.0}}
RENDERED = "scenarios/rendered/lab_direct.toml"


def ideal(phi_deg: float, **kw) -> scenario.Scenario:
    return scenario.from_dict({**IDEAL, "start": {"x": 0.6, "z": -2.5, "phi_deg": phi_deg}, **kw})


def rows(out) -> list[dict]:
    return list(csv.DictReader(open(out / "log.csv")))


def test_any_heading_is_a_start_and_beyond_180_is_refused():
    assert scenario.from_dict({"start": {"phi_deg": 180.0}}).start.phi_deg == 180.0
    for bad in (-180.0, 180.5):
        with pytest.raises(scenario.ScenarioError, match="start.phi_deg") as exc:
            scenario.from_dict({"start": {"phi_deg": bad}})
        assert "\n" not in str(exc.value)


def test_the_paper_profiles_do_not_search():
    assert scenario.from_dict({}).controller.search
    for profile in ("paper", "printed"):
        assert not scenario.from_dict({"controller": {"profile": profile}}).controller.search


def test_the_turn_goes_toward_the_shared_features_else_w_negative():
    scn = ideal(180.0)
    rate = math.radians(SEARCH_DEG_S)
    assert Search(scn, TargetView()).w == -rate  # nothing shared: the fixed sign
    assert Search(scn, TargetView(3, 100.0)).w == -rate  # image +x: to the right, w < 0
    assert Search(scn, TargetView(3, -100.0)).w == rate


def test_a_start_facing_away_searches_then_converges(tmp_path):
    m = loop.run(ideal(180.0), tmp_path)
    assert m["converged"], m["message"]
    assert m["final_error"]["position_m"] < 0.01 and m["final_error"]["heading_deg"] < 0.5
    log = rows(tmp_path)
    search = [r for r in log if r["mode"] == "search"]
    assert len(search) > 20  # several seconds of turning
    assert log[:len(search)] == search  # the search comes first, one row a period
    assert all(float(r["v"]) == 0.0 and float(r["w"]) == -math.radians(SEARCH_DEG_S)
               and r["e13"] in ("", "nan") and r["e23"] in ("", "nan") for r in search)
    found = float(log[len(search)]["t"])
    assert math.isfinite(float(log[len(search)]["e13"]))
    # the law's clock starts where the search ended: step 1 lasts T_s from there, not from 0
    assert m["t_step2_s"] >= found + 16.0 - 0.1
    assert m["search_s"] == pytest.approx(found) and m["step1_s"] == pytest.approx(m["t_step2_s"] - found)


def test_a_start_that_sees_the_target_does_not_search(tmp_path):
    on = loop.run(ideal(10.0), tmp_path / "on")
    off = loop.run(ideal(10.0, controller={"T_s": 16.0, "search": False}), tmp_path / "off")
    assert on["converged"] and off["converged"]
    assert (tmp_path / "on" / "log.csv").read_bytes() == (tmp_path / "off" / "log.csv").read_bytes()


def test_without_search_a_start_facing_away_runs_the_law_at_once(tmp_path):
    loop.run(ideal(180.0, controller={"T_s": 16.0, "search": False}, duration_s=2.0), tmp_path)
    assert not any(r["mode"] == "search" for r in rows(tmp_path))


def test_a_whole_turn_without_the_target_ends_target_not_found(tmp_path):
    """Points sensing with the whole image hidden from 0.05 s on: no view ever shares a point."""
    scn = ideal(180.0, sensing="points",
                faults={"occlusion_box": [0.0, 0.0, 1.0, 1.0], "occlusion_window_s": [0.05, 100.0]})
    m = loop.run(scn, tmp_path)
    assert m["stop_reason"] == "target_not_found" and "whole turn" in m["message"]
    assert (tmp_path / "metrics.json").is_file()
    search = [r for r in rows(tmp_path) if r["mode"] == "search"]
    turned = sum(abs(float(r["w"])) for r in search) / 10.0
    assert 2.0 * math.pi <= turned <= 2.0 * math.pi + 0.2
    rc = cli.main(["run", "--quiet", "--no-plots", "--out", str(tmp_path / "cli"),
                   str(tmp_path / "scenario.toml")])
    assert rc == cli.EXIT_NOT_CONVERGED


def test_the_search_is_reproducible(tmp_path):
    scn = ideal(-120.0, sensing="points", camera={"rate_hz": 10.0, "noise_px": 0.5}, duration_s=12.0)
    loop.run(scn, tmp_path / "a")
    loop.run(scn, tmp_path / "b")
    a, b = ((tmp_path / n / "log.csv").read_bytes() for n in "ab")
    assert a == b and b"search" in a


@pytest.mark.slow
@pytest.mark.parametrize("phi_deg", [70.0, 180.0])
def test_rendered_starts_that_do_not_see_the_target_search_and_converge(phi_deg, tmp_path):
    over = ["start.x=0.6", "start.z=-2.5", f"start.phi_deg={phi_deg}", "controller.T_s=16",
            "controller.stop_image_px=0", "duration_s=45"]
    m = loop.run(scenario.load(RENDERED, over), tmp_path)
    assert m["converged"], m["message"]
    assert m["final_error"]["position_m"] < 0.03 and m["final_error"]["heading_deg"] < 1.0
    assert any(r["mode"] == "search" for r in rows(tmp_path))


@pytest.mark.slow
def test_a_rendered_turn_with_the_patterns_hidden_ends_target_not_found(tmp_path):
    over = ["start.x=0.6", "start.z=-2.5", "start.phi_deg=180", "faults.occlusion_box=[0,0,1,1]",
            "faults.occlusion_window_s=[0.05,100]"]
    rc = cli.main(["run", RENDERED, "--out", str(tmp_path), "--quiet", "--no-plots",
                   *[a for o in over for a in ("--set", o)]])
    assert rc == cli.EXIT_NOT_CONVERGED
    import json

    assert json.load(open(tmp_path / "metrics.json"))["stop_reason"] == "target_not_found"


def test_a_search_that_leaves_too_little_time_says_so(tmp_path):
    """duration_s = T_s + 8 (the paper's margin) with a start facing away: the search takes
    several seconds before step 1's T_s starts, and the run says, in metrics.json's notes, which
    duration_s would have left T_s + 8 (a MuJoCo robot at 10 Hz with 0.1 s of latency, facing
    160 deg away, timed out 0.05 cm out at 24 s and converged at 30 s); with that duration
    there is no note."""
    m = loop.run(ideal(180.0, duration_s=24.0), tmp_path / "short")
    assert m["search_s"] > 2.0
    note = [n for n in m["notes"] if "search turn took" in n]
    assert len(note) == 1 and "\n" not in note[0]
    need = math.ceil(m["search_s"] + 16.0 + 8.0)
    assert f"duration_s >= {need} s" in note[0]
    m = loop.run(ideal(180.0, duration_s=float(need)), tmp_path / "enough")
    assert m["converged"] and not [n for n in m["notes"] if "search turn took" in n]

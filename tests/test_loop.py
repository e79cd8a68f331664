"""The loop's guards and the defaults a user meets: bare scenarios, divergence, replaced keys."""

import csv
import math

import pytest

from epivs_mj.config import scenario
from epivs_mj.run import loop

#: A scenario as a new user writes it: sensing, plant, start, rate, latency, T_s, duration only.
BARE = {"sensing": "exact", "plant": "mujoco", "duration_s": 40.0,
        "camera": {"rate_hz": 10.0, "latency_s": 0.1}, "controller": {"T_s": 15.0}}


def bare(x: float, z: float, phi_deg: float, **controller) -> scenario.Scenario:
    d = {**BARE, "start": {"x": x, "z": z, "phi_deg": phi_deg},
         "controller": {**BARE["controller"], **controller}}
    return scenario.from_dict(d)


@pytest.mark.parametrize("start", [(0.8, -2.5, 28.0), (0.9414, -3.1841, 9.733),
                                   (-1.4556, -3.5504, -7.86), (1.2306, -1.565, 26.654),
                                   (-0.7546, -1.7733, -18.141)])
def test_a_bare_scenario_converges_on_the_mujoco_robot(start, tmp_path):
    """Defaults only, 10 Hz, 0.1 s latency: starts where the paper's settings left the workspace
    or stopped metres short converge to within 2 cm and 1 deg."""
    m = loop.run(bare(*start), tmp_path)
    assert m["converged"], m["message"]
    assert m["final_error"]["position_m"] < 0.02 and m["final_error"]["heading_deg"] < 1.0


def test_a_run_that_turns_away_stops_as_diverged_within_seconds(tmp_path):
    """The paper's settings at 10 Hz with 0.1 s latency on the MuJoCo robot: the law cannot hold
    the delay and the robot turns away; the run ends `diverged` within 5 s of its closest point."""
    m = loop.run(bare(1.2306, -1.565, 26.654, profile="paper"), tmp_path)
    assert m["stop_reason"] == "diverged" and not m["converged"]
    assert "limits.diverge" in m["message"] and "\n" not in m["message"]
    rows = [r for r in csv.DictReader(open(tmp_path / "log.csv"))]
    dist = [(float(r["t"]), math.hypot(float(r["x"]), float(r["z"]))) for r in rows]
    t_closest = min(dist, key=lambda p: p[1])[0]
    assert m["sim_time_s"] - t_closest <= 5.0


def test_the_divergence_guard_can_be_turned_off(tmp_path):
    m = loop.run(scenario.from_dict({**BARE, "duration_s": 8.0,
                                     "start": {"x": 1.2306, "z": -1.565, "phi_deg": 26.654},
                                     "controller": {"T_s": 15.0, "profile": "paper"},
                                     "limits": {"diverge_ratio": 0.0, "diverge_rise_m": 0.0}}),
                 tmp_path)
    assert m["stop_reason"] != "diverged"


@pytest.mark.parametrize("key", ["step2_early_frac", "step2_no_parallax"])
def test_a_replaced_key_names_its_replacement(key):
    with pytest.raises(scenario.ScenarioError, match="replaced by controller.step2_entry") as exc:
        scenario.from_dict({"controller": {key: 0.5 if key.endswith("frac") else True}})
    assert "\n" not in str(exc.value)


def test_the_profile_sets_the_defaults_and_explicit_keys_win():
    paper = scenario.from_dict({"controller": {"profile": "paper", "k1": 0.5}}).controller
    assert (paper.threshold_rad, paper.distances, paper.k1, paper.governor) == (0.03, "constant", 0.5,
                                                                              False)
    robust = scenario.from_dict({}).controller
    assert (robust.threshold_rad, robust.distances, robust.governor) == ("auto", "triangle", True)
    with pytest.raises(scenario.ScenarioError, match="controller.profile"):
        scenario.from_dict({"controller": {"profile": "fast"}})


def test_every_stop_reason_is_listed_and_documented():
    """The run's stop reasons: every sensing failure kind among them, each one in the docs."""
    from conftest import ROOT

    from epivs_mj.run.loop import STOP_REASONS
    from epivs_mj.sensing.reading import Failure

    assert {f.value for f in Failure} <= set(STOP_REASONS)
    doc = (ROOT / "docs" / "scenarios.md").read_text().split("## Stop reasons")[1].split("##")[0]
    assert [r for r in STOP_REASONS if f"`{r}`" not in doc] == []

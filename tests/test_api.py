"""``epivs_mj.api``: load a scenario with overrides, run it into a folder, run a sweep."""

from __future__ import annotations

import csv
import json

import pytest
from conftest import SCENARIOS

from epivs_mj import api


def test_load_takes_a_shipped_name_and_overrides_as_a_mapping_or_as_set_strings():
    a = api.load("paper/fig5_case1_direct", {"camera.noise_px": 0.5, "seed": 3, "sensing": "points"})
    b = api.load("fig5_case1_direct", ["camera.noise_px=0.5", "seed=3", "sensing='points'"])
    assert a == b and a.camera.noise_px == 0.5 and a.seed == 3 and a.sensing == "points"


def test_bad_input_is_a_one_line_scenario_error():
    with pytest.raises(api.ScenarioError, match="no such file, nor a shipped scenario"):
        api.load("no/such/scenario")
    with pytest.raises(api.ScenarioError, match="camera.noise_px"):
        api.load("paper/fig5_case1_direct", {"camera.noise_px": -1.0})


def test_run_returns_the_metrics_it_writes(tmp_path):
    m = api.run("paper/fig5_case1_direct", tmp_path / "r")
    assert m["converged"] and m["final_error"]["position_m"] < 0.01
    assert json.loads((tmp_path / "r" / "metrics.json").read_text()) == m
    assert (tmp_path / "r" / "log.csv").is_file() and not (tmp_path / "r" / "plots").exists()


def test_sweep_returns_its_rows(tmp_path):
    base = SCENARIOS / "paper" / "fig5_case1_direct.toml"
    sweep = tmp_path / "s.toml"
    sweep.write_text(f'name = "s"\nbase = "{base}"\nrepeats = 1\n'
                     '[grid]\n"camera.noise_px" = [0.0, 0.2]\n"sensing" = ["exact"]\n')
    rows = api.sweep(sweep, tmp_path / "out")
    assert [r["converged"] for r in rows] == [True, True]
    with open(tmp_path / "out" / "results.csv") as f:
        assert len(list(csv.DictReader(f))) == 2

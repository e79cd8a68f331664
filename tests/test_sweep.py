"""``epivs-mj sweep``: results.csv contract, resume, failed rows, bad files, local vs Dask."""

from __future__ import annotations

import csv
import math
from pathlib import Path

import pytest
from conftest import SCENARIOS

from epivs_mj import cli
from epivs_mj.studies import sweep

BASE = SCENARIOS / "paper" / "fig5_case1_direct.toml"


def _main(argv: list[str]) -> int:
    return cli.main(argv)


def _sweep_file(tmp_path: Path, text: str, name: str = "sw.toml") -> Path:
    p = tmp_path / name
    p.write_text(f'base = "{BASE}"\n' + text)
    return p


TINY = """name = "tiny"
[grid]
controller.k_v = [0.1, 0.2]
controller.k_w = [0.1, 0.3]
[sets]
duration_s = 2.0
"""


def _rows(out: Path) -> tuple[list[str], list[dict]]:
    with open(out / "results.csv") as f:
        r = csv.DictReader(f)
        return list(r.fieldnames or []), list(r)


def test_tiny_grid_gives_one_row_per_run_with_the_contract_columns(tmp_path):
    out = tmp_path / "out"
    assert _main(["sweep", str(_sweep_file(tmp_path, TINY)), "--out", str(out), "--workers", "2",
                  "--quiet"]) == 0
    cols, rows = _rows(out)
    assert cols[:2] == ["controller.k_v", "controller.k_w"]
    assert cols[2:13] == ["seed", "start.x", "start.z", "start.phi_deg", "converged", "stop_reason",
                          "position_m", "heading_deg", "sim_time_s", "wall_time_s", "run_dir"]
    assert "message" in cols and {"step1_s", "step2_s", "settle_s"} <= set(cols)
    assert [(r["controller.k_v"], r["controller.k_w"]) for r in rows] == [
        ("0.1", "0.1"), ("0.1", "0.3"), ("0.2", "0.1"), ("0.2", "0.3")]
    for r in rows:
        assert r["stop_reason"] == "timeout" and r["sim_time_s"] == "2.0" and r["settle_s"] == ""
        assert (out / r["run_dir"] / "metrics.json").is_file()
        assert (out / r["run_dir"] / "log.csv").is_file()
    assert (out / "plots" / "error_vs_controller.k_v.png").is_file()


def test_rerun_resumes_finished_runs(tmp_path, capsys):
    out = tmp_path / "out"
    path = _sweep_file(tmp_path, TINY)
    assert _main(["sweep", str(path), "--out", str(out), "--workers", "1", "--quiet"]) == 0
    _, first = _rows(out)
    metrics = [out / r["run_dir"] / "metrics.json" for r in first]
    stamps = [m.stat().st_mtime_ns for m in metrics]
    metrics[1].unlink()  # this one runs again, the others are skipped
    assert _main(["sweep", str(path), "--out", str(out), "--workers", "1"]) == 0
    assert "3 resumed" in capsys.readouterr().out
    _, second = _rows(out)
    assert second == [dict(r, wall_time_s=second[i]["wall_time_s"]) if i == 1 else r
                      for i, r in enumerate(first)]
    for i, m in enumerate(metrics):
        assert (m.stat().st_mtime_ns == stamps[i]) == (i != 1)


def test_a_bad_combination_is_an_error_row_and_the_sweep_goes_on(tmp_path):
    text = "[grid]\ncamera.rate_hz = [10.0, 30.0]\n[sets]\nduration_s = 1.0\n"
    out = tmp_path / "out"
    assert _main(["sweep", str(_sweep_file(tmp_path, text)), "--out", str(out), "--workers", "1",
                  "--quiet"]) == 1
    _, rows = _rows(out)
    assert [r["stop_reason"] for r in rows] == ["timeout", "error"]
    assert "camera.rate_hz" in rows[1]["message"] and rows[1]["converged"] == "False"


BAD = [
    ("[grid]\ncamera.focal_mn = [6.0]\n", "grid.camera.focal_mn: unknown scenario key"),
    ("[grid]\ncamera.focal_mm = []\n", "grid.camera.focal_mm: must be a non-empty list"),
    ("[grid]\ncamera.focal_mm = [0.0]\n", "camera.focal_mm: must be >= 0.1"),
    ("repeat = 2\n", "repeat: unknown key"),
    ("repeats = 0\n", "repeats: must be an integer >= 1"),
    ("[random]\nx = [-1.0, 1.0]\nz = [-3.0, -2.0]\n", "random.n: missing"),
    ("[random]\nn = 3\nx = [1.0, -1.0]\nz = [-3.0, -2.0]\n", "random.x: must be [lo, hi]"),
    ("[random]\nn = 3\nwhat = 1\nx = [-1.0, 1.0]\nz = [-3.0, -2.0]\n", "random.what: unknown key"),
    ("[sets]\nsensing = 'rendred'\n", "sensing: must be one of"),
]


@pytest.mark.parametrize("text,expected", BAD)
def test_bad_sweep_files_exit_2_with_one_line(tmp_path, capsys, text, expected):
    code = _main(["sweep", str(_sweep_file(tmp_path, text)), "--out", str(tmp_path / "o"), "--quiet"])
    err = capsys.readouterr().err
    assert code == 2
    assert err.count("\n") == 1 and err.startswith("epivs-mj: error: sw.toml: "), err
    assert expected in err


def test_missing_base_exits_2(tmp_path, capsys):
    p = tmp_path / "sw.toml"
    p.write_text('base = "nope.toml"\n')
    assert _main(["sweep", str(p), "--out", str(tmp_path / "o")]) == 2
    assert "base: nope.toml" in capsys.readouterr().err


def test_random_starts_are_reproducible_and_face_the_target(tmp_path):
    text = ("[random]\nn = 20\nseed = 3\nx = [-1.5, 1.5]\nmin_abs_x = 0.25\nz = [-4.0, -1.2]\n"
            "heading_off_deg = [0.0, 0.0]\n")
    sw = sweep.load_sweep(_sweep_file(tmp_path, text))
    a, b = sweep.make_jobs(sw, tmp_path), sweep.make_jobs(sw, tmp_path)
    assert [j.params for j in a] == [j.params for j in b] and len(a) == 20
    assert [j.run_id for j in a] == [j.run_id for j in b]
    for j in a:
        x, z, phi = j.params["start.x"], j.params["start.z"], j.params["start.phi_deg"]
        assert 0.25 <= abs(x) <= 1.5 and -4.0 <= z <= -1.2
        assert phi == pytest.approx(math.degrees(math.atan2(x, -z)), abs=2e-3)


def test_dask_local_cluster_gives_the_same_rows_as_local_processes(tmp_path):
    pytest.importorskip("distributed")
    path = _sweep_file(tmp_path, TINY.replace("[sets]", "[sets]\ncamera.noise_px = 0.3"))
    for name, extra in (("a", []), ("b", ["--scheduler", "local"])):
        assert _main(["sweep", str(path), "--out", str(tmp_path / name), "--workers", "2", "--quiet",
                      *extra]) == 0
    ca, ra = _rows(tmp_path / "a")
    cb, rb = _rows(tmp_path / "b")
    assert ca == cb and len(ra) == 4
    for x, y in zip(ra, rb, strict=True):
        x.pop("wall_time_s"), y.pop("wall_time_s")
        assert x == y


STARTS = """name = "starts"
[grid]
controller.k_v = [0.1, 0.2]
[[starts]]
name = "a"
x = 1.0
z = -3.0
phi_deg = 10.0
[[starts]]
x = -2.0
z = -4.0
phi_deg = -5.0
[sets]
duration_s = 0.5
"""


def test_starts_set_x_z_phi_jointly_in_file_order_with_a_name_column(tmp_path):
    out = tmp_path / "out"
    assert _main(["sweep", str(_sweep_file(tmp_path, STARTS)), "--out", str(out), "--workers", "1",
                  "--quiet"]) == 0
    cols, rows = _rows(out)
    assert cols[:6] == ["controller.k_v", "seed", "start.x", "start.z", "start.phi_deg", "start.name"]
    got = [(r["controller.k_v"], r["start.x"], r["start.z"], r["start.phi_deg"], r["start.name"])
           for r in rows]
    assert got == [("0.1", "1.0", "-3.0", "10.0", "a"), ("0.1", "-2.0", "-4.0", "-5.0", ""),
                   ("0.2", "1.0", "-3.0", "10.0", "a"), ("0.2", "-2.0", "-4.0", "-5.0", "")]
    assert (out / "plots" / "start_map.png").is_file()


@pytest.mark.parametrize("text,expected", [
    ("starts = 3\n", "starts: must be a non-empty array of tables"),
    ("[[starts]]\nx = 1.0\nz = -3.0\n", "starts[0].phi_deg: must be a finite number"),
    ("[[starts]]\nx = 1.0\nz = -3.0\nphi_deg = 0.0\nheading = 1\n", "starts[0].heading: unknown key"),
    ("[grid]\nstart.x = [1.0]\n[[starts]]\nx = 1.0\nz = -3.0\nphi_deg = 0.0\n",
     "start.x: set by [[starts]]"),
])
def test_bad_starts_exit_2_with_one_line(tmp_path, capsys, text, expected):
    code = _main(["sweep", str(_sweep_file(tmp_path, text)), "--out", str(tmp_path / "o"), "--quiet"])
    err = capsys.readouterr().err
    assert code == 2 and err.count("\n") == 1 and expected in err, err

"""The command line as a user meets it: exit codes, one-line errors, the files a run leaves."""

import json

import pytest
from conftest import SCENARIOS

from epivs_mj.outputs.record import COLUMNS

DIRECT = str(SCENARIOS / "paper" / "fig5_case1_direct.toml")


def test_run_writes_metrics_log_and_resolved_scenario(cli, tmp_path):
    out = tmp_path / "run"
    r = cli("run", DIRECT, "--out", str(out))
    assert r.returncode == 0, r.stderr
    m = json.loads((out / "metrics.json").read_text())
    for key in ("converged", "stop_reason", "sim_time_s", "wall_time_s", "steps", "max_abs_v",
                "max_abs_w"):
        assert key in m
    assert m["converged"] is True and m["stop_reason"] == "converged"
    assert set(m["final_error"]) >= {"position_m", "heading_deg"}
    assert set(m["final_pose"]) >= {"x_m", "z_m", "phi_deg"}
    lines = (out / "log.csv").read_text().splitlines()
    assert lines[0].split(",") == list(COLUMNS)
    assert len(lines) == 1 + m["steps"] + 1  # header, one row per period, the final row
    assert lines[-1].split(",")[COLUMNS.index("mode")] == "final"
    assert "fig5_case1_direct" in (out / "scenario.toml").read_text()
    assert "converged" in r.stdout
    # the time to the stop and its two steps (T_s = 16 s: step 2 starts at T on the paper profile)
    assert m["settle_s"] == m["sim_time_s"] and m["step1_s"] == m["t_step2_s"] == pytest.approx(16.0)
    assert m["step2_s"] == pytest.approx(m["settle_s"] - m["step1_s"])
    assert f"settle_s {m['settle_s']:.2f}: step 1 16.00 s" in r.stdout


def test_set_overrides_dotted_keys_and_timeout_exits_1(cli, tmp_path):
    r = cli("run", DIRECT, "--out", str(tmp_path), "--set", "duration_s=3.0",
            "--set", "controller.T_s=2.0", "--quiet")
    assert r.returncode == 1
    m = json.loads((tmp_path / "metrics.json").read_text())
    assert m["stop_reason"] == "timeout" and not m["converged"] and m["settle_s"] is None
    assert "duration_s = 3.0" in (tmp_path / "scenario.toml").read_text()


def test_same_scenario_and_seed_give_the_same_log(cli, tmp_path):
    path = str(SCENARIOS / "paper" / "fig8_noise.toml")
    for name in ("a", "b"):
        assert cli("run", path, "--out", str(tmp_path / name), "--quiet").returncode == 0
    assert (tmp_path / "a" / "log.csv").read_bytes() == (tmp_path / "b" / "log.csv").read_bytes()
    cli("run", path, "--out", str(tmp_path / "c"), "--quiet", "--set", "seed=7")
    assert (tmp_path / "c" / "log.csv").read_bytes() != (tmp_path / "a" / "log.csv").read_bytes()


def _scenario(tmp_path, text: str) -> str:
    p = tmp_path / "scen.toml"
    p.write_text(text)
    return str(p)


BAD = [
    ("[camera]\nfocal_mm = 0.0\n", "scen.toml: camera.focal_mm: must be >= 0.1, got 0.0"),
    ("[camera]\nfocal_mn = 6.0\n", "camera.focal_mn: unknown key (did you mean 'camera.focal_mm'?)"),
    ("sensing = 'rendred'\n", "sensing: must be one of"),
    ("seed = 1.5\n", "seed: must be an integer"),
    ("duration_s = 'long'\n", "duration_s: must be a number"),
    ("[camera]\nnoise_px = nan\n", "camera.noise_px: must be finite"),
    ("name = \"x\"\n[start\nx = 1\n", "TOML syntax error"),
    ("[start]\nx = 0.0\nz = -3.0\n", "start.x: a start on the target's optical axis"),
    ("[start]\nx = 1.0\nz = 0.5\n", "start.z: must be <= -0.1"),
    ("[camera]\nprincipal_px = [1.0]\n", "camera.principal_px: must be a list of 2 numbers"),
    ("[camera]\nrate_hz = 30.0\n", "camera.rate_hz"),
    ("sensing = 'rendered'\nplant = 'kinematic'\n", "sensing: 'rendered' needs plant = 'mujoco'"),
    # Escapes of issue 15 (a traceback, two 'error' stops), now bounds of the schema:
    ("[camera]\nlatency_s = 1e308\n", "camera.latency_s: must be <= 5.0, got 1e+308"),
    ("[faults]\nlatency_jitter_s = 1e308\n", "faults.latency_jitter_s: must be <= 5.0, got 1e+308"),
    ("[start]\nx = 1e308\n", "start.x: must be <= 100.0, got 1e+308"),
    ("duration_s = inf\n", "duration_s: must be finite, got inf"),
    ("[camera]\nprincipal_px = [nan, 0.0]\n", "camera.principal_px: must be a list of 2 finite numbers"),
    ("[faults]\nocclusion_box = [0.0, 0.0, 1.5, 1.0]\n", "faults.occlusion_box: every item must be <= 1.0"),
    ("[start]\nx = 40.0\nz = -40.0\n", "start: 56.5685 m from the target, beyond limits.max_distance_m"),
    ("[camera]\nprincipal_px = [400.0, 0.0]\n", "lies outside the 640x480 image"),
    ("seed = -1\n", "seed: must be >= 0, got -1"),
    ("[start]\nz = -5e-324\n", "start.z: must be <= -0.1"),
    ("[start]\n\"a\\u001eb\" = 1\n", "start.a\\x1eb': unknown key"),
]


@pytest.mark.parametrize("text,message", BAD, ids=[b[1][:30] for b in BAD])
def test_bad_input_is_one_line_and_exit_2(cli, tmp_path, text, message):
    r = cli("run", _scenario(tmp_path, text), "--out", str(tmp_path / "out"))
    assert r.returncode == 2
    assert message in r.stderr
    assert len(r.stderr.strip().splitlines()) == 1 and "Traceback" not in r.stderr
    assert r.stderr.startswith("epivs-mj: error: ")
    assert not (tmp_path / "out" / "log.csv").exists()


def test_missing_file_and_bad_override(cli, tmp_path):
    r = cli("run", str(tmp_path / "nope.toml"), "--out", str(tmp_path))
    assert r.returncode == 2 and "no such file" in r.stderr
    r = cli("run", DIRECT, "--out", str(tmp_path), "--set", "camera.rate=5")
    assert r.returncode == 2 and "camera.rate: unknown key (did you mean 'camera.rate_hz'?)" in r.stderr


def test_unwritable_output_folder(cli, tmp_path):
    blocker = tmp_path / "file"
    blocker.write_text("")
    r = cli("run", DIRECT, "--out", str(blocker / "sub"))
    assert r.returncode == 2 and "output folder cannot be written" in r.stderr


def test_aligned_start_by_the_epipoles_is_refused(cli, tmp_path):
    # x is not exactly 0, but |e31| = 600 * 0.001 / 3 = 0.2 px is below aligned_tol_px.
    path = _scenario(tmp_path, "[start]\nx = 0.001\nz = -3.0\n")
    r = cli("run", path, "--out", str(tmp_path / "out"))
    assert r.returncode == 2 and "optical axis" in r.stderr


def test_check_command(cli):
    r = cli("check", DIRECT)
    assert r.returncode == 0 and "ok" in r.stdout


def test_docs_hold_the_current_table_of_keys(cli):
    from conftest import ROOT

    doc = (ROOT / "docs" / "scenarios.md").read_text()
    begin = "<!-- keys:begin (generated by `epivs-mj keys`) -->\n"
    table = doc.split(begin)[1].split("<!-- keys:end -->")[0]
    r = cli("keys")
    assert r.returncode == 0 and table == r.stdout  # regenerate with: epivs-mj keys

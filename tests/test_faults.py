"""Fault injection and interruption: the loop converges or stops with the named reason."""

import json
import signal
import subprocess
import sys
import time

import pytest
from conftest import ROOT, SCENARIOS

from epivs_mj.config import scenario
from epivs_mj.run import loop

FIG8 = SCENARIOS / "paper" / "fig8_noise.toml"
LAB = SCENARIOS / "lab" / "exact_mujoco.toml"


def run(path, tmp_path, *overrides):
    return loop.run(scenario.load(path, list(overrides)), tmp_path)


@pytest.mark.parametrize("overrides", [
    ("faults.drop_prob=0.2",),
    ("faults.latency_jitter_s=0.1",),
    ("faults.occlusion_box=[0.75, 0.0, 1.0, 1.0]", "faults.occlusion_window_s=[5.0, 8.0]"),
], ids=["drop20", "jitter100ms", "occlude-right-quarter"])
def test_mild_faults_still_converge(tmp_path, overrides):
    m = run(FIG8, tmp_path, *overrides)
    assert m["converged"], m["message"]
    assert m["final_error"]["position_m"] <= 0.05


def test_dropped_frames_hold_the_command(tmp_path):
    run(FIG8, tmp_path, "faults.drop_prob=0.3")
    rows = (tmp_path / "log.csv").read_text().splitlines()
    assert sum(",hold," in r for r in rows) > 10


def test_every_frame_dropped_stops_the_run(tmp_path):
    m = run(FIG8, tmp_path, "faults.drop_prob=1.0")
    assert m["stop_reason"] == "invalid_epipole" and not m["converged"]
    assert m["sim_time_s"] == pytest.approx(1.0)  # one second of holds
    assert (tmp_path / "log.csv").read_text().count("\n") >= 11  # the rows it had are kept


def test_whole_image_occluded_stops_with_lost_features(tmp_path):
    m = run(FIG8, tmp_path, "faults.occlusion_box=[0.0, 0.0, 1.0, 1.0]",
            "faults.occlusion_window_s=[3.0, 20.0]")
    assert m["stop_reason"] == "lost_features"
    assert 3.0 < m["sim_time_s"] < 5.0


def test_latency_jitter_is_drawn_from_the_seed(tmp_path):
    run(FIG8, tmp_path / "a", "faults.latency_jitter_s=0.1")
    run(FIG8, tmp_path / "b", "faults.latency_jitter_s=0.1")
    assert (tmp_path / "a" / "log.csv").read_bytes() == (tmp_path / "b" / "log.csv").read_bytes()


def test_wheel_slip_converges_or_stops_named(tmp_path):
    m = run(LAB, tmp_path, "faults.wheel_friction_scale=0.3")
    assert m["converged"] or m["stop_reason"] in ("timeout", "left_workspace", "physics_warning")
    slip = json.loads((tmp_path / "metrics.json").read_text())
    assert slip["stop_reason"] == m["stop_reason"]


def test_wheel_slip_needs_the_mujoco_plant():
    with pytest.raises(scenario.ScenarioError, match="faults.wheel_friction_scale"):
        scenario.check_runnable(scenario.load(FIG8, ["faults.wheel_friction_scale=0.5"]), "fig8")


@pytest.mark.parametrize("sig,code", [(signal.SIGINT, 130), (signal.SIGTERM, 143)])
def test_a_signal_stops_the_run_cleanly(tmp_path, sig, code):
    out = tmp_path / "run"
    p = subprocess.Popen([sys.executable, "-m", "epivs_mj", "run", str(FIG8), "--out", str(out),
                          "--quiet", "--no-plots", "--set", "duration_s=3600.0",
                          "--set", "controller.T_s=3000.0", "--set", "camera.rate_hz=50.0"],
                         cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    log = out / "log.csv"
    deadline = time.time() + 60
    while time.time() < deadline and (not log.exists() or log.stat().st_size < 20000):
        time.sleep(0.1)
    p.send_signal(sig)
    _, err = p.communicate(timeout=60)
    assert p.returncode == code, err
    m = json.loads((out / "metrics.json").read_text())
    assert m["stop_reason"] == "interrupted" and not m["converged"]
    lines = log.read_text().splitlines()
    assert len(lines) == m["steps"] + 2 and lines[-1].split(",")[9] == "final"
    assert "Traceback" not in err


def test_a_physics_warning_stops_the_run_and_keeps_the_log(tmp_path, monkeypatch):
    """A MuJoCo warning (here BADQVEL from a NaN velocity injected mid-run) ends the run named."""
    from epivs_mj.world import plant_mujoco

    real_step = plant_mujoco.MujocoPlant.step
    calls = {"n": 0}

    def step(self, n):
        calls["n"] += 1
        if calls["n"] == 30:
            self.world.data.qvel[:] = float("nan")
        real_step(self, n)

    monkeypatch.setattr(plant_mujoco.MujocoPlant, "step", step)
    m = run(LAB, tmp_path)
    assert m["stop_reason"] == "physics_warning" and "BADQVEL" in m["message"]
    assert (tmp_path / "log.csv").read_text().count("\n") > 10

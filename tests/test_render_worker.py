"""The render worker: one frame ahead in a second process, the same numbers as the in-process loop,
and nothing left behind (processes, shared memory) however a run ends."""

import json
import multiprocessing
import os
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from conftest import ROOT, SCENARIOS, interrupt_run

from epivs_mj.config import scenario
from epivs_mj.geometry import Pose
from epivs_mj.run import loop
from epivs_mj.world import render_worker

LAB = SCENARIOS / "rendered" / "lab_direct.toml"

pytestmark = pytest.mark.usefixtures("render_backend")


def _gone(worker) -> bool:
    """The worker's process has exited and its shared memory is unlinked."""
    return (worker._proc is not None and not worker._proc.is_alive()
            and not any(Path("/dev/shm", s.name).exists() for s in worker._slots))


@pytest.mark.parametrize("scene,poses", [
    ("lab", (Pose(0.8, -2.5, 0.17), Pose(-0.3, -1.3, -0.1), Pose(0.0, 0.0, 0.0))),
    ("route", (Pose(1.4, 0.0, 0.0), Pose(1.4, 2.6, 0.8))),
])
def test_worker_images_are_the_plants_own_renders(scene, poses):
    from epivs_mj.world.plant_mujoco import MujocoPlant

    cam = scenario.load(LAB).camera.camera
    plant = MujocoPlant(cam, scene=scene)
    w = render_worker.RenderWorker(cam, scene)
    try:
        for pose in poses:
            plant.reset(pose)
            plant.set_command(0.3, 0.2)
            plant.step(37)
            ahead = w.submit(plant.qpos())  # two frames in flight, read back in order
            again = w.submit(plant.qpos())
            own = plant.render("onboard")
            assert np.array_equal(w.result(ahead), own)
            assert np.array_equal(w.result(again), own)
    finally:
        w.close()
        plant.close()
    assert _gone(w)


@pytest.mark.parametrize("over", [
    ["duration_s=3"],
    ["duration_s=3", "camera.noise_px=0.3", "faults.drop_prob=0.25",
     "faults.latency_jitter_s=0.04", "faults.occlusion_box=[0.0, 0.0, 0.3, 0.5]",
     "faults.occlusion_window_s=[1.0, 2.0]"],
])
def test_pipelined_log_is_byte_identical_to_the_in_process_loop(tmp_path, monkeypatch, workers, over):
    """Latency 0.1 s = one period: frames rendered one ahead in the worker give the same log.csv
    as the loop that renders each frame in turn (dropped frames, jitter and occlusion included)."""
    scn = scenario.load(LAB, over)
    m1 = loop.run(scn, tmp_path / "ahead")
    assert len(workers) == 1 and _gone(workers[0])
    monkeypatch.setenv("EPIVS_MJ_RENDER_WORKER", "0")
    m0 = loop.run(scn, tmp_path / "inline")
    assert len(workers) == 1  # none for the in-process run
    a, b = ((tmp_path / n / "log.csv").read_bytes() for n in ("ahead", "inline"))
    assert a == b and a.count(b"\n") >= 30
    assert m1["stop_reason"] == m0["stop_reason"]


def test_latency_below_one_period_renders_in_process(tmp_path, workers):
    m = loop.run(scenario.load(LAB, ["duration_s=0.5", "camera.latency_s=0.05"]), tmp_path / "r")
    assert m["steps"] > 0 and workers == []


def test_a_run_that_fails_at_the_start_leaves_nothing_behind(tmp_path, workers):
    m = loop.run(scenario.load(LAB, ["start.phi_deg=85.0", "controller.search=false"]), tmp_path / "r")
    assert m["stop_reason"] == "too_few_features"
    assert len(workers) == 1 and _gone(workers[0])
    assert multiprocessing.active_children() == []


def test_an_error_in_the_loop_leaves_nothing_behind(tmp_path, workers, monkeypatch):
    from epivs_mj.sensing import rendered

    calls = []

    def boom(self, c2):
        calls.append(c2)
        if len(calls) > 3:
            raise ValueError("injected")
        return measure(self, c2)

    measure = rendered.RenderedSensing.measure
    monkeypatch.setattr(rendered.RenderedSensing, "measure", boom)
    m = loop.run(scenario.load(LAB, ["duration_s=3"]), tmp_path / "r")
    assert m["stop_reason"] == "error" and "injected" in m["message"]
    assert len(workers) == 1 and _gone(workers[0])


def test_sigint_leaves_no_process_and_no_shared_memory(tmp_path):
    before = set(os.listdir("/dev/shm"))
    out = tmp_path / "run"
    p, err = interrupt_run(LAB, out, 8)
    assert p.returncode == 130, err
    assert json.loads((out / "metrics.json").read_text())["stop_reason"] == "interrupted"
    time.sleep(0.5)
    with pytest.raises(ProcessLookupError):  # nothing of the run's process group is left
        os.killpg(p.pid, 0)
    left = {n for n in set(os.listdir("/dev/shm")) - before if n.startswith(f"epivs_{p.pid}_")}
    assert not left, left


def test_a_missing_backend_is_one_line(tmp_path):
    env = {**os.environ, "MUJOCO_GL": "glfw", "DISPLAY": ""}
    r = subprocess.run([sys.executable, "-m", "epivs_mj", "run", str(LAB), "--out",
                        str(tmp_path / "o"), "--quiet", "--no-plots", "--set", "duration_s=1"],
                       cwd=ROOT, env=env, capture_output=True, text=True, timeout=120)
    assert r.returncode == 1
    lines = [x for x in r.stderr.splitlines() if x.startswith("epivs-mj:")]
    assert len(lines) == 1 and "RenderBackendError" in lines[0] and "Traceback" not in r.stderr
    m = json.loads((tmp_path / "o" / "metrics.json").read_text())
    assert m["stop_reason"] == "error" and "MUJOCO_GL=glfw" in m["message"]


@pytest.mark.parametrize("scenario_arg,over,want", [
    (str(LAB), [], True),
    ("lab_direct", [], True),  # a shipped name
    (str(LAB), ["sensing=exact"], False),
    (str(SCENARIOS / "lab" / "exact_mujoco.toml"), [], False),
    (str(SCENARIOS / "lab" / "exact_mujoco.toml"), ["sensing = 'rendered'"], True),
    ("no/such/file.toml", [], False),
])
def test_the_command_line_guess_of_a_rendered_run(scenario_arg, over, want):
    assert render_worker._says_rendered(scenario_arg, over) is want


def test_a_prestarted_worker_serves_the_run_and_leaves_nothing_behind(tmp_path, workers):
    render_worker.prestart(str(LAB))
    assert len(workers) == 1 and render_worker._early == [workers[0]]
    m = loop.run(scenario.load(LAB, ["duration_s=1"]), tmp_path / "r")
    assert m["steps"] > 0 and len(workers) == 1  # the run took it: no second worker
    assert render_worker._early == [] and _gone(workers[0])


def test_a_prestarted_worker_a_run_does_not_need_is_stopped(tmp_path, workers):
    render_worker.prestart(str(LAB))
    m = loop.run(scenario.load(LAB, ["duration_s=0.5", "camera.latency_s=0.05"]), tmp_path / "r")
    assert m["steps"] > 0 and len(workers) == 1 and render_worker._early == []
    assert _gone(workers[0]) and multiprocessing.active_children() == []


def test_a_run_refused_after_its_worker_was_prestarted_leaves_no_process(tmp_path, workers, capsys):
    from epivs_mj import cli

    code = cli.main(["run", str(LAB), "--set", "camera.no_such_key=1", "--out", str(tmp_path / "o"),
                     "--quiet", "--no-plots"])
    assert code == cli.EXIT_BAD_INPUT and "no_such_key" in capsys.readouterr().err
    assert len(workers) == 1 and render_worker._early == [] and _gone(workers[0])
    assert multiprocessing.active_children() == []

"""A real camera in the closed loop: what the vision sees (and the video shows) is the real frame,
runs through it are reproducible, and the webcam converges."""

from __future__ import annotations

import json

import numpy as np
import pytest
from conftest import ROOT

from epivs_mj.config.scenario import load

WEBCAM = ROOT / "scenarios" / "rendered" / "webcam.toml"


def test_the_vision_sees_the_real_frame():
    """The rendered sensing's image (the video's onboard panel) is the distorted, blurred, noisy
    frame of the plant's real camera, not the ideal render; the corners are found in it."""
    from epivs_mj.geometry import Pose
    from epivs_mj.sensing.factory import make_sensing
    from epivs_mj.world.plants import make_plant

    scn = load(WEBCAM, ["camera.latency_s=0.0"])
    ideal = load(WEBCAM, ["camera.latency_s=0.0", "camera.distortion=[0, 0, 0, 0, 0]",
                          "camera.exposure_s=0", "camera.readout_s=0", "camera.full_well_e=0",
                          "camera.read_noise_e=0", "camera.auto_exposure=false",
                          "target.light_scale=1", "target.light_dir_deg=0"])
    c1 = Pose(-0.3, -1.3, 0.0)
    frames = []
    for s in (scn, ideal):
        plant = make_plant(s)
        sensing = make_sensing(s, plant, np.random.default_rng(0))
        try:
            sensing.start(c1)
            plant.set_command(0.0, 0.3)
            plant.step(50)
            sensing.measure(c1)
            frames.append(np.array(sensing.last_image))
            assert len(sensing.tracker) >= s.vision.min_corners
        finally:
            sensing.close()
            plant.close()
    real, pinhole = frames
    assert real.shape == pinhole.shape == (480, 640, 3)
    assert np.abs(real.astype(float) - pinhole.astype(float)).mean() > 5.0


def test_runs_through_a_real_camera_are_reproducible(tmp_path):
    """The same scenario and seed give the same log.csv with every effect on (pixel noise
    included: its own stream of the seed)."""
    from epivs_mj.run.loop import run

    scn = load(WEBCAM, ["duration_s=2.0"])
    for name in ("a", "b"):
        run(scn, tmp_path / name)
    assert (tmp_path / "a" / "log.csv").read_bytes() == (tmp_path / "b" / "log.csv").read_bytes()
    other = load(WEBCAM, ["duration_s=2.0", "seed=1"])
    run(other, tmp_path / "c")
    assert (tmp_path / "a" / "log.csv").read_bytes() != (tmp_path / "c" / "log.csv").read_bytes()


@pytest.mark.slow
def test_the_webcam_converges(tmp_path):
    """scenarios/rendered/webcam.toml: every effect on, the believed lens undistorting the
    corners, the paper's uncalibrated focal length: within the goal's 5 cm and 1 deg."""
    from epivs_mj.run.loop import run

    run(load(WEBCAM), tmp_path)
    m = json.loads((tmp_path / "metrics.json").read_text())
    assert m["stop_reason"] == "converged", m["message"]
    assert m["final_error"]["position_m"] < 0.03 and m["final_error"]["heading_deg"] < 1.0

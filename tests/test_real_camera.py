"""A real camera's sensor, light and keys: pixel noise against its model, the auto exposure's
settling, the light on the model, one-line errors, and the sweep's conditions and report."""

from __future__ import annotations

import math
import textwrap

import numpy as np
import pytest
from conftest import RENDERED_TOML

from epivs_mj.config.scenario import ScenarioError, check_runnable, load
from epivs_mj.world.sensor import AE_TARGET, AutoExposure, PixelNoise, light_factor, sensor_readout

RENDERED = RENDERED_TOML


@pytest.mark.parametrize("full_well, read", [(6000.0, 4.0), (20000.0, 0.0), (1500.0, 12.0)])
def test_pixel_noise_matches_the_model(full_well, read):
    """Shot noise (Poisson in the electrons) and read noise: the variance of a flat grey level m is
    (255 / FW) m + (255 r / FW)^2 + 1/12 (rounding), its mean m, within 4 %."""
    noise = PixelNoise(np.random.default_rng(3))
    frames = []
    for m in (20.0, 100.0, 200.0):
        out = sensor_readout(np.full((400, 400, 3), m, np.float32), full_well, read, noise)
        frames.append(out.astype(float) - m)
        var = (255.0 / full_well) * m + (255.0 * read / full_well) ** 2 + 1.0 / 12.0
        got = out.astype(float)
        assert abs(got.mean() - m) < 0.05
        assert got.var() == pytest.approx(var, rel=0.04)
    # a pixel's noise in one frame says nothing of its noise in the next
    for a, b in zip(frames, frames[1:], strict=False):
        assert abs(np.corrcoef(a.ravel(), b.ravel())[0, 1]) < 0.01


def test_no_pixel_noise_is_rounding_only():
    signal = np.array([[[0.4, 254.6, 300.0]]], np.float32)
    out = sensor_readout(signal, 0.0, 0.0, PixelNoise(np.random.default_rng(0)))
    assert out.dtype == np.uint8 and out.tolist() == [[[0, 255, 255]]]


def test_auto_exposure_settles_with_its_time_constant():
    """A frame after a reset has the settled gain; a light 50 % dimmer later is compensated to
    1 - exp(-t / tau) of the way after t."""
    ae = AutoExposure(settle_s=0.5)
    bright = np.full((10, 10, 3), 2 * AE_TARGET, np.float32)
    assert ae.update(bright, 0.0) == pytest.approx(0.5)
    dim = bright * 0.5
    g = [ae.update(dim, t) for t in np.arange(0.1, 1.01, 0.1)]
    # the gain wanted is 1.0: after 0.5 s it has come 1 - 1/e of the way from 0.5
    assert g[4] == pytest.approx(1.0 - 0.5 * math.exp(-1.0), rel=1e-6)
    assert g[-1] == pytest.approx(1.0 - 0.5 * math.exp(-2.0), rel=1e-6)
    assert ae.update(dim, 0.0) == pytest.approx(1.0)  # a reset: settled again


def test_light_factor():
    assert light_factor(2.0, drift_per_s=-0.1) == pytest.approx(0.8)
    assert light_factor(20.0, drift_per_s=-0.1) == 0.0
    assert light_factor(0.0025, flicker_hz=100.0, flicker_amp=0.2) == pytest.approx(1.2)


def test_light_on_the_model_scales_turns_and_restores():
    """``light.scale`` scales every light (the shading is linear in them: the image scales);
    ``light.dir_deg`` changes the shading; the block restores the model's light exactly."""
    from epivs_mj.geometry import Camera, Pose
    from epivs_mj.world.lighting import Lighting
    from epivs_mj.world.plant_mujoco import MujocoPlant

    plant = MujocoPlant(Camera(160, 120, 1.5, 10.0))
    try:
        plant.reset(Pose(-1.0, -3.0, 0.0))
        a = plant.render().astype(float)
        light = Lighting(plant.world.model, plant.world.data)
        with light.lit(0.7, 0.0):
            dim = plant.render().astype(float)
        with light.lit(1.0, 60.0):
            turned = plant.render().astype(float)
        again = plant.render().astype(float)
    finally:
        plant.close()
    lit = a > 30
    assert np.median(dim[lit] / a[lit]) == pytest.approx(0.7, abs=0.01)
    assert np.abs(turned - a).mean() > 2.0  # the boards face the sun at another angle
    assert np.array_equal(again, a)


@pytest.mark.parametrize("override, words", [
    (["camera.distortion=[-1.5, 0, 0, 0, 0]"], "camera.distortion: [-1.5, 0.0, 0.0, 0.0, 0.0] folds"),
    (["camera.distortion=[-0.4, 0, 0, 0, 0]"], "stops growing at 365 px from the principal point, "
     "inside the frame (its corners are 399 px out; k1 alone must be >= -0.335 for this camera"),
    (["camera.read_noise_e=3"], "camera.read_noise_e: read noise needs camera.full_well_e"),
    (["camera.exposure_s=0.2"], "camera.exposure_s: 0.2 s is longer than a frame period"),
    (["camera.readout_s=0.15"], "camera.readout_s: 0.15 s is longer than a frame period"),
    (["sensing=\"exact\"", "plant=\"kinematic\"", "camera.exposure_s=0.01"],
     "camera.exposure_s: a real camera's effects act on rendered frames"),
    (["controller.distortion=[0, 0, 0, 0, -2]"], "controller.distortion: [0.0, 0.0, 0.0, 0.0, -2.0] "
     "folds"),
])
def test_real_camera_keys_give_one_line_errors(tmp_path, override, words):
    path = tmp_path / "s.toml"
    path.write_text(RENDERED)
    with pytest.raises(ScenarioError) as err:
        check_runnable(load(path, override), path.name)
    msg = str(err.value)
    assert words in msg and "\n" not in msg


def test_the_real_camera_is_off_by_default(tmp_path):
    """No effect key given: no real camera, and the render worker still renders ahead."""
    from epivs_mj.world.real_camera import CameraEffects

    path = tmp_path / "s.toml"
    path.write_text(RENDERED)
    assert CameraEffects.of(load(path)) is None
    fx = CameraEffects.of(load(path, ["camera.exposure_s=0.01", "target.light_scale=0.7"]))
    assert fx is not None and fx.moves and not fx.has_lens and fx.target_light == (0.7, 0.0)


def test_sweep_conditions_run_with_every_start_and_name_the_column(tmp_path):
    """``[[conditions]]``: named sets of keys, each with every grid value and start, in the
    ``condition`` column; a duplicate name or an unknown key is one line."""
    from epivs_mj.studies.sweep_file import load_sweep
    from epivs_mj.studies.sweep_runs import columns, make_jobs

    (tmp_path / "base.toml").write_text(RENDERED)
    sweep = tmp_path / "sw.toml"
    sweep.write_text(textwrap.dedent("""\
        base = "base.toml"
        [grid]
        seed = [0, 1]
        [[conditions]]
        name = "ideal"
        [[conditions]]
        name = "lens"
        camera.distortion = [-0.2, 0, 0, 0, 0]
        vision.undistort = "believed"
        controller.distortion = [-0.2, 0, 0, 0, 0]
        [[starts]]
        x = 0.8
        z = -2.5
        phi_deg = 10.0
        [[starts]]
        x = -0.6
        z = -3.0
        phi_deg = -1.31
        """))
    sw = load_sweep(sweep)
    jobs = make_jobs(sw, tmp_path / "out")
    assert len(jobs) == 2 * 2 * 2
    assert [j.params["condition"] for j in jobs[:4]] == ["ideal", "ideal", "lens", "lens"]
    assert jobs[2].scenario.camera.distortion[0] == -0.2 and jobs[0].scenario.camera.distortion[0] == 0
    assert jobs[2].scenario.vision.undistort == "believed"
    assert columns(sw)[:2] == ["condition", "seed"]
    for body, words in (('[[conditions]]\nname = "a"\n[[conditions]]\nname = "a"\n', "given twice"),
                        ('[[conditions]]\nname = "a"\ncamera.exposur_s = 0.01\n',
                         "conditions[0].camera.exposur_s: unknown scenario key (did you mean "
                         "'camera.exposure_s'?)")):
        sweep.write_text('base = "base.toml"\n' + body)
        with pytest.raises(ScenarioError) as err:
            load_sweep(sweep)
        assert words in str(err.value) and "\n" not in str(err.value)


def test_camera_report_states_the_claim_by_its_rule(tmp_path):
    """camera_realism.md: a row per condition, and claim (c) for lens distortion judged by the
    runs with a distorted lens seen as it is: met only when all of them reached the goal."""
    from epivs_mj.studies import camera_report
    from epivs_mj.studies.sweep_file import load_sweep

    (tmp_path / "base.toml").write_text(RENDERED)
    sweep = tmp_path / "sw.toml"
    sweep.write_text('base = "base.toml"\nname = "cam"\n[[conditions]]\nname = "ideal"\n'
                     '[[conditions]]\nname = "barrel"\ncamera.distortion = [-0.3, 0, 0, 0, 0]\n')
    sw = load_sweep(sweep)
    rows = []
    for i, (cond, k1, goal) in enumerate((("ideal", 0.0, True), ("barrel", -0.3, True),
                                         ("barrel", -0.3, False))):
        run = tmp_path / "runs" / f"r{i}"
        run.mkdir(parents=True)
        (run / "scenario.toml").write_text(RENDERED + f"distortion = [{k1}, 0, 0, 0, 0]\n")
        (run / "log.csv").write_text("t,x,z,phi,e23,e32\n0,0.8,-2.5,0.1745,-81.5,-191.9\n")
        rows.append({"condition": cond, "run_dir": f"runs/r{i}", "converged": goal,
                     "goal_reached": goal, "stop_reason": "converged" if goal else "time_limit",
                     "position_m": 0.01 if goal else 0.4, "heading_deg": 0.2})
    md = camera_report.maybe_report(sw, rows, tmp_path)[0].read_text()
    assert "| barrel | 2 | 1 | 1 |" in md and "time_limit 1" in md
    assert "**not met**: 1 of 2 such runs" in md
    rows[2].update(goal_reached=True)
    assert "**met**: 2 of 2" in camera_report.markdown(sw, rows, tmp_path)


@pytest.mark.parametrize("k1", [-0.25, 0.2])
def test_every_lens_warps_the_frame(k1):
    """Barrel and pincushion lenses both move the image off its centre (a pincushion lens's
    render is the frame's own size: the warp must still happen)."""
    from epivs_mj.geometry import Camera
    from epivs_mj.world.real_camera import CameraEffects, RealCamera

    cam = Camera(640, 480, 6.0, 10.0)
    real = RealCamera(cam, CameraEffects(distortion=(k1, 0.0, 0.0, 0.0, 0.0)))
    w = real.render_camera
    u = np.arange(w.width, dtype=np.float32)
    ramp = np.repeat(np.tile(u * 255.0 / w.width, (w.height, 1))[..., None], 3, axis=2)
    out = real.frame(ramp.astype(np.uint8), None, 0.0, 0.0, 0.0).astype(float)
    assert out.shape == (480, 640, 3)
    corner = out[5, 5, 0]
    ideal = 5 + (w.width - 640) / 2
    # barrel: the corner pixel looks farther out (toward 0); pincushion: farther in
    assert (corner < ideal * 255 / w.width - 2) if k1 < 0 else (corner > ideal * 255 / w.width + 2)

"""Menagerie-style checks of every model folder and scene (model_test / model_dir_test)."""

from __future__ import annotations

from pathlib import Path

import mujoco
import numpy as np
import pytest

MODELS = Path(__file__).resolve().parent.parent / "models"
SCENES = sorted(MODELS.glob("**/scene*.xml"))
MODEL_DIRS = sorted({s.parent for s in SCENES})


def test_there_are_scenes():
    assert SCENES, "no models/**/scene*.xml found"


@pytest.mark.parametrize("path", SCENES, ids=lambda p: str(p.relative_to(MODELS)))
def test_scene_compiles_and_steps_without_warnings(path: Path):
    model = mujoco.MjModel.from_xml_path(str(path))
    data = mujoco.MjData(model)
    rng = np.random.default_rng(0)
    lo, hi = model.actuator_ctrlrange.T
    for _ in range(int(round(1.0 / model.opt.timestep))):
        data.ctrl[:] = rng.uniform(lo, hi)
        mujoco.mj_step(model, data)
    fired = [mujoco.mjtWarning(i).name for i, w in enumerate(data.warning) if w.number > 0]
    assert not fired, fired
    assert np.all(np.isfinite(data.qpos))


@pytest.mark.parametrize("folder", MODEL_DIRS, ids=lambda p: p.name)
def test_model_folder_contract(folder: Path):
    for name in ("README.md", "LICENSE", "CHANGELOG.md", "scene.xml", f"{folder.name}.xml"):
        assert (folder / name).is_file(), name
    assert (folder / "assets").is_dir()


@pytest.mark.parametrize("scene", ["scene.xml", "scene_route.xml"])
def test_p3dx_named_elements(scene: str):
    model = mujoco.MjModel.from_xml_path(str(MODELS / "p3dx" / scene))
    for cam in ("onboard", "overview"):
        assert model.camera(cam).id >= 0
    for name in ("left_wheel", "right_wheel"):
        assert model.actuator(name).id >= 0
        assert model.joint(name).type == mujoco.mjtJoint.mjJNT_HINGE
    assert model.opt.integrator == mujoco.mjtIntegrator.mjINT_IMPLICITFAST
    assert model.opt.timestep == pytest.approx(0.002)
    assert 8.0 < model.body("p3dx").subtreemass[0] < 10.0


def test_robot_alone_compiles():
    model = mujoco.MjModel.from_xml_path(str(MODELS / "p3dx" / "p3dx.xml"))
    assert model.nu == 2 and model.camera("onboard").id >= 0


def test_route_robot_settles_on_the_loop():
    """In the route room the robot placed on the loop settles, drives and stays warning-free."""
    from epivs_mj.geometry import Camera, Pose
    from epivs_mj.world.physics import World

    world = World(Camera(), scene="route")
    world.set_pose(Pose(1.4, 0.0, 0.0))
    world.set_command(0.5, 0.0)
    world.step(1000)
    p = world.camera_pose()
    assert p.x == pytest.approx(1.4, abs=0.02) and 0.8 < p.z < 1.0
    assert not world.warnings()

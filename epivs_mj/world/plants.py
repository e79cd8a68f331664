"""The plant a scenario names: the kinematic unicycle or the MuJoCo robot."""

from __future__ import annotations

from epivs_mj.config.scenario import Scenario
from epivs_mj.world.plant import KinematicPlant, Plant


def make_plant(scn: Scenario) -> Plant:
    """The plant the scenario names."""
    if scn.plant == "kinematic":
        return KinematicPlant(scn.sim.timestep_s)
    from epivs_mj.world.plant_mujoco import MujocoPlant
    from epivs_mj.world.real_camera import CameraEffects

    return MujocoPlant(scn.camera.camera, timestep=scn.sim.timestep_s,
                       wheel_friction_scale=scn.faults.wheel_friction_scale, scene=scn.scene,
                       effects=CameraEffects.of(scn))

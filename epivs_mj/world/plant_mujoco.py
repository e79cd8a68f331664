"""The MuJoCo plant: the P3-DX of ``models/p3dx`` (wheels, velocity servos, contacts).

Satisfies ``plant.Plant``; all MuJoCo access goes through ``world.World``. Rendering is lazy:
a plant that never calls ``render`` never opens a GL context.
"""

from __future__ import annotations

import contextlib
from collections.abc import Iterator

import numpy as np

from epivs_mj.geometry import Camera, Pose
from epivs_mj.world.lighting import Lighting
from epivs_mj.world.physics import World
from epivs_mj.world.real_camera import CameraEffects, RealCamera


class MujocoPlant:
    """Differential-drive robot in MuJoCo; ``pose`` is the true onboard camera pose (eq. 2)."""

    def __init__(self, camera: Camera, *, timestep: float = 0.002,
                 wheel_friction_scale: float = 1.0, scene: str = "lab",
                 effects: CameraEffects | None = None):
        self.camera = camera
        self.scene = scene  # the world (``world.scene_path``)
        #: The real camera of the onboard frames (``world.real_camera``), None for the ideal one.
        self.real = RealCamera(camera, effects) if effects is not None else None
        rendered = self.real.render_camera if self.real is not None else camera
        self.world = World(rendered, timestep=timestep, wheel_friction_scale=wheel_friction_scale,
                           scene=scene)
        self.timestep = self.world.timestep
        self.occlusion = None  # a faults.Occlusion painted over onboard frames while active
        self._renderer = None
        self.lighting: Lighting | None = None
        if effects is not None:
            self.lighting = Lighting(self.world.model, self.world.data)
            self.lighting.set(*effects.run_light)

    def reset(self, pose: Pose) -> None:
        self.world.set_pose(pose)

    def set_command(self, v: float, w: float) -> None:
        self.world.set_command(v, w)

    def step(self, n: int) -> None:
        self.world.step(n)

    def pose(self) -> Pose:
        return self.world.camera_pose()

    def wheel_speeds(self) -> tuple[float, float, float, float]:
        return self.world.wheel_speeds()

    def warning(self) -> str | None:
        names = self.world.warnings()
        return ",".join(names) if names else None

    def qpos(self) -> np.ndarray:
        """The generalised positions of the state (what a render worker is fed)."""
        return self.world.qpos()

    @contextlib.contextmanager
    def rewound(self) -> Iterator[None]:
        """Inside the block the plant may step ahead; on leaving it is exactly as on entering, and
        ``resume_ahead`` can later put it where the block left it."""
        snap = self.world.snapshot()
        try:
            yield
            self._ahead = self.world.snapshot(slot=1)
        finally:
            self.world.restore(snap)

    def resume_ahead(self) -> None:
        """Put the plant in the state the last ``rewound`` block ended in: the same numbers as
        stepping there again under the same commands, without the steps."""
        self.world.restore(self._ahead)

    def render(self, camera_name: str = "onboard") -> np.ndarray:
        """uint8 RGB (H, W, 3) image of a named camera (onboard: the camera's own resolution)."""
        if self._renderer is None:
            from epivs_mj.world.rendering import Renderer

            self._renderer = Renderer(self.world.model)
        if camera_name == "onboard" and self.real is not None:
            data = self.world.data
            if self.real.needs_depth:
                rgb, depth = self._renderer.render_with_depth(data, camera_name)
            else:
                rgb, depth = self._renderer.render(data, camera_name), None
            image = self.real.frame(rgb, depth, *self.world.body_velocity(), self.world.time)
        else:
            image = self._renderer.render(self.world.data, camera_name)
        if camera_name == "onboard" and self.occlusion is not None:
            image = self.occlusion.paint(image)
        return image

    @contextlib.contextmanager
    def target_light(self) -> Iterator[None]:
        """Inside the block the scene is lit as the target image I3 was taken (``target.light_*``;
        as the run when the camera is ideal)."""
        if self.lighting is None:
            yield
            return
        with self.lighting.lit(*self.real.effects.target_light):
            yield

    def close(self) -> None:
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None

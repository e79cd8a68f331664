"""A real camera on the rendered frames: lens distortion, motion blur, rolling shutter, the light
over the run, gain and pixel noise, so that what the law is measured under carries to a robot.

MuJoCo renders an ideal pinhole. ``RealCamera.frame`` turns one render into what a real camera
would deliver, in this order:

1. optics (``lens``, ``shutter``): the render is a wider ideal pinhole (``lens.render_camera``)
   with its depth; every pixel of the real frame looks up the ray its lens sends it along
   (``lens.frame_map``), moved by the camera's motion over that row's exposure (``shutter``): one
   remap with a lens only, N averaged remaps with an exposure. The camera's motion is the
   plant's (v, w) at the frame, constant over it; the rendered state is the instant the centre
   row is at mid-exposure, so the frame is not late on average.
2. light and gain (``sensor``): the light's drift and flicker over the run scale the signal (the
   shading is linear in the lights, ``lighting``), then the gain: 1, or the auto exposure's.
3. the sensor (``sensor.sensor_readout``): shot and read noise in electrons, 8-bit rounding.

Every effect is off by default (``CameraEffects.of`` of a scenario without them is ``None``), and
a frame without effects is the render itself. Pixel noise draws from its own generator, seeded
by the run's seed, so the run's other draws are those of a camera without it.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from epivs_mj.config.runnable import real_camera_keys
from epivs_mj.config.schema import ScenarioError
from epivs_mj.config.tables import Scenario
from epivs_mj.geometry import Camera
from epivs_mj.world import lens, shutter
from epivs_mj.world.sensor import AutoExposure, PixelNoise, light_factor, sensor_readout

#: The stream of the run's seed that pixel noise draws from (any other draw uses stream 0).
NOISE_STREAM = 24
#: The fastest turn (rad/s) the wider render leaves room for over an exposure and a readout (the
#: P3-DX turns at most about 2 rad/s on the spot; its law's default w_max is 0.6 rad/s).
MAX_TURN_RAD_S = 2.0


@dataclass(frozen=True)
class CameraEffects:
    """A real camera's effects (``[camera]``, ``[light]``, ``[target]`` keys of the same names)."""

    distortion: tuple = (0.0, 0.0, 0.0, 0.0, 0.0)
    exposure_s: float = 0.0
    readout_s: float = 0.0
    auto_exposure: bool = False
    auto_exposure_s: float = 0.5
    full_well_e: float = 0.0
    read_noise_e: float = 0.0
    light_scale: float = 1.0
    light_dir_deg: float = 0.0
    drift_per_s: float = 0.0
    flicker_hz: float = 0.0
    flicker_amp: float = 0.0
    target_light_scale: float = 1.0
    target_light_dir_deg: float = 0.0
    seed: int = 0

    @staticmethod
    def of(scn: Scenario) -> CameraEffects | None:
        """The effects of ``scn`` on its rendered frames; None when it has none (an ideal
        camera)."""
        if scn.sensing != "rendered" or not real_camera_keys(scn):
            return None
        c, li, t = scn.camera, scn.light, scn.target
        return CameraEffects(tuple(float(k) for k in c.distortion), c.exposure_s, c.readout_s,
                             c.auto_exposure, c.auto_exposure_s, c.full_well_e, c.read_noise_e,
                             li.scale, li.dir_deg, li.drift_per_s, li.flicker_hz, li.flicker_amp,
                             t.light_scale, t.light_dir_deg, scn.seed)

    @property
    def has_lens(self) -> bool:
        return any(self.distortion)

    @property
    def moves(self) -> bool:
        """Whether the frame integrates the camera's motion (an exposure or a readout time)."""
        return self.exposure_s > 0.0 or self.readout_s > 0.0

    @property
    def radiometric(self) -> bool:
        """Whether the frame's values pass the light over the run, a gain or the sensor."""
        return (self.auto_exposure or self.full_well_e > 0.0 or self.drift_per_s != 0.0
                or (self.flicker_amp > 0.0 and self.flicker_hz > 0.0))

    @property
    def run_light(self) -> tuple[float, float]:
        """(scale, dir_deg) of the scene's light during the run."""
        return self.light_scale, self.light_dir_deg

    @property
    def target_light(self) -> tuple[float, float]:
        """(scale, dir_deg) of the light the target image I3 is taken under."""
        return (self.light_scale * self.target_light_scale,
                self.light_dir_deg + self.target_light_dir_deg)


class RealCamera:
    """The frames of ``camera`` with ``effects``: ``render_camera`` is what to render (with depth
    when ``needs_depth``), ``frame`` what the camera delivers from it."""

    def __init__(self, camera: Camera, effects: CameraEffects):
        self.camera, self.effects = camera, effects
        dist = effects.distortion
        try:
            lens.check_distortion(camera, dist)
        except ValueError as exc:
            raise ScenarioError(str(exc)) from None
        margin = camera.alpha * MAX_TURN_RAD_S * (effects.exposure_s + effects.readout_s) / 2.0
        self.render_camera = lens.render_camera(camera, dist, margin * 1.5)
        warp = effects.has_lens or effects.moves  # (a pincushion lens renders the frame's size)
        self._maps = lens.frame_map(camera, dist, self.render_camera) if warp else None
        self.needs_depth = effects.moves
        self._ae = AutoExposure(effects.auto_exposure_s) if effects.auto_exposure else None
        self._noise = PixelNoise(np.random.default_rng([effects.seed, NOISE_STREAM]))

    def frame(self, rgb: np.ndarray, depth: np.ndarray | None, v: float, w: float,
              t: float) -> np.ndarray:
        """uint8 RGB (H, W, 3) frame of the real camera from the render ``rgb`` (and its
        ``depth``, m) of ``render_camera``, the camera moving at (v m/s, w rad/s), at run time
        ``t`` (s)."""
        e = self.effects
        img = rgb
        if self._maps is not None:
            mx, my = self._maps
            if e.moves:
                fx, fy = shutter.flow(mx, my, self.render_camera, depth, v, w)
            else:
                fx = fy = None
            img = shutter.expose(rgb, mx, my, fx, fy, e.exposure_s, e.readout_s)
        if not e.radiometric:
            return img
        scale = light_factor(t, e.drift_per_s, e.flicker_hz, e.flicker_amp)
        if self._ae is not None:  # the mean of the signal is the mean of img times the light
            scale *= self._ae.update(img, t, scale)
        if e.full_well_e <= 0.0:  # gain only: rounded and saturated at once
            return cv2.convertScaleAbs(img, alpha=scale)
        return sensor_readout(img, e.full_well_e, e.read_noise_e, self._noise, scale)

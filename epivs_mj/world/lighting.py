"""The scene's light on the model: every light's intensity scaled, the directional ones turned
about the vertical (``light.scale``, ``light.dir_deg``; ``target.light_*`` for I3).

MuJoCo's fixed-function shading is linear in the lights (ambient + diffuse; the scenes have no
specular and no emission), so a scale of the lights scales the rendered colours up to the 8-bit
clip; a turn of the sun changes the shading of every plane by its angle to it.
"""

from __future__ import annotations

import contextlib
import math
from collections.abc import Iterator

import mujoco
import numpy as np


class Lighting:
    """The lights of ``model`` as built, and ``set`` to a scale and turn of them (``data``'s
    light frames follow at once: ``mj_camlight``, a function of the positions only)."""

    def __init__(self, model: mujoco.MjModel, data: mujoco.MjData):
        self.model, self.data = model, data
        hl = model.vis.headlight
        self._head = (np.array(hl.ambient), np.array(hl.diffuse))
        self._ambient = model.light_ambient.copy()
        self._diffuse = model.light_diffuse.copy()
        self._dir = model.light_dir.copy()
        self.now = (1.0, 0.0)

    def set(self, scale: float = 1.0, dir_deg: float = 0.0) -> None:
        """Every light at ``scale`` times the model's intensity; the directional lights' direction
        turned by ``dir_deg`` about the vertical (+Z)."""
        m, hl = self.model, self.model.vis.headlight
        hl.ambient[:] = np.clip(self._head[0] * scale, 0.0, 1.0)
        hl.diffuse[:] = np.clip(self._head[1] * scale, 0.0, 1.0)
        m.light_ambient[:] = self._ambient * scale
        m.light_diffuse[:] = self._diffuse * scale
        c, s = math.cos(math.radians(dir_deg)), math.sin(math.radians(dir_deg))
        d = self._dir
        m.light_dir[:] = np.column_stack((c * d[:, 0] - s * d[:, 1], s * d[:, 0] + c * d[:, 1],
                                          d[:, 2]))
        mujoco.mj_camlight(m, self.data)
        self.now = (float(scale), float(dir_deg))

    @contextlib.contextmanager
    def lit(self, scale: float, dir_deg: float) -> Iterator[None]:
        """Inside the block the lights are at (scale, dir_deg); after it as before."""
        saved = self.now
        self.set(scale, dir_deg)
        try:
            yield
        finally:
            self.set(*saved)

"""A Gymnasium view of the dm_env environment of ``epivs_mj.env`` (``env.make_gym`` builds it).

shimmy's ``DmControlCompatibilityV0`` converts the specs to spaces and the time steps to
Gymnasium's five-tuple. This subclass adds what the wrapper cannot know about this world:

* ``reset(seed=...)`` reseeds the scenario's sensing noise (``EpipolarTask.reseed``), so that a
  seeded reset gives the same episode (shimmy seeds only dm_control's own ``RandomState``);
* ``metadata["render_fps"]`` is the control rate, one frame per step;
* ``render_mode="rgb_array"`` renders the scene's ``overview`` camera with the plant's renderer
  (the one that renders the onboard images).

It knows the environment only through dm_control's interface and the two names above
(``task.reseed``, ``physics.plant``): ``epivs_mj.env`` imports it, not the other way round.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from dm_control.rl.control import Environment
from shimmy.dm_control_compatibility import DmControlCompatibilityV0


class EpipolarGymEnv(DmControlCompatibilityV0):
    """Gymnasium environment over an ``epivs_mj.env.Environment`` (``epivs_mj.env.make``)."""

    metadata = {"render_modes": ["rgb_array"], "render_fps": 10}

    def __init__(self, env: Environment, render_mode: str | None = None):
        if render_mode not in (None, "rgb_array"):
            raise ValueError(f"render_mode: {render_mode!r}; this environment renders 'rgb_array' only")
        self.metadata = dict(type(self).metadata)  # shimmy writes render_fps into it: this copy
        super().__init__(env, render_mode=render_mode)
        self.metadata["render_fps"] = 1.0 / env.control_timestep()

    def reset(self, *, seed: int | None = None,
              options: dict[str, Any] | None = None) -> tuple[Any, dict[str, Any]]:
        """Start an episode; with ``seed``, the sensing noise restarts from it too."""
        if seed is not None:
            self._env.task.reseed(seed)
        return super().reset(seed=seed, options=options)

    def render(self) -> np.ndarray | None:
        """The overview camera (H, W, 3) uint8 with ``render_mode="rgb_array"``, else None."""
        if self.render_mode != "rgb_array":
            return None
        return self._env.physics.plant.render("overview")

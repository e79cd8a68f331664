"""A dm_env environment on a scenario's MuJoCo world (dm_control suite style).

``make(path)`` returns a ``control.Environment`` of a ``Physics`` and an ``EpipolarTask``:

* ``Physics`` is dm_control's MuJoCo physics *sharing* the ``MjData`` of the scenario's
  ``MujocoPlant`` (``wrapper.MjData`` wraps the world's own data), so every named accessor of
  ``world.World`` and the plant's renderer read the state dm_control steps. It adds the actuation
  delay line: a command acts ``camera.latency_s`` after the action that carried it, in whole
  physics steps, exactly as the loop's latency queue.
* ``EpipolarTask`` holds the scenario, the sensing and its random state; it never steps.
* The environment owns the clock: one env step is one control period, 1 / ``camera.rate_hz``,
  ``n_sub_steps`` whole physics steps (``scenario.check_runnable`` refuses anything else).

Action: (v m/s, w rad/s), bounded by ``controller.v_max`` and ``controller.w_max_deg``.
Observations (``OrderedDict``):

* ``pose`` (3,): true camera pose (x m, z m, phi rad) in the target frame of eq. (2).
* ``epipoles`` (7,): (e23, e32, e12, e21, e22ar, e13, e31) from the scenario's sensing (px,
  relative to the image centre), NaN replaced by 0; ``epipoles_valid`` (7,) bool marks the finite
  ones. e13, e31 are the constant I1-I3 epipoles the controller is reset with. I2ar is stored, as
  the loop does on the controller's request, at the first period with t >= ``controller.T_s``.
  Absent when ``sensing = "rendered"`` and ``epivs_mj.sensing.rendered`` is not available.
* ``image`` (H, W, 3) uint8: the onboard camera (only with ``image=True``).
* ``wheel_speeds`` (4,): (left commanded, right commanded, left achieved, right achieved) rad/s.

Reward: ``-(|(x, z)| + HEADING_WEIGHT * |phi|)``, the distance to the target pose with the heading
error weighted ``HEADING_WEIGHT`` metres per radian. The episode ends with discount 1 at
``duration_s`` (time limit: ceil(duration / period) steps) and with discount 0 when the robot is
farther than ``limits.max_distance_m`` from the target, a MuJoCo warning fired or the sensing
failed (``SensingFailure`` during a step; ``task.failure`` names it). A failure at ``reset`` (the
start images) raises.
"""

from __future__ import annotations

import collections
import math
import os
import warnings
from collections import deque
from pathlib import Path

os.environ.setdefault("MUJOCO_GL", "egl")  # before dm_control imports mujoco (see rendering.py)

import dm_env  # noqa: E402
import numpy as np  # noqa: E402
from dm_control import mujoco  # noqa: E402
from dm_control.mujoco import wrapper  # noqa: E402
from dm_control.rl import control  # noqa: E402
from dm_control.suite import base  # noqa: E402
from dm_env import specs  # noqa: E402

from epivs_mj.config import shipped  # noqa: E402
from epivs_mj.config.scenario import Scenario, ScenarioError, check_runnable, load  # noqa: E402
from epivs_mj.geometry import Pose, wrap_angle  # noqa: E402
from epivs_mj.laws import needs_of  # noqa: E402
from epivs_mj.laws.command import saturate  # noqa: E402
from epivs_mj.sensing.factory import make_sensing  # noqa: E402
from epivs_mj.sensing.reading import Reading, Sensing, SensingFailure  # noqa: E402
from epivs_mj.world.plant_mujoco import MujocoPlant  # noqa: E402
from epivs_mj.world.plants import make_plant  # noqa: E402

#: Metres of reward per radian of heading error.
HEADING_WEIGHT = 1.0

#: Order of the ``epipoles`` observation.
EPIPOLES = ("e23", "e32", "e12", "e21", "e22ar", "e13", "e31")



class Physics(mujoco.Physics):
    """dm_control physics on a ``MujocoPlant``'s world, with named accessors and a delay line."""

    plant: MujocoPlant

    @classmethod
    def from_plant(cls, plant: MujocoPlant, latency_steps: int = 0) -> Physics:
        """Physics sharing ``plant.world.data``; commands act ``latency_steps`` steps late."""
        physics = cls(wrapper.MjData(plant.world.data))
        physics.plant = plant
        physics.latency_steps = int(latency_steps)
        physics._pending = deque()  # (due step, v, w)
        physics._k = 0
        # The task ends the episode on a MuJoCo warning (as the loop does) instead of raising.
        physics._warnings_cause_exception = False
        return physics

    # --- accessors -------------------------------------------------------------------------

    def pose(self) -> Pose:
        """True camera pose in the paper's target frame (m, m, rad)."""
        return self.plant.pose()

    def wheel_speeds(self) -> np.ndarray:
        """(4,) left/right commanded, left/right achieved wheel speeds (rad/s)."""
        return np.asarray(self.plant.wheel_speeds(), dtype=float)

    def distance_to_target(self) -> float:
        """|(x, z)| of the camera (m)."""
        p = self.pose()
        return math.hypot(p.x, p.z)

    def heading_error(self) -> float:
        """|phi| wrapped to [0, pi] (rad)."""
        return abs(wrap_angle(self.pose().phi))

    def steps(self) -> int:
        """Physics steps since ``set_start``."""
        return self._k

    # --- state and actuation ---------------------------------------------------------------

    def set_start(self, pose: Pose) -> None:
        """Robot at ``pose``, at rest, time 0, empty delay line."""
        self.plant.reset(pose)
        self._pending.clear()
        self._k = 0

    def queue_command(self, v: float, w: float) -> None:
        """Command (v m/s, w rad/s) that acts ``latency_steps`` physics steps from now."""
        self._pending.append((self._k + self.latency_steps, float(v), float(w)))

    def step(self, nstep: int = 1) -> None:
        """Advance ``nstep`` physics steps, applying queued commands on the step they fall due."""
        end = self._k + int(nstep)
        while self._k < end:
            while self._pending and self._pending[0][0] <= self._k:
                _, v, w = self._pending.popleft()
                self.plant.set_command(v, w)
            nxt = min(end, self._pending[0][0]) if self._pending else end
            super().step(nxt - self._k)
            self._k = nxt


class EpipolarTask(base.Task):
    """Drive the camera to the target pose; observations from the scenario's sensing."""

    def __init__(self, scn: Scenario, sensing: Sensing | None, period_steps: int, *,
                 image: bool = True, random: int | None = None,
                 rng: np.random.Generator | None = None):
        super().__init__(random=random)
        self.scn = scn
        self.sensing = sensing
        self.rng = rng  # the generator the sensing draws its noise from
        self.image = image
        self.period_steps = period_steps
        self.end_steps = round(scn.duration_s / scn.sim.timestep_s)
        self._start = (math.nan, math.nan)
        self._reading = Reading()
        self._aligned = False
        #: ``stop_reason`` of a sensing failure that ended the episode (as the loop names it), or None.
        self.failure: str | None = None

    def reseed(self, seed: int) -> None:
        """Restart the sensing noise (the generator the sensing holds, in place) and dm_control's
        ``random`` from ``seed``: the next episode is the one a fresh ``make(random_state=seed)``
        gives."""
        if self.rng is not None:
            bits = self.rng.bit_generator
            bits.state = type(bits)(seed).state
        self._random = np.random.RandomState(seed)

    def action_spec(self, physics: Physics) -> specs.BoundedArray:
        c = self.scn.controller
        hi = np.array([c.v_max, math.radians(c.w_max_deg)])
        return specs.BoundedArray((2,), float, -hi, hi, name="v_w")

    def observation_spec(self, physics: Physics) -> collections.OrderedDict:
        obs = collections.OrderedDict(pose=specs.Array((3,), float, name="pose"))
        if self.sensing is not None:
            obs["epipoles"] = specs.Array((len(EPIPOLES),), float, name="epipoles")
            obs["epipoles_valid"] = specs.Array((len(EPIPOLES),), bool, name="epipoles_valid")
        if self.image:
            cam = self.scn.camera
            obs["image"] = specs.Array((cam.height, cam.width, 3), np.uint8, name="image")
        obs["wheel_speeds"] = specs.Array((4,), float, name="wheel_speeds")
        return obs

    def initialize_episode(self, physics: Physics) -> None:
        start = self.scn.start.pose
        physics.set_start(start)
        self._aligned = False
        self.failure = None
        if self.sensing is not None:
            self._start = self.sensing.start(start)
            self._reading = self.sensing.measure(start)

    def before_step(self, action: np.ndarray, physics: Physics) -> None:
        c = self.scn.controller
        v, w = saturate(float(action[0]), float(action[1]), c.v_max, math.radians(c.w_max_deg))
        physics.queue_command(v, w)

    def after_step(self, physics: Physics) -> None:
        if self.sensing is None:
            return
        try:
            self._reading = self.sensing.measure(physics.pose())
        except SensingFailure as exc:  # e.g. too_few_features: the episode ends, as the run does
            self._reading, self.failure = Reading(problem=str(exc)), exc.reason
            return
        t = physics.steps() * self.scn.sim.timestep_s
        if not self._aligned and t >= self.scn.controller.T_s - 1e-9:
            self.sensing.store_aligned()  # I2ar = this period's image, as on the law's request
            self._aligned = True

    def get_observation(self, physics: Physics) -> collections.OrderedDict:
        p = physics.pose()
        obs = collections.OrderedDict(pose=np.array([p.x, p.z, p.phi]))
        if self.sensing is not None:
            r = self._reading
            e = np.array([r.e23, r.e32, r.e12, r.e21, r.e22ar, *self._start], dtype=float)
            valid = np.isfinite(e)
            obs["epipoles"] = np.where(valid, e, 0.0)
            obs["epipoles_valid"] = valid
        if self.image:
            obs["image"] = physics.plant.render("onboard")
        obs["wheel_speeds"] = physics.wheel_speeds()
        return obs

    def get_reward(self, physics: Physics) -> float:
        return -(physics.distance_to_target() + HEADING_WEIGHT * physics.heading_error())

    def get_termination(self, physics: Physics) -> float | None:
        far = physics.distance_to_target() > self.scn.limits.max_distance_m
        if self.failure or physics.plant.warning() or far:
            return 0.0
        if physics.steps() >= self.end_steps:
            return 1.0
        return None


class Environment(control.Environment):
    """``control.Environment`` that also releases the plant's renderer and the sensing's render
    worker (a rendered scenario's, when it renders one frame ahead) on ``close``."""

    @property
    def scenario(self) -> Scenario:
        return self.task.scn

    def close(self) -> None:
        if hasattr(self.task.sensing, "close"):
            self.task.sensing.close()
        self.physics.plant.close()


def _sensing(scn: Scenario, plant: MujocoPlant, rng: np.random.Generator) -> Sensing | None:
    """The scenario's sensing, or None for ``rendered`` when ``epivs_mj.sensing.rendered`` is missing."""
    if scn.sensing == "rendered":
        try:
            import epivs_mj.sensing.rendered  # noqa: F401
        except ModuleNotFoundError:
            warnings.warn("sensing = 'rendered' but epivs_mj.sensing.rendered is missing: no epipoles "
                          "observed", stacklevel=3)
            return None
    return make_sensing(scn, plant, rng, needs=needs_of(scn))


def make(scenario_path: str | Path, overrides: list[str] | None = None, *, image: bool = True,
         random_state: int | np.random.Generator | None = None) -> dm_env.Environment:
    """A dm_env environment on the MuJoCo world of a scenario (``plant = "mujoco"`` required).

    ``scenario_path`` is a TOML file or a shipped scenario's name (``rendered/lab_direct``).

    ``random_state`` seeds the sensing noise (default: ``scenario.seed``); it persists across
    episodes, so two environments made alike give the same trajectories under the same actions.

    Example::

        env = make("scenarios/paper/fig5_case1_direct.toml", ["plant='mujoco'"], image=False)
        ts = env.reset()
        ts = env.step(np.array([0.2, 0.0]))
    """
    path = shipped.resolve(scenario_path)
    scn = load(path, overrides)
    check_runnable(scn, path.name)
    if scn.plant != "mujoco":
        raise ScenarioError(f"{path.name}: plant: the environment needs plant = 'mujoco' "
                            f"(got {scn.plant!r}; add the override \"plant='mujoco'\")")
    rng = (random_state if isinstance(random_state, np.random.Generator)
           else np.random.default_rng(scn.seed if random_state is None else random_state))
    dt = scn.sim.timestep_s
    period = round(1.0 / (scn.camera.rate_hz * dt))
    plant = make_plant(scn)
    physics = Physics.from_plant(plant, round(scn.camera.latency_s / dt))
    seed = random_state if isinstance(random_state, int) else scn.seed
    task = EpipolarTask(scn, _sensing(scn, plant, rng), period, image=image, random=seed, rng=rng)
    return Environment(physics, task, n_sub_steps=period)


def make_gym(scenario: str | Path, overrides: list[str] | None = None, *, image: bool = True,
             random_state: int | None = None, render_mode: str | None = None):
    """The same world as ``make`` as a Gymnasium environment (``pip install 'epivs-mj[gym]'``).

    Observations, actions, rewards and the episode's end are ``make``'s, through shimmy's dm_control
    wrapper (a dm_env episode end with discount 0 is ``terminated``, the time limit ``truncated``);
    ``reset(seed=...)`` also reseeds the sensing noise. ``render_mode="rgb_array"`` renders the
    scene's overview camera. See ``epivs_mj.gymnasium_env``.
    """
    from epivs_mj.gymnasium_env import EpipolarGymEnv

    return EpipolarGymEnv(make(scenario, overrides, image=image, random_state=random_state),
                          render_mode=render_mode)

"""The dm_env environment: interface contract, images, the project's controller, seeds, the clock."""

from __future__ import annotations

import csv
import math
import multiprocessing
import unittest
from pathlib import Path

import dm_env
import numpy as np
import pytest
from dm_env import test_utils

from epivs_mj import env as envmod
from epivs_mj.config.scenario import ScenarioError, gains_of, load
from epivs_mj.laws.smc import EpipolarSMC, Measured
from epivs_mj.run.loop import run

ROOT = Path(__file__).resolve().parents[1]
CASE1 = ROOT / "scenarios" / "paper" / "fig5_case1_direct.toml"
SHORT = ["plant='mujoco'", "camera.rate_hz=10.0", "duration_s=3.0"]
PAPER = sorted((ROOT / "scenarios" / "paper").glob("*.toml"))


def _epipoles(obs: dict) -> list[float]:
    """The ``epipoles`` observation with NaN where ``epipoles_valid`` is False."""
    return [float(e) if ok else math.nan for e, ok in zip(obs["epipoles"], obs["epipoles_valid"],
                                                          strict=True)]


def _drive(env: dm_env.Environment) -> list[np.ndarray]:
    """One episode under EpipolarSMC reset as loop.py does; the pose of every period."""
    ts = env.reset()
    e = _epipoles(ts.observation)
    ctrl = EpipolarSMC(gains_of(env.scenario))
    ctrl.reset(e[5], e[6], e[0], e[1])  # e13, e31, e23(0), e32(0)
    poses = [ts.observation["pose"]]
    i = 0
    while not ts.last():
        cmd = ctrl(i * env.control_timestep(), Measured(*_epipoles(ts.observation)[:5]))
        ts = env.step(np.array([cmd.v, cmd.w]))
        poses.append(ts.observation["pose"])
        i += 1
    return poses


class EnvContractTest(test_utils.EnvironmentTestMixin, unittest.TestCase):
    """dm_env's own conformance checks, over episode boundaries (3 s = 30 steps per episode)."""

    def make_object_under_test(self) -> dm_env.Environment:
        return envmod.make(CASE1, SHORT + ["camera.noise_px=0.5"], image=False)

    def make_action_sequence(self):
        rng = np.random.default_rng(1)
        spec = self.environment.action_spec()
        for _ in range(70):
            yield rng.uniform(spec.minimum, spec.maximum)


@pytest.mark.parametrize("path", PAPER, ids=lambda p: p.stem)
def test_every_paper_scenario_makes_a_conforming_env(path: Path) -> None:
    # points.cloud = paper: the scene's pattern corners are degenerate (a homography) from fig7's start.
    env = envmod.make(path, ["plant='mujoco'", "duration_s=0.2", "points.cloud='paper'"], image=False)
    spec = env.observation_spec()
    ts = env.reset()
    start = load(path).start.pose
    np.testing.assert_allclose(ts.observation["pose"], [start.x, start.z, start.phi], atol=1e-6)
    while not ts.last():
        ts = env.step(np.zeros(2))
        for k, s in spec.items():
            s.validate(ts.observation[k])
    assert ts.discount == 1.0  # time limit, not a failure
    valid = ts.observation["epipoles_valid"]
    assert valid[[0, 1, 5, 6]].all()  # e23, e32, e13, e31
    env.close()


def test_rendered_sensing_gives_epipoles() -> None:
    pytest.importorskip("epivs_mj.sensing.rendered")
    lab = Path(__file__).resolve().parents[1] / "scenarios" / "rendered" / "lab_direct.toml"
    # 0.8 s: I1-I2 needs about 0.5 s of driving at 0.3 m/s before its corners show parallax
    # above the no-parallax floor (vision.no_parallax_px)
    env = envmod.make(lab, ["duration_s=0.8"], image=False)
    ts = env.reset()
    assert ts.observation["epipoles_valid"][[0, 1, 5, 6]].all()  # e23, e32, e13, e31
    seen = np.zeros(len(envmod.EPIPOLES), dtype=bool)
    while not ts.last():
        ts = env.step(np.array([0.3, 0.0]))
        ok = ts.observation["epipoles_valid"]
        assert np.all(ts.observation["epipoles"][~ok] == 0.0)  # NaN -> 0, flagged
        seen |= ok
    assert seen[:4].all()  # e23, e32, e12, e21 each measured at least once (the pipeline may hold)
    env.close()
    assert multiprocessing.active_children() == []  # the sensing's render worker stopped too


def test_image_is_the_onboard_camera() -> None:
    env = envmod.make(CASE1, ["plant='mujoco'", "camera.rate_hz=10.0", "duration_s=0.3"], image=True)
    assert env.observation_spec()["image"].shape == (480, 640, 3)
    ts = env.reset()
    img0 = ts.observation["image"]
    assert img0.shape == (480, 640, 3) and img0.dtype == np.uint8
    assert img0.std() > 5.0  # the scene's textures, not a blank frame
    while not ts.last():
        ts = env.step(np.array([0.0, 1.0]))
    assert ts.observation["image"].shape == (480, 640, 3)
    assert np.abs(ts.observation["image"].astype(int) - img0).mean() > 1.0  # the robot turned
    env.close()


@pytest.fixture(scope="module")
def controlled() -> tuple[list[np.ndarray], list[str]]:
    """The env under the project's controller (5 s, 10 Hz, 0.1 s latency) and the loop's log."""
    ov = ["plant='mujoco'", "camera.rate_hz=10.0", "duration_s=5.0", "camera.latency_s=0.1"]
    env = envmod.make(CASE1, ov, image=False)
    poses = _drive(env)
    env.close()
    return poses, ov


def test_controller_reduces_the_distance(controlled) -> None:
    poses, _ = controlled
    d = [math.hypot(p[0], p[1]) for p in poses]
    assert len(poses) == 51  # 5 s at 10 Hz, plus the first observation
    assert d[-1] < d[0] - 3.0, d  # 8.5 m -> about 4.9 m


def test_controller_in_env_follows_the_loop(controlled, tmp_path: Path) -> None:
    """Same world, same clock, same latency: the loop's log and the env's poses agree.

    Not bit-exact: the loop reads the camera pose one physics step stale (after mj_step), the env
    up to date (dm_control's legacy step), and the sliding mode amplifies that a little.
    """
    poses, ov = controlled
    run(load(CASE1, ov), tmp_path)
    with open(tmp_path / "log.csv") as f:
        rows = [r for r in csv.DictReader(f) if r["mode"] != "final"]
    logged = np.array([[float(r["x"]), float(r["z"]), float(r["phi"])] for r in rows])
    assert logged.shape == (len(poses), 3)
    err = np.abs(logged - np.array(poses))
    assert err[:, :2].max() < 0.1 and err[:, 2].max() < 0.01
    assert err[-1, :2].max() < 0.005


def _rollout(random_state: int | None) -> list[np.ndarray]:
    env = envmod.make(CASE1, SHORT + ["camera.noise_px=0.5", "duration_s=1.0"], image=False,
                      random_state=random_state)
    rng = np.random.default_rng(7)
    spec = env.action_spec()
    ts = env.reset()
    out = [np.concatenate([ts.observation["pose"], ts.observation["epipoles"]])]
    while not ts.last():
        ts = env.step(rng.uniform(spec.minimum, spec.maximum))
        out.append(np.concatenate([ts.observation["pose"], ts.observation["epipoles"], [ts.reward]]))
    env.close()
    return out


def test_same_seed_same_trajectory() -> None:
    a, b, c = _rollout(None), _rollout(None), _rollout(123)
    assert len(a) == len(b) == 11
    for x, y in zip(a, b, strict=True):
        np.testing.assert_array_equal(x, y)
    assert any(not np.array_equal(x[3:10], z[3:10]) for x, z in zip(a, c, strict=True))  # noise
    for x, z in zip(a, c, strict=True):
        np.testing.assert_array_equal(x[:3], z[:3])  # noise does not move the robot


def test_latency_delays_the_command() -> None:
    """latency 0.3 s at 10 Hz: the first command reaches the wheels after three periods."""
    env = envmod.make(CASE1, SHORT + ["camera.latency_s=0.3"], image=False)
    env.reset()
    cmd = [env.step(np.array([0.5, 0.0])).observation["wheel_speeds"][:2] for _ in range(4)]
    assert all(np.all(c == 0.0) for c in cmd[:3])
    np.testing.assert_allclose(cmd[3], [0.5 / 0.0975] * 2, rtol=1e-6)


def test_leaving_the_workspace_terminates() -> None:
    env = envmod.make(CASE1, SHORT + ["limits.max_distance_m=8.8", "duration_s=10.0"], image=False)
    ts = env.reset()
    while not ts.last():
        ts = env.step(np.array([-1.0, 0.0]))
    assert ts.discount == 0.0
    assert math.hypot(*ts.observation["pose"][:2]) > 8.8
    assert env.physics.steps() < 10.0 / 0.002


def test_reward_is_negative_distance_to_the_target_pose() -> None:
    env = envmod.make(CASE1, SHORT, image=False)
    env.reset()
    ts = env.step(np.zeros(2))
    x, z, phi = ts.observation["pose"]
    assert ts.reward == pytest.approx(-(math.hypot(x, z) + envmod.HEADING_WEIGHT * abs(phi)))


def test_kinematic_plant_is_refused() -> None:
    with pytest.raises(ScenarioError, match="plant = 'mujoco'"):
        envmod.make(CASE1)

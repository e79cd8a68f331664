"""The Gymnasium view (``env.make_gym``): Gymnasium's own checker, the same world as dm_env, seeds."""

from __future__ import annotations

import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

from epivs_mj import env as envmod
from epivs_mj.config import shipped

EXACT = ["camera.noise_px=0.5", "duration_s=3.0"]  # lab/exact_mujoco with noise: seeds matter


def test_check_env_passes_on_exact_sensing_with_noise():
    g = envmod.make_gym("lab/exact_mujoco", EXACT, render_mode="rgb_array")
    try:
        check_env(g)  # includes reset/step determinism under seeds and fresh data on every call
        frame = g.render()
        assert frame.shape == (480, 640, 3) and frame.dtype == np.uint8 and frame.std() > 0
        assert g.metadata["render_fps"] == pytest.approx(10.0)  # the control rate
    finally:
        g.close()
    g.close()  # a second close is harmless


def test_check_env_passes_on_the_first_rendered_scenario():
    first = sorted((shipped.scenarios_dir() / "rendered").glob("*.toml"))[0]
    assert first.name == "lab_direct.toml"
    g = envmod.make_gym(first)
    try:
        check_env(g)
        obs, _ = g.reset(seed=0)
        assert obs["image"].shape == (480, 640, 3) and obs["epipoles_valid"].any()
    finally:
        g.close()


def test_the_same_world_as_the_dm_env_environment():
    dm = envmod.make("lab/exact_mujoco", EXACT, image=False)
    g = envmod.make_gym("lab/exact_mujoco", EXACT, image=False)
    try:
        ts = dm.reset()
        obs, info = g.reset()
        assert set(obs) == set(ts.observation) == set(g.observation_space.spaces)
        actions = np.random.default_rng(0).uniform(g.action_space.low, g.action_space.high, (40, 2))
        for a in actions:
            ts = dm.step(a)
            obs, reward, terminated, truncated, info = g.step(a)
            for k, v in ts.observation.items():
                np.testing.assert_array_equal(obs[k], v)
            assert reward == ts.reward
            if ts.last():
                break
        # 3 s at 10 Hz: the time limit ends the episode as truncated (discount 1), not terminated.
        assert ts.last() and truncated and not terminated and info["timestep.discount"] == 1.0
    finally:
        dm.close()
        g.close()


def test_a_seeded_reset_restarts_the_sensing_noise():
    g = envmod.make_gym("lab/exact_mujoco", EXACT, image=False)

    def episode(seed):
        obs, _ = g.reset(seed=seed)
        out = [obs["epipoles"].copy()]
        for _ in range(5):
            out.append(g.step(np.array([0.2, 0.0]))[0]["epipoles"].copy())
        return np.array(out)

    try:
        a, b, c = episode(3), episode(3), episode(4)
        np.testing.assert_array_equal(a, b)
        assert not np.array_equal(a, c)
        # A fresh dm_env environment made with random_state=3 draws the same noise.
        dm = envmod.make("lab/exact_mujoco", EXACT, image=False, random_state=3)
        np.testing.assert_array_equal(dm.reset().observation["epipoles"], a[0])
        dm.close()
    finally:
        g.close()


def test_unsupported_render_mode_is_refused():
    with pytest.raises(ValueError, match="rgb_array"):
        envmod.make_gym("lab/exact_mujoco", EXACT, render_mode="human")

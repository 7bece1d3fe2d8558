"""The env through LeRobot: config registration, make_env (sync and async), and the CLI."""

from __future__ import annotations

import subprocess
import sys

import numpy as np
import pytest
from lerobot.envs.configs import EnvConfig
from lerobot.envs.factory import make_env
from lerobot.envs.utils import preprocess_observation

from lerobot_mila.envs import MilaPandaEnvConfig


def test_config_is_registered_under_mila_panda():
    assert EnvConfig.get_choice_class("mila_panda") is MilaPandaEnvConfig
    cfg = MilaPandaEnvConfig(task="occlusion", observation_height=64, observation_width=64)
    assert cfg.features["pixels/top"].shape == (64, 64, 3)
    assert cfg.features_map["pixels/top"] == "observation.images.top"


@pytest.mark.parametrize("use_async", [False, True])
def test_make_env_gives_working_vector_envs(use_async):
    cfg = MilaPandaEnvConfig(task="occlusion_perturbation", observation_height=48, observation_width=48, episode_length=7)
    vec = make_env(cfg, n_envs=2, use_async_envs=use_async)["mila_panda"][0]
    try:
        obs, info = vec.reset(seed=[0, 1])
        batch = preprocess_observation(obs)
        assert batch["observation.images.top"].shape == (2, 3, 48, 48)
        assert batch["observation.state"].shape == (2, 11)
        assert vec.call("_max_episode_steps") == (7, 7)
        tasks = vec.call("task_description")
        assert all(t.startswith("pick up the ") for t in tasks)
        action = np.tile(np.array([0.45, 0.0, 0.2, 0.0], dtype=np.float32), (2, 1))
        truncated = np.zeros(2, dtype=bool)
        for _ in range(7):
            obs, reward, terminated, truncated, info = vec.step(action)
            assert info["is_success"].shape == (2,)
        assert truncated.all(), "the TimeLimit of episode_length must end the episode"
        assert vec.call("render")[0].shape == (48, 48, 3)
        assert vec.metadata["render_fps"] == 10
    finally:
        vec.close()


def test_lerobot_eval_help_lists_the_env_in_a_fresh_process():
    out = subprocess.run(
        [sys.executable, "-m", "lerobot.scripts.lerobot_eval", "--env.type=mila_panda", "--help"],
        capture_output=True, text=True, timeout=300,
    )
    assert out.returncode == 0, out.stderr[-2000:]
    assert "mila_panda" in out.stdout and "--env.object_set" in out.stdout

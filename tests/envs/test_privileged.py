"""The env's privileged option (--env.privileged=true): the active subtask and the
demonstrator's goal image of each subtask, for the baselines only."""

from __future__ import annotations

import numpy as np
import pytest
from lerobot.envs.factory import make_env
from lerobot.envs.utils import preprocess_observation

from lerobot_mila.data.demonstrator import ScriptedDemonstrator
from lerobot_mila.data.rollout import run_expert_episode
from lerobot_mila.envs import MilaPandaEnv, MilaPandaEnvConfig

SIZE = 40


def test_goal_images_are_the_demonstrators_subtask_end_states():
    # Occluded env, clean twin: the goal images show the scene the demonstrator left, not the forearm.
    env = MilaPandaEnv(task="occlusion", object_set="test", image_height=SIZE, image_width=SIZE, privileged=True)
    reference = MilaPandaEnv(task="clean", object_set="test", image_height=SIZE, image_width=SIZE)
    try:
        obs, _ = env.reset(seed=7)
        goals = obs["goal_images"]
        assert goals.shape == (3, SIZE, SIZE, 3) and goals.dtype == np.uint8
        # The same scene solved by the same demonstrator in a separate env, frame by frame.
        record = run_expert_episode(reference, seed=7, demonstrator_seed=env.episode_seed)
        assert record.success
        stages = np.asarray(record.stages)
        ends = [int(np.flatnonzero(stages > c)[0]) for c in range(3)]
        assert ends[0] < ends[1] < ends[2] == len(record.frames) - 1
        for c, end in enumerate(ends):
            np.testing.assert_array_equal(goals[c], record.frames[end])
        # Each goal differs from the start and from the other goals: the scene changed.
        start = record.frames[0]
        assert all(np.abs(g.astype(int) - start).sum() > 0 for g in goals)
        assert np.abs(goals[0].astype(int) - goals[1]).sum() > 0
        # A new episode gets its own goals.
        obs, _ = env.reset(seed=8)
        assert np.abs(obs["goal_images"].astype(int) - goals).sum() > 0
    finally:
        env.close()
        reference.close()


def test_subtask_index_follows_the_task_stage():
    env = MilaPandaEnv(task="clean", object_set="train", image_height=SIZE, image_width=SIZE, privileged=True)
    try:
        obs, info = env.reset(seed=3)
        demonstrator = ScriptedDemonstrator(seed=3)
        demonstrator.reset(env.privileged_state())
        seen = set()
        for _ in range(env.episode_length):
            assert obs["subtask_index"].tolist() == [min(info["stage"], 2)]
            seen.add(int(obs["subtask_index"][0]))
            obs, _, terminated, _, info = env.step(demonstrator.act(env.privileged_state()))
            if terminated:
                break
        assert info["is_success"] and seen == {0, 1, 2}
    finally:
        env.close()


def test_without_the_option_the_observation_has_no_privileged_keys():
    env = MilaPandaEnv(task="clean", image_height=SIZE, image_width=SIZE)
    try:
        obs, _ = env.reset(seed=0)
        assert set(obs) == {"pixels", "agent_pos"}
        assert set(env.observation_space.spaces) == {"pixels", "agent_pos"}
    finally:
        env.close()


def test_lerobot_passes_the_privileged_keys_to_the_policy():
    cfg = MilaPandaEnvConfig(task="clean", observation_height=SIZE, observation_width=SIZE, episode_length=5,
                             privileged=True)
    vec = make_env(cfg, n_envs=2, use_async_envs=False)["mila_panda"][0]
    try:
        obs, _ = vec.reset(seed=[0, 1])
        batch = preprocess_observation(obs)
        assert batch["observation.goal_images"].shape == (2, 3, SIZE, SIZE, 3)
        assert batch["observation.subtask_index"].tolist() == [[0.0], [0.0]]
        assert batch["observation.images.top"].shape == (2, 3, SIZE, SIZE)
    finally:
        vec.close()


def test_the_episode_log_keeps_what_lerobot_eval_does_not(tmp_path):
    from lerobot_mila.envs.episode_log import mean_squared_jerk, read_episode_log

    log = tmp_path / "episodes.jsonl"
    env = MilaPandaEnv(task="clean", object_set="train", image_height=SIZE, image_width=SIZE, episode_log=str(log))
    try:
        record = run_expert_episode(env, seed=3)
        env.reset(seed=4)  # ends the logged episode; the new one has no step yet
        env.step(np.array([0.4, 0.0, 0.2, 0.0], dtype=np.float32))
    finally:
        env.close()
    first, second = read_episode_log(log)
    assert first["seed"] == 3 and first["object"] == record.object_name and first["steps"] == len(record)
    assert first["success"] and not first["misplaced"] and first["final_stage"] == first["furthest_stage"] == 3
    # The same path as the observations (float32 there, float64 in the log).
    assert first["mean_squared_jerk"] == pytest.approx(mean_squared_jerk(record.ee_path, 0.1), rel=1e-5)
    assert second["seed"] == 4 and second["steps"] == 1 and not second["success"]
    # A constant-acceleration path has no jerk; a cubic's is constant.
    t = np.arange(10)[:, None] * 0.1 * np.ones((1, 3))
    assert mean_squared_jerk(0.5 * t**2, 0.1) < 1e-9
    assert abs(mean_squared_jerk(t**3, 0.1) - 3 * 36.0) < 1e-6

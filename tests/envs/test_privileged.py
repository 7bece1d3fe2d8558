"""The env's privileged option (--env.privileged=true): the active subtask and the
demonstrator's goal image of each subtask, for the baselines only."""

from __future__ import annotations

import numpy as np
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

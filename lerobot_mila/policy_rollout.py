"""A trained MiLa checkpoint acting in the env in this process, with what lerobot-eval does not keep.

:func:`load_policy` loads a checkpoint with :meth:`MilaPolicy.from_pretrained` and LeRobot's
processors (the policy's saved pre/post-processors and the env's); :func:`run_policy_episode`
runs one episode the way ``lerobot-eval`` does (same observation path, same reset seed) and keeps
per step the measured end-effector position, the executor's active skill and the env's flags
(success, misplaced), and per glance the plan: the skill's DMP rolled out open-loop from the
glance's start to the predicted goal over the predicted duration (the path the planner intends;
the executed one differs by the arm's lag, pushes and re-convergence).
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import torch

EE_SLICE = slice(8, 11)  # agent_pos: joints (7), gripper (1), end-effector xyz (3)


@dataclass
class Plan:
    step: int  # env step of the glance
    skill: int
    skill_name: str
    start: np.ndarray
    goal: np.ndarray
    duration: float
    path: np.ndarray  # (T, 3) planned positions every dt from the glance


@dataclass
class PolicyEpisode:
    seed: int
    variant: str
    object_name: str
    dt: float
    ee_path: np.ndarray  # (T, 3) measured before each action
    skills: np.ndarray  # (T,) active skill at each step
    plans: list[Plan] = field(default_factory=list)
    select_action_s: np.ndarray | None = None  # (T,) wall time of policy.select_action per step
    glance: np.ndarray | None = None  # (T,) bool: the step read the image (a new plan)
    waiting: np.ndarray | None = None  # (T,) bool: a due glance waited for a clear view
    success: bool = False
    misplaced: bool = False
    failure_reason: str | None = None
    final_stage: int = 0
    """The env's task stage at the end (envs.task.STAGES: reach, place, push, done): where a
    failed episode stopped."""

    def __len__(self) -> int:
        return len(self.ee_path)


@dataclass
class LoadedPolicy:
    policy: object
    preprocessor: object
    postprocessor: object
    env_preprocessor: object
    env_postprocessor: object


def load_policy(checkpoint: str | Path, *, adaptation_repo_id: str | None = None, adaptation_root: str | Path | None = None,
                frame_cache_dir: str | Path | None = None, variant: str = "occlusion", image_size: int = 64) -> LoadedPolicy:
    import lerobot_mila  # noqa: F401  (registers the env and the policy)
    from lerobot.configs.policies import PreTrainedConfig
    from lerobot.envs.factory import make_env_config, make_env_pre_post_processors
    from lerobot.policies.factory import make_pre_post_processors

    from lerobot_mila.policies.mila.modeling_mila import MilaPolicy

    config = PreTrainedConfig.from_pretrained(checkpoint)
    config.device = "cpu"
    if adaptation_repo_id is not None:
        config.adaptation_repo_id = adaptation_repo_id
        config.adaptation_root = None if adaptation_root is None else str(adaptation_root)
    if frame_cache_dir is not None:
        config.frame_cache_dir = str(frame_cache_dir)
    policy = MilaPolicy.from_pretrained(checkpoint, config=config)
    policy.eval()
    preprocessor, postprocessor = make_pre_post_processors(
        policy_cfg=config, pretrained_path=str(checkpoint),
        preprocessor_overrides={"device_processor": {"device": "cpu"}})
    env_cfg = make_env_config("mila_panda", task=variant, observation_height=image_size, observation_width=image_size)
    env_pre, env_post = make_env_pre_post_processors(env_cfg=env_cfg, policy_cfg=config)
    return LoadedPolicy(policy, preprocessor, postprocessor, env_pre, env_post)


def latency_ms(episodes) -> dict:
    """Median select_action time (ms) at glance steps and at plain steps over `episodes`."""
    glance = np.concatenate([e.select_action_s[e.glance] for e in episodes]) if episodes else np.array([])
    plain = np.concatenate([e.select_action_s[~e.glance] for e in episodes]) if episodes else np.array([])
    return {"glance_ms": float(np.median(glance) * 1e3) if glance.size else float("nan"),
            "plain_ms": float(np.median(plain) * 1e3) if plain.size else float("nan"),
            "glance_steps": int(glance.size), "plain_steps": int(plain.size)}


def _batched(observation: dict) -> dict:
    return {"pixels": {k: v[None] for k, v in observation["pixels"].items()}, "agent_pos": observation["agent_pos"][None]}


def run_policy_episode(loaded: LoadedPolicy, env, seed: int, max_steps: int = 300, variant: str = "") -> PolicyEpisode:
    """One episode of `loaded` in `env` (a MilaPandaEnv) from reset(seed), at most `max_steps` steps."""
    from lerobot.envs.utils import preprocess_observation
    from lerobot.utils.constants import ACTION

    policy = loaded.policy
    executor = policy.executor
    repertoire = policy.repertoire
    dt = float(policy.config.dt)
    policy.reset()
    observation, info = env.reset(seed=seed)
    ee, skills, plans, seconds, glances, waiting = [], [], [], [], [], []
    last_goal = None
    done, step = False, 0
    while not done and step < max_steps:
        batch = preprocess_observation(_batched(observation))
        batch["task"] = [env.unwrapped.task_description]
        batch = loaded.env_preprocessor(batch)
        batch = loaded.preprocessor(batch)
        started = time.perf_counter()
        with torch.inference_mode():
            action = policy.select_action(batch)
        seconds.append(time.perf_counter() - started)
        row = executor.rows[0]
        glances.append(row.goal is not last_goal)
        waiting.append(row.waited > 0)
        if glances[-1]:  # a glance: a new plan
            last_goal = row.goal
            times = torch.arange(0.0, row.duration + dt / 2, dt, dtype=torch.float64)
            with torch.no_grad():
                path = repertoire.dmp.rollout(row.start, row.goal, torch.tensor(row.duration, dtype=torch.float64),
                                              times, skill=row.skill)
            plans.append(Plan(step, row.skill, repertoire.skill_names[row.skill], row.start.numpy().copy(),
                              row.goal.numpy().copy(), row.duration, path.detach().numpy().reshape(-1, 3)))
        action = loaded.postprocessor(action)
        action = loaded.env_postprocessor({ACTION: action})[ACTION]
        ee.append(observation["agent_pos"][EE_SLICE].astype(float))
        skills.append(row.skill)
        observation, _, terminated, truncated, info = env.step(action[0].cpu().numpy())
        done = bool(terminated or truncated)
        step += 1
    return PolicyEpisode(seed=seed, variant=variant, object_name=info.get("object", ""),
                         dt=dt, ee_path=np.array(ee), skills=np.array(skills), plans=plans,
                         select_action_s=np.array(seconds), glance=np.array(glances, dtype=bool),
                         waiting=np.array(waiting, dtype=bool),
                         success=bool(info.get("is_success")), misplaced=bool(info.get("misplaced")),
                         failure_reason=info.get("failure_reason"), final_stage=int(info.get("stage", 0)))

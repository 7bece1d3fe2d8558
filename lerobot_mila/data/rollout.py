"""Running the scripted demonstrator in the env and keeping what a dataset or a picture needs."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from lerobot_mila.data.demonstrator import ScriptedDemonstrator


@dataclass
class EpisodeRecord:
    """One episode, step by step: the observation before each action and the action taken.
    frames, states, stages and occluded hold one more entry than actions: the final observation."""

    task: str
    object_name: str
    frames: list[np.ndarray] = field(default_factory=list)  # top camera, HxWx3 uint8
    states: list[np.ndarray] = field(default_factory=list)  # agent_pos (11,)
    actions: list[np.ndarray] = field(default_factory=list)  # (4,)
    stages: list[int] = field(default_factory=list)  # the env's privileged stage at that frame
    skills: list[int] = field(default_factory=list)  # the demonstrator's skill for that action
    primitives: list[int] = field(default_factory=list)  # its motion primitive (demonstrator.Primitive)
    occluded: list[bool] = field(default_factory=list)
    success: bool = False
    misplaced: bool = False
    failure_reason: str = ""

    def __len__(self) -> int:
        return len(self.actions)

    @property
    def ee_path(self) -> np.ndarray:
        return np.stack(self.states)[:, 8:11]


def run_expert_episode(env, seed: int, demonstrator_seed: int | None = None, options: dict | None = None) -> EpisodeRecord:
    """Reset ``env`` (a MilaPandaEnv, possibly wrapped) with ``seed`` and let the demonstrator act
    until success or the time limit."""
    base = env.unwrapped
    obs, info = env.reset(seed=seed, options=options)
    demo = ScriptedDemonstrator(seed=seed if demonstrator_seed is None else demonstrator_seed)
    demo.reset(base.privileged_state())
    record = EpisodeRecord(task=base.task_description, object_name=base.object.name)
    while True:
        action = demo.act(base.privileged_state())
        record.frames.append(obs["pixels"]["top"])
        record.states.append(obs["agent_pos"])
        record.actions.append(action)
        record.stages.append(int(info["stage"]))
        record.skills.append(int(min(demo.skill, 2)))
        record.primitives.append(int(demo.primitive))
        record.occluded.append(bool(base.occluder_visible))
        obs, _, terminated, truncated, info = env.step(action)
        if terminated or truncated or len(record) >= base.episode_length:
            break
    # The frame after the last action shows how the episode ended (the "done" stage on success).
    record.frames.append(obs["pixels"]["top"])
    record.states.append(obs["agent_pos"])
    record.stages.append(int(info["stage"]))
    record.occluded.append(bool(base.occluder_visible))
    record.success = bool(info["is_success"])
    record.misplaced = bool(info["misplaced"])
    record.failure_reason = info.get("failure_reason", "")
    return record

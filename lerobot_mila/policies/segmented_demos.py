"""The training dataset as the baselines see it: every frame with its subtask (the dataset's
`subtask_index`, the segmentation MiLa never reads) and the goal image of that subtask.

LeRobot's sampler hands a policy single frames, and `subtask_index` is not among the keys its
batch keeps; the policy gets the dataset's metadata, so this index is built from the dataset's
files when the policy is created for training. A frame's goal image is the frame of the same
episode at which the subtask index first rises above the frame's own (the subtask is done), or
the episode's last frame for the last subtask: the same moment the env's privileged option shows
at evaluation. Only those few goal frames per episode are decoded, once, into memory.
"""

from __future__ import annotations

import numpy as np
import torch
from tqdm import tqdm

from lerobot_mila.policies.dataset_files import DatasetError, check_feature, decode_frames, describe, read_columns


def goal_frame_indices(subtasks: np.ndarray) -> np.ndarray:
    """Per frame, the index of the next frame whose subtask is above its own (else the last)."""
    last = len(subtasks) - 1
    goals = np.full(len(subtasks), last, dtype=np.int64)
    next_above: dict[int, int] = {}
    for t in range(last, -1, -1):
        goals[t] = next_above.get(int(subtasks[t]), last)
        for value in range(int(subtasks[t])):
            next_above[value] = t
    return goals


def check_subtask_column(meta, config, use: str) -> None:
    """The camera, the state and the per-frame subtask a baseline trains on, or an error naming the fix."""
    check_feature(meta, config.image_key, "camera", "--policy.image_key")
    check_feature(meta, config.state_key, "robot state", "--policy.state_key")
    if config.dataset_subtask_key not in meta.features:
        raise DatasetError(
            f"{describe(meta)} has no per-frame {config.dataset_subtask_key!r}, the segmentation --policy.type="
            f"{config.type} {use}: record the demos with lerobot-mila-collect, which writes it, or name the column "
            "with --policy.dataset_subtask_key"
        )


def first_frame_indices(meta) -> dict[int, int]:
    """Per episode, the global `index` of its first frame (what LeRobot's batch calls `index`)."""
    return {int(r["episode_index"]): int(r["dataset_from_index"]) for r in meta.episodes}


class SegmentedDemos:
    """Per training frame (episode_index, global index): its subtask and its goal image."""

    def __init__(self, meta, config):
        self.description = describe(meta)
        key = config.dataset_subtask_key
        check_subtask_column(meta, config, "trains on")
        columns = read_columns(meta, [key])
        self.first_index = first_frame_indices(meta)
        self.subtasks: dict[int, np.ndarray] = {}
        self._goal_slot: dict[int, np.ndarray] = {}
        self._goal_frames: dict[int, torch.Tensor] = {}
        for episode in tqdm(sorted(columns), desc=f"{config.type}: decoding the subtasks' goal frames", unit="episode",
                            leave=False):
            subtasks = columns[episode][key].reshape(-1).round().astype(np.int64)
            bad = np.flatnonzero((subtasks < 0) | (subtasks >= config.n_subtasks))
            if len(bad):
                raise DatasetError(
                    f"episode {episode} of {self.description}: {key} is {int(subtasks[bad[0]])} at frame {int(bad[0])}, "
                    f"outside 0..{config.n_subtasks - 1}: fix the dataset or set --policy.n_subtasks"
                )
            goals = goal_frame_indices(subtasks)
            unique, slot = np.unique(goals, return_inverse=True)
            self.subtasks[episode] = subtasks
            self._goal_slot[episode] = slot
            self._goal_frames[episode] = torch.from_numpy(
                decode_frames(meta, episode, config.image_key, unique.tolist(), config.image_size))

    def frames_of(self, episodes: torch.Tensor, indices: torch.Tensor) -> tuple[list[int], list[int]]:
        episode_list = [int(e) for e in episodes.reshape(-1).tolist()]
        frame_list = [int(i) - self.first_index[e] for e, i in zip(episode_list, indices.reshape(-1).tolist(), strict=True)]
        return episode_list, frame_list

    def lookup(self, episodes: torch.Tensor, indices: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """(B,) episode_index and global `index` of sampled frames -> subtask (B,) long and goal
        image (B, 3, S, S) float in [0, 1]."""
        subtask, goal = [], []
        for episode, frame in zip(*self.frames_of(episodes, indices), strict=True):
            if episode not in self.subtasks:
                raise DatasetError(f"episode {episode} is not in {self.description}")
            subtask.append(int(self.subtasks[episode][frame]))
            goal.append(self._goal_frames[episode][int(self._goal_slot[episode][frame])])
        return torch.tensor(subtask, dtype=torch.long), torch.stack(goal).float().div_(255.0)

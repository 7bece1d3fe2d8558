"""The demos cut into subtask segments, for the MAML baseline's inner and outer steps.

MAML adapts on the segment of one demo and is scored on the same segment of another demo of
the same task; LeRobot's sampler hands the policy one frame, so, as MiLa does with whole demos,
the policy indexes the dataset's files when it is created: per episode its states, actions,
task and per-frame `subtask_index` (the segmentation the baselines may read), and its frames in
the shared memory-mapped cache (policies/frame_cache.py).
"""

from __future__ import annotations

import numpy as np
import torch

from lerobot_mila.policies.dataset_files import DatasetError, describe, episode_tasks, read_columns
from lerobot_mila.policies.frame_cache import cached_frames
from lerobot_mila.policies.segmented_demos import check_subtask_column, first_frame_indices, goal_frame_indices


class SegmentIndex:
    def __init__(self, meta, config, *, require_pairs: bool = True):
        self.description = describe(meta)
        key = config.dataset_subtask_key
        check_subtask_column(meta, config, "adapts on")
        columns = read_columns(meta, ["action", config.state_key, key])
        tasks = episode_tasks(meta)
        self.first_index = first_frame_indices(meta)
        self.states, self.actions, self.subtasks, self.tasks, self.spans, self.ends = {}, {}, {}, {}, {}, {}
        offset = 0
        for episode in sorted(columns):
            subtasks = columns[episode][key].reshape(-1).round().astype(np.int64)
            missing = sorted(set(range(config.n_subtasks)) - set(subtasks.tolist()))
            if missing or subtasks.max() >= config.n_subtasks or subtasks.min() < 0:
                raise DatasetError(
                    f"episode {episode} of {self.description}: its {key} takes the values {sorted(set(subtasks.tolist()))}; "
                    f"each of the {config.n_subtasks} subtasks needs frames (missing {missing}). Leave out failed "
                    "demos, or set --policy.n_subtasks"
                )
            self.states[episode] = torch.from_numpy(columns[episode][config.state_key])
            self.actions[episode] = torch.from_numpy(columns[episode]["action"])
            # Per frame, the hand's position where its subtask ends (the same moment as GCBC's goal image).
            self.ends[episode] = self.states[episode][goal_frame_indices(subtasks)][:, list(config.ee_position_indices)]
            self.subtasks[episode] = subtasks
            self.tasks[episode] = tasks.get(episode, "")
            self.spans[episode] = (offset, len(subtasks))
            offset += len(subtasks)
        self.episodes = sorted(self.spans)
        self.by_task: dict[str, list[int]] = {}
        for episode in self.episodes:
            self.by_task.setdefault(self.tasks[episode], []).append(episode)
        if require_pairs:
            single = {t: e[0] for t, e in self.by_task.items() if len(e) < 2}
            if single:
                listed = "; ".join(f"{t!r} (episode {e})" for t, e in single.items())
                raise DatasetError(
                    f"{self.description}: MAML adapts on one demo of a task and is scored on another, but these "
                    f"tasks have a single demo: {listed}. Record at least 2 demos per task"
                )
        self.frames = cached_frames(meta, self.spans, config.image_key, config.image_size, config.frame_cache_dir,
                                    config.type)

    def locate(self, episode: int, index: int) -> tuple[int, int]:
        """(episode, global frame index) -> (episode, its subtask at that frame)."""
        if episode not in self.spans:
            raise DatasetError(f"episode {episode} is not in {self.description}")
        return episode, int(self.subtasks[episode][index - self.first_index[episode]])

    def partner(self, episode: int, rng: np.random.Generator) -> int:
        """Another demo of the same task, uniformly."""
        others = [e for e in self.by_task[self.tasks[episode]] if e != episode]
        return int(others[rng.integers(len(others))])

    def segment(self, episode: int, subtask: int, frames: int | None = None,
                rng: np.random.Generator | None = None, with_first: bool = False) -> dict[str, torch.Tensor]:
        """Frames of `episode` in `subtask`: `frames` of them drawn without replacement (all if
        None or fewer; `with_first` keeps the subtask's first frame among them): image (K, 3, S, S)
        in [0, 1], state (K, D), action (K, 4), end (K, 3): the hand's position at the end of the
        subtask."""
        where = np.flatnonzero(self.subtasks[episode] == subtask)
        if frames is not None and len(where) > frames:
            if with_first:
                where = np.concatenate([where[:1], np.sort(rng.choice(where[1:], size=frames - 1, replace=False))])
            else:
                where = np.sort(rng.choice(where, size=frames, replace=False))
        offset, _ = self.spans[episode]
        image = torch.from_numpy(np.asarray(self.frames[offset + where])).float().div_(255.0)
        picked = torch.from_numpy(where)
        return {"image": image, "state": self.states[episode][picked], "action": self.actions[episode][picked],
                "end": self.ends[episode][picked].float()}

    def episodes_of_task(self, task: str) -> list[int]:
        return list(self.by_task.get(task, []))

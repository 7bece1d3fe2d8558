"""Whole episodes for an episode-level policy trained inside `lerobot-train`.

LeRobot's sampler hands the policy single frames; MiLa learns from whole demos and from pairs of
demos of one task. When the policy is created for training it gets the dataset's metadata, and
this module builds, once, from the dataset's own files:
- per episode its commanded trajectory (the action's xyz, what Eq. 6 compares against), its
  length, its task and the measured end-effector position at its first frame;
- where each skill runs in every episode, inferred from its trajectory by the repertoire
  (`segment`, once the repertoire is fitted);
- the top-camera frames of every episode, decoded once with LeRobot's decoder, resized to the
  policy's input size and kept as uint8 in a memory-mapped file (a training step then reads the
  3 or 4 frames it needs from memory instead of decoding video).
`forward` turns each sampled frame into its episode (`episode_index`), draws another episode of
the same task as the validation demo, and reads frames at the predicted subtask boundaries.

Never read: `subtask_index` or any other annotation; only action, state, task and frames.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass

import numpy as np
import torch
from tqdm import tqdm

from lerobot_mila.policies.dataset_files import DatasetError, check_feature, describe, episode_tasks, read_columns
from lerobot_mila.policies.frame_cache import cached_frames
from lerobot_mila.primitives import Segmenter

logger = logging.getLogger(__name__)


# The name MiLa's messages and tests have always used for the shared error.
MilaDataError = DatasetError


@dataclass
class Demo:
    """One episode as MiLa uses it (tensors on CPU)."""

    episode: int
    task: str
    trajectory: torch.Tensor  # (T, 3) commanded end-effector xyz
    start: torch.Tensor  # (3,) measured end-effector xyz at frame 0
    frames: np.ndarray  # (T, 3, S, S) uint8 (a view into the memory-mapped cache)
    segment_durations: torch.Tensor | None = None
    """(C,) seconds per skill where the repertoire explains the demo best (`segment`), or None."""

    def __len__(self) -> int:
        return self.trajectory.shape[0]

    def frame(self, index: int) -> torch.Tensor:
        """(1, 3, S, S) float in [0, 1]; index clamped to the episode."""
        index = min(max(int(index), 0), len(self) - 1)
        return torch.from_numpy(np.array(self.frames[index])).float().div_(255.0).unsqueeze(0)

    def goal_image(self) -> torch.Tensor:
        return self.frame(len(self) - 1)


class EpisodeIndex:
    """Every episode of a dataset, ready for Eq. 6 and for MAML pairing."""

    def __init__(self, meta, config, *, require_pairs: bool = True):
        self.description = describe(meta)
        self.config = config
        self.require_pairs = require_pairs
        check_feature(meta, config.image_key, "camera", "--policy.image_key")
        check_feature(meta, config.state_key, "robot state", "--policy.state_key")
        check_feature(meta, "action", "action", "the dataset's action feature")
        if int(meta.fps) != int(config.fps):
            raise MilaDataError(
                f"{self.description} is recorded at {meta.fps} fps but the policy's DMPs run at "
                f"--policy.fps={config.fps}: record at {config.fps} fps or set --policy.fps={meta.fps}"
            )
        columns = read_columns(meta, ["action", config.state_key])
        excluded = set(getattr(config, "exclude_episodes", []) or []) if require_pairs else set()
        columns = {e: c for e, c in columns.items() if e not in excluded}
        tasks = episode_tasks(meta)
        ee = list(config.ee_position_indices)
        n_skills = len(config.skill_names)
        minimum = n_skills * config.min_frames_per_subtask
        self.trajectories, self.starts, self.tasks, self.offsets, self.lengths = {}, {}, {}, {}, {}
        offset = 0
        for episode in sorted(columns):
            action, state = columns[episode]["action"], columns[episode][config.state_key]
            if len(action) < minimum:
                raise MilaDataError(
                    f"episode {episode} of {self.description} has {len(action)} frames, too short for "
                    f"{n_skills} subtasks of at least {config.min_frames_per_subtask} frames each "
                    f"({minimum}): leave it out with --policy.exclude_episodes=[{episode}] or re-record it"
                )
            self.trajectories[episode] = torch.from_numpy(action[:, :3].copy())
            self.starts[episode] = torch.from_numpy(state[0, ee].copy())
            self.tasks[episode] = tasks.get(episode, "")
            self.offsets[episode], self.lengths[episode] = offset, len(action)
            offset += len(action)
        self.episodes = sorted(self.trajectories)
        self.by_task: dict[str, list[int]] = {}
        for episode in self.episodes:
            self.by_task.setdefault(self.tasks[episode], []).append(episode)
        if require_pairs:
            single = {t: e for t, e in self.by_task.items() if len(e) < 2}
            if single:
                listed = "; ".join(f"{t!r} (episode {e[0]})" for t, e in single.items())
                raise MilaDataError(
                    f"{self.description}: MAML pairs two different demos of the same task, but these tasks "
                    f"have a single demo: {listed}. Record at least 2 demos per task, or leave those "
                    f"episodes out with --policy.exclude_episodes={sorted(e[0] for e in single.values())}"
                )
        spans = {e: (self.offsets[e], self.lengths[e]) for e in self.episodes}
        self.frames = cached_frames(meta, spans, config.image_key, config.image_size, config.frame_cache_dir, "MiLa")
        self.segment_durations: dict[int, torch.Tensor] = {}
        self.unexplained: dict[int, float] = {}
        """Training episodes left out by `segment` (episode -> segmentation cost)."""

    def segment(self, repertoire, config) -> None:
        """Infer, once, where each skill runs in every episode (primitives.Segmenter): the
        durations that the high-level policy's predictions are fitted to (meta_learning.segment_duration_loss).
        A training index then leaves out the demos the repertoire cannot explain
        (--policy.max_segmentation_cost_ratio)."""
        segmenter = Segmenter(repertoire, duration_factor=config.max_duration_factor,
                              identity_covariance=config.identity_covariance, log_det=config.covariance_log_det,
                              max_frames=max(self.lengths.values()))
        costs: dict[int, float] = {}
        for episode in tqdm(self.episodes, desc="MiLa: segmenting the demos by the repertoire", unit="episode",
                            leave=False):
            try:
                found = segmenter(self.trajectories[episode].double().numpy())
            except ValueError as err:
                raise MilaDataError(
                    f"episode {episode} of {self.description}: {err}. Leave it out with "
                    f"--policy.exclude_episodes=[{episode}] or re-record it"
                ) from None
            self.segment_durations[episode] = torch.from_numpy(found.durations(repertoire.dt)).float()
            costs[episode] = found.cost
        if self.require_pairs and config.max_segmentation_cost_ratio > 0:
            self._leave_out_unexplained(costs, config.max_segmentation_cost_ratio)

    def _leave_out_unexplained(self, costs: dict[int, float], ratio: float) -> None:
        median = float(np.median(list(costs.values())))
        if not median > 0:
            logger.warning("MiLa: the median segmentation cost of %s is %.3g, so no demo is left out as "
                           "unexplained (--policy.max_segmentation_cost_ratio needs positive costs)",
                           self.description, median)
            return
        limit = ratio * median
        dropped: list[int] = []
        for task, episodes in self.by_task.items():
            # Costliest first, and never below the 2 demos a MAML pair needs.
            for episode in sorted(episodes, key=costs.__getitem__, reverse=True)[: max(0, len(episodes) - 2)]:
                if costs[episode] <= limit:
                    break
                dropped.append(episode)
            self.by_task[task] = [e for e in episodes if e not in dropped]
        for episode in dropped:
            self.unexplained[episode] = costs[episode]
            for table in (self.trajectories, self.starts, self.tasks, self.segment_durations):
                table.pop(episode, None)
        self.episodes = sorted(self.trajectories)
        if dropped:
            logger.info("MiLa: left out %d of %d demos of %s that the repertoire cannot explain (segmentation "
                        "cost above %.0f, %g x the median %.0f): episodes %s", len(dropped), len(costs),
                        self.description, limit, ratio, median, sorted(dropped))

    # ------------------------------------------------------------------ access

    def stand_in(self, episode: int, rng: np.random.Generator) -> int:
        """`episode` if it is indexed, else a random indexed one (a frame of an excluded episode)."""
        return episode if episode in self.trajectories else int(self.episodes[rng.integers(len(self.episodes))])

    def demo(self, episode: int) -> Demo:
        if episode not in self.trajectories:
            raise MilaDataError(f"episode {episode} is not in {self.description} (it has {self.episodes[:10]}...)")
        offset, length = self.offsets[episode], self.lengths[episode]
        return Demo(episode=episode, task=self.tasks[episode], trajectory=self.trajectories[episode],
                    start=self.starts[episode], frames=self.frames[offset : offset + length],
                    segment_durations=self.segment_durations.get(episode))

    def validation_partner(self, episode: int, rng: np.random.Generator) -> int:
        """Another episode of the same task, uniformly."""
        others = [e for e in self.by_task[self.tasks[episode]] if e != episode]
        if not others:
            raise MilaDataError(
                f"episode {episode} of {self.description} is the only demo of task {self.tasks[episode]!r}: "
                "MAML needs a second demo of the same task"
            )
        return int(others[rng.integers(len(others))])

    def episodes_of_task(self, task: str) -> list[int]:
        return list(self.by_task.get(task, []))

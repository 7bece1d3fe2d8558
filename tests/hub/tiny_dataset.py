"""A tiny LeRobot dataset with the benchmark's feature layout, for hub tests.

Stand-in for the real collector until it exists: same features, deterministic content, a few
short episodes. Frames are smooth images with a bright square whose place depends on the
episode and the step, so that decoded video frames can be matched to the frames that were written.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from lerobot.datasets.lerobot_dataset import LeRobotDataset

FPS = 10
IMAGE_SHAPE = (64, 64, 3)
TASK = "put the object in the basket and push the basket onto the red marker"
FEATURES = {
    "observation.images.top": {"dtype": "video", "shape": IMAGE_SHAPE, "names": ["height", "width", "channels"]},
    "observation.state": {"dtype": "float32", "shape": (11,), "names": None},
    "action": {"dtype": "float32", "shape": (4,), "names": None},
    "subtask_index": {"dtype": "int64", "shape": (1,), "names": None},
}


def tiny_frames(episode_lengths: tuple[int, ...], seed: int) -> list[list[dict]]:
    """Per episode, per step: the values written to the dataset (without the task)."""
    rng = np.random.default_rng(seed)
    height, width, _ = IMAGE_SHAPE
    ys, xs = np.mgrid[0:height, 0:width]
    background = np.stack([xs * 2, ys * 2, np.full_like(xs, 60 + 40 * (seed % 3))], axis=-1).astype(np.uint8)
    episodes = []
    for episode, length in enumerate(episode_lengths):
        frames = []
        for step in range(length):
            image = background.copy()
            top, left = 4 + (3 * step) % 44, 4 + (11 * episode + 5 * step) % 44
            image[top : top + 14, left : left + 14] = (250, 250, 250)
            frames.append(
                {
                    "observation.images.top": image,
                    "observation.state": rng.standard_normal(11).astype(np.float32),
                    "action": rng.uniform(-1, 1, 4).astype(np.float32),
                    "subtask_index": np.array([min(2, 3 * step // length)], dtype=np.int64),
                }
            )
        episodes.append(frames)
    return episodes


def make_tiny_dataset(
    root: Path, repo_id: str, episode_lengths: tuple[int, ...] = (12, 15, 10), seed: int = 0
) -> tuple[LeRobotDataset, list[list[dict]]]:
    """Record and finalize the dataset at `root` (which must not exist yet); return it and its frames."""
    episodes = tiny_frames(episode_lengths, seed)
    dataset = LeRobotDataset.create(repo_id, fps=FPS, features=FEATURES, root=root, use_videos=True)
    for frames in episodes:
        for frame in frames:
            dataset.add_frame({**frame, "task": TASK})
        dataset.save_episode()
    dataset.finalize()
    return dataset, episodes

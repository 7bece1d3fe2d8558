"""Reading a LeRobotDataset's own files for the policies that need more than LeRobot's sampler
hands them: whole episodes (MiLa), a frame of the same episode at another time (GCBC's goal
images) or frames of another episode (MAML's inner step).

Columns come from the parquet files, frames from the videos through LeRobot's decoder, resized
with the same resampling the policies apply to the env's frames.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd
import torch

from lerobot_mila.policies.encoder import resize_images


class DatasetError(ValueError):
    """A dataset a policy cannot learn from; the message names the dataset, episode or key and the fix."""


def describe(meta) -> str:
    return f"dataset {meta.repo_id!r} (root {meta.root})"


def open_dataset_meta(repo_id: str, root: str | None, *, what: str, flag: str, download_videos: bool):
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    try:
        return LeRobotDataset(repo_id, root=root, download_videos=download_videos).meta
    except Exception as err:  # LeRobot raises several kinds; the user needs to know which dataset
        where = f"root {root}" if root else "the hub (HF_ENDPOINT)"
        raise DatasetError(
            f"could not open the {what} {repo_id!r} from {where}: {type(err).__name__}: {err}. "
            f"Check {flag} (and its _root), or pull the dataset first"
        ) from err


def read_columns(meta, columns: list[str]) -> dict[int, dict[str, np.ndarray]]:
    """Per episode index, the requested columns of its frames in frame order, read from the
    dataset's parquet files."""
    files = sorted(Path(meta.root, "data").glob("**/*.parquet"))
    if not files:
        raise DatasetError(f"{describe(meta)} has no data files under {Path(meta.root, 'data')}: pull or record it first")
    table = pd.concat([pd.read_parquet(f, columns=["episode_index", "frame_index", *columns]) for f in files])
    table = table.sort_values(["episode_index", "frame_index"])
    episodes = {}
    for episode, rows in table.groupby("episode_index", sort=True):
        episodes[int(episode)] = {c: np.stack(rows[c].to_numpy()).astype(np.float32) for c in columns}
    return episodes


def episode_tasks(meta) -> dict[int, str]:
    tasks = {}
    for row in meta.episodes:
        names = list(row["tasks"])
        tasks[int(row["episode_index"])] = names[0] if names else ""
    return tasks


def check_feature(meta, key: str, what: str, flag: str) -> None:
    if key not in meta.features:
        present = [k for k in meta.features if k.startswith("observation.")]
        raise DatasetError(
            f"{describe(meta)} has no {what} {key!r} (it has {present}): record it, or point "
            f"{flag} at the key that holds it"
        )


def decode_frames(meta, episode: int, key: str, frame_indices, size: int) -> np.ndarray:
    """(N, 3, size, size) uint8: the frames `frame_indices` of `episode`'s video `key`."""
    from lerobot.datasets.video_utils import decode_video_frames

    row = meta.episodes[int(episode)]
    if int(row["episode_index"]) != int(episode):  # LeRobot keeps episodes in index order
        row = next(r for r in meta.episodes if int(r["episode_index"]) == int(episode))
    video = Path(meta.root) / meta.get_video_file_path(episode, key)
    start = float(row[f"videos/{key}/from_timestamp"])
    stamps = [start + int(i) / meta.fps for i in frame_indices]
    decoded = decode_video_frames(video, stamps, tolerance_s=1e-4, return_uint8=True)  # (N, 3, H, W)
    resized = resize_images(decoded.float() / 255.0, size)
    return (resized * 255.0).round().clamp(0, 255).to(torch.uint8).numpy()

"""A picture of one episode of a collected LeRobotDataset: ``lerobot-mila-collect picture ROOT``.

Reads the episode with LeRobot itself (its metadata, its parquet rows and its video decoding)
and draws it with :func:`lerobot_mila.data.visualize.episode_picture`: frames at the changes of
``subtask_index`` and the end-effector path (``observation.state[8:11]``) coloured by it.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from lerobot_mila.data.visualize import episode_picture

IMAGE_KEY = "observation.images.top"
EE_SLICE = slice(8, 11)  # ee_x, ee_y, ee_z in observation.state (lerobot_mila.envs.AGENT_POS_NAMES)


@dataclass
class DatasetEpisode:
    index: int
    task: str
    fps: float
    frames: np.ndarray  # (T, H, W, 3) uint8, decoded from the dataset's video
    states: np.ndarray  # (T, 11)
    actions: np.ndarray  # (T, 4)
    subtask_index: np.ndarray | None  # (T,), None if the dataset has no such feature

    @property
    def ee_path(self) -> np.ndarray:
        return self.states[:, EE_SLICE]


def _sidecar(root: Path) -> dict | None:
    from lerobot_mila.data.collect import read_sidecar

    return read_sidecar(root)


def load_dataset_episode(root: str | Path, episode_index: int = 0, repo_id: str | None = None) -> DatasetEpisode:
    """One episode of the dataset at `root` (local files only), frames decoded by LeRobot."""
    from lerobot.datasets.dataset_metadata import LeRobotDatasetMetadata
    from lerobot.datasets.lerobot_dataset import LeRobotDataset
    from lerobot.datasets.video_utils import decode_video_frames
    from lerobot.utils.import_utils import get_safe_default_video_backend

    root = Path(root)
    if not (root / "meta" / "info.json").is_file():
        raise FileNotFoundError(f"no LeRobot dataset at {root} (meta/info.json is missing): give the dataset's folder")
    sidecar = _sidecar(root) or {}
    repo_id = repo_id or sidecar.get("repo_id") or "local/dataset"
    total = LeRobotDatasetMetadata(repo_id, root=root).total_episodes
    if not 0 <= episode_index < total:
        raise IndexError(f"episode {episode_index} does not exist: the dataset at {root} has episodes 0..{total - 1}")
    dataset = LeRobotDataset(repo_id, root=root, episodes=[int(episode_index)])
    if IMAGE_KEY not in dataset.meta.video_keys:
        raise ValueError(f"the dataset at {root} has no video feature {IMAGE_KEY!r}")
    rows = dataset.hf_dataset.with_format("numpy")
    names = rows.column_names
    episode = dataset.meta.episodes[int(episode_index)]
    length = int(episode["length"])
    start = float(episode[f"videos/{IMAGE_KEY}/from_timestamp"])
    timestamps = [start + float(t) for t in np.asarray(rows["timestamp"])]
    video = root / dataset.meta.get_video_file_path(int(episode_index), IMAGE_KEY)
    frames = decode_video_frames(
        video, timestamps, dataset.tolerance_s, get_safe_default_video_backend(), return_uint8=True
    )
    frames = frames.permute(0, 2, 3, 1).numpy()
    task_index = int(np.asarray(rows["task_index"])[0])
    task = str(dataset.meta.tasks.index[task_index])
    if len(frames) != length:
        raise ValueError(f"episode {episode_index}: {len(frames)} decoded frames for {length} rows")
    return DatasetEpisode(
        index=int(episode_index),
        task=task,
        fps=float(dataset.fps),
        frames=frames,
        states=np.asarray(rows["observation.state"]),
        actions=np.asarray(rows["action"]),
        subtask_index=np.asarray(rows["subtask_index"]).reshape(-1) if "subtask_index" in names else None,
    )


def dataset_episode_picture(
    root: str | Path, episode_index: int = 0, path: str | Path | None = None, repo_id: str | None = None
) -> Path:
    """Write a PNG of one episode (default ``<dataset folder name>_episode_<k>.png`` in the current
    directory, not inside the dataset, which would then be pushed with it) and return its path."""
    root = Path(root)
    ep = load_dataset_episode(root, episode_index, repo_id)
    stages = ep.subtask_index if ep.subtask_index is not None else np.zeros(len(ep.frames), dtype=np.int64)
    seed = ""
    sidecar = _sidecar(root)
    if sidecar is not None and episode_index < len(sidecar.get("episodes", [])):
        seed = f", seed {sidecar['episodes'][episode_index]['seed']}"
    title = f"episode {ep.index}{seed}: {ep.task}"
    path = Path(path) if path is not None else Path(f"{root.resolve().name}_episode_{ep.index}.png")
    return episode_picture(frames=ep.frames, ee_path=ep.ee_path, stages=stages, path=path, title=title, fps=ep.fps)

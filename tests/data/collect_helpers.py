"""Helpers shared by the collection tests: small object sets and reading datasets back."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import yaml
from lerobot.datasets.lerobot_dataset import LeRobotDataset

import lerobot_mila.envs

TRAIN_YAML = Path(lerobot_mila.envs.__file__).parent / "objects" / "train.yaml"
TWO_OBJECTS = ("yellow cylinder", "pink cylinder")
COLUMNS = (
    "action", "observation.state", "subtask_index", "episode_index", "frame_index", "timestamp", "index", "task_index",
)


def write_object_set(path: Path, names: tuple[str, ...]) -> Path:
    """A YAML object set with these entries of the built-in training set, in this order."""
    entries = {e["name"]: e for e in yaml.safe_load(TRAIN_YAML.read_text())}
    path.write_text(yaml.safe_dump([entries[n] for n in names]))
    return path


def load(root: Path) -> LeRobotDataset:
    return LeRobotDataset("test/collected", root=root)


def columns(root: Path) -> dict[str, np.ndarray]:
    rows = load(root).hf_dataset.with_format("numpy")
    return {key: np.asarray(rows[key]) for key in COLUMNS}


def episode_tasks(root: Path) -> list[str]:
    """The task of every episode, in episode order, from LeRobot's own metadata."""
    meta = load(root).meta
    return [list(meta.episodes[i]["tasks"])[0] for i in range(meta.total_episodes)]


def assert_same_dataset(root_a: Path, root_b: Path, frames: bool = True) -> None:
    """Same rows (states, actions, subtasks, indices), same tasks, and the same decoded frames."""
    a, b = columns(root_a), columns(root_b)
    for key in COLUMNS:
        np.testing.assert_array_equal(a[key], b[key], err_msg=f"{key} differs between {root_a} and {root_b}")
    assert episode_tasks(root_a) == episode_tasks(root_b)
    if frames:
        da, db = load(root_a), load(root_b)
        picks = sorted({0, len(da) // 2, len(da) - 1})
        for i in picks:
            fa, fb = da[i]["observation.images.top"], db[i]["observation.images.top"]
            assert fa.shape == fb.shape and float((fa - fb).abs().max()) == 0.0, f"frame {i} differs"

"""The env's episode log (``--env.episode_log=<file.jsonl>``): one JSON line per finished episode
with what lerobot-eval's eval_info.json does not keep, so a recipe reads it from the evaluation
itself instead of replaying the episodes:

- ``seed`` (the reset's, None for an unseeded reset), ``object``, ``steps``;
- ``success``, ``misplaced``, ``final_stage`` and ``furthest_stage`` (envs/task.py's stages:
  reaching ``1`` means the object was grasped and lifted, ``2`` that it landed in the basket);
- ``mean_squared_jerk``: the mean of |d³p/dt³|² (m²/s⁶) along the measured end-effector path at
  the control rate, the smoothness measure of the MiLa paper.

A line is written when the next episode starts or the env closes; a reset without a step in
between writes nothing.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np


def mean_squared_jerk(path: np.ndarray, dt: float) -> float:
    """(T, 3) positions sampled every dt -> mean squared norm of the third finite difference / dt³."""
    if len(path) < 4:
        return float("nan")
    jerk = np.diff(np.asarray(path, dtype=np.float64), n=3, axis=0) / dt**3
    return float(np.mean(np.sum(jerk**2, axis=1)))


class EpisodeLog:
    def __init__(self, path: str | Path, dt: float):
        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self.dt = dt
        self._episode: dict | None = None
        self._path: list[np.ndarray] = []

    def begin(self, seed: int | None, object_name: str, ee_pos: np.ndarray) -> None:
        self.end()
        self._episode = {"seed": seed, "object": object_name, "steps": 0, "furthest_stage": 0}
        self._path = [np.asarray(ee_pos, dtype=np.float64).copy()]

    def step(self, ee_pos: np.ndarray, info: dict) -> None:
        if self._episode is None:
            return
        self._path.append(np.asarray(ee_pos, dtype=np.float64).copy())
        episode = self._episode
        episode["steps"] += 1
        episode["furthest_stage"] = max(episode["furthest_stage"], int(info["stage"]))
        episode.update(success=bool(info["is_success"]), misplaced=bool(info["misplaced"]),
                       final_stage=int(info["stage"]), failure_reason=info.get("failure_reason", ""))

    def end(self) -> None:
        """Write the episode in progress, if it has steps."""
        episode, self._episode = self._episode, None
        if episode is None or episode["steps"] == 0:
            return
        episode["mean_squared_jerk"] = mean_squared_jerk(np.stack(self._path), self.dt)
        with self.path.open("a") as f:
            f.write(json.dumps(episode) + "\n")


def read_episode_log(path: str | Path) -> list[dict]:
    path = Path(path)
    if not path.is_file():
        return []
    return [json.loads(line) for line in path.read_text().splitlines() if line.strip()]

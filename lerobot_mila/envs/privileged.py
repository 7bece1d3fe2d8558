"""The env's privileged option (``--env.privileged=true``): what the paper gave its baselines at
evaluation, and what MiLa never asks for.

Two more observation keys (LeRobot passes them on as ``observation.subtask_index`` and
``observation.goal_images``):
- ``subtask_index`` (1,) int64: the active subtask, the env's stage capped at 2 (0 reach/grasp,
  1 place, 2 push), the definition the collector writes into the datasets' ``subtask_index``.
- ``goal_images`` (3, H, W, 3) uint8: per subtask, the top camera at the moment that subtask is
  done when the scripted demonstrator solves this very episode. At every reset the demonstrator
  runs from the same initial state on a twin of the env (the clean variant: the goal shows the
  scene, not the forearm), and the frame after the step that ends subtask c is goal c, the way a
  person would photograph each goal before the trial. Subtasks the demonstrator did not end get
  its last frame.
"""

from __future__ import annotations

import numpy as np
from gymnasium import spaces

N_SUBTASKS = 3


def active_subtask(stage: int) -> int:
    return min(int(stage), N_SUBTASKS - 1)


class SubtaskGoals:
    """The privileged observation of one env: its twin, and the goal images of the current episode."""

    def __init__(self, image_height: int, image_width: int):
        self.image_shape = (image_height, image_width, 3)
        self.goal_images = np.zeros((N_SUBTASKS, *self.image_shape), dtype=np.uint8)
        self._twin = None

    @property
    def observation_space(self) -> dict[str, spaces.Space]:
        return {
            "subtask_index": spaces.Box(0, N_SUBTASKS - 1, (1,), dtype=np.int64),
            "goal_images": spaces.Box(0, 255, (N_SUBTASKS, *self.image_shape), dtype=np.uint8),
        }

    def observation(self, stage: int) -> dict[str, np.ndarray]:
        return {"subtask_index": np.array([active_subtask(stage)], dtype=np.int64), "goal_images": self.goal_images}

    def demonstrate(self, env) -> np.ndarray:
        """Run the demonstrator on the twin from `env`'s initial state; keep each subtask's end frame."""
        # Imported here: the demonstrator reads the scene's constants from this package.
        from lerobot_mila.data.demonstrator import ScriptedDemonstrator

        twin = self._twin_of(env)
        twin.reset(options={"object": env.object.name, "episode_seed": env.episode_seed})
        demonstrator = ScriptedDemonstrator(seed=env.episode_seed)
        demonstrator.reset(twin.privileged_state())
        goals: list[np.ndarray | None] = [None] * N_SUBTASKS
        for _ in range(twin.episode_length):
            _, _, terminated, _, info = twin.step(demonstrator.act(twin.privileged_state()))
            for c in range(N_SUBTASKS):
                if goals[c] is None and info["stage"] > c:
                    goals[c] = twin.render()
            if terminated:
                break
        last = twin.render()
        self.goal_images = np.stack([last if g is None else g for g in goals])
        return self.goal_images

    def _twin_of(self, env):
        if self._twin is None:
            self._twin = type(env)(task="clean", object_set=env.object_set, image_height=self.image_shape[0],
                                   image_width=self.image_shape[1], episode_length=env.episode_length)
            self._twin.render_each_step = False
        return self._twin

    def close(self) -> None:
        if self._twin is not None:
            self._twin.close()

"""A stand-in for the expert in collection tests that exercise the writer, not the simulator.

`synthetic_episode` has the signature of lerobot_mila.data.collect.run_attempt and returns a short
deterministic episode for the task's seed (no MuJoCo), so interruption and resume tests stay
fast. It is module-level so that spawned workers can import it.
"""

from __future__ import annotations

import numpy as np

from lerobot_mila.data.collect import AttemptResult, AttemptTask


def synthetic_task(object_name: str) -> str:
    return f"pick up the {object_name}, place it in the basket, push the basket onto the red marker"


def synthetic_episode(task: AttemptTask) -> AttemptResult:
    if task.fault == "raise":
        raise RuntimeError(f"injected fault: the episode with seed {task.seed} raised")
    if task.fault == "fail":
        return AttemptResult(task.index, task.seed, task.object_name, "", False, "injected failure")
    rng = np.random.default_rng(task.seed)
    length = 6 + task.seed % 4
    h, w = task.image_height, task.image_width
    ys, xs = np.mgrid[0:h, 0:w]
    frames = []
    for step in range(length):
        image = np.stack([xs * 4 % 256, ys * 4 % 256, np.full_like(xs, 40 * (task.seed % 5))], -1).astype(np.uint8)
        top, left = (3 * step) % (h - 8), (5 * task.seed + 2 * step) % (w - 8)
        image[top : top + 8, left : left + 8] = 250
        frames.append(image)
    stages = np.minimum(np.arange(length) * 3 // length, 2).astype(np.int64)
    return AttemptResult(
        index=task.index,
        seed=task.seed,
        object_name=task.object_name,
        task=synthetic_task(task.object_name),
        success=True,
        frames=np.stack(frames),
        states=rng.standard_normal((length, 11)).astype(np.float32),
        actions=rng.uniform(-1, 1, (length, 4)).astype(np.float32),
        stages=stages,
        primitives=stages.copy(),
        timings={"episode": 0.0},
    )

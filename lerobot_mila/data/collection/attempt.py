"""One attempt: the scripted demonstrator runs one episode for one seed and object.

:class:`AttemptTask` goes to a worker (a spawned process, or the main process with one worker),
:func:`run_attempt` runs it in an env kept per process and configuration, with clocks on step,
reset and rendering, and returns an :class:`AttemptResult` of arrays. Everything a worker is sent
(:func:`run_attempt`, :func:`_worker_init`) is defined at module level so that spawned workers can
import it.
"""

from __future__ import annotations

import os
import signal
import time
from dataclasses import dataclass, field

import numpy as np

@dataclass(frozen=True)
class AttemptTask:
    index: int
    seed: int
    object_name: str
    variant: str
    object_set: str
    image_height: int
    image_width: int
    max_episode_steps: int
    fault: str | None = None


@dataclass
class AttemptResult:
    """One expert episode, without its final observation: frames, states and stages are the
    observation before each action, so all arrays have one entry per action."""

    index: int
    seed: int
    object_name: str
    task: str
    success: bool
    failure_reason: str = ""
    misplaced: bool = False
    frames: np.ndarray | None = None  # (T, H, W, 3) uint8
    states: np.ndarray | None = None  # (T, 11) float32
    actions: np.ndarray | None = None  # (T, 4) float32
    stages: np.ndarray | None = None  # (T,) int64, the env's stage
    primitives: np.ndarray | None = None  # (T,) int64, the demonstrator's motion primitive (demonstrator.Primitive)
    timings: dict[str, float] = field(default_factory=dict)

    def __len__(self) -> int:
        return 0 if self.actions is None else len(self.actions)


_WORKER_ENVS: dict = {}


def _worker_init() -> None:
    # The terminal's Ctrl-C reaches the whole process group: the main process decides what stops.
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    # Mesa's software renderer starts one thread per core in every worker: with one worker per
    # core they only compete (read when the worker creates its GL context, after this).
    os.environ.setdefault("LP_NUM_THREADS", "1")


def _timed(method, clock: dict, key: str):
    def wrapper(*args, **kwargs):
        start = time.perf_counter()
        try:
            return method(*args, **kwargs)
        finally:
            clock[key] += time.perf_counter() - start

    return wrapper


def _instrumented_env(task: AttemptTask):
    """One env per process and configuration, with clocks on step, reset and rendering."""
    from lerobot_mila.envs import MilaPandaEnv

    key = (task.variant, task.object_set, task.image_height, task.image_width, task.max_episode_steps)
    if key not in _WORKER_ENVS:
        start = time.perf_counter()
        env = MilaPandaEnv(
            task=task.variant,
            object_set=task.object_set,
            image_height=task.image_height,
            image_width=task.image_width,
            episode_length=task.max_episode_steps,
        )
        clock = {"step": 0.0, "reset": 0.0, "render": 0.0, "env_build": time.perf_counter() - start}
        # Timing only: the env calls these through the instance, so the clocks see every call.
        env._render_top = _timed(env._render_top, clock, "render")
        env.step = _timed(env.step, clock, "step")
        env.reset = _timed(env.reset, clock, "reset")
        _WORKER_ENVS[key] = (env, clock)
    return _WORKER_ENVS[key]


def run_attempt(task: AttemptTask) -> AttemptResult:
    """Run the scripted demonstrator for one seed and object; the default episode runner."""
    from lerobot_mila.data.rollout import run_expert_episode

    if task.fault == "raise":
        raise RuntimeError(f"injected fault: the episode with seed {task.seed} raised")
    if task.fault == "exit":
        os._exit(70)  # a worker process dying (segfault, OOM kill)
    if task.fault == "fail":
        return AttemptResult(task.index, task.seed, task.object_name, "", False, "injected failure")
    env, clock = _instrumented_env(task)
    before = dict(clock)
    start, cpu_start = time.perf_counter(), time.process_time()
    record = run_expert_episode(env, seed=task.seed, options={"object": task.object_name})
    elapsed, cpu = time.perf_counter() - start, time.process_time() - cpu_start
    spent = {k: clock[k] - before[k] for k in ("step", "reset", "render")}
    timings = {
        "episode": elapsed,
        "episode_cpu": cpu,  # below `episode` when the machine is busy with other work
        "render": spent["render"],
        "simulate": spent["step"] + spent["reset"] - spent["render"],
        "demonstrator": elapsed - spent["step"] - spent["reset"],
        "env_build": clock.pop("env_build", 0.0),
    }
    n = len(record)
    return AttemptResult(
        index=task.index,
        seed=task.seed,
        object_name=record.object_name,
        task=record.task,
        success=record.success,
        failure_reason=record.failure_reason or ("" if record.success else f"not solved within {n} steps"),
        misplaced=record.misplaced,
        frames=np.stack(record.frames[:n]),
        states=np.stack(record.states[:n]).astype(np.float32),
        actions=np.stack(record.actions).astype(np.float32),
        stages=np.asarray(record.stages[:n], dtype=np.int64),
        primitives=np.asarray(record.primitives, dtype=np.int64),
        timings=timings,
    )

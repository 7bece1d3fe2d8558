"""Collect scripted demonstrations into LeRobotDatasets (format v3.0): ``lerobot-mila-collect``.

Three kinds of dataset, one command each (``lerobot-mila-collect {meta,one-shot,skills}``):

- ``meta``: unsegmented long-horizon demonstrations on the training objects, N per object
  (the meta-training set).
- ``one-shot``: one demonstration per held-out object (the demonstrations MiLa adapts to at
  evaluation).
- ``skills``: per skill (reach, place, push) one demonstration for its DMP and 5 more for its
  variability; each episode is one skill alone, cut from a clean expert episode whose skills ran
  once each, with the task "skill: reach" etc.

Every frame holds ``observation.images.top`` (video), ``observation.state`` (the env's
``agent_pos``), ``action`` and the episode's task, plus ``subtask_index``: the privileged stage of
the task read from the simulator. Only baselines that need segmented demonstrations may read
``subtask_index``; MiLa must never read it (the dataset card says so).

Determinism: attempt j of a collection runs with env and demonstrator seed ``seed + j`` on object
``j % n_objects``. Failed demonstrations are dropped and their object is tried again with its next
seed (``j + n_objects``, for the skills set ``j + 1``), and attempts are written in seed order, so
the same command gives the same dataset whatever the number of workers.

Writing: workers (spawned processes) run episodes and return arrays; the main process alone
writes, with LeRobot's ``add_frame``/``save_episode``. LeRobot keeps a parquet writer open until
``finalize()`` (a file without its footer does not load), so the collector finalizes whenever it
stops: at the end, on Ctrl-C, on SIGTERM and when a worker fails. Every ``checkpoint_every``
episodes it also finalizes and reopens the dataset (``LeRobotDataset.resume``, as
``lerobot-record --resume`` does) and keeps a copy of the metadata LeRobot rewrites, so that even a
hard kill (power loss, OOM) loses at most the episodes since the last checkpoint: ``--resume``
rolls back to it. The collection parameters, the seed of every episode and the attempts are kept
in ``meta/mila_collection.json``, rewritten atomically after every written attempt.
"""

from __future__ import annotations

import argparse
import contextlib
import heapq
import json
import multiprocessing
import os
import shutil
import signal
import sys
import threading
import time
from collections.abc import Callable, Mapping
from concurrent.futures import FIRST_COMPLETED, Future, ProcessPoolExecutor, wait
from concurrent.futures.process import BrokenProcessPool
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np
from tqdm import tqdm

from lerobot_mila.envs import AGENT_POS_NAMES, VARIANTS
from lerobot_mila.envs.objects import ObjectSetError, load_object_set
from lerobot_mila.envs.panda_env import CONTROL_HZ, MAX_IMAGE_SIZE, MIN_IMAGE_SIZE
from lerobot_mila.primitives import DEFAULT_SKILL_SPECS

KINDS = ("meta", "one-shot", "skills")
SKILL_NAMES = tuple(spec.name for spec in DEFAULT_SKILL_SPECS)  # reach, place, push
SKILL_TASKS = tuple(f"skill: {name}" for name in SKILL_NAMES)
FPS = CONTROL_HZ
IMAGE_KEY = "observation.images.top"
ACTION_NAMES = ["x", "y", "z", "gripper"]
MAX_EPISODE_STEPS = 300  # the env's default time limit
SIDECAR = Path("meta") / "mila_collection.json"
CHECKPOINT_DIR = Path("meta") / "mila_checkpoint"  # copies of CHECKPOINTED_META at the last checkpoint
CHECKPOINTED_META = ("info.json", "stats.json", "tasks.parquet")  # what LeRobot rewrites in place
SIDECAR_FORMAT = 1
ROBOT_TYPE = "franka_panda"
FAULTS = ("raise", "exit", "fail", "sigint", "kill-main")  # test hooks, see collect(_faults=...)
KILLED_EXIT_CODE = 137


@dataclass(frozen=True)
class KindDefaults:
    object_set: str
    episodes: int
    repo_id: str
    what: str


KIND_DEFAULTS = {
    "meta": KindDefaults("train", 10, "local/mila_panda_meta", "unsegmented long-horizon demonstrations, N per object"),
    "one-shot": KindDefaults("test", 1, "local/mila_panda_one_shot", "one demonstration per held-out object"),
    "skills": KindDefaults("train", 6, "local/mila_panda_skills", "per skill, one episode of that skill alone"),
}

SUBTASK_NOTE = (
    "`subtask_index` is the privileged stage of the task at each frame, read from the simulator "
    "(0 reach and grasp, 1 place in the basket, 2 push the basket onto the marker). It exists for the "
    "baselines that need segmented demonstrations (MAML, GCBC). **MiLa must never read it**: MiLa learns "
    "from unsegmented demonstrations (video and robot trajectory only)."
)


def dataset_features(image_height: int, image_width: int) -> dict:
    """The features of every collected dataset (the layout the policies rely on)."""
    return {
        IMAGE_KEY: {
            "dtype": "video",
            "shape": (image_height, image_width, 3),
            "names": ["height", "width", "channels"],
        },
        "observation.state": {"dtype": "float32", "shape": (len(AGENT_POS_NAMES),), "names": list(AGENT_POS_NAMES)},
        "action": {"dtype": "float32", "shape": (len(ACTION_NAMES),), "names": list(ACTION_NAMES)},
        "subtask_index": {"dtype": "int64", "shape": (1,), "names": None},
    }


class CollectionError(RuntimeError):
    """A collection stopped because an episode failed to run; complete episodes are kept."""

    def __init__(self, message: str, summary: CollectionSummary | None = None):
        super().__init__(message)
        self.summary = summary


class CollectionInterrupted(KeyboardInterrupt):
    """Ctrl-C or SIGTERM stopped the collection; the dataset holds every complete episode."""

    def __init__(self, message: str, summary: CollectionSummary | None = None):
        super().__init__(message)
        self.summary = summary


# ---- inputs ---------------------------------------------------------------------------------


@dataclass(frozen=True)
class CollectionSpec:
    """What a collection is; two runs with equal specs write the same dataset."""

    kind: str
    object_set: str  # as given: a built-in name or the absolute path of a file
    objects: tuple[str, ...]
    variant: str
    image_height: int
    image_width: int
    seed: int
    episodes: int  # per object (meta, one-shot) or per skill (skills)
    max_episode_steps: int = MAX_EPISODE_STEPS

    @property
    def n_groups(self) -> int:
        """Attempts form groups that each need `episodes` successes: one per object, or one for skills."""
        return 1 if self.kind == "skills" else len(self.objects)

    def group_of(self, index: int) -> int:
        return index % self.n_groups

    def object_of(self, index: int) -> str:
        return self.objects[index % len(self.objects)]

    @property
    def target_episodes(self) -> int:
        return self.episodes * (len(SKILL_NAMES) if self.kind == "skills" else len(self.objects))

    @property
    def max_failures_per_group(self) -> int:
        return 10 + 2 * self.episodes

    def parameters(self) -> dict:
        return {**asdict(self), "objects": list(self.objects)}


def parse_image_size(value: str | int | tuple[int, int]) -> tuple[int, int]:
    """``128`` or ``"128"`` (square) or ``"96x128"`` (height x width)."""
    if isinstance(value, tuple):
        height, width = value
    elif isinstance(value, (int, np.integer)):
        height = width = int(value)
    else:
        text = str(value).lower().strip()
        try:
            height, width = (int(p) for p in text.split("x")) if "x" in text else (int(text), int(text))
        except ValueError:
            raise ValueError(
                f"image size {value!r} is not a size: give one number for a square image (--image-size 128) "
                "or HEIGHTxWIDTH (--image-size 96x128)"
            ) from None
    for name, size in (("height", height), ("width", width)):
        if not MIN_IMAGE_SIZE <= size <= MAX_IMAGE_SIZE:
            raise ValueError(
                f"image {name} {size} is not supported by the env: use an image size between {MIN_IMAGE_SIZE} "
                f"and {MAX_IMAGE_SIZE} pixels (for example --image-size 128)"
            )
    return int(height), int(width)


def make_spec(
    kind: str,
    *,
    episodes: int | None = None,
    object_set: str | Path | None = None,
    variant: str = "clean",
    image_size: str | int | tuple[int, int] = 128,
    seed: int = 0,
) -> CollectionSpec:
    """Check every input before anything runs; each error names the fix."""
    if kind not in KINDS:
        raise ValueError(f"unknown kind of dataset {kind!r}: choose one of {', '.join(KINDS)}")
    defaults = KIND_DEFAULTS[kind]
    episodes = defaults.episodes if episodes is None else episodes
    per = "per skill" if kind == "skills" else "per object"
    if isinstance(episodes, bool) or not isinstance(episodes, (int, np.integer)) or episodes < 1:
        raise ValueError(
            f"--episodes {episodes!r}: the number of episodes {per} must be a positive integer "
            f"(for example --episodes {defaults.episodes})"
        )
    if variant not in VARIANTS:
        raise ValueError(f"unknown variant {variant!r}: choose --variant from {', '.join(VARIANTS)}")
    if kind == "skills" and variant != "clean":
        raise ValueError(
            f"skills demonstrations are cut from clean episodes (a push or an occlusion would be part of the "
            f"skill's demonstration); drop --variant {variant} for the skills set"
        )
    object_set = defaults.object_set if object_set is None else str(object_set)
    try:
        objects = load_object_set(object_set)
    except ObjectSetError as err:
        raise ValueError(
            f"{err}. Use --object-set train or --object-set test (the built-in sets), or the path of a YAML/JSON "
            "list of objects (see lerobot_mila/envs/objects/train.yaml)."
        ) from None
    if object_set not in ("train", "test"):
        object_set = str(Path(object_set).resolve())  # workers and --resume may run from elsewhere
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
        raise ValueError(f"--seed {seed!r} must be a non-negative integer")
    height, width = parse_image_size(image_size)
    return CollectionSpec(
        kind=kind,
        object_set=object_set,
        objects=tuple(o.name for o in objects),
        variant=variant,
        image_height=height,
        image_width=width,
        seed=int(seed),
        episodes=int(episodes),
    )


# ---- one attempt: runs in a worker (or in the main process with one worker) -----------------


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
    skills: np.ndarray | None = None  # (T,) int64, the demonstrator's skill (0 reach, 1 place, 2 push)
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
        skills=np.asarray(record.skills, dtype=np.int64),
        timings=timings,
    )


# ---- what an attempt becomes in the dataset --------------------------------------------------


@dataclass(frozen=True)
class Segment:
    task: str
    start: int
    end: int
    skill: str | None = None


def skill_runs(skills: np.ndarray) -> list[tuple[int, int, int]]:
    """(skill, start, end) for each contiguous run of the same skill."""
    runs = []
    start = 0
    for i in range(1, len(skills) + 1):
        if i == len(skills) or skills[i] != skills[start]:
            runs.append((int(skills[start]), start, i))
            start = i
    return runs


def segments_for(kind: str, result: AttemptResult) -> tuple[list[Segment], str]:
    """The episodes an attempt gives (none for a failed one) and, if none, why."""
    if not result.success:
        return [], result.failure_reason or "the demonstrator did not solve the task"
    if kind != "skills":
        return [Segment(result.task, 0, len(result))], ""
    runs = skill_runs(result.skills)
    order = [skill for skill, _, _ in runs]
    if order != list(range(len(SKILL_NAMES))):
        names = ",".join(SKILL_NAMES[min(s, len(SKILL_NAMES) - 1)] for s in order)
        return [], f"skills ran as {names}, not once each in order (a re-grasp): not a clean skill demonstration"
    return [Segment(SKILL_TASKS[s], a, b, SKILL_NAMES[s]) for s, a, b in runs], ""


# ---- the sidecar: parameters, episodes, attempts, checkpoint --------------------------------


def _write_json_atomic(path: Path, payload: dict) -> None:
    tmp = path.with_name(f".{path.name}.tmp")
    tmp.write_text(json.dumps(payload, indent=1))
    with open(tmp, "rb") as handle:
        os.fsync(handle.fileno())
    os.replace(tmp, path)


def read_sidecar(root: str | Path) -> dict | None:
    path = Path(root) / SIDECAR
    return json.loads(path.read_text()) if path.is_file() else None


def _dataset_files(root: Path) -> list[str]:
    """The files LeRobot appends to (each new writer session opens new ones)."""
    out = []
    for top in ("data", "videos", Path("meta") / "episodes"):
        base = root / top
        if base.is_dir():
            out += [p.relative_to(root).as_posix() for p in base.rglob("*") if p.is_file()]
    return sorted(out)


def _tree_size(root: Path) -> int:
    return sum(p.stat().st_size for p in root.rglob("*") if p.is_file()) if root.is_dir() else 0


def _rollback(root: Path, sidecar: dict) -> str:
    """Bring a dataset whose writer was killed back to its last checkpoint; return what was done."""
    checkpoint = sidecar.get("checkpoint")
    if checkpoint is None:
        # Killed while the very first attempt was written: nothing durable; remove what we wrote.
        shutil.rmtree(root)
        return "the collection was killed before its first checkpoint: starting it again"
    backup = root / str(checkpoint.get("backup"))
    if checkpoint.get("backup") is None or not all((backup / n).is_file() for n in ("info.json", "stats.json")):
        raise CollectionError(
            f"{root} was left half-written and its checkpoint copy ({backup}) is missing, so it cannot be rolled "
            "back: collect into a new --root."
        )
    keep = set(checkpoint["files"])
    for path in _dataset_files(root):
        if path not in keep:
            (root / path).unlink()
    for top in ("data", "videos", "meta/episodes", "images"):
        base = root / top
        if base.is_dir():
            for d in sorted((p for p in base.rglob("*") if p.is_dir()), key=lambda p: -len(p.parts)):
                with contextlib.suppress(OSError):
                    d.rmdir()
    shutil.rmtree(root / "images", ignore_errors=True)
    for tmp in root.glob("tmp*"):  # LeRobot's streaming encoder writes into mkdtemp(dir=root)
        if tmp.is_dir():
            shutil.rmtree(tmp, ignore_errors=True)
    for name in CHECKPOINTED_META:
        if (backup / name).is_file():
            shutil.copy2(backup / name, root / "meta" / name)
    lost = len(sidecar["episodes"]) - checkpoint["episodes"]
    sidecar["attempts"] = sidecar["attempts"][: checkpoint["attempts"]]
    sidecar["episodes"] = sidecar["episodes"][: checkpoint["episodes"]]
    sidecar["state"] = "finalized"
    _write_json_atomic(root / SIDECAR, sidecar)
    return (
        f"the previous run was killed without finalizing: rolled back to its last checkpoint "
        f"({checkpoint['episodes']} episodes; {max(lost, 0)} later episode(s) will be collected again)"
    )


# ---- scheduling: which attempts run, and in which order they are written ---------------------


class _Schedule:
    """Deterministic attempts: group g (an object, or the skills set) tries indices g, g+n, g+2n, ...
    until it has `episodes` successes. Attempts are created only as needed (no surplus) and
    committed in index order."""

    def __init__(self, spec: CollectionSpec, committed: list[dict]):
        self.spec = spec
        n = spec.n_groups
        self.successes = [0] * n
        self.failures = [0] * n
        self.next_k = [0] * n
        self.outstanding = [0] * n
        for attempt in committed:
            g = spec.group_of(attempt["index"])
            self.next_k[g] = max(self.next_k[g], (attempt["index"] - g) // n + 1)
            if attempt["outcome"] == "written":
                self.successes[g] += 1
            else:
                self.failures[g] += 1
        self.pending: list[int] = []
        self.running: set[int] = set()
        self.done: dict[int, AttemptResult | None] = {}  # None: the attempt was lost (error)
        self.refill()

    def refill(self) -> None:
        n = self.spec.n_groups
        for g in range(n):
            while (
                self.successes[g] + self.outstanding[g] < self.spec.episodes
                and self.failures[g] < self.spec.max_failures_per_group
            ):
                heapq.heappush(self.pending, g + self.next_k[g] * n)
                self.next_k[g] += 1
                self.outstanding[g] += 1

    def take(self) -> int | None:
        if not self.pending:
            return None
        index = heapq.heappop(self.pending)
        self.running.add(index)
        return index

    def finish(self, index: int, result: AttemptResult, good: bool) -> None:
        g = self.spec.group_of(index)
        self.running.discard(index)
        self.outstanding[g] -= 1
        if good:
            self.successes[g] += 1
        else:
            self.failures[g] += 1
        self.done[index] = result
        self.refill()

    def lose(self, index: int) -> None:
        """The attempt raised: it stays unwritten and blocks every later attempt from being written."""
        self.running.discard(index)
        self.done[index] = None

    def committable(self):
        while self.done:
            first = min(self.done)
            blockers = [i for i in (*self.pending, *self.running) if i < first]
            if blockers or self.done[first] is None:
                return
            yield self.done.pop(first)

    @property
    def finished(self) -> bool:
        return not self.pending and not self.running

    def given_up(self) -> list[int]:
        return [g for g in range(self.spec.n_groups) if self.successes[g] < self.spec.episodes]


# ---- summary ---------------------------------------------------------------------------------


@dataclass
class CollectionSummary:
    kind: str
    root: Path
    repo_id: str
    status: str  # complete | incomplete | interrupted | failed
    workers: int
    elapsed_s: float
    target_episodes: int
    total_episodes: int = 0
    total_frames: int = 0
    episodes_written: int = 0  # in this run
    frames_written: int = 0
    attempts: int = 0  # demonstrations run in this run
    successes: int = 0
    dropped: list[dict] = field(default_factory=list)  # seed, object, reason
    resumed: bool = False
    notes: list[str] = field(default_factory=list)
    timings: dict[str, float] = field(default_factory=dict)  # seconds, summed over processes
    bytes_on_disk: int = 0
    pushed: object | None = None
    written_at: list[float] = field(default_factory=list)  # seconds from the start, per written episode

    @property
    def episodes_per_minute(self) -> float:
        return 60.0 * self.episodes_written / self.elapsed_s if self.elapsed_s > 0 else 0.0

    def time_shares(self) -> dict[str, float]:
        parts = {k: self.timings.get(k, 0.0) for k in ("render", "simulate", "demonstrator", "write")}
        total = sum(parts.values())
        return {k: v / total for k, v in parts.items()} if total > 0 else {}

    def __str__(self) -> str:
        verb = {"complete": "Collected", "incomplete": "Collected", "interrupted": "Stopped:", "failed": "Failed:"}
        lines = [
            f"{verb.get(self.status, self.status)} {self.kind} dataset at {self.root} ({self.repo_id}): "
            f"{self.total_episodes}/{self.target_episodes} episodes, {self.total_frames} frames, "
            f"{self.bytes_on_disk / 1e6:.1f} MB on disk."
        ]
        if self.attempts:
            lines.append(
                f"This run: {self.episodes_written} episodes ({self.frames_written} frames) in "
                f"{self.elapsed_s:.0f} s, {self.episodes_per_minute:.1f} episodes/min with {self.workers} worker(s); "
                f"the demonstrator succeeded in {self.successes}/{self.attempts} attempts"
                + (f", {len(self.dropped)} failed demonstration(s) dropped" if self.dropped else ", none dropped")
                + "."
            )
        for d in self.dropped[:5]:
            lines.append(f"  dropped: seed {d['seed']} ({d['object']}): {d['reason']}")
        if len(self.dropped) > 5:
            lines.append(f"  ... and {len(self.dropped) - 5} more (all in {SIDECAR})")
        shares = self.time_shares()
        if shares:
            lines.append("Time: " + ", ".join(f"{k} {100 * v:.0f}%" for k, v in shares.items()) + ".")
        lines += self.notes
        if self.pushed is not None:
            lines.append(str(self.pushed))
        return "\n".join(lines)


# ---- the collector ---------------------------------------------------------------------------


class _Stop:
    """Signal handling of the main process: the first Ctrl-C finishes the episodes under way and
    writes them; a second one (or SIGTERM) stops at once. A signal never lands inside a write."""

    def __init__(self):
        self.soft = False
        self.hard = False
        self.in_write = False
        self._previous: dict = {}

    def handle(self, signum, frame) -> None:
        if signum == signal.SIGINT and not self.soft:
            self.soft = True
            tqdm.write("Stopping after the episodes under way are written (Ctrl-C again to stop at once)...")
            return
        self.soft = self.hard = True
        if not self.in_write:
            raise KeyboardInterrupt

    def install(self) -> None:
        if threading.current_thread() is threading.main_thread():
            for sig in (signal.SIGINT, signal.SIGTERM):
                self._previous[sig] = signal.signal(sig, self.handle)

    def restore(self) -> None:
        for sig, handler in self._previous.items():
            signal.signal(sig, handler)
        self._previous.clear()


class _Collector:
    def __init__(self, spec, root, repo_id, workers, checkpoint_every, progress, faults, runner, private=False):
        self.spec = spec
        self.private = private
        self.root = root
        self.repo_id = repo_id
        self.workers = workers
        self.checkpoint_every = checkpoint_every
        self.faults = dict(faults or {})
        self.runner = runner or run_attempt
        self.progress = progress
        self.dataset = None
        self.sidecar: dict = {}
        self.since_checkpoint = 0
        self.stop = _Stop()
        self.write_time = 0.0
        self.summary = CollectionSummary(
            kind=spec.kind, root=root, repo_id=repo_id, status="complete", workers=workers, elapsed_s=0.0,
            target_episodes=spec.target_episodes,
        )
        self.bar = None
        self.error: str | None = None
        self._goods = 0
        self.t0 = time.perf_counter()

    # -- dataset files
    def open_existing(self) -> None:
        """--resume: read the sidecar, check it is the same collection, roll back a killed writer."""
        sidecar = read_sidecar(self.root)
        if sidecar is None:
            what = "a LeRobot dataset" if (self.root / "meta" / "info.json").is_file() else "a folder"
            raise FileExistsError(
                f"{self.root} is {what} not written by lerobot-mila-collect (no {SIDECAR}): it cannot be resumed. "
                "Choose another --root (or --repo-id) for a new collection."
            )
        theirs, ours = sidecar["parameters"], self.spec.parameters()
        differences = [f"{k}: {theirs.get(k)!r} there, {v!r} now" for k, v in ours.items() if theirs.get(k) != v]
        if differences:
            raise ValueError(
                f"--resume continues the collection at {self.root} only with the same settings; these differ: "
                + "; ".join(differences)
                + ". Run the original command with --resume, or collect into another --root."
            )
        self.sidecar = sidecar
        if sidecar.get("state") == "writing":
            note = _rollback(self.root, sidecar)
            self.summary.notes.append(note.capitalize() + ".")
            if not self.root.exists():
                self.sidecar = {}
                return
        info = self.root / "meta" / "info.json"
        on_disk = json.loads(info.read_text())["total_episodes"] if info.is_file() else 0
        if on_disk != len(self.sidecar["episodes"]):
            raise CollectionError(
                f"{self.root} holds {on_disk} episodes but {SIDECAR} lists {len(self.sidecar['episodes'])}: the "
                "dataset was changed outside lerobot-mila-collect and cannot be resumed; collect into a new --root."
            )

    def _new_sidecar(self) -> dict:
        return {
            "format": SIDECAR_FORMAT,
            "tool": "lerobot_mila.data.collect",
            "repo_id": self.repo_id,
            "parameters": self.spec.parameters(),
            "state": "writing",
            "complete": False,
            "episodes": [],
            "attempts": [],
            "checkpoint": None,
        }

    def _open_writer(self):
        from lerobot.datasets.lerobot_dataset import LeRobotDataset

        kwargs = {"streaming_encoding": True, "encoder_queue_maxsize": self.spec.max_episode_steps + 1}
        # The queue holds a whole episode: LeRobot's streaming encoder drops frames when it is full.
        if (self.root / "meta" / "info.json").is_file():
            self.dataset = LeRobotDataset.resume(self.repo_id, root=self.root, **kwargs)
        else:
            if self.root.is_dir() and not any(self.root.iterdir()):
                self.root.rmdir()  # LeRobot creates the root itself and refuses an existing one
            self.dataset = LeRobotDataset.create(
                self.repo_id,
                fps=FPS,
                features=dataset_features(self.spec.image_height, self.spec.image_width),
                root=self.root,
                robot_type=ROBOT_TYPE,
                use_videos=True,
                **kwargs,
            )
            pending = self.sidecar.get("attempts", [])
            self.sidecar = self._new_sidecar()
            self.sidecar["attempts"] = pending
        self.sidecar["state"] = "writing"
        self._save_sidecar()

    def _save_sidecar(self) -> None:
        if (self.root / "meta").is_dir():
            _write_json_atomic(self.root / SIDECAR, self.sidecar)

    def _finalize(self, complete: bool) -> None:
        """Close LeRobot's writers (the dataset loads after this) and make this state the checkpoint.

        Order matters for a hard kill at any point: the metadata LeRobot rewrites in place is
        copied to a new backup first, the sidecar then points at it (atomically, with
        state "finalized"), and only then are older backups deleted.
        """
        if self.dataset is None:
            return
        self.dataset.finalize()
        self.dataset = None
        previous = self.sidecar.get("checkpoint") or {}
        generation = int(previous.get("generation", 0)) + 1
        backup = CHECKPOINT_DIR / f"{generation:06d}"
        (self.root / backup).mkdir(parents=True, exist_ok=True)
        for name in CHECKPOINTED_META:
            if (self.root / "meta" / name).is_file():
                shutil.copy2(self.root / "meta" / name, self.root / backup / name)
        self.sidecar["checkpoint"] = {
            "generation": generation,
            "backup": None if complete else backup.as_posix(),
            "attempts": len(self.sidecar["attempts"]),
            "episodes": len(self.sidecar["episodes"]),
            "files": _dataset_files(self.root),
        }
        self.sidecar["complete"] = complete
        self.sidecar["state"] = "finalized"
        self._save_sidecar()
        for old in (self.root / CHECKPOINT_DIR).iterdir():
            if complete or old.name != backup.name:
                shutil.rmtree(old, ignore_errors=True)
        if complete:
            shutil.rmtree(self.root / CHECKPOINT_DIR, ignore_errors=True)  # nothing will be appended any more
        self.since_checkpoint = 0

    def _checkpoint(self) -> None:
        self._finalize(complete=False)
        self._open_writer()

    def _write_card(self) -> None:
        from lerobot.datasets.dataset_metadata import LeRobotDatasetMetadata
        from lerobot.datasets.utils import create_lerobot_dataset_card

        meta = LeRobotDatasetMetadata(self.repo_id, root=self.root)
        create_lerobot_dataset_card(
            tags=["lerobot_mila", "mujoco", "franka_panda"], dataset_info=meta.info, repo_id=self.repo_id,
            license="apache-2.0", **card_kwargs(self.sidecar),
        ).save(self.root / "README.md")

    # -- writing attempts
    def commit(self, result: AttemptResult) -> None:
        segments, reason = segments_for(self.spec.kind, result)
        attempt = {"index": result.index, "seed": result.seed, "object": result.object_name}
        if not segments:
            self.summary.dropped.append({"seed": result.seed, "object": result.object_name, "reason": reason})
            self.sidecar.setdefault("attempts", []).append({**attempt, "outcome": "dropped", "reason": reason})
            self._save_sidecar()  # before the dataset exists, kept in memory until it does
            return
        self.stop.in_write = True
        start = time.perf_counter()
        try:
            if self.dataset is None:
                self._open_writer()
            _quiet_writers()  # LeRobot's loaders switch the bars of `datasets` back on
            written = []
            for seg in segments:
                for i in range(seg.start, seg.end):
                    self.dataset.add_frame(
                        {
                            IMAGE_KEY: result.frames[i],
                            "observation.state": result.states[i],
                            "action": result.actions[i],
                            "subtask_index": np.array([min(int(result.stages[i]), 2)], dtype=np.int64),
                            "task": seg.task,
                        }
                    )
                self.dataset.save_episode()
                entry = {
                    "episode_index": len(self.sidecar["episodes"]),
                    "seed": result.seed,
                    "object": result.object_name,
                    "task": seg.task,
                    "length": seg.end - seg.start,
                    "misplaced": result.misplaced,
                }
                if seg.skill is not None:
                    entry.update(skill=seg.skill, source_frames=[seg.start, seg.end])
                self.sidecar["episodes"].append(entry)
                written.append(entry["episode_index"])
                self.summary.frames_written += seg.end - seg.start
            self.sidecar["attempts"].append({**attempt, "outcome": "written", "episodes": written})
            self._save_sidecar()
            self.summary.episodes_written += len(segments)
            self.summary.written_at += [time.perf_counter() - self.t0] * len(segments)
            self.since_checkpoint += len(segments)
            if self.checkpoint_every and (
                self.since_checkpoint >= self.checkpoint_every or self.sidecar["checkpoint"] is None
            ):
                self._checkpoint()
        finally:
            self.write_time += time.perf_counter() - start
            self.stop.in_write = False
        if self.bar is not None:
            self.bar.update(len(segments))
        if self.faults.get(result.seed) == "kill-main":
            os._exit(KILLED_EXIT_CODE)  # test hook: a hard kill right after this attempt was written
        if self.stop.hard:
            raise KeyboardInterrupt

    def _account(self, result: AttemptResult) -> bool:
        """Count a finished attempt; True if it gives episodes (else it will be dropped)."""
        s = self.summary
        s.attempts += 1
        for key, value in result.timings.items():
            s.timings[key] = s.timings.get(key, 0.0) + value
        good = bool(segments_for(self.spec.kind, result)[0])
        s.successes += int(result.success)
        self._goods += int(good)
        if self.bar is not None:
            elapsed = time.perf_counter() - self.t0
            rate = 60.0 * (s.episodes_written + (len(SKILL_NAMES) if self.spec.kind == "skills" else 1) * int(good))
            self.bar.set_postfix_str(
                f"{rate / max(elapsed, 1e-9):.1f} ep/min, expert ok {s.successes}/{s.attempts}, "
                f"dropped {s.attempts - self._goods}"
            )
        return good

    def _task(self, index: int) -> AttemptTask:
        spec = self.spec
        seed = spec.seed + index
        fault = self.faults.get(seed)
        return AttemptTask(
            index=index,
            seed=seed,
            object_name=spec.object_of(index),
            variant=spec.variant,
            object_set=spec.object_set,
            image_height=spec.image_height,
            image_width=spec.image_width,
            max_episode_steps=spec.max_episode_steps,
            fault=fault if fault in ("raise", "exit", "fail") else None,
        )

    def _started(self, index: int) -> None:
        if self.faults.get(self.spec.seed + index) == "sigint":
            signal.raise_signal(signal.SIGINT)  # test hook: Ctrl-C while this attempt runs

    def run(self) -> None:
        schedule = _Schedule(self.spec, self.sidecar.get("attempts", []))
        self.schedule = schedule
        self.t0 = time.perf_counter()
        already = len(self.sidecar.get("episodes", []))
        self.summary.resumed = bool(self.sidecar)
        if self.progress:
            self.bar = tqdm(
                total=self.spec.target_episodes, initial=already, unit="ep", desc=f"{self.spec.kind} demos",
                dynamic_ncols=True,
            )
        try:
            if self.workers <= 1:
                self._run_here(schedule)
            else:
                self._run_pool(schedule)
        finally:
            if self.bar is not None:
                self.bar.close()

    def _run_here(self, schedule: _Schedule) -> None:
        while not self.stop.soft and not schedule.finished:
            index = schedule.take()
            self._started(index)
            try:
                result = self.runner(self._task(index))
            except (KeyboardInterrupt, CollectionInterrupted):
                raise
            except Exception as err:
                schedule.lose(index)
                self.error = _describe_error(self._task(index), err)
                break
            schedule.finish(index, result, self._account(result))
            for ready in schedule.committable():
                self.commit(ready)

    def _run_pool(self, schedule: _Schedule) -> None:
        context = multiprocessing.get_context("spawn")  # MuJoCo's EGL context does not survive a fork
        executor = ProcessPoolExecutor(max_workers=self.workers, mp_context=context, initializer=_worker_init)
        futures: dict[Future, int] = {}
        broken: list[int] = []
        clean_exit = False
        try:
            while True:
                while not self.stop.soft and self.error is None and len(futures) < self.workers:
                    index = schedule.take()
                    if index is None:
                        break
                    futures[executor.submit(self.runner, self._task(index))] = index
                    self._started(index)
                if not futures:
                    break
                finished, _ = wait(list(futures), timeout=0.25, return_when=FIRST_COMPLETED)
                for future in finished:
                    index = futures.pop(future)
                    try:
                        result = future.result()
                    except BrokenProcessPool:
                        schedule.lose(index)
                        broken.append(self.spec.seed + index)
                        self.error = self.error or "a worker process died (killed, or crashed in native code)"
                        continue
                    except Exception as err:
                        schedule.lose(index)
                        self.error = self.error or _describe_error(self._task(index), err)
                        continue
                    schedule.finish(index, result, self._account(result))
                for ready in schedule.committable():
                    self.commit(ready)
            if broken:
                self.error += f" while the episodes with seeds {sorted(broken)} were running"
            clean_exit = True
        finally:
            if clean_exit:
                executor.shutdown(wait=True)
            else:
                executor.shutdown(wait=False, cancel_futures=True)
                _terminate_workers(executor)

    # -- the end
    def close(self, status: str) -> CollectionSummary:
        complete = status == "complete"
        try:
            wrote = self.dataset is not None
            self._finalize(complete=complete)
            if wrote:
                self._write_card()
        finally:
            self.stop.restore()
        s = self.summary
        s.status = status
        s.elapsed_s = time.perf_counter() - self.t0
        s.timings["write"] = self.write_time
        s.total_episodes = len(self.sidecar.get("episodes", []))
        s.total_frames = sum(e["length"] for e in self.sidecar.get("episodes", []))
        s.bytes_on_disk = _tree_size(self.root)
        if status == "incomplete":
            names = [self.spec.objects[g] if self.spec.kind != "skills" else "skills" for g in self.schedule.given_up()]
            s.notes.append(
                f"Gave up on {', '.join(names)} after {self.spec.max_failures_per_group} failed demonstrations: "
                "the demonstrator cannot do it reliably; remove it from the object set or try other --seed values."
            )
        return s


def _quiet_writers() -> None:
    """No "Map" progress bar of `datasets`, no FFmpeg notes ("Starting second pass...") and no
    SVT-AV1 banner for every saved episode: they would break the collection's progress bar."""
    import av.logging
    from datasets.utils import logging as datasets_logging

    datasets_logging.disable_progress_bar()
    av.logging.set_libav_level(av.logging.WARNING)  # LeRobot restores FFmpeg's default callback
    os.environ.setdefault("SVT_LOG", "1")  # SVT-AV1 (the default codec) prints a banner per episode otherwise


def _describe_error(task: AttemptTask, err: BaseException) -> str:
    return f"the episode with seed {task.seed} ({task.object_name}) raised {type(err).__name__}: {err}"


def _terminate_workers(executor: ProcessPoolExecutor) -> None:
    """Stop our own worker processes at once (shutdown(wait=False) lets running episodes finish)."""
    terminate = getattr(executor, "terminate_workers", None)  # Python >= 3.14
    if terminate is not None:
        terminate()
        return
    for process in list((getattr(executor, "_processes", None) or {}).values()):
        with contextlib.suppress(Exception):
            process.terminate()
    for process in list((getattr(executor, "_processes", None) or {}).values()):
        with contextlib.suppress(Exception):
            process.join(timeout=5)


def card_kwargs(sidecar: dict) -> dict:
    """Text for LeRobot's dataset card (``create_lerobot_dataset_card`` / ``push_to_hub(**kwargs)``)."""
    p = sidecar.get("parameters", {})
    kind = p.get("kind", "?")
    what = KIND_DEFAULTS[kind].what if kind in KIND_DEFAULTS else ""
    description = "\n\n".join(
        [
            f"Scripted demonstrations of the lerobot_mila MuJoCo Franka Panda benchmark: reach and grasp an "
            f"object, place it in the basket, push the basket onto the red marker. Kind: **{kind}** ({what}); "
            f"variant {p.get('variant')}, objects {p.get('object_set')} ({len(p.get('objects', []))}), "
            f"{p.get('episodes')} episode(s) per {'skill' if kind == 'skills' else 'object'}, "
            f"images {p.get('image_height')}x{p.get('image_width')}, base seed {p.get('seed')}.",
            "Features: `observation.images.top` (top camera, video), `observation.state` (joint1..7 in rad, "
            "gripper closure in [0, 1], end-effector x, y, z in m), `action` (absolute end-effector target "
            "x, y, z in m and gripper command in [0, 1]), the task string (one task per object; "
            "\"skill: reach\" etc. in a skills set) and `subtask_index`.",
            SUBTASK_NOTE,
            f"Collection parameters, the seed of every episode and every dropped attempt: `{SIDECAR.as_posix()}`.",
        ]
    )
    return {"dataset_description": description}


def default_root(repo_id: str) -> Path:
    from lerobot.utils.constants import HF_LEROBOT_HOME

    return HF_LEROBOT_HOME / repo_id


def collect(
    kind: str = "meta",
    *,
    episodes: int | None = None,
    object_set: str | Path | None = None,
    variant: str = "clean",
    image_size: str | int | tuple[int, int] = 128,
    seed: int = 0,
    root: str | Path | None = None,
    repo_id: str | None = None,
    workers: int | None = None,
    resume: bool = False,
    push_to_hub: bool = False,
    private: bool = False,
    checkpoint_every: int = 10,
    progress: bool = True,
    _faults: Mapping[int, str] | None = None,
    _runner: Callable[[AttemptTask], AttemptResult] | None = None,
) -> CollectionSummary:
    """Collect a dataset of `kind` ("meta", "one-shot" or "skills"); see the module docstring.

    `episodes` is per object (meta, one-shot) or per skill (skills); the defaults are 10, 1 and 6.
    `object_set` defaults to "train" (meta, skills) or "test" (one-shot). `root` defaults to
    ``$HF_LEROBOT_HOME/<repo_id>`` (where ``lerobot-train --dataset.repo_id=...`` looks).
    `workers` defaults to the machine's cores; with one, episodes run in this process.
    An existing `root` is refused unless `resume` is set; then the collection continues where it
    stopped. `push_to_hub` pushes the finished dataset with :func:`lerobot_mila.data.hub.push_dataset`
    (server and token from ``HF_ENDPOINT`` / ``HF_TOKEN``).

    Raises :class:`CollectionInterrupted` (a KeyboardInterrupt) after Ctrl-C or SIGTERM and
    :class:`CollectionError` when an episode raised; both finalize the dataset first and carry the
    summary. `_faults` ({seed: "raise" | "exit" | "fail" | "sigint" | "kill-main"}) and `_runner`
    (replaces :func:`run_attempt`) are test hooks.
    """
    from lerobot_mila.data.hub import validate_repo_id

    spec = make_spec(kind, episodes=episodes, object_set=object_set, variant=variant, image_size=image_size, seed=seed)
    if push_to_hub and repo_id is None:
        raise ValueError("--push-to-hub needs the repo to push to: add --repo-id your-username/dataset_name")
    repo_id = validate_repo_id(KIND_DEFAULTS[kind].repo_id if repo_id is None else repo_id)
    if workers is None:
        workers = os.cpu_count() or 1
    if isinstance(workers, bool) or not isinstance(workers, (int, np.integer)) or workers < 1:
        raise ValueError(f"--workers {workers!r} must be a positive integer (the number of worker processes)")
    every = checkpoint_every
    if isinstance(every, bool) or not isinstance(every, (int, np.integer)) or every < 0:
        raise ValueError(f"--checkpoint-every {checkpoint_every!r} must be a number of episodes >= 0 (0: never)")
    for s, fault in (_faults or {}).items():
        if fault not in FAULTS:
            raise ValueError(f"unknown fault {fault!r} for seed {s}: one of {FAULTS}")
    workers = int(min(workers, spec.target_episodes))
    root = Path(root) if root is not None else default_root(repo_id)
    if root.exists() and (not root.is_dir() or any(root.iterdir())) and not resume:
        raise FileExistsError(
            f"{root} already exists and is not empty: it is never overwritten. To continue a collection that "
            f"stopped there, run the same command with --resume; for a new collection choose another --root "
            f"(or --repo-id), or delete {root} yourself."
        )

    collector = _Collector(
        spec, root, repo_id, int(workers), int(checkpoint_every), progress, _faults, _runner, private=private
    )
    if resume and root.exists() and any(root.iterdir()):
        collector.open_existing()
    elif resume:
        collector.summary.notes.append(f"Nothing to resume at {root}: started a new collection.")
    if collector.sidecar.get("complete"):
        collector.schedule = _Schedule(spec, collector.sidecar["attempts"])
        collector.summary.notes.append("The collection was already complete: nothing to do.")
        summary = collector.close("complete")
    else:
        summary = _run_collector(collector)
    if push_to_hub:
        summary.pushed = _push(summary, collector)
    return summary


def _run_collector(collector: _Collector) -> CollectionSummary:
    from datasets.utils import logging as datasets_logging

    bars_were_on = datasets_logging.is_progress_bar_enabled()
    datasets_logging.disable_progress_bar()  # one "Map" bar per saved episode otherwise
    collector.stop.install()
    try:
        try:
            collector.run()
        except KeyboardInterrupt:
            summary = collector.close("interrupted")
            raise CollectionInterrupted(f"Interrupted: {_kept(summary)}", summary) from None
        except BaseException:
            collector.close("failed")
            raise
        if collector.error is not None:
            summary = collector.close("failed")
            raise CollectionError(f"Collection stopped: {collector.error}. {_kept(summary, fix=True)}", summary)
        if collector.stop.soft:
            summary = collector.close("interrupted")
            raise CollectionInterrupted(f"Interrupted: {_kept(summary)}", summary)
        return collector.close("incomplete" if collector.schedule.given_up() else "complete")
    finally:
        collector.stop.restore()
        if bars_were_on:
            datasets_logging.enable_progress_bar()


def _kept(summary: CollectionSummary, fix: bool = False) -> str:
    then = "fix the cause and run" if fix else "run"
    if summary.total_episodes == 0:
        return f"no episode was complete, nothing was written to {summary.root}; {then} the same command again."
    return (
        f"the {summary.total_episodes} complete episodes are saved in {summary.root} (the dataset loads); "
        f"{then} the same command with --resume to continue."
    )


def _push(summary: CollectionSummary, collector: _Collector):
    from lerobot_mila.data.hub import push_dataset

    if summary.status != "complete":
        summary.notes.append("Not pushed: the collection is not complete.")
        return None
    return push_dataset(
        summary.root, collector.repo_id, private=collector.private, card_kwargs=card_kwargs(collector.sidecar)
    )


# ---- command line ----------------------------------------------------------------------------


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="lerobot-mila-collect",
        description="Collect scripted demonstrations of the MuJoCo Panda benchmark into LeRobotDatasets (v3.0).",
    )
    sub = parser.add_subparsers(dest="command", required=True)
    for kind in KINDS:
        d = KIND_DEFAULTS[kind]
        p = sub.add_parser(kind, help=d.what, description=f"Collect the {kind} set: {d.what}.")
        per = "per skill" if kind == "skills" else "per object"
        p.add_argument("--episodes", type=int, default=d.episodes, help=f"episodes {per} (default {d.episodes})")
        p.add_argument(
            "--object-set", default=d.object_set, help=f"train, test or a YAML/JSON file (default {d.object_set})"
        )
        p.add_argument("--variant", default="clean", help=f"one of {', '.join(VARIANTS)} (default clean)")
        p.add_argument("--image-size", default="128", help="N (square) or HEIGHTxWIDTH (default 128)")
        p.add_argument("--seed", type=int, default=0, help="base seed: attempt j uses seed + j (default 0)")
        p.add_argument("--repo-id", default=None, help=f"namespace/name (default {d.repo_id})")
        p.add_argument("--root", type=Path, default=None, help="output folder (default $HF_LEROBOT_HOME/<repo-id>)")
        p.add_argument(
            "--workers", type=int, default=None, help=f"worker processes (default: the cores, {os.cpu_count()})"
        )
        p.add_argument("--resume", action="store_true", help="continue a collection that stopped")
        p.add_argument("--push-to-hub", action="store_true", help="push the finished dataset (HF_ENDPOINT, HF_TOKEN)")
        p.add_argument("--private", action="store_true", help="with --push-to-hub: create a private repo")
        p.add_argument(
            "--checkpoint-every", type=int, default=10,
            help="finalize and reopen the dataset every N episodes, so that a hard kill loses at most N (default 10)",
        )
    pic = sub.add_parser("picture", help="a PNG of one episode of a dataset", description="Draw one episode.")
    pic.add_argument("root", type=Path, help="the dataset's folder")
    pic.add_argument("--episode", type=int, default=0, help="episode index (default 0)")
    pic.add_argument("--output", type=Path, default=None, help="PNG path (default ./<folder>_episode_<k>.png)")
    return parser


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    if args.command == "picture":
        from lerobot_mila.data.dataset_picture import dataset_episode_picture

        try:
            path = dataset_episode_picture(args.root, args.episode, args.output)
        except (FileNotFoundError, ValueError, IndexError) as err:
            print(f"error: {err}", file=sys.stderr)
            return 2
        print(f"Picture of episode {args.episode}: {path}")
        return 0
    try:
        summary = collect(
            args.command,
            episodes=args.episodes,
            object_set=args.object_set,
            variant=args.variant,
            image_size=args.image_size,
            seed=args.seed,
            root=args.root,
            repo_id=args.repo_id,
            workers=args.workers,
            resume=args.resume,
            push_to_hub=args.push_to_hub,
            private=args.private,
            checkpoint_every=args.checkpoint_every,
        )
    except (ValueError, FileExistsError) as err:
        print(f"error: {err}", file=sys.stderr)
        return 2
    except CollectionInterrupted as stop:
        if stop.summary is not None:
            print(stop.summary)
        print(stop, file=sys.stderr)
        return 130
    except CollectionError as err:
        if err.summary is not None:
            print(err.summary)
        print(f"error: {err}", file=sys.stderr)
        return 1
    print(summary)
    print(f"Look at an episode: lerobot-mila-collect picture {summary.root} --episode 0")
    return 0 if summary.status == "complete" else 1


if __name__ == "__main__":
    raise SystemExit(main())

"""The whole path as resumable stages: collect the datasets, ``lerobot-train``, ``lerobot-eval``.

Shared by the main job (:mod:`lerobot_mila.demo`) and the targets recipe (``recipes/mila_targets.py``).
Training and evaluation run LeRobot's real command lines in subprocesses (their output goes to a
log file next to their results); every stage skips itself when its result is already on disk:

- :func:`ensure_datasets`: a dataset whose ``meta/mila_collection.json`` says complete is kept,
  an unfinished one is resumed, a missing one is collected (:func:`lerobot_mila.data.collect.collect`).
- :func:`train`: skipped when its checkpoint and ``pipeline_timing.json`` exist; with ``save_every``
  a cut-short run resumes from its last saved checkpoint.
- :func:`evaluate`: skipped when ``<output>/eval_info.json`` exists; returns :func:`eval_summary`.

The pure helpers (:func:`eval_summary`, :func:`markdown_table`) build the reports from LeRobot's
``eval_info.json`` and the per-episode flags of :mod:`lerobot_mila.policy_rollout`.
"""

from __future__ import annotations

import json
import os
import re
import subprocess
import sys
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path

import yaml
from tqdm import tqdm

BIN = Path(sys.executable).parent
SUBPROCESS_ENV = {"MUJOCO_GL": "egl", "HF_HUB_OFFLINE": "1", "OMP_NUM_THREADS": "1", "HF_HUB_DISABLE_XET": "1"}


@dataclass(frozen=True)
class DatasetSpec:
    """One dataset to collect: the arguments of :func:`lerobot_mila.data.collect.collect`."""

    kind: str  # meta | one-shot | skills
    root: Path
    repo_id: str
    episodes: int
    object_set: str | None = None  # None: collect's default (train for meta/skills, test for one-shot)
    image_size: int = 64
    seed: int = 0


@dataclass
class Datasets:
    meta: DatasetSpec
    skills: DatasetSpec
    one_shot: DatasetSpec

    def all(self) -> list[DatasetSpec]:
        return [self.meta, self.skills, self.one_shot]


def object_subset(path: Path, every: int = 1, object_set: str = "train") -> str:
    """Write every `every`-th object of the built-in `object_set` to `path` (YAML); return its path."""
    if every <= 1:
        return object_set
    source = Path(__file__).parent / "envs" / "objects" / f"{object_set}.yaml"
    items = yaml.safe_load(source.read_text())[::every]
    path.parent.mkdir(parents=True, exist_ok=True)
    text = yaml.safe_dump(items, sort_keys=False)
    if not path.is_file() or path.read_text() != text:
        path.write_text(text)
    return str(path)


def dataset_status(root: Path) -> str:
    """complete | incomplete | missing, from the collection's sidecar."""
    from lerobot_mila.data.collection.sidecar import read_sidecar

    if not Path(root).exists():
        return "missing"
    sidecar = read_sidecar(root)
    return "complete" if sidecar and sidecar.get("complete") else "incomplete"


def ensure_datasets(specs: Sequence[DatasetSpec], *, workers: int | None = None,
                    collect_fn: Callable | None = None, log: Callable[[str], None] = print) -> dict[str, str]:
    """Collect what is missing; return {kind: "reused" | "resumed" | "collected"}."""
    if collect_fn is None:
        from lerobot_mila.data.collect import collect as collect_fn
    done = {}
    for spec in specs:
        status = dataset_status(spec.root)
        if status == "complete":
            log(f"  {spec.kind}: reusing {spec.root}")
            done[spec.kind] = "reused"
            continue
        log(f"  {spec.kind}: {'resuming' if status == 'incomplete' else 'collecting'} {spec.episodes} per "
            f"{'skill' if spec.kind == 'skills' else 'object'} into {spec.root}")
        summary = collect_fn(spec.kind, episodes=spec.episodes, object_set=spec.object_set, image_size=spec.image_size,
                             seed=spec.seed, root=spec.root, repo_id=spec.repo_id, workers=workers,
                             resume=status == "incomplete")
        if getattr(summary, "status", "complete") != "complete":
            raise RuntimeError(f"collecting {spec.kind} into {spec.root} ended {summary.status}")
        done[spec.kind] = "resumed" if status == "incomplete" else "collected"
    return done


# ----------------------------------------------------------------------------- subprocesses

def run_logged(command: list[str], log_path: Path, *, progress: tqdm | None = None,
               parse: Callable[[str], int | None] | None = None, cwd: Path | None = None,
               append: bool = False) -> float:
    """Run `command`, its output to `log_path` (after what is there with `append`); update
    `progress` with what `parse` reads from each line. Raises RuntimeError with the log's tail when
    it fails. Returns the wall time (s)."""
    log_path.parent.mkdir(parents=True, exist_ok=True)
    start = time.perf_counter()
    with open(log_path, "a" if append else "w") as log:
        log.write(" ".join(command) + "\n\n")
        log.flush()
        process = subprocess.Popen(command, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, bufsize=1,
                                   env={**os.environ, **SUBPROCESS_ENV}, cwd=cwd)
        assert process.stdout is not None
        for line in process.stdout:
            log.write(line)
            if progress is not None and parse is not None:
                value = parse(line)
                if value is not None and value > progress.n:
                    progress.update(value - progress.n)
        code = process.wait()
    if code != 0:
        tail = "".join(log_path.read_text().splitlines(keepends=True)[-40:])
        raise RuntimeError(f"{Path(command[0]).name} failed ({code}); log {log_path}:\n{tail}")
    return time.perf_counter() - start


_STEP = re.compile(r"\bstep:(\d+(?:\.\d+)?)([KMB]?)\b")


def parse_train_step(line: str) -> int | None:
    """The step of a lerobot-train log line ("step:200 smpl:..." or "step:1K")."""
    match = _STEP.search(line)
    if not match:
        return None
    return int(float(match.group(1)) * {"": 1, "K": 1e3, "M": 1e6, "B": 1e9}[match.group(2)])


_RATES = re.compile(r"updt_s:(\d+(?:\.\d+)?)\s+data_s:(\d+(?:\.\d+)?)")


def train_rates(log_text: str, batch_size: int, skip_first: int = 1) -> dict | None:
    """Meta-training throughput from lerobot-train's log lines (their updt_s / data_s: the mean
    update and data-loading seconds per step since the previous line); the first `skip_first`
    lines (warm-up) are left out when there are more. None without such lines."""
    pairs = [(float(u), float(d)) for u, d in _RATES.findall(log_text)]
    if len(pairs) > skip_first:
        pairs = pairs[skip_first:]
    if not pairs:
        return None
    update = sum(u for u, _ in pairs) / len(pairs)
    data = sum(d for _, d in pairs) / len(pairs)
    return {"examples_per_s": batch_size / (update + data), "steps_per_s": 1.0 / (update + data),
            "update_s": update, "data_s": data, "data_share": data / (update + data), "log_lines": len(pairs)}


def checkpoint_path(train_dir: Path) -> Path:
    return Path(train_dir) / "checkpoints" / "last" / "pretrained_model"


MILA_TYPES = ("mila", "mila_noweight")
FRAME_CACHE_TYPES = (*MILA_TYPES, "maml")  # read frames of other episodes from a memory-mapped cache
ADAPTING_TYPES = (*MILA_TYPES, "maml")  # adapt on the one-shot demos at evaluation
PRIVILEGED_TYPES = ("gcbc", "maml")  # need the env's privileged option at evaluation
PLUGIN_TYPES = (*MILA_TYPES, "gcbc", "maml")  # resize images to --policy.image_size themselves


def policy_train_args(policy_type: str, datasets: Datasets, cache_dir: Path, image_size: int) -> list[str]:
    """The lerobot-train flags a policy type needs beyond the dataset."""
    args = [f"--policy.type={policy_type}", "--policy.device=cpu", "--policy.push_to_hub=false"]
    if policy_type in MILA_TYPES:
        args += [f"--policy.skills_repo_id={datasets.skills.repo_id}", f"--policy.skills_root={datasets.skills.root}"]
    if policy_type in PLUGIN_TYPES:
        args.append(f"--policy.image_size={image_size}")
    if policy_type in FRAME_CACHE_TYPES:
        args.append(f"--policy.frame_cache_dir={cache_dir}")
    return args


def policy_eval_args(policy_type: str, datasets: Datasets, cache_dir: Path) -> list[str]:
    """The lerobot-eval flags a policy type needs beyond the env (adaptation, privileged signals)."""
    args = []
    if policy_type in ADAPTING_TYPES:
        args += [f"--policy.adaptation_repo_id={datasets.one_shot.repo_id}",
                 f"--policy.adaptation_root={datasets.one_shot.root}", f"--policy.frame_cache_dir={cache_dir}"]
    if policy_type in PRIVILEGED_TYPES:
        args.append("--env.privileged=true")
    return args


def _last_step_file(train_dir: Path) -> Path:
    return Path(train_dir) / "checkpoints" / "last" / "training_state" / "training_step.json"


def saved_step(train_dir: Path) -> int | None:
    """The step of the last checkpoint lerobot-train saved in `train_dir` (None without one)."""
    state = _last_step_file(train_dir)
    return json.loads(state.read_text())["step"] if state.is_file() else None


def train(train_dir: Path, datasets: Datasets, *, steps: int, batch_size: int = 8, image_size: int = 64,
          num_workers: int = 0, log_freq: int | None = None, extra: Sequence[str] = (), policy_type: str = "mila",
          seed: int = 1000, progress_position: int | None = None, save_every: int | None = None) -> Path:
    """lerobot-train --policy.type=<policy_type> on the meta set (MiLa: the skills dataset fits
    its repertoire); the checkpoint. LeRobot's default --seed (1000) unless given.

    Skipped when finished (``pipeline_timing.json`` beside the checkpoint). With `save_every`,
    lerobot-train also saves a checkpoint every that many steps, and a run cut short after one
    resumes from it (``lerobot-train --resume``: weights, optimizer, schedule, data order and RNG;
    the plugin policies' own pairing draws start again from their seed). Any other unfinished run
    is replaced. ``pipeline_timing.json``'s ``wall_s`` counts the time that led to kept steps: a
    cut-short invocation counts until its last save.
    """
    train_dir = Path(train_dir)
    checkpoint = checkpoint_path(train_dir)
    timing = train_dir / "pipeline_timing.json"
    if checkpoint.is_dir() and timing.is_file():
        trained = json.loads(timing.read_text())
        note = ""
        if (trained.get("steps"), trained.get("batch_size")) != (steps, batch_size):
            note = (f" (trained with {trained.get('steps')} steps at batch {trained.get('batch_size')}, not "
                    f"{steps} at {batch_size}: delete {train_dir} to train again)")
        print(f"  reusing checkpoint {checkpoint}{note}")
        return checkpoint
    attempts_path = train_dir.parent / f"{train_dir.name}_attempts.json"
    attempts = json.loads(attempts_path.read_text()) if attempts_path.is_file() else []
    resume_from = saved_step(train_dir) if save_every else None
    if resume_from:
        last_save = _last_step_file(train_dir).stat().st_mtime
        if attempts:  # the cut-short attempt's time up to its last save led to kept steps
            attempts[-1]["kept_s"] = max(0.0, last_save - attempts[-1]["started"])
        else:  # started before attempts were recorded
            attempts = [{"started": None, "from_step": 0, "kept_s": None}]
        command = [str(BIN / "lerobot-train"), f"--config_path={checkpoint / 'train_config.json'}", "--resume=true"]
        print(f"  resuming {train_dir} from its checkpoint at step {resume_from} of {steps}")
    else:
        attempts = []
        if train_dir.exists():
            import shutil

            shutil.rmtree(train_dir)  # lerobot-train refuses an existing output_dir without --resume
        log_freq = log_freq or max(1, min(50, steps // 20))
        command = [
            str(BIN / "lerobot-train"), f"--dataset.repo_id={datasets.meta.repo_id}",
            f"--dataset.root={datasets.meta.root}",
            *policy_train_args(policy_type, datasets, train_dir.parent / "frame_cache", image_size),
            f"--steps={steps}", f"--batch_size={batch_size}", "--env_eval_freq=0",
            f"--save_freq={min(save_every or steps, steps)}", f"--log_freq={log_freq}", f"--num_workers={num_workers}",
            "--wandb.enable=false", f"--seed={seed}", f"--output_dir={train_dir}", *extra,
        ]
    attempts.append({"started": time.time(), "from_step": resume_from or 0})
    train_dir.parent.mkdir(parents=True, exist_ok=True)
    attempts_path.write_text(json.dumps(attempts, indent=1))
    with tqdm(total=steps, initial=resume_from or 0, desc=f"lerobot-train {policy_type}", unit="step",
              position=progress_position) as bar:
        seconds = run_logged(command, train_dir.parent / "train.log", progress=bar, parse=parse_train_step,
                             append=bool(resume_from))
    earlier = [a["kept_s"] for a in attempts[:-1]]
    record = {"steps": steps, "batch_size": batch_size,
              "wall_s": seconds + sum(k for k in earlier if k is not None)}
    if earlier:
        record["resumed_at_steps"] = [a["from_step"] for a in attempts[1:]]
    if None in earlier:
        record["wall_s_misses_an_attempt"] = True
    timing.write_text(json.dumps(record))
    attempts_path.unlink()
    return checkpoint


def evaluate(checkpoint: Path, eval_dir: Path, datasets: Datasets, *, variant: str, n_episodes: int,
             seed: int = 1000, object_set: str = "test", image_size: int = 64, episode_length: int = 300,
             extra: Sequence[str] = (), policy_type: str = "mila", episode_log: bool = False,
             progress_position: int | None = None, label: str | None = None) -> dict:
    """lerobot-eval of `checkpoint` on `variant`, with one-shot adaptation for the policies that
    adapt and the env's privileged option for those that need it; :func:`eval_summary`. With
    `episode_log` the env writes ``eval_dir/episodes.jsonl`` (lerobot_mila.envs.episode_log).

    Skipped when ``eval_dir/eval_info.json`` exists (an unfinished one is started again). LeRobot
    renders the first 10 episodes into ``eval_dir/videos`` (its fixed max_episodes_rendered).
    """
    eval_dir = Path(eval_dir)
    info_path = eval_dir / "eval_info.json"
    if not info_path.is_file():
        if eval_dir.exists():
            import shutil

            shutil.rmtree(eval_dir)
        command = [
            str(BIN / "lerobot-eval"), f"--policy.path={checkpoint}", "--env.type=mila_panda", f"--env.task={variant}",
            f"--env.object_set={object_set}", f"--eval.n_episodes={n_episodes}", "--eval.batch_size=1",
            f"--env.episode_length={episode_length}", f"--env.observation_height={image_size}",
            f"--env.observation_width={image_size}", "--policy.device=cpu", f"--seed={seed}",
            *policy_eval_args(policy_type, datasets, eval_dir.parent / "frame_cache"), f"--output_dir={eval_dir}",
            *([f"--env.episode_log={(eval_dir / 'episodes.jsonl').resolve()}"] if episode_log else []),
            *extra,
        ]
        with tqdm(total=n_episodes, desc=f"lerobot-eval {label or variant}", unit="ep", position=progress_position) as bar:
            counter = _EpisodeCounter()
            run_logged(command, eval_dir.parent / f"{eval_dir.name}.log", progress=bar, parse=counter)
    else:
        print(f"  reusing {info_path}")
    return eval_summary(json.loads(info_path.read_text()), eval_dir, seed=seed)


class _EpisodeCounter:
    """Episodes done, from lerobot-eval's progress bar ("Stepping through eval batches: 3/5")."""

    _pattern = re.compile(r"Stepping through eval batches:.*?\|\s*(\d+)/(\d+)")

    def __call__(self, line: str) -> int | None:
        found = self._pattern.findall(line)
        return int(found[-1][0]) if found else None


def eval_summary(info: dict, eval_dir: Path | None = None, seed: int | None = None) -> dict:
    """Success numbers of one lerobot-eval run from its eval_info.json dict (lerobot 0.6.1:
    per_task[*].metrics.successes, overall.pc_success/n_episodes/eval_s/video_paths). With
    --eval.batch_size=1 episode i was reset with seed `seed` + i."""
    successes = [bool(s) for task in info.get("per_task", []) for s in task.get("metrics", {}).get("successes", [])]
    overall = info.get("overall", {})
    n = int(overall.get("n_episodes", len(successes)))
    videos = [str(p) for p in overall.get("video_paths", [])]
    if not videos and eval_dir is not None and (Path(eval_dir) / "videos").is_dir():
        videos = sorted(str(p) for p in (Path(eval_dir) / "videos").rglob("*.mp4"))
    return {
        "n_episodes": n,
        "successes": sum(successes),
        "pc_success": float(overall.get("pc_success", 100.0 * sum(successes) / max(n, 1))),
        "seeds": None if seed is None else [seed + i for i in range(n)],
        "per_episode_success": successes,
        "eval_s": overall.get("eval_s"),
        "video_paths": videos,
    }


# ----------------------------------------------------------------------------- reports

def variant_row(variant: str, summary: dict, misplaced: Sequence[bool] | None = None) -> dict:
    """One table row: success from lerobot-eval, split by the misplacement flags (one per episode,
    aligned with summary["per_episode_success"]) when given."""
    n = summary["n_episodes"]
    row = {"variant": variant, "episodes": n, "success": summary["successes"], "pc_success": summary["pc_success"]}
    if misplaced is not None:
        flags = list(zip(summary["per_episode_success"], misplaced, strict=True))
        row["with_misplacement"] = sum(s and m for s, m in flags)
        row["proper_placing"] = sum(s and not m for s, m in flags)
        row["pc_misplaced"] = 100.0 * row["with_misplacement"] / max(n, 1)
    return row


def markdown_table(rows: Sequence[dict]) -> str:
    """| variant | episodes | success | with misplacement | proper placing |"""
    def cell(row, key):
        if key not in row:
            return "n/a"
        return f"{100.0 * row[key] / max(row['episodes'], 1):.0f}% ({row[key]})"

    lines = ["| variant | episodes | success | with misplacement | proper placing |", "|---|---|---|---|---|"]
    for row in rows:
        lines.append(f"| {row['variant']} | {row['episodes']} | {cell(row, 'success')} | "
                     f"{cell(row, 'with_misplacement')} | {cell(row, 'proper_placing')} |")
    return "\n".join(lines)


@dataclass
class StageClock:
    """Wall time per stage, printed as a stage starts. A stage whose result was already on disk
    (`reused`) keeps the time it took when it ran (`previous`, e.g. from an earlier summary)."""

    previous: dict = field(default_factory=dict)
    started: float = field(default_factory=time.perf_counter)
    stages: dict = field(default_factory=dict)
    _current: str | None = None
    _since: float = 0.0

    def stage(self, name: str) -> None:
        self.stop()
        self._current, self._since = name, time.perf_counter()
        print(f"\n== {name}  (t+{time.perf_counter() - self.started:.0f} s)", flush=True)

    def reused(self) -> None:
        """The current stage did nothing new."""
        if self._current is not None:
            self.stages[self._current] = self.previous.get(self._current, "reused")
            self._current = None

    def stop(self) -> None:
        if self._current is not None:
            self.stages[self._current] = round(time.perf_counter() - self._since, 1)
            self._current = None

    @property
    def total_s(self) -> float:
        return time.perf_counter() - self.started

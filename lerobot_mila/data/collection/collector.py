"""The collector: runs the attempts (in the main process or a pool of workers) and writes them.

The main process alone writes, with LeRobot's ``add_frame``/``save_episode``; it finalizes the
dataset whenever it stops (the end, Ctrl-C, SIGTERM, a failed worker) and every
``checkpoint_every`` episodes, keeping the sidecar up to date. :func:`collect` checks the inputs,
runs a :class:`_Collector` and optionally pushes the result to the Hub.
"""

from __future__ import annotations

import contextlib
import json
import multiprocessing
import os
import shutil
import signal
import threading
import time
from collections.abc import Callable, Mapping
from concurrent.futures import FIRST_COMPLETED, Future, ProcessPoolExecutor, wait
from concurrent.futures.process import BrokenProcessPool
from pathlib import Path

import numpy as np
from tqdm import tqdm

from lerobot_mila.data.collection.attempt import AttemptResult, AttemptTask, _worker_init, run_attempt
from lerobot_mila.data.collection.schedule import _Schedule
from lerobot_mila.data.collection.segments import segments_for
from lerobot_mila.data.collection.sidecar import (
    CHECKPOINT_DIR,
    CHECKPOINTED_META,
    SIDECAR,
    SIDECAR_FORMAT,
    _dataset_files,
    _rollback,
    _tree_size,
    _write_json_atomic,
    card_kwargs,
    read_sidecar,
)
from lerobot_mila.data.collection.spec import (
    FPS,
    IMAGE_KEY,
    KIND_DEFAULTS,
    ROBOT_TYPE,
    SKILL_NAMES,
    CollectionError,
    CollectionInterrupted,
    dataset_features,
    make_spec,
)
from lerobot_mila.data.collection.summary import CollectionSummary

FAULTS = ("raise", "exit", "fail", "sigint", "kill-main")  # test hooks, see collect(_faults=...)
KILLED_EXIT_CODE = 137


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
    """Collect a dataset of `kind` ("meta", "one-shot" or "skills"); see :mod:`lerobot_mila.data.collection`.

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

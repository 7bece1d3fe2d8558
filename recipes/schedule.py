"""Trainings and evaluations in one pool of slots, each method's evaluations released by its
training: a core that a lone long training leaves free evaluates the methods already trained,
instead of idling until every training is done.

Each job is a call ``job(slot)``, where ``slot`` (0 .. jobs-1) is free for the job's progress bar
while it runs. Trainings go first, in the order given (put the longest first), at most
``train_jobs`` at a time; a waiting training takes the next free slot before any evaluation. A job
that fails does not stop the others: the first error is raised once everything else has finished.
"""

from __future__ import annotations

import itertools
import queue
import threading
from collections import deque
from collections.abc import Callable, Mapping, Sequence
from concurrent.futures import Future, wait
from typing import Any

_TRAINING, _EVALUATION, _STOP = 0, 1, 2  # queue priorities: a lower number is taken first


def train_then_evaluate(
    trainings: Mapping[str, Callable[[int], Any]],
    evaluations: Callable[[str, Any], Sequence[Callable[[int], Any]]],
    *,
    trained: Mapping[str, Any] | None = None,
    jobs: int,
    train_jobs: int,
) -> tuple[dict[str, Any], dict[str, list[Any]]]:
    """Runs every training in `trainings` (method -> job returning its checkpoint) and, as each
    ends, the jobs `evaluations(method, checkpoint)`; the methods in `trained` (method ->
    checkpoint) are evaluated from the start. Returns the checkpoints and, per method, its
    evaluations' results in the order `evaluations` gave them."""
    if jobs < 1 or train_jobs < 1:
        raise ValueError(f"jobs={jobs} and train_jobs={train_jobs} must both be at least 1")
    pool = _PriorityPool(jobs)
    lock = threading.Lock()
    waiting = deque(trainings)
    checkpoints: dict[str, Any] = dict(trained or {})
    cell_futures: dict[str, list[Future]] = {}
    training_futures: list[Future] = []

    def release_evaluations(method: str) -> None:
        cell_futures[method] = [pool.submit(_EVALUATION, job) for job in evaluations(method, checkpoints[method])]

    def start_next_training() -> None:
        with lock:
            if not waiting:
                return
            method = waiting.popleft()
            training_futures.append(pool.submit(_TRAINING, lambda slot: run_training(method, slot)))

    def run_training(method: str, slot: int) -> Any:
        try:
            checkpoint = trainings[method](slot)
        finally:  # a failed training still hands its turn on
            start_next_training()
        with lock:
            checkpoints[method] = checkpoint
            release_evaluations(method)
        return checkpoint

    with lock:
        for method in checkpoints:
            release_evaluations(method)
    for _ in range(min(train_jobs, len(waiting))):
        start_next_training()
    def submitted() -> list[Future]:
        return training_futures + [f for fs in cell_futures.values() for f in fs]

    # A job submits its followers (the next training, its cells) before it ends, so once every
    # future seen is done and no new one appeared, nothing is left to run.
    while True:
        with lock:
            seen = submitted()
        wait(seen)
        with lock:
            if len(submitted()) == len(seen):
                break
    pool.shutdown()
    for future in seen:
        if future.exception() is not None:
            raise future.exception()
    results = {m: [f.result() for f in fs] for m, fs in cell_futures.items()}
    return checkpoints, results


class _PriorityPool:
    """`jobs` worker threads taking (priority, submission order) first; each job gets its slot."""

    def __init__(self, jobs: int):
        self._queue: queue.PriorityQueue = queue.PriorityQueue()
        self._order = itertools.count()
        self._workers = [threading.Thread(target=self._work, args=(slot,), daemon=True) for slot in range(jobs)]
        for worker in self._workers:
            worker.start()

    def submit(self, priority: int, job: Callable[[int], Any]) -> Future:
        future: Future = Future()
        self._queue.put((priority, next(self._order), job, future))
        return future

    def _work(self, slot: int) -> None:
        while True:
            _, _, job, future = self._queue.get()
            if job is None:
                return
            if future.set_running_or_notify_cancel():
                try:
                    future.set_result(job(slot))
                except BaseException as error:  # noqa: BLE001 - handed to the caller through the future
                    future.set_exception(error)

    def shutdown(self) -> None:
        for _ in self._workers:
            self._queue.put((_STOP, next(self._order), None, None))
        for worker in self._workers:
            worker.join()

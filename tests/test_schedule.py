"""recipes.schedule: trainings and evaluations share the slots, each method's evaluations start as
soon as its training ends, a waiting training goes before any evaluation, and a failure stops
nothing else."""

from __future__ import annotations

import threading
import time

import pytest

from recipes import schedule


class Recorder:
    """Jobs that log when they start and end, and check that no two running jobs share a slot."""

    def __init__(self):
        self.lock = threading.Lock()
        self.events: list[tuple[str, str]] = []
        self.running: dict[str, int] = {}

    def job(self, name: str, seconds: float, result=None, error: Exception | None = None):
        def run(slot: int):
            with self.lock:
                assert slot not in self.running.values(), f"{name} got slot {slot}, which is in use"
                self.running[name] = slot
                self.events.append(("start", name))
            time.sleep(seconds)
            with self.lock:
                del self.running[name]
                self.events.append(("end", name))
            if error is not None:
                raise error
            return result if result is not None else f"{name} done"
        return run

    def index(self, kind: str, name: str) -> int:
        return self.events.index((kind, name))

    def most_at_once(self, prefix: str) -> int:
        now = most = 0
        for kind, name in self.events:
            if name.startswith(prefix):
                now += 1 if kind == "start" else -1
                most = max(most, now)
        return most


def evaluations_of(recorder: Recorder, seconds: float = 0.05):
    def evaluations(method: str, checkpoint: str):
        return [recorder.job(f"eval {method} {c} from {checkpoint}", seconds) for c in ("clean", "occlusion")]
    return evaluations


def test_a_method_is_evaluated_while_a_longer_training_still_runs():
    rec = Recorder()
    trainings = {"long": rec.job("train long", 0.6, "ckpt_long"), "short": rec.job("train short", 0.1, "ckpt_short")}
    checkpoints, results = schedule.train_then_evaluate(trainings, evaluations_of(rec), jobs=3, train_jobs=2)
    assert checkpoints == {"long": "ckpt_long", "short": "ckpt_short"}
    assert results == {"short": ["eval short clean from ckpt_short done", "eval short occlusion from ckpt_short done"],
                       "long": ["eval long clean from ckpt_long done", "eval long occlusion from ckpt_long done"]}
    # The short method's evaluations ran beside the long training, after their own training.
    assert rec.index("end", "train short") < rec.index("start", "eval short clean from ckpt_short")
    assert rec.index("end", "eval short occlusion from ckpt_short") < rec.index("end", "train long")
    assert rec.index("end", "train long") < rec.index("start", "eval long clean from ckpt_long")


def test_trainings_are_limited_and_a_waiting_training_goes_before_evaluations():
    rec = Recorder()
    trainings = {m: rec.job(f"train {m}", s) for m, s in (("a", 0.4), ("b", 0.1), ("c", 0.1))}
    _, results = schedule.train_then_evaluate(trainings, evaluations_of(rec, 0.3), jobs=2, train_jobs=1)
    assert rec.most_at_once("train") == 1 and rec.most_at_once("") == 2
    # a's evaluations were released first, but c waited for b and still started before a's second one.
    assert rec.index("start", "train c") < rec.index("start", "eval a occlusion from train a done")
    assert set(results) == {"a", "b", "c"}


def test_trained_methods_are_evaluated_from_the_start():
    rec = Recorder()
    checkpoints, results = schedule.train_then_evaluate(
        {"new": rec.job("train new", 0.3, "ckpt_new")}, evaluations_of(rec), trained={"old": "ckpt_old"},
        jobs=2, train_jobs=1)
    assert checkpoints == {"old": "ckpt_old", "new": "ckpt_new"}
    assert rec.index("end", "eval old clean from ckpt_old") < rec.index("end", "train new")
    assert len(results["old"]) == len(results["new"]) == 2


def test_a_failed_training_stops_nothing_else_and_its_error_comes_out_at_the_end():
    rec = Recorder()
    trainings = {"broken": rec.job("train broken", 0.05, error=RuntimeError("lerobot-train failed: see broken/train.log")),
                 "fine": rec.job("train fine", 0.2, "ckpt_fine")}
    with pytest.raises(RuntimeError, match="see broken/train.log"):
        schedule.train_then_evaluate(trainings, evaluations_of(rec), jobs=2, train_jobs=1)
    finished = {name for kind, name in rec.events if kind == "end"}
    assert {"train fine", "eval fine clean from ckpt_fine", "eval fine occlusion from ckpt_fine"} <= finished
    assert not any(name.startswith("eval broken") for name in finished)


def test_no_slots_is_refused():
    with pytest.raises(ValueError, match="at least 1"):
        schedule.train_then_evaluate({}, lambda m, c: [], jobs=0, train_jobs=1)

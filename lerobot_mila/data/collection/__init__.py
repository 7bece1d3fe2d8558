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

The package holds one concept per module: :mod:`.spec` (the inputs and the dataset layout),
:mod:`.attempt` (one episode, in a worker), :mod:`.segments` (what an attempt becomes in the
dataset), :mod:`.sidecar` (the sidecar, the checkpoint and the dataset card), :mod:`.schedule`
(which attempts run and in which order they are written), :mod:`.summary`, :mod:`.collector`
(:func:`collect`) and :mod:`.cli` (``lerobot-mila-collect``). :mod:`lerobot_mila.data.collect`
re-exports the same names and stays the command's entry point.
"""

from lerobot_mila.data.collection.attempt import AttemptResult, AttemptTask, run_attempt
from lerobot_mila.data.collection.cli import build_parser, main
from lerobot_mila.data.collection.collector import FAULTS, KILLED_EXIT_CODE, collect, default_root
from lerobot_mila.data.collection.segments import Segment, clean_skill_runs, segments_for, skill_runs
from lerobot_mila.data.collection.sidecar import (
    CHECKPOINT_DIR,
    CHECKPOINTED_META,
    SIDECAR,
    SIDECAR_FORMAT,
    SUBTASK_NOTE,
    card_kwargs,
    read_sidecar,
)
from lerobot_mila.data.collection.spec import (
    ACTION_NAMES,
    FPS,
    IMAGE_KEY,
    KIND_DEFAULTS,
    KINDS,
    MAX_EPISODE_STEPS,
    ROBOT_TYPE,
    SKILL_NAMES,
    SKILL_TASKS,
    CollectionError,
    CollectionInterrupted,
    CollectionSpec,
    KindDefaults,
    dataset_features,
    make_spec,
    parse_image_size,
)
from lerobot_mila.data.collection.summary import CollectionSummary

__all__ = [
    "ACTION_NAMES",
    "AttemptResult",
    "AttemptTask",
    "CHECKPOINTED_META",
    "CHECKPOINT_DIR",
    "CollectionError",
    "CollectionInterrupted",
    "CollectionSpec",
    "CollectionSummary",
    "FAULTS",
    "FPS",
    "IMAGE_KEY",
    "KILLED_EXIT_CODE",
    "KINDS",
    "KIND_DEFAULTS",
    "KindDefaults",
    "MAX_EPISODE_STEPS",
    "ROBOT_TYPE",
    "SIDECAR",
    "SIDECAR_FORMAT",
    "SKILL_NAMES",
    "SKILL_TASKS",
    "SUBTASK_NOTE",
    "Segment",
    "build_parser",
    "card_kwargs",
    "collect",
    "dataset_features",
    "default_root",
    "main",
    "make_spec",
    "parse_image_size",
    "read_sidecar",
    "run_attempt",
    "clean_skill_runs",
    "segments_for",
    "skill_runs",
]

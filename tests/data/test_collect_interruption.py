"""Interruption, resume and refusals of the collector's writer, with a synthetic expert (no MuJoCo):
Ctrl-C, a hard kill of the main process, an existing output folder, changed settings."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from collect_helpers import assert_same_dataset, columns, episode_tasks, load
from collect_synthetic import synthetic_episode, synthetic_task
from lerobot_mila.data.collect import (
    KILLED_EXIT_CODE,
    CollectionInterrupted,
    _Stop,
    collect,
    read_sidecar,
)

HERE = Path(__file__).resolve().parent


def settings(two_objects, root, **extra):
    return dict(
        object_set=two_objects, episodes=3, image_size=32, seed=0, root=root, workers=1, progress=False,
        _runner=synthetic_episode, **extra,
    )


@pytest.fixture(scope="module")
def uninterrupted(tmp_path_factory, two_objects):
    root = tmp_path_factory.mktemp("uninterrupted") / "meta"
    summary = collect("meta", checkpoint_every=2, **settings(two_objects, root))
    assert summary.status == "complete" and summary.total_episodes == 6
    return root


def test_synthetic_collection_is_ordered_by_seed_round_robin(uninterrupted):
    sidecar = read_sidecar(uninterrupted)
    assert [e["seed"] for e in sidecar["episodes"]] == [0, 1, 2, 3, 4, 5]
    assert episode_tasks(uninterrupted) == [synthetic_task(n) for n in ("yellow cylinder", "pink cylinder")] * 3
    assert len(load(uninterrupted)) == sum(e["length"] for e in sidecar["episodes"])
    # Checkpoints finalize and reopen the dataset: one more set of files each, all loading as one.
    assert len(list((uninterrupted / "data").rglob("*.parquet"))) > 1
    assert not (uninterrupted / "meta" / "mila_checkpoint").exists()  # dropped once complete


def test_ctrl_c_keeps_complete_episodes_and_resume_completes_the_same_dataset(uninterrupted, two_objects, tmp_path):
    root = tmp_path / "meta"
    # Whatever was installed before comes back (SIG_IGN when pytest runs in a background job).
    before = signal.getsignal(signal.SIGINT)
    # A real SIGINT while the attempt of seed 2 runs: it is finished and written, then the run stops.
    with pytest.raises(CollectionInterrupted, match="--resume") as info:
        collect("meta", checkpoint_every=2, **settings(two_objects, root, _faults={2: "sigint"}))
    assert info.value.summary.status == "interrupted"
    assert signal.getsignal(signal.SIGINT) is before  # handlers restored
    partial = load(root)
    assert partial.meta.total_episodes == 3  # seeds 0, 1, 2: complete and loadable
    np.testing.assert_array_equal(columns(root)["action"], columns(uninterrupted)["action"][: len(partial)])
    assert read_sidecar(root)["state"] == "finalized"

    summary = collect("meta", resume=True, checkpoint_every=2, **settings(two_objects, root))
    assert summary.status == "complete" and summary.episodes_written == 3
    assert_same_dataset(uninterrupted, root)


def test_a_hard_kill_rolls_back_to_the_last_checkpoint(uninterrupted, two_objects, tmp_path):
    """The main process dies (os._exit, like SIGKILL or an OOM kill) right after writing seed 3,
    without finalizing: LeRobot's open parquet files are lost. --resume rolls back to the
    checkpoint after seed 2 and collects seeds 3..5 again."""
    root = tmp_path / "meta"
    code = (
        "import sys; sys.path.insert(0, {here!r})\n"
        "from collect_synthetic import synthetic_episode\n"
        "from lerobot_mila.data.collect import collect\n"
        "collect('meta', object_set={objects!r}, episodes=3, image_size=32, root={root!r}, workers=1,\n"
        "        progress=False, checkpoint_every=2, _runner=synthetic_episode, _faults={{3: 'kill-main'}})\n"
    ).format(here=str(HERE), objects=str(two_objects), root=str(root))
    env = {**os.environ, "MUJOCO_GL": "egl"}
    done = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, timeout=120)
    assert done.returncode == KILLED_EXIT_CODE, done.stderr[-2000:]
    sidecar = read_sidecar(root)
    assert sidecar["state"] == "writing" and len(sidecar["episodes"]) == 4
    assert sidecar["checkpoint"]["episodes"] == 3

    summary = collect("meta", resume=True, checkpoint_every=2, **settings(two_objects, root))
    assert any("rolled back to its last checkpoint (3 episodes" in note for note in summary.notes), summary.notes
    assert summary.status == "complete" and summary.episodes_written == 3
    assert_same_dataset(uninterrupted, root)


def test_an_existing_folder_is_refused_never_overwritten(two_objects, tmp_path):
    root = tmp_path / "meta"
    root.mkdir()
    (root / "keep.txt").write_text("mine")
    with pytest.raises(FileExistsError, match="--resume"):
        collect("meta", **settings(two_objects, root))
    assert (root / "keep.txt").read_text() == "mine" and sorted(p.name for p in root.iterdir()) == ["keep.txt"]
    with pytest.raises(FileExistsError, match="not written by lerobot-mila-collect"):
        collect("meta", resume=True, **settings(two_objects, root))


def test_resume_refuses_other_settings_and_does_nothing_when_complete(uninterrupted, two_objects):
    with pytest.raises(ValueError, match="seed: 0 there, 5 now"):
        collect("meta", resume=True, **{**settings(two_objects, uninterrupted), "seed": 5})
    before = sorted(p.relative_to(uninterrupted) for p in uninterrupted.rglob("*"))
    summary = collect("meta", resume=True, **settings(two_objects, uninterrupted))
    assert summary.status == "complete" and summary.episodes_written == 0 and summary.total_episodes == 6
    assert any("already complete" in note for note in summary.notes)
    assert sorted(p.relative_to(uninterrupted) for p in uninterrupted.rglob("*")) == before


def test_resume_without_a_collection_starts_one(two_objects, tmp_path):
    summary = collect("meta", resume=True, **{**settings(two_objects, tmp_path / "new"), "episodes": 1})
    assert summary.status == "complete" and summary.total_episodes == 2
    assert any("Nothing to resume" in note for note in summary.notes)


def test_first_ctrl_c_finishes_the_episodes_under_way_the_second_stops_at_once():
    stop = _Stop()
    stop.handle(signal.SIGINT, None)
    assert stop.soft and not stop.hard
    stop.in_write = True
    stop.handle(signal.SIGINT, None)  # never inside a write: the writer raises once it is done
    assert stop.hard
    stop.in_write = False
    with pytest.raises(KeyboardInterrupt):
        stop.handle(signal.SIGTERM, None)

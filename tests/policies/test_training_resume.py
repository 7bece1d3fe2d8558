"""pipeline.train resumes a lerobot-train run killed after one of its checkpoints (a session's end
cuts the recipes' long trainings) and ends where the uninterrupted run ends."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import torch
from policy_datasets import ONESHOT_REPO, SKILLS_REPO, TRAIN_REPO
from safetensors.torch import load_file

from lerobot_mila import pipeline

STEPS, SAVE_EVERY = 6, 2


def tiny_datasets(policy_datasets) -> pipeline.Datasets:
    return pipeline.Datasets(
        meta=pipeline.DatasetSpec("meta", policy_datasets.train_root, TRAIN_REPO, 0),
        skills=pipeline.DatasetSpec("skills", policy_datasets.skills_root, SKILLS_REPO, 0),
        one_shot=pipeline.DatasetSpec("one-shot", policy_datasets.oneshot_root, ONESHOT_REPO, 0),
    )


TRAIN_SCRIPT = """
import sys
from pathlib import Path
from lerobot_mila import pipeline
root = Path(sys.argv[1])
datasets = pipeline.Datasets(*(pipeline.DatasetSpec(k, Path(r), repo, 0) for k, r, repo in
                               zip(("meta", "skills", "one-shot"), sys.argv[2:5], sys.argv[5:8])))
pipeline.train(root / "train", datasets, steps=int(sys.argv[8]), batch_size=4, image_size=32, policy_type="gcbc",
               save_every=int(sys.argv[9]), log_freq=1)
"""


def start_training(out: Path, policy_datasets) -> subprocess.Popen:
    d = tiny_datasets(policy_datasets)
    argv = [str(out), *(str(s.root) for s in d.all()), *(s.repo_id for s in d.all()), str(STEPS), str(SAVE_EVERY)]
    out.mkdir(parents=True)
    with open(out / "driver.log", "w") as log:  # lerobot-train's own output goes to out/train.log
        return subprocess.Popen([sys.executable, "-c", TRAIN_SCRIPT, *argv], env={**os.environ, "OMP_NUM_THREADS": "1"},
                                stdout=log, stderr=subprocess.STDOUT, start_new_session=True)


def weights(train_dir: Path) -> dict[str, torch.Tensor]:
    return load_file(str(pipeline.checkpoint_path(train_dir) / "model.safetensors"))


def test_a_training_killed_after_a_checkpoint_resumes_and_ends_as_the_uninterrupted_one(policy_datasets, tmp_path):
    whole = tmp_path / "whole"
    assert start_training(whole, policy_datasets).wait(timeout=300) == 0, (whole / "driver.log").read_text()[-3000:]

    cut = tmp_path / "cut"
    began = time.time()
    process = start_training(cut, policy_datasets)
    deadline = time.monotonic() + 300  # LeRobot points checkpoints/last at a checkpoint once it is whole
    while pipeline.saved_step(cut / "train") is None and process.poll() is None and time.monotonic() < deadline:
        time.sleep(0.05)
    assert process.poll() is None, "the training ended before it could be cut; the test needs more steps"
    os.killpg(process.pid, signal.SIGKILL)  # everything, as a session's end does
    process.wait()
    saved = pipeline.saved_step(cut / "train")
    assert saved is not None and saved < STEPS
    assert not (cut / "train" / "pipeline_timing.json").exists()

    pipeline.train(cut / "train", tiny_datasets(policy_datasets), steps=STEPS, batch_size=4, image_size=32,
                   policy_type="gcbc", save_every=SAVE_EVERY, log_freq=1)

    timing = json.loads((cut / "train" / "pipeline_timing.json").read_text())
    assert timing["steps"] == STEPS and timing["resumed_at_steps"] == [saved]
    assert 0 < timing["wall_s"] < time.time() - began  # the kept time of both invocations, not a clock reading
    assert pipeline.saved_step(cut / "train") == STEPS
    log = (cut / "train.log").read_text()
    assert log.count("lerobot-train") >= 2 and "--resume=true" in log  # both invocations kept in one log
    assert "Resuming data order at epoch" in log  # LeRobot went on from the checkpoint, not from step 0
    # LeRobot restores weights, optimizer, schedule, data order and RNG: the same end as without the cut
    expected, got = weights(whole / "train"), weights(cut / "train")
    assert expected.keys() == got.keys()
    for key in expected:
        torch.testing.assert_close(got[key], expected[key], rtol=0, atol=0, msg=key)

"""lerobot-train --policy.type=mila and lerobot-eval on its checkpoint, end to end, in
subprocesses, through the installed plugin (no --policy.discover_packages_path)."""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest
from policy_datasets import ONESHOT_REPO, SKILLS_REPO, TRAIN_REPO

BIN = Path(sys.executable).parent


def run(command: list[str], cwd: Path, timeout: float = 240) -> subprocess.CompletedProcess:
    env = {**os.environ, "MUJOCO_GL": "egl", "HF_HUB_OFFLINE": "1", "OMP_NUM_THREADS": "1"}
    result = subprocess.run(command, cwd=cwd, env=env, capture_output=True, text=True, timeout=timeout)
    if result.returncode != 0:
        pytest.fail(f"{command[0]} failed ({result.returncode}):\n{result.stdout[-3000:]}\n{result.stderr[-6000:]}")
    return result


@pytest.fixture(scope="module")
def trained_checkpoint(policy_datasets, tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("mila_cli") / "train"
    run([
        str(BIN / "lerobot-train"), "--policy.type=mila",
        f"--dataset.repo_id={TRAIN_REPO}", f"--dataset.root={policy_datasets.train_root}",
        f"--policy.skills_repo_id={SKILLS_REPO}", f"--policy.skills_root={policy_datasets.skills_root}",
        "--policy.device=cpu", "--policy.push_to_hub=false", "--policy.image_size=32",
        f"--policy.frame_cache_dir={out.parent / 'cache'}",
        "--steps=3", "--batch_size=2", "--env_eval_freq=0", "--save_freq=3", "--log_freq=1",
        "--num_workers=0", "--wandb.enable=false", f"--output_dir={out}",
    ], cwd=out.parent)
    return out / "checkpoints" / "last" / "pretrained_model"


def test_lerobot_train_writes_a_self_contained_checkpoint(trained_checkpoint, policy_datasets, tmp_path):
    config = json.loads((trained_checkpoint / "config.json").read_text())
    assert config["type"] == "mila"
    assert (trained_checkpoint / "model.safetensors").is_file()
    from safetensors import safe_open

    with safe_open(str(trained_checkpoint / "model.safetensors"), "pt") as f:
        keys = set(f.keys())
    # The fitted repertoire (DMP weights, covariance functions) is in the checkpoint.
    for key in ("repertoire.dmp.weights", "repertoire.covariance.means", "repertoire.covariance.covariances",
                "repertoire.duration_mean", "net.z0"):
        assert key in keys


def test_lerobot_eval_runs_the_checkpoint_without_the_training_data(trained_checkpoint, policy_datasets, tmp_path):
    # Evaluation needs neither the skills nor the training dataset: hide both.
    checkpoint = tmp_path / "pretrained_model"
    shutil.copytree(trained_checkpoint, checkpoint)
    config = json.loads((checkpoint / "config.json").read_text())
    config["skills_root"] = str(tmp_path / "no_such_skills_dataset")
    (checkpoint / "config.json").write_text(json.dumps(config))
    out = tmp_path / "eval"
    result = run([
        str(BIN / "lerobot-eval"), f"--policy.path={checkpoint}", "--env.type=mila_panda", "--env.task=occlusion",
        "--env.object_set=test", "--eval.n_episodes=1", "--eval.batch_size=1", "--env.episode_length=20",
        "--env.observation_height=48", "--env.observation_width=48", "--policy.device=cpu",
        f"--policy.adaptation_repo_id={ONESHOT_REPO}", f"--policy.adaptation_root={policy_datasets.oneshot_root}",
        f"--policy.frame_cache_dir={tmp_path / 'cache'}", f"--output_dir={out}",
    ], cwd=tmp_path)
    info = json.loads((out / "eval_info.json").read_text())
    assert info["overall"]["n_episodes"] == 1
    log = result.stdout + result.stderr
    # Either the episode's task has a one-shot demo (adapted once) or it has none (warned once).
    assert ("MiLa: adapted to task" in log) or ("no one-shot demo of task" in log)

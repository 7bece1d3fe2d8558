"""The real collector's output through the loopback Hub server: collect a small dataset, push it
(``--push-to-hub``), pull it, and train LeRobot's built-in ACT on the pulled copy with
``lerobot-train`` (no MiLa involved, no pretrained weights, offline)."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import torch
import yaml
from huggingface_hub import HfApi
from lerobot.datasets.lerobot_dataset import LeRobotDataset

import lerobot_mila.envs
from lerobot_mila.data.collect import SIDECAR, collect
from lerobot_mila.data.hub import pull_dataset

REPO_ID = "alice/mila_one_shot_small"
OBJECT = "yellow cylinder"
TRAIN_STEPS = 2


def one_object_set(path: Path) -> Path:
    entries = yaml.safe_load((Path(lerobot_mila.envs.__file__).parent / "objects" / "train.yaml").read_text())
    path.write_text(yaml.safe_dump([e for e in entries if e["name"] == OBJECT]))
    return path


def test_collected_dataset_is_pushed_pulled_and_trains_with_lerobot_train(hub_server, tmp_path, monkeypatch):
    monkeypatch.setenv("HF_ENDPOINT", hub_server.endpoint)
    monkeypatch.setenv("HF_TOKEN", hub_server.tokens["alice"])
    local = tmp_path / "collected"
    summary = collect(
        "one-shot", object_set=one_object_set(tmp_path / "one.yaml"), image_size=32, workers=1, root=local,
        repo_id=REPO_ID, push_to_hub=True, progress=False,
    )
    assert summary.status == "complete" and summary.total_episodes == 1
    assert summary.pushed is not None and summary.pushed.tag == "v3.0"

    pulled = pull_dataset(REPO_ID, root=tmp_path / "pulled")
    original = LeRobotDataset(REPO_ID, root=local)
    assert len(pulled) == len(original) == summary.total_frames
    for key in ("action", "observation.state", "subtask_index", "task_index"):
        a = np.asarray(pulled.hf_dataset.with_format("numpy")[key])
        b = np.asarray(original.hf_dataset.with_format("numpy")[key])
        np.testing.assert_array_equal(a, b, err_msg=key)
    for i in (0, len(pulled) - 1):
        assert torch.equal(pulled[i]["observation.images.top"], original[i]["observation.images.top"])
    assert pulled[0]["task"].startswith(f"pick up the {OBJECT}")
    assert (tmp_path / "pulled" / SIDECAR).is_file()  # collection parameters and seeds travel along

    # The dataset card on the server documents who may read subtask_index.
    card = Path(
        HfApi(endpoint=hub_server.endpoint).hf_hub_download(
            REPO_ID, "README.md", repo_type="dataset", revision="v3.0", local_dir=tmp_path / "card"
        )
    ).read_text()
    assert "subtask_index" in card and "MiLa must never read it" in card

    # LeRobot's own training loop on the pulled copy, offline, with a built-in policy.
    out = tmp_path / "train"
    command = [
        str(Path(sys.executable).with_name("lerobot-train")),
        "--policy.type=act", f"--dataset.repo_id={REPO_ID}", f"--dataset.root={tmp_path / 'pulled'}",
        "--policy.device=cpu", "--policy.push_to_hub=false", f"--steps={TRAIN_STEPS}", "--batch_size=2",
        f"--output_dir={out}", "--policy.pretrained_backbone_weights=null", "--policy.dim_model=32",
        "--policy.n_heads=2", "--policy.dim_feedforward=64", "--policy.n_encoder_layers=1",
        "--policy.n_decoder_layers=1", "--policy.n_vae_encoder_layers=1", "--policy.chunk_size=4",
        "--policy.n_action_steps=4", "--num_workers=0", "--log_freq=1", f"--save_freq={TRAIN_STEPS}",
        "--wandb.enable=false",
    ]
    env = {k: v for k, v in os.environ.items() if k not in ("HF_ENDPOINT", "HF_TOKEN")}
    env.update(HF_HUB_OFFLINE="1", HF_HUB_DISABLE_XET="1", MUJOCO_GL="egl", HF_LEROBOT_HOME=str(tmp_path / "home"))
    done = subprocess.run(command, env=env, cwd=tmp_path, capture_output=True, text=True, timeout=300)
    log = done.stdout + done.stderr
    assert done.returncode == 0, log[-3000:]
    assert f"step:{TRAIN_STEPS} " in log and "loss:" in log
    assert (out / "checkpoints" / f"{TRAIN_STEPS:06d}" / "pretrained_model" / "model.safetensors").is_file()

"""lerobot-train --policy.type=mila with both datasets pulled from a hub-style store (the test
suite's loopback Hub-API server, tests/hub_server) instead of local roots."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

BIN = Path(sys.executable).parent  # the venv's lerobot-train
TESTS_DIR = Path(__file__).resolve().parents[1]
TOKEN = "hf_test_alice_write"


@pytest.fixture
def hub(tmp_path):
    """The loopback server on a free port, stopped by its PID."""
    port_file = tmp_path / "hub.port"
    log = open(tmp_path / "hub.log", "wb")
    process = subprocess.Popen(
        [sys.executable, "-m", "hub_server.server", "--root", str(tmp_path / "store"), "--port", "0",
         "--port-file", str(port_file), "--token", f"alice={TOKEN}"],
        cwd=TESTS_DIR, stdout=log, stderr=subprocess.STDOUT)
    try:
        deadline = time.monotonic() + 30
        while not port_file.exists():
            assert process.poll() is None and time.monotonic() < deadline, (tmp_path / "hub.log").read_text()
            time.sleep(0.05)
        yield f"http://127.0.0.1:{int(port_file.read_text())}"
    finally:
        if process.poll() is None:
            os.kill(process.pid, signal.SIGTERM)
            process.wait(timeout=10)
        log.close()


def hub_env(endpoint: str, home: Path) -> dict:
    env = {k: v for k, v in os.environ.items() if k != "HF_HUB_OFFLINE"}
    env.update(HF_ENDPOINT=endpoint, HF_TOKEN=TOKEN, HF_HUB_DISABLE_XET="1", HF_LEROBOT_HOME=str(home),
               MUJOCO_GL="egl", OMP_NUM_THREADS="1")
    return env


def test_lerobot_train_pulls_both_datasets_from_the_hub_store(policy_datasets, hub, tmp_path):
    push = (
        "import sys; from lerobot_mila.data.hub import push_dataset; "
        "[print(push_dataset(root, repo)) for root, repo in zip(sys.argv[1::2], sys.argv[2::2])]"
    )
    env = hub_env(hub, tmp_path / "lerobot_home")
    pushed = subprocess.run([sys.executable, "-c", push, str(policy_datasets.train_root), "alice/mila_meta_train",
                             str(policy_datasets.skills_root), "alice/mila_skills"],
                            env=env, capture_output=True, text=True, timeout=180)
    assert pushed.returncode == 0, pushed.stderr[-4000:]
    out = tmp_path / "train"
    result = subprocess.run([
        str(BIN / "lerobot-train"), "--policy.type=mila", "--dataset.repo_id=alice/mila_meta_train",
        "--policy.skills_repo_id=alice/mila_skills", "--policy.device=cpu", "--policy.push_to_hub=false",
        "--policy.image_size=32", "--steps=2", "--batch_size=2", "--env_eval_freq=0", "--save_freq=2",
        "--log_freq=1", "--num_workers=0", "--wandb.enable=false", f"--output_dir={out}",
    ], env=env, cwd=tmp_path, capture_output=True, text=True, timeout=240)
    assert result.returncode == 0, result.stdout[-2000:] + result.stderr[-6000:]
    assert (out / "checkpoints" / "last" / "pretrained_model" / "model.safetensors").is_file()
    # Both came from the store into LeRobot's hub cache, not from the recorded roots, and the
    # decoded training frames went to the default frame cache under HF_LEROBOT_HOME.
    home = tmp_path / "lerobot_home"
    for name in ("mila_skills", "mila_meta_train"):
        assert list((home / "hub").glob(f"datasets--alice--{name}/snapshots/*/meta/info.json")), name
    assert list((home / "mila_frame_cache").glob("alice--mila_meta_train-32px-*.npy"))

"""The GCBC baseline: its training frames and goal images, that it learns, save and load, its
bad inputs, and lerobot-train / lerobot-eval end to end through the installed plugin."""

from __future__ import annotations

import json

import numpy as np
import pytest
import torch
from baseline_helpers import SIZE, baseline_policy, privileged_batch, record_goal_images, training_batches
from policy_datasets import TRAIN_REPO, Segment, dataset_meta, write_dataset
from test_mila_cli import BIN, run

from lerobot_mila.policies.dataset_files import DatasetError, decode_frames
from lerobot_mila.policies.gcbc.modeling_gcbc import GcbcPolicy
from lerobot_mila.policies.segmented_demos import goal_frame_indices


def test_a_frames_goal_is_where_its_subtask_next_rises():
    subtasks = np.array([0, 0, 0, 1, 1, 0, 1, 2, 2, 2])  # a re-grasp at frame 5
    assert goal_frame_indices(subtasks).tolist() == [3, 3, 3, 7, 7, 6, 7, 9, 9, 9]


def test_training_frames_carry_their_subtask_and_goal_image(policy_datasets):
    policy = baseline_policy("gcbc", policy_datasets.train_root)
    meta = dataset_meta(policy_datasets.train_root)
    record = policy_datasets.train_records[1]  # episode 1 of the training set
    first = policy.demos.first_index[1]
    frames = torch.arange(first, first + len(record))
    subtask, goal = policy.demos.lookup(torch.ones_like(frames), frames)
    assert subtask.tolist() == record.skills
    skills = np.asarray(record.skills)
    ends = [int(np.flatnonzero(skills > c)[0]) for c in (0, 1)] + [len(record) - 1]
    expected = torch.from_numpy(decode_frames(meta, 1, "observation.images.top", ends, SIZE)).float() / 255
    for t in (0, ends[0] - 1, ends[0], ends[1], len(record) - 1):
        torch.testing.assert_close(goal[t], expected[int(skills[t])])


def test_gcbc_fits_the_demos_actions(policy_datasets):
    policy = baseline_policy("gcbc", policy_datasets.train_root)
    optimizer = torch.optim.Adam(policy.parameters(), lr=1e-3)
    probe = next(training_batches(policy_datasets.train_root, 256, seed=1))
    with torch.no_grad():
        before_loss, before = policy.forward(probe)
    for _, batch in zip(range(200), training_batches(policy_datasets.train_root, 32), strict=False):
        loss, _ = policy.forward(batch)
        optimizer.zero_grad()
        loss.backward()
        optimizer.step()
    with torch.no_grad():
        after_loss, after = policy.forward(probe)
    # Learned: the loss fell by more than half and the targets are within about a centimetre.
    assert float(after_loss) < 0.5 * float(before_loss)
    assert after["action_error_m"] < 0.015 < before["action_error_m"]
    assert after["gripper_accuracy"] > 0.95


def test_save_and_load_give_identical_actions(policy_datasets, tmp_path):
    policy = baseline_policy("gcbc", policy_datasets.train_root)
    policy.save_pretrained(tmp_path / "gcbc")
    loaded = GcbcPolicy.from_pretrained(tmp_path / "gcbc")
    assert loaded.demos is None
    record = policy_datasets.oneshot_records[0]
    goals = record_goal_images(record)
    policy.eval()
    for step in (0, 30, 60):
        batch = privileged_batch(record, step, goals)
        expected = policy.select_action(batch)
        assert expected.shape == (1, 4) and expected[0, 3] in (0.0, 1.0)
        torch.testing.assert_close(loaded.select_action(batch), expected, rtol=0, atol=0)


def test_evaluation_without_the_privileged_option_says_how_to_get_it(policy_datasets):
    policy = baseline_policy("gcbc", policy_datasets.train_root)
    record = policy_datasets.oneshot_records[0]
    batch = privileged_batch(record, 0, record_goal_images(record))
    for key in ("observation.subtask_index", "observation.goal_images"):
        partial = {k: v for k, v in batch.items() if k != key}
        with pytest.raises(KeyError, match="--env.privileged=true"):
            policy.select_action(partial)


def test_training_dataset_without_subtasks(policy_datasets, tmp_path):
    root = tmp_path / "no_subtasks"
    write_dataset(root, TRAIN_REPO, [Segment(r, r.task) for r in policy_datasets.train_records[:2]],
                  drop_keys=("subtask_index",))
    with pytest.raises(DatasetError, match="subtask_index.*lerobot-mila-collect"):
        baseline_policy("gcbc", root)


def test_lerobot_train_and_eval_run_gcbc_end_to_end(policy_datasets, tmp_path):
    out = tmp_path / "train"
    run([
        str(BIN / "lerobot-train"), "--policy.type=gcbc",
        f"--dataset.repo_id={TRAIN_REPO}", f"--dataset.root={policy_datasets.train_root}",
        "--policy.device=cpu", "--policy.push_to_hub=false", f"--policy.image_size={SIZE}",
        "--steps=3", "--batch_size=4", "--env_eval_freq=0", "--save_freq=3", "--log_freq=1",
        "--num_workers=0", "--wandb.enable=false", f"--output_dir={out}",
    ], cwd=tmp_path)
    checkpoint = out / "checkpoints" / "last" / "pretrained_model"
    assert json.loads((checkpoint / "config.json").read_text())["type"] == "gcbc"
    result = run([
        str(BIN / "lerobot-eval"), f"--policy.path={checkpoint}", "--env.type=mila_panda", "--env.task=occlusion",
        "--env.object_set=test", "--env.privileged=true", "--eval.n_episodes=1", "--eval.batch_size=1",
        "--env.episode_length=15", "--env.observation_height=48", "--env.observation_width=48",
        "--policy.device=cpu", f"--output_dir={tmp_path / 'eval'}",
    ], cwd=tmp_path)
    info = json.loads((tmp_path / "eval" / "eval_info.json").read_text())
    assert info["overall"]["n_episodes"] == 1, result.stdout[-2000:]

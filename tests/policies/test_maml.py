"""The MAML baseline: its segments, that it meta-learns and that one inner step adapts it, one-shot
adaptation cached per task, save and load, bad inputs, and lerobot-train / lerobot-eval end to
end through the installed plugin."""

from __future__ import annotations

import json
import logging

import numpy as np
import pytest
import torch
from baseline_helpers import SIZE, baseline_policy, privileged_batch, record_goal_images, training_batches
from policy_datasets import ONESHOT_REPO, TRAIN_REPO, Segment, write_dataset
from test_mila_cli import BIN, run

from lerobot_mila.policies.dataset_files import DatasetError
from lerobot_mila.policies.maml.modeling_maml import MamlPolicy


def test_a_segment_holds_the_frames_of_its_subtask(policy_datasets):
    policy = baseline_policy("maml", policy_datasets.train_root)
    record = policy_datasets.train_records[2]  # episode 2
    skills = np.asarray(record.skills)
    segment = policy.segments.segment(2, 1)
    where = np.flatnonzero(skills == 1)
    torch.testing.assert_close(segment["action"], torch.from_numpy(np.stack(record.actions)[where]))
    torch.testing.assert_close(segment["state"], torch.from_numpy(np.stack(record.states)[where]))
    assert segment["image"].shape == (len(where), 3, SIZE, SIZE)
    assert policy.segments.locate(2, policy.segments.first_index[2] + int(where[0])) == (2, 1)
    drawn = policy.segments.segment(2, 1, frames=5, rng=np.random.default_rng(0))
    assert drawn["action"].shape == (5, 4)
    for seed in range(5):  # with_first: the subtask's first frame is always among those drawn
        first = policy.segments.segment(2, 1, frames=5, rng=np.random.default_rng(seed), with_first=True)
        torch.testing.assert_close(first["state"][0], torch.from_numpy(np.stack(record.states)[where[0]]))
        assert len(set(map(tuple, first["state"].tolist()))) == 5
    # Where each frame's subtask ends: the hand at the first frame of the next subtask, and for
    # the last subtask at the demo's last recorded frame.
    states = np.stack(record.states)
    next_first = int(np.flatnonzero(skills == 2)[0])
    torch.testing.assert_close(segment["end"], torch.from_numpy(np.tile(states[next_first, 8:11], (len(where), 1))))
    last = policy.segments.segment(2, 2)
    torch.testing.assert_close(last["end"][0], torch.from_numpy(states[len(skills) - 1, 8:11]))


def test_one_inner_step_lowers_the_segment_loss(policy_datasets):
    policy = baseline_policy("maml", policy_datasets.train_root)
    segment = policy.segments.segment(0, 0)
    theta = dict(policy.net.named_parameters())
    phi, losses = policy.adapt(theta, segment, 0, steps=1, create_graph=False)
    after, _ = policy._segment_loss(phi, segment, 0)
    assert float(after.detach()) < losses[0]
    # Only the trunk and the heads move (adapt_scope=head); the encoder stays.
    assert torch.equal(phi["encoder.project.weight"], theta["encoder.project.weight"])
    assert not torch.equal(phi["heads.weight"], theta["heads.weight"])


def test_maml_meta_learns_the_demos_actions(policy_datasets):
    policy = baseline_policy("maml", policy_datasets.train_root)
    optimizer = torch.optim.Adam(policy.parameters(), lr=1e-3)
    probe = next(training_batches(policy_datasets.train_root, 32, seed=1))

    def outer_on_probe():
        policy._rng = np.random.default_rng(5)  # the same pairs and frames before and after
        return policy.forward(probe)

    before_loss, before = outer_on_probe()
    for _, batch in zip(range(150), training_batches(policy_datasets.train_root, 8), strict=False):
        loss, _ = policy.forward(batch)
        optimizer.zero_grad()
        loss.backward()
        optimizer.step()
    after_loss, after = outer_on_probe()
    # Learned: the adapted network's loss on the other demo fell by more than half.
    assert float(after_loss.detach()) < 0.5 * float(before_loss.detach())
    assert after["action_error_m"] < 0.02 < before["action_error_m"]
    # Every parameter is trained by the outer loss (the encoder through the second-order step).
    policy.zero_grad()
    policy.forward(probe)[0].backward()
    assert all(p.grad is not None and p.grad.abs().sum() > 0 for p in policy.parameters())


def test_the_segment_end_head_learns_where_each_subtask_ends(policy_datasets):
    """MIL's auxiliary output: trained with the actions, it learns the hand's position at the end
    of the active subtask from the image, and the actions stay the env's 4 numbers."""
    policy = baseline_policy("maml", policy_datasets.train_root, predict_segment_end=True)
    optimizer = torch.optim.Adam(policy.parameters(), lr=1e-3)
    probe = next(training_batches(policy_datasets.train_root, 32, seed=1))

    def end_error_on_probe():
        policy._rng = np.random.default_rng(5)
        return policy.forward(probe)[1]["segment_end_error_m"]

    before = end_error_on_probe()
    for _, batch in zip(range(150), training_batches(policy_datasets.train_root, 8), strict=False):
        loss, _ = policy.forward(batch)
        optimizer.zero_grad()
        loss.backward()
        optimizer.step()
    after = end_error_on_probe()
    assert before > 0.08 and after < 0.5 * before, (before, after)
    record = policy_datasets.oneshot_records[0]
    action = policy.eval().select_action(privileged_batch(record, 0, record_goal_images(record)))
    assert action.shape == (1, 4) and set(action[:, 3].tolist()) <= {0.0, 1.0}


def test_a_held_subtask_end_is_read_once_per_subtask_and_cleared_by_reset(policy_datasets):
    policy = baseline_policy("maml", policy_datasets.train_root, predict_segment_end=True,
                             first_frame_in_segments=True, hold_segment_end=True).eval()
    record = policy_datasets.oneshot_records[0]
    goals = record_goal_images(record)
    stages = np.asarray(record.stages)
    first, later = int(np.flatnonzero(stages == 0)[0]), int(np.flatnonzero(stages == 0)[-1])
    policy.select_action(privileged_batch(record, first, goals))
    subtask, held = policy._held_ends[0]
    assert subtask == 0 and held.shape == (1, 3)
    # Later in the same subtask the trunk acts towards the held end, not a fresh reading.
    batch = privileged_batch(record, later, goals)
    action = policy.select_action(batch)
    assert policy._held_ends[0][1] is held
    image, state = batch["observation.images.top"], batch["observation.state"]
    towards_held = policy.net(image, state, torch.zeros(1, dtype=torch.long), end=held)
    towards_fresh = policy.net(image, state, torch.zeros(1, dtype=torch.long))
    torch.testing.assert_close(action[:, :3], state[:, 8:11] + towards_held[:, :3] * policy.config.action_scale_m)
    assert not torch.equal(towards_held[:, :3], towards_fresh[:, :3])
    # A new subtask reads its own end; reset() forgets them all.
    policy.select_action(privileged_batch(record, int(np.flatnonzero(stages == 1)[0]), goals))
    assert policy._held_ends[0][0] == 1
    policy.reset()
    assert policy._held_ends == {}


def test_adaptation_is_cached_per_task_and_changes_the_actions(policy_datasets, tmp_path, caplog):
    policy = baseline_policy("maml", policy_datasets.train_root)
    policy.save_pretrained(tmp_path / "maml")
    adapted = MamlPolicy.from_pretrained(tmp_path / "maml")
    adapted.config.adaptation_repo_id = ONESHOT_REPO
    adapted.config.adaptation_root = str(policy_datasets.oneshot_root)
    plain = MamlPolicy.from_pretrained(tmp_path / "maml")
    record = policy_datasets.oneshot_records[0]
    batch = privileged_batch(record, 0, record_goal_images(record))
    with caplog.at_level(logging.INFO):
        action = adapted.select_action(batch)
        params = adapted._adapted[record.task]
        adapted.select_action(batch)
    assert adapted.adapted_tasks == [record.task] and adapted._adapted[record.task] is params
    assert caplog.text.count("MAML: adapted to task") == 1
    assert len(params) == 3  # one set per subtask
    assert not torch.equal(action, plain.select_action(batch))
    # Save and load: the meta-parameters act the same.
    torch.testing.assert_close(plain.select_action(batch), policy.eval().select_action(batch), rtol=0, atol=0)
    # A task without a one-shot demo warns once and acts with the meta-parameters.
    other = dict(batch, task=["pick up the nothing and place it in the basket"])
    with caplog.at_level(logging.WARNING):
        torch.testing.assert_close(adapted.select_action(other), plain.select_action(other), rtol=0, atol=0)
        adapted.select_action(other)
    assert caplog.text.count("no one-shot demo of task") == 1


def test_a_task_with_a_single_demo(policy_datasets, tmp_path):
    root = tmp_path / "single"
    records = policy_datasets.train_records
    write_dataset(root, TRAIN_REPO, [Segment(r, r.task) for r in records[:3]])  # the orange sphere once
    with pytest.raises(DatasetError, match="single demo.*orange sphere"):
        baseline_policy("maml", root)


def test_training_dataset_without_subtasks(policy_datasets, tmp_path):
    root = tmp_path / "no_subtasks"
    write_dataset(root, TRAIN_REPO, [Segment(r, r.task) for r in policy_datasets.train_records],
                  drop_keys=("subtask_index",))
    with pytest.raises(DatasetError, match="subtask_index.*lerobot-mila-collect"):
        baseline_policy("maml", root)


def test_evaluation_without_the_active_subtask_says_how_to_get_it(policy_datasets):
    policy = baseline_policy("maml", policy_datasets.train_root)
    record = policy_datasets.oneshot_records[0]
    batch = privileged_batch(record, 0, record_goal_images(record))
    batch.pop("observation.subtask_index")
    with pytest.raises(KeyError, match="--env.privileged=true"):
        policy.select_action(batch)


def test_lerobot_train_and_eval_run_maml_end_to_end(policy_datasets, tmp_path):
    out = tmp_path / "train"
    run([
        str(BIN / "lerobot-train"), "--policy.type=maml",
        f"--dataset.repo_id={TRAIN_REPO}", f"--dataset.root={policy_datasets.train_root}",
        "--policy.device=cpu", "--policy.push_to_hub=false", f"--policy.image_size={SIZE}",
        f"--policy.frame_cache_dir={tmp_path / 'cache'}",
        "--steps=3", "--batch_size=2", "--env_eval_freq=0", "--save_freq=3", "--log_freq=1",
        "--num_workers=0", "--wandb.enable=false", f"--output_dir={out}",
    ], cwd=tmp_path)
    checkpoint = out / "checkpoints" / "last" / "pretrained_model"
    assert json.loads((checkpoint / "config.json").read_text())["type"] == "maml"
    result = run([
        str(BIN / "lerobot-eval"), f"--policy.path={checkpoint}", "--env.type=mila_panda", "--env.task=perturbation",
        "--env.object_set=test", "--env.privileged=true", "--eval.n_episodes=1", "--eval.batch_size=1",
        "--env.episode_length=15", "--env.observation_height=48", "--env.observation_width=48",
        "--policy.device=cpu", f"--policy.adaptation_repo_id={ONESHOT_REPO}",
        f"--policy.adaptation_root={policy_datasets.oneshot_root}", f"--policy.frame_cache_dir={tmp_path / 'cache'}",
        f"--output_dir={tmp_path / 'eval'}",
    ], cwd=tmp_path)
    info = json.loads((tmp_path / "eval" / "eval_info.json").read_text())
    assert info["overall"]["n_episodes"] == 1
    log = result.stdout + result.stderr
    assert ("MAML: adapted to task" in log) or ("no one-shot demo of task" in log)

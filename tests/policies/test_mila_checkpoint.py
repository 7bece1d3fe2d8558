"""Save/load and one-shot adaptation: a checkpoint acts exactly like the policy that wrote it,
and adaptation happens once per task."""

from __future__ import annotations

import logging

import torch
from policy_datasets import ONESHOT_REPO, observations

from lerobot_mila.policies.mila.modeling_mila import MilaNoWeightPolicy, MilaPolicy


def act_through(policy, record, steps: int = 80) -> torch.Tensor:
    policy.reset()
    with torch.inference_mode():
        return torch.cat([policy.select_action(obs) for obs in observations(record, steps)])


def test_save_and_load_give_identical_actions(training_policy, policy_datasets, tmp_path):
    training_policy.save_pretrained(tmp_path / "checkpoint")
    loaded = MilaPolicy.from_pretrained(tmp_path / "checkpoint")
    record = policy_datasets.train_records[1]
    training_policy.eval()
    expected, got = act_through(training_policy, record), act_through(loaded, record)
    assert got.shape == (80, 4)
    torch.testing.assert_close(got, expected, rtol=0, atol=0)
    # The repertoire came back from the checkpoint, not from the skills dataset.
    for key, value in training_policy.repertoire.state_dict().items():
        torch.testing.assert_close(loaded.repertoire.state_dict()[key], value, rtol=0, atol=0)
    assert loaded.episodes is None
    # Several subtasks were planned on the way (the glances happened).
    assert loaded.executor.rows[0].skill >= 1


def test_noweight_checkpoint_loads_as_its_type(policy_datasets, frame_cache_dir, tmp_path):
    from policy_datasets import make_training_policy

    policy = make_training_policy(policy_datasets, frame_cache_dir, "mila_noweight")
    policy.save_pretrained(tmp_path / "nw")
    loaded = MilaNoWeightPolicy.from_pretrained(tmp_path / "nw")
    assert loaded.config.type == "mila_noweight" and loaded.config.identity_covariance


def test_adaptation_is_cached_per_task(training_policy, policy_datasets, tmp_path, caplog):
    training_policy.save_pretrained(tmp_path / "checkpoint")
    policy = MilaPolicy.from_pretrained(tmp_path / "checkpoint")
    policy.config.adaptation_repo_id = ONESHOT_REPO
    policy.config.adaptation_root = str(policy_datasets.oneshot_root)
    held_out = policy_datasets.oneshot_records[0]
    act_through(policy, held_out, steps=3)
    assert policy.adapted_tasks == [held_out.task]
    adapted = policy._adapted[held_out.task]
    meta = dict(policy.net.named_parameters())
    assert any(not torch.equal(adapted[n], meta[n]) for n in meta)
    # A second episode of the same task reuses the cached parameters (no second adaptation).
    act_through(policy, held_out, steps=3)
    assert policy._adapted[held_out.task] is adapted and policy.adapted_tasks == [held_out.task]
    # The adapted parameters are the ones acting: a policy without adaptation acts differently.
    plain = MilaPolicy.from_pretrained(tmp_path / "checkpoint")
    assert not torch.equal(act_through(policy, held_out, 3), act_through(plain, held_out, 3))

    # A task without a one-shot demo: warned once, meta-parameters.
    seen = policy_datasets.train_records[0]
    with caplog.at_level(logging.WARNING):
        actions = act_through(policy, seen, steps=3)
        act_through(policy, seen, steps=3)
    warnings = [r for r in caplog.records if "no one-shot demo of task" in r.getMessage()]
    assert len(warnings) == 1 and seen.task in warnings[0].getMessage()
    torch.testing.assert_close(actions, act_through(plain, seen, 3), rtol=0, atol=0)
    assert policy.adapted_tasks == [held_out.task]

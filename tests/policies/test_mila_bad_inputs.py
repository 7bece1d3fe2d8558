"""Bad input stops with a message that names the dataset, episode or key and the fix."""

from __future__ import annotations

import json

import pytest
import torch
from policy_datasets import SKILLS, SKILLS_REPO, TRAIN_REPO, Segment, make_training_policy, skill_segments, write_dataset

from lerobot_mila.policies.mila.episode_index import MilaDataError
from lerobot_mila.policies.mila.modeling_mila import MilaPolicy


def whole(records):
    return [Segment(r, r.task) for r in records]


@pytest.mark.parametrize("missing,words", [
    ("observation.images.top", ["camera", "observation.images.top", "--policy.image_key"]),
    ("observation.state", ["robot state", "observation.state", "--policy.state_key"]),
])
def test_training_dataset_without_camera_or_state(policy_datasets, frame_cache_dir, tmp_path, missing, words):
    root = tmp_path / "train"
    write_dataset(root, TRAIN_REPO, whole(policy_datasets.train_records[:2]), drop_keys=(missing,))
    with pytest.raises(ValueError) as err:
        make_training_policy(policy_datasets, frame_cache_dir, train_root=root)
    message = str(err.value)
    for word in [TRAIN_REPO, *words]:
        assert word in message, message


def skills_dataset(policy_datasets, root, keep: dict[str, int]):
    records = policy_datasets.train_records + policy_datasets.extra_records
    segments = [seg for r in records for seg in skill_segments(r)]
    chosen = []
    for name in SKILLS:
        of_skill = [s for s in segments if s.task == f"skill: {name}"]
        chosen += of_skill[: keep.get(name, len(of_skill))]
    write_dataset(root, SKILLS_REPO, chosen)
    return root


@pytest.mark.parametrize(
    "demos, expected",
    [
        ({"place": 0}, ["'place'", "'skill: place'", "Record demos of that skill"]),
        ({"push": 2}, ["2 demo(s) of skill 'push'", "at least 3", "record more demos"]),
    ],
    ids=["missing_a_skill", "too_few_demos"],
)
def test_bad_skills_dataset(policy_datasets, frame_cache_dir, tmp_path, demos, expected):
    root = skills_dataset(policy_datasets, tmp_path / "skills", demos)
    with pytest.raises(MilaDataError) as err:
        make_training_policy(policy_datasets, frame_cache_dir, skills_root=str(root))
    message = str(err.value)
    for word in [SKILLS_REPO, *expected]:
        assert word in message, message


def test_no_skills_dataset_given(policy_datasets, frame_cache_dir):
    with pytest.raises(MilaDataError, match="--policy.skills_repo_id"):
        make_training_policy(policy_datasets, frame_cache_dir, skills_repo_id=None)


@pytest.mark.parametrize("frames,words", [
    (5, ["5 frames", "4 subtasks"]),
    # 20 frames pass the per-subtask minimum (4 x 3) but are far shorter than the four skills'
    # demos allow (each at least a third of its mean duration): no segmentation exists.
    (20, ["20-frame demo", "too short"]),
])
def test_episode_too_short_for_the_subtasks(policy_datasets, frame_cache_dir, tmp_path, frames, words):
    a, b = policy_datasets.train_records[:2]
    root = tmp_path / "train"
    write_dataset(root, TRAIN_REPO, [Segment(a, a.task), Segment(b, b.task, 0, frames)])
    with pytest.raises(MilaDataError) as err:
        make_training_policy(policy_datasets, frame_cache_dir, train_root=root)
    message = str(err.value)
    for word in ["episode 1", TRAIN_REPO, *words, "--policy.exclude_episodes=[1]"]:
        assert word in message, message


def test_task_with_a_single_demo(policy_datasets, frame_cache_dir, tmp_path):
    records = policy_datasets.train_records[:3]  # two demos of one object, one of another
    root = tmp_path / "train"
    write_dataset(root, TRAIN_REPO, whole(records))
    with pytest.raises(MilaDataError) as err:
        make_training_policy(policy_datasets, frame_cache_dir, train_root=root)
    message = str(err.value)
    for word in [TRAIN_REPO, records[2].task, "episode 2", "at least 2 demos per task",
                 "--policy.exclude_episodes=[2]"]:
        assert word in message, message
    # The fix the message gives works: the policy trains on the remaining pair.
    policy = make_training_policy(policy_datasets, frame_cache_dir, train_root=root, exclude_episodes=[2])
    assert policy.episodes.episodes == [0, 1]
    loss, _ = policy.forward({"episode_index": torch.tensor([2, 0])})  # a frame of episode 2 stands in
    assert torch.isfinite(loss)


def test_checkpoint_of_another_policy_type(tmp_path):
    from lerobot.policies.act.configuration_act import ACTConfig

    ACTConfig(device="cpu").save_pretrained(tmp_path / "act")
    assert json.loads((tmp_path / "act" / "config.json").read_text())["type"] == "act"
    with pytest.raises(ValueError) as err:
        MilaPolicy.from_pretrained(tmp_path / "act")
    message = str(err.value)
    for word in [str(tmp_path / "act"), "'act'", "not MiLa", "--policy.path"]:
        assert word in message, message


def test_forward_without_training_episodes(training_policy, tmp_path):
    training_policy.save_pretrained(tmp_path / "ckpt")
    loaded = MilaPolicy.from_pretrained(tmp_path / "ckpt")
    with pytest.raises(RuntimeError, match="create the policy for training"):
        loaded.forward({"episode_index": torch.tensor([0])})

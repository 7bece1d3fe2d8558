"""The baselines' training augmentation: each image moved by its own whole-pixel offset, the
same offsets for the same seed, and never applied outside training."""

from __future__ import annotations

import torch
from baseline_helpers import baseline_policy

from lerobot_mila.policies.encoder import random_shift


def test_each_image_is_a_shifted_copy_within_the_bound():
    torch.manual_seed(0)
    images = torch.rand(16, 3, 24, 24)
    shifted = random_shift(images, 3)
    assert shifted.shape == images.shape
    moved = 0
    for original, copy in zip(images, shifted, strict=True):
        padded = torch.nn.functional.pad(original[None], (3, 3, 3, 3), mode="replicate")[0]
        matches = [(dy, dx) for dy in range(7) for dx in range(7) if torch.equal(padded[:, dy:dy + 24, dx:dx + 24], copy)]
        assert len(matches) == 1, "every output is one crop of the border-padded input"
        moved += matches[0] != (3, 3)
    assert moved >= 12, "with 49 offsets, almost every image should move"


def test_the_same_seed_gives_the_same_shifts_and_zero_is_the_identity():
    images = torch.rand(8, 3, 16, 16)
    torch.manual_seed(5)
    first = random_shift(images, 2)
    torch.manual_seed(5)
    assert torch.equal(random_shift(images, 2), first)
    assert torch.equal(random_shift(images, 0), images)


def test_the_network_shifts_only_while_training(policy_datasets):
    policy = baseline_policy("gcbc", policy_datasets.train_root, augment_shift_px=3)
    image = torch.rand(4, 3, 64, 64)
    state = torch.zeros(4, policy.config.state_dim)
    subtask = torch.zeros(4, dtype=torch.long)
    policy.eval()
    assert torch.equal(policy.net(image, state, subtask, image), policy.net(image, state, subtask, image))
    policy.train()
    torch.manual_seed(0)
    outputs = [policy.net(image, state, subtask, image) for _ in range(2)]
    assert not torch.equal(*outputs)

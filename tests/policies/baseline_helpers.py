"""Helpers of the baseline tests (gcbc, maml): a policy created for training on the tiny
datasets, training batches as lerobot-train's loader gives them, and observations as
lerobot-eval hands them over with the env's privileged option."""

from __future__ import annotations

import numpy as np
import torch
from policy_datasets import TRAIN_REPO, dataset_meta, policy_input

SIZE = 32


def baseline_policy(policy_type: str, root, seed: int = 0, **overrides):
    """The baseline as lerobot-train creates it (make_policy with the dataset's metadata)."""
    from lerobot.configs.policies import PreTrainedConfig
    from lerobot.policies.factory import make_policy

    torch.manual_seed(seed)
    config = PreTrainedConfig.get_choice_class(policy_type)(device="cpu", push_to_hub=False, image_size=SIZE,
                                                               **overrides)
    return make_policy(config, ds_meta=dataset_meta(root))


def training_batches(root, batch_size: int, seed: int = 0):
    """Batches of frames as lerobot-train's loader gives them (shuffled single frames)."""
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    dataset = LeRobotDataset(TRAIN_REPO, root=root)
    generator = torch.Generator().manual_seed(seed)
    while True:
        yield from torch.utils.data.DataLoader(dataset, batch_size=batch_size, shuffle=True, generator=generator)


def privileged_batch(record, step: int, goal_images: np.ndarray) -> dict:
    """One observation as lerobot-eval hands it over with --env.privileged=true."""
    return {
        **policy_input(record.frames[step], record.states[step], record.task),
        "observation.subtask_index": torch.tensor([[float(min(record.stages[step], 2))]]),
        "observation.goal_images": torch.from_numpy(goal_images).float().unsqueeze(0),
    }


def record_goal_images(record) -> np.ndarray:
    stages = np.asarray(record.stages)
    return np.stack([record.frames[int(np.flatnonzero(stages > c)[0])] for c in range(3)])

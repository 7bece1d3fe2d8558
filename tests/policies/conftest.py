"""Fixtures for the MiLa policy tests: the tiny datasets (recorded once per session, helpers in
policy_datasets.py) and a policy created for training on them. Single-threaded torch: on this
small shared machine more threads are slower for these tensors."""

from __future__ import annotations

from pathlib import Path

import pytest
import torch
from policy_datasets import PolicyDatasets, build_policy_datasets, make_training_policy

torch.set_num_threads(1)


@pytest.fixture(scope="session")
def policy_datasets(tmp_path_factory) -> PolicyDatasets:
    return build_policy_datasets(tmp_path_factory.mktemp("mila_policy_data"))


@pytest.fixture(scope="session")
def frame_cache_dir(tmp_path_factory) -> Path:
    return tmp_path_factory.mktemp("mila_frame_cache")


@pytest.fixture
def training_policy(policy_datasets, frame_cache_dir):
    return make_training_policy(policy_datasets, frame_cache_dir)

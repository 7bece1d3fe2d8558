"""MiLa's processors: LeRobot's default pipeline (rename, batch, device, normalise) with
identity normalisation (the DMPs need metres; images stay in [0, 1] and are resized by the
policy, the same way for the training cache and for the env's frames)."""

from __future__ import annotations

from typing import Any

import torch

from lerobot.processor import PolicyAction, PolicyProcessorPipeline, make_default_pre_post_processors

from .configuration_mila import MilaConfig, MilaNoWeightConfig


def make_mila_pre_post_processors(
    config: MilaConfig, dataset_stats: dict[str, dict[str, torch.Tensor]] | None = None,
) -> tuple[PolicyProcessorPipeline[dict[str, Any], dict[str, Any]], PolicyProcessorPipeline[PolicyAction, PolicyAction]]:
    return make_default_pre_post_processors(config, dataset_stats)


def make_mila_noweight_pre_post_processors(
    config: MilaNoWeightConfig, dataset_stats: dict[str, dict[str, torch.Tensor]] | None = None,
):
    return make_mila_pre_post_processors(config, dataset_stats)

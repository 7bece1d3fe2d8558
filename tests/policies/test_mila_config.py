"""MilaConfig: the defaults name the demonstrator's primitives, and bad values name their flag."""

from __future__ import annotations

import pytest
import torch

from lerobot_mila.data.demonstrator import Primitive
from lerobot_mila.policies.mila.configuration_mila import MilaConfig


def test_default_skills_are_the_demonstrators_primitives_in_order():
    config = MilaConfig()
    assert config.skill_names == [p.name.lower() for p in Primitive if p != Primitive.HOLD]
    assert config.skill_gripper_during == [0.0, 1.0, 0.0, 0.0]
    assert config.skill_gripper_at_end == [1.0, 0.0, 0.0, 0.0]
    assert config.tied_dims == [[0, 1]]
    assert MilaConfig(tied_dims=[]).tied_dims == []  # every axis fitted on its own


@pytest.mark.parametrize("values, flag", [
    (dict(tied_dims=[[0]]), "--policy.tied_dims"),
    (dict(tied_dims=[[0, 1], [1, 2]]), "--policy.tied_dims"),
    (dict(tied_dims=[[0, 3]]), "--policy.tied_dims"),
    (dict(encoder="resnet"), "--policy.encoder"),
    (dict(covariance_of="velocity"), "--policy.covariance_of"),
    (dict(skill_names=["reach", "place", "push"]), "--policy.skill_gripper_during"),
    (dict(eq6_timing="learned"), "--policy.eq6_timing"),
    (dict(segment_duration_weight=0.0), "--policy.segment_duration_weight"),  # segmented timing needs it
    (dict(segment_duration_log_std=0.0), "--policy.segment_duration_log_std"),
    (dict(max_segmentation_cost_ratio=0.5), "--policy.max_segmentation_cost_ratio"),
    (dict(segment_goal_weight=-1.0), "--policy.segment_goal_weight"),
    (dict(segment_goal_std_m=0.0), "--policy.segment_goal_std_m"),
    (dict(segment_goal_weight=1.0, segment_duration_weight=0.0, eq6_timing="predicted"),
     "--policy.segment_duration_weight"),  # the goal fit needs the segmentation
    (dict(optimizer_lr_end=1e-2), "--policy.optimizer_lr_end"),
    (dict(clear_view_wait_s=-1.0), "--policy.clear_view_wait_s"),
    (dict(clear_view_max_unseen=0.0), "--policy.clear_view_max_unseen"),
])
def test_bad_values_name_their_flag(values, flag):
    with pytest.raises(ValueError, match=flag):
        MilaConfig(**values)


def test_the_learning_rate_falls_to_its_end_value_over_the_run():
    config = MilaConfig(optimizer_lr=1e-3, optimizer_lr_end=1e-4)
    parameter = torch.nn.Parameter(torch.zeros(1))
    optimizer = config.get_optimizer_preset().build([parameter])
    scheduler = config.get_scheduler_preset().build(optimizer, num_training_steps=200)
    rates = []
    for _ in range(201):
        rates.append(optimizer.param_groups[0]["lr"])
        optimizer.step()
        scheduler.step()
    assert rates[0] == pytest.approx(1e-3) and rates[100] == pytest.approx(5.5e-4) and rates[200] == pytest.approx(1e-4)
    assert all(a >= b for a, b in zip(rates, rates[1:]))
    assert MilaConfig(optimizer_lr_end=None).get_scheduler_preset() is None
